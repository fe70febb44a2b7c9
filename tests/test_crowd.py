"""Tests of the social force crowd: hard guarantees, goals, robot awareness, the force law, inputs."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proxemo_sim.sim.crowd import SocialForceConfig, SocialForceCrowd

DT = 0.1
ROOM = np.array([[[0, 0], [10, 0]], [[10, 0], [10, 8]], [[10, 8], [0, 8]], [[0, 8], [0, 0]]], dtype=np.float64)


# ---------------------------------------------------------------- independent geometry for the checks


def point_segment_distance(p: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """(N, M) distances of points p (N, 2) to segments (M, 2, 2)."""
    a, b = segs[:, 0], segs[:, 1]
    d = b - a
    rel = p[:, None, :] - a[None]
    t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * d, axis=-1)


def motions_cross(p0: np.ndarray, p1: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """(N, M) whether the motion p0 -> p1 meets a segment (closed test: touching counts)."""

    def orient(o, u, w):
        return (u[..., 0] - o[..., 0]) * (w[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (w[..., 0] - o[..., 0])

    a, b = segs[None, :, 0], segs[None, :, 1]
    s0, s1 = p0[:, None], p1[:, None]
    o1, o2 = orient(s0, s1, a), orient(s0, s1, b)
    o3, o4 = orient(a, b, s0), orient(a, b, s1)
    return (o1 * o2 <= 0) & (o3 * o4 <= 0) & ~((o1 == 0) & (o2 == 0))


def min_pair_distance(p: np.ndarray) -> float:
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    d[np.arange(len(p)), np.arange(len(p))] = np.inf
    return float(d.min())


class SafetyLog:
    """Runs a crowd and checks every step against the hard guarantees and the speed cap."""

    def __init__(self, crowd: SocialForceCrowd, desired: np.ndarray):
        self.crowd = crowd
        self.vmax = crowd.config.max_speed_factor * desired
        self.min_pair = np.inf
        self.min_wall_clearance = np.inf
        self.min_circle_clearance = np.inf

    def run(self, steps: int, robot=lambda k: (np.zeros(2), np.zeros(2)), robot_radius: float = 0.3):
        crowd, cfg = self.crowd, self.crowd.config
        for k in range(steps):
            p0 = crowd.positions.copy()
            rp, rv = robot(k)
            p1, v1 = crowd.step(DT, rp, rv, robot_radius)
            assert np.isfinite(p1).all() and np.isfinite(v1).all(), f"NaN at step {k}"
            if len(p1) > 1:
                self.min_pair = min(self.min_pair, min_pair_distance(p1))
                assert self.min_pair >= cfg.min_center_distance, f"centres too close at step {k}"
            if len(crowd.segments):
                clear = point_segment_distance(p1, crowd.segments).min()
                self.min_wall_clearance = min(self.min_wall_clearance, clear)
                assert clear >= cfg.radius, f"centre within the body radius of a wall at step {k}"
                assert not motions_cross(p0, p1, crowd.segments).any(), f"crossed a wall at step {k}"
            if len(crowd.circles):
                c = crowd.circles
                clear = (np.linalg.norm(p1[:, None] - c[None, :, :2], axis=-1) - c[None, :, 2]).min()
                self.min_circle_clearance = min(self.min_circle_clearance, clear)
                assert clear >= cfg.radius, f"centre within the body radius of a cylinder at step {k}"
            speed = np.linalg.norm(v1, axis=1)
            assert (speed <= self.vmax * (1 + 1e-12)).all(), f"speed above 1.3 v0 at step {k}"
        return self


def crossing_room(seed: int, config: SocialForceConfig | None = None) -> tuple[SocialForceCrowd, np.ndarray]:
    """10 pedestrians crossing a 10 x 8 m room with a box and a cylinder, walking back and forth."""
    rng = np.random.default_rng(seed)
    box = SocialForceCrowd.box_segments([5.0, 5.6], [1.2, 0.8], 0.4)
    segments = np.concatenate([ROOM, box])
    circles = np.array([[5.0, 2.4, 0.4]])
    crowd = SocialForceCrowd(config or SocialForceConfig(), segments, circles)
    ys = np.linspace(1.0, 7.0, 5)
    left = np.stack([np.full(5, 1.0), ys], 1) + rng.uniform(-0.2, 0.2, (5, 2))
    right = np.stack([np.full(5, 9.0), ys], 1) + rng.uniform(-0.2, 0.2, (5, 2))
    pos = np.concatenate([left, right])
    waypoints = []
    for p in pos:
        far_x = 9.0 if p[0] < 5 else 1.0
        # Via the corridor between the box and the cylinder, then across.
        waypoints.append(np.array([[5.0, 4.0], [far_x, p[1]]]))
    desired = np.clip(rng.normal(1.34, 0.26, 10), 0.6, 2.0)
    aware = rng.random(10) < 0.7
    crowd.reset(pos, np.zeros((10, 2)), desired, waypoints, aware, loop=True)
    return crowd, desired


def moving_robot(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A robot driving a circle of radius 2 m about the room centre at 0.5 m/s."""
    w = 0.25
    ang = w * k * DT
    pos = np.array([5.0 + 2.0 * math.cos(ang), 4.0 + 2.0 * math.sin(ang)])
    vel = 0.5 * np.array([-math.sin(ang), math.cos(ang)])
    return pos, vel


