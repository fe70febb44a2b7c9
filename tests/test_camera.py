"""The skeleton camera: field of view, range, occlusion (against mj_ray), depth noise, RGB, bad input."""

import math

import mujoco
import numpy as np
import pytest

from proxemo_sim.gait.views import to_camera_frame
from proxemo_sim.sensors.camera import CameraConfig, SkeletonCamera
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import World


def _world(scenario="social_nav", n=2):
    world = World(with_pedestrian_count(load_scenario(scenario), n))
    world.reset(np.random.default_rng(0))
    return world


def _place(world, positions, headings=None):
    """The reset's bodies stood at ``positions`` (N, 2) facing ``headings`` (rad); poses the scene."""
    base = world.pedestrians.joints
    n = len(positions)
    headings = np.zeros(n) if headings is None else np.asarray(headings, dtype=float)
    joints = np.empty((n, 16, 3))
    for i, (xy, yaw) in enumerate(zip(np.asarray(positions, dtype=float), headings, strict=True)):
        rel = base[i] - [base[i, 0, 0], base[i, 0, 1], 0.0]
        # Undo the reset's heading (hips across the walking direction), then turn to ``yaw``.
        hips = base[i, 10, :2] - base[i, 13, :2]
        turn = yaw - (math.atan2(hips[1], hips[0]) - math.pi / 2)
        c, s = math.cos(turn), math.sin(turn)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        joints[i] = rel @ rot.T + [xy[0], xy[1], 0.0]
    world.pedestrian_bodies.pose(world.data, joints)
    mujoco.mj_forward(world.model, world.data)
    return joints


def _camera(world, config=None):
    return SkeletonCamera(world.model, config=config, bodies=world.pedestrian_bodies)


def _robot(world, x, y, yaw):
    world.robot.set_pose2d(world.model, world.data, x, y, yaw)
    mujoco.mj_forward(world.model, world.data)


def test_a_pedestrian_in_front_is_seen_whole_and_in_the_camera_frame():
    world = _world(n=1)
    _robot(world, -4.0, 0.0, 0.0)
    joints = _place(world, [(-1.0, 0.3)])
    camera = _camera(world, CameraConfig())
    frame = camera.observe(world.data, joints, None)
    assert frame.index.tolist() == [0]
    assert frame.visible.all()
    expected = to_camera_frame(joints[0], frame.position, frame.yaw)
    np.testing.assert_allclose(frame.joints[0], expected, atol=1e-9)
    assert frame.yaw == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(frame.base_pose, [-4.0, 0.0, 0.0], atol=1e-9)
    # The root is 0.3 m to the robot's left: the camera's -x; back in the robot frame it is (3, 0.3).
    assert frame.joints[0, 0, 0] < 0
    np.testing.assert_allclose(frame.to_robot_xy(frame.joints[0, 0]), [3.0, 0.3], atol=1e-6)


@pytest.mark.parametrize("where", ["behind", "beyond_range", "outside_fov"])
def test_pedestrians_outside_the_view_are_not_detected(where):
    world = _world(n=1)
    _robot(world, -4.0, 0.0, 0.0)
    position = {"behind": (-5.5, 0.0), "beyond_range": (4.5, 0.0), "outside_fov": (-2.0, 2.5)}[where]
    joints = _place(world, [position])
    frame = _camera(world).observe(world.data, joints, None)
    assert len(frame.index) == 0 and frame.joints.shape == (0, 16, 3)


def test_a_wall_between_camera_and_pedestrian_hides_every_joint():
    world = _world("doorway", n=1)
    camera = _camera(world)
    # Through the 1.4 m door at x = 0 the person is seen; the same geometry beside it, behind the
    # wall, hides every joint that is inside the field of view.
    for y, seen in ((0.0, True), (-2.0, False)):
        _robot(world, -1.2, y, 0.0)
        joints = _place(world, [(1.5, y)])
        cam, in_view = camera.visibility(world.data, joints)
        frame = camera.observe(world.data, joints, None)
        if seen:
            assert frame.index.tolist() == [0] and frame.visible.sum() >= 12
        else:
            assert len(frame.index) == 0
            # Not because of the field of view: without occlusion as many joints would be in view.
            assert np.all(np.abs(cam[0, :, 0] / cam[0, :, 2]) < math.tan(math.radians(34.7)))
            assert not in_view.any()


