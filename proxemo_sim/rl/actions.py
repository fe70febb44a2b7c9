"""How an agent's actions map to the environment's, as part of the agent.

``forward``: the agent's first action component a0 in [-1, 1] becomes the forward command
(a0 + 1) / 2 in [0, 1], so the robot never reverses; the yaw command passes unchanged. The scan
covers 270 degrees ahead: an agent that may reverse can learn to drive backwards, blind (a PPO run
with ``identity`` did: mean speed -1.3 m/s, most episodes ending on an obstacle behind it).
Training wraps the environments with :class:`MappedActions`; a saved agent applies the same map in
``predict``, so the environment itself is unchanged.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

ACTION_MAPS = ("identity", "forward")


def map_action(name: str, action: np.ndarray) -> np.ndarray:
    if name == "identity":
        return action
    if name == "forward":
        a = np.array(action, dtype=np.float32, copy=True)
        a[..., 0] = (np.clip(a[..., 0], -1.0, 1.0) + 1.0) * 0.5
        return a
    raise ValueError(f"unknown action map {name!r}; expected one of {', '.join(ACTION_MAPS)}")


class MappedActions(gym.ActionWrapper):
    """The environment seen through an action map (the agent still acts in [-1, 1]^2)."""

    def __init__(self, env: gym.Env, name: str = "forward"):
        super().__init__(env)
        map_action(name, np.zeros(env.action_space.shape, np.float32))  # validates the name
        self.map_name = name

    def action(self, action):
        return map_action(self.map_name, action)