# ---------------------------------------------------------------- the tests


def test_crossing_room_60_s_keeps_every_hard_guarantee():
    crowd, desired = crossing_room(seed=1)
    log = SafetyLog(crowd, desired).run(int(60 / DT), robot=moving_robot)
    # The crowd actually got into contact situations (the guarantees were tested, not idle).
    assert log.min_pair < 0.6
    assert log.min_wall_clearance < 0.6
    assert crowd.waypoint_index.max() >= 1


def test_hard_guarantees_hold_without_any_soft_repulsion():
    """With pedestrian and wall forces switched off, only the projection keeps people apart."""
    cfg = SocialForceConfig(ped_strength=0.0, wall_strength=0.0, robot_strength=0.0)
    crowd, desired = crossing_room(seed=2, config=cfg)
    # Everyone heads into an obstacle: the box, the cylinder, or out through a room wall.
    targets = [[5.0, 5.6], [5.0, 2.4], [11.0, 4.0], [5.0, 9.0]]
    for i in range(10):
        crowd.set_waypoints(i, np.array([targets[i % 4]]))
    log = SafetyLog(crowd, desired).run(300)
    assert log.min_pair < 0.31  # they pressed against each other
    assert log.min_wall_clearance < 0.2501 and log.min_circle_clearance < 0.2501


def test_fast_walkers_cannot_pass_a_thin_wall_or_cut_round_its_end():
    cfg = SocialForceConfig(wall_strength=0.0, ped_strength=0.0)
    wall = np.array([[[5.0, 1.0], [5.0, 7.0]]])
    crowd = SocialForceCrowd(cfg, np.concatenate([ROOM, wall]), np.zeros((0, 3)))
    ys = np.array([1.5, 3.0, 4.0, 5.0, 6.5, 6.9, 1.1])
    pos = np.stack([np.array([4.5, 4.5, 4.5, 4.5, 4.5, 4.0, 4.0]), ys], 1)
    # Goals just behind the wall, and diagonally past its ends.
    goals = np.stack([np.full(7, 5.4), ys], 1)
    goals[5] = [5.6, 7.4]
    goals[6] = [5.6, 0.6]
    desired = np.full(7, 2.0)
    crowd.reset(pos, np.zeros((7, 2)), desired, [g[None] for g in goals], np.zeros(7, bool), loop=False)
    SafetyLog(crowd, desired).run(100)
    # Those in front of the wall stay on their side; the ones that went round the ends made it.
    assert (crowd.positions[:5, 0] < 5.0).all()
    assert (crowd.positions[5:, 0] > 5.0).all()


def test_pedestrians_reach_their_goals_in_an_open_room():
    rng = np.random.default_rng(3)
    big_room = ROOM * np.array([1.4, 1.75])  # 14 x 14 m
    crowd = SocialForceCrowd(SocialForceConfig(), big_room, np.zeros((0, 3)))
    ang = np.linspace(0, 2 * math.pi, 10, endpoint=False) + rng.uniform(-0.1, 0.1, 10)
    centre = np.array([7.0, 7.0])
    pos = centre + 5.0 * np.stack([np.cos(ang), np.sin(ang)], 1)
    goals = centre - 5.0 * np.stack([np.cos(ang + 0.3), np.sin(ang + 0.3)], 1)
    desired = np.clip(rng.normal(1.34, 0.26, 10), 0.8, 1.8)
    crowd.reset(pos, np.zeros((10, 2)), desired, [g[None] for g in goals], np.ones(10, bool), loop=False)
    log = SafetyLog(crowd, desired)
    for _ in range(40):
        log.run(10, robot=lambda k: (np.array([-50.0, -50.0]), np.zeros(2)))
        if crowd.reached.all():
            break
    assert crowd.reached.all()
    log.run(50)  # they stop at their goals
    assert (np.linalg.norm(crowd.positions - goals, axis=1) < 0.8).all()
    assert (np.linalg.norm(crowd.velocities, axis=1) < 0.2).all()


