"""The culling lidar: analytic ranges, never seeing the robot, equality with mj_multiRay."""

import math

import mujoco
import numpy as np
import pytest

from proxemo_sim.gait.skeleton import sample_body, standing_pose
from proxemo_sim.sensors.lidar import HitKind, Lidar, LidarConfig
from proxemo_sim.sim.arena import build_model
from proxemo_sim.sim.jackal import JackalHandles
from proxemo_sim.sim.pedestrians import PedestrianBodies
from proxemo_sim.sim.scenario import Arena, Region, RobotTask, Scenario, load_scenario, with_pedestrian_count


def _empty_room(size=(8.0, 6.0)):
    task = RobotTask(Region((0.0, 0.0), (0.0, 0.0)), Region((1.0, 0.0), (0.0, 0.0)), 0.0, 0.3)
    return Scenario("room", "", __file__, Arena(size, 0.2, 1.2), task)


def _place_robot(m, d, x, y, yaw):
    robot = JackalHandles(m)
    robot.set_pose2d(m, d, x, y, yaw)
    mujoco.mj_forward(m, d)
    return robot


def test_ranges_to_known_walls_are_analytic():
    m = build_model(_empty_room())
    d = mujoco.MjData(m)
    robot = _place_robot(m, d, 0.5, -0.5, 0.3)
    lidar = Lidar(m, robot.lidar_site, LidarConfig(noise_std=0.0))
    scan = lidar.scan(d)
    ox, oy = scan.origin[:2]
    yaw = 0.3
    hx, hy = 4.0, 3.0
    expected = np.empty(lidar.config.n_beams)
    for i, a in enumerate(lidar.angles):
        c, s = math.cos(yaw + a), math.sin(yaw + a)
        ts = [t for t in ((hx - ox) / c if c > 1e-12 else math.inf, (-hx - ox) / c if c < -1e-12 else math.inf,
                          (hy - oy) / s if s > 1e-12 else math.inf, (-hy - oy) / s if s < -1e-12 else math.inf)]
        expected[i] = min(ts)
    assert np.max(np.abs(scan.ranges - expected)) < 0.01
    assert np.all(scan.hit_kind == HitKind.WALL)


def test_the_robot_never_sees_itself():
    m = build_model(_empty_room((30.0, 30.0)))
    d = mujoco.MjData(m)
    robot = _place_robot(m, d, 0.0, 0.0, 0.0)
    lidar = Lidar(m, robot.lidar_site, LidarConfig(noise_std=0.0, fov_deg=360.0))
    assert not np.isin(lidar.geoms, robot.geoms).any()
    scan = lidar.scan(d)
    assert scan.ranges.min() > 10.0  # walls are 15 m away; the mast and wheels are not seen


def _crowded(n_peds=10, seed=0):
    scenario = with_pedestrian_count(load_scenario("social_nav"), n_peds)
    m = build_model(scenario)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    peds = PedestrianBodies(m)
    bodies = [sample_body(rng) for _ in range(n_peds)]
    peds.set_bodies(bodies)
    joints = []
    for b in bodies:
        j = standing_pose(b)
        # A walking-like stance: one foot forward, one back, the body turned.
        j[12, 0] += 0.25
        j[15, 0] -= 0.2
        yaw = rng.uniform(-np.pi, np.pi)
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        joints.append(j @ rot.T + [rng.uniform(-4, 4), rng.uniform(-4, 4), 0.0])
    peds.pose(d, np.array(joints))
    robot = _place_robot(m, d, -4.5, 0.3, 0.2)
    return m, d, robot


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scan_equals_mj_multiray_on_every_beam(seed):
    m, d, robot = _crowded(seed=seed)
    # A slightly tilted robot: the scan plane is not horizontal.
    d.qpos[robot.qpos_adr + 3:robot.qpos_adr + 7] = [0.999, 0.02, -0.03, 0.04]
    d.qpos[robot.qpos_adr + 3:robot.qpos_adr + 7] /= np.linalg.norm(d.qpos[robot.qpos_adr + 3:robot.qpos_adr + 7])
    mujoco.mj_forward(m, d)
    lidar = Lidar(m, robot.lidar_site, LidarConfig(noise_std=0.0))
    scan = lidar.scan(d)
    dist, geom = lidar.scan_multiray(d)
    reference = np.where(dist < 0, lidar.config.max_range, np.clip(dist, 0.1, lidar.config.max_range))
    assert np.max(np.abs(scan.ranges - reference)) < 0.01
    peds_hit = scan.hit_kind == HitKind.PEDESTRIAN
    assert peds_hit.sum() > 10  # the legs at laser height are seen
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in geom[peds_hit]]
    assert all(n.startswith(f"ped{i}_") for n, i in zip(names, scan.hit_id[peds_hit], strict=True))


def test_noise_is_seeded_and_has_the_configured_spread():
    m, d, robot = _crowded()
    lidar = Lidar(m, robot.lidar_site, LidarConfig(noise_std=0.01))
    a = lidar.scan(d, np.random.default_rng(5)).ranges
    b = lidar.scan(d, np.random.default_rng(5)).ranges
    clean = lidar.scan(d).ranges
    assert np.array_equal(a, b)
    assert np.std(a - clean) == pytest.approx(0.01, rel=0.15)


@pytest.mark.parametrize("kwargs, field", [({"n_beams": 0}, "n_beams"), ({"fov_deg": 400}, "fov_deg"),
                                           ({"min_range": 5, "max_range": 1}, "min_range"),
                                           ({"noise_std": -1}, "noise_std")])
def test_config_rejects_bad_figures(kwargs, field):
    with pytest.raises(ValueError, match=field):
        LidarConfig(**kwargs)


def test_out_of_range_reads_max_range():
    m = build_model(_empty_room((80.0, 80.0)))
    d = mujoco.MjData(m)
    robot = _place_robot(m, d, 0.0, 0.0, 0.0)
    scan = Lidar(m, robot.lidar_site, LidarConfig(noise_std=0.0, max_range=30.0)).scan(d)
    assert np.all(scan.ranges == 30.0) and np.all(scan.hit_kind == HitKind.NOTHING)


def test_a_config_with_other_beams_is_refused_rather_than_cast_out_of_bounds():
    import dataclasses

    m = build_model(_empty_room())
    d = mujoco.MjData(m)
    _place_robot(m, d, 0.0, 0.0, 0.0)
    lidar = Lidar(m)
    lidar.scan(d)
    lidar.config = dataclasses.replace(lidar.config, noise_std=0.01)  # same beams: fine
    assert lidar.scan(d, np.random.default_rng(0)).ranges.shape == (720,)
    lidar.config = dataclasses.replace(lidar.config, n_beams=360)
    with pytest.raises(ValueError, match="n_beams 360.*build a new Lidar"):
        lidar.scan(d)
