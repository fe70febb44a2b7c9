"""Run one seeded episode of a policy with the rerun logger attached, into a file or a viewer.

Used by ``proxemo-sim demo`` and ``proxemo-sim record``. A file is written to a temporary name
beside its destination and renamed once rerun has flushed it, so a failed run leaves no
half-written ``.rrd``.
"""

from __future__ import annotations

import importlib.util
import math
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import rerun as rr

from proxemo_sim.viz.blueprint import episode_blueprint
from proxemo_sim.viz.rerun_logger import RecorderConfig, RerunWrapper

APPLICATION_ID = "proxemo_sim"


def default_policy() -> str:
    """``dwa-proxemo`` when the planners are installed (``proxemo_sim.policies.scripted``), else ``greedy``."""
    return "dwa-proxemo" if importlib.util.find_spec("proxemo_sim.policies.scripted") is not None else "greedy"


def check_env_id(env_id: str) -> None:
    import proxemo_sim  # noqa: F401  (registers the environments)

    if env_id not in gym.registry:
        known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
        raise ValueError(f"unknown environment {env_id!r}; expected one of {known}")


def default_recording_path(env_id: str, seed: int, folder: str | Path = "runs/demo") -> Path:
    """``<folder>/<env name>-seed<N>.rrd``, e.g. ``runs/demo/SocialNav-v4-seed0.rrd``."""
    return Path(folder) / f"{env_id.split('/')[-1]}-seed{seed}.rrd"


def new_recording(env_id: str, policy: str, seed: int) -> rr.RecordingStream:
    """A recording whose id names the episode (so re-recording it replaces it in the viewer)."""
    return rr.RecordingStream(APPLICATION_ID, recording_id=f"{env_id.split('/')[-1]}-{policy}-seed{seed}")


def _check_max_steps(max_steps: int | None) -> None:
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")


def run_episode(rec: rr.RecordingStream, env_id: str, policy_name: str, seed: int,
                config: RecorderConfig | None = None, env_kwargs: dict | None = None,
                max_steps: int | None = None, loaded: tuple[Any, dict] | None = None,
                gif: str | Path | None = None) -> dict[str, Any]:
    """Run one episode into ``rec``; returns the episode's metrics (:class:`EpisodeLog`) plus
    ``outcome``, ``steps``, ``return`` and ``sim_time``. ``loaded``: the (policy, env kwargs) of
    ``load_policy(policy_name)`` if already made; ``gif``: also write the episode there as an animation
    (top-down view and robot camera, :mod:`proxemo_sim.viz.animation`)."""
    from proxemo_sim.eval.metrics import EpisodeLog
    from proxemo_sim.eval.runner import load_policy

    check_env_id(env_id)
    _check_max_steps(max_steps)
    policy, needed = load_policy(policy_name) if loaded is None else loaded
    kwargs = {**needed, **(env_kwargs or {})}
    if max_steps is not None:
        kwargs["max_episode_steps"] = max_steps
    if config is not None and config.camera_frames:
        # The camera frames come from the model's offscreen buffer, which the render size sets.
        kwargs.setdefault("render_width", max(640, config.camera_size[0]))
        kwargs.setdefault("render_height", max(480, config.camera_size[1]))
    if gif is not None:
        from proxemo_sim.viz.animation import FrameCollector, gif_env_kwargs

        if Path(gif).suffix.lower() != ".gif":
            raise ValueError(f"--gif must name a .gif file, got {str(gif)!r}")
        for key, value in gif_env_kwargs().items():
            kwargs.setdefault(key, value)
        inner = FrameCollector(gym.make(env_id, **kwargs))
    else:
        inner = gym.make(env_id, **kwargs)
    env = RerunWrapper(inner, rec, config, policy=policy)
    try:
        obs, info = env.reset(seed=seed)
        log = EpisodeLog(dt=env.unwrapped.control_period)
        log.start(info)
        total, steps, state, first = 0.0, 0, None, True
        while True:
            action, state = policy.predict(obs, state=state, episode_start=first, deterministic=True)
            first = False
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            steps += 1
            log.step(info, terminated, truncated)
            if terminated or truncated:
                break
        result: dict[str, Any] = dict(log.metrics())
        result.update(outcome=log.outcome, steps=steps, sim_time=float(info["sim_time"]), seed=seed,
                      policy=policy_name, env=env_id)
        result["return"] = total
        if info.get("collided_with"):
            result["collided_with"] = info["collided_with"]
        if gif is not None:
            from proxemo_sim.viz.animation import write_gif

            write_gif(gif, inner.frames, fps=1.0 / env.unwrapped.control_period)
        return result
    finally:
        env.close()


def record_to_file(path: str | Path, env_id: str, policy_name: str, seed: int,
                   config: RecorderConfig | None = None, env_kwargs: dict | None = None,
                   max_steps: int | None = None, gif: str | Path | None = None) -> dict[str, Any]:
    """Record one episode into ``path`` (.rrd, folders created); returns the metrics of :func:`run_episode`."""
    from proxemo_sim.eval.runner import load_policy

    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"recording path must end in .rrd, got {str(path)!r}")
    check_env_id(env_id)
    _check_max_steps(max_steps)
    loaded = load_policy(policy_name)  # a bad name fails before anything is written
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    rec = new_recording(env_id, policy_name, seed)
    rec.save(tmp, default_blueprint=episode_blueprint(camera_frames=bool(config and config.camera_frames)))
    try:
        result = run_episode(rec, env_id, policy_name, seed, config, env_kwargs, max_steps, loaded, gif=gif)
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    return result


def format_metrics(result: dict[str, Any]) -> str:
    """The demo's summary lines: outcome, then the social-navigation metrics."""
    outcome = result["outcome"]
    if outcome == "collision" and result.get("collided_with"):
        outcome = f"collision with {result['collided_with']}"
    lines = [f"{result['env']} seed {result['seed']} policy {result['policy']}: {outcome} after {result['steps']} "
             f"steps ({result['sim_time']:.1f} s simulated), return {result['return']:.2f}"]
    skip = {"outcome", "steps", "sim_time", "seed", "policy", "env", "return", "collided_with",
            "success", "collision", "timeout"}
    from proxemo_sim.eval.metrics import DESCRIPTIONS

    for key, value in result.items():
        if key in skip:
            continue
        text = "n/a" if isinstance(value, float) and math.isnan(value) else f"{value:.3f}"
        unit, meaning = DESCRIPTIONS.get(key, ("", ""))
        lines.append(f"  {key:<36} {text:>8} {unit:<6} {meaning}".rstrip())
    return "\n".join(lines)


def finite_or_none(result: dict[str, Any]) -> dict[str, Any]:
    """The metrics with NaN as None (for JSON)."""
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in result.items()}
