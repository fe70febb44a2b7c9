"""A goal-seeking controller that ignores obstacles: the simplest scripted policy.

It turns toward the goal and drives when roughly facing it. It is the demo's policy until the
Dynamic Window planner exists, and a floor for every other policy's figures. Like every policy in
proxemo_sim it exposes stable-baselines3's ``predict`` so ``evaluate_policy`` treats it like PPO.
"""

from __future__ import annotations

import math

import numpy as np


class GreedyGoalPolicy:
    """``predict`` maps a ``SocialNav`` observation to a normalised (v, omega) action."""

    def __init__(self, max_linear_speed: float = 2.0, max_angular_speed: float = 4.0,
                 cruise_speed: float = 0.8, turn_gain: float = 1.5):
        self.max_linear_speed = max_linear_speed
        self.max_angular_speed = max_angular_speed
        self.cruise_speed = cruise_speed
        self.turn_gain = turn_gain

    def _action(self, distance: float, bearing: float) -> np.ndarray:
        omega = self.turn_gain * bearing
        # Slow down when facing away (no driving when the goal is behind) and near the goal.
        v = self.cruise_speed * max(0.0, math.cos(bearing)) ** 2 * min(1.0, distance / 0.8)
        return np.array([v / self.max_linear_speed, omega / self.max_angular_speed], np.float32).clip(-1, 1)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        goal = np.asarray(observation["goal"], dtype=np.float64)
        if goal.ndim == 1:
            return self._action(goal[0], goal[1]), state
        return np.stack([self._action(g[0], g[1]) for g in goal]), state
