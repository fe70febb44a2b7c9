"""Gait posing benchmark: the ``gait_pose_us`` figure of ``proxemo-sim bench``."""

from __future__ import annotations

import time

import numpy as np

N_PEDESTRIANS = 10
DT = 1.0 / 30.0


def _crowd(seed: int = 0):
    from .generator import CrowdGait, sample_gait_params
    from .skeleton import EMOTIONS, sample_body

    rng = np.random.default_rng(seed)
    bodies = [sample_body(rng) for _ in range(N_PEDESTRIANS)]
    params = [sample_gait_params(EMOTIONS[i % len(EMOTIONS)], rng, b) for i, b in enumerate(bodies)]
    crowd = CrowdGait(bodies, params, rng)
    headings = rng.uniform(-np.pi, np.pi, N_PEDESTRIANS)
    speeds = np.array([p.speed for p in params])
    positions = rng.uniform(-5.0, 5.0, (N_PEDESTRIANS, 2))
    crowd.reset(positions, headings, speeds)
    return crowd, positions, headings, speeds


def run(quick: bool = False) -> dict[str, float]:
    """Median wall time (microseconds) of one ``CrowdGait.step`` for 10 walking pedestrians whose
    headings drift, as a crowd model would move them."""
    crowd, positions, headings, speeds = _crowd()
    n_steps = 300 if quick else 3000
    # Precompute the root paths so the timing covers the posing only.
    turn = np.sin(np.arange(n_steps)[:, None] * 0.05 + np.arange(N_PEDESTRIANS)) * 0.3
    yaw = headings + np.cumsum(turn * DT, axis=0)
    vel = speeds[None, :, None] * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    pos = positions + np.cumsum(vel * DT, axis=0)
    times = np.empty(n_steps)
    for i in range(n_steps):
        t0 = time.perf_counter()
        crowd.step(DT, pos[i], vel[i])
        times[i] = time.perf_counter() - t0
    return {"gait_pose_us": float(np.median(times[n_steps // 10:]) * 1e6)}


if __name__ == "__main__":
    print(run())
