"""The Dynamic Window planner and the DWA policies, on hand-built scans and a kinematic rollout loop."""

import math

import numpy as np
import pytest

from proxemo_sim.fusion.costmap import LIDAR_OFFSET, CostmapConfig, build_costmap
from proxemo_sim.policies import benchmarks
from proxemo_sim.policies.benchmarks import default_angles, legs, room_segments, synthetic_scan
from proxemo_sim.policies.dwa import DWAConfig, DWAPlanner, rollout
from proxemo_sim.policies.scripted import (
    PEDESTRIAN_FIELDS,
    POLICY_NAMES,
    DWAPolicy,
    env_kwargs_for,
    make_policy,
)

FOOT = math.hypot(0.254, 0.215)
EMPTY = build_costmap(np.array([30.0]), np.array([0.0]))


def test_rollout_arcs_in_closed_form():
    t = np.array([0.5, 1.0, 2.0])
    poses = rollout(np.array([1.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.5]), t)
    np.testing.assert_allclose(poses[0], [[0.5, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], atol=1e-12)  # straight
    np.testing.assert_allclose(poses[1, :, :2], 0.0, atol=1e-12)  # turning on the spot
    np.testing.assert_allclose(poses[1, :, 2], [0.5, 1.0, 2.0])
    # v = 1, omega = 0.5: a circle of radius 2 about (0, 2).
    np.testing.assert_allclose(np.hypot(poses[2, :, 0], poses[2, :, 1] - 2.0), 2.0, atol=1e-12)
    np.testing.assert_allclose(poses[2, -1], [2 * math.sin(1.0), 2 * (1 - math.cos(1.0)), 1.0])


def test_candidate_arcs_match_the_closed_form():
    planner = DWAPlanner()
    _, info = planner.plan(EMPTY, np.array([4.0, 0.0]), np.zeros(2))
    pairs = info.candidate_velocities
    expected = rollout(pairs[:, 0], pairs[:, 1], planner.times)[..., :2]
    np.testing.assert_allclose(info.candidates, expected, atol=1e-12)
    assert info.candidates.shape == (11 * 21, 20, 2)
    assert info.trajectory.shape == (20, 2)


def test_navigation_function_is_a_path_length_around_walls():
    planner = DWAPlanner()
    goal = np.array([3.0, 0.0])
    nav, cell = planner.navigation_function(EMPTY, goal)
    assert nav.shape == (51, 51) and cell == pytest.approx(0.2)
    centre = nav[25, 25]  # the robot's wavefront cell, centred 0.075 m off the robot in x and y
    assert centre == pytest.approx(np.hypot(3.075, 0.075), rel=0.09)  # 8-connected: within 8 %
    ranges, angles = wall_scan(1.5)  # a 6 m wall across the way
    blocked, _ = planner.navigation_function(build_costmap(ranges, angles), goal)
    assert blocked[25, 25] > centre + 1.0  # around the wall, not through it
    assert np.all(blocked >= nav - 1e-9)


def test_free_space_drives_straight_at_cruise_speed():
    command, info = DWAPlanner().plan(EMPTY, np.array([5.0, 0.0]), np.array([0.5, 0.0]))
    np.testing.assert_allclose(command, [1.0, 0.0])
    assert info.mode == "track" and info.admissible.all()


def test_dynamic_window_follows_the_accelerations():
    cfg = DWAConfig(max_accel=1.0, max_yaw_accel=2.0, control_period=0.1, n_speeds=3, n_yaw_rates=3)
    pairs = DWAPlanner(cfg).candidates(np.array([0.5, 1.0]))
    np.testing.assert_allclose(np.unique(pairs[:, 0]), [0.4, 0.5, 0.6])
    np.testing.assert_allclose(np.unique(pairs[:, 1]), [0.8, 1.0, 1.2])
    pairs = DWAPlanner(cfg).candidates(np.array([0.0, 0.0]))  # clipped at min_speed = 0
    np.testing.assert_allclose(np.unique(pairs[:, 0]), [0.0, 0.05, 0.1])


@pytest.mark.parametrize("bearing", [math.pi / 2, -2.5])
def test_turns_toward_a_goal_to_the_side(bearing):
    command, _ = DWAPlanner().plan(EMPTY, np.array([3.0, bearing]), np.zeros(2))
    assert np.sign(command[1]) == np.sign(bearing) and abs(command[1]) > 0.5


def test_arrival_stops():
    command, info = DWAPlanner().plan(EMPTY, np.array([0.02, 1.0]), np.array([0.3, 0.0]))
    np.testing.assert_array_equal(command, [0.0, 0.0])
    assert info.mode == "arrived"


def wall_scan(x: float) -> tuple[np.ndarray, np.ndarray]:
    angles = default_angles(360)
    ranges, _ = synthetic_scan(angles, segments=np.array([[x, -3.0, x, 3.0]]))
    return ranges, angles


def test_never_picks_an_arc_into_forbidden_cells():
    ranges, angles = wall_scan(1.5)
    cm = build_costmap(ranges, angles)
    command, info = DWAPlanner().plan(cm, np.array([5.0, 0.0]), np.array([1.0, 0.0]))
    assert info.mode == "track"
    assert np.all(cm.cost_at(info.trajectory) < 253)
    straight = np.flatnonzero((info.candidate_velocities[:, 0] == 1.0) & (info.candidate_velocities[:, 1] == 0.0))
    assert not info.admissible[straight].any()  # 2 m at full speed would cross the wall
    assert np.all(np.isneginf(info.scores[~info.admissible]))
    assert command[1] != 0.0


def drive(costmap_of, goal_world: np.ndarray, steps: int = 160, dt: float = 0.1, planner: DWAPlanner | None = None):
    """Unicycle-integrate the planner's own commands; ``costmap_of(pose)`` gives the costmap at a pose.

    Returns (reached, steps taken, min over steps of the robot's cost on the map it planned on, poses).
    """
    planner = DWAPlanner() if planner is None else planner
    pose = np.zeros(3)
    velocity = np.zeros(2)
    worst_cost, poses = 0, [pose.copy()]
    for k in range(steps):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        to_goal = np.array([[c, s], [-s, c]]) @ (goal_world - pose[:2])
        distance = float(np.hypot(*to_goal))
        if distance < 0.3:
            return True, k, worst_cost, np.array(poses)
        costmap = costmap_of(pose)
        worst_cost = max(worst_cost, int(costmap.cost_at(np.zeros(2))))
        velocity, _ = planner.plan(costmap, np.array([distance, math.atan2(to_goal[1], to_goal[0])]), velocity)
        pose[2] += velocity[1] * dt
        pose[:2] += velocity[0] * dt * np.array([math.cos(pose[2]), math.sin(pose[2])])
        poses.append(pose.copy())
    return False, steps, worst_cost, np.array(poses)


def static_person_costmap(person: np.ndarray, r_eff: float | None, angles: np.ndarray):
    def costmap_of(pose):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        local = np.array([[c, s], [-s, c]]) @ (person - pose[:2])
        ranges, hit = synthetic_scan(angles, legs(local[0], local[1], math.pi - pose[2]))
        humans = [] if r_eff is None else [(np.flatnonzero(hit >= 0), r_eff)]
        return build_costmap(ranges, angles, humans)
    return costmap_of


def test_escapes_when_already_inside_a_comfort_space():
    """A person 0.8 m ahead with r_eff 0.8: the robot centre starts deep inside the dilated region."""
    angles = default_angles(360)
    person = np.array([0.8, 0.0])
    costmap_of = static_person_costmap(person, 0.8, angles)
    cm = costmap_of(np.zeros(3))
    assert cm.cost_at(np.zeros(2)) == 254
    command, info = DWAPlanner().plan(cm, np.array([5.0, 0.0]), np.zeros(2))
    assert info.mode == "escape" and np.any(command != 0)
    assert info.trajectory[-1] @ person < 0.5  # it leaves sideways or back, not into the person
    _, _, _, poses = drive(costmap_of, np.array([5.0, 0.0]), steps=15)
    start = float(cm.clearance_at(np.zeros(2)))
    final = costmap_of(poses[-1]).clearance_at(np.zeros(2))
    assert final > start + 0.3  # out of the comfort space within 1.5 s, no freezing in place


def test_reaches_a_goal_past_a_static_dilated_person():
    """The person stands on the straight line to the goal; the planner goes around, not through or stop."""
    angles = default_angles(360)
    person, goal = np.array([2.5, 0.0]), np.array([5.0, 0.0])
    clearances = {}
    for r_eff in (None, 0.9):
        reached, steps, worst, poses = drive(static_person_costmap(person, r_eff, angles), goal)
        assert reached, f"r_eff={r_eff}: stuck after {steps} steps at {poses[-1]}"
        assert worst < 254  # never on a lethal cell (253 can appear: the scan is re-rasterised each step)
        clearances[r_eff] = np.min(np.hypot(*(poses[:, :2] - person).T))
    assert clearances[0.9] > 0.9 + FOOT  # honoured the comfort space (legs add a little more)
    assert clearances[0.9] > clearances[None] + 0.4


def test_a_head_on_walker_is_avoided_earlier_with_the_predicted_sweep():
    """A walker comes straight at the robot at 1.3 m/s; sweeping their comfort space 1.5 s ahead
    keeps the robot farther from them than the snapshot alone, and it still reaches its goal."""
    angles = default_angles(360)
    goal = np.array([7.0, 0.0])
    velocity = np.array([-1.3, 0.0])
    closest = {}
    for horizon in (0.0, 1.5):
        state = {"step": 0}

        def costmap_of(pose, horizon=horizon, state=state):
            person = np.array([7.0, 0.05]) + velocity * 0.1 * state["step"]
            state["step"] += 1
            c, s = math.cos(pose[2]), math.sin(pose[2])
            rot = np.array([[c, s], [-s, c]])
            local = rot @ (person - pose[:2])
            ranges, hit = synthetic_scan(angles, legs(local[0], local[1], math.pi - pose[2]))
            sweep = horizon * (rot @ velocity)
            people = [(np.flatnonzero(hit >= 0), 0.9, sweep)] if horizon else [(np.flatnonzero(hit >= 0), 0.9)]
            return build_costmap(ranges, angles, people)

        reached, steps, _, poses = drive(costmap_of, goal, steps=200)
        assert reached
        people = np.array([7.0, 0.05]) + velocity * 0.1 * np.arange(len(poses))[:, None]
        closest[horizon] = np.min(np.hypot(*(poses[:, :2] - people).T))
    assert closest[1.5] > closest[0.0] + 0.2
    assert closest[1.5] > FOOT + 0.9  # outside the comfort space all along


def test_goes_through_a_doorway():
    angles = default_angles(360)
    walls = np.array([[2.0, -4.0, 2.0, -0.6], [2.0, 0.6, 2.0, 4.0]])  # a 1.2 m gap at x = 2

    def costmap_of(pose):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, s], [-s, c]])
        local = (rot @ (walls.reshape(-1, 2) - pose[:2]).T).T.reshape(-1, 4)
        return build_costmap(synthetic_scan(angles, segments=local)[0], angles)

    reached, steps, worst, _ = drive(costmap_of, np.array([4.0, 1.5]))
    assert reached and worst < 254


