"""``proxemo-sim train-rl``: train a stable-baselines3 agent on a proxemo_sim environment.

The run folder gets the agent (``policy.safetensors`` + ``agent.json``), ``config.json`` (the
resolved arguments, seeds, package versions, git revision, machine, wall time and the periodic
evaluations), ``evaluations.npz`` from SB3's ``EvalCallback`` (which reads ``info["is_success"]``),
and TensorBoard logs when asked.

A run is checkpointed every ``checkpoint_every`` steps (rounded up to whole PPO rollouts, or to whole steps of
all envs for SAC) into ``checkpoint.safetensors``: the networks, the Adam states (SAC: actor, critic and
entropy coefficient), SAC's replay buffer (its filled part), the random generators, the step count and the
evaluations so far. At each checkpoint every training environment is reset with a seed drawn from (seed, steps
done) and each evaluation reseeds its environment the same way, so a run resumed with ``--resume`` continues
bit for bit as it would have without the interruption (``tests/test_rl.py``). The reset at a checkpoint is an
ordinary truncation (PPO bootstraps the rollout's last value; SAC's stored transitions are whole);
``--checkpoint-every 0`` gives the runs of before session 7 (PPO) and 8 (SAC) exactly.

``features`` picks the observation: ``lidar`` (lidar, goal, velocity), ``pedestrians`` (plus the
tracked-pedestrian table without emotions: the classifier is off), ``emotions`` (the same table with the
probabilities of the environment version's classifier: the LSTM from v5, the fast network before) or
``true_emotions`` (the same table with the true emotion and view group, one-hot: the privileged variant), so
the worth of the emotion features, perceived and true, can be measured with everything else equal.

``lidar_history`` (with ``lidar_history_stride``) adds earlier scans to the observation (frame stacking,
``rl/history.py``); the saved agent records it and keeps those scans itself when it is evaluated.

Two settings change what the agent trains on and nothing else: ``scene_weights`` (a mixture's scenes drawn
unevenly, a curriculum toward the hard ones) and ``train_reward`` (reward arguments, for instance a larger
collision penalty). The periodic evaluations, which pick the ``best/`` snapshot, and the saved agent use the
environment as registered; ``config.json`` keeps both sets of kwargs (``env_kwargs``, ``training_env_kwargs``).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from proxemo_sim.envs.registration import DEFAULT_ENV

# SocialNavEnv's reward arguments, which --train-reward may change for training
REWARD_ARGUMENTS = ("progress_weight", "goal_reward", "collision_reward", "time_reward", "comfort_reward",
                    "discomfort_reward", "discomfort_distance")

FEATURES = {
    "lidar": {},
    "pedestrians": {"observations": ("lidar", "goal", "velocity", "pedestrians"), "classifier": "none"},
    "emotions": {"observations": ("lidar", "goal", "velocity", "pedestrians")},
    "true_emotions": {"observations": ("lidar", "goal", "velocity", "pedestrians"), "classifier": "oracle"},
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
    features: str = "lidar"  # lidar | pedestrians | emotions | true_emotions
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
    # Earlier lidar scans in the observation (rl/history.py: frame stacking, so that the agent sees motion):
    # how many (0: none, the current scan only) and how many control steps apart.
    lidar_history: int = 0
    lidar_history_stride: int = 1
    # forward (never reverse) | shielded (forward behind a safety shield) | shielded_braking (the shield with the
    # robot's own speed and braking in its rollout) | cautious (forward, slower near moving lidar points; needs a
    # lidar history) | cautious_shielded (cautious behind the shield) | identity
    action_map: str = "forward"
    eval_every: int = 20_000  # environment steps between evaluations (0: none)
    checkpoint_every: int = 50_000  # steps between resumable checkpoints (PPO: whole rollouts; 0: none)
    resume: bool = False  # continue the run in ``out`` from its checkpoint
    eval_episodes: int = 10
    tensorboard: bool = False
    progress: bool = True
    # Training only (the periodic evaluations and the saved agent use the environment as registered):
    # how often each scene of a mixture is drawn, by scene file stem (integer weights, the others 1: a
    # curriculum toward the hard scenes), and reward arguments of the env (REWARD_ARGUMENTS) other than its
    # defaults, for instance a larger collision penalty.
    scene_weights: dict[str, int] = field(default_factory=dict)
    train_reward: dict[str, float] = field(default_factory=dict)
    # A saved agent folder whose policy weights start this run (fine-tuning: for instance with another
    # train_reward); its algorithm, observations and network must be this run's (its action map may differ).
    # The optimiser starts afresh; --resume of such a run continues from its own checkpoint.
    init_from: str = ""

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
        import math

        if not (0 < self.lidar_clip < math.inf) or not (0 <= self.ent_coef < math.inf):
            raise ValueError(f"--lidar-clip must be a finite number > 0 and --ent-coef a finite number >= 0, got "
                             f"{self.lidar_clip!r} and {self.ent_coef!r}")
        for name in ("timesteps", "n_envs", "n_steps", "batch_size", "eval_episodes", "n_epochs", "lidar_pool"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)!r}")
        from proxemo_sim.rl.actions import CAUTION_GAP_STEPS, MAPS_WITH_RECENT

        if self.action_map in MAPS_WITH_RECENT and self.lidar_history * self.lidar_history_stride <= \
                CAUTION_GAP_STEPS:
            raise ValueError(f"--action-map {self.action_map} compares scans {CAUTION_GAP_STEPS} steps apart: it needs "
                             f"--lidar-history FRAMES with FRAMES x --lidar-history-stride > {CAUTION_GAP_STEPS}")
        if self.lidar_history_stride != 1 and not self.lidar_history:
            raise ValueError("--lidar-history-stride needs --lidar-history FRAMES (> 0)")
        if self.lidar_history:
            from proxemo_sim.rl.history import check_history

            check_history(self.lidar_history, self.lidar_history_stride, "--lidar-history and --lidar-history-stride")
            if self.extractor != "social":
                raise ValueError("--lidar-history needs the social extractor (--extractor social)")
        if self.eval_every < 0 or self.checkpoint_every < 0:
            raise ValueError(f"--eval-every and --checkpoint-every must be >= 0, got {self.eval_every!r} and "
                             f"{self.checkpoint_every!r}")
        if not (0 < self.learning_rate < 1 and 0 < self.gamma <= 1):
            raise ValueError("--learning-rate must be in (0, 1) and --gamma in (0, 1]")
        for name, weight in self.scene_weights.items():
            if not isinstance(weight, int) or isinstance(weight, bool) or weight < 0:
                raise ValueError(f"--scene-weights: {name}'s weight must be an integer >= 0, got {weight!r}")
        for name, value in self.train_reward.items():
            if name not in REWARD_ARGUMENTS:
                raise ValueError(f"--train-reward: unknown reward argument {name!r}; expected one of "
                                 f"{', '.join(REWARD_ARGUMENTS)}")
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"--train-reward: {name} must be a finite number, got {value!r}")
        if self.init_from and not (Path(self.init_from) / "agent.json").is_file():
            raise ValueError(f"--init-from: {self.init_from!r} is not an agent folder (no agent.json in it)")
        if self.train_reward:  # the env's own checks (ranges), before any run folder exists
            from proxemo_sim.envs.config import SocialNavConfig

            try:
                SocialNavConfig(**self.train_reward)
            except ValueError as exc:
                raise ValueError(f"--train-reward: {exc}") from None


LOG_EVERY_S = 60.0  # wall seconds between train-rl's throughput lines


def progress_callback(total: int, enabled: bool = True, desc: str = "train-rl"):
    """An SB3 callback showing a tqdm bar over environment steps (SB3's own bar needs ``rich``; the bar's rate
    is environment steps per second), and printing a line every ``LOG_EVERY_S`` wall seconds, bar or not: the
    steps so far and the steps per second over the last interval and since this process started."""
    import time

    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        bar = None
        started = None  # (wall time, steps) when this process began training, and at the last line
        last = None

        def _on_training_start(self) -> None:  # once per segment of a checkpointed run: one bar for all
            if self.bar is None:
                self.bar = tqdm(total=total, initial=self.model.num_timesteps, desc=desc, unit="step",
                                disable=not enabled)
                self.started = self.last = (time.perf_counter(), self.model.num_timesteps)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            now = time.perf_counter()
            if now - self.last[0] >= LOG_EVERY_S:
                steps = self.num_timesteps
                recent = (steps - self.last[1]) / max(now - self.last[0], 1e-9)
                overall = (steps - self.started[1]) / max(now - self.started[0], 1e-9)
                message = (f"train-rl: {steps:,} of {total:,} steps, {recent:.0f} steps/s over the last "
                           f"{now - self.last[0]:.0f} s ({overall:.0f} since start)")
                if self.bar.disable:
                    print(message, flush=True)
                else:
                    self.bar.write(message)
                self.last = (now, steps)
            return True

        def close(self) -> None:
            if self.bar is not None:
                self.bar.close()

    return Progress()


def snapshot_callback(out: Path, save, clock):
    """After each evaluation, save the agent into ``out/latest`` and, on a new best success rate
    (ties go to the later one), into ``out/best``: long runs keep their best policy if stopped.
    ``clock()`` gives the run's training seconds so far (a resumed run's included)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Snapshot(BaseCallback):
        best = -1.0

        def _on_step(self) -> bool:
            successes = self.parent.evaluations_successes[-1] if self.parent.evaluations_successes else []
            rate = float(sum(successes) / len(successes)) if successes else 0.0
            elapsed = max(clock(), 1e-9)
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
    """Train (or resume) an agent into ``cfg.out``; returns the config.json record. A run folder this call
    created goes again if the run fails before its first checkpoint or its agent is written."""
    from proxemo_sim.files import removed_on_failure

    cfg.validate()
    with removed_on_failure(cfg.out, keep=(CHECKPOINT_FILE, "agent.json", "latest/agent.json", "best/agent.json")):
        return _train(cfg)


