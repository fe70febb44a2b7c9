"""Run policies on environments and score them: the evaluation harness.

Episodes are independent and seeded (episode ``i`` of a run with seed ``s`` resets with seed
``s + i``), so they can run in any order and give the same figures. A policy is named by a string
that can be rebuilt in any process: a scripted policy's name (``greedy``, ``dwa``, ``dwa-fixed``,
``dwa-proxemo``, ``dwa-oracle``) or the folder of an agent saved by ``proxemo-sim train-rl``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym

from proxemo_sim.eval.metrics import EpisodeLog, aggregate

SCRIPTED = ("greedy", "dwa", "dwa-fixed", "dwa-proxemo", "dwa-oracle")


def load_policy(spec: str) -> tuple[Any, dict]:
    """(policy with SB3's ``predict``, the env kwargs the policy needs) for a name or a saved agent."""
    import proxemo_sim  # noqa: F401  (registers the environments)

    if spec == "greedy":
        from proxemo_sim.nav.greedy import GreedyGoalPolicy

        return GreedyGoalPolicy(), {}
    if spec.startswith("dwa"):
        from proxemo_sim.nav.policies import POLICY_NAMES, env_kwargs_for, make_policy

        if spec not in POLICY_NAMES:
            raise ValueError(f"unknown policy {spec!r}; expected one of {', '.join(SCRIPTED)} or a saved agent "
                             "folder")
        return make_policy(spec), env_kwargs_for(spec)
    if Path(spec).is_dir():
        from proxemo_sim.rl.agents import load_agent

        agent = load_agent(spec)
        return agent, agent.env_kwargs
    raise ValueError(f"unknown policy {spec!r}; expected one of {', '.join(SCRIPTED)} or a saved agent folder "
                     "(made by proxemo-sim train-rl)")


def run_episode(policy_spec: str, env_id: str, seed: int, env_kwargs: dict | None = None,
                policy: Any = None) -> dict[str, float]:
    """One seeded episode; returns its metrics (see :mod:`proxemo_sim.eval.metrics`)."""
    import proxemo_sim  # noqa: F401

    if policy is None:
        policy, needed = load_policy(policy_spec)
    else:
        needed = {}
    kwargs = {**needed, **(env_kwargs or {})}
    env = gym.make(env_id, **kwargs)
    try:
        obs, info = env.reset(seed=seed)
        log = EpisodeLog(dt=env.unwrapped.control_period)
        log.start(info)
        episode_start = True
        state = None
        while True:
            action, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
            episode_start = False
            obs, _, terminated, truncated, info = env.step(action)
            log.step(info, terminated, truncated)
            if terminated or truncated:
                break
        result = log.metrics()
        result["seed"] = seed
        return result
    finally:
        env.close()


def evaluate(policy_spec: str, env_id: str, episodes: int, seed: int = 0, engine: str = "local",
             env_kwargs: dict | None = None, progress: bool = True) -> dict:
    """Run ``episodes`` seeded episodes and aggregate them; ``engine`` is ``local`` or ``ray``."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if env_id not in gym.registry:
        import proxemo_sim  # noqa: F401

        if env_id not in gym.registry:
            known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
            raise ValueError(f"unknown environment {env_id!r}; expected one of {known}")
    seeds = [seed + i for i in range(episodes)]
    if engine == "local":
        from tqdm import tqdm

        policy, needed = load_policy(policy_spec)
        results = []
        for s in tqdm(seeds, desc=f"{policy_spec} on {env_id}", unit="ep", disable=not progress):
            results.append(run_episode(policy_spec, env_id, s, {**needed, **(env_kwargs or {})}, policy=policy))
    else:
        raise ValueError(f"unknown engine {engine!r}; expected 'local'")
    results.sort(key=lambda r: r["seed"])
    summary = aggregate([{k: v for k, v in r.items() if k != "seed"} for r in results])
    summary.update(policy=policy_spec, env=env_id, seed=seed, engine=engine,
                   per_episode=[{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
                                for r in results])
    return summary