# ---------------------------------------------------------------- policies


def pedestrian_row(ranges: np.ndarray, angles: np.ndarray, beams: np.ndarray, emotion: np.ndarray,
                   group: np.ndarray, position) -> np.ndarray:
    row = np.zeros(len(PEDESTRIAN_FIELDS), np.float32)
    col = {n: i for i, n in enumerate(PEDESTRIAN_FIELDS)}
    row[col["x"]], row[col["y"]] = position
    row[col["p_happy"]:col["p_neutral"] + 1] = emotion
    row[col["g0"]:col["g3"] + 1] = group
    row[col["beam_start"]], row[col["beam_end"]] = beams.min(), beams.max()
    row[col["dh_spread"]] = np.ptp(ranges[beams])
    row[col["valid"]] = 1.0
    return row


def angry_observation(group: int, with_wall: bool = False):
    angles = default_angles()
    segments = room_segments(-1.0, 6.0, -3.0, 3.0) if with_wall else None
    ranges, hit = synthetic_scan(angles, legs(3.0, 0.0, math.pi), segments)
    beams = np.flatnonzero(hit >= 0)
    one_hot_group = np.eye(4)[group]
    peds = np.zeros((3, len(PEDESTRIAN_FIELDS)), np.float32)
    peds[:, 13:15] = -1
    peds[0] = pedestrian_row(ranges, angles, beams, np.array([0, 0, 1, 0]), one_hot_group, (3.0, 0.0))
    obs = {"lidar": ranges.astype(np.float32), "goal": np.array([5.0, 0.0], np.float32),
           "velocity": np.zeros(2, np.float32), "pedestrians": peds}
    return obs, ranges, angles, beams


