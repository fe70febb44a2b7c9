"""Timings of the perception stages, for ``proxemo-sim bench``: medians in microseconds, one core.

The scene: the social_nav hall, the robot at its west end looking east, 10 pedestrians standing
in a staggered crowd 3-6.5 m ahead, all inside the field of view and detected (some partly hidden
by others).

* ``camera_us``: one :meth:`SkeletonCamera.observe` (field of view, range, occlusion, noise, misses);
* ``camera_visibility_us``: its numba occlusion pass alone, noise-free;
* ``tracker_us``: one :meth:`Tracker.update` with that frame;
* ``perception_update_us``: one :meth:`Perception.update` (8 tracks, lidar association; classifier
  "none", so the network's cost, timed by ``proxemo_sim.proxemo.benchmarks``, is not in it).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from proxemo_sim.timing import median_us


def _crowd_in_view(n: int = 10):
    from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
    from proxemo_sim.sim.world import World

    world = World(with_pedestrian_count(load_scenario("social_nav"), n))
    rng = np.random.default_rng(0)
    world.reset(rng)
    world.robot.set_pose2d(world.model, world.data, -5.0, 0.0, 0.0)
    base = world.pedestrians.joints
    joints = np.empty_like(base)
    for i in range(n):
        # Fanned across the view at bearings -28..28 deg, 3 to 6.5 m away.
        bearing = -0.49 + 0.98 * i / (n - 1)
        distance = 3.0 + 3.5 * ((3 * i) % n) / (n - 1)
        x, y = -5.0 + distance * math.cos(bearing), distance * math.sin(bearing)
        yaw = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        joints[i] = (base[i] - [base[i, 0, 0], base[i, 0, 1], 0.0]) @ rot.T + [x, y, 0.0]
    world.pedestrian_bodies.pose(world.data, joints)
    mujoco.mj_forward(world.model, world.data)
    return world, joints


def run(quick: bool = False) -> dict[str, float]:
    from proxemo_sim.perception.pipeline import Perception, PerceptionConfig

    repeats = 50 if quick else 2000
    world, joints = _crowd_in_view()
    perception = Perception(world, PerceptionConfig(classifier="none"))
    camera, tracker = perception.camera, perception.tracker
    rng = np.random.default_rng(1)
    data = world.data
    frame = camera.observe(data, joints, rng)  # compiles the numba kernels
    camera.visibility(data, joints)
    results = {
        "camera_us": median_us(lambda: camera.observe(data, joints, rng), repeats),
        "camera_visibility_us": median_us(lambda: camera.visibility(data, joints), repeats),
    }
    for k in range(80):  # tracks with full windows, as in an episode
        frame.time = k / 30.0
        tracker.update(frame, rng)

    def track() -> None:
        frame.time += 1 / 30.0
        tracker.update(frame, rng)

    results["tracker_us"] = median_us(track, repeats)
    scan = perception.lidar.scan(world.data, rng)
    perception.update(scan, frame.time)
    results["perception_update_us"] = median_us(lambda: perception.update(scan, frame.time), repeats)
    return results
