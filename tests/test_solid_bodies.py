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


def test_a_move_toward_a_wall_stops_at_the_crowd_clearance():
    world = World(with_pedestrian_count(load_scenario("corridor"), 2))
    world.reset(np.random.default_rng(0))
    crowd = world.crowd
    radius = crowd.config.radius
    from proxemo_sim.sim.placement import clearance_to_arena

    start = crowd.positions.copy()
    moves = np.zeros((2, 2))
    moves[0, 1] = 10.0  # 10 m sideways: through the corridor's wall
    positions, _ = crowd.displace(moves)
    assert clearance_to_arena(positions[:1], world.segments, world.circles)[0] >= radius - 1e-9
    np.testing.assert_array_equal(positions[1], start[1])
    with pytest.raises(ValueError, match="moves must have shape"):
        crowd.displace(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        crowd.displace(np.full((2, 2), np.nan))


def test_v6_is_the_only_version_with_solid_bodies_and_the_argument_is_checked():
    assert gym.make("proxemo_sim/SocialNav-v6").unwrapped.world.solid_bodies
    assert not gym.make("proxemo_sim/SocialNav-v5").unwrapped.world.solid_bodies
    assert not gym.make("proxemo_sim/SocialNav-v6", solid_bodies=False).unwrapped.world.solid_bodies
    with pytest.raises(ValueError, match="solid_bodies must be True or False"):
        gym.make("proxemo_sim/SocialNav-v6", solid_bodies="yes")
