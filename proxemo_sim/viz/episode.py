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
    ``load_policy(policy_name, env_id)`` if already made; ``gif``: also write the episode there as an animation
    (top-down view and robot camera, :mod:`proxemo_sim.viz.animation`)."""
    from proxemo_sim.eval.metrics import EpisodeLog
    from proxemo_sim.eval.runner import load_policy

    check_env_id(env_id)
    _check_max_steps(max_steps)
    policy, needed = load_policy(policy_name, env_id) if loaded is None else loaded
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
        people = PeopleLog(info, perception=env.unwrapped.perception_enabled)
        total, steps, state, first = 0.0, 0, None, True
        while True:
            action, state = policy.predict(obs, state=state, episode_start=first, deterministic=True)
            first = False
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            steps += 1
            log.step(info, terminated, truncated)
            people.step(info)
            if terminated or truncated:
                break
        result: dict[str, Any] = dict(log.metrics())
        result["people"] = people.summary()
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
    loaded = load_policy(policy_name, env_id)  # a bad name fails before anything is written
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


class PeopleLog:
    """Per person over an episode, for the demo's summary: the true emotion, what perception read (when it
    first classified them, and its last reading), and the robot's closest approach with the person's true
    comfort space at that moment. ``perception``: whether the env ran the camera and classifier at all."""

    def __init__(self, info: dict, perception: bool = True):
        n = len(info["true_emotions"])
        self.perception = bool(perception)
        self.true = [int(e) for e in info["true_emotions"]]
        self.closest = np.full(n, np.inf)
        self.closest_time = np.zeros(n)
        self.comfort_then = np.zeros(n)
        self.first_read: list[float | None] = [None] * n
        self.last_read: list[tuple[int, float] | None] = [None] * n
        self.intruded_steps = np.zeros(n, dtype=np.int64)

    def step(self, info: dict) -> None:
        t = float(info["sim_time"])
        clear = np.asarray(info["clearances"], dtype=np.float64)
        nearer = clear < self.closest
        self.closest[nearer] = clear[nearer]
        self.closest_time[nearer] = t
        self.comfort_then[nearer] = np.asarray(info["true_comfort"], dtype=np.float64)[nearer]
        self.intruded_steps += np.asarray(info["comfort_intrusions"], dtype=bool)
        for j, (emotion, confidence) in enumerate(zip(info["predicted_emotions"], info["predicted_confidence"],
                                                      strict=True)):
            if emotion >= 0:
                if self.first_read[j] is None:
                    self.first_read[j] = t
                self.last_read[j] = (int(emotion), float(confidence))

    def summary(self) -> list[dict[str, Any]]:
        from proxemo_sim.gait.skeleton import EMOTIONS

        out = []
        for j, true in enumerate(self.true):
            read = self.last_read[j]
            out.append({"true_emotion": EMOTIONS[true], "perception": self.perception,
                        "read_as": None if read is None else EMOTIONS[read[0]],
                        "confidence": None if read is None else read[1], "first_read_s": self.first_read[j],
                        "closest_m": float(self.closest[j]), "closest_at_s": float(self.closest_time[j]),
                        "comfort_then_m": float(self.comfort_then[j]), "intruded_steps": int(self.intruded_steps[j])})
        return out


def format_people(people: list[dict[str, Any]], body_radius: float) -> list[str]:
    """One line per person: who they were, what ProxEmo read, how close the robot came to their comfort space."""
    if not people:
        return []
    lines = ["  people: true emotion; what ProxEmo read (first at, last reading); the robot's closest approach to",
             "  their body, and their true comfort space at that moment (from their centre):"]
    for j, p in enumerate(people):
        if not p.get("perception", True):
            read = "not read (this policy runs no perception)"
        elif p["read_as"] is None:
            read = "never classified"
        else:
            read = f"first read at {p['first_read_s']:.1f} s, last as {p['read_as']} ({p['confidence']:.2f})"
        margin = p["closest_m"] + body_radius - p["comfort_then_m"]
        verdict = (f"{margin:.2f} m outside it then, never inside" if margin >= 0 and not p["intruded_steps"] else
                   f"inside it for {p['intruded_steps']} steps of the episode")
        lines.append(f"    #{j} {p['true_emotion']}: {read}; closest {p['closest_m']:.2f} m at "
                     f"{p['closest_at_s']:.1f} s, comfort space {p['comfort_then_m']:.2f} m: {verdict}")
    return lines


def format_metrics(result: dict[str, Any]) -> str:
    """The demo's summary lines: outcome, then the social-navigation metrics."""
    outcome = result["outcome"]
    if outcome == "collision" and result.get("collided_with"):
        outcome = f"collision with {result['collided_with']}"
    lines = [f"{result['env']} seed {result['seed']} policy {result['policy']}: {outcome} after {result['steps']} "
             f"steps ({result['sim_time']:.1f} s simulated), return {result['return']:.2f}"]
    skip = {"outcome", "steps", "sim_time", "seed", "policy", "env", "return", "collided_with",
            "success", "collision", "timeout", "people"}
    from proxemo_sim.eval.metrics import DESCRIPTIONS

    for key, value in result.items():
        missing = isinstance(value, float) and math.isnan(value)
        if key in skip or (missing and key.startswith("comfort_intrusion_")):
            continue  # (per-emotion figures of emotions nobody in the episode had)
        text = "n/a" if missing else f"{value:.3f}"
        unit, meaning = DESCRIPTIONS.get(key, ("", ""))
        lines.append(f"  {key:<36} {text:>8} {unit:<6} {meaning}".rstrip())
    from proxemo_sim.sim.world import PEDESTRIAN_RADIUS

    lines += format_people(result.get("people", []), PEDESTRIAN_RADIUS)
    return "\n".join(lines)


def finite_or_none(result: dict[str, Any]) -> dict[str, Any]:
    """The metrics with NaN as None (for JSON)."""
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in result.items()}
