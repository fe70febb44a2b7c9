"""Where MuJoCo's own step time goes in the lidar-only env, with and without pedestrians (docs/performance.md).

    .venv/bin/python scripts/mujoco_timers.py [--env proxemo_sim/SocialNav-v4] [--steps 300]

MuJoCo records its per-stage timers (``data.timer``) only while a timer callback is set; this script sets
``omp_get_wtime`` from the OpenMP runtime that torch loads, a C function, so the timing adds no Python call per
stage. It drives the env with a fixed forward command (resetting when an episode ends) at 0 and 10
pedestrians and prints per control step: the env step's wall time, ``mj_step``'s and each stage's time.
"""

from __future__ import annotations

import argparse
import ctypes
import time

import gymnasium as gym
import mujoco
import numpy as np
import torch  # noqa: F401  (loads libgomp, whose omp_get_wtime times MuJoCo's stages)

import proxemo_sim  # noqa: F401  (registers the environments)

STAGES = ("STEP", "FORWARD", "POSITION", "POS_KINEMATICS", "POS_INERTIA", "POS_COLLISION", "COL_BROAD",
          "COL_NARROW", "POS_MAKE", "POS_PROJECT", "VELOCITY", "ACTUATION", "CONSTRAINT", "ADVANCE")


def measure(env_id: str, pedestrians: int, steps: int) -> dict[str, float]:
    env = gym.make(env_id, num_pedestrians=pedestrians)
    env.reset(seed=0)
    data = env.unwrapped.world.data
    action = np.array([0.6, 0.0], dtype=np.float32)
    for _ in range(50):
        env.step(action)
    index = {name: int(getattr(mujoco.mjtTimer, f"mjTIMER_{name}")) for name in STAGES}
    totals = dict.fromkeys(STAGES, 0.0)

    def collect() -> None:  # a reset clears the timers (mj_resetData): add them up first
        for name, i in index.items():
            totals[name] += data.timer[i].duration
            data.timer[i].duration = 0.0
            data.timer[i].number = 0

    collect()  # the warm-up steps do not count
    totals = dict.fromkeys(STAGES, 0.0)
    wall = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        wall += time.perf_counter() - t0
        if terminated or truncated:
            collect()
            env.reset()
            data = env.unwrapped.world.data
            for i in index.values():  # without the reset's own mj_forward
                data.timer[i].duration = 0.0
                data.timer[i].number = 0
    collect()
    out = {"env step": wall / steps * 1e6}
    for name in STAGES:
        out[name.lower()] = totals[name] / steps * 1e6
    out["geoms"] = env.unwrapped.world.model.ngeom
    env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="proxemo_sim/SocialNav-v4")
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    omp = ctypes.CDLL("libgomp.so.1")
    omp.omp_get_wtime.restype = ctypes.c_double
    omp.omp_get_wtime.argtypes = []
    mujoco.set_mjcb_time(omp.omp_get_wtime)
    rows = {n: measure(args.env, n, args.steps) for n in (0, 10)}
    print(f"{args.env}, lidar only, robot driving forward; mean us per control step (10 physics "
          f"steps) over {args.steps} steps")
    print("| stage | 0 pedestrians | 10 pedestrians |\n|---|---|---|")
    print(f"| geoms in the model | {rows[0]['geoms']} | {rows[10]['geoms']} |")
    for key in ("env step", *[s.lower() for s in STAGES]):
        print(f"| {key} | {rows[0][key]:.1f} | {rows[10][key]:.1f} |")


if __name__ == "__main__":
    main()
