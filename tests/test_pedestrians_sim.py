"""Pedestrians in the simulation: a crowd of 10 for 60 s stays physical and is seen by the lidar."""

import mujoco
import numpy as np
import pytest

from proxemo_sim.gait.skeleton import JOINT_INDEX
from proxemo_sim.sensors.lidar import HitKind, Lidar
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import World, clearance_to_arena


@pytest.fixture(scope="module")
def minute_of_crowd():
    world = World(with_pedestrian_count(load_scenario("social_nav"), 10))
    world.camera_frames = True
    lidar = Lidar(world.model, world.robot.lidar_site)
    rng = np.random.default_rng(0)
    world.reset(rng)
    # Park the robot in a corner, out of the way, so the crowd walks freely.
    world.robot.set_pose2d(world.model, world.data, -5.4, -4.4, 0.0)
    mujoco.mj_forward(world.model, world.data)
    positions, min_pair, leg_hits, warnings, finite = [], [], 0, 0, True
    for _ in range(600):
        world.step(np.zeros(2), 0.1)
        p = world.pedestrian_positions()
        positions.append(p)
        diff = p[:, None] - p[None]
        dist = np.hypot(diff[..., 0], diff[..., 1]) + np.eye(len(p)) * 1e9
        min_pair.append(dist.min())
        scan = lidar.scan(world.data, None)
        leg_hits += int(np.sum(scan.hit_kind == HitKind.PEDESTRIAN))
        warnings += sum(w.number for w in world.data.warning)
        finite &= bool(np.all(np.isfinite(world.data.qpos)) and np.all(np.isfinite(world.pedestrians.joints)))
    return world, np.array(positions), np.array(min_pair), leg_hits, warnings, finite


def test_no_warning_no_nan(minute_of_crowd):
    world, positions, _, _, warnings, finite = minute_of_crowd
    assert warnings == 0 and finite
    assert positions.shape == (600, 10, 2)


def test_nobody_walks_through_walls_or_into_obstacles(minute_of_crowd):
    world, positions, *_ = minute_of_crowd
    clearance = clearance_to_arena(positions.reshape(-1, 2), world.segments, world.circles)
    assert clearance.min() >= 0.2  # the crowd's hard radius is 0.25 m
    half = np.array(world.scenario.arena.size) / 2
    assert np.all(np.abs(positions) <= half)


def test_centres_never_closer_than_30_cm(minute_of_crowd):
    _, _, min_pair, *_ = minute_of_crowd
    assert min_pair.min() >= 0.3 - 1e-9


def test_the_crowd_moves_and_the_lidar_sees_legs(minute_of_crowd):
    _, positions, _, leg_hits, *_ = minute_of_crowd
    walked = np.hypot(*np.diff(positions, axis=0).transpose(2, 0, 1)).sum(axis=0)
    assert np.all(walked > 5.0)  # everyone keeps walking (the slowest sad walkers too)
    assert leg_hits > 600


def test_joint_frames_come_at_the_gait_rate_and_join_up(minute_of_crowd):
    world, *_ = minute_of_crowd
    assert world.joint_frames.shape == (3, 10, 16, 3)  # camera_frames is on in this fixture
    assert np.allclose(np.diff(world.frame_times), 1 / 30)
    assert np.array_equal(world.joint_frames[-1], world.pedestrians.joints)
    step = np.linalg.norm(np.diff(world.joint_frames, axis=0), axis=-1)
    assert step.max() < 0.25  # no joint jumps between camera frames


def test_touching_a_pedestrian_is_a_contact():
    world = World(with_pedestrian_count(load_scenario("social_nav"), 1))
    world.reset(np.random.default_rng(1))
    x, y = world.pedestrian_positions()[0]
    world.robot.set_pose2d(world.model, world.data, x, y, 0.0)  # the chassis among the legs
    mujoco.mj_forward(world.model, world.data)
    touching, kind, who = world.robot_contacts()
    assert touching and kind == "pedestrian" and who == 0