def _train(cfg: RLTrainConfig) -> dict:
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor

    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.rl.agents import algorithm_class, save_agent
    from proxemo_sim.rl.features import policy_kwargs_from_json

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
    _check_run_folder(out, cfg)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = resolved_env_kwargs(cfg.env, FEATURES[cfg.features])
    train_kwargs = training_env_kwargs(cfg, env_kwargs)
    from functools import partial

    wrap = partial(_wrap, action_map=cfg.action_map, history=history_description(cfg))
    if cfg.vec_env == "subproc":
        from stable_baselines3.common.vec_env import SubprocVecEnv

        # "module:id": a worker started by forkserver imports proxemo_sim (registering the ids) itself.
        venv = make_vec_env(f"proxemo_sim:{cfg.env}", n_envs=cfg.n_envs, seed=cfg.seed, env_kwargs=train_kwargs,
                            wrapper_class=wrap, vec_env_cls=SubprocVecEnv,
                            vec_env_kwargs={"start_method": "forkserver"})
    else:
        venv = make_vec_env(cfg.env, n_envs=cfg.n_envs, seed=cfg.seed, env_kwargs=train_kwargs, wrapper_class=wrap)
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
    progress = progress_callback(cfg.timesteps, cfg.progress)
    callbacks = [progress]
    segment = segment_steps(cfg)
    eval_env = eval_cb = snapshot = None
    elapsed = {"before": 0.0, "since": time.perf_counter()}

    def clock() -> float:
        return elapsed["before"] + time.perf_counter() - elapsed["since"]

    if cfg.eval_every:
        eval_env = Monitor(wrap(gym.make(cfg.env, **env_kwargs)))
        eval_env.reset(seed=cfg.seed + 10_000)
        def save(model, folder, extra):
            save_agent(model, folder, cfg.algo, cfg.env, env_kwargs, policy_kwargs,
                       extra={**agent_extra(cfg), **extra})

        snapshot = snapshot_callback(out, save, clock)
        eval_cb = _evaluation_callback(cfg, eval_env, out, snapshot, reseed=segment > 0)
        callbacks.append(eval_cb)
    if cfg.init_from and not cfg.resume:  # a resumed run's weights come from its checkpoint
        _init_policy(model, cfg, policy_kwargs)
    resumed_from = 0
    checkpointed = {"steps": None}  # steps done at the last checkpoint this run holds
    if cfg.resume:
        elapsed["before"] = load_checkpoint(out / CHECKPOINT_FILE, model, cfg, eval_cb, snapshot)
        resumed_from = checkpointed["steps"] = model.num_timesteps
        if resumed_from >= cfg.timesteps:
            raise ValueError(f"--resume: the checkpoint in {out} is at {resumed_from:,} steps; ask for more with "
                             f"--timesteps (got {cfg.timesteps:,})")
    start = time.perf_counter()
    elapsed["since"] = start
    try:
        while model.num_timesteps < cfg.timesteps:
            done = model.num_timesteps
            if done > 0:  # a segment boundary: every env starts a new episode from a seed of (seed, steps done)
                venv.seed(_boundary_seed(cfg.seed, done, 0))
                model._last_obs = venv.reset()
                model._last_episode_starts = np.ones((venv.num_envs,), dtype=bool)
                if cfg.algo == "sac":  # off-policy: the observation stored in the next transition
                    model._last_original_obs = model._last_obs
            steps = cfg.timesteps - done if not segment else min(segment, cfg.timesteps - done)
            model.learn(total_timesteps=steps, callback=CallbackList(callbacks), reset_num_timesteps=done == 0)
            if segment and model.num_timesteps % segment == 0:
                save_checkpoint(out / CHECKPOINT_FILE, model, cfg, eval_cb, snapshot, clock())
                checkpointed["steps"] = model.num_timesteps
    except KeyboardInterrupt:
        progress.close()
        _write_record(out, cfg, env_kwargs, eval_cb, clock(), time.perf_counter() - start,
                      model.num_timesteps - resumed_from, resumed_from, checkpointed["steps"], stopped="interrupted")
        done = checkpointed["steps"]
        print(f"train-rl: interrupted at {model.num_timesteps:,} steps; "
              + (f"--resume continues from the checkpoint at {done:,}" if done else "no checkpoint yet"),
              file=sys.stderr, flush=True)
        raise
    progress.close()
    seconds = time.perf_counter() - start
    if eval_env is not None:
        eval_env.close()
    venv.close()
    save_agent(model, out, cfg.algo, cfg.env, env_kwargs, policy_kwargs,
               extra={"timesteps": cfg.timesteps, **agent_extra(cfg)})
    return _write_record(out, cfg, env_kwargs, eval_cb, clock(), seconds, model.num_timesteps - resumed_from,
                         resumed_from, checkpointed["steps"], stopped="done")


