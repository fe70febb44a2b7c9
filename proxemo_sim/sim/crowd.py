"""Crowd motion by the Helbing-Molnar social force model, stepped by numba kernels (``_crowd_kernels``).

Model (Helbing & Molnar 1995, "Social force model for pedestrian dynamics", Phys. Rev. E 51, 4282),
per pedestrian a with position x_a, velocity v_a, desired speed v0_a and desired direction e_a (unit
vector to its current waypoint):

    dv_a/dt = (v0_a e_a - v_a) / tau  +  sum_b w_ab f_ab  +  sum_B f_aB

- f_ab, pedestrian b (and the robot) acting on a: the elliptical potential V(b) = V0 exp(-b / sigma),
  where 2 b = sqrt((|r| + |r - s_b e_b|)^2 - s_b^2), r = x_a - x_b and s_b e_b = v_b * lookahead (the
  step b is about to take). f_ab = -grad_r V has the closed form
  (V0 / sigma) exp(-b / sigma) (|r| + |q|) (r/|r| + q/|q|) / (4 b), q = r - v_b * lookahead.
- w_ab, anisotropy: 1 when b is within a's field of view (200 deg around e_a), else 0.5. **Decision**:
  "within view" is judged on the direction from a to b; H-M judge it on the force direction, which for
  the elliptical potential differs from it only slightly.
- f_aB, walls and cylinders: U(d) = U0 exp(-d / R), d the distance from x_a to the nearest point of the
  wall segment or of the cylinder's surface. This is the same closed form as f_ab with v_b = 0 and b
  measured to that nearest point, and the code evaluates both in one pass over all "partners".
- Robot: an agent with its own velocity and radius, seen by the pedestrians marked aware of it (the
  others ignore it entirely). **Decision**: its potential is the pedestrian one shifted outward by
  its radius, V0 exp(-(b - r_robot) / sigma), b taken from the robot's centre (so at rest b - r_robot
  is the distance to its surface).
- Speed cap: |v_a| <= v_max_a = 1.3 v0_a.

Parameters (REFERENCE section 7; sources: Helbing & Molnar 1995 for everything but the body radius):

| name                 | value | unit   | meaning                                                       |
|----------------------|-------|--------|---------------------------------------------------------------|
| tau                  | 0.5   | s      | relaxation time of the driving term                           |
| ped_strength (V0)    | 2.1   | m^2/s^2| pedestrian potential strength                                  |
| ped_range (sigma)    | 0.3   | m      | pedestrian potential range                                     |
| lookahead (Delta t)  | 2.0   | s      | step time of the elliptical potential, s_b = v_b Delta t (*)   |
| wall_strength (U0)   | 10.0  | m^2/s^2| wall/obstacle potential strength                               |
| wall_range (R)       | 0.2   | m      | wall/obstacle potential range                                  |
| fov_deg              | 200   | deg    | field of view                                                  |
| out_of_view_weight   | 0.5   | -      | weight of forces from behind                                   |
| max_speed_factor     | 1.3   | -      | v_max = 1.3 v0                                                 |
| radius               | 0.25  | m      | body radius for the hard wall constraint (implementations use  |
|                      |       |        | about 0.35 m; 0.25 m is our shoulder half-width)               |
| min_center_distance  | 0.3   | m      | hard floor on pedestrian centre distances                      |

(*) **Decision**: REFERENCE section 7 does not list H-M's step time Delta t; we take 2 s, the value
used with their elliptical potential. ``lookahead = 0`` turns it into the circular potential.

Desired speeds come from the caller (the scenario draws them per emotion; H-M: N(1.34, 0.26) m/s).

**Why Helbing-Molnar and not Moussaid 2009**: REFERENCE section 7 gives H-M's full parameter set
(Moussaid's A is only "about 4.5" and its B, the interaction range, is missing), and H-M's forces are
closed-form exponentials, one short loop body per pair of pedestrian and partner; Moussaid's model
needs per-pair interaction frames and angular terms for the same job.

Hard guarantees (geometric projections, not forces; see ``crowd_constraints``): at the end of every
substep, no pedestrian centre is within ``radius`` of a wall segment or of a cylinder's surface, no
step crossed a segment or passed through a cylinder, and no two centres are closer than
``min_center_distance``. How: each substep ends by measuring the distances from every pedestrian to
every partner at the new positions (the same geometry the next substep's forces use, so the check
costs one comparison per pair). Substeps are short enough that nobody moves 1.9 body radii in one, so a
step that starts and ends clear of a wall cannot have crossed it. Only when a distance is short does
the projection run (pairs pushed apart, centres pushed out of obstacles on the side they came from,
the velocity component into the push cancelled); a pedestrian it cannot settle in a few rounds is
put back to its start of substep, at rest (counted in ``reverted_total``; rare in normal crowds).
The robot is not a hard constraint. Pedestrians aware of it see it as a pedestrian-like agent (V0, sigma,
its look-ahead). With ``robot_obstacle_strength > 0`` everyone also avoids it at short range as a solid
obstacle, a circular potential around its disc (SocialNavEnv's v4: the walls' U0 and R); without it
(v0-v3's crowd) the unaware walk through its position, and the aware, whose elliptical potential is weak
for a robot moving away from them, walk into it from behind when faster. The simulator's physics decides
what a contact does.

Walls: the model's borders push from their nearest point. A wall here is a box outlined by four segments;
with ``wall_force = "nearest"`` only its nearest segment pushes ("faces", v0-v3: every segment, so corners
pushed twice).

Velocities: the returned velocity is the model's (capped) velocity; after a projection the
displacement of that substep differs from velocity * dt by the push.

Integration: semi-implicit Euler (velocity first, then position with the new velocity), with
max(substeps, ceil(dt / max_substep), ceil(v_max dt / (1.9 radius))) substeps per call: one at the
control period 0.1 s for walking speeds. One substep of 0.1 s is stable: the stiffest term, the wall
force at contact, has U0/R^2 = 250 s^-2, so omega dt = 1.6 < 2.

Implementation: the substep (directions, forces, integration, speed cap, the exact clearance check
and the projection) runs in numba kernels over preallocated buffers (``_crowd_kernels``); this class
validates, sets up the buffers and hands out views of them. The kernels reproduce the original
vectorised-numpy implementation (commit 07bff4a) bit for bit on the project's x86-64 AVX2/FMA
machines, by repeating numpy's floating-point operations one for one (``_crowd_kernels`` says
how); ``tests/test_crowd_kernels.py`` checks it against outputs recorded from that
implementation. 10-12 us per 0.1 s step for 10 pedestrians, was 84-93 us in numpy
(``crowd_benchmarks``).

All 2D quantities are stored as complex numbers x + iy, and the (N, 2) float arrays the caller sees
are views of the same memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numba
import numpy as np

from proxemo_sim.sim import _crowd_kernels as kernels
from proxemo_sim.sim import crowd_constraints
from proxemo_sim.sim.crowd_constraints import Obstacles

# Stand-ins for "no interaction": added to a pedestrian's distance to itself, and the floor of
# distances that are divided by. The kernels also floor 2b in the elliptical potential at 0.1 m:
# 2b -> 0 on the segment between a partner and its look-ahead point, where the closed-form gradient
# is 0/0 (its limit is finite). The floor keeps it finite in a thin band about that segment
# (b >= 5 cm), where it slightly underestimates the force.
_FAR = kernels.FAR
_TINY = kernels.TINY
_INF = math.inf
# A substep moves nobody further than this many body radii (must stay below 2; see step()).
_MAX_MOVE_RADII = crowd_constraints.NO_CROSSING_RADII


WALL_FORCES = ("nearest", "faces")


@dataclass(frozen=True)
class SocialForceConfig:
    """Tunables of the social force crowd; defaults from REFERENCE section 7 (Helbing & Molnar 1995)."""

    tau: float = 0.5  # s, relaxation time of the driving term
    ped_strength: float = 2.1  # m^2/s^2, V0 of the pedestrian potential
    ped_range: float = 0.3  # m, sigma of the pedestrian potential
    lookahead: float = 2.0  # s, Delta t in s_b = v_b Delta t of the elliptical potential
    wall_strength: float = 10.0  # m^2/s^2, U0 of the wall and cylinder potential
    wall_range: float = 0.2  # m, R of the wall and cylinder potential
    robot_strength: float = 2.1  # m^2/s^2, V0 for the robot (a pedestrian-like agent by default)
    robot_range: float = 0.3  # m, sigma for the robot
    # The robot as a solid obstacle, avoided at short range by everyone, whether they have noticed it or
    # not (a circular potential around its disc, added to the social one of the aware): 0 = off, the unaware
    # walk through it (v0-v3's crowd); SocialNavEnv's v4 gives it the walls' U0 and R.
    robot_obstacle_strength: float = 0.0  # m^2/s^2
    robot_obstacle_range: float = 0.2  # m
    # "nearest": a wall (a box outline of segments) pushes from its nearest point, as the model's
    # borders do (SocialNavEnv's v4); "faces": every segment pushes, so a wall's corners push twice (v0-v3).
    # These defaults are the crowd of v0-v3 (the recorded reference); the env's v4 opts in to both changes.
    wall_force: str = "faces"
    fov_deg: float = 200.0  # deg, field of view around the desired direction
    out_of_view_weight: float = 0.5  # weight of pedestrian and robot forces from outside the view
    max_speed_factor: float = 1.3  # v_max = factor * v0
    radius: float = 0.25  # m, body radius: hard clearance from walls and cylinder surfaces
    min_center_distance: float = 0.3  # m, hard floor on the distance of two pedestrian centres
    waypoint_tolerance: float = 0.4  # m, a waypoint counts as reached within this distance
    substeps: int = 1  # force/integration substeps per ``step`` call (at least)
    max_substep: float = 0.1  # s, longest substep: step(dt) uses max(substeps, ceil(dt / max_substep))
    projection_iterations: int = 8  # rounds of the hard-constraint projection before the fallback

    def __post_init__(self) -> None:
        if self.wall_force not in WALL_FORCES:
            raise ValueError(f"SocialForceConfig.wall_force must be one of {WALL_FORCES}, got {self.wall_force!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "wall_force":
                continue
            if f.name in ("substeps", "projection_iterations"):
                if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                    raise ValueError(f"SocialForceConfig.{f.name} must be an int >= 1, got {value!r}")
                continue
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"SocialForceConfig.{f.name} must be a finite number, got {value!r}")
        positive = ("tau", "ped_range", "wall_range", "robot_range", "robot_obstacle_range", "max_speed_factor",
                    "radius", "waypoint_tolerance", "max_substep")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"SocialForceConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("ped_strength", "wall_strength", "robot_strength", "robot_obstacle_strength", "lookahead",
                     "min_center_distance"):
            if getattr(self, name) < 0:
                raise ValueError(f"SocialForceConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 < self.fov_deg <= 360.0:
            raise ValueError(f"SocialForceConfig.fov_deg must be in (0, 360], got {self.fov_deg!r}")
        if not 0.0 <= self.out_of_view_weight <= 1.0:
            raise ValueError(
                f"SocialForceConfig.out_of_view_weight must be in [0, 1], got {self.out_of_view_weight!r}"
            )


def _wall_runs(walls: np.ndarray | None, m: int, nearest: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per segment: the offset of its wall's first segment and its wall's segment count (all 1 unless
    ``nearest``)."""
    first, count = np.arange(m, dtype=np.int64), np.ones(m, dtype=np.int64)
    if walls is None:
        return first, count
    ids = np.asarray(walls)
    if ids.shape != (m,) or not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"walls must be ({m},) integers, one per segment, got {ids.dtype} {ids.shape}")
    if m == 0:
        return first, count
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    lengths = np.diff(np.r_[starts, m])
    if len(np.unique(ids)) != len(starts):
        raise ValueError("walls: the segments of one wall must be consecutive")
    if not nearest:
        return first, count
    return np.repeat(starts, lengths), np.repeat(lengths, lengths)