def test_a_second_pedestrian_in_front_hides_part_of_the_first():
    world = _world(n=2)
    _robot(world, -4.0, 0.0, 0.0)
    joints = _place(world, [(0.0, 0.0), (-2.0, 0.12)], headings=[math.pi / 2, math.pi / 2])
    camera = _camera(world)
    frame = camera.observe(world.data, joints, None)
    _, alone = camera.visibility(world.data, joints[:1])
    assert alone.all()  # without the second person the first is seen whole
    visible = dict(zip(frame.index.tolist(), frame.visible, strict=True))
    assert visible[1].sum() >= 14  # the near person: only the feet fall below the field of view
    assert 0 in visible and 8 <= visible[0].sum() < 16
    assert np.isnan(frame.joints[list(frame.index).index(0)][~visible[0]]).all()


def _mj_ray_visible(world, camera, joints):
    """Which joints inside the view no geom hides, by MuJoCo's own ray cast (own body excluded)."""
    m, d = world.model, world.data
    # The limb geoms are compiled with an identity local pose, so MuJoCo flags them as sharing the
    # body's frame and would skip the local poses that PedestrianBodies writes; let it use them.
    m.geom_sameframe[world.pedestrian_bodies.geoms.ravel()] = 0
    world.pedestrian_bodies.pose(d, joints)
    mujoco.mj_forward(m, d)
    origin = d.cam_xpos[camera.camera].copy()
    groups = np.array([1, 0, 1, 0, 0, 0], np.uint8)  # arena and pedestrians
    geom = np.zeros(1, np.int32)
    out = np.zeros(joints.shape[:2], bool)
    for p in range(len(joints)):
        body = int(world.pedestrian_bodies.body_ids[p])
        for j in range(16):
            x = mujoco.mj_ray(m, d, origin, joints[p, j] - origin, groups, 1, body, geom)
            out[p, j] = not (0 <= x < 1)
    return out


@pytest.mark.parametrize("seed", [1, 2])
def test_occlusion_agrees_with_mujoco_rays_in_a_crowd(seed):
    world = _world(n=10)
    rng = np.random.default_rng(seed)
    _robot(world, -4.5, rng.uniform(-1, 1), rng.uniform(-0.3, 0.3))
    positions = np.stack([rng.uniform(-3.5, 3.0, 10), rng.uniform(-2.5, 2.5, 10)], axis=1)
    joints = _place(world, positions, rng.uniform(-np.pi, np.pi, 10))
    wide = CameraConfig(min_range=0.0, max_range=30.0, hfov_deg=179.0, vfov_deg=179.0)
    camera = _camera(world, wide)
    _, visible = camera.visibility(world.data, joints)
    reference = _mj_ray_visible(world, camera, joints)
    assert 10 < (~reference).sum() < reference.size - 10  # the scene has both seen and hidden joints
    np.testing.assert_array_equal(visible, reference)


def test_noise_grows_with_depth_as_configured():
    world = _world(n=1)
    _robot(world, -5.0, 0.0, 0.0)
    config = CameraConfig(joint_dropout=0.0)
    camera = SkeletonCamera(world.model, bodies=world.pedestrian_bodies, config=config)
    rng = np.random.default_rng(3)
    spread = {}
    for distance in (2.0, 6.0):
        joints = _place(world, [(-5.0 + distance, 0.0)])
        clean = camera.observe(world.data, joints, None).joints[0]
        errors = np.array([camera.observe(world.data, joints, rng).joints[0] - clean for _ in range(300)])
        depth = clean[:, 2]
        spread[distance] = errors.std(axis=0)  # (16, 3)
        np.testing.assert_allclose(spread[distance][:, 2], config.depth_std(depth), rtol=0.15)
        fx, fy = config.focal_px
        np.testing.assert_allclose(spread[distance][:, 0], depth * config.pixel_noise / fx, rtol=0.2)
    seen = np.isfinite(spread[2.0][:, 2])  # at 2 m the feet are below the field of view
    assert seen.sum() >= 12
    assert np.all(spread[6.0][seen, 2] > 4 * spread[2.0][seen, 2])
    assert np.all(spread[6.0][seen, 0] > 2 * spread[2.0][seen, 0])


def test_frames_are_seeded_and_random_misses_are_nan():
    world = _world(n=2)
    _robot(world, -4.0, 0.0, 0.0)
    joints = _place(world, [(-1.0, 0.5), (0.0, -0.8)])
    camera = _camera(world, CameraConfig(joint_dropout=0.2))
    a = camera.observe(world.data, joints, np.random.default_rng(7))
    b = camera.observe(world.data, joints, np.random.default_rng(7))
    np.testing.assert_array_equal(a.index, b.index)
    np.testing.assert_array_equal(a.joints, b.joints)
    assert (~a.visible).any()
    assert np.array_equal(np.isnan(a.joints).any(axis=2), ~a.visible)


