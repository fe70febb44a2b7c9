"""The whole ``SocialNav`` pipeline under the clock, for ``proxemo-sim bench``.

Two configurations of the environment, each at several crowd sizes:

* ``lidar``: the registered default (lidar, goal and velocity observations; no camera). This is
  the configuration RL agents train on; ``steps_per_s``, ``realtime_factor`` and
  ``overhead_ratio`` are its figures.
* ``full``: every stage on: the skeleton camera at 30 Hz, tracking, the newest version's classifier
  (``classifier`` in the figures: the LSTM from v5, the fast network before) every 0.5 s, lidar
  association, the pedestrians table and the proxemic costmap.

For each, ``env_step_us`` is the median over the timed steps of an uninstrumented run; a second,
instrumented run of the same episodes splits the step into stages (time spent inside each
stage's function, per env step, averaged over the steps since the classifier runs only every
fifth step) and reports each stage's share of the instrumented step. Without a camera the world
runs the crowd, gaits and physics as one compiled call; the instrumented run makes them separate
calls (``World.step_impl = "staged"``: its hooks one by one, the same computations) so that each can be timed.

``raw_us`` is what the same scene costs in MuJoCo alone: ``mj_step`` for one control step's
substeps (one call, no Python in between) plus one lidar scan, on the model as compiled (every
pedestrian in collision detection). ``overhead_ratio = env_step_us / raw_us``.

``full_over_lidar`` (:func:`bench_full_over_lidar`): the two configurations again, in alternating rounds of the
same episodes, and the median of the rounds' paired ratios full / lidar; a single sequential pair moves with
the machine's spells.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

from proxemo_sim.timing import median_us

FULL_OBSERVATIONS = ("lidar", "goal", "velocity", "pedestrians", "costmap")


class StageClock:
    """Accumulates the wall time spent in wrapped functions, per stage."""

    def __init__(self):
        self.totals: dict[str, float] = defaultdict(float)

    def wrap(self, owner, attribute: str, stage: str) -> None:
        original = getattr(owner, attribute)
        totals = self.totals

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                totals[stage] += time.perf_counter() - t0

        setattr(owner, attribute, timed)


def _make_env(scenario: str, pedestrians: int, config: str, **settings):
    from proxemo_sim.envs.social_nav import SocialNavEnv

    if config == "lidar":
        return SocialNavEnv(scenario=scenario, num_pedestrians=pedestrians, **settings)
    return SocialNavEnv(scenario=scenario, num_pedestrians=pedestrians, observations=FULL_OBSERVATIONS, **settings)


def bench_version(scenario: str, pedestrians: int, version: str, steps: int, warmup: int, repeats: int) -> dict:
    """The default configuration with an older version's registered settings (e.g. v0's 5 ms physics),
    timed the same way (median ``env.step``), for the speed-up between versions in one run, and its
    overhead over raw MuJoCo on its own scene (twice the substeps for v0)."""
    from proxemo_sim.envs.registration import VERSIONS

    env = _make_env(scenario, pedestrians, "lidar", **VERSIONS[version])
    result = _timed(env, steps, warmup)
    raw = raw_cost_us(env, repeats)
    env.close()
    return {"env_step_us": result["env_step_us"], "steps_per_s": result["steps_per_s"], "raw_us": raw["raw_us"],
            "overhead_ratio": result["env_step_us"] / raw["raw_us"], "settings": dict(VERSIONS[version])}


def _timed(env, steps: int, warmup: int) -> dict:
    """Median ``env.step`` of an uninstrumented drive, and what follows from it."""
    times, resets = _drive(env, steps, warmup)
    step_us = float(np.median(times) * 1e6)
    return {"env_step_us": step_us, "steps_per_s": 1e6 / step_us,
            "realtime_factor": env.control_period * 1e6 / step_us, "timed_steps": len(times),
            "resets_during_timing": resets}


def _drive(env, steps: int, warmup: int, clock: StageClock | None = None) -> tuple[list[float], int]:
    """Steps of a greedy goal-seeker (reset on episode end, seeds 0, 1, ...); wall time of each
    ``env.step`` after the warm-up. A ``clock`` counts only the timed steps (not warm-up, not resets)."""
    from proxemo_sim.policies.greedy import GreedyGoalPolicy

    policy = GreedyGoalPolicy()
    seed = 0
    obs, _ = env.reset(seed=seed)
    times, resets = [], 0
    for i in range(warmup + steps):
        action, _ = policy.predict(obs)
        if i == warmup and clock is not None:
            clock.totals.clear()
        t0 = time.perf_counter()
        obs, _, terminated, truncated, _ = env.step(action)
        dt = time.perf_counter() - t0
        if i >= warmup:
            times.append(dt)
        if terminated or truncated or env._steps >= 600:
            seed += 1
            resets += 1
            kept = dict(clock.totals) if clock is not None else None
            obs, _ = env.reset(seed=seed)
            if clock is not None:
                clock.totals.clear()
                clock.totals.update(kept)
    return times, resets


def _instrument(env) -> StageClock:
    import proxemo_sim.fusion.costmap as costmap_module

    clock = StageClock()
    world = env.world
    world.step_impl = "staged"  # the crowd, gait and physics as separate calls, to time each
    clock.wrap(world, "step", "world_step")  # physics + pedestrians
    clock.wrap(world, "advance_pedestrians", "pedestrians")
    clock.wrap(env.lidar, "scan", "lidar")
    clock.wrap(env, "_info", "info")
    if env.perception is not None:
        clock.wrap(env.perception, "camera_frames", "camera")  # the step's 30 Hz frames, with their tracking
        clock.wrap(env.perception, "update", "perception_update")
        if env.perception.classifier is not None:
            clock.wrap(env.perception.classifier, "predict_proba", "proxemo")
    if env.costmap_config is not None:
        clock.wrap(costmap_module, "build_costmap", "costmap")
    return clock


def _stage_table(clock: StageClock, steps: int, step_total: float) -> dict[str, float]:
    t = {k: v / steps * 1e6 for k, v in clock.totals.items()}
    stages = {
        "physics": t.get("world_step", 0.0) - t.get("pedestrians", 0.0),
        "pedestrians": t.get("pedestrians", 0.0),
        "lidar": t.get("lidar", 0.0),
    }
    if "camera" in t:
        stages["camera"] = t["camera"]
        stages["proxemo"] = t.get("proxemo", 0.0)
        stages["tracking"] = t.get("perception_update", 0.0) - t.get("proxemo", 0.0)  # tracks + association
    if "costmap" in t:
        stages["costmap"] = t["costmap"]
    stages["info"] = t.get("info", 0.0)
    step_us = step_total / steps * 1e6
    stages["other"] = step_us - sum(stages.values())
    out = {"instrumented_step_mean_us": step_us}
    for name, us in stages.items():
        out[f"{name}_us"] = us
        out[f"share_{name}"] = us / step_us
    return out


def raw_cost_us(env, repeats: int) -> dict[str, float]:
    """MuJoCo alone on the env's scene: one control step of substeps in one call, and one scan."""
    import mujoco

    world = env.world
    m, d = world.model, world.data
    scratch = mujoco.MjData(m)
    n_sub = max(1, int(round(env.control_period / m.opt.timestep)))

    def physics():
        mujoco.mj_copyData(scratch, m, d)  # every repetition from the same state
        mujoco.mj_step(m, scratch, nstep=n_sub)

    copy_us = median_us(lambda: mujoco.mj_copyData(scratch, m, d), repeats)
    physics_us = max(median_us(physics, repeats) - copy_us, 0.0)
    lidar_us = median_us(lambda: env.lidar.scan(d), repeats)
    return {"raw_physics_us": physics_us, "raw_lidar_us": lidar_us, "raw_us": physics_us + lidar_us,
            "physics_substeps": n_sub}