def test_policy_names_and_env_kwargs():
    assert POLICY_NAMES == ("dwa", "dwa-fixed", "dwa-fixed-1m", "dwa-facing", "dwa-proxemo", "dwa-oracle")
    assert env_kwargs_for("dwa-oracle")["classifier"] == "oracle"
    assert "classifier" not in env_kwargs_for("dwa-proxemo")  # the version's own classifier
    assert "pedestrians" in env_kwargs_for("dwa-fixed")["observations"]
    with pytest.raises(ValueError, match="dwa, dwa-fixed, dwa-fixed-1m, dwa-facing, dwa-proxemo, dwa-oracle"):
        make_policy("dwb")
    with pytest.raises(ValueError, match="dwa-oracle"):
        env_kwargs_for("ppo")
    assert make_policy("dwa-fixed", fixed_comfort=1.2).fixed_comfort == 1.2
    assert make_policy("dwa-fixed-1m").fixed_comfort == 1.0 and make_policy("dwa-fixed-1m").mode == "dwa-fixed"


def test_dwa_fixed_gives_everyone_the_scenes_measured_population_mean():
    import json

    from proxemo_sim.envs.registration import latest_ids
    from proxemo_sim.paths import policy_dir
    from proxemo_sim.policies.scripted import POPULATION_COMFORT_FILE

    table = json.loads((policy_dir() / POPULATION_COMFORT_FILE).read_text())["scenes"]
    assert set(latest_ids()) <= set(table)  # every shipped scene of the newest version is measured
    for env_id in latest_ids():
        entry = table[env_id]
        assert make_policy("dwa-fixed", env_id=env_id).fixed_comfort == entry["comfort_radius"]
        # the mean of v_g c_emotion lies between no room (walking away) and the largest space (sad, facing)
        assert 0.0 < entry["comfort_radius"] < 1.13 and entry["person_steps"] >= 500
    with pytest.raises(ValueError, match="pass env_id"):
        make_policy("dwa-fixed")
    with pytest.raises(ValueError, match="no population-mean comfort radius for 'proxemo_sim/Nowhere-v5'.*dwa-fix"):
        make_policy("dwa-fixed", env_id="proxemo_sim/Nowhere-v5")


