"""Run policies on environments and score them: the evaluation harness.

Episodes are independent and seeded (episode ``i`` of a run with seed ``s`` resets with seed
``s + i``), so they can run in any order and give the same figures. A policy is named by a string
that can be rebuilt in any process: a scripted policy's name (``greedy``, ``dwa``, ``dwa-fixed``,
``dwa-fixed-1m``, ``dwa-facing``, ``dwa-proxemo``, ``dwa-oracle``) or the folder of an agent saved by
``proxemo-sim train-rl``.

Two engines run the episodes: ``local`` (one after another in this process) and ``ray`` (one Ray
task an episode; Ray is the optional extra ``proxemo-sim[ray]`` and is imported only when asked for).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import gymnasium as gym

from proxemo_sim.eval.metrics import EpisodeLog, aggregate

SCRIPTED = ("greedy", "dwa", "dwa-fixed", "dwa-fixed-1m", "dwa-facing", "dwa-proxemo", "dwa-oracle")
ENGINES = ("local", "ray")
RAY_MISSING = "--engine ray needs the optional extra: pip install 'proxemo-sim[ray]'"


# What an agent folder's env_kwargs may set on the environment it is scored on: what shapes its observation
# (its sensors and their layout). Reward, task, crowd and physics settings come from the evaluation alone,
# so an agent cannot rewrite its exam (a goal_tolerance of 1e9 in agent.json would report 100% success).
OBSERVATION_KWARGS = frozenset({"observations", "classifier", "classifier_period", "classifier_weights",
                                "max_tracked", "lidar_fov_deg", "lidar_beams", "lidar_min_range", "lidar_max_range",
                                "costmap_size", "costmap_resolution", "perception"})


def observation_kwargs(env_kwargs: dict) -> dict:
    """The part of an agent's ``env_kwargs`` an evaluation applies (``OBSERVATION_KWARGS``); the rest is what
    it was trained on, and is reported, not applied."""
    ignored = sorted(set(env_kwargs) - OBSERVATION_KWARGS)
    if ignored:
        import warnings

        warnings.warn(f"the agent was trained with {ignored}; the evaluation does not take them from the agent "
                      "folder (the task is the evaluator's)", stacklevel=3)
    return {k: v for k, v in env_kwargs.items() if k in OBSERVATION_KWARGS}


class MissingExtraError(ImportError):
    """An optional extra (``proxemo-sim[ray]``) is needed but not installed."""


def agent_folder(spec: str) -> Path | None:
    """The agent folder a policy string names: a path, or a shipped agent's name (``ppo_socialnav``,
    found in ``policies/`` of the checkout or the installed package); None if neither."""
    if Path(spec).is_dir():
        return Path(spec)
    from proxemo_sim.paths import policy_dir

    if spec and "/" not in spec and "\\" not in spec and spec not in (".", ".."):
        shipped = policy_dir() / spec
        if (shipped / "agent.json").is_file():
            return shipped
    return None


def load_policy(spec: str, env_id: str | None = None) -> tuple[Any, dict]:
    """(policy with SB3's ``predict``, the env kwargs the policy needs) for a name or a saved agent, to run on
    ``env_id`` (``dwa-fixed``'s radius is that scene's population mean)."""
    import proxemo_sim  # noqa: F401  (registers the environments)

    if spec == "greedy":
        from proxemo_sim.policies.greedy import GreedyGoalPolicy

        return GreedyGoalPolicy(), {}
    if spec.startswith("dwa"):
        from proxemo_sim.policies.scripted import POLICY_NAMES, env_kwargs_for, make_policy

        if spec not in POLICY_NAMES:
            raise ValueError(f"unknown policy {spec!r}; expected one of {', '.join(SCRIPTED)} or a saved agent "
                             "folder")
        return make_policy(spec, env_id=env_id), env_kwargs_for(spec)
    folder = agent_folder(spec)
    if folder is not None:
        from proxemo_sim.rl.agents import load_agent

        agent = load_agent(folder)
        return agent, observation_kwargs(agent.env_kwargs)
    raise ValueError(f"unknown policy {spec!r}; expected one of {', '.join(SCRIPTED)} or a saved agent folder "
                     "(made by proxemo-sim train-rl)")


def run_episode(policy_spec: str, env_id: str, seed: int, env_kwargs: dict | None = None,
                policy: Any = None) -> dict[str, float]:
    """One seeded episode; returns its metrics (see :mod:`proxemo_sim.eval.metrics`)."""
    import proxemo_sim  # noqa: F401

    if policy is None:
        policy, needed = load_policy(policy_spec, env_id)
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
             env_kwargs: dict | None = None, progress: bool = True, workers: int | None = None,
             journal: str | Path | None = None, resume: bool = False) -> dict:
    """Run ``episodes`` seeded episodes and aggregate them; ``engine`` is ``local`` or ``ray``.

    ``workers`` caps the CPUs of a Ray started here (default: all cores); it is not used by the
    local engine nor when joining the cluster named by ``RAY_ADDRESS``. ``journal``: a JSON-lines file that
    gets each finished episode as it ends (the local engine; Ray's at the end), so an interrupted run keeps
    them; with ``resume`` the episodes already there are kept and not run again (episodes are independent
    given their seeds, so the figures are those of an uninterrupted run).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; expected one of {', '.join(ENGINES)}")
    if env_id not in gym.registry:
        import proxemo_sim  # noqa: F401

        if env_id not in gym.registry:
            known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
            raise ValueError(f"unknown environment {env_id!r}; expected one of {known}")
    seeds = [seed + i for i in range(episodes)]
    desc = f"{policy_spec} on {env_id}"
    done = _read_journal(journal, policy_spec, env_id, seeds) if (journal is not None and resume) else {}
    if journal is not None and not resume:
        Path(journal).unlink(missing_ok=True)
    results = [done[s] for s in seeds if s in done]
    todo = [s for s in seeds if s not in done]
    if todo and engine == "local":
        from tqdm import tqdm

        policy, needed = load_policy(policy_spec, env_id)
        for s in tqdm(todo, desc=desc, unit="ep", disable=not progress):
            result = run_episode(policy_spec, env_id, s, {**needed, **(env_kwargs or {})}, policy=policy)
            _append_journal(journal, policy_spec, env_id, result)
            results.append(result)
    elif todo:
        for result in _run_on_ray(policy_spec, env_id, todo, env_kwargs, progress, workers, desc):
            _append_journal(journal, policy_spec, env_id, result)
            results.append(result)
    results.sort(key=lambda r: r["seed"])
    summary = aggregate([{k: v for k, v in r.items() if k != "seed"} for r in results])
    summary.update(policy=policy_spec, env=env_id, seed=seed, engine=engine,
                   per_episode=[{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
                                for r in results])
    return summary


def _append_journal(journal: str | Path | None, policy: str, env_id: str, result: dict) -> None:
    if journal is None:
        return
    import json

    with open(journal, "a", encoding="utf-8") as f:
        f.write(json.dumps({"policy": policy, "env": env_id, "result": result}, allow_nan=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _read_journal(journal: str | Path, policy: str, env_id: str, seeds: list[int]) -> dict[int, dict]:
    """The finished episodes of ``journal`` by seed, checked to be this run's (policy, environment, seeds);
    a last line cut short by the interruption is dropped."""
    import json

    from proxemo_sim.files import atomic_write_text

    path = Path(journal)
    if not path.is_file():
        return {}
    done: dict[int, dict] = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, 1):
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                # The episode being written when the run stopped: cut it off, so that the next episode's
                # line does not join it.
                atomic_write_text(path, "".join(f"{kept}\n" for kept in lines[:-1]))
                break
            raise ValueError(f"{path}:{number}: not a journal line; delete the file to start over") from None
        if not isinstance(entry, dict) or entry.get("policy") != policy or entry.get("env") != env_id:
            raise ValueError(f"{path}:{number}: an episode of another run (policy {entry.get('policy')!r}, env "
                             f"{entry.get('env')!r}); expected {policy!r} on {env_id!r}, or delete the file")
        result = entry.get("result")
        if not isinstance(result, dict) or not isinstance(result.get("seed"), int):
            raise ValueError(f"{path}:{number}: a journal line without an episode's result")
        if result["seed"] in seeds:
            done[result["seed"]] = result
    return done


def _check_policy_spec(spec: str) -> None:
    """Refuse an unknown policy before any Ray starts (a worker's error would arrive wrapped and late)."""
    if spec not in SCRIPTED and agent_folder(spec) is None:
        raise ValueError(f"unknown policy {spec!r}; expected one of {', '.join(SCRIPTED)} or a saved agent folder "
                         "(made by proxemo-sim train-rl)")


def _run_on_ray(policy_spec: str, env_id: str, seeds: list[int], env_kwargs: dict | None, progress: bool,
                workers: int | None, desc: str) -> list[dict]:
    """One Ray task an episode, each rebuilding its policy and env from the strings.

    A Ray already initialised in this process is used as it is. Otherwise ``RAY_ADDRESS`` names a
    cluster to join; without it a local Ray is started with ``workers`` CPUs. Only a Ray started
    here is shut down (for a joined cluster that only disconnects this process).
    """
    _check_policy_spec(policy_spec)
    try:
        import ray
    except ImportError as exc:
        raise MissingExtraError(RAY_MISSING) from exc
    from tqdm import tqdm

    started_here = False
    if not ray.is_initialized():
        quiet = {"log_to_driver": False, "logging_level": "warning"}
        if os.environ.get("RAY_ADDRESS"):
            # "auto" resolves to RAY_ADDRESS and fails rather than starting a local Ray instead.
            try:
                ray.init(address="auto", **quiet)
            except ConnectionError as exc:
                raise ConnectionError(f"RAY_ADDRESS={os.environ['RAY_ADDRESS']!r}: no Ray cluster answered "
                                      f"({exc}); unset RAY_ADDRESS to start a local Ray") from exc
        else:
            # "local" starts a fresh instance even if `ray start` left one running on this machine.
            num_cpus = min(workers or os.cpu_count() or 1, len(seeds))
            ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, **quiet)
        started_here = True
    try:
        remote_episode = ray.remote(num_cpus=1)(run_episode)
        pending = [remote_episode.remote(policy_spec, env_id, s, env_kwargs) for s in seeds]
        results = []
        with tqdm(total=len(seeds), desc=desc, unit="ep", disable=not progress) as bar:
            try:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    results.extend(ray.get(done))
                    bar.update(len(done))
            except BaseException:
                for ref in pending:
                    ray.cancel(ref)
                raise
        return results  # in finishing order; evaluate sorts them by seed
    finally:
        if started_here:
            ray.shutdown()
