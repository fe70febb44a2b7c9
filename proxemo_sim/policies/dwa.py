"""The Dynamic Window Approach (Fox, Burgard & Thrun 1997) over a robot-centred costmap.

Each control period the planner samples (v, omega) pairs in the dynamic window (the velocities the
Jackal's accelerations reach within one period, inside the cruise limits), rolls every pair out as
a constant-velocity unicycle arc over ``horizon`` seconds (closed form, every arc in one compiled
pass; :func:`rollout` is the same arcs in numpy), and scores the arcs:

- **forbidden**: an arc that enters any cell of cost >= ``forbidden_cost`` (by default the inscribed
  and lethal cells, so the dilated comfort spaces too) at any pose is discarded;
- **heading**: ``1 - |angle to the goal at the arc's end| / pi``;
- **progress**: how much the arc shortens the path to the goal, per ``max_speed * horizon``. The path
  length is a navigation function over the costmap (as ROS's base_local_planner floods its local
  map): a wavefront on a coarser grid (``wavefront_cells`` costmap cells a side) from the goal and
  from the map's border (beyond which nothing is known, so the straight line counts), each cell
  costing its size times ``1 + band_weight * cost / 252``, or ``blocked_factor`` when forbidden
  (``person_blocked_factor`` when only a tracked person forbids it: with a smaller one, the way past someone in
  a corridor stays cheaper than a way through its walls, so the robot keeps closing in while they step aside).
  Without it, a person standing on the straight line to the goal is a local minimum where
  stopping scores best; with it, going around them is progress;
- **clearance**: the smallest costmap clearance along the arc, per the costmap's clearance cap;
- **speed**: ``v / max_speed``;
- **comfort** (off by default, ``comfort_weight``): minus the mean of the costmap's comfort-space cost
  (``Costmap.comfort``: a graded costmap built with ``keep_comfort``, as ``DWAPolicy`` builds it when the
  weight is set) over the arc's poses, per 252: how deep and how long the arc stays in people's spaces, as
  ROS's obstacle critics score a trajectory's costs. Without it the comfort cost reaches the score only
  through the navigation function. Measured in session 12 (docs/NOTES.md): fewer intrusions in Corridor and
  ShoppingStreet by a few thousandths, more in Plaza; not the default.

The weighted sum picks the command. If every arc is forbidden, the robot is already inside a lethal
or inscribed region (a person stepped close): the planner then escapes, taking the arc that
maximises its worst plus its final clearance (out of the region, going least deep on the way)
rather than freezing in place.
Velocities are in the robot frame: v forward m/s, omega counter-clockwise rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numba
import numpy as np

from proxemo_sim.fusion.costmap import Costmap


@dataclass(frozen=True)
class DWAConfig:
    """Limits, sampling and weights of the planner. Defaults: the Jackal with the nav stack's cruise limits."""

    max_speed: float = 1.0  # m/s, cruise limit for social navigation (nav stack 0.5-1.0)
    min_speed: float = 0.0  # m/s; no reversing: the scan covers only 270 degrees ahead
    max_yaw_rate: float = 1.57  # rad/s, cruise limit (the Jackal nav stack's)
    hardware_max_speed: float = 2.0  # m/s, the Jackal controller's limit: max_speed may not exceed it
    hardware_max_yaw_rate: float = 4.0  # rad/s, likewise for max_yaw_rate
    max_accel: float = 20.0  # m/s^2, the Jackal controller's limit
    max_yaw_accel: float = 25.0  # rad/s^2, the Jackal controller's limit
    control_period: float = 0.1  # s; the window is what the accelerations reach in one period
    horizon: float = 2.0  # s of each rollout
    time_step: float = 0.1  # s between rollout poses (0.1 m at 1 m/s, two cells)
    n_speeds: int = 11  # v samples across the window
    n_yaw_rates: int = 21  # omega samples across the window
    heading_weight: float = 0.5  # weight of the heading term (each term lies in about [0, 1])
    progress_weight: float = 2.0  # weight of the progress term: the main pull toward the goal
    clearance_weight: float = 1.0  # weight of the clearance term (only within the cost band it varies)
    speed_weight: float = 0.5  # weight of the speed term: breaks ties toward moving
    comfort_weight: float = 0.0  # weight of the comfort term (graded costmaps only): mean comfort cost along the arc
    forbidden_cost: int = 253  # arcs touching a cell this costly or more are discarded
    arrival_distance: float = 0.05  # m; closer to the goal than this, stop
    wavefront_cells: int = 4  # costmap cells per wavefront cell side (0.2 m at 0.05 m)
    band_weight: float = 2.0  # extra path cost per metre through the inflation band, at cost 252
    blocked_factor: float = 30.0  # path cost per metre through forbidden cells (dear, not impossible)
    # ... through cells forbidden only by a tracked person, who will move (the policy then builds its costmap
    # with the obstacles apart); None: blocked_factor, the same for all
    person_blocked_factor: float | None = None
    max_sweeps: int = 30  # wavefront rounds at most (each a forward and a backward raster pass)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "person_blocked_factor":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"DWAConfig.{f.name} must be a finite number, got {value!r}")
        positive = ("max_speed", "max_yaw_rate", "max_accel", "max_yaw_accel", "control_period", "horizon",
                    "time_step", "hardware_max_speed", "hardware_max_yaw_rate")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"DWAConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.max_speed > self.hardware_max_speed or self.max_yaw_rate > self.hardware_max_yaw_rate:
            raise ValueError(f"DWAConfig: cruise limits ({self.max_speed} m/s, {self.max_yaw_rate} rad/s) exceed the "
                             f"Jackal's ({self.hardware_max_speed} m/s, {self.hardware_max_yaw_rate} rad/s)")
        if not (-self.max_speed <= self.min_speed <= self.max_speed):
            raise ValueError(f"DWAConfig.min_speed must lie in [-max_speed, max_speed], got {self.min_speed!r}")
        for name in ("n_speeds", "n_yaw_rates", "wavefront_cells", "max_sweeps"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"DWAConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if self.time_step > self.horizon:
            raise ValueError(f"DWAConfig.time_step ({self.time_step}) must not exceed horizon ({self.horizon})")
        for name in ("blocked_factor", "person_blocked_factor"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"DWAConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("heading_weight", "progress_weight", "clearance_weight", "speed_weight", "arrival_distance",
                     "band_weight", "comfort_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"DWAConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not (isinstance(self.forbidden_cost, int) and 1 <= self.forbidden_cost <= 255):
            raise ValueError(f"DWAConfig.forbidden_cost must be an integer in [1, 255], got {self.forbidden_cost!r}")

    @property
    def person_factor(self) -> float:
        """The path cost per metre through a cell only a tracked person forbids."""
        return self.blocked_factor if self.person_blocked_factor is None else float(self.person_blocked_factor)

    @property
    def prices_people_apart(self) -> bool:
        """Whether a person's forbidden cells cost other than a wall's (the costmap must keep the obstacles)."""
        return self.person_factor != self.blocked_factor

    @property
    def n_poses(self) -> int:
        return int(round(self.horizon / self.time_step))


@dataclass
class PlanInfo:
    """What one planning step considered, in the robot frame (for logging and plots)."""

    velocity: np.ndarray  # (2,) chosen (v, omega)
    trajectory: np.ndarray  # (T, 2) the chosen arc's positions
    candidates: np.ndarray  # (K, T, 2) every sampled arc
    candidate_velocities: np.ndarray  # (K, 2)
    scores: np.ndarray  # (K,) weighted scores, -inf for forbidden arcs
    admissible: np.ndarray  # (K,) bool: the arc stays out of forbidden cells
    mode: str  # "track" (normal), "escape" (every arc forbidden) or "arrived"


def _samples(lo: float, hi: float, n: int) -> np.ndarray:
    samples = np.linspace(lo, hi, n)
    if lo <= 0.0 <= hi:  # keep "stop" / "straight" exactly representable
        samples[np.argmin(np.abs(samples))] = 0.0
    return samples


@numba.njit(cache=True)
def _seed_wavefront(m, origin, cell, goal_x, goal_y, goal_i, goal_j):
    """(m, m) distances: inf but on the border (nothing is known beyond it, so the straight line to
    the goal counts) and in the goal's own cell (``goal_i < 0``: the goal is off the map)."""
    dist = np.full((m, m), np.inf)
    for i in range(m):
        for j in range(m):
            if i == 0 or j == 0 or i == m - 1 or j == m - 1 or (i == goal_i and j == goal_j):
                dist[i, j] = math.hypot(origin + j * cell - goal_x, origin + i * cell - goal_y)
    return dist


@numba.njit(cache=True)
def _sweep_wavefront(factor, dist, cell, max_rounds):
    """Relax ``dist`` (seeded, inf elsewhere) to path lengths over 8-connected cells, in place.

    A move between neighbours costs its length times the mean of the two cells' factors. Raster
    passes forward then backward, repeated until nothing changes (a chamfer transform with weights).
    """
    n_r, n_c = factor.shape
    diag = math.sqrt(2.0) * cell
    for _ in range(max_rounds):
        changed = False
        for sign in (1, -1):
            r_range = range(n_r) if sign == 1 else range(n_r - 1, -1, -1)
            for r in r_range:
                c_range = range(n_c) if sign == 1 else range(n_c - 1, -1, -1)
                for c in c_range:
                    best = dist[r, c]
                    f = factor[r, c]
                    for dr, dc, length in ((0, -1, cell), (-1, -1, diag), (-1, 0, cell), (-1, 1, diag)):
                        rr, cc = r + sign * dr, c + sign * dc
                        if 0 <= rr < n_r and 0 <= cc < n_c:
                            v = dist[rr, cc] + length * 0.5 * (f + factor[rr, cc])
                            if v < best:
                                best = v
                    if best < dist[r, c]:
                        dist[r, c] = best
                        changed = True
        if not changed:
            return


@numba.njit(cache=True)
def _coarse_factors(grid, obstacles, lut, forbidden, person_factor, k, m):
    """Mean of ``lut[grid]`` over k x k blocks of an (m k)-padded grid (padding cells count as factor 1), where
    a cell forbidden in ``grid`` but not in ``obstacles`` (a person's alone) costs ``person_factor`` or what the
    obstacles alone make it cost, whichever is more (``obstacles`` = ``grid``: no cell is a person's alone)."""
    n = grid.shape[0]
    out = np.empty((m, m))
    for bi in range(m):
        for bj in range(m):
            total = 0.0
            for i in range(bi * k, bi * k + k):
                for j in range(bj * k, bj * k + k):
                    if i < n and j < n:
                        c = grid[i, j]
                        o = obstacles[i, j]
                        total += max(person_factor, lut[o]) if c >= forbidden and o < forbidden else lut[c]
                    else:
                        total += 1.0
            out[bi, bj] = total / (k * k)
    return out


@numba.njit(cache=True)
def _bilinear(nav, cell, origin, x, y):
    m = nav.shape[0]
    u = min(max((x - origin) / cell, 0.0), m - 1.0)
    w = min(max((y - origin) / cell, 0.0), m - 1.0)
    j0 = min(int(u), m - 2)
    i0 = min(int(w), m - 2)
    fu, fw = u - j0, w - i0
    return ((1 - fw) * ((1 - fu) * nav[i0, j0] + fu * nav[i0, j0 + 1])
            + fw * ((1 - fu) * nav[i0 + 1, j0] + fu * nav[i0 + 1, j0 + 1]))


@numba.njit(cache=True)
def _score_arcs(v, w, times, grid, clearance, half, resolution, cap, forbidden, nav, nav_cell, nav_origin,
                goal_x, goal_y, weights, max_speed, horizon, xy, comfort, comfort_weight):
    """Roll out every (v, omega) arc into ``xy`` (K, T, 2) and score it (see the module docstring).

    ``comfort``: the costmap's comfort-space costs (same shape as ``grid``), or any array of another shape for
    none; the arc loses ``comfort_weight`` times their mean over its poses, per 252.

    Returns (score, admissible, worst clearance, end clearance), each (K,). Off the map a pose costs
    0 and has clearance ``cap``.
    """
    n = grid.shape[0]
    n_arcs, n_times = xy.shape[0], xy.shape[1]
    score = np.empty(n_arcs)
    admissible = np.ones(n_arcs, dtype=np.bool_)
    worst = np.empty(n_arcs)
    end_clearance = np.empty(n_arcs)
    nav_start = _bilinear(nav, nav_cell, nav_origin, 0.0, 0.0)
    has_comfort = comfort.shape[0] == n and comfort.shape[1] == grid.shape[1] and comfort_weight != 0.0
    for a in range(n_arcs):
        low = cap
        e = cap
        inside = 0.0
        x = y = 0.0
        for t in range(n_times):
            if abs(w[a]) < 1e-9:
                x = v[a] * times[t]
                y = 0.5 * v[a] * w[a] * times[t] * times[t]
            else:
                theta = w[a] * times[t]
                x = v[a] * math.sin(theta) / w[a]
                y = v[a] * (1.0 - math.cos(theta)) / w[a]
            xy[a, t, 0] = x
            xy[a, t, 1] = y
            col = int(math.floor(x / resolution + 0.5)) + half
            row = int(math.floor(y / resolution + 0.5)) + half
            if 0 <= row < n and 0 <= col < n:
                if grid[row, col] >= forbidden:
                    admissible[a] = False
                e = clearance[row, col]
                if has_comfort:
                    inside += comfort[row, col]
            else:
                e = cap
            low = min(low, e)
        worst[a] = low
        end_clearance[a] = e
        dx, dy = goal_x - x, goal_y - y
        if math.hypot(dx, dy) > 1e-6:
            angle = math.atan2(dy, dx) - w[a] * times[n_times - 1]
            angle = abs((angle + math.pi) % (2 * math.pi) - math.pi)
            heading = 1.0 - angle / math.pi
        else:
            heading = 1.0
        progress = (nav_start - _bilinear(nav, nav_cell, nav_origin, x, y)) / (max_speed * horizon)
        clear = min(max(low / cap, 0.0), 1.0)
        score[a] = (weights[0] * heading + weights[1] * progress + weights[2] * clear
                    + weights[3] * v[a] / max_speed)
        if has_comfort:
            score[a] -= comfort_weight * inside / (252.0 * n_times)
    return score, admissible, worst, end_clearance


def rollout(v: np.ndarray, omega: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Poses (K, T, 3) = x, y, theta of constant (v, omega) unicycle arcs from the origin at ``times``."""
    v = np.asarray(v, dtype=np.float64)[:, None]
    w = np.asarray(omega, dtype=np.float64)[:, None]
    t = np.asarray(times, dtype=np.float64)[None, :]
    theta = w * t
    straight = np.abs(w) < 1e-9
    w_safe = np.where(straight, 1.0, w)
    x = np.where(straight, v * t, v * np.sin(theta) / w_safe)
    y = np.where(straight, 0.5 * v * w * t * t, v * (1.0 - np.cos(theta)) / w_safe)
    return np.stack([x, y, theta], axis=-1)


_NO_COMFORT = np.zeros((0, 0), dtype=np.uint8)


class DWAPlanner:
    """``plan(costmap, goal, velocity)`` -> ((v, omega), PlanInfo)."""

    def __init__(self, config: DWAConfig | None = None):
        self.config = DWAConfig() if config is None else config
        cfg = self.config
        self.times = cfg.time_step * np.arange(1, cfg.n_poses + 1)
        self._factor_lut: tuple[int, np.ndarray] | None = None
        self._weights = np.array([cfg.heading_weight, cfg.progress_weight, cfg.clearance_weight, cfg.speed_weight])
        self._window_cache: tuple[tuple[float, float, float, float], np.ndarray] | None = None

    def _cell_factors(self, forbidden: int) -> np.ndarray:
        """Per-cost path-cost factor (256,), cached."""
        if self._factor_lut is None or self._factor_lut[0] != forbidden:
            cfg = self.config
            cost = np.arange(256, dtype=np.float64)
            lut = 1.0 + cfg.band_weight * np.minimum(cost, 252) / 252
            lut[forbidden:] = cfg.blocked_factor
            self._factor_lut = (forbidden, lut)
        return self._factor_lut[1]

    def wavefront_grid(self, costmap: Costmap) -> tuple[int, float, float]:
        """(m, cell, origin) of the navigation function's grid over ``costmap``: m x m cells of ``cell`` m, the
        centre of cell (0, 0) at robot-frame (``origin``, ``origin``); cell (I, J) is x = origin + J cell, y =
        origin + I cell."""
        k = self.config.wavefront_cells
        m = -(-costmap.grid.shape[0] // k)
        return m, k * costmap.resolution, ((k - 1) / 2 - costmap.half_cells) * costmap.resolution

    def navigation_function(self, costmap: Costmap, goal_xy: np.ndarray,
                            extra_factor: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Path lengths to the goal (m) on the wavefront grid, and the grid's cell size (m).

        Wavefront cell (I, J) covers costmap cells [k I, k I + k) x [k J, k J + k), k = ``wavefront_cells``
        (the map is padded with free cells to a multiple of k); its factor is the mean over them.
        ``extra_factor`` (m, m) >= 0, optional: added to each cell's factor (a policy's own path costs, such as
        the passing side of ``DWAPolicy``).
        """
        k = self.config.wavefront_cells
        m, cell, origin = self.wavefront_grid(costmap)
        cfg = self.config
        lut = self._cell_factors(cfg.forbidden_cost)
        apart = costmap.obstacles is not None and cfg.prices_people_apart
        factor = _coarse_factors(costmap.grid, costmap.obstacles if apart else costmap.grid, lut, cfg.forbidden_cost,
                                 cfg.person_factor, k, m)
        if extra_factor is not None:
            extra = np.asarray(extra_factor, dtype=np.float64)
            if extra.shape != (m, m):
                raise ValueError(f"extra_factor must be an ({m}, {m}) array (the wavefront grid), got shape "
                                 f"{extra.shape}")
            if not (np.all(np.isfinite(extra)) and extra.min() >= 0):
                raise ValueError(f"extra_factor must be finite and >= 0, got values from {extra.min()!r} to "
                                 f"{extra.max()!r}")
            factor += extra
        row, col = costmap.world_to_cell(goal_xy)
        goal_cell = (int(row) // k, int(col) // k) if costmap.inside(row, col) else (-1, -1)
        dist = _seed_wavefront(m, origin, cell, float(goal_xy[0]), float(goal_xy[1]), goal_cell[0], goal_cell[1])
        _sweep_wavefront(factor, dist, cell, self.config.max_sweeps)
        return dist, cell

    def candidates(self, velocity: np.ndarray) -> np.ndarray:
        """The (K, 2) sampled (v, omega) pairs of the dynamic window around ``velocity``."""
        cfg = self.config
        v0, w0 = float(velocity[0]), float(velocity[1])
        dv, dw = cfg.max_accel * cfg.control_period, cfg.max_yaw_accel * cfg.control_period
        bounds = (min(max(v0 - dv, cfg.min_speed), cfg.max_speed), min(max(v0 + dv, cfg.min_speed), cfg.max_speed),
                  min(max(w0 - dw, -cfg.max_yaw_rate), cfg.max_yaw_rate),
                  min(max(w0 + dw, -cfg.max_yaw_rate), cfg.max_yaw_rate))
        if self._window_cache is None or self._window_cache[0] != bounds:  # the window is often the whole range
            v = _samples(bounds[0], bounds[1], cfg.n_speeds)
            w = _samples(bounds[2], bounds[3], cfg.n_yaw_rates)
            vv, ww = np.meshgrid(v, w, indexing="ij")
            self._window_cache = (bounds, np.stack([vv.ravel(), ww.ravel()], axis=-1))
        return self._window_cache[1].copy()

    def plan(self, costmap: Costmap, goal: np.ndarray, velocity: np.ndarray,
             extra_factor: np.ndarray | None = None) -> tuple[np.ndarray, PlanInfo]:
        """Pick (v, omega) toward ``goal`` = (distance m, bearing rad) given the measured (v, omega);
        ``extra_factor``: see :meth:`navigation_function`."""
        cfg = self.config
        g = np.asarray(goal, dtype=np.float64)
        vel = np.asarray(velocity, dtype=np.float64)
        if g.shape != (2,) or not np.all(np.isfinite(g)) or g[0] < 0:
            raise ValueError(f"goal must be a finite (distance >= 0, bearing) pair, got {goal!r}")
        if vel.shape != (2,) or not np.all(np.isfinite(vel)):
            raise ValueError(f"velocity must be a finite (v, omega) pair, got {velocity!r}")
        if costmap.clearance_cap <= 0:
            raise ValueError(f"costmap.clearance_cap must be > 0, got {costmap.clearance_cap!r}")
        pairs = self.candidates(vel)
        goal_xy = g[0] * np.array([math.cos(g[1]), math.sin(g[1])])
        nav, cell = self.navigation_function(costmap, goal_xy, extra_factor)
        nav_origin = self.wavefront_grid(costmap)[2]
        xy = np.empty((len(pairs), len(self.times), 2))
        score, admissible, worst, end_clearance = _score_arcs(
            pairs[:, 0], pairs[:, 1], self.times, costmap.grid, costmap.clearance, costmap.half_cells,
            costmap.resolution, costmap.clearance_cap, cfg.forbidden_cost, nav, cell, nav_origin,
            goal_xy[0], goal_xy[1], self._weights, cfg.max_speed, self.times[-1], xy,
            _NO_COMFORT if costmap.comfort is None else costmap.comfort, float(cfg.comfort_weight))

        if admissible.any():
            mode = "track"
            scores = np.where(admissible, score, -np.inf)
            best = int(np.argmax(scores))
        else:
            # Already inside a forbidden region (a person stepped close): take the arc that ends
            # farthest out while going least deep on the way (turning on the spot alone would not
            # leave), ties broken by the usual score.
            mode = "escape"
            scores = np.full(len(pairs), -np.inf)
            escape = worst + end_clearance + 1e-3 * score
            best = int(np.argmax(escape))
        command = pairs[best].copy()
        if g[0] <= cfg.arrival_distance:
            mode = "arrived"
            command = np.zeros(2)
        info = PlanInfo(velocity=command, trajectory=xy[best], candidates=xy, candidate_velocities=pairs,
                        scores=scores, admissible=admissible, mode=mode)
        return command, info
