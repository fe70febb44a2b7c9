"""Print, for every scene of two versions, how deep people's bodies overlap and how fast the crowd walks.

    .venv/bin/python scripts/body_overlap.py [--versions v5 v6] [--seeds 0 1] [--steps 600] [--pedestrians 10]

Robot standing, one run per scene and seed (``proxemo_sim.eval.body_overlap``); medians are not needed: a
seed gives the same run, bit for bit. Scenes whose start regions hold fewer people run with their own crowd.
"""

from __future__ import annotations

import argparse


def main() -> int:
    import gymnasium as gym

    from proxemo_sim.envs.registration import latest_ids
    from proxemo_sim.eval.body_overlap import TOUCH, measure

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--versions", nargs=2, default=["v5", "v6"], metavar=("BEFORE", "AFTER"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--pedestrians", type=int, default=10)
    args = parser.parse_args()
    before, after = args.versions
    print(f"| scene | people | {before}: deepest (cm) | steps > {TOUCH * 100:.0f} cm | speed (m/s) | "
          f"{after}: deepest (cm) | steps > {TOUCH * 100:.0f} cm | speed (m/s) | speed ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for env_id in latest_ids(after):
        if env_id.replace(f"-{after}", f"-{before}") not in gym.registry:
            continue  # a scene new in the later version
        rows = {}
        for version in (before, after):
            runs = [measure(env_id.replace(f"-{after}", f"-{version}"), seed, args.steps, args.pedestrians)
                    for seed in args.seeds]
            rows[version] = (max(r["deepest_overlap_m"] for r in runs), sum(r["steps_over_touch"] for r in runs),
                             sum(r["mean_speed_mps"] for r in runs) / len(runs), runs[0]["pedestrians"])
        b, a = rows[before], rows[after]
        name = env_id.split("/")[1].rsplit("-", 1)[0]
        total = args.steps * len(args.seeds)
        print(f"| {name} | {a[3]} | {b[0] * 100:.1f} | {b[1]}/{total} | {b[2]:.3f} | {a[0] * 100:.1f} | "
              f"{a[1]}/{total} | {a[2]:.3f} | {a[2] / b[2]:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