def test_modes_dilate_the_angry_walker_as_documented():
    obs, ranges, angles, beams = angry_observation(group=0)
    spread = float(np.ptp(ranges[beams]))
    assert make_policy("dwa").humans(ranges, angles, obs["pedestrians"]) == []
    ((b, r),) = make_policy("dwa-fixed-1m").humans(ranges, angles, obs["pedestrians"])
    np.testing.assert_array_equal(b, beams)
    assert r == pytest.approx(1.0 - spread, abs=1e-6)
    for name in ("dwa-proxemo", "dwa-oracle"):
        ((_, r),) = make_policy(name).humans(ranges, angles, obs["pedestrians"])
        assert r == pytest.approx(0.9975 - spread, abs=1e-6)
    obs_back, *_ = angry_observation(group=2)
    ((_, r),) = make_policy("dwa-proxemo").humans(ranges, angles, obs_back["pedestrians"])
    assert r == 0.30


def test_walking_people_get_a_predicted_sweep():
    obs, ranges, angles, beams = angry_observation(group=0)
    peds = obs["pedestrians"].copy()
    peds[0, 2:4] = [-1.2, 0.3]  # vx, vy
    ((b, r, sweep),) = make_policy("dwa-proxemo").humans(ranges, angles, peds)
    np.testing.assert_allclose(sweep, [-1.8, 0.45], atol=1e-6)
    ((_, _, sweep),) = make_policy("dwa-fixed-1m", prediction_horizon=1.0).humans(ranges, angles, peds)
    np.testing.assert_allclose(sweep, [-1.2, 0.3], atol=1e-6)
    assert len(make_policy("dwa-proxemo", prediction_horizon=0.0).humans(ranges, angles, peds)[0]) == 2
    peds[0, 2:4] = [0.05, 0.0]  # standing still (below min_walking_speed)
    assert len(make_policy("dwa-proxemo").humans(ranges, angles, peds)[0]) == 2
    peds[0, 2:4] = [-1.2, 0.0]
    ahead = np.array([3.0 - 1.8 - 0.9, 0.0])  # in front of where the walker will be in 1.5 s
    lethal = make_policy("dwa-proxemo", costmap=CostmapConfig())  # the paper's dilation
    lethal.predict({**obs, "pedestrians": peds})
    assert lethal.last_costmap.cost_at(ahead) == 254
    policy = make_policy("dwa-proxemo")  # graded: the sweep is a cost, not a wall
    policy.predict({**obs, "pedestrians": peds})
    assert 0 < policy.last_costmap.cost_at(ahead) < 253


def test_outer_product_of_marginals_and_unclassified_people():
    policy = make_policy("dwa-proxemo")
    peds = np.zeros((2, len(PEDESTRIAN_FIELDS)))
    peds[0, 4:8] = [0.1, 0.6, 0.2, 0.1]  # emotion marginal
    peds[0, 8:12] = [0.2, 0.5, 0.2, 0.1]  # view marginal: g_hat = 1, v = 0.5
    expected = 0.5 * (0.1 * 0.9004 + 0.6 * 1.1271 + 0.2 * 0.9975 + 0.1 * 0.9203)
    np.testing.assert_allclose(policy.comfort(peds), [expected, 0.0])


def test_beams_far_from_the_track_are_not_the_person():
    # The track's beam range also covers the wall seen between the legs: only near points count.
    obs, ranges, angles, beams = angry_observation(group=0, with_wall=True)
    peds = obs["pedestrians"].copy()
    peds[0, 13], peds[0, 14] = beams.min() - 5, beams.max() + 5
    ((b, _),) = make_policy("dwa-proxemo").humans(ranges, angles, peds)
    np.testing.assert_array_equal(b, beams)


def test_predict_single_and_batched():
    obs, ranges, angles, beams = angry_observation(group=0)
    policy = make_policy("dwa-proxemo")
    action, state = policy.predict(obs)
    assert action.shape == (2,) and action.dtype == np.float32 and state.shape == (1, 2)
    assert np.all(np.abs(action) <= 1)
    probe = np.array([3.0 - 0.07 - 0.9, 0.0])  # 0.9 m in front of the legs: inside the angry comfort space
    assert 0 < policy.last_costmap.cost_at(probe) < 253  # a cost there (graded), lethal only nearer
    assert policy.last_plan is not None and np.all(policy.last_costmap.cost_at(policy.last_plan.trajectory) < 253)
    plain = make_policy("dwa")
    plain.predict(obs)
    assert plain.last_costmap.cost_at(probe) == 0
    # The action is (v, omega) over the env's action scale.
    np.testing.assert_allclose(action, policy.last_plan.velocity / np.array([2.0, 4.0]), atol=1e-6)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    batch["goal"][1] = [4.0, 1.0]
    actions, _ = policy.predict(batch, state=None, episode_start=np.ones(2, bool), deterministic=True)
    assert actions.shape == (2, 2)
    np.testing.assert_allclose(actions[0], action)