def bench_config(scenario: str, pedestrians: int, config: str, steps: int, warmup: int, repeats: int) -> dict:
    env = _make_env(scenario, pedestrians, config)
    result = _timed(env, steps, warmup)
    step_us = result["env_step_us"]
    if env.perception is not None and env.perception.classifier is not None:
        result["classifier"] = env.perception.classifier.name
    env.close()

    # The same episodes again, instrumented (resets between episodes are not timed in either).
    env = _make_env(scenario, pedestrians, config)
    clock = _instrument(env)
    times, _ = _drive(env, steps, warmup, clock)
    result.update(_stage_table(clock, len(times), float(np.sum(times))))
    if config == "lidar":
        result.update(raw_cost_us(env, repeats))
        result["overhead_ratio"] = step_us / result["raw_us"]
    env.close()
    return result


def bench_full_over_lidar(scenario: str, pedestrians: int, steps: int, warmup: int, rounds: int = 5) -> dict:
    """The full-perception step against the lidar-only step, timed in alternating rounds on the same two envs
    (each round drives the same episodes again), so that a slow spell of a shared machine falls on both:
    each configuration's median over the rounds, and the median of the rounds' paired ratios
    (``full_over_lidar``, issue 20's figure)."""
    envs = {config: _make_env(scenario, pedestrians, config) for config in ("lidar", "full")}
    rounds_us: dict[str, list[float]] = {config: [] for config in envs}
    try:
        for _ in range(rounds):
            for config, env in envs.items():
                rounds_us[config].append(_timed(env, steps, warmup)["env_step_us"])
    finally:
        for env in envs.values():
            env.close()
    lidar, full = float(np.median(rounds_us["lidar"])), float(np.median(rounds_us["full"]))
    # Each round's two configurations ran side by side, in the same spell of the machine: the ratio is the
    # median of the rounds' ratios.
    ratios = np.array(rounds_us["full"]) / np.array(rounds_us["lidar"])
    return {"lidar_step_us": lidar, "full_step_us": full, "full_over_lidar": float(np.median(ratios)),
            "round_ratios": [round(float(r), 3) for r in ratios], "rounds": rounds, "steps_per_round": steps}


