"""People do not pass through each other (v6, ``solid_bodies``), and the crowd does not freeze for it."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import proxemo_sim  # noqa: F401
from proxemo_sim.envs.registration import latest_ids
from proxemo_sim.eval.body_overlap import TOUCH, measure
from proxemo_sim.sim.pedestrians import BODY_GAP, body_overlap_moves, deepest_overlap
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import World


@pytest.mark.parametrize("env_id", latest_ids("v6"))
def test_no_two_bodies_overlap_in_a_minute_of_any_scene_and_the_crowd_keeps_its_pace(env_id):
    solid = measure(env_id, seed=0, steps=600, num_pedestrians=10)
    assert solid["deepest_overlap_m"] <= TOUCH, solid
    # v5's crowd (the same seed) walks through each other; v6's walks within 10% of its speed
    passing = measure(env_id.replace("-v6", "-v5"), seed=0, steps=600, num_pedestrians=10)
    assert solid["pedestrians"] == passing["pedestrians"]
    assert abs(solid["mean_speed_mps"] / passing["mean_speed_mps"] - 1.0) <= 0.10, (solid, passing)
    if solid["pedestrians"] >= 10:
        assert passing["deepest_overlap_m"] > 0.05  # what v6 fixes: arms and shins through other people


def _side_by_side(gap: float):
    world = World(with_pedestrian_count(load_scenario("social_nav"), 2))
    world.reset(np.random.default_rng(1))
    heading = float(world.gait.heading[0])
    side = np.array([-np.sin(heading), np.cos(heading), 0.0])
    joints = world.pedestrians.joints.copy()
    joints[1] = joints[0] + gap * side  # person 1 a copy of person 0, ``gap`` to their left
    world.pedestrian_bodies.pose(world.data, joints)
    mujoco.mj_forward(world.model, world.data)
    return world, side


def test_overlapping_bodies_are_moved_apart_along_the_line_between_them_until_clear():
    world, side = _side_by_side(0.3)
    before = deepest_overlap(world.model, world.data, world.pedestrian_bodies)
    assert before > 0.02
    bundle = world.pedestrian_bodies.bundle(world.data, 2.0, True, solid_rounds=8)
    moves = np.zeros((2, 2))
    assert body_overlap_moves(bundle, moves) == 0.0  # the last round found them clear
    np.testing.assert_allclose(moves[0], -moves[1])  # half each
    # person 1 moves to the left, along the line between them
    assert np.dot(moves[1], side[:2]) > 0 and abs(moves[1, 0] * side[1] - moves[1, 1] * side[0]) < 1e-9
    world.data.mocap_pos[world.pedestrian_bodies.mocap[:2], :2] += moves
    mujoco.mj_forward(world.model, world.data)
    assert deepest_overlap(world.model, world.data, world.pedestrian_bodies) == 0.0
    # ... and no further than needed: the bodies end about BODY_GAP apart
    assert np.linalg.norm(moves[1] - moves[0]) < before / 0.25 + BODY_GAP


def test_bodies_clear_of_each_other_do_not_move():
    world, _ = _side_by_side(3.0)
    bundle = world.pedestrian_bodies.bundle(world.data, 2.0, True, solid_rounds=8)
    moves = np.ones((2, 2))
    assert body_overlap_moves(bundle, moves) == 0.0
    assert not moves.any()


def test_a_move_never_takes_anyone_through_a_wall_or_into_someone():
    from proxemo_sim.sim.placement import clearance_to_arena

    world = World(with_pedestrian_count(load_scenario("corridor"), 2))  # 16 x 3 m, walls at y = +-1.5
    world.reset(np.random.default_rng(0))
    crowd = world.crowd
    radius = crowd.config.radius
    start = crowd.positions.copy()
    for step in (0.3, 10.0):  # into the wall's clearance; far through the wall
        moves = np.zeros((2, 2))
        moves[0, 1] = step
        positions, _ = crowd.displace(moves)
        assert abs(positions[0, 1]) <= 1.5 - radius + 1e-9
        assert clearance_to_arena(positions[:1], world.segments, world.circles)[0] >= radius - 1e-9
        np.testing.assert_array_equal(positions[1], start[1])
    # onto the other person: the crowd's centre floor holds
    positions, _ = crowd.displace(np.array([positions[1] - positions[0], [0.0, 0.0]]))
    assert np.linalg.norm(positions[0] - positions[1]) >= crowd.config.min_center_distance - 1e-9
    with pytest.raises(ValueError, match="moves must have shape"):
        crowd.displace(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        crowd.displace(np.full((2, 2), np.nan))


def test_a_pushed_walker_carries_their_gait_along():
    """After a push, the next step continues from where the person now is: the planted foot stays planted
    where the push put it, and the push is not walked as distance (the phase advances as it would have)."""
    world = World(with_pedestrian_count(load_scenario("social_nav"), 2))
    world.reset(np.random.default_rng(3))
    world.step(np.zeros(2), 0.1)
    from proxemo_sim.gait.generator import shift_gait

    gait = world.gait
    bundle = gait.bundle()
    planted_before = gait.planted[:, :, 0].copy()
    phase_before = bundle.state[0, 0]
    shift_gait(bundle, 0, 0.05, -0.02)
    np.testing.assert_allclose(gait.planted[:2, :, 0], planted_before[:2] + np.array([[0.05], [-0.02]]))
    assert bundle.state[0, 0] == phase_before
    np.testing.assert_allclose(gait.pos[0], world.crowd.positions[0] + np.array([0.05, -0.02]))


def test_v6_is_the_only_version_with_solid_bodies_and_the_argument_is_checked():
    assert gym.make("proxemo_sim/SocialNav-v6").unwrapped.world.solid_bodies
    assert not gym.make("proxemo_sim/SocialNav-v5").unwrapped.world.solid_bodies
    assert not gym.make("proxemo_sim/SocialNav-v6", solid_bodies=False).unwrapped.world.solid_bodies
    with pytest.raises(ValueError, match="solid_bodies must be True or False"):
        gym.make("proxemo_sim/SocialNav-v6", solid_bodies="yes")