def test_waypoints_are_walked_in_order_and_back_when_looping():
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    wps = np.array([[3.0, 4.0], [6.0, 4.0], [8.0, 6.0]])
    crowd.reset(np.array([[1.0, 4.0]]), np.zeros((1, 2)), np.array([1.3]), [wps], np.zeros(1, bool), loop=True)
    seen = [int(crowd.waypoint_index[0])]
    for _ in range(250):
        crowd.step(DT, np.array([-5.0, -5.0]), np.zeros(2), 0.3)
        idx = int(crowd.waypoint_index[0])
        if idx != seen[-1]:
            seen.append(idx)
    assert seen[:5] == [0, 1, 2, 1, 0]
    assert crowd.reached[0]


def test_set_waypoints_redirects_and_clears_reached():
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    crowd.reset(
        np.array([[2.0, 2.0]]),
        np.zeros((1, 2)),
        np.array([1.2]),
        [np.array([[3.0, 2.0]])],
        np.zeros(1, bool),
        loop=False,
    )
    for _ in range(40):
        crowd.step(DT, np.array([-5.0, -5.0]), np.zeros(2), 0.3)
    assert crowd.reached[0]
    crowd.set_waypoints(0, np.array([[3.0, 6.0]]))
    assert not crowd.reached[0]
    for _ in range(60):
        crowd.step(DT, np.array([-5.0, -5.0]), np.zeros(2), 0.3)
    assert crowd.reached[0]
    assert np.linalg.norm(crowd.positions[0] - [3.0, 6.0]) < 0.6


def robot_pass_distances(aware: bool, config: SocialForceConfig | None = None) -> np.ndarray:
    """Per-pedestrian closest approach to a robot standing in their way across an open room."""
    room = ROOM * np.array([1.6, 1.0]) + np.array([0.0, -4.0])  # x 0..16, y -4..4
    crowd = SocialForceCrowd(config or SocialForceConfig(), room, np.zeros((0, 3)))
    ys = np.linspace(-1.5, 1.5, 10)
    xs = np.where(np.arange(10) % 2 == 0, 1.0, 2.2)
    pos = np.stack([xs, ys], 1)
    goals = np.stack([np.full(10, 15.0), ys], 1)
    crowd.reset(pos, np.zeros((10, 2)), np.full(10, 1.2), [g[None] for g in goals], np.full(10, aware), loop=False)
    robot = np.array([8.0, 0.05])
    closest = np.full(10, np.inf)
    for _ in range(150):
        p, _ = crowd.step(DT, robot, np.zeros(2), 0.3)
        closest = np.minimum(closest, np.linalg.norm(p - robot, axis=1))
    return closest


def test_aware_pedestrians_keep_more_distance_to_the_robot():
    aware, unaware = robot_pass_distances(True), robot_pass_distances(False)
    assert unaware.min() < 0.3  # the unaware walk right through the robot's disc (radius 0.3 m)
    assert aware.min() > unaware.min() + 0.2
    near = np.argsort(unaware)[:4]  # those whose path led closest to the robot
    assert (aware[near] > unaware[near] + 0.1).all()
    assert aware.mean() > unaware.mean()


def test_the_robot_as_an_obstacle_is_avoided_at_short_range_by_everyone():
    """With the obstacle potential around the robot (v4), nobody walks through its disc, and those whose way
    passes far from it walk as if it were not there (the potential's range is short)."""
    base = SocialForceConfig()
    solid = SocialForceConfig(robot_obstacle_strength=base.wall_strength, robot_obstacle_range=base.wall_range)
    through, short = robot_pass_distances(False), robot_pass_distances(False, solid)
    assert through.min() < 0.3 < 0.45 < short.min()  # robot radius 0.3 m + most of a body radius
    assert np.abs(short - through)[through > 1.5].max() < 0.15  # (nudged only by neighbours who turned)
    assert robot_pass_distances(True, solid).min() > 0.45
    with pytest.raises(ValueError, match="robot_obstacle_range"):
        SocialForceConfig(robot_obstacle_range=0.0)


