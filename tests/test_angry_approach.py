"""Issue acceptance: on AngryApproach, ProxEmo's comfort space keeps the robot farther from the angry
walker than plain footprint inflation does, without collisions."""

import gymnasium as gym
import numpy as np

import proxemo_sim  # noqa: F401
from proxemo_sim.policies.scripted import env_kwargs_for, make_policy

SEEDS = range(20)


def _min_clearance(name: str, seed: int) -> tuple[float, bool, bool]:
    env = gym.make("proxemo_sim/AngryApproach-v1", **env_kwargs_for(name))
    policy = make_policy(name)
    obs, info = env.reset(seed=seed)
    closest = np.inf
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        closest = min(closest, float(info["clearances"][0]))
        if terminated or truncated:
            break
    env.close()
    return closest, bool(info["collision"]), bool(info["is_success"])


def test_proxemo_keeps_a_larger_distance_to_the_angry_walker():
    plain = [_min_clearance("dwa", s) for s in SEEDS]
    proxemo = [_min_clearance("dwa-proxemo", s) for s in SEEDS]
    wider = sum(p[0] > d[0] for p, d in zip(proxemo, plain, strict=True))
    assert not any(c for _, c, _ in plain + proxemo), "a policy collided"
    assert wider >= 16, (wider, [round(p[0] - d[0], 3) for p, d in zip(proxemo, plain, strict=True)])
    assert sum(ok for *_, ok in proxemo) >= 16  # and it still gets there
