"""The numba crowd kernels against their own recording, within a tolerance, and against the recorded
runs' statistics, so that the social force model can change on purpose (re-record) but not by accident.

``tests/data/crowd_reference.npz`` holds the positions, velocities and desired directions after every
second step, and the waypoint indices, ``reached`` flags and counters after every step, of three crowds
(``python tests/test_crowd_kernels.py --record`` writes it from the current code). It was first recorded
with the vectorised-numpy implementation the kernels replaced (commit 07bff4a); the kernels still give
it bit for bit, and the episodes of every registered version depend on that, which the episode hash
checks, not this file.

The crowd is chaotic: a 1e-12 m nudge of the starts grows past 1e-6 m within 30 to 100 steps (measured),
so a reordered sum would too. Trajectories are compared over the first 20 steps only, at 1e-6 m: a change
of the forces shows at once. The whole runs are compared by what they mean (speeds, spacing, arrivals,
waypoint progress, projections), with tolerances wider than the spread those nudges gave.

- ``room10``: 10 pedestrians crossing a walled room with a box and a cylinder, a robot driving a
  circle that 7 of them are aware of; 300 steps.
- ``room20``: 20 pedestrians in the same room, all aware of a robot that changes radius, with one
  long step (substeps), new waypoints mid-run and some pedestrians that stop at their last waypoint.
- ``hard``: 10 pedestrians with the soft pedestrian and wall forces off, pressing into the box, the
  cylinder and the walls, a robot nobody is aware of, and one projection round only: the projection
  and its fallback at work.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from proxemo_sim.sim.crowd import SocialForceConfig, SocialForceCrowd

REFERENCE = Path(__file__).parent / "data" / "crowd_reference.npz"
DT = 0.1
ROOM = np.array([[[0, 0], [10, 0]], [[10, 0], [10, 8]], [[10, 8], [0, 8]], [[0, 8], [0, 0]]], dtype=np.float64)
SCENARIOS = ("room10", "room20", "hard")
KEYS = ("pos", "vel", "e", "wp_index", "reached", "counters")


def _furnished_room(config: SocialForceConfig) -> SocialForceCrowd:
    box = SocialForceCrowd.box_segments([5.0, 5.6], [1.2, 0.8], 0.4)
    return SocialForceCrowd(config, np.concatenate([ROOM, box]), np.array([[5.0, 2.4, 0.4]]))


def _robot(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A robot driving a circle of radius 2 m about the room centre at 0.5 m/s."""
    ang = 0.25 * k * DT
    pos = np.array([5.0 + 2.0 * math.cos(ang), 4.0 + 2.0 * math.sin(ang)])
    return pos, 0.5 * np.array([-math.sin(ang), math.cos(ang)])


def _start(rng: np.random.Generator, n: int) -> np.ndarray:
    """Two columns of pedestrians near the left and right walls, jittered."""
    half = (n + 1) // 2
    ys = np.concatenate([np.linspace(0.8, 7.2, half), np.linspace(0.8, 7.2, n - half)])
    xs = np.where(np.arange(n) < half, 1.0, 9.0) + np.where(np.arange(n) % 2 == 0, 0.0, 0.6)
    return np.stack([xs, ys], 1) + rng.uniform(-0.1, 0.1, (n, 2))


def _run(name: str) -> dict[str, np.ndarray]:
    """Drive one reference crowd; returns its per-step record."""
    rng = np.random.default_rng(SCENARIOS.index(name) + 11)
    if name == "hard":
        # One projection round only: the fallback puts people back whenever a round does not settle.
        crowd = _furnished_room(SocialForceConfig(ped_strength=0.0, wall_strength=0.0, projection_iterations=1))
        n, steps = 10, 250
    else:
        crowd = _furnished_room(SocialForceConfig())
        n, steps = (10, 300) if name == "room10" else (20, 300)
    pos = _start(rng, n)
    speeds = np.clip(rng.normal(1.34, 0.26, n), 0.6, 2.0)
    if name == "hard":
        targets = np.array([[5.0, 5.6], [5.0, 2.4], [11.0, 4.0], [5.0, 9.0], [-1.0, 4.0]])
        waypoints = [targets[i % len(targets)][None] for i in range(n)]
        aware = np.zeros(n, bool)
        loop: bool | np.ndarray = False
    else:
        waypoints = [np.array([[5.0, 4.0], [10.0 - p[0], p[1]], [5.0, 1.2]]) for p in pos]
        aware = rng.random(n) < 0.7 if name == "room10" else np.ones(n, bool)
        loop = True if name == "room10" else np.arange(n) % 3 != 0
    crowd.reset(pos, rng.normal(0.0, 0.3, (n, 2)), speeds, waypoints, aware, loop=loop)
    record = {key: [] for key in KEYS}
    for k in range(steps):
        dt, radius = DT, 0.3
        if name == "room20":
            if k == 120:
                for i in range(0, n, 4):
                    crowd.set_waypoints(i, np.array([[2.0, 4.0], [8.0, 4.0]]))
            dt = 0.3 if k == 200 else DT
            radius = 0.45 if k >= 150 else 0.3
        robot_pos, robot_vel = _robot(k)
        p, v = crowd.step(dt, robot_pos, robot_vel, radius)
        record["pos"].append(p.copy())
        record["vel"].append(v.copy())
        record["e"].append(crowd.desired_directions.copy())
        record["wp_index"].append(crowd.waypoint_index)
        record["reached"].append(crowd.reached.copy())
        record["counters"].append([crowd.projection_count, crowd.reverted_total])
    # Every second step of the float state keeps the file small; an error would carry into the
    # following steps anyway.
    return {key: np.array(value[::2] if key in ("pos", "vel", "e") else value) for key, value in record.items()}


