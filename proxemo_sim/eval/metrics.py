"""Social-navigation metrics, with the definitions our peers use (REFERENCE section 9).

One :class:`EpisodeLog` records an episode from the environment's ``info`` dicts; its
:meth:`EpisodeLog.metrics` gives that episode's figures, and :func:`aggregate` turns many
episodes into means (or rates) with 95% confidence intervals.

| metric | definition | source |
|---|---|---|
| success / collision / timeout | how the episode ended: goal, first contact, time limit | CrowdNav |
| collision_robot / _pedestrian | whose doing the ending contact was (v3's info collision_cause) | SEAN 2.0 |
| nav_time | seconds to the goal, successful episodes only | CrowdNav |
| path_length | metres driven (sum of the robot's displacements) | SocNavBench |
| path_irregularity | mean absolute angle between the robot's heading and the direction to the goal, rad | SocNavBench |
| min_clearance | smallest robot-to-person clearance of the episode (footprint rectangle to body circle), m | CrowdNav |
| danger_rate | share of steps with clearance < 0.2 m | CrowdNav, CrowdNav++ |
| personal_space_compliance | share of steps with no person within 0.45 m (clearance) | SocNavGym |
| comfort_intrusion_rate | share of steps inside some person's true comfort space | ours (ProxEmo) |
| comfort_intrusion_rate_<emotion> | the same, for people of that emotion | ours |
| comfort_intrusion_duration_<emotion> | mean length (s) of those intrusions | ours |
| jerk | mean magnitude of the third derivative of the robot's position, m/s^3 | SocNavBench, HuNavSim |
| time_not_moving | share of steps with speed under 0.05 m/s | HuNavSim |

Rates over steps are computed per episode, then averaged over episodes (each episode counts once).
Confidence intervals: Wilson score intervals for the outcome rates (success, collision, timeout),
Student-t intervals for the means of per-episode figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from proxemo_sim.gait.skeleton import EMOTIONS

DANGER_DISTANCE = 0.2  # m, CrowdNav
PERSONAL_SPACE = 0.45  # m, Hall's intimate zone, SocNavGym
STILL_SPEED = 0.05  # m/s

OUTCOMES = ("success", "collision", "timeout")
# What each per-episode figure means, for people reading a printout: (unit, one line). The table above has more.
DESCRIPTIONS = {
    "collision_robot": ("0/1", "the episode ended with the robot moving into something"),
    "collision_pedestrian": ("0/1", "the episode ended with a person walking into the robot"),
    "nav_time": ("s", "time to the goal (successful episodes)"),
    "path_length": ("m", "distance driven"),
    "path_irregularity": ("rad", "mean angle between heading and the direction to the goal"),
    "min_clearance": ("m", "closest the robot's footprint came to a person's body circle"),
    "danger_rate": ("share", f"of steps with someone closer than {DANGER_DISTANCE} m"),
    "personal_space_compliance": ("share", f"of steps with nobody within {PERSONAL_SPACE} m"),
    "time_not_moving": ("share", f"of steps slower than {STILL_SPEED} m/s"),
    "jerk": ("m/s^3", "mean jerk of the robot's path (smoothness; lower is smoother)"),
    "comfort_intrusion_rate": ("share", "of steps inside someone's true comfort space (emotion and view)"),
}
for _emotion in EMOTIONS:
    _article = "an" if _emotion[0] in "aeiou" else "a"
    DESCRIPTIONS[f"comfort_intrusion_rate_{_emotion}"] = ("share", f"of steps in {_article} {_emotion} person's space")
    DESCRIPTIONS[f"comfort_intrusion_duration_{_emotion}"] = ("s", "mean length of those intrusions")

CAUSES = ("collision_robot", "collision_pedestrian")  # the collision rate split by who caused the contact


@dataclass
class EpisodeLog:
    """The trace of one episode: append every step's ``info``."""

    dt: float
    positions: list[np.ndarray] = field(default_factory=list)
    headings: list[float] = field(default_factory=list)
    goal_bearings: list[float] = field(default_factory=list)
    clearances: list[float] = field(default_factory=list)
    intrusion: list[np.ndarray] = field(default_factory=list)
    emotions: np.ndarray | None = None
    outcome: str = "timeout"
    cause: str | None = None  # "robot" | "pedestrian" for a collision whose env attributes it
    steps: int = 0

    def start(self, info: dict) -> None:
        self._add(info)

    def _add(self, info: dict) -> None:
        pose = np.asarray(info["robot_pose"], dtype=float)
        self.positions.append(pose[:2].copy())
        self.headings.append(float(pose[2]))
        goal = np.asarray(info["goal_position"], dtype=float)
        self.goal_bearings.append(math.atan2(goal[1] - pose[1], goal[0] - pose[0]))
        clear = np.asarray(info.get("clearances", np.zeros(0)), dtype=float)
        self.clearances.append(float(clear.min()) if clear.size else math.inf)
        self.intrusion.append(np.asarray(info.get("comfort_intrusions", np.zeros(0, bool)), dtype=bool))
        if self.emotions is None:
            self.emotions = np.asarray(info.get("true_emotions", np.zeros(0, np.int64)), dtype=np.int64)

    def step(self, info: dict, terminated: bool, truncated: bool) -> None:
        """Record a step's ``info``; the last one also fixes the outcome."""
        self.steps += 1
        if "robot_pose" in info:  # a physics fault's info carries no state
            self._add(info)
        if terminated or truncated:
            if info.get("is_success"):
                self.outcome = "success"
            elif info.get("collision") or info.get("physics_fault"):
                self.outcome = "collision"
                self.cause = info.get("collision_cause")
            else:
                self.outcome = "timeout"

    def metrics(self) -> dict[str, float]:
        pos = np.array(self.positions)
        steps = np.diff(pos, axis=0)
        dist = np.hypot(steps[:, 0], steps[:, 1]) if len(steps) else np.zeros(0)
        heading_err = np.abs(np.angle(np.exp(1j * (np.array(self.goal_bearings) - np.array(self.headings)))))
        clear = np.array(self.clearances)
        out = {
            "success": float(self.outcome == "success"),
            "collision": float(self.outcome == "collision"),
            "timeout": float(self.outcome == "timeout"),
            # Unknown where the env does not attribute contacts (v0-v2); a physics fault is nobody's.
            "collision_robot": self._caused("robot"),
            "collision_pedestrian": self._caused("pedestrian"),
            "nav_time": self.steps * self.dt if self.outcome == "success" else math.nan,
            "path_length": float(dist.sum()),
            "path_irregularity": float(heading_err.mean()) if heading_err.size else math.nan,
            "min_clearance": float(clear.min()) if np.isfinite(clear).any() else math.nan,
            "danger_rate": float(np.mean(clear < DANGER_DISTANCE)),
            "personal_space_compliance": float(np.mean(clear >= PERSONAL_SPACE)),
            "time_not_moving": float(np.mean(dist / self.dt < STILL_SPEED)) if dist.size else math.nan,
        }
        if len(pos) >= 4:
            vel = steps / self.dt
            jerk = np.diff(vel, n=2, axis=0) / self.dt**2
            out["jerk"] = float(np.hypot(jerk[:, 0], jerk[:, 1]).mean())
        else:
            out["jerk"] = math.nan
        width = len(self.emotions) if self.emotions is not None else 0
        intr = np.array([i if i.shape == (width,) else np.zeros(width, bool) for i in self.intrusion])
        intr = intr.reshape(len(self.intrusion), width)
        out["comfort_intrusion_rate"] = float(intr.any(axis=1).mean()) if width else 0.0
        for e, name in enumerate(EMOTIONS):
            people = np.flatnonzero(self.emotions == e) if width else np.zeros(0, np.int64)
            if people.size == 0:
                out[f"comfort_intrusion_rate_{name}"] = math.nan
                out[f"comfort_intrusion_duration_{name}"] = math.nan
                continue
            sub = intr[:, people]
            out[f"comfort_intrusion_rate_{name}"] = float(sub.any(axis=1).mean())
            runs = [length for p in range(sub.shape[1]) for length in _run_lengths(sub[:, p])]
            out[f"comfort_intrusion_duration_{name}"] = float(np.mean(runs) * self.dt) if runs else 0.0
        return out


    def _caused(self, who: str) -> float:
        if self.outcome != "collision":
            return 0.0
        return math.nan if self.cause is None else float(self.cause == who)


