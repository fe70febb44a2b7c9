"""Figures over training seeds (eval.over_seeds)."""

import math

import pytest

from proxemo_sim.eval.over_seeds import ALL_SCENES, by_variant, variant_of


def _summary(success, time=None):
    out = {"success_rate": {"mean": success, "ci95": [0, 1], "n": 20}}
    out["nav_time"] = {"mean": time, "ci95": [0, 0], "n": 0 if time is None else 5}
    return out


def test_seeds_are_the_samples_and_missing_figures_are_left_out():
    results = {"A-v5": {"lidar-seed0": _summary(0.8, 10.0), "lidar-seed1": _summary(0.9, 12.0),
                        "lidar-seed2": _summary(1.0, None), "emotions-seed0": _summary(0.5, 9.0)},
               "B-v5": {"lidar-seed0": _summary(0.6, 20.0), "lidar-seed1": _summary(0.7, 22.0),
                        "lidar-seed2": _summary(0.8, 24.0), "emotions-seed0": _summary(0.7, 8.0)}}
    table = by_variant(results, metrics=("success_rate", "nav_time"))
    a = table["lidar"]["A-v5"]["success_rate"]
    assert a["mean"] == pytest.approx(0.9) and a["seeds"] == 3
    # t interval with 2 degrees of freedom: 4.303 * sd / sqrt(3), sd = 0.1
    assert a["ci95"] == pytest.approx([0.9 - 4.3027 * 0.1 / math.sqrt(3), 0.9 + 4.3027 * 0.1 / math.sqrt(3)], abs=1e-4)
    assert table["lidar"]["A-v5"]["nav_time"]["seeds"] == 2  # seed 2 had no successful episode timed
    assert table["lidar"]["A-v5"]["nav_time"]["per_seed"]["lidar-seed2"] is None
    # over scenes: each seed's mean of its scenes, then over seeds
    assert table["lidar"][ALL_SCENES]["success_rate"]["mean"] == pytest.approx((0.7 + 0.8 + 0.9) / 3)
    assert table["lidar"][ALL_SCENES]["nav_time"]["per_seed"]["lidar-seed2"] == 24.0
    one = table["emotions"][ALL_SCENES]["success_rate"]
    assert one["seeds"] == 1 and one["mean"] == pytest.approx(0.6) and all(math.isnan(v) for v in one["ci95"])


def test_labels_must_name_their_seed():
    assert variant_of("true_emotions-seed12") == ("true_emotions", 12)
    with pytest.raises(ValueError, match="does not end in -seed<k>"):
        by_variant({"A-v5": {"ppo_mixed_v4": _summary(1.0)}})
