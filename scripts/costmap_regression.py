"""Record the costmaps of planner and env episodes, then check that a changed costmap gives them cell for cell.

    .venv/bin/python scripts/costmap_regression.py record runs/costmaps.npz   # before the change
    .venv/bin/python scripts/costmap_regression.py check runs/costmaps.npz    # after it: prints the mismatches

``record`` drives ``dwa-proxemo`` in SocialNav-v6, Doorway-v6 and AngryApproach-v6 and ``dwa-oracle`` in
Corridor-v6 (graded costmaps with swept capsules, 200 steps each from seed 1000) and the env's own lethal
``costmap`` observation in SocialNav-v6 (10 people, standing 100 steps then driving 50), and keeps every
``build_costmap`` call's inputs with a hash of its grid and clearance field (an ``.npz`` of plain arrays, read
back without pickle). ``check`` rebuilds each and compares the hashes. Session 11 used it for the costmap's
rewrite (786 calls).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import proxemo_sim  # noqa: F401  (registers the environments)
import proxemo_sim.fusion.costmap as costmap_module
import proxemo_sim.policies.scripted as scripted

EPISODES = (("proxemo_sim/SocialNav-v6", "dwa-proxemo"), ("proxemo_sim/Doorway-v6", "dwa-proxemo"),
            ("proxemo_sim/Corridor-v6", "dwa-oracle"), ("proxemo_sim/AngryApproach-v6", "dwa-proxemo"))
COMFORT = ("lethal", "graded")


def _digest(costmap) -> str:
    return hashlib.sha256(costmap.grid.tobytes() + costmap.clearance.tobytes()).hexdigest()


def record(path: Path) -> int:
    calls = []
    build = costmap_module.build_costmap

    def recording(ranges, angles, humans=(), config=None, max_range=30.0, keep_comfort=False, keep_obstacles=False):
        result = build(ranges, angles, humans, config, max_range, keep_comfort=keep_comfort,
                       keep_obstacles=keep_obstacles)
        calls.append((np.array(ranges, dtype=np.float64), np.array(angles, dtype=np.float64),
                      [(np.asarray(h[0], dtype=np.int64), float(h[1]),
                        np.asarray(h[2], dtype=np.float64) if len(h) == 3 else None) for h in humans],
                      config or costmap_module.CostmapConfig(), float(max_range), _digest(result)))
        return result

    scripted.build_costmap = recording
    import proxemo_sim.envs.social_nav  # noqa: F401  (the env imports build_costmap when it builds one)

    costmap_module.build_costmap = recording
    try:
        for env_id, name in EPISODES:
            env = gym.make(env_id, **scripted.env_kwargs_for(name))
            policy = scripted.make_policy(name, env_id)
            obs, _ = env.reset(seed=1000)
            state = None
            for t in range(200):
                action, state = policy.predict(obs, state=state, episode_start=np.array([t == 0]))
                obs, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
            env.close()
        env = gym.make("proxemo_sim/SocialNav-v6", num_pedestrians=10,
                       observations=("lidar", "goal", "velocity", "pedestrians", "costmap"))
        env.reset(seed=100)
        for t in range(150):
            env.step(np.zeros(2, np.float32) if t < 100 else np.array([0.5, 0.2], np.float32))
        env.close()
    finally:
        costmap_module.build_costmap = scripted.build_costmap = build
    arrays: dict[str, np.ndarray] = {}
    for i, (ranges, angles, humans, config, max_range, digest) in enumerate(calls):
        arrays[f"{i}_ranges"], arrays[f"{i}_angles"] = ranges, angles
        arrays[f"{i}_beams"] = np.concatenate([h[0] for h in humans]) if humans else np.zeros(0, np.int64)
        arrays[f"{i}_counts"] = np.array([len(h[0]) for h in humans], np.int64)
        arrays[f"{i}_r_eff"] = np.array([h[1] for h in humans], np.float64)
        arrays[f"{i}_sweep"] = np.array([h[2] if h[2] is not None else (np.nan, np.nan) for h in humans],
                                        np.float64).reshape(-1, 2)
        arrays[f"{i}_config"] = np.array([config.size, config.resolution, COMFORT.index(config.comfort), max_range])
        arrays[f"{i}_digest"] = np.array(digest)
    arrays["n"] = np.array(len(calls))
    np.savez_compressed(path, **arrays)
    print(f"recorded {len(calls)} costmaps into {path}")
    return 0


def check(path: Path) -> int:
    data = np.load(path, allow_pickle=False)
    bad = 0
    n = int(data["n"])
    for i in range(n):
        counts, beams = data[f"{i}_counts"], data[f"{i}_beams"]
        starts = np.concatenate([[0], np.cumsum(counts)])
        humans = []
        for k in range(len(counts)):
            person = (beams[starts[k]:starts[k + 1]], float(data[f"{i}_r_eff"][k]))
            sweep = data[f"{i}_sweep"][k]
            humans.append(person if np.isnan(sweep).any() else (*person, sweep))
        size, resolution, comfort, max_range = data[f"{i}_config"]
        config = costmap_module.CostmapConfig(size=float(size), resolution=float(resolution),
                                              comfort=COMFORT[int(comfort)])
        result = costmap_module.build_costmap(data[f"{i}_ranges"], data[f"{i}_angles"], humans, config,
                                              float(max_range))
        bad += _digest(result) != str(data[f"{i}_digest"])
    print(f"{n} costmaps, {bad} differ")
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("record", "check"))
    parser.add_argument("path", type=Path)
    args = parser.parse_args()
    return record(args.path) if args.mode == "record" else check(args.path)


if __name__ == "__main__":
    sys.exit(main())
