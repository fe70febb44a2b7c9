"""The environment's ground truth per pedestrian agrees with the shared definitions it compiles."""

import math

import numpy as np
import pytest

from proxemo_sim.envs.social_features import true_social_state
from proxemo_sim.fusion.proxemics import COMFORT_CONSTANTS, FIXED_INNER_SPACE, VIEW_GROUP_WEIGHTS
from proxemo_sim.gait.skeleton import EMOTIONS
from proxemo_sim.gait.views import view_angle, view_group
from proxemo_sim.sim import jackal
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import PEDESTRIAN_RADIUS, World


@pytest.mark.parametrize("from_heading", [True, False])
def test_truth_matches_view_angle_view_group_and_the_footprint(from_heading):
    world = World(with_pedestrian_count(load_scenario("social_nav"), 10), view_from_heading=from_heading)
    rng = np.random.default_rng(4)
    world.reset(rng)
    for _ in range(30):
        world.step(np.array([0.5, 0.3]), 0.1)
        truth = true_social_state(world)
        pos, vel = world.pedestrian_positions(), world.pedestrian_velocities()
        cam = world.data.site_xpos[world.robot.camera_site][:2]
        x, y, yaw = world.robot.pose2d(world.data)
        for i in range(len(pos)):
            facing = np.array([math.cos(world.gait.heading[i]), math.sin(world.gait.heading[i])])
            walk = vel[i] if (np.hypot(*vel[i]) > 0.05 and not from_heading) else facing
            g = view_group(view_angle(walk, pos[i], cam))
            assert truth["view_groups"][i] == g
            c = max(VIEW_GROUP_WEIGHTS[g] * COMFORT_CONSTANTS[EMOTIONS[world.pedestrians.emotions[i]]],
                    FIXED_INNER_SPACE)
            assert math.isclose(truth["comfort"][i], c)
            local = np.array([[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]]) @ (pos[i] - (x, y))
            gap = np.hypot(*np.maximum(np.abs(local) - (jackal.FOOTPRINT_HALF_LENGTH, jackal.FOOTPRINT_HALF_WIDTH), 0))
            assert math.isclose(truth["clearance"][i], gap - PEDESTRIAN_RADIUS, abs_tol=1e-12)
            assert truth["intrusion"][i] == (gap < c)


def test_the_table_and_the_costmap_read_the_same_terms_computed_once_or_not():
    """pedestrian_table and proxemic_humans give the same with estimate_terms passed in as without; a classifier
    table changed in place is read again (the remembered terms follow the values)."""
    from types import SimpleNamespace

    from proxemo_sim.envs.social_features import estimate_comfort, estimate_terms, pedestrian_table, proxemic_humans

    rng = np.random.default_rng(0)
    estimates = []
    for k in range(5):
        probs = rng.random((4, 4)) if k != 2 else None
        estimates.append(SimpleNamespace(position=rng.normal(size=2) * 3, velocity=rng.normal(size=2),
                                         emotion_probs=probs, beams=np.arange(10 * k, 10 * k + k + 1),
                                         dh=rng.uniform(1, 3, k + 1), true_index=k))
    terms = estimate_terms(estimates)
    np.testing.assert_array_equal(pedestrian_table(estimates, 8, terms), pedestrian_table(estimates, 8))
    for use in (True, False):
        a, b = proxemic_humans(estimates, use, terms), proxemic_humans(estimates, use)
        assert [(h[0].tolist(), h[1]) for h in a] == [(h[0].tolist(), h[1]) for h in b]
    probs = estimates[0].emotion_probs
    before = estimate_comfort(probs)
    probs[:] = 0.0
    probs[2, 0] = 1.0  # angry, walking toward the robot: its own comfort constant
    assert estimate_comfort(probs) == pytest.approx(COMFORT_CONSTANTS["angry"]) != before