def test_rgb_frames_render_from_the_robot_camera():
    world = _world(n=1)
    _robot(world, -4.0, 0.0, 0.0)
    joints = _place(world, [(-2.0, 0.0)])
    camera = _camera(world, CameraConfig(width=160, height=120, render_rgb=True))
    try:
        frame = camera.observe(world.data, joints, None)
    finally:
        camera.close()
    assert frame.rgb.shape == (120, 160, 3) and frame.rgb.dtype == np.uint8
    assert frame.rgb.std() > 1.0
    assert _camera(world).observe(world.data, joints, None).rgb is None


@pytest.mark.parametrize("kwargs, name", [
    ({"hfov_deg": 0.0}, "hfov_deg"), ({"min_range": 9.0}, "min_range"),
    ({"joint_dropout": 1.5}, "joint_dropout"),
    ({"min_joints": 17}, "min_joints"), ({"pixel_noise": -1.0}, "pixel_noise"), ({"width": 0}, "width"),
])
def test_config_rejects_bad_figures(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CameraConfig(**kwargs)


def test_observe_rejects_bad_joints():
    world = _world(n=1)
    camera = _camera(world)
    with pytest.raises(ValueError, match="shape"):
        camera.observe(world.data, np.zeros((1, 15, 3)), None)
    bad = world.pedestrians.joints.copy()
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        camera.observe(world.data, bad, None)
    with pytest.raises(ValueError, match="bodies for"):
        camera.observe(world.data, np.zeros((5, 16, 3)), None)
    with pytest.raises(ValueError, match="no camera"):
        SkeletonCamera(world.model, "nope")


def test_the_benchmark_scene_has_ten_pedestrians_in_view_and_run_reports_every_figure():
    from proxemo_sim.perception import benchmarks

    world, joints = benchmarks._crowd_in_view()
    frame = _camera(world).observe(world.data, joints, None)
    assert len(frame.index) == 10 and frame.visible.sum() < 160  # all detected, some joints hidden
    figures = benchmarks.run(quick=True)
    assert set(figures) == {"camera_us", "camera_visibility_us", "tracker_us", "perception_update_us"}
    assert all(np.isfinite(v) and v > 0 for v in figures.values())


def test_detection_centres_are_the_mean_of_the_visible_root_and_hips():
    from proxemo_sim.sensors.camera import _HIPS, detection_centres

    rng = np.random.default_rng(3)
    joints = rng.normal(size=(200, 16, 3))
    joints[rng.random((200, 16)) < 0.4] = np.nan
    joints[:60, list(_HIPS)] = np.nan  # none of them: the mean of what is seen
    centres = detection_centres(joints)
    with np.errstate(invalid="ignore"):
        hips = joints[:, list(_HIPS)]
        ok = np.isfinite(hips[..., 0])
        expected = np.where(ok[..., None], hips, 0.0).sum(axis=1) / np.maximum(ok.sum(axis=1), 1)[:, None]
        lost = ~ok.any(axis=1)
        expected[lost] = np.nanmean(joints[lost], axis=1)
    assert lost[:60].all()
    np.testing.assert_array_equal(centres, expected)


def test_the_cached_pose_follows_the_robot():
    """Frames share a pose while the camera has not moved; a moved robot gives a new one."""
    world = _world(n=1)
    _robot(world, -4.0, 0.0, 0.0)
    joints = _place(world, [(-1.0, 0.3)])
    camera = _camera(world, CameraConfig())
    a, b = camera.observe(world.data, joints, None), camera.observe(world.data, joints, None)
    assert a.position is b.position and not a.position.flags.writeable
    _robot(world, -3.0, 0.5, 0.2)
    c = camera.observe(world.data, joints, None)
    np.testing.assert_allclose(c.base_pose, [-3.0, 0.5, 0.2], atol=1e-9)
    assert not np.array_equal(c.joints, a.joints)


def test_detection_centres_of_negative_zeros_are_numpys_positive_zero():
    from proxemo_sim.sensors.camera import _HIPS, detection_centres

    joints = np.full((2, 16, 3), np.nan)
    joints[0, list(_HIPS)] = -0.0
    joints[1, 5] = -0.0  # no hip: the mean of what is seen
    centres = detection_centres(joints)
    with np.errstate(invalid="ignore"):
        expected = np.stack([joints[0, list(_HIPS)].sum(axis=0) / 3, np.nanmean(joints[1], axis=0)])
    assert np.array_equal(np.signbit(centres), np.signbit(expected)) and not np.signbit(centres).any()
