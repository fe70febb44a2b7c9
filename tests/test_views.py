"""View angles, centred view groups, the camera frame and the y-up / z-up conversion."""

import numpy as np
import pytest

from proxemo_sim.gait.views import (
    to_camera_frame,
    view_angle,
    view_group,
    world_to_camera_matrix,
    yup_to_zup,
    zup_to_yup,
)


def test_view_angle_cardinal_directions():
    cam = (0.0, 0.0)
    ped = (3.0, 0.0)  # in front of a camera looking along +x
    assert view_angle((-1.0, 0.0), ped, cam) == pytest.approx(0.0)  # toward the camera
    assert view_angle((1.0, 0.0), ped, cam) == pytest.approx(180.0)  # away
    # Counter-clockwise from the to-camera direction (-x): -y is +90 deg, i.e. the camera's right.
    assert view_angle((0.0, -1.0), ped, cam) == pytest.approx(90.0)
    assert view_angle((0.0, 1.0), ped, cam) == pytest.approx(270.0)


def test_view_angle_is_invariant_to_scale_and_placement_and_vectorised():
    rng = np.random.default_rng(0)
    walk = rng.normal(size=(50, 2))
    ped = rng.normal(size=(50, 2)) * 5
    cam = rng.normal(size=(50, 2)) * 5
    a = view_angle(walk, ped, cam)
    assert a.shape == (50,) and np.all((a >= 0) & (a < 360))
    np.testing.assert_allclose(view_angle(3 * walk, ped + 7, cam + 7), a, atol=1e-9)
    for i in range(5):
        assert view_angle(walk[i], ped[i], cam[i]) == pytest.approx(a[i])


def test_view_angle_rejects_degenerate_input():
    with pytest.raises(ValueError, match="zero length"):
        view_angle((0.0, 0.0), (1.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="stands on the camera"):
        view_angle((1.0, 0.0), (1.0, 1.0), (1.0, 1.0))
    with pytest.raises(ValueError, match="NaN"):
        view_angle((np.nan, 0.0), (1.0, 0.0), (0.0, 0.0))


@pytest.mark.parametrize(
    "angle, group",
    [(0, 0), (44.999, 0), (-45, 0), (315, 0), (359.9, 0), (360, 0), (45, 1), (134.9, 1), (135, 2),
     (180, 2), (224.9, 2), (225, 3), (314.9, 3), (-46, 3), (720 + 90, 1)],
)
def test_view_group_bins_are_centred(angle, group):
    assert view_group(angle) == group


def test_view_group_vectorised_and_checked():
    expected = np.repeat([0, 1, 2, 3, 0], [9, 18, 18, 18, 9])
    np.testing.assert_array_equal(view_group(np.arange(0, 360, 5)), expected)
    with pytest.raises(ValueError, match="finite"):
        view_group(np.nan)
    # Finer groupings keep bin 0 centred on walking toward the camera.
    assert [view_group(a, 8) for a in (-22.4, 22.4, 22.5, 180.0, 337.5)] == [0, 0, 1, 4, 0]
    assert [view_group(a, 6) for a in (-29.9, 30.0, 90.0, 150.0)] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="n_groups"):
        view_group(10.0, 0)


def test_camera_frame_axes():
    cam_pos = np.array([1.0, 2.0, 0.5])
    for yaw in (0.0, 0.7, -2.0):
        fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        pts = cam_pos + np.stack([2 * fwd, -3 * left, np.array([0, 0, 1.5]), np.zeros(3)])
        out = to_camera_frame(pts, cam_pos, yaw)
        np.testing.assert_allclose(out[0], [0, 0, 2], atol=1e-12)  # ahead: +z
        np.testing.assert_allclose(out[1], [3, 0, 0], atol=1e-12)  # to the right: +x
        np.testing.assert_allclose(out[2], [0, 1.5, 0], atol=1e-12)  # above: +y
        np.testing.assert_allclose(out[3], 0, atol=1e-12)
        # Distances are kept (a rotation plus a translation).
        r = world_to_camera_matrix(yaw)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


def test_camera_frame_shapes_and_errors():
    joints = np.random.default_rng(1).normal(size=(4, 16, 3)).astype(np.float32)
    out = to_camera_frame(joints, np.zeros(3), 0.3)
    assert out.shape == joints.shape and out.dtype == np.float32
    with pytest.raises(ValueError, match="cam_pos"):
        to_camera_frame(joints, np.zeros(2), 0.0)
    with pytest.raises(ValueError, match="last axis"):
        to_camera_frame(np.zeros((4, 16, 2)), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="NaN"):
        to_camera_frame(np.full((1, 3), np.nan), np.zeros(3), 0.0)


def test_yup_zup_conversion_is_a_proper_rotation():
    # Facing +z with left +x in a y-up file is facing +x with left +y in the simulator.
    np.testing.assert_array_equal(yup_to_zup(np.array([0.0, 0.0, 1.0])), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(yup_to_zup(np.array([1.0, 0.0, 0.0])), [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(yup_to_zup(np.array([0.0, 1.0, 0.0])), [0.0, 0.0, 1.0])
    pts = np.random.default_rng(2).normal(size=(10, 16, 3))
    np.testing.assert_array_equal(zup_to_yup(yup_to_zup(pts)), pts)
    m = np.stack([yup_to_zup(e) for e in np.eye(3)], axis=1)
    assert np.linalg.det(m) == pytest.approx(1.0)
