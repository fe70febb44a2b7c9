"""``proxemo-sim record``: several seeded episodes of a policy, one rerun recording each."""

from __future__ import annotations

import argparse
from pathlib import Path

from proxemo_sim.envs.registration import DEFAULT_ENV


def register(sub: argparse._SubParsersAction) -> None:
    from proxemo_sim.cli.envs import DEMO_POLICY

    rec = sub.add_parser("record", help="record episodes of a policy to .rrd files (one per episode)")
    rec.add_argument("--env", default=DEFAULT_ENV, help="environment id")
    rec.add_argument("--policy", default=DEMO_POLICY,
                     help="greedy, dwa, dwa-fixed, dwa-fixed-1m, dwa-facing, dwa-proxemo, dwa-oracle or a saved agent "
                          f"folder (default {DEMO_POLICY})")
    rec.add_argument("--episodes", type=int, default=1, help="number of episodes; episode i uses seed --seed + i")
    rec.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    rec.add_argument("--out-dir", type=Path, default=Path("runs/record"),
                     help="folder for <env>-<policy>-seed<N>.rrd and metrics.json")
    rec.add_argument("--camera-frames", action="store_true", help="also record the mast camera's RGB frames")
    rec.add_argument("--max-steps", type=int, default=None, help="end each episode after this many steps")
    rec.add_argument("--no-progress", action="store_true", help="no progress bar")
    rec.set_defaults(func=_record)


def _record(args: argparse.Namespace) -> int:
    import json
    import os

    from tqdm import tqdm

    from proxemo_sim.viz.episode import check_env_id, finite_or_none, record_to_file
    from proxemo_sim.viz.rerun_logger import RecorderConfig

    if isinstance(args.episodes, bool) or args.episodes < 1:
        raise ValueError(f"--episodes must be a positive integer, got {args.episodes}")
    check_env_id(args.env)
    config = RecorderConfig(camera_frames=args.camera_frames)
    name = args.env.split("/")[-1]
    policy_tag = Path(args.policy).name if Path(args.policy).is_dir() else args.policy
    results = []
    bar = tqdm(range(args.episodes), desc=f"record {args.policy} on {name}", unit="ep", disable=args.no_progress)
    for i in bar:
        seed = args.seed + i
        path = args.out_dir / f"{name}-{policy_tag}-seed{seed}.rrd"
        result = record_to_file(path, args.env, args.policy, seed, config, max_steps=args.max_steps)
        result["recording"] = str(path)
        results.append(finite_or_none(result))
        bar.set_postfix(outcome=result["outcome"], steps=result["steps"])
    summary = args.out_dir / "metrics.json"
    tmp = summary.with_name(f".{summary.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"env": args.env, "policy": args.policy, "episodes": results}, indent=2))
    os.replace(tmp, summary)
    outcomes = [r["outcome"] for r in results]
    print(f"{len(results)} episodes of {args.policy} on {args.env}: "
          + ", ".join(f"{o} {outcomes.count(o)}" for o in ("success", "collision", "timeout") if o in outcomes)
          + f"; recordings and metrics.json in {args.out_dir}")
    return 0
