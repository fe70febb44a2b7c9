"""The Gymnasium environment: API checks, determinism, bad input, rewards, episode ends, rendering."""

import math

import gymnasium as gym
import numpy as np
import pytest

import proxemo_sim  # noqa: F401
from proxemo_sim.envs.social_nav import SocialNavEnv
from proxemo_sim.policies.greedy import GreedyGoalPolicy

ENV_ID = "proxemo_sim/SocialNav-v1"


def test_gymnasium_and_sb3_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_registered_with_a_time_limit():
    spec = gym.spec(ENV_ID)
    assert spec.max_episode_steps == 600
    assert isinstance(spec.entry_point, str)


def _rollout(seed, actions):
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append({**obs, "reward": np.array([r])})
        if term or trunc:
            break
    env.close()
    return out


def test_same_seed_and_actions_give_identical_observations():
    actions = np.random.default_rng(3).uniform(-1, 1, (25, 2)).astype(np.float32)
    a, b = _rollout(7, actions), _rollout(7, actions)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for key in x:
            assert np.array_equal(x[key], y[key]), key
    c = _rollout(8, actions)
    assert not np.array_equal(a[0]["lidar"], c[0]["lidar"])


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [0.1, 0.2, 0.3]])
def test_nan_inf_or_misshapen_actions_are_refused_before_the_sim_moves(bad):
    env = SocialNavEnv()
    env.reset(seed=0)
    qpos = env.world.data.qpos.copy()
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad))
    assert np.array_equal(env.world.data.qpos, qpos)
    env.step(np.zeros(2))  # still usable


def test_out_of_range_actions_are_clipped():
    a, b = SocialNavEnv(), SocialNavEnv()
    a.reset(seed=1)
    b.reset(seed=1)
    oa = a.step(np.array([5.0, -7.0]))[0]
    ob = b.step(np.array([1.0, -1.0]))[0]
    assert np.array_equal(oa["lidar"], ob["lidar"]) and np.array_equal(oa["velocity"], ob["velocity"])


def test_reward_is_the_sum_of_named_terms():
    env = SocialNavEnv()
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, reward, *_, info = env.step(np.array([0.3, 0.0]))
        assert set(info["reward_terms"]) == {"progress", "goal", "collision", "time", "comfort", "discomfort"}
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert info["reward_progress"] == info["reward_terms"]["progress"]


def test_driving_into_a_wall_terminates_as_a_collision():
    env = SocialNavEnv(num_pedestrians=0)
    env.reset(seed=0)
    # Turn to face the nearest wall (-x), then drive at it.
    for _ in range(300):
        x, y, yaw = env.world.robot.pose2d(env.world.data)
        err = np.arctan2(np.sin(np.pi - yaw), np.cos(np.pi - yaw))
        action = np.array([0.5 if abs(err) < 0.3 else 0.0, np.clip(2 * err, -1, 1)])
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated:
            break
    assert terminated and info["collision"] and info["collided_with"] == "wall"
    assert not info["is_success"]
    assert info["reward_collision"] == env.reward_weights["collision"]


def test_greedy_policy_reaches_the_goal_in_an_empty_room():
    env = gym.make(ENV_ID, num_pedestrians=0)
    policy = GreedyGoalPolicy()
    obs, _ = env.reset(seed=4)
    for _ in range(600):
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        if terminated or truncated:
            break
    assert info["is_success"] and terminated and not truncated
    assert info["distance_to_goal"] <= 0.3


def test_wrong_kwargs_and_scenarios_get_clear_errors():
    with pytest.raises(TypeError, match="unknown argument.*lidar_beamz.*accepted arguments:.*lidar_beams"):
        gym.make(ENV_ID, lidar_beamz=10)
    with pytest.raises(ValueError, match="unknown scenario 'atlantis'"):
        gym.make(ENV_ID, scenario="atlantis")
    with pytest.raises(ValueError, match="render_mode"):
        SocialNavEnv(render_mode="human")
    with pytest.raises(ValueError, match="max_linear_speed"):
        SocialNavEnv(max_linear_speed=3.0)


