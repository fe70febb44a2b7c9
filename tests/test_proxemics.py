"""Comfort space and inflation radius against hand-computed cases (REFERENCE section 1)."""

import numpy as np
import pytest

from proxemo_sim.fusion.proxemics import (
    COMFORT_CONSTANTS,
    FIXED_INNER_SPACE,
    VIEW_GROUP_WEIGHTS,
    comfort_space,
    inflation_radius,
    inflation_radius_from_spread,
)
from proxemo_sim.policies.benchmarks import default_angles, legs, synthetic_scan

HAPPY, SAD, ANGRY, NEUTRAL = range(4)


def one_hot(emotion: int, group: int) -> np.ndarray:
    table = np.zeros((4, 4))
    table[emotion, group] = 1.0
    return table


def test_constants_are_the_papers():
    assert COMFORT_CONSTANTS == {"happy": 0.9004, "sad": 1.1271, "angry": 0.9975, "neutral": 0.9203}
    assert VIEW_GROUP_WEIGHTS == (1.0, 0.5, 0.0, 0.5)
    assert FIXED_INNER_SPACE == 0.30


@pytest.mark.parametrize(("emotion", "group", "expected"), [
    (ANGRY, 0, 0.9975),  # walking toward the robot: v_g = 1
    (ANGRY, 1, 0.49875),  # side: v_g = 0.5
    (ANGRY, 2, 0.0),  # walking away (the paper's group 3): v_g = 0
    (SAD, 3, 0.56355),
    (HAPPY, 0, 0.9004),
    (NEUTRAL, 0, 0.9203),
])
def test_one_hot_tables(emotion, group, expected):
    assert float(comfort_space(one_hot(emotion, group))) == pytest.approx(expected, abs=1e-12)


def test_mixed_table_by_hand():
    # m = (0.1, 0.7, 0.2, 0): sum c_j m_j = 0.09004 + 0.78897 + 0.19950 = 1.07851, sum m_j = 1.
    # Column sums (0, 0.8, 0.2, 0): g_hat = 1, v_g = 0.5 -> c = 0.539255.
    table = np.zeros((4, 4))
    table[HAPPY, 1], table[SAD, 1], table[ANGRY, 2] = 0.1, 0.7, 0.2
    assert float(comfort_space(table)) == pytest.approx(0.539255, abs=1e-12)


def test_view_group_is_the_marginal_argmax_not_the_argmax_cell():
    # The largest cell (0.4) is in group 0, but group 2 holds more mass (0.6): g_hat = 2, c = 0.
    table = np.zeros((4, 4))
    table[ANGRY, 0] = 0.4
    table[SAD, 2], table[HAPPY, 2], table[NEUTRAL, 2] = 0.2, 0.2, 0.2
    assert float(comfort_space(table)) == 0.0


def test_uniform_table_is_the_mean_constant_and_ties_go_to_the_larger_weight():
    c = comfort_space(np.full((4, 4), 1 / 16))
    assert float(c) == pytest.approx((0.9004 + 1.1271 + 0.9975 + 0.9203) / 4, abs=1e-12)
    # A tie between group 2 (v = 0) and group 3 (v = 0.5) goes to group 3.
    table = np.zeros((4, 4))
    table[ANGRY, 2] = table[ANGRY, 3] = 0.5
    assert float(comfort_space(table)) == pytest.approx(0.5 * 0.9975)


def test_unnormalised_and_batched():
    tables = np.stack([one_hot(ANGRY, 0), 3.0 * one_hot(SAD, 1), one_hot(HAPPY, 2)]).reshape(3, 1, 4, 4)
    c = comfort_space(tables)
    assert c.shape == (3, 1)
    np.testing.assert_allclose(c[:, 0], [0.9975, 0.56355, 0.0])


@pytest.mark.parametrize("bad", [np.zeros((4, 3)), np.zeros(16), np.zeros((4, 4)), -one_hot(ANGRY, 0),
                                 np.full((4, 4), np.nan)])
def test_bad_tables_are_refused(bad):
    with pytest.raises(ValueError, match="comfort_space"):
        comfort_space(bad)


def test_inflation_radius_by_hand():
    # Ranges 2.80, 2.85, 2.87: the body already spans 0.07 m of depth.
    assert float(inflation_radius(0.9975, np.array([2.80, 2.85, 2.87]))) == pytest.approx(0.9275)
    assert float(inflation_radius(0.9975, 0.07)) == pytest.approx(0.9275)  # the spread given directly
    assert float(inflation_radius(0.5, 0.3)) == FIXED_INNER_SPACE  # 0.2 m is below r_fixed
    assert float(inflation_radius(0.0, 0.0)) == FIXED_INNER_SPACE
    assert float(inflation_radius(1.0, 0.1, r_fixed=0.5)) == pytest.approx(0.9)
    ranges = np.array([[2.0, 2.1], [3.0, 3.5]])  # two people, two beams each
    np.testing.assert_allclose(inflation_radius(np.array([1.0, 1.0]), ranges), [0.9, 0.5])
    np.testing.assert_allclose(inflation_radius_from_spread(np.array([1.0, 0.2]), np.array([0.1, 0.0])), [0.9, 0.3])


def test_inflation_radius_refuses_bad_input():
    with pytest.raises(ValueError, match="no ranges"):
        inflation_radius(1.0, np.zeros(0))
    with pytest.raises(ValueError, match="comfort"):
        inflation_radius(np.nan, 0.1)
    with pytest.raises(ValueError, match="spread"):
        inflation_radius(1.0, -0.1)


def test_angry_walker_at_3m_front_and_back():
    """The issue's case: an angry person 3 m ahead, seen walking toward the robot and from behind."""
    angles = default_angles()
    ranges, hit = synthetic_scan(angles, legs(3.0, 0.0, np.pi))
    beams = np.flatnonzero(hit >= 0)
    dh = ranges[beams]
    spread = dh.max() - dh.min()
    assert 0.0 < spread < 0.1  # the legs' near faces, a few centimetres deep
    front = inflation_radius(comfort_space(one_hot(ANGRY, 0)), dh)
    back = inflation_radius(comfort_space(one_hot(ANGRY, 2)), dh)
    assert float(front) == pytest.approx(0.9975 - spread)
    assert float(back) == FIXED_INNER_SPACE
