"""The population-mean comfort radius that dwa-fixed gives everyone (eval.population_comfort)."""

import math

import pytest

from proxemo_sim.eval.population_comfort import measure
from proxemo_sim.fusion.proxemics import COMFORT_CONSTANTS


def test_one_angry_walker_gives_the_angry_space_weighted_by_how_they_face_the_robot():
    result = measure("proxemo_sim/AngryApproach-v5", episodes=1, seed=3, policy="dwa")
    by = result["by_emotion"]
    assert math.isfinite(by["angry"]) and all(by[e] is None for e in ("happy", "sad", "neutral"))
    assert result["comfort_radius"] == by["angry"] and result["person_steps"] > 20
    # v_g is 1 facing, 0.5 from the side, 0 walking away: within 4 m the walker comes at the robot, then
    # walks away behind it (about 0.47 m on seeds 3-5)
    assert 0.25 * COMFORT_CONSTANTS["angry"] < result["comfort_radius"] < 0.75 * COMFORT_CONSTANTS["angry"]


def test_a_shorter_reach_counts_fewer_person_steps_and_bad_arguments_are_named():
    near = measure("proxemo_sim/AngryApproach-v5", episodes=1, seed=3, within=1.0)
    far = measure("proxemo_sim/AngryApproach-v5", episodes=1, seed=3, within=4.0)
    assert 0 < near["person_steps"] < far["person_steps"]
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        measure("proxemo_sim/AngryApproach-v5", episodes=0, seed=0)
    with pytest.raises(ValueError, match="within must be a positive number"):
        measure("proxemo_sim/AngryApproach-v5", episodes=1, seed=0, within=float("nan"))
