"""Gymnasium registration of the proxemo_sim environments (string entry points, versioned ids)."""

from __future__ import annotations

import gymnasium as gym

# id -> (entry point, scenario file stem, max_episode_steps)
ENVIRONMENTS = {
    "proxemo_sim/SocialNav-v0": ("proxemo_sim.envs.social_nav:SocialNavEnv", "social_nav", 600),
}


def register_envs() -> None:
    """Register every environment id; safe to call more than once."""
    for env_id, (entry_point, scenario, max_steps) in ENVIRONMENTS.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps,
                     kwargs={"scenario": scenario})
