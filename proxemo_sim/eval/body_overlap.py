"""Do people walk through each other? The deepest overlap of two people's bodies, step by step, and how fast
the crowd walks meanwhile.

:func:`measure` runs a scene with the robot standing still (the crowd alone decides what happens) and
measures after every control step, on the capsules and head spheres the lidar, the camera and the contacts
see (``sim.pedestrians.deepest_overlap``), not on the crowd's centres. ``scripts/body_overlap.py`` prints it
for every scene of two versions side by side; ``tests/test_solid_bodies.py`` holds v6 to it.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from proxemo_sim.sim.pedestrians import deepest_overlap
from proxemo_sim.sim.placement import PlacementError

TOUCH = 0.01  # m: deeper than this counts as passing through (issue 16: "more than 1 cm")


def measure(env_id: str, seed: int, steps: int = 600, num_pedestrians: int | None = 10) -> dict:
    """``steps`` control steps (600 = 60 s) of ``env_id`` reset with ``seed``, robot standing: the deepest body
    overlap (m) over all steps, the steps with one deeper than ``TOUCH``, and the crowd's mean walking speed
    (m/s, over people and steps). ``num_pedestrians``: the crowd size, or the scene's own where its start
    regions cannot hold that many (then ``pedestrians`` says how many walked)."""
    import proxemo_sim  # noqa: F401  (registers the environments)

    try:
        env = gym.make(env_id, num_pedestrians=num_pedestrians)
        env.reset(seed=seed)
    except PlacementError:
        env = gym.make(env_id)
        env.reset(seed=seed)
    world = env.unwrapped.world
    stand = np.zeros(2)
    worst, over, speeds = 0.0, 0, []
    for _ in range(steps):
        world.step(stand, env.unwrapped.control_period)
        mujoco.mj_kinematics(world.model, world.data)  # the geoms' world poses of the bodies just posed
        depth = deepest_overlap(world.model, world.data, world.pedestrian_bodies)
        worst = max(worst, depth)
        over += depth > TOUCH
        speeds.append(float(np.linalg.norm(world.pedestrian_velocities(), axis=1).mean()))
    n = len(world.pedestrian_positions())
    env.close()
    return {"env": env_id, "seed": seed, "steps": steps, "pedestrians": n, "deepest_overlap_m": worst,
            "steps_over_touch": int(over), "mean_speed_mps": float(np.mean(speeds))}