def test_predict_refuses_bad_observations():
    obs, *_ = angry_observation(group=0)
    policy = make_policy("dwa-proxemo")
    with pytest.raises(ValueError, match="lidar"):
        policy.predict({k: v for k, v in obs.items() if k != "lidar"})
    with pytest.raises(ValueError, match="pedestrians"):
        policy.predict({k: v for k, v in obs.items() if k != "pedestrians"})
    with pytest.raises(ValueError, match=r"\(K, 17\)"):
        policy.predict({**obs, "pedestrians": obs["pedestrians"][:, :5]})
    bad = obs["pedestrians"].copy()
    bad[0, 14] = bad[0, 13] - 1
    with pytest.raises(ValueError, match="beam_start"):
        policy.predict({**obs, "pedestrians": bad})
    with pytest.raises(ValueError, match="goal"):
        policy.predict({**obs, "goal": np.array([np.nan, 0.0])})
    assert make_policy("dwa").predict({k: v for k, v in obs.items() if k != "pedestrians"})[0].shape == (2,)


def test_config_validation():
    with pytest.raises(ValueError, match="max_speed"):
        DWAConfig(max_speed=0.0)
    with pytest.raises(ValueError, match="n_speeds"):
        DWAConfig(n_speeds=0)
    with pytest.raises(ValueError, match="Jackal"):
        DWAConfig(max_speed=2.5)
    assert DWAConfig(max_speed=2.0, max_yaw_rate=4.0).max_speed == 2.0  # the hardware limits are allowed
    with pytest.raises(ValueError, match="horizon"):
        DWAConfig(time_step=3.0)
    with pytest.raises(ValueError, match="heading_weight"):
        DWAConfig(heading_weight=float("nan"))
    with pytest.raises(ValueError, match="mode"):
        DWAPolicy(mode="nope")
    with pytest.raises(ValueError, match="max_linear_speed"):
        DWAPolicy(max_linear_speed=0.0)


def test_costmap_config_reaches_the_policy():
    obs, *_ = angry_observation(group=0)
    policy = DWAPolicy(costmap=CostmapConfig(size=4.0, resolution=0.1))
    policy.predict(obs)
    assert policy.last_costmap.grid.shape == (41, 41)


def test_bench_runs_quickly():
    figures = benchmarks.run(quick=True)
    assert set(figures) == {"costmap_us", "planner_us"}
    assert all(v > 0 and math.isfinite(v) for v in figures.values())


def test_lidar_offset_is_the_mount():
    assert LIDAR_OFFSET == (0.12, 0.0)


def test_dwa_facing_reads_the_view_group_and_no_emotion():
    from proxemo_sim.envs.observations import PEDESTRIAN_FIELDS
    from proxemo_sim.fusion.proxemics import COMFORT_CONSTANTS
    from proxemo_sim.policies.scripted import MEAN_EMOTION_COMFORT

    col = {n: i for i, n in enumerate(PEDESTRIAN_FIELDS)}
    rows = np.zeros((4, len(PEDESTRIAN_FIELDS)))
    for row, emotion, group in zip(rows, ("sad", "happy", "angry", "neutral"), ("g0", "g0", "g1", "g2"), strict=True):
        row[col[f"p_{emotion}"]], row[col[group]] = 1.0, 1.0
    facing = make_policy("dwa-facing").comfort(rows)
    assert facing == pytest.approx([MEAN_EMOTION_COMFORT, MEAN_EMOTION_COMFORT, 0.5 * MEAN_EMOTION_COMFORT, 0.0])
    proxemo = make_policy("dwa-proxemo").comfort(rows)  # the same views, each emotion its own constant
    assert proxemo[:2] == pytest.approx([COMFORT_CONSTANTS["sad"], COMFORT_CONSTANTS["happy"]])
    assert make_policy("dwa-facing").comfort(np.zeros((1, len(PEDESTRIAN_FIELDS)))) == [0.0]  # not classified yet