def history_description(cfg: RLTrainConfig) -> dict | None:
    """The run's lidar history as ``agent.json`` stores it (None: the current scan only)."""
    if not cfg.lidar_history:
        return None
    from proxemo_sim.rl.actions import MAPS_WITH_RECENT
    from proxemo_sim.rl.history import ScanHistory

    # the robot's motion beside the scans for the maps that compare them
    return ScanHistory(cfg.lidar_history, cfg.lidar_history_stride, cfg.action_map in MAPS_WITH_RECENT).description()


def agent_extra(cfg: RLTrainConfig) -> dict:
    """What ``agent.json`` records of the run beside the env and the policy: what a saved agent needs to act as in
    training (its action map, its lidar history) and where it came from."""
    extra = {"features": cfg.features, "seed": cfg.seed, "action_map": cfg.action_map}
    if cfg.lidar_history:
        extra["lidar_history"] = history_description(cfg)
    return extra


def _wrap(env, action_map: str, history: dict | None):
    """A training or evaluation env as the agent acts on it: its lidar history, then its action map (which may read
    the history)."""
    from proxemo_sim.rl.actions import MappedActions
    from proxemo_sim.rl.history import LidarHistory

    if history is not None:
        env = LidarHistory(env, **history)
    return MappedActions(env, name=action_map)