def _run_lengths(flags: np.ndarray) -> list[int]:
    """Lengths of the runs of True in a boolean sequence."""
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(edges[1::2] - edges[::2])


def wilson_interval(successes: float, n: int, confidence: float = 0.95) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    z = stats.norm.ppf(0.5 + confidence / 2)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # Exactly 0 (or 1) at the ends, where rounding left 1e-17 above (below) the observed rate.
    return (min(max(0.0, centre - half), p), max(min(1.0, centre + half), p))


def mean_interval(values: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float, int]:
    """(mean, low, high, n) over the finite values; the interval is Student-t."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return (math.nan, math.nan, math.nan, 0)
    mean = float(v.mean())
    if n == 1:
        return (mean, math.nan, math.nan, 1)
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return (mean, mean - half, mean + half, n)


def aggregate(episodes: list[dict[str, float]]) -> dict:
    """Figures over episodes: ``{metric: {"mean", "ci95": [low, high], "n"}}``, rates for outcomes."""
    n = len(episodes)
    out: dict = {"episodes": n}
    if n == 0:
        return out
    for name in OUTCOMES:
        k = sum(e[name] for e in episodes)
        low, high = wilson_interval(k, n)
        out[f"{name}_rate"] = {"mean": k / n, "ci95": [low, high], "n": n}
    for name in CAUSES:
        values = np.array([e.get(name, math.nan) for e in episodes], dtype=float)
        if np.isfinite(values).all():
            low, high = wilson_interval(values.sum(), n)
            out[f"{name}_rate"] = {"mean": float(values.sum()) / n, "ci95": [low, high], "n": n}
    keys = [k for k in episodes[0] if k not in OUTCOMES and k not in CAUSES]
    for key in keys:
        mean, low, high, m = mean_interval(np.array([e[key] for e in episodes]))
        out[key] = {"mean": mean, "ci95": [low, high], "n": m}
    return out