def follow_distance(config: SocialForceConfig) -> float:
    """Closest approach (m) of an aware walker (1.4 m/s) to a robot driving ahead of it at 0.8 m/s, same way."""
    room = ROOM * np.array([3.0, 1.0]) + np.array([0.0, -4.0])  # x 0..30
    crowd = SocialForceCrowd(config, room, np.zeros((0, 3)))
    crowd.reset(np.array([[1.0, 0.0]]), np.zeros((1, 2)), np.array([1.4]), [np.array([[28.0, 0.0]])],
                np.ones(1, bool), loop=False)
    closest = np.inf
    for k in range(150):
        robot = np.array([3.0 + 0.08 * k, 0.0])
        p, _ = crowd.step(DT, robot, np.array([0.8, 0.0]), 0.33)
        closest = min(closest, float(np.linalg.norm(p[0] - robot)))
    return closest


def test_a_faster_walker_behind_the_robot_no_longer_walks_into_it():
    """The aware's elliptical potential is weak for a partner moving away: without the obstacle potential a
    faster walker runs into the robot from behind (most person-caused collisions of v3)."""
    base = SocialForceConfig()
    solid = replace(base, robot_obstacle_strength=base.wall_strength, robot_obstacle_range=base.wall_range)
    assert follow_distance(base) < 0.33 < 0.5 < follow_distance(solid)


def door_walk(wall_force: str, speed: float) -> float:
    """How far (x, m) a pedestrian at ``speed`` gets in 20 s walking through a 1.4 m door in a 0.2 m thick
    wall (two boxes at x = 0) toward x = 4."""
    boxes = [SocialForceCrowd.box_segments(np.array([0.0, y]), np.array([0.2, 3.3]), 0.0) for y in (2.35, -2.35)]
    segments = np.concatenate([ROOM * np.array([1.0, 1.0]) + np.array([-5.0, -4.0]), *boxes])
    walls = np.r_[np.arange(4), 4, 4, 4, 4, 5, 5, 5, 5]  # the room's four sides, then the two boxes
    crowd = SocialForceCrowd(SocialForceConfig(wall_force=wall_force), segments, np.zeros((0, 3)), walls=walls)
    crowd.reset(np.array([[-3.0, 0.0]]), np.zeros((1, 2)), np.array([speed]), [np.array([[4.0, 0.0]])],
                np.ones(1, bool), loop=False)
    for _ in range(200):
        crowd.step(DT, np.array([-4.0, -3.5]), np.zeros(2), 0.3)
    return float(crowd.positions[0, 0])


def test_a_wall_pushes_from_its_nearest_point_so_slow_walkers_pass_a_door():
    """Each face of a box pushing on its own made a door's jambs push two to four times (corners count
    for two faces): a 0.9 m/s walker stopped in front of a 1.4 m door. From the nearest point only, they pass."""
    assert door_walk("faces", 0.9) < 0.0 < 3.0 < door_walk("nearest", 0.9)
    assert door_walk("nearest", 1.4) > 3.0
    with pytest.raises(ValueError, match="wall_force"):
        SocialForceConfig(wall_force="corners")
    for mode in ("nearest", "faces"):  # the wall ids are checked whichever force they serve
        with pytest.raises(ValueError, match="consecutive"):
            SocialForceCrowd(SocialForceConfig(wall_force=mode), ROOM, np.zeros((0, 3)), walls=np.array([0, 1, 0, 1]))
        SocialForceCrowd(SocialForceConfig(wall_force=mode), np.zeros((0, 2, 2)), np.zeros((0, 3)),
                         walls=np.zeros(0, np.int64))  # no walls at all


def test_same_inputs_give_identical_outputs():
    runs = []
    for _ in range(2):
        crowd, _ = crossing_room(seed=5)
        traj = []
        for k in range(200):
            p, v = crowd.step(DT, *moving_robot(k), 0.3)
            traj.append(np.concatenate([p, v], 1).copy())
        runs.append(np.stack(traj))
    assert np.array_equal(runs[0], runs[1])


# ---------------------------------------------------------------- the force law


