"""Render two versions of a scene side by side at the step where the older one's people overlap most.

    MUJOCO_GL=egl .venv/bin/python scripts/render_overlap.py [--scene Doorway] [--versions v5 v6] [--seed 0]
        [--out docs/images/solid_bodies.png]

Robot standing, 10 people; the camera looks at the closest pair of people of each version at that step.
"""

from __future__ import annotations

import argparse


def _run(env_id: str, seed: int, steps: int):
    import gymnasium as gym
    import mujoco
    import numpy as np

    from proxemo_sim.sim.pedestrians import deepest_overlap

    env = gym.make(env_id, num_pedestrians=10)
    env.reset(seed=seed)
    world = env.unwrapped.world
    depths = []
    for _ in range(steps):
        world.step(np.zeros(2), env.unwrapped.control_period)
        mujoco.mj_kinematics(world.model, world.data)
        depths.append(deepest_overlap(world.model, world.data, world.pedestrian_bodies))
    return world, depths


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="Doorway")
    parser.add_argument("--versions", nargs=2, default=["v5", "v6"], metavar=("BEFORE", "AFTER"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=300, help="steps searched for the deepest overlap")
    parser.add_argument("--out", default="docs/images/solid_bodies.png")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco
    import numpy as np

    import proxemo_sim  # noqa: F401  (registers the environments)

    before, after = args.versions
    _, depths = _run(f"proxemo_sim/{args.scene}-{before}", args.seed, args.steps)
    step = int(np.argmax(depths)) + 1
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    for ax, version in zip(axes, (before, after), strict=True):
        world, depths = _run(f"proxemo_sim/{args.scene}-{version}", args.seed, step)
        mujoco.mj_forward(world.model, world.data)
        roots = world.pedestrian_positions()
        n = len(roots)
        p, q = min(((a, b) for a in range(n) for b in range(a + 1, n)),
                   key=lambda ab: np.linalg.norm(roots[ab[0]] - roots[ab[1]]))
        camera = mujoco.MjvCamera()
        camera.lookat[:] = [*(0.5 * (roots[p] + roots[q])), 1.0]
        camera.distance, camera.azimuth, camera.elevation = 2.5, 120.0, -15.0
        with mujoco.Renderer(world.model, 480, 640) as renderer:
            renderer.update_scene(world.data, camera)
            ax.imshow(renderer.render())
        ax.set_title(f"{args.scene}-{version}, seed {args.seed}, step {step}: deepest overlap "
                     f"{depths[-1] * 100:.1f} cm")
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out} (step {step})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