def test_a_standoff_makes_the_social_planner_go_as_plain_dwa_does():
    obs, _, _, _ = angry_observation(group=0)
    obs = {**obs, "velocity": np.zeros(2, np.float32)}  # the robot stands
    probe = np.array([3.0 - 0.07 - 0.9, 0.0])  # inside the angry walker's comfort space
    policy = make_policy("dwa-proxemo", patience=1.0, bold_time=2.0)
    state, costs = None, []
    for _ in range(40):
        _, state = policy.predict(obs, state=state, episode_start=np.zeros(1, bool))
        costs.append(policy.last_costmap.cost_at(probe))
    bold = [c == 0 for c in costs]  # as plain dwa: no comfort cost there
    assert bold[:10] == [False] * 10  # 1 s of standing first
    assert all(bold[10:])  # then as dwa, for as long as the robot still stands
    moving = {**obs, "velocity": np.array([0.5, 0.0], np.float32)}
    flags = []
    for _ in range(30):
        _, state = policy.predict(moving, state=state)
        flags.append(policy.bold)
    assert any(flags[:20]) and not any(flags[20:])  # once it moves, boldness runs out within 2 s
    _, fresh = policy.predict(obs, state=state, episode_start=np.ones(1, bool))
    assert not policy.bold and fresh[0, 0] == pytest.approx(0.1)  # a new episode: the clocks restart
    never = make_policy("dwa-proxemo", bold_time=0.0)
    state = None
    for _ in range(40):
        _, state = never.predict(obs, state=state)
        assert not never.bold
    # batched: each environment keeps its own clocks, and a new episode restarts only its own
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    state = None
    for _ in range(12):
        _, state = policy.predict(batch, state=state, episode_start=np.zeros(2, bool))
    assert state.shape == (2, 2) and np.all(state[:, 1] > 0)  # both bold after 1 s of standing
    _, state = policy.predict(batch, state=state, episode_start=np.array([True, False]))
    assert state[0, 1] == 0.0 and state[1, 1] > 0
    with pytest.raises(ValueError, match="patience must be a finite number"):
        make_policy("dwa-proxemo", patience=-1.0)


def test_graded_costmap_keeps_the_comfort_cost_apart():
    angles = default_angles(360)
    ranges, hit = synthetic_scan(angles, legs(2.0, 0.5, math.pi))
    humans = [(np.flatnonzero(hit >= 0), 0.9)]
    graded = CostmapConfig(comfort="graded")
    assert build_costmap(ranges, angles, humans, graded).comfort is None  # only when asked for
    cm = build_costmap(ranges, angles, humans, graded, keep_comfort=True)
    assert cm.comfort is not None and cm.comfort.shape == cm.grid.shape and cm.comfort.dtype == np.uint8
    assert cm.comfort.max() > 0 and np.all(cm.grid >= cm.comfort)  # grid holds the larger of the two costs
    assert cm.comfort[cm.world_to_cell(np.array([-3.0, -3.0]))] == 0  # far from the person: no comfort cost
    assert build_costmap(ranges, angles, humans, keep_comfort=True).comfort is None  # lethal: nothing apart
    assert build_costmap(ranges, angles, [], graded, keep_comfort=True).comfort is None


def test_comfort_weight_takes_the_mean_comfort_cost_along_each_arc():
    angles = default_angles(360)
    ranges, hit = synthetic_scan(angles, legs(2.0, 0.6, math.pi))
    cm = build_costmap(ranges, angles, [(np.flatnonzero(hit >= 0), 0.9)], CostmapConfig(comfort="graded"),
                       keep_comfort=True)
    goal, velocity = np.array([5.0, 0.0]), np.array([0.8, 0.0])
    _, plain = DWAPlanner().plan(cm, goal, velocity)
    _, weighted = DWAPlanner(DWAConfig(comfort_weight=2.0)).plan(cm, goal, velocity)
    rows, cols = cm.world_to_cell(plain.candidates)
    inside = np.where(cm.inside(rows, cols), cm.comfort[np.clip(rows, 0, 200), np.clip(cols, 0, 200)], 0)
    expected = 2.0 * inside.mean(axis=1) / 252
    ok = np.isfinite(plain.scores)
    assert expected.max() > 0.1  # some arcs go well into the person's space
    np.testing.assert_allclose(plain.scores[ok] - weighted.scores[ok], expected[ok], atol=1e-9)
    with pytest.raises(ValueError, match="comfort_weight"):
        DWAConfig(comfort_weight=-1.0)


def test_comfort_weight_needs_graded_comfort_costs():
    with pytest.raises(ValueError, match="comfort_weight"):
        DWAPolicy(config=DWAConfig(comfort_weight=1.0), costmap=CostmapConfig())
    DWAPolicy(config=DWAConfig(comfort_weight=1.0))  # the default costmap is graded


def test_a_persons_cells_can_cost_less_than_a_walls_in_the_navigation_function():
    angles = default_angles()
    walls = np.array([[-2.0, -0.8, 12.0, -0.8], [-2.0, 0.8, 12.0, 0.8]])  # a 1.6 m corridor
    ranges, hit = synthetic_scan(angles, legs(2.5, 0.0, np.pi), walls)  # someone in its middle, facing us
    person = [(np.flatnonzero(hit >= 0), 0.9)]
    goal = np.array([8.0, 0.0])
    cfg = CostmapConfig(comfort="graded")
    costmap = build_costmap(ranges, angles, person, cfg, keep_obstacles=True)
    same, _ = DWAPlanner().navigation_function(costmap, goal)
    np.testing.assert_array_equal(same, DWAPlanner().navigation_function(build_costmap(ranges, angles, person, cfg),
                                                                         goal)[0])  # by default: as before
    cheap, _ = DWAPlanner(DWAConfig(person_blocked_factor=2.0)).navigation_function(costmap, goal)
    assert cheap[25, 25] < same[25, 25] - 1.0  # the way past the person is no longer priced as a wall
    assert np.all(cheap <= same + 1e-9)
    with pytest.raises(ValueError, match="person_blocked_factor"):
        DWAConfig(person_blocked_factor=0.5)