def _env_factory(env_id: str, pedestrians: int):
    import gymnasium as gym

    def make():
        import proxemo_sim  # noqa: F401  (registers the ids in a fresh worker)

        return gym.make(env_id, num_pedestrians=pedestrians)

    return make


def bench_vector(env_id: str, pedestrians: int, steps: int, warmup: int, sizes=(1, 2)) -> dict[str, float]:
    """Environment steps per second (summed over the envs) through Gymnasium's and SB3's vector
    envs, in-process and in worker processes. Random forward-biased actions, the same for every
    kind of vector env of one size; autoreset included."""
    from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kinds = {
        "gym_sync": lambda fns: SyncVectorEnv(fns),
        "gym_async": lambda fns: AsyncVectorEnv(fns, context="forkserver"),
        "sb3_dummy": lambda fns: DummyVecEnv(fns),
        "sb3_subproc": lambda fns: SubprocVecEnv(fns, start_method="forkserver"),
    }
    results = {}
    for kind, build in kinds.items():
        for n in sizes:
            rng = np.random.default_rng(n)  # the same actions for every kind of vector env of this size
            actions = rng.uniform([0.0, -0.5], [1.0, 0.5], size=(warmup + steps, n, 2)).astype(np.float32)
            venv = build([_env_factory(env_id, pedestrians) for _ in range(n)])
            try:
                if kind.startswith("gym"):
                    venv.reset(seed=list(range(n)))
                else:
                    venv.seed(0)
                    venv.reset()
                for i in range(warmup):
                    venv.step(actions[i])
                t0 = time.perf_counter()
                for i in range(warmup, warmup + steps):
                    venv.step(actions[i])
                wall = time.perf_counter() - t0
            finally:
                venv.close()
            results[f"vector_{kind}_{n}_steps_per_s"] = n * steps / wall
    return results
