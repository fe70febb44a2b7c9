"""``proxemo-sim bench``: wall time of the simulation's stages, as medians.

Every figure is the median of many repetitions on one core; the machine is noisy, so compare
figures from one run (ratios), not across runs. Stage timings are taken in isolation on the
state the timed episode left behind, so they add up only roughly to ``env_step_us``.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import time

import numpy as np

from proxemo_sim.files import atomic_write_text
from proxemo_sim.timing import median_us

# Sub-benchmarks contributed by other stages: module -> callable run(quick) -> dict.
EXTRA_BENCHMARKS = (
    "proxemo_sim.gait.benchmarks",
    "proxemo_sim.sim.crowd_benchmarks",
    "proxemo_sim.proxemo.benchmarks",
    "proxemo_sim.sensors.benchmarks",
    "proxemo_sim.nav.benchmarks",
)


def run_bench(scenario: str = "social_nav", steps: int = 1000, pedestrians: int = 10, json_path: str | None = None,
              quick: bool = False) -> dict:
    import mujoco

    from proxemo_sim.envs.social_nav import SocialNavEnv
    from proxemo_sim.nav.greedy import GreedyGoalPolicy

    if steps < 1:
        raise ValueError(f"--steps must be >= 1, got {steps}")
    if quick:
        steps = min(steps, 50)
    env = SocialNavEnv(scenario=scenario, num_pedestrians=pedestrians)
    policy = GreedyGoalPolicy()
    obs, _ = env.reset(seed=0)
    warmup = 5 if quick else 50
    step_times, resets, seed = [], 0, 0
    for i in range(warmup + steps):
        action, _ = policy.predict(obs)
        t0 = time.perf_counter()
        obs, _, terminated, truncated, _ = env.step(action)
        dt = time.perf_counter() - t0
        if i >= warmup:
            step_times.append(dt)
        if terminated or truncated or env._steps >= 600:
            seed += 1
            resets += 1
            obs, _ = env.reset(seed=seed)
    env_step_us = float(np.median(step_times) * 1e6)

    world = env.world
    m, d = world.model, world.data
    scratch = mujoco.MjData(m)
    mujoco.mj_copyData(scratch, m, d)
    n_sub = world.n_substeps
    reps = 30 if quick else 300

    def physics():
        for _ in range(n_sub):
            mujoco.mj_step(m, scratch)

    physics_us = median_us(physics, reps)
    lidar_us = median_us(lambda: world.lidar.scan(d), reps * 3)
    multiray_us = median_us(lambda: world.lidar.scan_multiray(d), max(10, reps // 3))

    def pedestrians_stage():
        world.advance_pedestrians(env.control_period)

    pedestrians_us = median_us(pedestrians_stage, reps)
    raw_us = physics_us + lidar_us
    result = {
        "scenario": env.scenario.name,
        "scenario_file": str(env.scenario.path),
        "pedestrians": env.scenario.n_pedestrians,
        "lidar_beams": env.lidar_config.n_beams,
        "lidar_geoms": int(world.lidar.geoms.size),
        "timed_steps": len(step_times),
        "resets_during_timing": resets,
        "env_step_us": env_step_us,
        "steps_per_s": 1e6 / env_step_us,
        "realtime_factor": env.control_period * 1e6 / env_step_us,
        "physics_us": physics_us,
        "physics_substeps": n_sub,
        "lidar_us": lidar_us,
        "lidar_mj_multiray_us": multiray_us,
        "pedestrians_us": pedestrians_us,
        "raw_us": raw_us,
        "overhead_ratio": env_step_us / raw_us,
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__},
    }
    env.close()
    for name in EXTRA_BENCHMARKS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError:
            continue
        result.update(module.run(quick=quick))

    width = max(len(k) for k in result)
    for key, value in result.items():
        if isinstance(value, float):
            print(f"{key:<{width}}  {value:12.1f}")
        elif not isinstance(value, dict):
            print(f"{key:<{width}}  {value!s:>12}")
    if json_path:
        atomic_write_text(json_path, json.dumps(result, indent=2) + "\n")
        print(f"wrote {json_path}")
    return result