def hm_potential(r: np.ndarray, v_other: np.ndarray, cfg: SocialForceConfig) -> float:
    """Helbing-Molnar elliptical potential V0 exp(-b / sigma) written out directly."""
    s = v_other * cfg.lookahead
    two_b = math.sqrt((np.linalg.norm(r) + np.linalg.norm(r - s)) ** 2 - np.dot(s, s))
    return cfg.ped_strength * math.exp(-0.5 * two_b / cfg.ped_range)


def one_step_force(
    cfg: SocialForceConfig, pos: np.ndarray, vel: np.ndarray, goals: np.ndarray, segments=None, circles=None
) -> np.ndarray:
    """Acceleration of pedestrian 0 (at rest, no drive) from one tiny step."""
    crowd = SocialForceCrowd(
        cfg, ROOM * 3 - 10 if segments is None else segments, np.zeros((0, 3)) if circles is None else circles
    )
    n = len(pos)
    speeds = np.full(n, 1e-9)
    crowd.reset(pos, vel, speeds, [g[None] for g in goals], np.zeros(n, bool), loop=False)
    h = 1e-4
    crowd.step(h, np.array([-100.0, -100.0]), np.zeros(2), 0.3)
    return crowd.velocities[0] / h


def test_pedestrian_force_is_the_gradient_of_the_elliptical_potential():
    cfg = SocialForceConfig(max_speed_factor=1e9)
    pos = np.array([[0.0, 0.0], [0.9, 0.4]])
    vel = np.array([[0.0, 0.0], [-0.8, 0.3]])
    goals = np.array([[3.0, 0.0], [-3.0, 0.4]])  # pedestrian 1 is in front of 0: full weight
    got = one_step_force(cfg, pos, vel, goals)
    r = pos[0] - pos[1]
    eps = 1e-6
    grad = np.array(
        [
            (hm_potential(r + d, vel[1], cfg) - hm_potential(r - d, vel[1], cfg)) / (2 * eps)
            for d in (np.array([eps, 0.0]), np.array([0.0, eps]))
        ]
    )
    np.testing.assert_allclose(got, -grad, rtol=1e-3, atol=1e-6)
    # Behind pedestrian 0 (its goal the other way), the same force counts half.
    behind = one_step_force(cfg, pos, vel, np.array([[-3.0, 0.0], [-3.0, 0.4]]))
    np.testing.assert_allclose(behind, 0.5 * got, rtol=1e-3, atol=1e-6)


def test_wall_and_cylinder_forces_follow_the_exponential_law():
    cfg = SocialForceConfig(max_speed_factor=1e9)
    wall = np.array([[[-5.0, 0.0], [5.0, 0.0]]])
    got = one_step_force(cfg, np.array([[0.3, 0.7]]), np.zeros((1, 2)), np.array([[0.3, 3.0]]), segments=wall)
    expect = cfg.wall_strength / cfg.wall_range * math.exp(-0.7 / cfg.wall_range)
    np.testing.assert_allclose(got, [0.0, expect], rtol=1e-6, atol=1e-9)
    # Beyond the segment's end the nearest point is the end point.
    got_end = one_step_force(cfg, np.array([[5.6, 0.8]]), np.zeros((1, 2)), np.array([[9.0, 0.8]]), segments=wall)
    d = math.hypot(0.6, 0.8)
    np.testing.assert_allclose(
        got_end,
        cfg.wall_strength / cfg.wall_range * math.exp(-d / cfg.wall_range) * np.array([0.6, 0.8]) / d,
        rtol=1e-6,
        atol=1e-9,
    )
    circ = np.array([[0.0, 0.0, 0.5]])
    got_c = one_step_force(
        cfg,
        np.array([[0.0, 1.1]]),
        np.zeros((1, 2)),
        np.array([[0.0, 3.0]]),
        segments=np.zeros((0, 2, 2)),
        circles=circ,
    )
    np.testing.assert_allclose(
        got_c, [0.0, cfg.wall_strength / cfg.wall_range * math.exp(-0.6 / cfg.wall_range)], rtol=1e-6, atol=1e-9
    )