def test_limb_geoms_follow_their_bones():
    world = World(with_pedestrian_count(load_scenario("social_nav"), 3))
    world.reset(np.random.default_rng(2))
    for _ in range(5):
        world.step(np.zeros(2), 0.1)
    mujoco.mj_forward(world.model, world.data)
    from proxemo_sim.gait.skeleton import BONES

    joints = world.pedestrians.joints
    for p in range(3):
        for b, (parent, child) in enumerate(BONES):
            g = world.pedestrian_bodies.geoms[p, b]
            axis = world.data.geom_xmat[g].reshape(3, 3)[:, 2]
            bone = joints[p, child] - joints[p, parent]
            unit = bone / np.linalg.norm(bone)
            assert np.allclose(axis, unit, atol=1e-6)
            # Whole bodies: a shin's capsule is shifted half its extension beyond the bone's midpoint.
            shift = 0.5 * world.pedestrian_bodies.shin_extension[p] * (child in (JOINT_INDEX["l_foot"],
                                                                                  JOINT_INDEX["r_foot"]))
            centre = (joints[p, child] + joints[p, parent]) / 2 + shift * unit
            assert np.allclose(world.data.geom_xpos[g], centre, atol=1e-6)


def _lowest_points(world, p: int, bones: list[int]) -> np.ndarray:
    """z of the lowest point of each of person p's bone capsules ``bones``."""
    out = []
    for b in bones:
        g = world.pedestrian_bodies.geoms[p, b]
        radius, half = world.model.geom_size[g, :2]
        axis = world.data.geom_xmat[g].reshape(3, 3)[:, 2]
        centre = world.data.geom_xpos[g]
        out.append(min(centre[2] + half * axis[2], centre[2] - half * axis[2]) - radius)
    return np.array(out)


@pytest.mark.parametrize("whole", [True, False])
def test_bodies_have_no_zero_sized_part_and_planted_feet_stand_on_the_floor(whole):
    """v2 bodies (whole): every capsule has length and a planted foot's shin reaches the floor (within 1 cm);
    v0 / v1 bodies keep their zero-length chest and hips and shins that end at the ankle."""
    from proxemo_sim.gait.skeleton import BONES

    world = World(with_pedestrian_count(load_scenario("social_nav"), 6), whole_bodies=whole)
    world.reset(np.random.default_rng(4))
    shins = [b for b, (_, c) in enumerate(BONES) if c in (JOINT_INDEX["l_foot"], JOINT_INDEX["r_foot"])]
    sizes = world.model.geom_size[world.pedestrian_bodies.geoms[:6]]
    if whole:
        assert (sizes[:, :, 0] > 0.02).all() and (sizes[:, :-1, 1] > 0.01).all()  # radii, capsule half-lengths
    else:
        assert (sizes[:, :-1, 1] == 0).any()
    ankles = [JOINT_INDEX["l_foot"], JOINT_INDEX["r_foot"]]
    gaps = []
    for _ in range(40):
        world.step(np.zeros(2), 0.1)
        mujoco.mj_forward(world.model, world.data)
        joints = world.pedestrians.joints
        for p in range(6):
            low = _lowest_points(world, p, shins)
            # Planted: the ankle at its standing height (flat foot, before the heel rises).
            planted_z = world.pedestrian_bodies.shin_extension[p] if whole else joints[p, ankles, 2].min()
            gaps += [low[k] for k in range(2) if joints[p, ankles[k], 2] < max(planted_z, 0.03) + 0.003]
    gaps = np.array(gaps)
    assert len(gaps) > 100
    if whole:
        assert np.abs(gaps).max() < 0.01
    else:
        assert gaps.min() > 0.02  # the old shins float above the floor


