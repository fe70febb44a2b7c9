"""``proxemo-sim train-rl``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from proxemo_sim.rl.train import FEATURES, RLTrainConfig

    d = RLTrainConfig()
    tr = sub.add_parser("train-rl", help="train a stable-baselines3 agent (PPO or SAC) on an environment",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    tr.add_argument("--algo", choices=("ppo", "sac"), default=d.algo)
    tr.add_argument("--env", default=d.env, help="environment id")
    tr.add_argument("--timesteps", type=int, default=d.timesteps, help="environment steps in total")
    tr.add_argument("--out", required=True, help="run folder (agent, config, evaluations)")
    tr.add_argument("--overwrite", action="store_true", help="replace an agent already in --out")
    tr.add_argument("--n-envs", type=int, default=d.n_envs)
    tr.add_argument("--vec-env", choices=("dummy", "subproc"), default=d.vec_env,
                    help="dummy: all envs in this process; subproc: one worker process per env")
    tr.add_argument("--seed", type=int, default=d.seed)
    tr.add_argument("--features", choices=tuple(FEATURES), default=d.features,
                    help="observation: lidar only, plus the pedestrians table, plus ProxEmo's emotions (the "
                         "version's classifier), or plus the true emotions (privileged)")
    tr.add_argument("--learning-rate", type=float, default=d.learning_rate)
    tr.add_argument("--gamma", type=float, default=d.gamma)
    tr.add_argument("--n-steps", type=int, default=d.n_steps, help="PPO: steps per env per update")
    tr.add_argument("--batch-size", type=int, default=d.batch_size)
    tr.add_argument("--net-arch", type=int, nargs="+", default=d.net_arch, help="hidden layer sizes")
    tr.add_argument("--n-epochs", type=int, default=d.n_epochs, help="PPO: passes over each rollout")
    tr.add_argument("--ent-coef", type=float, default=d.ent_coef, help="PPO: entropy bonus")
    tr.add_argument("--extractor", choices=("social", "flat"), default=d.extractor,
                    help="social: fixed scaling and a min-pooled scan; flat: raw observations")
    tr.add_argument("--lidar-pool", type=int, default=d.lidar_pool, help="social extractor: beams per group")
    tr.add_argument("--lidar-clip", type=float, default=d.lidar_clip, help="social extractor: range clip (m)")
    tr.add_argument("--lidar-history", type=int, default=d.lidar_history, metavar="FRAMES",
                    help="earlier lidar scans in the observation (frame stacking, so that the agent sees motion; "
                         "0: the current scan only)")
    tr.add_argument("--lidar-history-stride", type=int, default=d.lidar_history_stride, metavar="STEPS",
                    help="control steps between those scans")
    tr.add_argument("--action-map", choices=("forward", "identity", "shielded", "shielded_braking", "cautious",
                                             "cautious_shielded"),
                    default=d.action_map,
                    help="forward: the agent cannot reverse (the lidar looks ahead); shielded: forward, with the speed "
                         "cut where the commanded arc would touch a lidar point within 0.8 s, and the turn where "
                         "it would swing a corner onto one; shielded_braking: the same, the arc starting at the "
                         "robot's own speed and braking as the Jackal does; cautious: forward, the speed held to "
                         "max(0.5, 1.5 (d - 0.5)) m/s with d the distance to the nearest lidar point that moved over "
                         "the last 0.2 s (needs --lidar-history with FRAMES x STRIDE > 2); cautious_shielded: "
                         "cautious behind the shield; identity: raw actions")
    tr.add_argument("--eval-every", type=int, default=d.eval_every, help="steps between evaluations (0: none)")
    tr.add_argument("--eval-episodes", type=int, default=d.eval_episodes)
    tr.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every,
                    help="steps between resumable checkpoints, rounded up to whole PPO rollouts (0: none; each "
                         "checkpoint starts every env on a new seeded episode; SAC's holds its replay buffer, "
                         "about 6 KB a step with the default lidar)")
    tr.add_argument("--resume", action="store_true",
                    help="continue the run in --out from its checkpoint, bit for bit (--timesteps may grow)")
    tr.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs into the run folder")
    tr.add_argument("--scene-weights", nargs="+", default=[], metavar="SCENE=W",
                    help="training only: draw a mixture's scene (its file stem, e.g. doorway) W times as often as "
                         "the others (integers; unnamed scenes 1); evaluations use the registered mixture")
    tr.add_argument("--train-reward", nargs="+", default=[], metavar="NAME=VALUE",
                    help="training only: reward arguments of the env (e.g. collision_reward=-20); evaluations "
                         "and the saved agent use the registered rewards")
    tr.add_argument("--init-from", default="", metavar="AGENT",
                    help="start from this saved agent's policy weights (a folder made by train-rl; the same "
                         "algorithm, observations and network), e.g. to fine-tune with --train-reward")
    tr.add_argument("--no-progress", action="store_true")
    tr.set_defaults(func=_train)


def _pairs(items: list[str], kind, option: str) -> dict:
    """NAME=VALUE strings as a dict, VALUE read with ``kind``; a malformed one is a ValueError naming it."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out[name] = kind(value)
        except ValueError:
            expected = "INTEGER" if kind is int else "NUMBER"
            raise ValueError(f"{option}: expected NAME={expected}, got {item!r}") from None
    return out


def _train(args: argparse.Namespace) -> int:
    from proxemo_sim.rl.train import RLTrainConfig, train

    cfg = RLTrainConfig(algo=args.algo, env=args.env, timesteps=args.timesteps, out=args.out, overwrite=args.overwrite,
                        n_envs=args.n_envs,
                        vec_env=args.vec_env, seed=args.seed, features=args.features,
                        learning_rate=args.learning_rate, gamma=args.gamma,
                        n_steps=args.n_steps, batch_size=args.batch_size, net_arch=list(args.net_arch),
                        n_epochs=args.n_epochs, ent_coef=args.ent_coef, extractor=args.extractor,
                        lidar_pool=args.lidar_pool, lidar_clip=args.lidar_clip, action_map=args.action_map,
                        lidar_history=args.lidar_history, lidar_history_stride=args.lidar_history_stride,
                        eval_every=args.eval_every, eval_episodes=args.eval_episodes, tensorboard=args.tensorboard,
                        checkpoint_every=args.checkpoint_every, resume=args.resume,
                        progress=not args.no_progress,
                        scene_weights=_pairs(args.scene_weights, int, "--scene-weights"),
                        train_reward=_pairs(args.train_reward, float, "--train-reward"), init_from=args.init_from)
    record = train(cfg)
    last = record["evaluations"][-1] if record["evaluations"] else None
    print(f"{cfg.algo} on {cfg.env}: {cfg.timesteps} steps in {record['train_seconds']:.0f} s "
          f"({record['steps_per_second']:.0f} steps/s)"
          + (f"; last evaluation: success {last['success_rate']}, return {last['mean_return']:.2f}" if last else "")
          + f"; agent in {cfg.out}")
    return 0