# ---------------------------------------------------------------- property test of the guarantees


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), soft=st.booleans())
def test_random_crowds_keep_the_guarantees(seed: int, soft: bool):
    rng = np.random.default_rng(seed)
    cfg = SocialForceConfig() if soft else SocialForceConfig(ped_strength=0.0, wall_strength=0.0)
    box = SocialForceCrowd.box_segments(rng.uniform(3, 7, 2), rng.uniform(0.3, 1.5, 2), rng.uniform(0, math.pi))
    segments = np.concatenate([ROOM, box])
    circles = np.array([[*rng.uniform(2, 8, 1), rng.uniform(2, 6), rng.uniform(0.1, 0.5)]])
    crowd = SocialForceCrowd(cfg, segments, circles)
    n = 8
    pos = []
    for _ in range(10_000):  # rejection-sample valid starting positions
        if len(pos) == n:
            break
        p = rng.uniform([0.4, 0.4], [9.6, 7.6])
        ok = point_segment_distance(p[None], segments).min() > 0.3
        ok &= np.linalg.norm(p - circles[0, :2]) > circles[0, 2] + 0.3
        ok &= all(np.linalg.norm(p - q) > 0.4 for q in pos)
        if ok:
            pos.append(p)
    assert len(pos) == n
    pos = np.array(pos)
    goals = [rng.uniform([0.5, 0.5], [9.5, 7.5], (3, 2)) for _ in range(n)]
    desired = rng.uniform(0.5, 2.0, n)
    crowd.reset(pos, rng.normal(0, 0.5, (n, 2)), desired, goals, rng.random(n) < 0.5, loop=True)
    SafetyLog(crowd, desired).run(80, robot=moving_robot)


# ---------------------------------------------------------------- interface and inputs


def test_step_returns_read_only_views_of_the_state():
    crowd, _ = crossing_room(seed=0)
    p, v = crowd.step(DT, np.zeros(2), np.zeros(2), 0.3)
    assert p.shape == (10, 2) and v.shape == (10, 2) and p.dtype == np.float64
    assert np.shares_memory(p, crowd.positions) and np.shares_memory(v, crowd.velocities)
    before = p.copy()
    crowd.step(DT, np.zeros(2), np.zeros(2), 0.3)
    assert not np.array_equal(before, p)  # updated in place
    with pytest.raises(ValueError):
        p[0, 0] = 1.0
    assert crowd.reached.shape == (10,) and crowd.reached.dtype == bool
    np.testing.assert_allclose(np.linalg.norm(crowd.desired_directions, axis=1), 1.0)


def test_box_segments_outline():
    segs = SocialForceCrowd.box_segments([1.0, 2.0], [4.0, 2.0], 0.0)
    assert segs.shape == (4, 2, 2)
    np.testing.assert_allclose(segs[:, 1], np.roll(segs[:, 0], -1, axis=0))  # closed loop
    np.testing.assert_allclose(np.sort(segs[:, 0, 0]), [-1, -1, 3, 3])
    np.testing.assert_allclose(np.sort(segs[:, 0, 1]), [1, 1, 3, 3])
    rot = SocialForceCrowd.box_segments([0.0, 0.0], [4.0, 2.0], math.pi / 2)
    np.testing.assert_allclose(np.abs(rot[:, 0]).max(axis=0), [1.0, 2.0], atol=1e-12)
    with pytest.raises(ValueError, match="size_xy"):
        SocialForceCrowd.box_segments([0, 0], [0, 1], 0.0)


def test_zero_pedestrians_and_robot_only_room():
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    crowd.reset(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), [], np.zeros(0, bool))
    p, v = crowd.step(DT, np.zeros(2), np.zeros(2), 0.3)
    assert p.shape == (0, 2) and v.shape == (0, 2)


def test_initial_speeds_are_capped_and_standing_pedestrians_stay():
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    crowd.reset(
        np.array([[2.0, 2.0], [6.0, 6.0]]),
        np.array([[5.0, 0.0], [1.0, 0.0]]),
        np.array([1.0, 0.0]),
        [np.array([[8.0, 2.0]]), np.array([[6.0, 6.0]])],
        np.ones(2, bool),
    )
    np.testing.assert_allclose(np.linalg.norm(crowd.velocities, axis=1), [1.3, 0.0])
    crowd.step(DT, np.array([6.5, 6.0]), np.zeros(2), 0.3)
    np.testing.assert_array_equal(crowd.positions[1], [6.0, 6.0])


