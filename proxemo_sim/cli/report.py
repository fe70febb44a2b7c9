"""``proxemo-sim report``: every policy on every scenario (:mod:`proxemo_sim.eval.report`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from proxemo_sim.eval.report import DEFAULT_POLICIES, run_report


def register(sub: argparse._SubParsersAction) -> None:
    rp = sub.add_parser("report", help="evaluate every policy on every scenario; Markdown table and plots",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    rp.add_argument("--policies", nargs="+", default=list(DEFAULT_POLICIES),
                    help="scripted policy names, shipped agent names and agent folders")
    rp.add_argument("--envs", nargs="+", default=None,
                    help="environment ids (default: None, the newest version of every scenario)")
    rp.add_argument("--episodes", type=int, default=50, help="episodes per policy and scenario")
    rp.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    rp.add_argument("--out", default="docs/results", help="folder for README.md, PNGs, results.json")
    rp.add_argument("--engine", default="local", choices=["local", "ray"], help="as for eval")
    rp.add_argument("--workers", type=int, help="CPUs of a local Ray")
    rp.add_argument("--resume", action="store_true",
                    help="keep the finished pairs and episodes found in OUT/runs")
    rp.add_argument("--overwrite", action="store_true", help="run every pair again in a folder that holds a report")
    rp.add_argument("--no-progress", action="store_true")
    rp.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from proxemo_sim.envs.registration import latest_ids

    envs = args.envs or latest_ids()
    run_report(list(args.policies), envs, args.episodes, args.seed, Path(args.out), engine=args.engine,
               workers=args.workers, resume=args.resume, progress=not args.no_progress,
               overwrite=args.overwrite)
    print(f"wrote {Path(args.out) / 'README.md'}")
    return 0
