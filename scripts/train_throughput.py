"""Training throughput of ``proxemo-sim train-rl`` (environment steps per second), for issue 20 and docs/performance.md.

    .venv/bin/python scripts/train_throughput.py [--tree DIR ...] [--steps 24576] [--rounds 1] [--json FILE]

For each source tree (``--tree``, default this checkout; pass an older checkout, e.g. a ``git worktree``, to
compare revisions in one run), each observation (the lidar agent and the emotion-aware one, which runs the whole
perception pipeline) and each way of stepping the 4 training envs (``dummy``: all in this process, torch's update
on both cores; ``subproc``: one worker process per env), it trains PPO for ``--steps`` steps (3 updates of 4 x
2048 by default) with no evaluation and no checkpoint, and reads the steps per second from the run's
``config.json``. The runs alternate between trees within a round, so a slow spell of a shared machine falls on
all of them alike.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CONFIGS = (("lidar", "dummy"), ("lidar", "subproc"), ("emotions", "dummy"), ("emotions", "subproc"))


def run_once(tree: Path, features: str, vec_env: str, steps: int, env_id: str) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "proxemo_sim.cli", "train-rl", "--env", env_id, "--features", features,
               "--vec-env", vec_env, "--n-envs", "4", "--timesteps", str(steps), "--eval-every", "0",
               "--checkpoint-every", "0", "--no-progress", "--out", str(out)]
        env = {**os.environ, "PYTHONPATH": str(tree)}
        subprocess.run(cmd, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return float(json.loads((out / "config.json").read_text())["steps_per_second"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", action="append", type=Path, help="source tree (repeat; default: this checkout)")
    parser.add_argument("--steps", type=int, default=24576)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--env", default="proxemo_sim/Mixed-v6")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    trees = args.tree or [Path(__file__).resolve().parents[1]]
    results: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        for features, vec_env in CONFIGS:
            for tree in trees:
                rate = run_once(tree.resolve(), features, vec_env, args.steps, args.env)
                key = f"{tree}|{features}|{vec_env}"
                results.setdefault(key, []).append(rate)
                print(f"{tree}  {features:8s} {vec_env:8s} {rate:7.0f} steps/s", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
