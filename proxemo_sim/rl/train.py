"""``proxemo-sim train-rl``: train a stable-baselines3 agent on a proxemo_sim environment.

The run folder gets the agent (``policy.safetensors`` + ``agent.json``), ``config.json`` (the
resolved arguments, seeds, package versions, git revision, machine, wall time and the periodic
evaluations), ``evaluations.npz`` from SB3's ``EvalCallback`` (which reads ``info["is_success"]``),
and TensorBoard logs when asked.

``features`` picks the observation: ``lidar`` (lidar, goal, velocity), ``pedestrians`` (plus the
tracked-pedestrian table without emotions: the classifier is off) or ``emotions`` (the same table
with the fast ProxEmo classifier's probabilities), so the worth of the emotion features can be
measured with everything else equal.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from proxemo_sim.envs.registration import DEFAULT_ENV

FEATURES = {
    "lidar": {},
    "pedestrians": {"observations": ("lidar", "goal", "velocity", "pedestrians"), "classifier": "none"},
    "emotions": {"observations": ("lidar", "goal", "velocity", "pedestrians"), "classifier": "fast"},
}


@dataclass
class RLTrainConfig:
    """Arguments of a training run; every field is a ``train-rl`` option."""

    algo: str = "ppo"  # ppo | sac
    env: str = DEFAULT_ENV  # environment id
    timesteps: int = 100_000  # environment steps in total, over all envs
    out: str = "runs/rl"  # run folder
    overwrite: bool = False  # replace an agent already in ``out``
    n_envs: int = 1  # parallel environments
    vec_env: str = "dummy"  # dummy (one process; on 2 cores it is as fast) | subproc (a worker process per env)
    seed: int = 0  # seeds the env resets, the policy's initial weights and SB3's sampling
    features: str = "lidar"  # lidar | pedestrians | emotions
    learning_rate: float = 3e-4
    gamma: float = 0.99
    n_steps: int = 2048  # PPO: steps per env per update
    batch_size: int = 256
    net_arch: list[int] = field(default_factory=lambda: [256, 256])
    n_epochs: int = 10  # PPO: passes over each rollout
    ent_coef: float = 0.0  # PPO: entropy bonus
    extractor: str = "social"  # social (fixed scaling, min-pooled scan: rl/features.py) | flat (raw values)
    lidar_pool: int = 8  # social extractor: beams per min-pooled group
    lidar_clip: float = 5.0  # social extractor: ranges clipped here (m) before scaling to [0, 1]
    action_map: str = "forward"  # forward (never reverse: the scan looks ahead) | identity (rl/actions.py)
    eval_every: int = 20_000  # environment steps between evaluations (0: none)
    eval_episodes: int = 10
    tensorboard: bool = False
    progress: bool = True

    def validate(self) -> None:
        from proxemo_sim.rl.agents import ALGORITHMS

        if self.algo not in ALGORITHMS:
            raise ValueError(f"--algo must be one of {', '.join(ALGORITHMS)}, got {self.algo!r}")
        if self.features not in FEATURES:
            raise ValueError(f"--features must be one of {', '.join(FEATURES)}, got {self.features!r}")
        from proxemo_sim.rl.actions import ACTION_MAPS
        from proxemo_sim.rl.features import EXTRACTORS

        if self.action_map not in ACTION_MAPS:
            raise ValueError(f"--action-map must be one of {', '.join(ACTION_MAPS)}, got {self.action_map!r}")
        if self.vec_env not in ("dummy", "subproc"):
            raise ValueError(f"--vec-env must be dummy or subproc, got {self.vec_env!r}")
        if self.extractor not in EXTRACTORS:
            raise ValueError(f"--extractor must be one of {', '.join(EXTRACTORS)}, got {self.extractor!r}")
        if not self.lidar_clip > 0 or self.ent_coef < 0:
            raise ValueError("--lidar-clip must be > 0 and --ent-coef >= 0")
        for name in ("timesteps", "n_envs", "n_steps", "batch_size", "eval_episodes", "n_epochs", "lidar_pool"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)!r}")
        if self.eval_every < 0:
            raise ValueError(f"--eval-every must be >= 0, got {self.eval_every!r}")
        if not (0 < self.learning_rate < 1 and 0 < self.gamma <= 1):
            raise ValueError("--learning-rate must be in (0, 1) and --gamma in (0, 1]")


def progress_callback(total: int, enabled: bool = True, desc: str = "train-rl"):
    """An SB3 callback showing a tqdm bar over environment steps (SB3's own bar needs ``rich``)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc=desc, unit="step", disable=not enabled)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return Progress()


def snapshot_callback(out: Path, save):
    """After each evaluation, save the agent into ``out/latest`` and, on a new best success rate
    (ties go to the later one), into ``out/best``: long runs keep their best policy if stopped."""
    from stable_baselines3.common.callbacks import BaseCallback

    started = time.perf_counter()

    class Snapshot(BaseCallback):
        best = -1.0

        def _on_step(self) -> bool:
            successes = self.parent.evaluations_successes[-1] if self.parent.evaluations_successes else []
            rate = float(sum(successes) / len(successes)) if successes else 0.0
            elapsed = time.perf_counter() - started
            # One line per evaluation, progress bar or not: how far, how fast (steps/s, evaluation included).
            print(f"train-rl: {self.num_timesteps:,} steps in {elapsed:.0f} s ({self.num_timesteps / elapsed:.0f} "
                  f"steps/s), evaluation success {rate:.2f} over {len(successes)} episodes", flush=True)
            extra = {"snapshot_timesteps": int(self.num_timesteps), "snapshot_success_rate": rate}
            save(self.model, out / "latest", extra)
            if rate >= self.best:
                self.best = rate
                save(self.model, out / "best", extra)
            return True

    return Snapshot()


def policy_kwargs_for(cfg: RLTrainConfig) -> dict:
    """The policy's arguments as JSON (the extractor by name; see ``rl.features.policy_kwargs_from_json``)."""
    kwargs: dict = {"net_arch": list(cfg.net_arch), "features_extractor": cfg.extractor}
    if cfg.extractor == "social":
        kwargs["features_extractor_kwargs"] = {"lidar_pool": cfg.lidar_pool, "lidar_clip": cfg.lidar_clip}
    return kwargs


def train(cfg: RLTrainConfig) -> dict:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor

    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.files import atomic_write_text
    from proxemo_sim.proxemo.train import git_revision, machine_description, package_versions
    from proxemo_sim.rl.agents import algorithm_class, save_agent
    from proxemo_sim.rl.features import policy_kwargs_from_json

    cfg.validate()
    if cfg.env not in gym.registry:
        known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
        raise ValueError(f"unknown environment {cfg.env!r}; expected one of {known}")
    tensorboard_dir = None
    if cfg.tensorboard:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            raise ValueError("--tensorboard needs the tensorboard package: pip install tensorboard") from None
        tensorboard_dir = str(Path(cfg.out) / "tensorboard")
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; expected a run folder")
    if (out / "agent.json").exists() and not cfg.overwrite:
        raise ValueError(f"{out} already holds an agent (agent.json); pass --overwrite to replace it or choose "
                         "another --out folder")
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(FEATURES[cfg.features])
    from functools import partial

    from proxemo_sim.rl.actions import MappedActions

    wrap = partial(MappedActions, name=cfg.action_map)
    if cfg.vec_env == "subproc":
        from stable_baselines3.common.vec_env import SubprocVecEnv

        # "module:id": a worker started by forkserver imports proxemo_sim (registering the ids) itself.
        venv = make_vec_env(f"proxemo_sim:{cfg.env}", n_envs=cfg.n_envs, seed=cfg.seed, env_kwargs=env_kwargs,
                            wrapper_class=wrap, vec_env_cls=SubprocVecEnv,
                            vec_env_kwargs={"start_method": "forkserver"})
    else:
        venv = make_vec_env(cfg.env, n_envs=cfg.n_envs, seed=cfg.seed, env_kwargs=env_kwargs, wrapper_class=wrap)
    policy_kwargs = policy_kwargs_for(cfg)
    algo = algorithm_class(cfg.algo)
    common = dict(learning_rate=cfg.learning_rate, gamma=cfg.gamma, batch_size=cfg.batch_size, seed=cfg.seed,
                  policy_kwargs=policy_kwargs_from_json(policy_kwargs), device="cpu", verbose=0,
                  tensorboard_log=tensorboard_dir)
    if cfg.algo == "ppo":
        model = algo("MultiInputPolicy", venv, n_steps=cfg.n_steps, n_epochs=cfg.n_epochs, ent_coef=cfg.ent_coef,
                     **common)
    else:
        model = algo("MultiInputPolicy", venv, **common)
    callbacks = [progress_callback(cfg.timesteps, cfg.progress)]
    eval_env = None
    if cfg.eval_every:
        eval_env = Monitor(wrap(gym.make(cfg.env, **env_kwargs)))
        eval_env.reset(seed=cfg.seed + 10_000)
        def save(model, folder, extra):
            save_agent(model, folder, cfg.algo, cfg.env, env_kwargs, policy_kwargs,
                       extra={"features": cfg.features, "seed": cfg.seed, "action_map": cfg.action_map, **extra})

        callbacks.append(EvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes, deterministic=True,
                                      eval_freq=max(cfg.eval_every // cfg.n_envs, 1), log_path=str(out),
                                      best_model_save_path=None, verbose=0,
                                      callback_after_eval=snapshot_callback(out, save)))
    start = time.perf_counter()
    model.learn(total_timesteps=cfg.timesteps, callback=CallbackList(callbacks))
    seconds = time.perf_counter() - start
    evaluations = []
    if eval_env is not None:
        cb = callbacks[-1]
        for step, results, successes in zip(cb.evaluations_timesteps, cb.evaluations_results,
                                            cb.evaluations_successes or [[]] * len(cb.evaluations_timesteps),
                                            strict=True):
            evaluations.append({"timesteps": int(step), "mean_return": float(sum(results) / len(results)),
                                "success_rate": float(sum(successes) / len(successes)) if successes else None})
        eval_env.close()
    venv.close()
    save_agent(model, out, cfg.algo, cfg.env, env_kwargs, policy_kwargs,
               extra={"timesteps": cfg.timesteps, "features": cfg.features, "seed": cfg.seed,
                      "action_map": cfg.action_map})
    record = {"config": asdict(cfg), "env_kwargs": env_kwargs, "train_seconds": seconds,
              "steps_per_second": cfg.timesteps / seconds, "evaluations": evaluations,
              "git_revision": git_revision(), "packages": package_versions(), "machine": machine_description(),
              "torch_threads": torch.get_num_threads()}
    atomic_write_text(out / "config.json", json.dumps(record, indent=2, default=list) + "\n")
    return record