def _log_amplitude(strength: np.ndarray, rng: np.ndarray) -> np.ndarray:
    """log(V0 / (2 sigma)) per partner, -inf for a zero strength (no force). math.log, not np.log: numpy's
    AVX-512 log may round differently from libm, and the crowd should step the same on every x86-64 machine."""
    return np.array([math.log(x) if x > 0 else -math.inf for x in (strength / (2.0 * rng)).tolist()])


def _as_float_array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (None = any size), finite, or a clear ValueError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {_shape_text(shape)}: {exc}") from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        raise ValueError(f"{name} must have shape {_shape_text(shape)}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _shape_text(shape: tuple[int | None, ...]) -> str:
    inner = ", ".join("n" if s is None else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


def _complex(points: np.ndarray) -> np.ndarray:
    return points[..., 0] + 1j * points[..., 1]


def draw_awareness(rng: np.random.Generator, n: int, ignore_share: float) -> np.ndarray:
    """(n,) bool ``aware_of_robot``: round(ignore_share * n) pedestrians, drawn by ``rng``, ignore it."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not (isinstance(n, (int, np.integer)) and n >= 0):
        raise ValueError(f"n must be an int >= 0, got {n!r}")
    if not (isinstance(ignore_share, (int, float)) and 0.0 <= ignore_share <= 1.0):
        raise ValueError(f"ignore_share must be a number in [0, 1], got {ignore_share!r}")
    aware = np.ones(n, dtype=bool)
    aware[rng.permutation(n)[: round(ignore_share * n)]] = False
    return aware


class SocialForceCrowd:
    """N pedestrians walking waypoint lists among wall segments and cylinders, around a robot.

    ``step`` returns the positions and velocities as (N, 2) float64 **views** of the crowd's own
    buffers (read-only, updated in place by the next ``step``): copy them to keep them. ``reset``
    makes new buffers, so take the views again after it. ``positions``, ``velocities`` and
    ``reached`` are the same views; ``waypoint_index`` is a copy.

    Counters (since ``reset``): ``projection_count`` (substeps whose end needed the hard-constraint
    projection) and ``reverted_total`` (pedestrians its fallback put back to their start of substep).
    Deterministic: no randomness inside, same inputs give bit-identical outputs.
    """

    def __init__(self, config: SocialForceConfig, segments: np.ndarray, circles: np.ndarray,
                 walls: np.ndarray | None = None):
        """``walls``: (M,) ints, the wall (or box) each segment outlines, a wall's segments consecutive (as
        ``box_segments`` gives them); with ``config.wall_force == "nearest"`` a wall pushes once, from its
        nearest point. None: every segment is a wall of its own."""
        if not isinstance(config, SocialForceConfig):
            raise ValueError(f"config must be a SocialForceConfig, got {type(config).__name__}")
        self.config = config
        seg = _as_float_array("segments", segments, (None, 2, 2))
        circ = _as_float_array("circles", circles, (None, 3))
        seg_len = np.hypot(*(seg[:, 1] - seg[:, 0]).T)
        if (seg_len <= 0).any():
            bad = np.nonzero(seg_len <= 0)[0]
            raise ValueError(f"segments must have non-zero length; zero at rows {bad}")
        if (circ[:, 2] <= 0).any():
            bad = np.nonzero(circ[:, 2] <= 0)[0]
            raise ValueError(f"circles must have radius > 0 (column 2); bad rows {bad}")
        self.segments = seg.copy()
        self.circles = circ.copy()
        self._wall_runs = _wall_runs(walls, len(seg), config.wall_force == "nearest")
        self._obstacles = Obstacles.from_arrays(seg, circ)
        self._n = 0
        self._ready = False
        self._cached_h: float | None = None
        self._bundle: CrowdBundle | None = None

    # ------------------------------------------------------------------ set-up

    def reset(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        desired_speeds: np.ndarray,
        waypoints: list[np.ndarray],
        aware_of_robot: np.ndarray,
        loop: bool | np.ndarray = True,
    ) -> None:
        """Start a new episode. Initial positions must satisfy the hard guarantees (ValueError if not).

        Each pedestrian walks its waypoints in order (a waypoint counts as reached within
        ``waypoint_tolerance``); when it reaches the last one its ``reached`` flag is set, and if it
        loops it walks the list back again (ping-pong), else it stops there. Initial velocities above
        1.3 v0 are scaled down to it. The model steers straight at the current waypoint, so put
        waypoints round obstacles, in open space: a walker pressing into a wall settles about 0.6 m
        off it, and one aiming through a box stays stuck in front of it.
        """
        pos = _as_float_array("positions", positions, (None, 2))
        n = pos.shape[0]
        vel = _as_float_array("velocities", velocities, (n, 2))
        speeds = _as_float_array("desired_speeds", desired_speeds, (n,))
        if (speeds < 0).any():
            raise ValueError(f"desired_speeds must be >= 0; negative at indices {np.nonzero(speeds < 0)[0]}")
        if not isinstance(waypoints, (list, tuple)) or len(waypoints) != n:
            raise ValueError(f"waypoints must be a list of {n} arrays of shape (w, 2), one per pedestrian")
        wps = [_complex(_as_float_array(f"waypoints[{i}]", w, (None, 2))) for i, w in enumerate(waypoints)]
        for i, w in enumerate(wps):
            if w.size == 0:
                raise ValueError(f"waypoints[{i}] is empty: each pedestrian needs at least one waypoint")
        aware = np.asarray(aware_of_robot)
        if aware.shape != (n,) or aware.dtype != np.bool_:
            raise ValueError(
                f"aware_of_robot must be a bool array of shape ({n},), got {aware.dtype} {aware.shape}"
            )
        loops = np.asarray(loop)
        if loops.dtype != np.bool_ or loops.shape not in ((), (n,)):
            raise ValueError(
                f"loop must be a bool or a bool array of shape ({n},), got {loops.dtype} {loops.shape}"
            )
        self._check_initial(_complex(pos))

        obs = self._obstacles
        c = n + 1 + obs.seg_start.size + obs.circle_center.size  # pedestrians, robot, segments, cylinders
        self._n, self._c = n, c
        self._setup_buffers()
        self._setup_partners(pos, aware)
        self._setup_state(vel, speeds, wps, loops)
        self._ready = True
        kernels.geometry(*self._geometry_args)
        # Pedestrians starting within the tolerance of their first waypoint move on at once.
        self._advance_waypoints()
        kernels.directions(*self._kernel_args[:3])

    def _setup_buffers(self) -> None:
        """The flat buffers of the step kernel and the views of their blocks (see ``_crowd_kernels``)."""
        cfg, obs, n, c = self.config, self._obstacles, self._n, self._c
        m, k = obs.seg_start.size, obs.circle_center.size
        self._cbuf, self._fbuf, self._ibuf = kernels.make_buffers(n, c, m, k)
        for buf, names, offsets_at in ((self._cbuf, kernels.Z_BLOCKS, kernels.OFF_Z),
                                       (self._fbuf, kernels.F_BLOCKS, kernels.OFF_F),
                                       (self._ibuf, kernels.I_BLOCKS, kernels.OFF_I)):
            for index, name in enumerate(names):  # self._anchor, self._vel, ...: views of the blocks
                setattr(self, f"_{name}", kernels.block(buf, self._ibuf, offsets_at, index))
        self._ibuf[kernels.I_ITERATIONS] = cfg.projection_iterations
        # Per pair: the log amplitude of the substep, its out-of-view addend, the self-distance addend
        # and |r|; and r itself.
        self._pair_f = self._pair_f.reshape(4, n, c)
        self._pair_r = self._pair_r.reshape(n, c)
        self._reached = np.zeros(n, dtype=bool)
        self._waypoint_buf = np.zeros(1, dtype=np.complex128)
        self._kernel_args = (self._cbuf, self._fbuf, self._ibuf, self._reached, self._waypoint_buf)
        self._geometry_args = (self._cbuf, self._fbuf, self._ibuf, self._pair_f, self._pair_r)
        self._cached_h: float | None = None
        self._cached_dt: float | None = None
        self._substeps = 1
        self._robot_radius: float | None = None

    def _setup_partners(self, pos: np.ndarray, aware: np.ndarray) -> None:
        """Constants of the partners (pedestrians, the robot, segments, cylinders) of every pedestrian."""
        cfg, obs, n, c = self.config, self._obstacles, self._n, self._c
        m = obs.seg_start.size
        self._seg_start[:] = obs.seg_start
        self._seg_unit[:] = obs.seg_unit
        self._seg_length[:] = obs.seg_length
        self._wall_first[:], self._wall_len[:] = self._wall_runs
        self._circle_center[:] = obs.circle_center
        self._circle_radius[:] = obs.circle_radius

        # Partner geometry: anchor (position / segment start / cylinder centre), segment vector and
        # its projection factor conj(d)/|d|^2, distance offset (robot radius, cylinder radius).
        self._anchor[:n] = _complex(pos)
        self._anchor[n + 1:n + 1 + m] = obs.seg_start
        self._anchor[n + 1 + m:] = obs.circle_center
        self._segvec[n + 1:n + 1 + m] = obs.seg_unit * obs.seg_length
        self._proj[n + 1:n + 1 + m] = np.conj(obs.seg_unit) / obs.seg_length
        self._offset = np.zeros(c)
        self._offset[n + 1 + m:] = obs.circle_radius
        # Per-partner potential constants: magnitude = exp(log_amp + offset / range - 2b / (2 range))
        # * A / (2b), the offset (robot or cylinder radius) shifting the potential outward.
        strength = np.full(c, cfg.ped_strength)
        rng = np.full(c, cfg.ped_range)
        strength[n], rng[n] = cfg.robot_strength, cfg.robot_range
        strength[n + 1:], rng[n + 1:] = cfg.wall_strength, cfg.wall_range
        self._log_amp = _log_amplitude(strength, rng)
        self._half_inv[:] = 0.5 / rng
        self._inv_range = 1.0 / rng
        # Awareness of the robot enters the amplitude (log 0 = -inf: no force); out of view, pedestrian
        # and robot forces are scaled by out_of_view_weight (walls never are). The robot as a solid
        # obstacle (robot_obstacle_strength) is felt by everyone: _update_log_amplitude.
        self._log_amp_rows = np.broadcast_to(self._log_amp, (n, c)).copy()
        self._log_amp_rows[~aware, n] = -np.inf
        # Added to the log amplitude out of view (a weight of 0 becomes a negligible e^-700).
        self._pair_f[1, :, : n + 1] = math.log(max(cfg.out_of_view_weight, 1e-300))
        # Added to all distances: a pedestrian is infinitely far from itself (no force, no
        # constraint), and nothing is at distance 0 (a robot on top of a pedestrian gives no 0/0).
        self._pair_f[2] = _TINY
        self._pair_f[2, np.arange(n), np.arange(n)] = _FAR
        # Exact test of the hard guarantees on the distances of the end of a substep: a pair closer
        # than the minimum centre distance, or a centre within the body radius of an obstacle.
        thr = np.empty(c)
        thr[:n] = cfg.min_center_distance
        thr[n] = -np.inf  # the robot is no hard constraint
        thr[n + 1:] = self._offset[n + 1:] + cfg.radius
        self._thr[:] = thr + _TINY  # distances carry + _TINY too
        params = self._params
        # cos of the half field of view: b is in view when e_a . (x_b - x_a)/|.| >= cos(fov/2).
        params[kernels.P_VIEW_LIMIT] = -math.cos(math.radians(cfg.fov_deg) / 2.0)
        params[kernels.P_LOOKAHEAD] = cfg.lookahead
        params[kernels.P_RADIUS] = cfg.radius
        params[kernels.P_MIN_DIST] = cfg.min_center_distance

    def _setup_state(
        self, vel: np.ndarray, speeds: np.ndarray, wps: list[np.ndarray], loops: np.ndarray
    ) -> None:
        """Velocities, speeds and waypoint progress of the pedestrians, and the views handed out."""
        cfg, n = self.config, self._n
        self._vel[:n] = _complex(vel)  # pedestrians, then the robot
        self._v0 = speeds.copy()
        self._vmax[:] = cfg.max_speed_factor * speeds
        self._drive_speed[:] = speeds  # 0 once a non-looping pedestrian has arrived
        sp = np.abs(self._vel[:n])
        over = sp > self._vmax
        self._vel[:n][over] *= self._vmax[over] / sp[over]
        self._waypoints = wps
        self._set_waypoint_buffer()
        self._wp_index[:] = 0
        self._wp_step[:] = 1
        self._target[:] = np.array([w[0] for w in wps], dtype=np.complex128)
        self._loop[:] = np.broadcast_to(loops, (n,))
        self._tolerance[:] = cfg.waypoint_tolerance
        self._pos_view = self._anchor[:n].view(np.float64).reshape(n, 2)
        self._vel_view = self._vel[:n].view(np.float64).reshape(n, 2)
        self._reached_view = self._reached.view()
        self._e_view = self._e.view(np.float64).reshape(n, 2)
        for view in (self._pos_view, self._vel_view, self._reached_view, self._e_view):
            view.flags.writeable = False

    def _set_waypoint_buffer(self) -> None:
        """All waypoint lists in one array for the kernel (offsets and lengths in the int buffer)."""
        lengths = np.array([w.size for w in self._waypoints], dtype=np.int64)
        self._wp_len[:] = lengths
        self._wp_offset[:] = np.concatenate([[0], np.cumsum(lengths)[:-1]]) if lengths.size else lengths
        buf = np.concatenate(self._waypoints) if self._waypoints else np.zeros(0, dtype=np.complex128)
        self._waypoint_buf = buf.astype(np.complex128)
        self._kernel_args = (*self._kernel_args[:4], self._waypoint_buf)
        self._bundle = None
        self._step_kernel = kernels.entry_point(kernels.step, *self._kernel_args, 0.0, 0.0, 0.0, 0.0, 1)

    def invalid_starts(self, positions: np.ndarray) -> np.ndarray:
        """(N,) bool: which of these start positions break the hard guarantees (too close to another
        one, or within the body radius of a wall or cylinder). For spawners that resample."""
        pos = _complex(_as_float_array("positions", positions, (None, 2)))
        cfg = self.config
        return crowd_constraints.violations(pos, pos, self._obstacles, cfg.radius, cfg.min_center_distance)

    def _check_initial(self, pos: np.ndarray) -> None:
        """ValueError unless the initial positions satisfy the hard guarantees."""
        cfg = self.config
        bad = crowd_constraints.violations(pos, pos, self._obstacles, cfg.radius, cfg.min_center_distance)
        if bad.any():
            raise ValueError(
                "initial positions break the hard constraints "
                f"(centres >= {cfg.min_center_distance} m apart, "
                f">= {cfg.radius} m from walls and cylinder surfaces) for pedestrians {np.nonzero(bad)[0]}"
            )

    def set_waypoints(self, i: int, waypoints: np.ndarray) -> None:
        """Give pedestrian ``i`` a new waypoint list, walked from its first point; clears ``reached``."""
        self._require_ready()
        if not isinstance(i, (int, np.integer)) or not 0 <= i < self._n:
            raise ValueError(f"pedestrian index must be an int in [0, {self._n}), got {i!r}")
        w = _complex(_as_float_array("waypoints", waypoints, (None, 2)))
        if w.size == 0:
            raise ValueError("waypoints is empty: a pedestrian needs at least one waypoint")
        self._waypoints[i] = w
        self._set_waypoint_buffer()
        self._wp_index[i] = 0
        self._wp_step[i] = 1
        self._target[i] = w[0]
        self._reached[i] = False
        self._drive_speed[i] = self._v0[i]
        self._tolerance[i] = self.config.waypoint_tolerance
        self._update_drive()
        self._advance_waypoints()

    def _require_ready(self) -> None:
        if not self._ready:
            raise RuntimeError("SocialForceCrowd: call reset() before using the crowd")

    # ------------------------------------------------------------------ views

    @property
    def positions(self) -> np.ndarray:
        self._require_ready()
        return self._pos_view

    @property
    def velocities(self) -> np.ndarray:
        self._require_ready()
        return self._vel_view

    @property
    def reached(self) -> np.ndarray:
        self._require_ready()
        return self._reached_view

    @property
    def desired_directions(self) -> np.ndarray:
        """(N, 2) unit vectors toward the current waypoints, as of the last step (a read-only view;
        a heading for pedestrians standing still)."""
        self._require_ready()
        return self._e_view

    @property
    def waypoint_index(self) -> np.ndarray:
        """(N,) index of each pedestrian's current waypoint (a copy)."""
        self._require_ready()
        return self._wp_index.copy()

    # ------------------------------------------------------------------ stepping

    @property
    def projection_count(self) -> int:
        """Substeps (and :meth:`displace` calls) whose end needed the hard-constraint projection (since reset)."""
        self._require_ready()
        return int(self._ibuf[kernels.I_PROJECTIONS])

    @property
    def reverted_total(self) -> int:
        """Pedestrians the projection's fallback put back to their start of substep or of a :meth:`displace`
        (since reset)."""
        self._require_ready()
        return int(self._ibuf[kernels.I_REVERTED])

    # ------------------------------------------------------------------ stepping

    def _advance_waypoints(self) -> None:
        """Distances to the current waypoints; moves arrived pedestrians on to their next waypoint."""
        kernels.advance_waypoints(self._cbuf, self._fbuf, self._ibuf, self._reached, self._waypoint_buf)

    def _update_drive(self) -> None:
        """Driving term factor h v0 / tau of the current substep."""
        if self._cached_h is not None:
            np.multiply(self._drive_speed, self._cached_h / self.config.tau, out=self._drive)

    def _set_step_length(self, dt: float) -> None:
        """Substeps for calls of length ``dt``: short enough that nobody moves 2 body radii in one
        (then a step that ends clear of every obstacle cannot have crossed one), and no longer than
        max_substep."""
        cfg = self.config
        fastest = float(self._vmax.max(initial=0.0))
        self._substeps = max(
            cfg.substeps,
            math.ceil(dt / cfg.max_substep - 1e-9),
            math.ceil(fastest * dt / (_MAX_MOVE_RADII * cfg.radius)),
        )
        self._cached_dt = dt
        self._set_substep_constants(dt / self._substeps)

    def _set_substep_constants(self, h: float) -> None:
        """Constants that depend on the substep length ``h``."""
        cfg, params = self.config, self._params
        self._cached_h = h
        params[kernels.P_H] = h
        params[kernels.P_DAMPING] = 1.0 - h / cfg.tau
        params[kernels.P_H_OVER_TAU] = h / cfg.tau
        params[kernels.P_HAS_H] = 1.0
        self._update_log_amplitude()
        self._update_drive()

    def _update_log_amplitude(self) -> None:
        """Log amplitudes of the substep: forces come out multiplied by h, so log(h) joins them, and
        the offsets (robot radius, cylinder radii) shift the potentials outward."""
        shift = math.log(self._cached_h) + self._offset * self._inv_range
        np.add(self._log_amp_rows, shift, out=self._pair_f[0])
        cfg, params = self.config, self._params
        solid = -math.inf
        if cfg.robot_obstacle_strength > 0:
            solid = (math.log(cfg.robot_obstacle_strength / (2.0 * cfg.robot_obstacle_range))
                     + math.log(self._cached_h) + self._offset[self._n] / cfg.robot_obstacle_range)
        params[kernels.P_SOLID_LOG_AMP] = solid
        params[kernels.P_SOLID_HALF_INV] = 0.5 / cfg.robot_obstacle_range

    def step(
        self, dt: float, robot_pos: np.ndarray, robot_vel: np.ndarray, robot_radius: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance the crowd by ``dt`` seconds; returns (positions, velocities) as read-only (N, 2) views.

        The robot (position, velocity, radius) is taken as constant over the call.
        """
        if not self._ready:
            self._require_ready()
        if type(dt) is not float or not 0.0 < dt < _INF:  # the usual case skips the general test
            if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
                raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        try:
            try:  # the usual case, (2,) arrays, fast; anything else as the general path below says
                rx, ry = robot_pos.tolist()
                vx, vy = robot_vel.tolist()
                rx, ry, vx, vy = float(rx), float(ry), float(vx), float(vy)
            except (AttributeError, TypeError, ValueError):
                if len(robot_pos) != 2 or len(robot_vel) != 2:
                    raise ValueError("wrong length") from None
                rx, ry = float(robot_pos[0]), float(robot_pos[1])
                vx, vy = float(robot_vel[0]), float(robot_vel[1])
            rr = float(robot_radius)
        except (TypeError, IndexError, ValueError) as exc:
            raise ValueError(
                f"robot_pos and robot_vel must be 2-vectors and robot_radius a number: {exc}"
            ) from None
        if not (math.isfinite(rx + ry + vx + vy + rr) and rr >= 0):
            raise ValueError(
                f"robot state must be finite with radius >= 0, got pos {robot_pos}, vel {robot_vel}, "
                f"radius {rr}"
            )
        if self._n == 0:
            return self._pos_view, self._vel_view
        self._ready_step(dt, rr)
        self._step_kernel(*self._kernel_args, rx, ry, vx, vy, self._substeps)
        return self._pos_view, self._vel_view

    def displace(self, moves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move the pedestrians by ``moves`` ((N, 2), m) outside a step (people pushed out of each other's
        bodies), under the hard guarantees: where a move would take a centre too close to a wall, a cylinder
        or another centre, or is long enough to have crossed a wall, the crowd's projection settles it from the
        positions before, as after a substep (cancelling the velocity into its own correction; whoever crossed
        is put back, at rest). The move itself leaves velocities alone: people pushed apart keep walking as the
        social forces had them. Returns (positions, velocities) as :meth:`step`."""
        self._require_ready()
        moves = _as_float_array("moves", moves, (self._n, 2))
        kernels.displace(self._cbuf, self._fbuf, self._ibuf, np.ascontiguousarray(moves))
        return self._pos_view, self._vel_view

    def bundle(self, dt: float, robot_radius: float) -> CrowdBundle:
        """The crowd's state for :func:`crowd_step` inside a compiled loop (the World's control step):
        readies the step length and robot radius as :meth:`step` does. Valid until the next call or
        reset; the caller checks its own inputs."""
        if not self._ready:
            self._require_ready()
        self._ready_step(dt, float(robot_radius))
        bundle = self._bundle
        if bundle is None or bundle.waypoints is not self._waypoint_buf or bundle.substeps != self._substeps:
            bundle = self._bundle = CrowdBundle(*self._kernel_args, self._substeps)
        return bundle

    def _ready_step(self, dt: float, robot_radius: float) -> None:
        """Substep constants for calls of length ``dt`` and the robot's radius in the potentials,
        recomputed only when either changes."""
        if dt != self._cached_dt:
            self._set_step_length(float(dt))
        if robot_radius != self._robot_radius:
            self._robot_radius = robot_radius
            self._offset[self._n] = robot_radius
            self._update_log_amplitude()

    @staticmethod
    def box_segments(center_xy: np.ndarray, size_xy: np.ndarray, yaw: float) -> np.ndarray:
        """(4, 2, 2) outline segments of a box with full side lengths ``size_xy``, rotated by ``yaw``.

        Corners go counter-clockwise; segment i joins corner i to corner i + 1. (MuJoCo box geoms
        give half-sizes: pass twice those.)
        """
        c = _as_float_array("center_xy", center_xy, (2,))
        s = _as_float_array("size_xy", size_xy, (2,))
        if (s <= 0).any():
            raise ValueError(f"size_xy must be > 0, got {s}")
        if not math.isfinite(float(yaw)):
            raise ValueError(f"yaw must be finite, got {yaw!r}")
        hx, hy = s / 2.0
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        cy, sy = math.cos(yaw), math.sin(yaw)
        rot = np.array([[cy, -sy], [sy, cy]])
        corners = local @ rot.T + c
        return np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)


