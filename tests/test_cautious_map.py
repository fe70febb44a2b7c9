"""The cautious action maps: a speed cap near lidar points that moved since the agent's last earlier scan."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import proxemo_sim  # noqa: F401
from proxemo_sim.cli import main
from proxemo_sim.rl.actions import (
    CAUTION_MIN_SPEED,
    CAUTION_OFFSET,
    CAUTION_SLOPE,
    ENV_MAX_SPEEDS,
    MappedActions,
    caution_speed,
    map_action,
    moving_distance,
)
from proxemo_sim.rl.agents import load_agent
from proxemo_sim.rl.history import LidarHistory, with_history


@pytest.mark.parametrize("scene", ["Corridor", "Doorway"])
def test_walls_seen_from_a_moving_turning_robot_do_not_count_as_moving(scene):
    # Without compensating the robot's own motion, a wall 1.5 m off seen 0.2 s apart at 2 m/s moves 0.4 m.
    env = LidarHistory(gym.make(f"proxemo_sim/{scene}-v6", num_pedestrians=0), frames=3, stride=2)
    obs, _ = env.reset(seed=1)
    near_walls = 0
    for t in range(40):
        obs, _, terminated, _, _ = env.step(np.array([1.0, 0.3 * math.sin(t / 5)], np.float32))
        if terminated:  # on a wall: the contact's impulse makes the measured velocity no guide to the last 0.2 s
            break
        speed, yaw_rate = (float(x) for x in obs["velocity"])
        assert moving_distance(obs["lidar"], obs["lidar_history"][-1], speed, yaw_rate, 0.2) == math.inf
        near_walls += float(obs["lidar"].min()) < 2.0
        if t > 4:  # and they would without the robot's motion taken out
            assert moving_distance(obs["lidar"], obs["lidar_history"][-1], 0.0, 0.0, 0.2) < math.inf
    assert t > 10 and near_walls > 5


def test_a_person_stepping_toward_a_standing_robot_slows_it():
    angles = np.radians(np.linspace(-135.0, 135.0, 720))
    before = np.full(720, 30.0)
    before[355:365] = 2.0  # a body 2 m ahead ...
    now = np.full(720, 30.0)
    now[355:365] = 1.6  # ... 0.4 m closer 0.2 s later
    d = moving_distance(now, before, 0.0, 0.0, 0.2)
    assert 1.6 < d < 1.8  # from the robot's centre (the lidar sits ahead of it)
    assert caution_speed(now, before, 0.0, 0.0, 0.2) == pytest.approx(CAUTION_SLOPE * (d - CAUTION_OFFSET))
    # the same body standing still, and the robot standing: no cap
    assert moving_distance(before, before, 0.0, 0.0, 0.2) == math.inf
    assert caution_speed(before, before, 0.0, 0.0, 0.2) == ENV_MAX_SPEEDS[0]
    # close in, the cap bottoms out at CAUTION_MIN_SPEED; behind the robot nothing slows it
    close = np.full(720, 30.0)
    close[355:365] = 0.3
    assert caution_speed(close, before, 0.0, 0.0, 0.2) == CAUTION_MIN_SPEED
    behind = np.full(720, 30.0)
    behind[:5] = 1.0  # beams at -135 degrees: behind and to the side
    assert angles[2] < -2.3 and caution_speed(behind, np.full(720, 30.0), 0.0, 0.0, 0.2) == ENV_MAX_SPEEDS[0]


def test_the_cautious_map_caps_the_forward_command_and_needs_the_history_and_its_stride():
    before = np.full(720, 30.0)
    before[355:365] = 2.0
    now = np.full(720, 30.0)
    now[355:365] = 1.2
    obs = {"lidar": now.astype(np.float32), "lidar_history": np.stack([before] * 3).astype(np.float32),
           "velocity": np.zeros(2, np.float32)}
    full = np.array([1.0, 0.2], np.float32)
    capped = map_action("cautious", full, obs, history_stride=2)
    cap = caution_speed(now, before, 0.0, 0.0, 0.2) / ENV_MAX_SPEEDS[0]
    assert capped[0] == pytest.approx(cap) and capped[0] < 1.0 and capped[1] == full[1]
    slow = np.array([-0.9, 0.0], np.float32)  # already under the cap: unchanged
    np.testing.assert_array_equal(map_action("cautious", slow, obs, 2), map_action("forward", slow))
    # behind the shield: the shield's cut of the capped command (the body is 1.2 m ahead)
    shielded = map_action("cautious_shielded", full, obs, 2)
    assert shielded[0] <= capped[0]
    batch = map_action("cautious", np.stack([full, full]), {k: np.stack([v, v]) for k, v in obs.items()}, 2)
    np.testing.assert_array_equal(batch[1], capped)
    with pytest.raises(ValueError, match="needs the lidar history's stride"):
        map_action("cautious", full, obs)
    with pytest.raises(ValueError, match="needs the observation's lidar and lidar_history and velocity"):
        map_action("cautious", full, {"lidar": now})
    with pytest.raises(ValueError, match="needs a lidar history"):
        MappedActions(gym.make("proxemo_sim/SocialNav-v6"), "cautious")
    from proxemo_sim.rl.train import RLTrainConfig

    with pytest.raises(ValueError, match="--action-map cautious reads earlier scans"):
        RLTrainConfig(action_map="cautious").validate()


def test_an_agent_trained_cautious_acts_through_its_history(tmp_path):
    out = tmp_path / "cautious"
    assert main(["train-rl", "--out", str(out), "--env", "proxemo_sim/Crossing-v6", "--timesteps", "256",
                 "--n-steps", "128", "--batch-size", "64", "--eval-every", "0", "--lidar-history", "2",
                 "--lidar-history-stride", "2", "--action-map", "cautious", "--no-progress"]) == 0
    description = json.loads((out / "agent.json").read_text())
    assert description["action_map"] == "cautious"
    agent = load_agent(out)
    env = gym.make("proxemo_sim/Crossing-v6")
    obs, _ = env.reset(seed=4)
    state = None
    for step in range(20):  # the map reads the scans the policy saw
        seen, _ = with_history(obs, agent.history, state, step == 0)
        action, state = agent.predict(obs, state=state, episode_start=step == 0)
        raw = agent.model.predict(seen, deterministic=True)[0]
        np.testing.assert_array_equal(action, map_action("cautious", raw, seen, 2))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    # in training, the wrapper's map: with walkers crossing ahead, full speed is capped at some steps
    wrapped = MappedActions(LidarHistory(gym.make("proxemo_sim/Crossing-v6"), frames=2, stride=2), "cautious",
                            history_stride=2)
    wrapped.reset(seed=4)
    full, capped = np.array([1.0, 0.0], np.float32), 0
    for _ in range(60):
        capped += wrapped.action(full)[0] < 1.0
        if any(wrapped.step(full)[2:4]):
            break
    assert capped > 0
    # without its history the agent cannot run its map: refused at load
    (out / "agent.json").write_text(json.dumps({**description, "lidar_history": None}))
    with pytest.raises(ValueError, match="reads the observation's lidar_history"):
        load_agent(out)
