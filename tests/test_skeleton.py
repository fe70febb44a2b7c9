"""Body sizes and the standing pose of the 16-joint skeleton."""

import numpy as np
import pytest

from proxemo_sim.gait.skeleton import (
    BONES,
    HEIGHT_RANGE,
    JOINT_INDEX,
    LIMB_RADII,
    N_JOINTS,
    PARENTS,
    BodyShape,
    body_from_height,
    sample_body,
    standing_pose,
)


def _lengths(pose: np.ndarray) -> np.ndarray:
    parents = [p for p, _ in BONES]
    children = [c for _, c in BONES]
    return np.linalg.norm(pose[..., children, :] - pose[..., parents, :], axis=-1)


def test_constants_unchanged():
    assert PARENTS == (-1, 0, 1, 2, 2, 4, 5, 2, 7, 8, 0, 10, 11, 0, 13, 14)
    assert N_JOINTS == 16 and len(BONES) == 15
    assert LIMB_RADII.shape == (15,) and np.all(LIMB_RADII > 0)


def test_sample_body_heights_and_proportions():
    rng = np.random.default_rng(0)
    bodies = [sample_body(rng) for _ in range(400)]
    heights = np.array([b.height for b in bodies])
    assert heights.min() >= HEIGHT_RANGE[0] and heights.max() <= HEIGHT_RANGE[1]
    assert 1.64 < heights.mean() < 1.73 and heights.std() > 0.06
    legs = np.array([b.leg_length / b.height for b in bodies])
    assert 0.46 < legs.mean() < 0.52 and legs.std() > 0.005  # Drillis & Contini: 0.491 H
    arms = np.array([(b.upper_arm + b.forearm) / b.height for b in bodies])
    assert 0.31 < arms.mean() < 0.35


def test_body_is_deterministic_and_height_can_be_fixed():
    a = sample_body(np.random.default_rng(5))
    b = sample_body(np.random.default_rng(5))
    assert a == b
    c = sample_body(np.random.default_rng(1), height=1.80)
    assert c.height == 1.80


def test_standing_pose_matches_bone_lengths_and_stature():
    for seed in range(5):
        body = sample_body(np.random.default_rng(seed))
        pose = standing_pose(body)
        assert pose.shape == (16, 3)
        np.testing.assert_allclose(_lengths(pose), body.bone_lengths(), atol=1e-12)
        np.testing.assert_allclose(pose[0, :2], 0.0)
        j = JOINT_INDEX
        assert pose[j["l_hip"], 1] > 0 > pose[j["r_hip"], 1]  # facing +x, left is +y
        assert pose[j["l_hand"], 1] > 0 > pose[j["r_hand"], 1]
        np.testing.assert_allclose(pose[[j["l_foot"], j["r_foot"]], 2], body.ankle_height)
        top = pose[j["head"], 2] + body.head_center_offset + body.head_radius
        assert abs(top - body.height) < 0.03 * body.height


def test_body_from_height_rejects_nonsense():
    with pytest.raises(ValueError, match="height"):
        body_from_height(float("nan"))
    with pytest.raises(ValueError, match="height"):
        body_from_height(175.0)  # centimetres by mistake
    assert isinstance(body_from_height(1.7), BodyShape)


def test_limb_radii_scale_with_stature():
    small, tall = body_from_height(1.5), body_from_height(1.9)
    assert np.all(tall.limb_radii() > small.limb_radii())
    assert tall.to_dict()["height"] == 1.9