def _init_policy(model, cfg: RLTrainConfig, policy_kwargs: dict) -> None:
    """Load ``cfg.init_from``'s policy weights into ``model`` after checking that the agent is this run's kind."""
    from proxemo_sim.rl.agents import load_agent

    agent = load_agent(cfg.init_from)
    # The scans the policy sees (frames, stride); whether the motion is kept beside them is the action map's affair.
    history = None if agent.history is None else {"frames": agent.history.frames, "stride": agent.history.stride}
    mine = {"frames": cfg.lidar_history, "stride": cfg.lidar_history_stride} if cfg.lidar_history else None
    theirs = {"algo": agent.algo, "observations": agent.model.observation_space,
              "policy_kwargs": json.dumps(agent.policy_kwargs, sort_keys=True), "lidar_history": history}
    ours = {"algo": cfg.algo, "observations": model.observation_space,
            "policy_kwargs": json.dumps(policy_kwargs, sort_keys=True),
            "lidar_history": mine}
    differ = [name for name in ours if theirs[name] != ours[name]]
    if differ:
        raise ValueError(f"--init-from: {cfg.init_from} differs from this run in {', '.join(differ)} "
                         f"(agent: {', '.join(str(theirs[n]) for n in differ)}; run: "
                         f"{', '.join(str(ours[n]) for n in differ)}); its weights cannot start it")
    model.policy.load_state_dict(agent.model.policy.state_dict(), strict=True)


