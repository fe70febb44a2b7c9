"""Metrics against hand-computed episodes."""

import math

import numpy as np
import pytest

from proxemo_sim.eval.metrics import EpisodeLog, aggregate, wilson_interval


def _info(x, y, yaw, clear, intr, goal=(10.0, 0.0), emotions=(2, 0)):
    return {"robot_pose": np.array([x, y, yaw]), "goal_position": np.array(goal), "clearances": np.array(clear),
            "comfort_intrusions": np.array(intr, bool), "true_emotions": np.array(emotions)}


def test_straight_run_to_the_goal():
    log = EpisodeLog(dt=0.1)
    log.start(_info(0, 0, 0, [2.0, 3.0], [False, False]))
    for k in range(1, 11):
        near = k in (4, 5, 6)  # three steps within 0.15 m of the angry person (index 0)
        log.step(_info(0.1 * k, 0, 0, [0.15 if near else 1.0, 3.0], [near, False]), k == 10, False)
    log.step  # noqa: B018
    log.outcome = "success"
    m = log.metrics()
    assert m["success"] == 1.0 and m["nav_time"] == pytest.approx(1.0)
    assert m["path_length"] == pytest.approx(1.0)
    assert m["path_irregularity"] == pytest.approx(0.0)
    assert m["min_clearance"] == pytest.approx(0.15)
    assert m["danger_rate"] == pytest.approx(3 / 11)
    assert m["personal_space_compliance"] == pytest.approx(8 / 11)
    assert m["comfort_intrusion_rate"] == pytest.approx(3 / 11)
    assert m["comfort_intrusion_rate_angry"] == pytest.approx(3 / 11)
    assert m["comfort_intrusion_duration_angry"] == pytest.approx(0.3)
    assert m["comfort_intrusion_rate_happy"] == 0.0
    assert math.isnan(m["comfort_intrusion_rate_sad"])
    assert m["jerk"] == pytest.approx(0.0, abs=1e-6)


def test_outcome_from_the_last_info():
    log = EpisodeLog(dt=0.1)
    log.start(_info(0, 0, 0, [2.0], [False], emotions=(1,)))
    log.step({**_info(0, 0, 0, [0.0], [True], emotions=(1,)), "collision": True}, True, False)
    m = log.metrics()
    assert m["collision"] == 1.0 and math.isnan(m["nav_time"])


def test_aggregate_rates_and_intervals():
    eps = [{"success": 1.0, "collision": 0.0, "timeout": 0.0, "path_length": 10.0 + i} for i in range(8)]
    eps += [{"success": 0.0, "collision": 1.0, "timeout": 0.0, "path_length": 5.0} for _ in range(2)]
    agg = aggregate(eps)
    assert agg["episodes"] == 10
    assert agg["success_rate"]["mean"] == pytest.approx(0.8)
    low, high = agg["success_rate"]["ci95"]
    assert low < 0.8 < high and low == pytest.approx(0.4902, abs=1e-3) and high == pytest.approx(0.9433, abs=1e-3)
    assert agg["path_length"]["mean"] == pytest.approx((sum(10 + i for i in range(8)) + 10) / 10)
    assert wilson_interval(0, 10)[0] == 0.0
