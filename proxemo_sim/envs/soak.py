"""``proxemo-sim soak``: random actions through many episodes, watching for leaks, NaN and faults.

One environment is stepped ``steps`` times with actions drawn from its seeded action space; an
episode that ends (terminated or truncated) is reset and the run goes on. Every step is checked
for NaN (observation, reward, and every float in ``info``), new MuJoCo warnings (the sum of
``MjData.warning[i].number`` over all warning kinds, which a reset zeroes) and exceptions (each
recorded, then the episode is reset and the run continues). Memory is the resident set size from
``/proc/self/statm``, sampled every ``sample_every`` steps; the first sample at or after
``warmup_steps`` (compiled kernels, caches and pools have then filled) is the baseline, and
``memory_growth = (final - baseline) / baseline``.

The run fails (exit code 1) on any NaN, warning, exception or physics fault, or when memory grew by
more than ``max_growth``. The report is JSON; ``<report>.provenance.json`` beside it holds what is
needed to run it again (see :mod:`proxemo_sim.provenance`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Any

import numpy as np

from proxemo_sim.envs.registration import DEFAULT_ENV

EXCEPTIONS_LISTED = 20  # exceptions (and NaN finds) kept in the report; all are counted
RESET_RETRIES = 10  # consecutive failed resets before the run gives up


@dataclasses.dataclass
class SoakConfig:
    env: str = DEFAULT_ENV
    steps: int = 100_000
    seed: int = 0
    num_pedestrians: int = 10
    perception: bool = True
    classifier: str = "fast"
    max_episode_steps: int | None = None  # None: the environment's registered time limit
    max_growth: float = 0.05
    sample_every: int | None = None  # None: steps // 200, at least 10
    warmup_steps: int | None = None  # None: 2% of the steps, at least 1,000, at most half of them

    def resolved(self) -> SoakConfig:
        """A copy with the defaults that depend on ``steps`` filled in, after checking every field."""
        if self.max_episode_steps is not None and (isinstance(self.max_episode_steps, bool)
                                                   or not isinstance(self.max_episode_steps, int)
                                                   or self.max_episode_steps < 1):
            raise ValueError(f"--max-episode-steps must be an integer >= 1, got {self.max_episode_steps!r}")
        for name in ("steps", "seed", "num_pedestrians"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "steps" else 0):
                raise ValueError(f"--{name.replace('_', '-')} must be an integer >= {1 if name == 'steps' else 0}, "
                                 f"got {value!r}")
        if not (isinstance(self.max_growth, (int, float)) and math.isfinite(self.max_growth) and self.max_growth >= 0):
            raise ValueError(f"--max-growth must be a fraction >= 0 (0.05 = 5%), got {self.max_growth!r}")
        sample_every = max(10, self.steps // 200) if self.sample_every is None else self.sample_every
        warmup = min(max(1000, self.steps // 50), self.steps // 2) if self.warmup_steps is None else self.warmup_steps
        for name, value in (("sample-every", sample_every), ("warmup-steps", warmup)):
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "sample-every" else 0):
                raise ValueError(f"--{name} must be an integer >= {1 if name == 'sample-every' else 0}, got {value!r}")
        if warmup >= self.steps:
            raise ValueError(f"--warmup-steps ({warmup}) must be below --steps ({self.steps})")
        return dataclasses.replace(self, sample_every=sample_every, warmup_steps=warmup)

    def env_kwargs(self) -> dict[str, Any]:
        kwargs = {"num_pedestrians": self.num_pedestrians, "perception": self.perception,
                  "classifier": self.classifier}
        return kwargs if self.max_episode_steps is None else {**kwargs, "max_episode_steps": self.max_episode_steps}


def resident_bytes() -> int:
    """Resident set size of this process (Linux ``/proc/self/statm``, pages times the page size)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def count_nan(value: Any) -> int:
    """NaN values in a float, an array or any nesting of dicts, lists and tuples of them."""
    if isinstance(value, float):
        return int(math.isnan(value))
    if isinstance(value, np.ndarray):
        return int(np.isnan(value).sum()) if np.issubdtype(value.dtype, np.floating) else 0
    if isinstance(value, np.floating):
        return int(np.isnan(value))
    if isinstance(value, dict):
        return sum(count_nan(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(count_nan(v) for v in value)
    return 0


def _nan_fields(obs: dict, reward: float, info: dict) -> list[str]:
    where = [f"obs[{k}]" for k, v in obs.items() if count_nan(v)]
    where += ["reward"] if count_nan(reward) else []
    return where + [f"info[{k}]" for k, v in info.items() if count_nan(v)]


class _WarningCounter:
    """New MuJoCo warnings since the last look, by kind (a reset zeroes MuJoCo's counters)."""

    def __init__(self, data) -> None:
        import mujoco

        self.data = data
        self.names = [mujoco.mjtWarning(i).name for i in range(len(data.warning.number))]
        self.last = np.zeros(len(self.names), np.int64)
        self.by_kind: dict[str, int] = {}

    def after_reset(self) -> int:
        self.last = np.zeros(len(self.names), np.int64)
        return self.look()

    def look(self) -> int:
        now = np.array(self.data.warning.number, np.int64)
        new = np.where(now >= self.last, now - self.last, now)
        self.last = now
        for i in np.nonzero(new)[0]:
            self.by_kind[self.names[i]] = self.by_kind.get(self.names[i], 0) + int(new[i])
        return int(new.sum())


def run_soak(cfg: SoakConfig, progress: bool = False) -> dict[str, Any]:
    """Soak one environment; returns the report (see the module docstring)."""
    import gymnasium as gym
    from tqdm import tqdm

    import proxemo_sim  # noqa: F401  (registers the environments)

    cfg = cfg.resolved()
    if cfg.env not in gym.registry:
        known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
        raise ValueError(f"--env: unknown environment {cfg.env!r}; expected one of {known}")
    env = gym.make(cfg.env, **cfg.env_kwargs())
    env.action_space.seed(cfg.seed)
    warnings = _WarningCounter(env.unwrapped.world.data)
    counts = dict(steps=0, resets=0, nan=0, warnings=0, exceptions=0, exception_resets=0, physics_faults=0,
                  successes=0, collisions=0, truncations=0)
    exceptions: list[dict] = []
    nan_found: list[dict] = []
    reward_sum = 0.0
    samples: list[tuple[int, int]] = []
    baseline: tuple[int, int] | None = None
    baseline_time = 0.0

    def note_exception(exc: Exception, during: str) -> None:
        counts["exceptions"] += 1
        if len(exceptions) < EXCEPTIONS_LISTED:
            exceptions.append({"step": counts["steps"], "during": during, "type": type(exc).__name__,
                               "message": str(exc)[:500]})

    def reset(seed: int | None) -> None:
        for _ in range(RESET_RETRIES):
            try:
                obs, info = env.reset(seed=seed)
            except Exception as exc:  # noqa: BLE001 (every failure is counted and reported)
                note_exception(exc, "reset")
                seed = None
                continue
            counts["warnings"] += warnings.after_reset()
            counts["nan"] += count_nan(obs) + count_nan(info)
            return
        raise RuntimeError(f"{cfg.env}: {RESET_RETRIES} resets in a row failed; last: {exceptions[-1:]}")

    start = time.perf_counter()
    interrupted = False
    reset(cfg.seed)
    bar = tqdm(total=cfg.steps, desc=f"soak {cfg.env}", unit="step", disable=not progress, mininterval=1.0)
    try:
        while counts["steps"] < cfg.steps:
            counts["steps"] += 1
            step = counts["steps"]
            try:
                obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            except Exception as exc:  # noqa: BLE001
                note_exception(exc, "step")
                counts["exception_resets"] += 1
                reset(None)
            else:
                counts["warnings"] += warnings.look()
                nan = count_nan(obs) + count_nan(reward) + count_nan(info)
                if nan:
                    counts["nan"] += nan
                    if len(nan_found) < EXCEPTIONS_LISTED:
                        nan_found.append({"step": step, "where": _nan_fields(obs, reward, info)})
                reward_sum += float(reward)
                counts["physics_faults"] += bool(info.get("physics_fault"))
                counts["successes"] += bool(info.get("is_success"))
                counts["collisions"] += bool(info.get("collision"))
                if terminated or truncated:
                    counts["resets"] += 1
                    counts["truncations"] += bool(truncated and not terminated)
                    reset(None)
            if step % cfg.sample_every == 0 or step == cfg.steps:
                samples.append((step, resident_bytes()))
                if baseline is None and step >= cfg.warmup_steps:
                    baseline, baseline_time = samples[-1], time.perf_counter()
            bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        samples.append((counts["steps"], resident_bytes()))
    finally:
        bar.close()
        env.close()
    end = time.perf_counter()
    wall = end - start

    final = samples[-1]
    growth = (final[1] - baseline[1]) / baseline[1] if baseline is not None else None
    mb = 1 / 2**20
    report = {
        **counts,
        "memory_growth": growth,
        "memory": {
            "baseline_mb": baseline[1] * mb if baseline else None,
            "baseline_step": baseline[0] if baseline else None,
            "final_mb": final[1] * mb,
            "peak_mb": max(b for _, b in samples) * mb,
            "samples": [[s, round(b * mb, 2)] for s, b in samples],
        },
        "warnings_by_kind": warnings.by_kind,
        "exception_list": exceptions,
        "nan_list": nan_found,
        "reward_sum": reward_sum,
        "wall_s": wall,
        "steps_per_s": counts["steps"] / wall if wall > 0 else None,
        # without the environment's construction and the first compilations and classifier loads
        "steps_per_s_after_warmup": ((counts["steps"] - baseline[0]) / (end - baseline_time)
                                     if baseline and end > baseline_time else None),
        "interrupted": interrupted,
        "config": dataclasses.asdict(cfg),
        "env_kwargs": {**gym.spec(cfg.env).kwargs, "max_episode_steps": gym.spec(cfg.env).max_episode_steps,
                       **cfg.env_kwargs()},
    }
    report["failures"] = failures(report, cfg.max_growth)
    report["passed"] = not report["failures"]
    return report


def failures(report: dict[str, Any], max_growth: float) -> list[str]:
    """Why a soak report fails, one line per reason (empty: it passes)."""
    out = [f"{report[k]} {k.replace('_', ' ')}" for k in ("nan", "warnings", "exceptions", "physics_faults")
           if report[k]]
    growth = report["memory_growth"]
    if growth is None:
        out.append("no memory baseline (the run ended before the warm-up did)")
    elif growth > max_growth:
        out.append(f"memory grew by {growth:.1%} after the warm-up (limit {max_growth:.1%})")
    if report["interrupted"]:
        out.append(f"interrupted after {report['steps']} steps")
    return out


def soak_argv(cfg: SoakConfig, json_path: str | None) -> list[str]:
    """The ``proxemo-sim`` arguments that run this resolved configuration again."""
    argv = ["soak", "--env", cfg.env, "--steps", str(cfg.steps), "--seed", str(cfg.seed),
            "--num-pedestrians", str(cfg.num_pedestrians), "--perception" if cfg.perception else "--no-perception",
            "--classifier", cfg.classifier, "--max-growth", repr(cfg.max_growth),
            *(["--max-episode-steps", str(cfg.max_episode_steps)] if cfg.max_episode_steps else []),
            "--sample-every", str(cfg.sample_every), "--warmup-steps", str(cfg.warmup_steps)]
    return argv + (["--json", json_path] if json_path else [])