def test_the_way_ahead_is_measured_between_obstacles_and_picks_the_open_settings():
    angles = default_angles()
    corridor = np.array([[-2.0, -1.5, 12.0, -1.5], [-2.0, 1.5, 12.0, 1.5]])  # 3 m wide
    door = np.array([[2.0, -4.0, 2.0, -0.7], [2.0, 0.7, 2.0, 4.0]])  # a wall across the way, 1.4 m open
    policy = make_policy("dwa-proxemo", open_width=2.0, open_hard_radius=0.1)
    goal = np.array([6.0, 0.0])
    for walls, expected in ((corridor, 3.0), (door, 1.4)):
        ranges, hit = synthetic_scan(angles, legs(3.0, 0.8, math.pi), walls)
        person = [(np.flatnonzero(hit >= 0), 0.9)]
        assert policy.passage_width(ranges, angles, person, goal) == pytest.approx(expected, abs=0.1)
        # The person's own beams are not an obstacle: counted, they would narrow the corridor to about 2.3 m.
        assert policy.passage_width(ranges, angles, [], goal) < expected - 0.5 or walls is door
        beams = np.flatnonzero(hit >= 0)
        peds = np.zeros((1, len(PEDESTRIAN_FIELDS)), np.float32)
        peds[0] = pedestrian_row(ranges, angles, beams, np.array([0, 0, 1, 0]), np.eye(4)[0], (3.0, 0.8))
        policy.predict({"lidar": ranges.astype(np.float32), "goal": goal.astype(np.float32),
                        "velocity": np.zeros(2, np.float32), "pedestrians": peds})
        assert policy.open_way == (walls is corridor)
    assert make_policy("dwa-proxemo").open_way is False  # never, by default
    with pytest.raises(ValueError, match="open_width"):
        make_policy("dwa-proxemo", open_width=0.0)


def test_a_persons_cell_costs_at_least_what_the_wall_there_costs():
    from proxemo_sim.policies.dwa import _coarse_factors

    planner = DWAPlanner(DWAConfig(person_blocked_factor=1.0))
    lut = planner._cell_factors(253)
    grid = np.array([[254, 254], [0, 200]], np.uint8)  # a person's lethal cells over a wall's band and free floor
    obstacles = np.array([[200, 0], [0, 200]], np.uint8)
    factor = _coarse_factors(grid, obstacles, lut, 253, 1.0, 1, 2)
    assert factor[0, 0] == lut[200]  # the wall's band stays as dear as with nobody there
    assert factor[0, 1] == 1.0 and factor[1, 1] == lut[200]
    np.testing.assert_array_equal(_coarse_factors(grid, grid, lut, 253, 1.0, 1, 2), lut[grid])  # nobody apart
    # Unset, the person's price follows blocked_factor, whatever it is.
    walls_only = DWAConfig(blocked_factor=10.0)
    assert walls_only.person_factor == 10.0 and not walls_only.prices_people_apart


def test_the_passing_side_makes_the_way_on_an_oncoming_walkers_right_dearer():
    policy = make_policy("dwa-proxemo", pass_side_cost=2.0, pass_lane_width=2.0)
    m, cell, origin = DWAPlanner().wavefront_grid(EMPTY)
    peds = np.zeros((2, len(PEDESTRIAN_FIELDS)))
    peds[0, :4] = [3.0, 0.0, -1.2, 0.0]  # 3 m ahead, walking at the robot
    peds[0, -1] = 1.0
    extra = policy.passing_costs(peds, m, cell, origin)

    def cost_at(costs, x, y):  # the wavefront cell holding robot-frame (x, y)
        return costs[int(round((y - origin) / cell)), int(round((x - origin) / cell))]

    def at(x, y):
        return cost_at(extra, x, y)

    assert at(1.5, 1.0) == pytest.approx(2.0)  # on their right (the robot's left): the full cost
    assert at(1.5, -1.0) == pytest.approx(1.0, abs=0.15)  # 1 m on their left: half of it
    assert at(1.5, -2.6) == 0.0  # beyond the lane width
    assert at(4.5, 1.0) == 0.0 and at(-1.5, 1.0) == 0.0  # behind them, and behind the robot
    behind = peds.copy()
    behind[0, :4] = [-3.0, 0.0, 1.2, 0.0]  # catching up from behind: not coming toward it
    assert policy.passing_costs(behind, m, cell, origin) is None
    aside = peds.copy()
    aside[0, :4] = [3.0, 3.0, -1.2, 0.0]  # walking at 45 degrees to the line to the robot
    side = policy.passing_costs(aside, m, cell, origin)

    assert cost_at(side, 0.0, 3.5) == pytest.approx(2.0)  # on their right, abreast of the robot
    assert cost_at(side, -1.6, 3.5) == 0.0  # more than 1 m past the robot's point of their way
    away = peds.copy()
    away[0, 2] = 1.2  # walking away from the robot
    assert policy.passing_costs(away, m, cell, origin) is None
    far = peds.copy()
    far[0, 0] = 9.0  # beyond pass_range (8 m)
    assert policy.passing_costs(far, m, cell, origin) is None
    invalid = peds.copy()
    invalid[0, -1] = 0.0  # a padding row
    assert policy.passing_costs(invalid, m, cell, origin) is None


