"""Gymnasium registration of the proxemo_sim environments (string entry points, versioned ids)."""

from __future__ import annotations

import gymnasium as gym

# id -> (entry point, scenario file stem, max_episode_steps)
_ENTRY = "proxemo_sim.envs.social_nav:SocialNavEnv"
ENVIRONMENTS = {
    "proxemo_sim/SocialNav-v0": (_ENTRY, "social_nav", 600),
    "proxemo_sim/Plaza-v0": (_ENTRY, "plaza", 400),
    "proxemo_sim/Corridor-v0": (_ENTRY, "corridor", 500),
    "proxemo_sim/Crossing-v0": (_ENTRY, "crossing", 450),
    "proxemo_sim/Doorway-v0": (_ENTRY, "doorway", 500),
    "proxemo_sim/Overtake-v0": (_ENTRY, "overtake", 450),
    "proxemo_sim/AngryApproach-v0": (_ENTRY, "angry_approach", 300),
}


def register_envs() -> None:
    """Register every environment id; safe to call more than once."""
    for env_id, (entry_point, scenario, max_steps) in ENVIRONMENTS.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps,
                     kwargs={"scenario": scenario})