def valid_reset_args(n: int = 2) -> dict:
    return dict(
        positions=np.array([[2.0, 2.0], [4.0, 2.0]])[:n],
        velocities=np.zeros((n, 2)),
        desired_speeds=np.full(n, 1.2),
        waypoints=[np.array([[8.0, 2.0]])] * n,
        aware_of_robot=np.ones(n, bool),
    )


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(positions=np.array([[2.0, 2.0], [2.1, 2.0]])), "hard constraints"),
        (dict(positions=np.array([[0.1, 2.0], [4.0, 2.0]])), "hard constraints"),
        (dict(positions=np.array([[np.nan, 2.0], [4.0, 2.0]])), "positions must be finite"),
        (dict(positions=np.zeros((2, 3))), "positions must have shape"),
        (dict(velocities=np.zeros((3, 2))), "velocities must have shape"),
        (dict(desired_speeds=np.array([1.0, -1.0])), "desired_speeds must be >= 0"),
        (dict(waypoints=[np.array([[8.0, 2.0]])]), "waypoints must be a list of 2"),
        (dict(waypoints=[np.zeros((0, 2)), np.array([[8.0, 2.0]])]), "waypoints\\[0\\] is empty"),
        (dict(aware_of_robot=np.ones(2)), "aware_of_robot must be a bool array"),
        (dict(loop=np.ones(3, bool)), "loop must be a bool"),
    ],
)
def test_reset_rejects_bad_input(change, match):
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    with pytest.raises(ValueError, match=match):
        crowd.reset(**{**valid_reset_args(), **change})


def test_bad_config_geometry_and_step_arguments():
    with pytest.raises(ValueError, match="tau"):
        SocialForceConfig(tau=0.0)
    with pytest.raises(ValueError, match="substeps"):
        SocialForceConfig(substeps=0)
    with pytest.raises(ValueError, match="fov_deg"):
        SocialForceConfig(fov_deg=400.0)
    with pytest.raises(ValueError, match="finite"):
        SocialForceConfig(ped_range=float("nan"))
    with pytest.raises(ValueError, match="segments must have shape"):
        SocialForceCrowd(SocialForceConfig(), np.zeros((3, 2)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="non-zero length"):
        SocialForceCrowd(SocialForceConfig(), np.zeros((1, 2, 2)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="radius > 0"):
        SocialForceCrowd(SocialForceConfig(), ROOM, np.array([[1.0, 1.0, 0.0]]))
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    with pytest.raises(RuntimeError, match="reset"):
        crowd.step(DT, np.zeros(2), np.zeros(2), 0.3)
    crowd.reset(**valid_reset_args())
    with pytest.raises(ValueError, match="dt"):
        crowd.step(0.0, np.zeros(2), np.zeros(2), 0.3)
    with pytest.raises(ValueError, match="robot"):
        crowd.step(DT, np.zeros(3), np.zeros(2), 0.3)
    with pytest.raises(ValueError, match="robot state"):
        crowd.step(DT, np.array([np.nan, 0.0]), np.zeros(2), 0.3)
    with pytest.raises(ValueError, match="pedestrian index"):
        crowd.set_waypoints(5, np.array([[1.0, 1.0]]))


def test_long_steps_are_split_into_substeps():
    a, _ = crossing_room(seed=7)
    b, _ = crossing_room(seed=7)
    a.step(0.3, np.zeros(2), np.zeros(2), 0.3)
    for _ in range(3):
        b.step(0.1, np.zeros(2), np.zeros(2), 0.3)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)


def test_robot_on_top_of_pedestrians_gives_finite_forces():
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.zeros((0, 3)))
    pos = np.array([[3.0, 3.0], [5.0, 3.0]])
    crowd.reset(pos, np.zeros((2, 2)), np.full(2, 1.2), [np.array([[8.0, 3.0]])] * 2, np.array([True, False]))
    for robot in pos:
        crowd.step(DT, robot.copy(), np.array([0.4, 0.0]), 0.3)
        assert np.isfinite(crowd.positions).all() and np.isfinite(crowd.velocities).all()


# ---------------------------------------------------------------- the projection on its own


def projection_case(p0, p1, segments):
    """Run crowd_constraints.enforce on complex positions with an independent clearance check."""
    from proxemo_sim.sim import crowd_constraints as cc

    segments = np.asarray(segments, float)
    obs = cc.Obstacles.from_arrays(segments, np.zeros((0, 3)))
    p0 = np.array([complex(*p) for p in p0])
    p1 = np.array([complex(*p) for p in p1])
    vel = (p1 - p0) / DT

    def clearance():
        pts = np.stack([p1.real, p1.imag], 1)
        pairs_ok = len(pts) < 2 or min_pair_distance(pts) >= 0.3
        return pairs_ok, bool(point_segment_distance(pts, segments).min() >= 0.25)

    return cc, obs, p0, p1, vel, clearance


