"""Train PPO (stable-baselines3) on ``proxemo_sim/SocialNav-v6`` and evaluate it.

    .venv/bin/python examples/train_ppo.py --total-timesteps 200000 --out runs/examples/ppo
    .venv/bin/python examples/train_ppo.py --smoke        # 256 steps, what CI runs

The observation is a Dict (lidar, goal, velocity), hence ``MultiInputPolicy``. The trained policy's
weights are written as safetensors (``policy.safetensors``) with the arguments (``args.json``) and
the evaluation (``eval.json``); nothing is pickled. ``proxemo-sim train-rl`` is the full pipeline;
this is the plain SB3 loop in a page.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from _args import parse


@dataclass
class Args:
    """Train PPO on a SocialNav environment."""

    env_id: str = "proxemo_sim/SocialNav-v6"
    """Gymnasium id of the environment"""
    total_timesteps: int = 100_000
    """environment steps to train for"""
    seed: int = 0
    """seed of the environment resets, the policy's initial weights and the minibatch order"""
    n_steps: int = 1024
    """steps collected per PPO update"""
    batch_size: int = 64
    """minibatch size"""
    n_epochs: int = 10
    """passes over each rollout"""
    learning_rate: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.99
    """discount factor"""
    eval_episodes: int = 10
    """deterministic episodes to evaluate the trained policy on (seeds seed+1000 ...)"""
    max_episode_steps: int | None = None
    """shorter episodes than the registered limit (None: the registered limit)"""
    threads: int = 1
    """torch threads"""
    out: Path = Path("runs/examples/ppo")
    """folder for policy.safetensors, args.json, eval.json"""
    smoke: bool = False
    """a few seconds' run for CI: 256 steps, rollouts of 128, one short evaluation episode"""


def main(args: Args) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from safetensors.torch import save_file
    from stable_baselines3 import PPO

    import proxemo_sim  # noqa: F401  (registers the environments)

    if args.smoke:
        args.total_timesteps, args.n_steps, args.batch_size, args.n_epochs = 256, 128, 64, 2
        args.eval_episodes, args.max_episode_steps = 1, 20
    torch.set_num_threads(args.threads)
    make_kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    from proxemo_sim.rl.actions import MappedActions
    from proxemo_sim.rl.features import SocialNavFeatures

    # Two choices that make PPO learn here (docs/NOTES.md): observations scaled inside the policy
    # (ranges clipped at 5 m, the scan min-pooled to 90 beams), and forward-only driving, since
    # the lidar looks ahead and an agent that may reverse learns to drive backwards, blind.
    env = MappedActions(gym.make(args.env_id, **make_kwargs), "forward")
    model = PPO("MultiInputPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.n_epochs,
                learning_rate=args.learning_rate, gamma=args.gamma, seed=args.seed, device="cpu", verbose=0,
                policy_kwargs={"features_extractor_class": SocialNavFeatures})
    start = time.perf_counter()
    from proxemo_sim.rl.train import progress_callback

    model.learn(total_timesteps=args.total_timesteps, callback=progress_callback(
        -(-args.total_timesteps // args.n_steps) * args.n_steps, not args.smoke, desc="PPO"))  # full rollouts
    train_seconds = time.perf_counter() - start

    # Deterministic evaluation on fresh seeds: return, success and the episode length.
    returns, successes, lengths = [], [], []
    eval_env = MappedActions(gym.make(args.env_id, **make_kwargs), "forward")
    for episode in range(args.eval_episodes):
        obs, info = eval_env.reset(seed=args.seed + 1000 + episode)
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = eval_env.step(action)
            total += float(reward)
            steps += 1
            done = terminated or truncated
        returns.append(total)
        successes.append(bool(info["is_success"]))
        lengths.append(steps)
    eval_env.close()
    env.close()

    report = {"train_seconds": train_seconds, "steps_per_second": args.total_timesteps / train_seconds,
              "mean_return": float(np.mean(returns)), "success_rate": float(np.mean(successes)),
              "mean_length": float(np.mean(lengths)), "episodes": args.eval_episodes}
    args.out.mkdir(parents=True, exist_ok=True)
    weights = {k: v.detach().cpu().contiguous() for k, v in model.policy.state_dict().items()}
    tmp = args.out / f".policy.{os.getpid()}.tmp"
    save_file(weights, str(tmp))
    os.replace(tmp, args.out / "policy.safetensors")
    (args.out / "args.json").write_text(json.dumps({k: str(v) if isinstance(v, Path) else v
                                                     for k, v in asdict(args).items()}, indent=2))
    (args.out / "eval.json").write_text(json.dumps(report, indent=2))
    print(f"PPO on {args.env_id}: {args.total_timesteps} steps in {train_seconds:.1f} s "
          f"({report['steps_per_second']:.0f} steps/s); evaluation over {args.eval_episodes} episodes: "
          f"return {report['mean_return']:.2f}, success {report['success_rate']:.2f}; weights in {args.out}")
    return report


if __name__ == "__main__":
    main(parse(Args))
