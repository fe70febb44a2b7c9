"""Dynamic Window policies for ``SocialNav``, with stable-baselines3's ``predict``.

| name          | pedestrians in the costmap                                                     |
|---------------|--------------------------------------------------------------------------------|
| ``dwa``       | none: every lidar point, people included, gets the plain footprint inflation    |
| ``dwa-fixed`` | every person the same comfort space: the population mean of the scene's crowd   |
| ``dwa-fixed-1m`` | every person the same 1.0 m comfort space (``dwa-fixed`` before session 9)   |
| ``dwa-facing`` | the classifier's view group only: ``v_g`` times the mean of the four emotions' constants |
| ``dwa-proxemo`` | ProxEmo: comfort space from the classifier's probabilities in the observation |
| ``dwa-oracle``  | as dwa-proxemo, but the env runs ``classifier="oracle"``: true emotion and view, one-hot |

``dwa-fixed`` is the fair emotion-blind baseline: its radius is the mean of ProxEmo's true comfort space
``v_g c_emotion`` over the people the robot meets in that scene (``eval.population_comfort``, measured with
``dwa`` on seeds the evaluations do not use, stored in ``policies/population_comfort.json``), so that it
leaves about the same mean room as a planner that reads emotions and facing would with a perfect classifier
(about: both go through the same floor ``r_fixed`` below, which lifts small spaces alike).

``dwa-facing`` separates the two things ProxEmo reads: the view group scales a person's space by 1, 0.5 or 0,
the emotion's constant by 0.90-1.13 m, so most of what ``dwa-proxemo`` does differently from ``dwa-fixed`` may
come from facing alone; ``dwa-facing`` reads the same perceived view group and no emotion.

For the last five, a person's inflation radius is ``r_eff = max(c - dh_spread, 0.30)``
(:func:`proxemo_sim.fusion.proxemics.inflation_radius_from_spread`). ``dwa-fixed-1m``'s 1.0 m is about
the mean of the four comfort constants (0.986 m), i.e. what ProxEmo gives a front-facing walker of
unknown emotion, and inside Hall's personal zone (0.45-1.2 m): about twice the room ProxEmo gives on average.

The observation has no 4x4 table, only the two marginals, so the policy rebuilds the table as their
outer product ``E[j, g] = p_emotion[j] * p_group[g]`` (independence). Then ``m_j = p_emotion[j] *
max_g p_group[g]`` and ``c = v_g(g_hat) * sum_j c_j p_emotion[j]`` (the common factor cancels), with
``g_hat`` the arg-max of ``p_group``. A person whose probabilities are all zero (not classified yet)
gets ``c = 0``, hence ``r_eff = r_fixed``.

A tracked person's points are the beams ``beam_start..beam_end`` (inclusive) whose lidar point lies
within ``person_point_radius`` of the track's position: the range may hold a wall seen between the legs.

Motion: the costmap is a snapshot, and a walker closes in faster than the planner's horizon sees
(an angry walker head-on at 1.4 m/s plus the robot's 1 m/s). So the social modes (all but ``dwa``,
which treats people as any obstacle, as the paper's baseline) also sweep each walking person's
comfort space along their tracked ground velocity for ``prediction_horizon`` seconds (default 1.5 s;
0 gives the paper's static fusion): to the Minkowski sum of their points and the disc ``r_eff`` the
costmap adds the segment ``[centroid, centroid + v T]`` dilated alike (``build_costmap``'s sweep).
Measured on AngryApproach (the walker crosses first, then comes at the robot), seeds 0-9, minimum
clearance to the walker (m): ``dwa`` 0.34-0.84 (mean 0.51); ``dwa-proxemo`` static 0.30-0.85
(mean 0.54, larger than ``dwa`` in 8 of 10); with the sweep 0.38-0.86 (mean 0.62, larger in 10 of
10); no collision, every episode reached its goal.

Standoffs: where the robot and the people in its way wait for each other (seen in Doorway: the robot stops in
the door facing someone who wants to come through, who stops too, since everyone avoids the robot as a solid
obstacle), nobody moves until the episode ends. So a social mode that has kept the robot standing for
``patience`` seconds plans as plain ``dwa`` for ``bold_time`` seconds (people as obstacles, no comfort spaces
or sweeps): it goes, as a driver does whom the others wait for. ``bold_time = 0`` never does (before session
10). The clocks are the policy's recurrent state (``predict``'s ``state``, reset by ``episode_start``), one
pair per environment; a caller that passes no state gets a planner that never grows bold.

Open ways (off by default, ``open_width`` inf): the margin that keeps the robot out of a door's standoffs
(``CostmapConfig.hard_radius``, 0.30 m) also closes a 3 m corridor when an oncoming person and their comfort
space fill its middle, and the robot stands before them. With ``open_width`` set, the policy measures the way
toward the goal (:meth:`DWAPolicy.passage_width`: the narrowest gap between obstacle points, the tracked
people's beams left out, over the next 6 m) and, where it is at least that wide, plans with
``open_hard_radius`` and ``open_person_blocked_factor`` (``DWAConfig.person_blocked_factor``) instead. Measured
with ``scripts/planner_variants.py`` (``dwa-proxemo``, seeds 1000-1049; docs/NOTES.md, session 13): at 2.0 m
and a 0.15 m hard radius, Corridor intrusions 0.100 -> 0.068 and ShoppingStreet 0.074 -> 0.052 with Doorway's
success 0.90 -> 0.88, but Plaza 0.078 -> 0.089 (and one collision) and Crossing 0.081 -> 0.089: not the default.

Passing side (off by default, ``pass_side_cost`` 0): people walking toward each other keep to their right and pass
on the other's left, and move over early, long before their comfort spaces meet. With ``pass_side_cost`` set, each
tracked walker coming toward the robot (:meth:`DWAPolicy.passing_costs`) adds that much to the navigation
function's path cost per metre on their right, and less with the distance on their left, down to nothing
``pass_lane_width`` away, along their way from 1 m behind them to 1 m past its point nearest the robot; never while
the robot is bold, and with ``pass_min_width`` only where the way ahead is at least that wide (``passage_width``),
since a door leaves no side to choose. Measured with ``scripts/planner_variants.py`` (``dwa-proxemo``, cost 1.0,
min width 2.0 m, seeds 1000-1049; docs/NOTES.md, session 14), intrusions (success) without -> with it: Plaza 0.078
-> 0.064, SocialNav 0.088 -> 0.077, Crossing 0.081 -> 0.071 (0.86 -> 0.88), Doorway 0.178 -> 0.146 (0.90 -> 0.84),
but Corridor 0.100 -> 0.116 and ShoppingStreet 0.074 -> 0.078, where people come from ahead on both sides of the
robot (over 150 seeds there an earlier form of the rule gave 0.060 -> 0.080): not the default.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from proxemo_sim.envs.observations import PEDESTRIAN_FIELDS
from proxemo_sim.fusion.costmap import Costmap, CostmapConfig, build_costmap, scan_points
from proxemo_sim.fusion.proxemics import (
    COMFORT_BY_EMOTION,
    FIXED_INNER_SPACE,
    comfort_space,
    inflation_radius_from_spread,
)
from proxemo_sim.policies.dwa import DWAConfig, DWAPlanner, PlanInfo

_COL = {name: i for i, name in enumerate(PEDESTRIAN_FIELDS)}
_EMOTION_COLS = slice(_COL["p_happy"], _COL["p_neutral"] + 1)
_GROUP_COLS = slice(_COL["g0"], _COL["g3"] + 1)

MODES = ("dwa", "dwa-fixed", "dwa-facing", "dwa-proxemo", "dwa-oracle")  # what DWAPolicy does with people
POLICY_NAMES = ("dwa", "dwa-fixed", "dwa-fixed-1m", "dwa-facing", "dwa-proxemo", "dwa-oracle")  # make_policy's
MEAN_EMOTION_COMFORT = float(np.mean(COMFORT_BY_EMOTION))  # m: dwa-facing's constant, emotions equally likely
POPULATION_COMFORT_FILE = "population_comfort.json"  # under policies/: scene id -> measured radius
STANDING_SPEED = 0.05  # m/s: the robot counts as standing below this forward speed (standoffs)


def population_comfort(env_id: str) -> float:
    """The measured population-mean comfort radius (m) of scene ``env_id``'s crowd, for ``dwa-fixed``."""
    import json

    from proxemo_sim.paths import policy_dir

    path = policy_dir() / POPULATION_COMFORT_FILE
    try:
        table = json.loads(path.read_text())["scenes"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"cannot read the population-mean comfort radii from {path}: {exc}") from None
    entry = table.get(env_id) if isinstance(table, dict) else None
    radius = entry.get("comfort_radius") if isinstance(entry, dict) else None
    if entry is not None and not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius >= 0):
        raise ValueError(f"{path}: the population-mean comfort radius of {env_id!r} is {radius!r} (nobody came "
                         "within reach of the robot when it was measured?); expected a number >= 0 m")
    if entry is None:
        known = ", ".join(sorted(table)) if isinstance(table, dict) else "none"
        raise ValueError(f"no population-mean comfort radius for {env_id!r} in {path} (measured: {known}); "
                         "measure it with scripts/population_comfort.py, or use dwa-fixed-1m (1.0 m for everyone)")
    return float(radius)


