"""``proxemo-sim eval``: score a policy on an environment over seeded episodes."""

from __future__ import annotations

import argparse

from proxemo_sim.envs.registration import DEFAULT_ENV


def register(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser("eval", help="evaluate a policy: social-navigation metrics with 95%% intervals")
    ev.add_argument("--policy", required=True,
                    help="scripted policy (greedy, dwa, dwa-fixed, dwa-proxemo, dwa-oracle), a shipped agent "
                    "(ppo_socialnav_v1, ppo_socialnav_emotions_v1; for v0 ppo_socialnav, ppo_socialnav_emotions) or "
                    "an agent folder")
    ev.add_argument("--env", default=DEFAULT_ENV, help="environment id")
    ev.add_argument("--episodes", type=int, default=20, help="episodes (seeds SEED .. SEED+N-1)")
    ev.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    ev.add_argument("--json", metavar="OUT", help="write the figures and the per-episode results here")
    ev.add_argument("--engine", default="local", choices=["local", "ray"],
                    help="where the episodes run: in this process, or as Ray tasks (a local Ray, or the cluster "
                    "named by RAY_ADDRESS; needs the extra proxemo-sim[ray])")
    ev.add_argument("--workers", type=int, metavar="N",
                    help="CPUs of a local Ray (default: all cores); unused with RAY_ADDRESS or --engine local")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.set_defaults(func=_eval)


def _eval(args: argparse.Namespace) -> int:
    import json

    from proxemo_sim.cli import CliError
    from proxemo_sim.eval.runner import MissingExtraError, evaluate
    from proxemo_sim.files import atomic_write_text

    try:
        result = evaluate(args.policy, args.env, args.episodes, seed=args.seed, engine=args.engine,
                          progress=not args.no_progress, workers=args.workers)
    except (MissingExtraError, ConnectionError) as exc:
        raise CliError(str(exc)) from exc
    for key, value in result.items():
        if isinstance(value, dict) and "mean" in value:
            low, high = value["ci95"]
            print(f"{key:<38} {value['mean']:9.3f}   95% CI [{low:.3f}, {high:.3f}]   n={value['n']}")
    if args.json:
        from proxemo_sim.provenance import write_command_provenance

        atomic_write_text(args.json, json.dumps(result, indent=2, allow_nan=True) + "\n")
        record = write_command_provenance(args.json, args, seeds=[args.seed + i for i in range(args.episodes)])
        print(f"wrote {args.json} and {record}")
    return 0
