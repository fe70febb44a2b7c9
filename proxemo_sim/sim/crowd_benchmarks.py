"""Timing of the social force crowd step (``proxemo-sim bench`` collects ``run``).

Scenario: 10 pedestrians walking back and forth across a 10 x 8 m room with a box and a cylinder,
at the control period 0.1 s, around a robot driving a circle. Every step is timed on its own; the
figures are the median and 90th percentile in microseconds. Steps where the hard-constraint
projection runs (close contacts, about 1 step in 11 here) are the slow tail; ``python -m
proxemo_sim.sim.crowd_benchmarks`` also prints their share.

Measured on the project machine (2 shared cores, both implementations in the same process,
alternating rounds): 84-93 us median, 140-200 us p90 with the vectorised-numpy step of commit
07bff4a (about 50 numpy calls on (10, 20) arrays at about 1-1.6 us each); 10-12 us median, 12.5-15
us p90 with the numba kernels (``_crowd_kernels``), of which about 1.5 us is the Python side of
``step`` (argument checks) and about 1.1 us the call into numba. The spread is the machine's load.
The first call in a fresh environment compiles the kernels (cached on disk afterwards); ``run``
warms up first.
"""

from __future__ import annotations

import math
import time

import numpy as np

from proxemo_sim.sim.crowd import SocialForceConfig, SocialForceCrowd

CONTROL_PERIOD = 0.1


def crossing_crowd(seed: int = 0, n: int = 10) -> SocialForceCrowd:
    """The benchmark crowd: ``n`` pedestrians crossing a furnished room, reset and ready."""
    rng = np.random.default_rng(seed)
    room = np.array([[[0, 0], [10, 0]], [[10, 0], [10, 8]], [[10, 8], [0, 8]], [[0, 8], [0, 0]]], float)
    segments = np.concatenate([room, SocialForceCrowd.box_segments([5.0, 5.6], [1.2, 0.8], 0.4)])
    circles = np.array([[5.0, 2.4, 0.4]])
    crowd = SocialForceCrowd(SocialForceConfig(), segments, circles)
    half = (n + 1) // 2
    ys = np.concatenate([np.linspace(1.0, 7.0, half), np.linspace(1.0, 7.0, n - half)])
    xs = np.where(np.arange(n) < half, 1.0, 9.0)
    pos = np.stack([xs, ys], 1) + rng.uniform(-0.2, 0.2, (n, 2))
    waypoints = [np.array([[5.0, 4.0], [10.0 - p[0], p[1]]]) for p in pos]
    speeds = np.clip(rng.normal(1.34, 0.26, n), 0.6, 2.0)
    crowd.reset(pos, np.zeros((n, 2)), speeds, waypoints, rng.random(n) < 0.7, loop=True)
    return crowd


def run(quick: bool = False) -> dict[str, float]:
    """crowd_step_us: median time of one ``SocialForceCrowd.step`` for 10 pedestrians (and p90)."""
    times, _ = _time_steps(quick)
    return {
        "crowd_step_us": float(np.median(times)),
        "crowd_step_p90_us": float(np.percentile(times, 90)),
    }


def _time_steps(quick: bool) -> tuple[np.ndarray, float]:
    """Per-step times (us) of the benchmark crowd, and the share of steps that ran the projection."""
    crowd = crossing_crowd()
    warmup, steps = (20, 300) if quick else (100, 3000)
    robot_pos, robot_vel = np.zeros(2), np.zeros(2)
    times = np.empty(steps)
    projected = 0
    for k in range(warmup + steps):
        ang = 0.25 * k * CONTROL_PERIOD
        robot_pos[:] = 5.0 + 2.0 * math.cos(ang), 4.0 + 2.0 * math.sin(ang)
        robot_vel[:] = -0.5 * math.sin(ang), 0.5 * math.cos(ang)
        before = crowd.projection_count
        t0 = time.perf_counter_ns()
        crowd.step(CONTROL_PERIOD, robot_pos, robot_vel, 0.3)
        t1 = time.perf_counter_ns()
        if k >= warmup:
            times[k - warmup] = (t1 - t0) * 1e-3
            projected += crowd.projection_count != before
    return times, projected / steps


if __name__ == "__main__":
    step_times, share = _time_steps(quick=False)
    print(f"crowd_step_us: {np.median(step_times):.1f}")
    print(f"crowd_step_p90_us: {np.percentile(step_times, 90):.1f}")
    print(f"share of steps that ran the projection: {share:.3f}")
