"""The comfort radius an emotion-blind planner must give everyone to leave the same mean room as ProxEmo.

ProxEmo gives a person the comfort space ``c = v_g c_emotion`` (``fusion.proxemics``): it depends on their
emotion and on which way they face the robot. A planner that reads neither is compared fairly only when it
gives every person the *population mean* of that space, over the people it meets: with a larger radius it
would buy fewer intrusions with longer paths, with a smaller one the reverse. :func:`measure` takes that mean
from the environment's truth: over every step of ``episodes`` seeded episodes driven by ``policy``, the true
``v_g c_emotion`` of each person within ``within`` m (footprint clearance) of the robot, where a comfort
space can act on the plan. ``scripts/population_comfort.py`` writes the shipped scenes' values to
``policies/population_comfort.json``, which ``dwa-fixed`` reads (``policies.scripted.population_comfort``).
The value is the registered scene's: an environment made with another crowd (``num_pedestrians``, a scenario
file of one's own) has its own mean, to be measured the same way.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from proxemo_sim.fusion.proxemics import COMFORT_BY_EMOTION, VIEW_WEIGHTS
from proxemo_sim.gait.skeleton import EMOTIONS

WITHIN = 4.0  # m: the largest comfort space (1.13 m) swept 1.5 s ahead at a brisk 1.4 m/s, rounded up


def measure(env_id: str, episodes: int, seed: int, policy: str = "dwa", within: float = WITHIN) -> dict:
    """Mean true comfort space (m) of the people within ``within`` m of the robot, over every step of
    ``episodes`` episodes (seeds ``seed``..) driven by ``policy``; with the person-steps it averages and the
    mean for each emotion (None where nobody of that emotion came near)."""
    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.eval.runner import load_policy

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if not (isinstance(within, (int, float)) and math.isfinite(within) and within > 0):
        raise ValueError(f"within must be a positive number of metres, got {within!r}")
    agent, needed = load_policy(policy, env_id)
    total, count = np.zeros(len(EMOTIONS)), np.zeros(len(EMOTIONS), dtype=np.int64)
    if policy in ("dwa", "greedy"):  # they read no emotions: spare the classifier (the truth is the env's)
        needed = {**needed, "classifier": "none"}
    env = gym.make(env_id, **needed)
    try:
        for k in range(episodes):
            obs, info = env.reset(seed=seed + k)
            state, start = None, True
            while True:
                near = np.asarray(info["clearances"]) <= within
                emotions = np.asarray(info["true_emotions"])[near]
                space = VIEW_WEIGHTS[np.asarray(info["true_view_groups"])[near]] * COMFORT_BY_EMOTION[emotions]
                np.add.at(total, emotions, space)
                np.add.at(count, emotions, 1)
                action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
                start = False
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated or "clearances" not in info:
                    break
    finally:
        env.close()
    n = int(count.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        by_emotion = total / count
    return {"env": env_id, "comfort_radius": float(total.sum() / n) if n else math.nan, "person_steps": n,
            "by_emotion": {e: float(v) if c else None for e, v, c in zip(EMOTIONS, by_emotion, count, strict=True)},
            "policy": policy, "episodes": episodes, "seed": seed, "within_m": float(within)}
