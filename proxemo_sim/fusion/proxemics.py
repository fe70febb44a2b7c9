"""Comfort space and inflation radius: ProxEmo's proxemic fusion, as REFERENCE section 1 decides.

The classifier gives a 4x4 softmax ``E`` over (emotion, view group): rows in ``EMOTIONS`` order
("happy", "sad", "angry", "neutral"), columns view groups 0..3 (0 walks toward the robot, 2 walks
away, 1 and 3 the sides; the paper's groups 1..4). From it:

- ``m_j = max_g E[j, g]``: how strongly emotion ``j`` is seen, in its most likely view;
- ``g_hat``: the arg-max of the column sums ``sum_j E[j, g]``, i.e. of the view-group marginal.
  We take the marginal rather than the arg-max cell so that the view estimate uses all the
  probability mass; an exact tie goes to the group with the larger weight (the safer choice);
- ``c = v_g(g_hat) * sum_j c_j m_j / sum_j m_j`` (metres), with ``v_g = (1, 0.5, 0, 0.5)``.

The inflation radius of a pedestrian is ``r = c - (max(dh) - min(dh))`` where ``dh`` are the lidar
ranges of the beams that hit them (the depth the body already occupies in the scan), kept at least
the fixed inner space: ``r_eff = max(r, r_fixed)``, ``r_fixed = 0.30 m`` (the Jackal nav stack's
inflation radius). So a walker seen from behind (``v_g = 0``) still keeps ``r_fixed``.
"""

from __future__ import annotations

import math

import numpy as np

from proxemo_sim.gait.skeleton import EMOTIONS

COMFORT_CONSTANTS: dict[str, float] = {"happy": 0.9004, "sad": 1.1271, "angry": 0.9975, "neutral": 0.9203}
"""Comfort constants c_j in metres (the paper's centimetres / 100), keyed by emotion."""
VIEW_GROUP_WEIGHTS: tuple[float, float, float, float] = (1.0, 0.5, 0.0, 0.5)
"""v_g for view groups 0 (front), 1 (side), 2 (back), 3 (other side)."""
FIXED_INNER_SPACE: float = 0.30
"""r_fixed, metres: the least inflation any pedestrian gets."""

COMFORT_BY_EMOTION = np.array([COMFORT_CONSTANTS[e] for e in EMOTIONS])
"""The comfort constants as an array in EMOTIONS order (for compiled code and batches)."""
VIEW_WEIGHTS = np.array(VIEW_GROUP_WEIGHTS)
_C, _V = COMFORT_BY_EMOTION, VIEW_WEIGHTS


def comfort_space(probs: np.ndarray) -> np.ndarray:
    """Comfort space c (metres) of (..., 4, 4) classifier outputs; returns shape (...,).

    ``probs`` need not sum to one (an outer product of marginals, or unnormalised scores >= 0, work
    the same) but must be finite, >= 0, and not all zero in any 4x4 block.
    """
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim < 2 or p.shape[-2:] != (len(EMOTIONS), len(VIEW_GROUP_WEIGHTS)):
        raise ValueError(f"comfort_space: probs must have shape (..., 4, 4) (emotion x view group), got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("comfort_space: probs must be finite and >= 0")
    m = p.max(axis=-1)  # (..., 4): m_j
    total = m.sum(axis=-1)
    if np.any(total <= 0):
        raise ValueError("comfort_space: a 4x4 block of probs is all zero; expected a probability table")
    marginal = p.sum(axis=-2)  # (..., 4): view-group marginal
    is_best = marginal >= marginal.max(axis=-1, keepdims=True)
    weight = np.where(is_best, _V, -np.inf).max(axis=-1)  # v_g(g_hat), ties to the larger weight
    return weight * (m @ _C) / total


def _check_nonnegative(name: str, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)) or np.any(value < 0):
        raise ValueError(f"inflation_radius: {name} must be finite and >= 0, got {value!r}")


def inflation_radius_from_spread(comfort: float | np.ndarray, spread: float | np.ndarray,
                                 r_fixed: float = FIXED_INNER_SPACE) -> np.ndarray:
    """r_eff = max(comfort - spread, r_fixed), elementwise (comfort and spread broadcast)."""
    c = np.asarray(comfort, dtype=np.float64)
    s = np.asarray(spread, dtype=np.float64)
    _check_nonnegative("comfort", c)
    _check_nonnegative("the range spread", s)
    _check_nonnegative("r_fixed", np.asarray(r_fixed, dtype=np.float64))
    return np.maximum(c - s, r_fixed)


def inflation_radius_of(comfort: float, spread: float, r_fixed: float = FIXED_INNER_SPACE) -> float:
    """:func:`inflation_radius_from_spread` of one person, in Python floats (the same checks, messages and
    value, without numpy's per-call cost: the costmap asks for it for every tracked person every step)."""
    for name, value in (("comfort", comfort), ("the range spread", spread), ("r_fixed", r_fixed)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"inflation_radius: {name} must be finite and >= 0, got {np.asarray(value)!r}")
    return max(comfort - spread, r_fixed)


def inflation_radius(comfort: float | np.ndarray, dh: np.ndarray | float,
                     r_fixed: float = FIXED_INNER_SPACE) -> np.ndarray:
    """Effective inflation radius r_eff (metres) of a pedestrian.

    ``dh`` is either a scalar, taken as the spread ``max(dh) - min(dh)`` already computed, or an
    array whose last axis holds the ranges of the beams that hit that pedestrian (then ``comfort``
    broadcasts against ``dh.shape[:-1]``). Returns a 0-d array for scalar inputs.
    """
    d = np.asarray(dh, dtype=np.float64)
    if d.ndim == 0:
        return inflation_radius_from_spread(comfort, d, r_fixed)
    if d.shape[-1] == 0:
        raise ValueError("inflation_radius: dh holds no ranges; expected the ranges of the beams that hit the person")
    _check_nonnegative("dh", d)
    return inflation_radius_from_spread(comfort, np.ptp(d, axis=-1), r_fixed)