def _write_record(out: Path, cfg: RLTrainConfig, env_kwargs: dict, eval_cb, train_seconds: float,
                  session_seconds: float, session_steps: int, resumed_from: int, checkpoint_steps: int | None,
                  stopped: str) -> dict:
    import torch

    from proxemo_sim.files import atomic_write_text
    from proxemo_sim.proxemo.train import git_revision, machine_description, package_versions

    evaluations = []
    if eval_cb is not None:
        for step, results, successes in zip(eval_cb.evaluations_timesteps, eval_cb.evaluations_results,
                                            eval_cb.evaluations_successes or [[]] * len(eval_cb.evaluations_timesteps),
                                            strict=True):
            evaluations.append({"timesteps": int(step), "mean_return": float(sum(results) / len(results)),
                                "success_rate": float(sum(successes) / len(successes)) if successes else None})
    record = {"config": asdict(cfg), "env_kwargs": env_kwargs,
              "training_env_kwargs": training_env_kwargs(cfg, env_kwargs), "stopped": stopped,
              "train_seconds": train_seconds,
              "steps_per_second": session_steps / max(session_seconds, 1e-9), "resumed_from": resumed_from,
              "checkpoint_timesteps": checkpoint_steps,
              "evaluations": evaluations, "git_revision": git_revision(), "packages": package_versions(),
              "machine": machine_description(), "torch_threads": torch.get_num_threads()}
    atomic_write_text(out / "config.json", json.dumps(record, indent=2, default=list) + "\n")
    return record


CHECKPOINT_FILE = "checkpoint.safetensors"
# Settings a resumed run may change: they do not alter what is computed up to the checkpoint.
RESUMABLE_CHANGES = ("timesteps", "out", "overwrite", "resume", "progress", "tensorboard")