def _record() -> None:
    arrays = {f"{name}_{key}": value for name in SCENARIOS for key, value in _run(name).items()}
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    tmp = REFERENCE.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(REFERENCE)


HORIZON = 20  # steps compared state by state (records of pos, vel and e are every second step)
MIN_CENTER_DISTANCE = 0.3  # m: the crowd's hard guarantee between two centres (SocialForceConfig)


def _statistics(run: dict[str, np.ndarray]) -> dict[str, float]:
    pos, vel = run["pos"], run["vel"]
    gaps = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) + np.eye(pos.shape[1]) * 1e9
    return {"mean_speed": float(np.linalg.norm(vel, axis=-1).mean()), "min_gap": float(gaps.min()),
            "reached": float(run["reached"][-1].mean()),
            "waypoint_changes": float((np.diff(run["wp_index"], axis=0) != 0).sum()),
            "projections": float(run["counters"][-1, 0]), "reverted": float(run["counters"][-1, 1])}


def test_kernels_follow_their_recording_over_the_first_steps():
    reference = np.load(REFERENCE)
    for name in SCENARIOS:
        ours = _run(name)
        for key in ("pos", "vel", "e"):
            err = np.abs(ours[key][:HORIZON // 2] - reference[f"{name}_{key}"][:HORIZON // 2]).max()
            assert err < 1e-6, f"{name} {key} differs from the recording by {err:.3g} within {HORIZON} steps"
        for key in ("wp_index", "reached", "counters"):
            assert np.array_equal(ours[key][:HORIZON], reference[f"{name}_{key}"][:HORIZON]), f"{name} {key} differs"


def test_whole_runs_match_the_recorded_statistics():
    reference = np.load(REFERENCE)
    for name in SCENARIOS:
        ours = _statistics(_run(name))
        recorded = _statistics({key: reference[f"{name}_{key}"] for key in KEYS})
        assert ours["min_gap"] >= MIN_CENTER_DISTANCE - 1e-6, name  # a hard guarantee, whatever the model
        assert abs(ours["mean_speed"] - recorded["mean_speed"]) <= 0.1 * recorded["mean_speed"], (name, ours, recorded)
        assert abs(ours["reached"] - recorded["reached"]) <= 0.15, (name, ours, recorded)
        assert abs(ours["waypoint_changes"] - recorded["waypoint_changes"]) <= 0.2 * recorded["waypoint_changes"] + 2
        for key in ("projections", "reverted"):
            assert 0.5 * recorded[key] - 2 <= ours[key] <= 2.0 * recorded[key] + 2, (name, key, ours, recorded)


def test_reference_covers_the_hard_cases():
    """The recorded runs exercise what the kernels must get right: projections in every crowd,
    the fallback in the forceless one, arrivals, stops and waypoint changes."""
    reference = np.load(REFERENCE)
    for name in SCENARIOS:
        assert reference[f"{name}_counters"][-1, 0] > 0, f"{name}: the projection never ran"
    assert reference["hard_counters"][-1, 1] > 0  # some pedestrians were put back
    assert reference["room20_reached"][-1].any()
    assert (np.diff(reference["room10_wp_index"], axis=0) != 0).any()


def test_same_inputs_give_identical_outputs():
    a, b = _run("room10"), _run("room10")
    for key in KEYS:
        assert np.array_equal(a[key], b[key])


if __name__ == "__main__":
    if sys.argv[1:] == ["--record"]:
        _record()
        print(f"wrote {REFERENCE}")
    else:
        print("usage: python tests/test_crowd_kernels.py --record  (when the crowd model changes on purpose)")
