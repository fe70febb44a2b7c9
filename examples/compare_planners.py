"""Compare navigation policies on the same seeded episodes: success, safety and comfort figures.

    .venv/bin/python examples/compare_planners.py --episodes 20 --env-id proxemo_sim/Crossing-v6
    .venv/bin/python examples/compare_planners.py --smoke        # what CI runs

Episode ``i`` of every policy resets with seed ``seed + i``, so the policies meet the same crowds.
Figures are means over episodes with 95% intervals (``proxemo_sim.eval.metrics``); the table is also
written as JSON with ``--out``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from _args import parse

COLUMNS = (("success_rate", "success"), ("collision_rate", "collision"), ("nav_time", "time s"),
           ("min_clearance", "clear m"), ("comfort_intrusion_rate", "intrusion"), ("path_length", "path m"),
           ("jerk", "jerk"))


@dataclass
class Args:
    """Compare navigation policies on the same seeded episodes."""

    env_id: str = "proxemo_sim/SocialNav-v6"
    """Gymnasium id of the environment"""
    policies: str = "greedy,dwa,dwa-fixed,dwa-facing,dwa-proxemo,dwa-oracle"
    """comma-separated policy names (or saved agent folders)"""
    episodes: int = 10
    """episodes per policy"""
    seed: int = 0
    """seed of the first episode"""
    max_episode_steps: int | None = None
    """shorter episodes than the registered limit (None: the registered limit)"""
    out: Path | None = None
    """JSON file for the figures (None: print only)"""
    smoke: bool = False
    """a few seconds' run for CI: two policies, one episode of 15 steps each"""


def _cell(entry: dict) -> str:
    mean = entry["mean"]
    return "n/a" if mean is None or (isinstance(mean, float) and math.isnan(mean)) else f"{mean:.3f}"


def main(args: Args) -> dict:
    from proxemo_sim.eval.runner import evaluate

    if args.smoke:
        args.policies, args.episodes, args.max_episode_steps = "greedy,dwa-proxemo", 1, 15
    names = [p.strip() for p in args.policies.split(",") if p.strip()]
    if not names:
        raise SystemExit("--policies: give at least one policy name")
    env_kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    results = {name: evaluate(name, args.env_id, args.episodes, seed=args.seed, env_kwargs=env_kwargs,
                              progress=not args.smoke) for name in names}

    width = max(len(n) for n in names) + 2
    print(f"{args.env_id}, {args.episodes} episodes per policy (seeds {args.seed}..{args.seed + args.episodes - 1})")
    print("policy".ljust(width) + "".join(title.rjust(11) for _, title in COLUMNS))
    for name, summary in results.items():
        print(name.ljust(width) + "".join(_cell(summary[key]).rjust(11) for key, _ in COLUMNS))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_name(f".{args.out.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(results, indent=2, default=lambda v: None))
        os.replace(tmp, args.out)
        print(f"figures in {args.out}")
    return results


if __name__ == "__main__":
    main(parse(Args))