class DWAPolicy:
    """A Dynamic Window planner over the proxemic costmap; ``predict`` returns normalised (v, omega)."""

    def __init__(self, mode: str = "dwa-proxemo", config: DWAConfig | None = None,
                 costmap: CostmapConfig | None = None, fixed_comfort: float = 1.0, max_linear_speed: float = 2.0,
                 max_angular_speed: float = 4.0, lidar_fov_deg: float = 270.0, lidar_max_range: float = 30.0,
                 r_fixed: float = FIXED_INNER_SPACE, person_point_radius: float = 0.6,
                 prediction_horizon: float = 1.5, min_walking_speed: float = 0.1, patience: float = 1.0,
                 bold_time: float = 10.0, open_width: float = math.inf, open_hard_radius: float | None = None,
                 open_person_blocked_factor: float | None = None, pass_side_cost: float = 0.0,
                 pass_lane_width: float = 2.0, pass_range: float = 8.0, pass_min_width: float = 0.0):
        if mode not in MODES:
            raise ValueError(f"unknown DWA policy mode {mode!r}; expected one of {', '.join(MODES)}")
        for name, value in (("fixed_comfort", fixed_comfort), ("max_linear_speed", max_linear_speed),
                            ("max_angular_speed", max_angular_speed), ("lidar_fov_deg", lidar_fov_deg),
                            ("lidar_max_range", lidar_max_range), ("r_fixed", r_fixed),
                            ("person_point_radius", person_point_radius), ("prediction_horizon", prediction_horizon),
                            ("min_walking_speed", min_walking_speed), ("patience", patience),
                            ("bold_time", bold_time), ("pass_side_cost", pass_side_cost),
                            ("pass_min_width", pass_min_width)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"DWAPolicy: {name} must be a finite number >= 0, got {value!r}")
        if max_linear_speed <= 0 or max_angular_speed <= 0 or lidar_max_range <= 0 or not 0 < lidar_fov_deg <= 360:
            raise ValueError("DWAPolicy needs max_linear_speed, max_angular_speed, lidar_max_range > 0 and "
                             f"0 < lidar_fov_deg <= 360, got {max_linear_speed}, {max_angular_speed}, "
                             f"{lidar_max_range}, {lidar_fov_deg}")
        self.mode = mode
        self.planner = DWAPlanner(config)
        # A person's comfort space is a cost that grows toward them, lethal only at the body and a margin
        # (CostmapConfig.comfort="graded"): in a corridor the planner passes as wide as the room allows
        # instead of freezing where a comfort space closes it (docs/results/README.md).
        self.costmap_config = CostmapConfig(comfort="graded") if costmap is None else costmap
        if self.planner.config.comfort_weight > 0 and self.costmap_config.comfort != "graded":
            raise ValueError("DWAPolicy: the planner's comfort_weight scores graded comfort costs, but the costmap's "
                             f"comfort is {self.costmap_config.comfort!r}; pass CostmapConfig(comfort='graded') or "
                             "comfort_weight=0")
        self.fixed_comfort = float(fixed_comfort)
        self.max_linear_speed = float(max_linear_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.lidar_fov_deg = float(lidar_fov_deg)
        self.lidar_max_range = float(lidar_max_range)
        self.r_fixed = float(r_fixed)
        self.person_point_radius = float(person_point_radius)
        self.prediction_horizon = float(prediction_horizon)
        self.min_walking_speed = float(min_walking_speed)
        self.patience = float(patience)
        self.bold_time = float(bold_time)
        self.bold = False  # planning as plain dwa in this call (a standoff; see the module docstring)
        # Open ways: where the way toward the goal is at least open_width wide between obstacle points (people
        # left out), as in a corridor with room to pass, the policy plans with a smaller hard margin and cheaper
        # people (the open_ settings); where it is narrower, as at a door, with the settings above.
        if not (isinstance(open_width, (int, float)) and open_width > 0 and not math.isnan(open_width)):
            raise ValueError(f"DWAPolicy: open_width must be a number of metres > 0 (inf: never), got {open_width!r}")
        self.open_width = float(open_width)
        self.open_costmap_config = self.costmap_config if open_hard_radius is None else replace(
            self.costmap_config, hard_radius=float(open_hard_radius))
        self.open_planner = self.planner if open_person_blocked_factor is None else DWAPlanner(replace(
            self.planner.config, person_blocked_factor=float(open_person_blocked_factor)))
        self.open_way = False  # this call planned with the open settings
        # Passing side (off by default, pass_side_cost 0): each walker coming toward the robot makes the way on their
        # right dearer in the navigation function, and the pass_lane_width on their left less so with the distance,
        # so that the robot moves over early and passes on their left, as people keeping to the right do.
        for name, value in (("pass_lane_width", pass_lane_width), ("pass_range", pass_range)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"DWAPolicy: {name} must be a finite number of metres > 0, got {value!r}")
        self.pass_side_cost = float(pass_side_cost)
        self.pass_lane_width = float(pass_lane_width)
        self.pass_range = float(pass_range)
        self.pass_min_width = float(pass_min_width)  # m: only where the way ahead is this wide (0: everywhere)
        self.passing = False  # this call planned with the passing side's costs
        self.last_plan: PlanInfo | None = None
        self.last_costmap: Costmap | None = None
        self._angles: np.ndarray | None = None

    def angles(self, n_beams: int) -> np.ndarray:
        """Beam angles (lidar frame): beam 0 at -fov/2, counter-clockwise, as the env's lidar."""
        if self._angles is None or len(self._angles) != n_beams:
            half = math.radians(self.lidar_fov_deg) / 2
            if self.lidar_fov_deg >= 360:
                self._angles = -half + np.arange(n_beams) * (2 * half / n_beams)
            else:
                self._angles = np.linspace(-half, half, n_beams)
        return self._angles

    def comfort(self, pedestrians: np.ndarray) -> np.ndarray:
        """Comfort space c (m) per row of a (K, 17) table, as this policy's mode sees people."""
        if self.mode == "dwa-fixed":
            return np.full(len(pedestrians), self.fixed_comfort)
        emotions = pedestrians[:, _EMOTION_COLS].astype(np.float64)
        groups = pedestrians[:, _GROUP_COLS].astype(np.float64)
        if np.any(emotions < 0) or np.any(groups < 0):
            raise ValueError("pedestrians: emotion and view-group probabilities must be >= 0")
        table = emotions[:, :, None] * groups[:, None, :]  # (K, 4, 4) outer product of the marginals
        known = table.max(axis=(1, 2)) > 0
        c = np.zeros(len(pedestrians))
        if self.mode == "dwa-facing":  # every emotion alike: the table's emotion rows replaced by their mean
            table = np.broadcast_to(table.sum(axis=1, keepdims=True), table.shape) / len(COMFORT_BY_EMOTION)
        if known.any():
            c[known] = comfort_space(table[known])
        return c

    def humans(self, ranges: np.ndarray, angles: np.ndarray, pedestrians: np.ndarray
               ) -> list[tuple[np.ndarray, float]]:
        """(beam indices, r_eff) of the tracked people, for :func:`build_costmap`; empty for ``dwa``."""
        if self.mode == "dwa" or self.bold or len(pedestrians) == 0:
            return []
        rows = pedestrians[pedestrians[:, _COL["valid"]] > 0.5]
        rows = rows[rows[:, _COL["beam_start"]] >= 0]
        if len(rows) == 0:
            return []
        n = len(ranges)
        start = rows[:, _COL["beam_start"]]
        end = rows[:, _COL["beam_end"]]
        if np.any(end < start) or np.any(end >= n) or np.any(start != np.round(start)) or np.any(end != np.round(end)):
            raise ValueError(f"pedestrians: beam_start..beam_end must be integer beam indices with start <= end < "
                             f"{n}, got {start.tolist()}..{end.tolist()}")
        r_eff = inflation_radius_from_spread(self.comfort(rows), rows[:, _COL["dh_spread"]].astype(np.float64),
                                             self.r_fixed)
        xy, _ = scan_points(ranges, angles, self.lidar_max_range)
        people = []
        for row, r in zip(rows, r_eff, strict=True):
            beams = np.arange(int(row[_COL["beam_start"]]), int(row[_COL["beam_end"]]) + 1)
            near = np.hypot(xy[beams, 0] - row[_COL["x"]], xy[beams, 1] - row[_COL["y"]]) <= self.person_point_radius
            sweep = self.predicted_sweep(row[_COL["vx"]], row[_COL["vy"]])
            people.append((beams[near], float(r)) if sweep is None else (beams[near], float(r), sweep))
        return people

    def passage_width(self, ranges: np.ndarray, angles: np.ndarray, humans: list, goal: np.ndarray,
                      lookahead: float = 6.0, step: float = 0.4, strip: float = 0.2) -> float:
        """The narrowest width (m) of the way toward ``goal`` = (distance, bearing) over the next ``lookahead`` m:
        at every ``step`` along the straight line, the gap between the nearest obstacle points left and right of
        it within ``strip`` m along the line. The tracked people's beams are left out, and a side with no point
        counts as the lidar's range, so what a person hides (a door frame behind them) reads as open; with the
        goal nearer than ``step`` nothing is measured and the way counts as open (2 x the lidar's range)."""
        xy, has_return = scan_points(ranges, angles, self.lidar_max_range)
        ordinary = has_return.copy()
        for person in humans:
            ordinary[person[0]] = False
        pts = xy[ordinary]
        distance, bearing = float(goal[0]), float(goal[1])
        u = np.array([math.cos(bearing), math.sin(bearing)])
        along, lateral = pts @ u, pts @ np.array([-u[1], u[0]])
        far = self.lidar_max_range
        narrowest = 2 * far
        for s in np.arange(step, min(distance, lookahead) + 1e-9, step):
            near = np.abs(along - s) <= strip
            left, right = lateral[near & (lateral > 0)], -lateral[near & (lateral < 0)]
            width = (left.min() if left.size else far) + (right.min() if right.size else far)
            narrowest = min(narrowest, width)
        return float(narrowest)

    def passing_costs(self, pedestrians: np.ndarray, m: int, cell: float, origin: float) -> np.ndarray | None:
        """The passing side's path costs (m, m) on the navigation function's grid (``DWAPlanner.wavefront_grid``),
        or None when nobody comes toward the robot.

        A tracked walker ahead of the robot (x > 0), walking (at least ``min_walking_speed`` x 3, and above 0),
        within ``pass_range``, whose walking direction is within 60 degrees of the line to the robot, is coming
        toward it (one catching up from behind is not). Along their way from 1 m behind them to 1 m past the point
        of it nearest the robot, a cell on their right costs ``pass_side_cost`` more, and a cell on their left less
        with its distance from their line, down to nothing ``pass_lane_width`` away."""
        rows = pedestrians[pedestrians[:, _COL["valid"]] > 0.5]
        extra = None
        axis = origin + cell * np.arange(m)
        gx, gy = np.meshgrid(axis, axis)  # gx[i, j] = x of column j, gy[i, j] = y of row i
        for row in rows:
            px, py, vx, vy = (float(row[_COL[k]]) for k in ("x", "y", "vx", "vy"))
            speed, distance = math.hypot(vx, vy), math.hypot(px, py)
            if speed <= 0 or speed < 3 * self.min_walking_speed or px <= 0 or distance > self.pass_range:
                continue
            ux, uy = vx / speed, vy / speed
            reach = -(ux * px + uy * py)  # how far along their way the robot is
            if reach / distance < 0.5:  # not walking toward the robot (within 60 degrees)
                continue
            along = (gx - px) * ux + (gy - py) * uy
            right = (gx - px) * uy - (gy - py) * ux  # > 0: on the walker's right
            weight = np.clip(1.0 + right / self.pass_lane_width, 0.0, 1.0)
            weight[(along < -1.0) | (along > reach + 1.0)] = 0.0
            extra = self.pass_side_cost * weight if extra is None else extra + self.pass_side_cost * weight
        return extra

    def predicted_sweep(self, vx: float, vy: float) -> np.ndarray | None:
        """Displacement (2,) of a walking person over ``prediction_horizon``; None if standing or disabled."""
        if self.prediction_horizon <= 0 or math.hypot(vx, vy) < self.min_walking_speed:
            return None
        return self.prediction_horizon * np.array([vx, vy], dtype=np.float64)

    def _act(self, lidar: np.ndarray, goal: np.ndarray, velocity: np.ndarray, pedestrians: np.ndarray | None
             ) -> np.ndarray:
        ranges = np.asarray(lidar, dtype=np.float64)
        if ranges.ndim != 1:
            raise ValueError(f"observation['lidar'] must be (n_beams,) per observation, got shape {ranges.shape}")
        angles = self.angles(len(ranges))
        if pedestrians is None:
            if self.mode != "dwa":
                raise ValueError(f"policy {self.mode!r} needs the 'pedestrians' observation; make the env with "
                                 "observations including 'pedestrians'")
            peds = np.zeros((0, len(PEDESTRIAN_FIELDS)))
        else:
            peds = np.asarray(pedestrians, dtype=np.float64)
            if peds.ndim != 2 or peds.shape[1] != len(PEDESTRIAN_FIELDS):
                raise ValueError(f"observation['pedestrians'] must be (K, {len(PEDESTRIAN_FIELDS)}) per observation "
                                 f"(columns {', '.join(PEDESTRIAN_FIELDS)}), got shape {peds.shape}")
            if not np.all(np.isfinite(peds)):
                raise ValueError("observation['pedestrians'] must be finite")
        humans = self.humans(ranges, angles, peds)
        goal = np.asarray(goal, dtype=np.float64)
        passing = self.pass_side_cost > 0 and self.mode != "dwa" and not self.bold
        width = self.passage_width(ranges, angles, humans, goal) if (
            humans and math.isfinite(self.open_width)) or (passing and self.pass_min_width > 0) else None
        self.open_way = bool(humans) and width is not None and width >= self.open_width
        planner, costmap_config = (self.open_planner, self.open_costmap_config) if self.open_way else (
            self.planner, self.costmap_config)
        settings = planner.config
        costmap = build_costmap(ranges, angles, humans, costmap_config, self.lidar_max_range,
                                keep_comfort=settings.comfort_weight > 0,
                                keep_obstacles=settings.prices_people_apart)
        extra = None
        if passing and (self.pass_min_width <= 0 or (width is not None and width >= self.pass_min_width)):
            extra = self.passing_costs(peds, *planner.wavefront_grid(costmap))
        self.passing = extra is not None
        command, plan = planner.plan(costmap, goal, np.asarray(velocity, dtype=np.float64), extra)
        self.last_costmap, self.last_plan = costmap, plan
        return np.clip(command / np.array([self.max_linear_speed, self.max_angular_speed]), -1, 1).astype(np.float32)

    def predict(self, observation: dict, state=None, episode_start=None, deterministic: bool = True):
        """(action, state): action (2,) or, for batched observations, (n, 2), in [-1, 1]; ``state`` (n, 2): per
        environment, the seconds the robot has stood and the seconds of boldness left (None or
        ``episode_start``: a fresh episode)."""
        for key in ("lidar", "goal", "velocity"):
            if key not in observation:
                raise ValueError(f"observation lacks {key!r}; expected keys lidar, goal, velocity (and pedestrians)")
        goal = np.asarray(observation["goal"])
        peds = observation.get("pedestrians")
        if goal.ndim not in (1, 2):
            raise ValueError(f"observation['goal'] must be (2,) or (n, 2), got shape {goal.shape}")
        n = 1 if goal.ndim == 1 else goal.shape[0]
        clocks = np.zeros((n, 2)) if state is None else np.array(state, dtype=np.float64).reshape(n, 2)
        if episode_start is not None:
            clocks[np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))] = 0.0
        velocity = np.asarray(observation["velocity"], dtype=np.float64).reshape(n, -1)
        actions = []
        for i in range(n):
            self._update_standoff(clocks[i], float(velocity[i, 0]))
            if goal.ndim == 1:
                actions.append(self._act(observation["lidar"], goal, observation["velocity"], peds))
            else:
                actions.append(self._act(observation["lidar"][i], goal[i], observation["velocity"][i],
                                         None if peds is None else peds[i]))
        return (actions[0] if goal.ndim == 1 else np.stack(actions)), clocks

    def _update_standoff(self, clock: np.ndarray, speed: float) -> None:
        """One control period on ``clock`` = (s standing, s of boldness left); sets ``self.bold``."""
        period = self.planner.config.control_period
        if self.mode == "dwa" or self.bold_time <= 0:
            self.bold = False
            return
        if clock[1] <= 0 and clock[0] >= self.patience - 1e-9:  # (the sum of periods rounds down)
            clock[:] = (0.0, self.bold_time)
        self.bold = clock[1] > 0
        clock[1] = max(clock[1] - period, 0.0)
        clock[0] = clock[0] + period if abs(speed) < STANDING_SPEED else 0.0