def test_with_the_passing_side_the_robot_passes_an_oncoming_walker_on_their_left():
    obs, ranges, angles, beams = angry_observation(group=0)  # 3 m ahead, facing the robot
    obs["pedestrians"][0, 2] = -1.2  # walking at it
    obs["goal"] = np.array([8.0, 0.0], np.float32)
    goal_xy = np.array([8.0, 0.0])
    navs = {}
    for cost in (0.0, 1.5):
        policy = make_policy("dwa-proxemo", pass_side_cost=cost)
        action, _ = policy.predict(obs)
        assert policy.passing == (cost > 0)
        assert (action[1] < 0) == (cost > 0)  # with it, the robot turns right, toward the walker's left
        extra = policy.passing_costs(obs["pedestrians"], *policy.planner.wavefront_grid(policy.last_costmap))
        navs[cost], cell = policy.planner.navigation_function(policy.last_costmap, goal_xy,
                                                             extra if cost > 0 else None)
    m = navs[0.0].shape[0]
    left, right = (m // 2 + int(1.0 / cell), m // 2), (m // 2 - int(1.0 / cell), m // 2)  # 1 m to either side
    assert navs[0.0][left] == pytest.approx(navs[0.0][right], rel=0.05)  # symmetric without it
    assert navs[1.5][left] > navs[1.5][right] + 0.5  # the robot's right is the cheaper way past
    with pytest.raises(ValueError, match="extra_factor"):
        DWAPlanner().navigation_function(EMPTY, goal_xy, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="extra_factor"):
        DWAPlanner().navigation_function(EMPTY, goal_xy, -np.ones((m, m)))
    with pytest.raises(ValueError, match="pass_lane_width"):
        make_policy("dwa-proxemo", pass_lane_width=0.0)
    with pytest.raises(ValueError, match="pass_range"):
        make_policy("dwa-proxemo", pass_range=0.0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        DWAPlanner().navigation_function(EMPTY, goal_xy, np.full((m, m), np.nan))
    with pytest.raises(ValueError, match="pass_side_cost"):
        make_policy("dwa-proxemo", pass_side_cost=-1.0)


def test_the_passing_side_can_be_kept_to_open_ways():
    angles = default_angles()
    door = np.array([[2.0, -4.0, 2.0, -0.7], [2.0, 0.7, 2.0, 4.0]])  # 1.4 m open
    ranges, hit = synthetic_scan(angles, legs(3.0, 0.0, math.pi), door)
    beams = np.flatnonzero(hit >= 0)
    peds = np.zeros((1, len(PEDESTRIAN_FIELDS)), np.float32)
    peds[0] = pedestrian_row(ranges, angles, beams, np.array([0, 0, 1, 0]), np.eye(4)[0], (3.0, 0.0))
    peds[0, 2] = -1.2
    obs = {"lidar": ranges.astype(np.float32), "goal": np.array([6.0, 0.0], np.float32),
           "velocity": np.zeros(2, np.float32), "pedestrians": peds}
    gated = make_policy("dwa-proxemo", pass_side_cost=1.0, pass_min_width=2.0)
    gated.predict(obs)
    person = [(beams, 0.9)]
    assert gated.passage_width(ranges, angles, person, obs["goal"]) == pytest.approx(1.4, abs=0.1)
    assert not gated.passing  # at a door there is no side to choose
    everywhere = make_policy("dwa-proxemo", pass_side_cost=1.0)
    everywhere.predict(obs)
    assert everywhere.passing
    plain = make_policy("dwa", pass_side_cost=1.0)
    plain.predict(obs)
    assert not plain.passing  # plain dwa treats people as any obstacle


def test_a_bold_planner_has_no_passing_side():
    obs, _, _, _ = angry_observation(group=0)
    obs["pedestrians"][0, 2] = -1.2  # walking at the robot, which stands
    obs = {**obs, "velocity": np.zeros(2, np.float32)}
    policy = make_policy("dwa-proxemo", pass_side_cost=1.0, patience=1.0, bold_time=2.0)
    state, flags = None, []
    for _ in range(15):
        _, state = policy.predict(obs, state=state, episode_start=np.zeros(1, bool))
        flags.append((policy.bold, policy.passing))
    assert flags[:10] == [(False, True)] * 10  # 1 s of standing, with the passing side
    assert flags[10:] == [(True, False)] * 5  # then as plain dwa: no comfort spaces, no passing side
