"""Measure each shipped scene's population-mean comfort radius and write policies/population_comfort.json.

    .venv/bin/python scripts/population_comfort.py [--episodes 20] [--seed 500] [ENV_ID ...]

``dwa-fixed`` gives everyone that radius (``proxemo_sim.eval.population_comfort``): the mean true comfort
space of the people within 4 m of the robot, driven by plain ``dwa`` on seeds that no evaluation uses
(the report's are 1000-1049, the agents' cards 20000 on). Default: every scene of the newest version.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    from proxemo_sim.envs.registration import latest_ids
    from proxemo_sim.eval.population_comfort import WITHIN, measure
    from proxemo_sim.policies.scripted import POPULATION_COMFORT_FILE

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("envs", nargs="*", help="environment ids (default: every scene of the newest version)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=500)
    args = parser.parse_args()
    path = ROOT / "policies" / POPULATION_COMFORT_FILE
    table = json.loads(path.read_text()) if path.is_file() else {"scenes": {}}
    revision = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True,
                              text=True).stdout.strip()
    for env_id in args.envs or latest_ids():
        result = measure(env_id, args.episodes, args.seed, policy="dwa", within=WITHIN)
        result["git_revision"] = revision
        table["scenes"][env_id] = result
        print(f"{env_id}: {result['comfort_radius']:.3f} m over {result['person_steps']} person-steps", flush=True)
    table["about"] = ("Population-mean comfort radius of each scene's crowd for dwa-fixed "
                      "(proxemo_sim.eval.population_comfort); written by scripts/population_comfort.py")
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(table, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    print("wrote", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