def make_policy(name: str, env_id: str | None = None, **kwargs) -> DWAPolicy:
    """The policy called ``name`` (one of ``POLICY_NAMES``) for scene ``env_id`` (which ``dwa-fixed`` needs:
    its radius is that scene's population mean); ``kwargs`` go to :class:`DWAPolicy`."""
    if name not in POLICY_NAMES:
        raise ValueError(f"unknown policy {name!r}; expected one of {', '.join(POLICY_NAMES)}")
    if name == "dwa-fixed-1m":
        return DWAPolicy(mode="dwa-fixed", **{"fixed_comfort": 1.0, **kwargs})
    if name == "dwa-fixed" and "fixed_comfort" not in kwargs:
        if env_id is None:
            raise ValueError("dwa-fixed gives everyone the population-mean comfort radius of a scene: pass env_id "
                             "(or fixed_comfort, or use dwa-fixed-1m)")
        kwargs["fixed_comfort"] = population_comfort(env_id)
    return DWAPolicy(mode=name, **kwargs)


def env_kwargs_for(name: str) -> dict:
    """Environment arguments a policy needs: the pedestrians table and, for ``dwa-oracle``, the true emotions
    (the others read the environment version's classifier: the LSTM from v5, the fast network before)."""
    if name not in POLICY_NAMES:
        raise ValueError(f"unknown policy {name!r}; expected one of {', '.join(POLICY_NAMES)}")
    kwargs: dict = {"observations": ("lidar", "goal", "velocity", "pedestrians")}
    if name == "dwa-oracle":
        kwargs["classifier"] = "oracle"
    return kwargs
