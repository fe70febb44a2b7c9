"""The DWA policies with the paper's lethal comfort spaces against graded ones, on every scenario of the newest
version: the same seeded episodes for each (seeds SEED .. SEED+N-1), figures with 95% intervals.

    .venv/bin/python scripts/compare_comfort_costs.py --episodes 20 --out docs/results/comfort_costs.json

docs/results/comfort_costs.md gives what it measured.
"""

from __future__ import annotations

import argparse
import json
import time

# dwa-fixed-1m is what comfort_costs.md measured as dwa-fixed (one 1.0 m space for everyone, before session 9).
MODES = (("dwa", "graded"), ("dwa-fixed-1m", "lethal"), ("dwa-fixed-1m", "graded"), ("dwa-proxemo", "lethal"),
         ("dwa-proxemo", "graded"), ("dwa-oracle", "graded"))  # plain dwa has no comfort spaces: one row
KEYS = ("success_rate", "collision_rate", "collision_robot_rate", "collision_pedestrian_rate", "timeout_rate",
        "comfort_intrusion_rate", "nav_time")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--out", required=True, help="JSON file for the figures")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be at least 1")

    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.envs.registration import latest_ids
    from proxemo_sim.eval.metrics import aggregate
    from proxemo_sim.eval.runner import run_episode
    from proxemo_sim.files import atomic_write_text, check_output_path
    from proxemo_sim.fusion.costmap import CostmapConfig
    from proxemo_sim.policies.scripted import env_kwargs_for, make_policy

    check_output_path(args.out, "--out", is_file=True)
    out = {"episodes": args.episodes, "seed": args.seed, "rows": {}}
    for env_id in latest_ids():
        for mode, comfort in MODES:
            start = time.time()
            episodes = [run_episode(mode, env_id, args.seed + k, env_kwargs=env_kwargs_for(mode),
                                    policy=make_policy(mode, env_id=env_id, costmap=CostmapConfig(comfort=comfort)))
                        for k in range(args.episodes)]
            figures = aggregate(episodes)
            row = {key: figures[key] for key in KEYS if key in figures}
            out["rows"][f"{env_id} {mode} {comfort}"] = row
            print(f"{env_id} {mode} {comfort}: success {row['success_rate']['mean']:.2f}, intrusion "
                  f"{row['comfort_intrusion_rate']['mean']:.3f} ({time.time() - start:.0f} s)", flush=True)
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
