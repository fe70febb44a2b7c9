"""Commands of the environment stage: ``demo`` and ``bench``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("demo", help="run one seeded episode and print its outcome")
    demo.add_argument("--env", default="proxemo_sim/SocialNav-v0", help="environment id")
    demo.add_argument("--seed", type=int, default=0, help="episode seed")
    demo.add_argument("--policy", default="greedy", choices=["greedy", "random"],
                      help="greedy: turn to the goal and drive; random: uniform actions")
    demo.set_defaults(func=_demo)

    bench = sub.add_parser("bench", help="time the simulation's stages; prints a table, writes JSON")
    bench.add_argument("--json", metavar="FILE", help="write the figures to this JSON file")
    bench.add_argument("--steps", type=int, default=1000, help="env steps to time (after warm-up)")
    bench.add_argument("--pedestrians", type=int, default=10, help="crowd size for the timed scene")
    bench.add_argument("--scenario", default="social_nav", help="scenario name or TOML path")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions (for smoke tests)")
    bench.set_defaults(func=_bench)


def _demo(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import numpy as np

    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.nav.greedy import GreedyGoalPolicy

    if args.env not in gym.registry:
        known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
        raise ValueError(f"unknown environment {args.env!r}; expected one of {known}")
    env = gym.make(args.env)
    policy = GreedyGoalPolicy()
    obs, info = env.reset(seed=args.seed)
    total, steps, clearance = 0.0, 0, np.inf
    while True:
        if args.policy == "greedy":
            action, _ = policy.predict(obs)
        else:
            action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        clearance = min(clearance, info.get("pedestrian_clearance", np.inf))
        if terminated or truncated:
            break
    outcome = ("success" if info["is_success"] else f"collision with {info['collided_with']}"
               if info["collision"] else "physics fault" if info["physics_fault"] else "timeout")
    print(f"{args.env} seed {args.seed} policy {args.policy}: {outcome} after {steps} steps "
          f"({info['sim_time']:.1f} s simulated), return {total:.2f}, "
          f"distance to goal {info.get('distance_to_goal', float('nan')):.2f} m, "
          f"closest pedestrian clearance {clearance:.2f} m")
    env.close()
    return 0


def _bench(args: argparse.Namespace) -> int:
    from proxemo_sim.bench import run_bench

    run_bench(scenario=args.scenario, steps=args.steps, pedestrians=args.pedestrians, json_path=args.json,
              quick=args.quick)
    return 0