def test_pedestrians_near_the_robot_are_posed_every_physics_step(monkeypatch):
    # The Python reference step, observable call by call; tests/test_control_step.py shows the
    # compiled loop reaches the same states.
    world = World(with_pedestrian_count(load_scenario("social_nav"), 2))
    world.step_impl = "python"
    world.reset(np.random.default_rng(3))
    calls = []
    real_pose = world.pedestrian_bodies.pose
    monkeypatch.setattr(world.pedestrian_bodies, "pose", lambda d, j: (calls.append(j.copy()), real_pose(d, j)))
    world.step(np.zeros(2), 0.1)  # everyone far away: posed once
    assert len(calls) == 1
    x, y = world.pedestrian_positions()[0]
    world.robot.set_pose2d(world.model, world.data, x - 1.0, y, 0.0)
    calls.clear()
    world.step(np.zeros(2), 0.1)
    assert len(calls) == 1 + world.n_substeps
    steps = np.linalg.norm(np.diff(np.array(calls[1:]), axis=0), axis=-1)
    assert steps.max() < 0.05  # a swinging foot (up to ~4 m/s) moves at most a few cm per physics step
    assert np.allclose(calls[-1], world.pedestrians.joints)


def _episode(seed: int, cull: bool) -> tuple[np.ndarray, str | None]:
    import gymnasium as gym

    env = gym.make("proxemo_sim/SocialNav-v1", num_pedestrians=10)
    env.unwrapped.world.cull_far_pedestrians = cull
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows, kind = [], None
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(np.array([0.6, rng.uniform(-0.5, 0.5)], np.float32))
        rows.append(np.concatenate([obs["lidar"], obs["goal"], obs["velocity"], [reward]]))
        if terminated or truncated:
            kind = info["collided_with"]
            break
    env.close()
    return np.array(rows), kind


@pytest.mark.parametrize("seed", [0, 10])
def test_collision_culling_of_far_pedestrians_changes_nothing(seed):
    # Seeds 0 and 10 drive into a pedestrian: the contact must be found with culling too.
    culled, kind = _episode(seed, True)
    full, kind_full = _episode(seed, False)
    assert kind == kind_full == "pedestrian"
    assert np.array_equal(culled, full)


def test_a_crowded_start_region_does_not_jam():
    # Ten people in SocialNav's 8 x 0.8 m start strip: random draws jammed on about one reset in
    # 130 (seed 107 here; the 10^6-step soak found it). The group is placed again instead.
    world = World(with_pedestrian_count(load_scenario("social_nav"), 10))
    world.reset(np.random.default_rng(107))
    pos = world.pedestrian_positions()
    assert len(pos) == 10
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(10) * 9
    assert gaps.min() >= 0.7 - 1e-9


def test_a_region_too_small_for_its_crowd_is_one_clear_error():
    from proxemo_sim.sim.world import PlacementError

    world = World(with_pedestrian_count(load_scenario("social_nav"), 60))  # the strip holds about 20
    with pytest.raises(PlacementError, match=r"social_nav.toml: could not place a pedestrian in the region"):
        world.reset(np.random.default_rng(0))


def test_deepest_overlap_measures_the_bodies_not_their_centres():
    from proxemo_sim.sim.pedestrians import deepest_overlap

    world = World(with_pedestrian_count(load_scenario("social_nav"), 2))
    world.reset(np.random.default_rng(1))
    bodies = world.pedestrian_bodies
    joints = world.pedestrians.joints.copy()
    heading = float(world.gait.heading[0])
    side = np.array([-np.sin(heading), np.cos(heading), 0.0])  # person 0's left
    for gap, expect in ((5.0, "none"), (0.0, "deep"), (0.3, "touch")):
        moved = joints.copy()
        moved[1] = joints[0] + gap * side  # person 1 as a copy of person 0, side by side
        bodies.pose(world.data, moved)
        mujoco.mj_forward(world.model, world.data)
        depth = deepest_overlap(world.model, world.data, bodies)
        if expect == "none":
            assert depth == 0.0
        elif expect == "deep":
            assert depth > 0.2  # the same body twice: the trunk's full width
        else:
            # Centres 0.3 m apart side by side (the crowd's floor): the trunks (radius 0.12-0.13) clear each
            # other, the shoulders and arms do not.
            assert 0.0 < depth < 0.2