def test_projection_pushes_overlaps_apart_and_back_across_walls():
    wall = [[[5.0, 0.0], [5.0, 8.0]]]
    # A pair overlapping, one walker ending just across the wall, one jumping 1 m across it.
    start = [[1.0, 1.0], [1.5, 1.0], [4.7, 4.0], [4.7, 6.0]]
    end = [[1.2, 1.0], [1.3, 1.0], [5.1, 4.0], [5.9, 6.1]]
    cc, obs, p0, p1, vel, clearance = projection_case(start, end, wall)
    reverted = cc.enforce(p0, p1, vel, obs, 0.25, 0.3, 4, clearance)
    assert reverted == 0
    pts = np.stack([p1.real, p1.imag], 1)
    assert min_pair_distance(pts) >= 0.3
    assert (pts[2:, 0] <= 4.75 + 1e-12).all()  # back on the side they came from, at the clearance
    assert not motions_cross(np.stack([p0.real, p0.imag], 1), pts, np.asarray(wall, float)).any()
    assert vel[2].real <= 1e-12 and vel[3].real <= 1e-12  # no velocity into the wall left


def test_projection_falls_back_to_the_start_when_it_cannot_resolve():
    wall = [[[5.0, 0.0], [5.0, 8.0]]]
    start = [[1.0, 1.0], [1.5, 1.0], [4.7, 4.0]]
    end = [[1.3, 1.0], [1.35, 1.0], [5.1, 4.0]]
    cc, obs, p0, p1, vel, clearance = projection_case(start, end, wall)
    reverted = cc.enforce(p0, p1, vel, obs, 0.25, 0.3, 0, clearance)  # no projection rounds
    assert reverted == 3
    np.testing.assert_array_equal(p1, p0)
    np.testing.assert_array_equal(vel, 0.0)


def test_projection_actually_runs_in_the_crossing_room():
    crowd, desired = crossing_room(seed=4)
    SafetyLog(crowd, desired).run(200, robot=moving_robot)
    assert crowd.projection_count > 0


def test_draw_awareness_and_invalid_starts():
    from proxemo_sim.sim.crowd import draw_awareness

    aware = draw_awareness(np.random.default_rng(0), 10, 0.3)
    assert aware.dtype == bool and aware.shape == (10,) and (~aware).sum() == 3
    np.testing.assert_array_equal(aware, draw_awareness(np.random.default_rng(0), 10, 0.3))
    assert draw_awareness(np.random.default_rng(1), 4, 0.0).all()
    assert not draw_awareness(np.random.default_rng(1), 4, 1.0).any()
    with pytest.raises(ValueError, match="ignore_share"):
        draw_awareness(np.random.default_rng(0), 4, 1.5)
    crowd = SocialForceCrowd(SocialForceConfig(), ROOM, np.array([[5.0, 4.0, 0.5]]))
    starts = np.array([[2.0, 2.0], [2.2, 2.0], [0.1, 4.0], [5.6, 4.0], [8.0, 6.0]])
    np.testing.assert_array_equal(crowd.invalid_starts(starts), [True, True, True, True, False])


def test_benchmark_reports_the_step_time_keys():
    from proxemo_sim.sim import crowd_benchmarks

    result = crowd_benchmarks.run(quick=True)
    assert set(result) == {"crowd_step_us", "crowd_step_p90_us"}
    assert all(math.isfinite(v) and v > 0 for v in result.values())
    assert result["crowd_step_p90_us"] >= result["crowd_step_us"]


def test_violations_flag_crossings_including_along_a_wall_line():
    from proxemo_sim.sim import crowd_constraints as cc

    obs = cc.Obstacles.from_arrays(np.array([[[0.0, 0.0], [2.0, 0.0]]]), np.array([[5.0, 0.0, 0.5]]))
    p0 = np.array([1.0 + 1.0j, -1.0 + 0.0j, 3.0 + 0.3j, 1.0 + 3.0j])
    p1 = np.array([1.0 - 1.0j, 3.0 + 0.0j, 7.0 + 0.3j, 1.2 + 3.0j])  # across, along the line, through
    np.testing.assert_array_equal(cc.violations(p0, p1, obs, 0.25, 0.3), [True, True, True, False])