@pytest.mark.parametrize("camera", ["top_down", "robot_camera"])
def test_rgb_array_rendering(camera):
    env = gym.make(ENV_ID, render_mode="rgb_array", render_camera=camera, render_width=160, render_height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    env.close()


def test_a_blown_up_simulation_ends_the_episode_with_a_flag_and_reset_is_clean(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working directory
    env = SocialNavEnv()
    first, _ = env.reset(seed=5)
    d = env.world.data
    d.qvel[:] = 1e20  # an impossible state: MuJoCo flags bad accelerations
    d.qpos[2] = np.nan
    obs, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and info["physics_fault"] and not info["is_success"]
    assert env.observation_space.contains(obs) and np.isfinite(reward)
    again, _ = env.reset(seed=5)
    for key in first:
        assert np.array_equal(first[key], again[key]), key
    obs, *_ , info = env.step(np.zeros(2))
    assert not info["physics_fault"]


@pytest.mark.parametrize("kwargs, message", [
    ({"lidar_beams": 10**9}, "lidar_beams must be an integer in"),
    ({"num_pedestrians": 10**6}, "num_pedestrians must be an integer in"),
    ({"max_tracked": 10**7, "observations": ("lidar", "pedestrians")}, "max_tracked must be an integer in"),
    ({"render_width": 10**6}, "render_width must be an integer from 16 to 8192"),
    ({"costmap_resolution": 1e-6, "observations": ("lidar", "costmap")}, "cells a side"),
    ({"control_period": 1e6, "physics_timestep": 1.0}, "physics_timestep must be from 0.0001 to 0.02"),
    ({"physics_timestep": 1e-7}, "physics_timestep must be from 0.0001 to 0.02"),
    ({"control_period": 5.0}, "control_period must be at most 1.0"),
])
def test_huge_sizes_are_refused_before_anything_is_allocated(kwargs, message):
    # Agent folders and configs hand these arguments in from files: bounded, not just positive.
    with pytest.raises(ValueError, match=message):
        gym.make("proxemo_sim/SocialNav-v1", **kwargs)


def test_v3_reward_has_social_terms_that_sum_to_the_reward_and_turn_off():
    import math

    from proxemo_sim.sim.world import PEDESTRIAN_RADIUS

    env = gym.make("proxemo_sim/SocialNav-v3", num_pedestrians=10)
    env.reset(seed=3)
    seen_comfort = False
    for _ in range(120):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        terms = info["reward_terms"]
        assert set(terms) == {"progress", "goal", "collision", "time", "comfort", "discomfort"}
        assert reward == pytest.approx(sum(terms.values()))
        depth = np.maximum(info["true_comfort"] - (info["clearances"] + PEDESTRIAN_RADIUS), 0.0).sum()
        assert terms["comfort"] == pytest.approx(-1.0 * depth) and info["reward_comfort"] == terms["comfort"]
        gap = max(0.2 - info["pedestrian_clearance"], 0.0) if math.isfinite(info["pedestrian_clearance"]) else 0.0
        assert terms["discomfort"] == pytest.approx(-0.5 * gap * 0.1)
        seen_comfort |= terms["comfort"] < 0
        if terminated or truncated:
            env.reset(seed=4)
    assert seen_comfort  # driving straight through the hall enters someone's space
    off = gym.make("proxemo_sim/SocialNav-v3", num_pedestrians=4, comfort_reward=0.0, discomfort_reward=0.0)
    off.reset(seed=0)
    assert set(off.step(np.zeros(2, np.float32))[4]["reward_terms"]) == {"progress", "goal", "collision", "time"}
    old = gym.make("proxemo_sim/SocialNav-v2", num_pedestrians=4)
    old.reset(seed=0)
    info = old.step(np.zeros(2, np.float32))[4]
    assert set(info["reward_terms"]) == {"progress", "goal", "collision", "time"} and "collision_cause" not in info
    with pytest.raises(ValueError, match="comfort_reward"):
        gym.make("proxemo_sim/SocialNav-v3", comfort_reward=float("nan"))
    with pytest.raises(ValueError, match="discomfort_distance"):
        gym.make("proxemo_sim/SocialNav-v3", discomfort_distance=-1.0)


def test_a_contact_is_the_robots_doing_only_when_it_moved_toward_the_person():
    env = gym.make("proxemo_sim/SocialNav-v3", num_pedestrians=3).unwrapped
    env.reset(seed=0)
    px, py = env.world.crowd.positions[0]
    env.world.robot_state[:2] = (px - 0.5, py)  # the person 0.5 m east of the robot
    assert env.collision_cause("pedestrian", 0, 0.0, (1.0, 0.0, 0.0)) == "robot"  # driving east, at them
    assert env.collision_cause("pedestrian", 0, 0.0, (0.05, 0.0, 0.0)) == "pedestrian"  # creeping
    assert env.collision_cause("pedestrian", 0, 0.0, (-1.0, 0.0, 0.0)) == "pedestrian"  # backing away
    assert env.collision_cause("pedestrian", 0, math.pi / 2, (1.0, 0.0, 0.0)) == "pedestrian"  # driving north
    assert env.collision_cause("pedestrian", 0, math.pi / 2, (0.0, -1.0, 0.0)) == "robot"  # sliding east
    assert env.collision_cause("wall", -1, 0.0, (0.0, 0.0, 0.0)) == "robot"


def test_collision_rates_are_split_by_cause():
    from proxemo_sim.eval.metrics import EpisodeLog, aggregate

    episodes = []
    for cause in ("robot", "pedestrian", "pedestrian", None):
        log = EpisodeLog(dt=0.1)
        info = {"robot_pose": np.zeros(3), "goal_position": np.ones(2)}
        log.start(info)
        log.step({**info, "collision": cause is not None, "collision_cause": cause}, True, False)
        episodes.append(log.metrics())
    assert [e["collision_robot"] for e in episodes] == [1.0, 0.0, 0.0, 0.0]
    figures = aggregate(episodes)
    assert figures["collision_robot_rate"]["mean"] == 0.25 and figures["collision_pedestrian_rate"]["mean"] == 0.5
    unknown = EpisodeLog(dt=0.1)
    unknown.start(info)
    unknown.step({**info, "collision": True}, True, False)  # v0-v2: no attribution
    assert np.isnan(unknown.metrics()["collision_robot"])
    assert "collision_robot_rate" not in aggregate([unknown.metrics()])


def test_a_failed_reset_leaves_a_clear_error_not_a_broken_step():
    from proxemo_sim.sim.placement import PlacementError

    env = gym.make("proxemo_sim/AngryApproach-v6", num_pedestrians=10).unwrapped  # its start region holds one
    with pytest.raises(PlacementError, match="could not place a pedestrian"):
        env.reset(seed=0)
    with pytest.raises(RuntimeError, match="call reset\\(\\) first"):
        env.step(np.zeros(2, np.float32))
