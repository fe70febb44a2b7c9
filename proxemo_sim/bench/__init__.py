"""``proxemo-sim bench``: wall time of the simulation's stages, as medians.

Every figure is the median of many repetitions on one core (torch on one thread); the machine is
noisy, so compare figures from one run (ratios), not across runs. The pipeline's figures and how
its stages are split: :mod:`proxemo_sim.bench.pipeline`. The stages' own benchmarks
(``EXTRA_BENCHMARKS``) time pieces in isolation.
"""

from __future__ import annotations

import importlib
import json
import os
import platform

from proxemo_sim.envs.registration import DEFAULT_ENV
from proxemo_sim.files import atomic_write_text
from proxemo_sim.timing import median_us

# Sub-benchmarks contributed by other stages: module -> callable run(quick) -> dict.
EXTRA_BENCHMARKS = (
    "proxemo_sim.gait.benchmarks",
    "proxemo_sim.sim.crowd_benchmarks",
    "proxemo_sim.proxemo.benchmarks",
    "proxemo_sim.perception.benchmarks",
    "proxemo_sim.policies.benchmarks",
)


def run_bench(scenario: str = "social_nav", steps: int = 1000, pedestrians: int | list[int] = (5, 10),
              json_path: str | None = None, quick: bool = False, vector: bool = True,
              full: bool = True) -> dict:
    """Time the pipeline (see :mod:`proxemo_sim.bench.pipeline`) at each crowd size, then the
    stages' own benchmarks. Top-level figures are the default configuration at the last crowd size;
    ``crowd_<n>`` holds every figure per size (``lidar``: the registered default observation,
    ``full``: camera, ProxEmo, tracking, costmap on)."""
    import mujoco
    import torch

    from proxemo_sim.bench import pipeline as pipeline_bench
    from proxemo_sim.envs.social_nav import SocialNavEnv

    sizes = [pedestrians] if isinstance(pedestrians, int) else list(pedestrians)
    if steps < 1:
        raise ValueError(f"--steps must be >= 1, got {steps}")
    if not sizes or any(isinstance(n, bool) or not isinstance(n, int) or n < 0 for n in sizes):
        raise ValueError(f"--pedestrians must be crowd sizes >= 0, got {pedestrians!r}")
    if quick:
        steps = min(steps, 50)
    warmup = 5 if quick else 50  # 50 steps = 5 s: the first 75-frame windows are classified inside it
    repeats = 30 if quick else 300
    torch.set_num_threads(1)  # one core, as the targets are stated
    result: dict = {}
    per_size = {}
    for n in sizes:
        figures = {"lidar": pipeline_bench.bench_config(scenario, n, "lidar", steps, warmup, repeats)}
        if full:
            figures["full"] = pipeline_bench.bench_config(scenario, n, "full", steps, warmup, repeats)
        per_size[n] = figures
    top = per_size[sizes[-1]]["lidar"]
    # The same figure with v0's settings (5 ms physics): the speed-up of the current version.
    v0 = pipeline_bench.bench_version(scenario, sizes[-1], "v0", steps, warmup, repeats)
    env = SocialNavEnv(scenario=scenario, num_pedestrians=sizes[-1])
    env.reset(seed=0)
    world = env.world
    result.update({
        "scenario": env.scenario.name,
        "scenario_file": str(env.scenario.path),
        "pedestrians": env.scenario.n_pedestrians,
        "lidar_beams": env.lidar_config.n_beams,
        "lidar_geoms": int(env.lidar.geoms.size),
        "timed_steps": top["timed_steps"],
        "env_step_us": top["env_step_us"],
        "steps_per_s": top["steps_per_s"],
        "realtime_factor": top["realtime_factor"],
        "physics_us": top["physics_us"],
        "physics_substeps": top["physics_substeps"],
        "pedestrians_us": top["pedestrians_us"],
        "lidar_us": top["lidar_us"],
        "lidar_mj_multiray_us": median_us(lambda: env.lidar.scan_multiray(world.data), max(10, repeats // 3)),
        "raw_us": top["raw_us"],
        "overhead_ratio": top["overhead_ratio"],
        "physics_timestep": world.model.opt.timestep,
        "v0_env_step_us": v0["env_step_us"],
        "v0_steps_per_s": v0["steps_per_s"],
        "v0_raw_us": v0["raw_us"],
        "v0_overhead_ratio": v0["overhead_ratio"],
        "speedup_over_v0": v0["env_step_us"] / top["env_step_us"],
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "torch_threads": torch.get_num_threads()},
    })
    if full:
        result["full_env_step_us"] = per_size[sizes[-1]]["full"]["env_step_us"]
        result["full_steps_per_s"] = per_size[sizes[-1]]["full"]["steps_per_s"]
        # The ratio the perception target is stated in, from alternating rounds (robust to a noisy machine).
        ratio = pipeline_bench.bench_full_over_lidar(scenario, sizes[-1], steps, warmup,
                                                     rounds=2 if quick else 7)
        result["full_over_lidar"] = ratio["full_over_lidar"]
        result["full_over_lidar_rounds"] = ratio
    for n, figures in per_size.items():
        result[f"crowd_{n}"] = figures
    if vector:
        result.update(pipeline_bench.bench_vector(DEFAULT_ENV, sizes[-1], 20 if quick else 300,
                                                  3 if quick else 30))
    env.close()
    for name in EXTRA_BENCHMARKS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError:
            continue
        result.update(module.run(quick=quick))

    _print_table(result)
    if json_path:
        atomic_write_text(json_path, json.dumps(result, indent=2) + "\n")
        print(f"wrote {json_path}")
    return result


def _print_table(result: dict, prefix: str = "") -> None:
    flat = {}

    def walk(d: dict, pre: str) -> None:
        for key, value in d.items():
            if isinstance(value, dict):
                if key != "machine":
                    walk(value, f"{pre}{key}.")
            else:
                flat[pre + key] = value

    walk(result, prefix)
    width = max(len(k) for k in flat)
    for key, value in flat.items():
        if isinstance(value, float):
            name = key.split(".")[-1]
            if name.startswith(("share_", "speedup")) or "overhead" in name:
                print(f"{key:<{width}}  {value:12.3f}")
            elif name == "physics_timestep":  # seconds: 0.01 would print as 0.0
                print(f"{key:<{width}}  {value:12.4g}")
            else:
                print(f"{key:<{width}}  {value:12.1f}")
        else:
            print(f"{key:<{width}}  {value!s:>12}")