class CrowdBundle(NamedTuple):
    """The social force model's state, by name: its packed buffers (``_crowd_kernels`` names their blocks)."""

    cbuf: np.ndarray  # complex blocks: positions (anchor), velocities, forces, ...
    fbuf: np.ndarray  # float blocks
    ibuf: np.ndarray  # int blocks, and the offsets of every block
    reached: np.ndarray  # (N,) bool: at the final goal
    waypoints: np.ndarray  # every route's points, concatenated (complex)
    substeps: int  # model substeps per control step


@numba.njit(cache=True)
def crowd_positions(crowd, positions, velocities):
    """The crowd's (N, 2) positions and velocities now, copied out of its buffers."""
    anchor = kernels._zb(crowd.cbuf, crowd.ibuf, kernels.Z_ANCHOR)
    vel = kernels._zb(crowd.cbuf, crowd.ibuf, kernels.Z_VEL)
    for i in range(positions.shape[0]):
        positions[i, 0], positions[i, 1] = anchor[i].real, anchor[i].imag
        velocities[i, 0], velocities[i, 1] = vel[i].real, vel[i].imag


@numba.njit(cache=True)
def crowd_displace(crowd, moves, positions, velocities):
    """Move the pedestrians by ``moves`` (N, 2) between steps, as far as the hard guarantees allow (walls and
    the centre floor; :meth:`SocialForceCrowd.displace`); the positions and velocities after it into
    ``positions`` and ``velocities``."""
    kernels.displace(crowd.cbuf, crowd.fbuf, crowd.ibuf, moves)
    crowd_positions(crowd, positions, velocities)


@numba.njit(cache=True)
def crowd_step(crowd, robot_x, robot_y, robot_vx, robot_vy, positions, velocities):
    """The crowd's hook before each control step: the social forces over one step (:meth:`SocialForceCrowd.step`)
    seeing the robot at (``robot_x``, ``robot_y``) moving at (``robot_vx``, ``robot_vy``); the new positions
    and velocities into ``positions`` and ``velocities`` (N, 2)."""
    kernels.step(crowd.cbuf, crowd.fbuf, crowd.ibuf, crowd.reached, crowd.waypoints, robot_x, robot_y, robot_vx,
                 robot_vy, crowd.substeps)
    crowd_positions(crowd, positions, velocities)