def segment_steps(cfg: RLTrainConfig) -> int:
    """Steps between checkpoints: ``checkpoint_every`` rounded up to whole PPO rollouts, or to whole steps of all
    the envs for SAC (0: no checkpoints)."""
    if cfg.checkpoint_every == 0:
        return 0
    rollout = cfg.n_steps * cfg.n_envs if cfg.algo == "ppo" else cfg.n_envs
    return -(-cfg.checkpoint_every // rollout) * rollout


def _boundary_seed(seed: int, steps: int, salt: int) -> int:
    import numpy as np

    return int(np.random.SeedSequence([seed, steps, salt]).generate_state(1)[0] % (2**31))


def resolved_env_kwargs(env_id: str, features: dict) -> dict:
    """A feature set's env kwargs with, where it reads the pedestrians table, the classifier and weights that
    ``env_id`` reads them with written out: saved in the agent, they make it read with the same ones when it
    is scored on another version (the LSTM from v5, the fast network before)."""
    import gymnasium as gym

    from proxemo_sim.envs.config import SocialNavConfig

    out = dict(features)
    if "pedestrians" in out.get("observations", ()):
        registered = gym.spec(env_id).kwargs
        for key in ("classifier", "classifier_weights"):
            out.setdefault(key, registered.get(key, SocialNavConfig.__dataclass_fields__[key].default))
    return out


def training_env_kwargs(cfg: RLTrainConfig, env_kwargs: dict) -> dict:
    """The training environments' kwargs: ``env_kwargs`` with ``cfg.train_reward`` and, for ``cfg.scene_weights``,
    the registered mixture's scene list with each scene repeated by its weight (drawn uniformly from the list, a
    scene of weight 3 comes three times as often as one of weight 1)."""
    import gymnasium as gym

    out = {**env_kwargs, **cfg.train_reward}
    if not cfg.scene_weights:
        return out
    scenes = gym.spec(cfg.env).kwargs.get("scenario")
    if not isinstance(scenes, (list, tuple)):
        raise ValueError(f"--scene-weights needs a mixture environment (a Mixed id); {cfg.env} has one scene")
    names = [str(s) for s in scenes]
    unknown = sorted(set(cfg.scene_weights) - set(names))
    if unknown:
        raise ValueError(f"--scene-weights: {', '.join(unknown)} not among {cfg.env}'s scenes ({', '.join(names)})")
    weighted = [s for s in names for _ in range(cfg.scene_weights.get(s, 1))]
    if not weighted:
        raise ValueError("--scene-weights: every scene has weight 0")
    out["scenario"] = weighted
    return out


def _check_run_folder(out: Path, cfg: RLTrainConfig) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; expected a run folder")
    if cfg.resume:
        if not (out / CHECKPOINT_FILE).is_file():
            raise ValueError(f"--resume: no {CHECKPOINT_FILE} in {out} (a run checkpoints every "
                             "--checkpoint-every steps)")
        return
    for name, what in (("agent.json", "an agent (agent.json)"), (CHECKPOINT_FILE, f"a run ({CHECKPOINT_FILE})")):
        if (out / name).exists() and not cfg.overwrite:
            raise ValueError(f"{out} already holds {what}; pass --resume to continue the run, --overwrite to "
                             "replace it, or choose another --out folder")
    if cfg.overwrite:
        (out / CHECKPOINT_FILE).unlink(missing_ok=True)


def _evaluation_callback(cfg: RLTrainConfig, eval_env, out: Path, snapshot, reseed: bool):
    """SB3's EvalCallback; with ``reseed`` each evaluation first reseeds its env from (seed, evaluation index),
    so that a resumed run evaluates on the same episodes as an uninterrupted one."""
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        def _on_step(self) -> bool:
            if reseed and self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(_boundary_seed(cfg.seed, len(self.evaluations_timesteps), 1))
            return super()._on_step()

    return SeededEvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes, deterministic=True,
                              eval_freq=max(cfg.eval_every // cfg.n_envs, 1), log_path=str(out),
                              best_model_save_path=None, verbose=0, callback_after_eval=snapshot)


_EVAL_LISTS = ("evaluations_timesteps", "evaluations_results", "evaluations_length", "evaluations_successes")


def save_checkpoint(path: Path, model, cfg: RLTrainConfig, eval_cb, snapshot, train_seconds: float) -> None:
    """Everything a run needs to continue bit for bit, in one safetensors file (written atomically): the
    networks, the Adam states, SAC's replay buffer and entropy coefficient, torch's and numpy's generators and
    the action space's (SAC's warm-up actions before ``learning_starts``), and as JSON the counters and
    evaluations so far."""
    import numpy as np
    import torch

    from proxemo_sim.files import write_safetensors
    from proxemo_sim.proxemo.checkpoint import optimizer_tensors

    # SB3 draws its minibatch order from numpy's global generator: its state is part of the run's.
    name, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002
    state = {"config": asdict(cfg), "num_timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates),
             "episode_num": int(model._episode_num), "numpy_rng": [name, int(pos), int(has_gauss), float(cached)],
             "train_seconds": float(train_seconds), "snapshot_best": None if snapshot is None else snapshot.best}
    if eval_cb is not None:
        state["eval"] = {"n_calls": int(eval_cb.n_calls), "best_mean_reward": float(eval_cb.best_mean_reward),
                         "last_mean_reward": float(eval_cb.last_mean_reward),
                         **{k: getattr(eval_cb, k) for k in _EVAL_LISTS}}
    tensors = {f"policy.{k}": v for k, v in model.policy.state_dict().items()}
    for prefix, optimizer in _optimizers(model).items():
        tensors |= optimizer_tensors(optimizer, prefix)
    if cfg.algo == "sac":
        tensors |= _sac_tensors(model, state)
    text = json.dumps(state, default=lambda v: v.item() if hasattr(v, "item") else list(v)).encode()
    tensors |= {"rng.torch": torch.get_rng_state(), "rng.numpy": torch.as_tensor(keys.astype(np.int64)),
                "state.json": torch.frombuffer(bytearray(text), dtype=torch.uint8)}
    write_safetensors(path, tensors)


def load_checkpoint(path: Path, model, cfg: RLTrainConfig, eval_cb, snapshot) -> float:
    """Put the state of ``save_checkpoint`` back into a freshly built run; returns its training seconds."""
    import numpy as np
    import torch

    from proxemo_sim.files import read_safetensors
    from proxemo_sim.proxemo.checkpoint import check_tensors, load_optimizer

    tensors = read_safetensors(path)
    try:
        state = json.loads(bytes(tensors["state.json"].numpy()).decode())
        old = state["config"]
        numpy_keys = tensors["rng.numpy"].numpy().astype(np.uint32)
        torch_rng = tensors["rng.torch"]
    except (KeyError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a train-rl checkpoint ({exc})") from None
    defaults = asdict(RLTrainConfig())
    now = asdict(cfg)
    changed = [k for k in now if k not in RESUMABLE_CHANGES and old.get(k, defaults[k]) != now[k]]
    if changed:
        raise ValueError(f"--resume: settings {changed} differ from the run in {path.parent}; only "
                         f"{', '.join(RESUMABLE_CHANGES)} may change")
    weights = {k[len("policy."):]: v for k, v in tensors.items() if k.startswith("policy.")}
    check_tensors(path, weights, model.policy.state_dict(), "the policy of this run")
    model.policy.load_state_dict(weights)
    for prefix, optimizer in _optimizers(model).items():
        load_optimizer(optimizer, tensors, path, prefix)
    if cfg.algo == "sac":
        _load_sac(model, tensors, state, path)
    torch.set_rng_state(torch_rng)
    name, pos, has_gauss, cached = state["numpy_rng"]
    np.random.set_state((name, numpy_keys, pos, has_gauss, cached))  # noqa: NPY002
    model.num_timesteps = state["num_timesteps"]
    model._n_updates = state["n_updates"]
    model._episode_num = state["episode_num"]
    if eval_cb is not None and "eval" in state:
        saved = state["eval"]
        eval_cb.n_calls = saved["n_calls"]
        eval_cb.best_mean_reward = saved["best_mean_reward"]
        eval_cb.last_mean_reward = saved["last_mean_reward"]
        for key in _EVAL_LISTS:
            setattr(eval_cb, key, saved[key])
    if snapshot is not None and state.get("snapshot_best") is not None:
        snapshot.best = state["snapshot_best"]
    return float(state["train_seconds"])


def _optimizers(model) -> dict:
    """The run's optimizers by checkpoint prefix: PPO's one; SAC's actor, critic and entropy coefficient."""
    if hasattr(model, "actor") and hasattr(model, "critic"):
        found = {"actor_optim": model.actor.optimizer, "critic_optim": model.critic.optimizer}
        if getattr(model, "ent_coef_optimizer", None) is not None:
            found["ent_coef_optim"] = model.ent_coef_optimizer
        return found
    return {"optim": model.policy.optimizer}


_REPLAY_ARRAYS = ("actions", "rewards", "dones", "timeouts")


def _replay_arrays(buffer) -> dict:
    """SAC's replay buffer arrays by checkpoint key: ``replay.<array>[.<observation key>]``."""
    arrays = {f"replay.{name}.{key}": array for name in ("observations", "next_observations")
              for key, array in getattr(buffer, name).items()}
    return arrays | {f"replay.{name}": getattr(buffer, name) for name in _REPLAY_ARRAYS}


def _sac_tensors(model, state: dict) -> dict:
    """What SAC adds to a checkpoint: the filled part of the replay buffer and the entropy coefficient as
    tensors; the buffer's position and the action space's generator (SB3's warm-up actions) into ``state``."""
    import torch

    buffer = model.replay_buffer
    filled = buffer.buffer_size if buffer.full else buffer.pos
    state["replay"] = {"pos": int(buffer.pos), "full": bool(buffer.full)}
    state["action_space_rng"] = model.action_space.np_random.bit_generator.state
    # (slices of the first axis are contiguous views: no copy of a buffer that may be gigabytes)
    tensors = {key: torch.from_numpy(array[:filled]) for key, array in _replay_arrays(buffer).items()}
    if isinstance(getattr(model, "log_ent_coef", None), torch.Tensor):
        tensors["sac.log_ent_coef"] = model.log_ent_coef.detach().clone()
    return tensors


def _load_sac(model, tensors: dict, state: dict, path: Path) -> None:
    """Put ``_sac_tensors``' state back into a fresh SAC run of the same settings, after checking it."""
    import torch

    from proxemo_sim.proxemo.checkpoint import check_tensors

    buffer = model.replay_buffer
    try:
        pos, full = int(state["replay"]["pos"]), bool(state["replay"]["full"])
        model.action_space.np_random.bit_generator.state = state["action_space_rng"]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: a SAC checkpoint without its replay buffer's position or its action space's "
                         "generator") from None
    if not 0 <= pos < buffer.buffer_size:
        raise ValueError(f"{path}: replay position {pos} outside the buffer of {buffer.buffer_size}")
    filled = buffer.buffer_size if full else pos
    arrays = _replay_arrays(buffer)
    expected = {key: torch.from_numpy(array[:filled]) for key, array in arrays.items()}
    if isinstance(getattr(model, "log_ent_coef", None), torch.Tensor):
        expected["sac.log_ent_coef"] = model.log_ent_coef.detach()
    given = {k: v for k, v in tensors.items() if k.startswith(("replay.", "sac."))}
    check_tensors(path, given, expected, "this run's replay buffer and entropy coefficient")
    for key, array in arrays.items():
        array[:filled] = given[key].numpy()
    buffer.pos, buffer.full = pos, full
    if "sac.log_ent_coef" in expected:
        with torch.no_grad():
            model.log_ent_coef.copy_(given["sac.log_ent_coef"])
