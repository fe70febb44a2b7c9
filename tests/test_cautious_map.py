"""The cautious action maps: a speed cap near lidar points that moved over the last steps of the agent's history."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import proxemo_sim  # noqa: F401
from proxemo_sim.cli import main
from proxemo_sim.rl.actions import (
    CAUTION_GAP_STEPS,
    CAUTION_MIN_SPEED,
    CAUTION_OFFSET,
    CAUTION_SLOPE,
    ENV_MAX_SPEEDS,
    MappedActions,
    caution_speed,
    map_action,
    motion_since,
    moving_distance,
)
from proxemo_sim.rl.agents import load_agent
from proxemo_sim.rl.history import LidarHistory, ScanHistory, with_history

BEAMS = 720


def rows(*scans, velocity=(0.0, 0.0)):
    """A recent-scans buffer (len(scans), beams + 2), oldest first, every step at ``velocity``."""
    return np.array([np.concatenate([scan, velocity]) for scan in scans], dtype=np.float64)


def scan_with(beams: slice, distance: float) -> np.ndarray:
    scan = np.full(BEAMS, 30.0)
    scan[beams] = distance
    return scan


def test_the_motion_between_scans_is_integrated_step_by_step():
    assert motion_since(np.array([[1.0, 0.0]] * 3)) == pytest.approx((0.2, 0.0, 0.0))
    x, y, yaw = motion_since(np.array([[1.0, 2.0]] * 3))  # an arc of radius 0.5 m through 0.4 rad
    assert (x, y, yaw) == pytest.approx((0.5 * math.sin(0.4), 0.5 * (1 - math.cos(0.4)), 0.4))
    # each step at the mean of the speeds at its ends: from rest to 2 m/s over one step covers 0.1 m
    assert motion_since(np.array([[0.0, 0.0], [2.0, 0.0]]))[0] == pytest.approx(0.1)


@pytest.mark.parametrize("scene,seed", [("Corridor", 1), ("Doorway", 2), ("ShoppingStreet", 2)])
def test_walls_seen_from_a_moving_turning_robot_do_not_slow_it(scene, seed):
    # Forward speeds 0-2 m/s and turn commands that change every other step, as a policy's do. Without the motion
    # taken out, a wall 1.5 m away seen 0.2 s apart at 2 m/s moves 0.4 m; a door's jamb comes into view.
    env = LidarHistory(gym.make(f"proxemo_sim/{scene}-v6", num_pedestrians=0), frames=3, stride=2, motion=True)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    capped = steps = 0
    still_capped = 0
    for t in range(120):
        if t % 2 == 0:
            action = np.array([rng.choice([0.0, 0.5, 1.0]), rng.choice([-1.0, -0.3, 0.0, 0.3, 1.0])], np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:  # on a wall: the contact's impulse is in no velocity
            break
        recent = env.recent[0].astype(np.float64)
        capped += caution_speed(recent) < ENV_MAX_SPEEDS[0]
        standing = recent.copy()
        standing[:, -2:] = 0.0  # the same scans, the robot's motion left out
        still_capped += moving_distance(standing) < math.inf
        steps += 1
    assert steps >= 15
    assert capped <= 0.02 * steps
    assert still_capped >= 3  # and the test would see walls move if the motion were not taken out


def test_a_person_stepping_toward_a_standing_robot_slows_it():
    empty = np.full(BEAMS, 30.0)
    wall = scan_with(slice(340, 380), 3.0)  # a wall 3 m ahead, beyond the cap's range
    before = wall.copy()
    before[355:365] = 2.0  # a body 2 m ahead ...
    now = wall.copy()
    now[355:365] = 1.6  # ... 0.4 m closer 0.2 s later
    recent = rows(before, before, now)
    d = moving_distance(recent)
    assert 1.6 < d < 1.8  # from the robot's centre (the lidar sits 0.12 m ahead of it)
    assert caution_speed(recent) == pytest.approx(CAUTION_SLOPE * (d - CAUTION_OFFSET))
    assert moving_distance(rows(now, now, now)) == math.inf  # standing there: no cap
    # stepping away: where the body is now was the body then, not seen through
    assert moving_distance(rows(now, now, before)) == math.inf
    # close in, the cap bottoms out at CAUTION_MIN_SPEED
    assert caution_speed(rows(before, before, scan_with(slice(355, 365), 0.3))) == CAUTION_MIN_SPEED
    # something behind the robot's side does not slow it (beams at -135 degrees)
    assert caution_speed(rows(empty, empty, scan_with(slice(0, 5), 1.0))) == ENV_MAX_SPEEDS[0]
    # a surface that comes into view from behind a nearer one (a jamb edge-on, then face-on) was hidden, not seen
    # through: it is not moving
    hidden = scan_with(slice(350, 370), 1.0)
    shown = hidden.copy()
    shown[360:370] = 1.8  # the near part has gone from these beams; behind it, 1.8 m, is what it hid
    assert moving_distance(rows(hidden, hidden, shown)) == math.inf
    # the robot drove 0.4 m toward a fixed wall: with its motion, not moving; as if it had stood, the wall came
    near = scan_with(slice(340, 380), 1.6)
    assert moving_distance(rows(scan_with(slice(340, 380), 2.0), wall, near, velocity=(2.0, 0.0))) == math.inf


def test_the_cautious_map_caps_the_forward_command_and_checks_its_input():
    before = scan_with(slice(355, 365), 2.0)
    now = scan_with(slice(355, 365), 0.5)
    recent = rows(before, before, now).astype(np.float32)
    obs = {"lidar": now.astype(np.float32), "velocity": np.zeros(2, np.float32)}
    full = np.array([1.0, 0.2], np.float32)
    capped = map_action("cautious", full, obs, recent)
    cap = caution_speed(recent.astype(np.float64)) / ENV_MAX_SPEEDS[0]
    assert capped[0] == pytest.approx(cap) == CAUTION_MIN_SPEED / ENV_MAX_SPEEDS[0] and capped[1] == full[1]
    slow = np.array([-0.9, 0.0], np.float32)  # already under the cap: unchanged
    np.testing.assert_array_equal(map_action("cautious", slow, obs, recent), map_action("forward", slow))
    # behind the shield, the capped command (0.5 m/s) is cut further: the body, 0.62 m ahead, is in its arc
    shielded = map_action("cautious_shielded", full, obs, recent)
    assert shielded[0] < capped[0]
    # batched: each row with its own scans (the second one static: no cap)
    calm = rows(now, now, now).astype(np.float32)
    batch = map_action("cautious", np.stack([full, full]), {k: np.stack([v, v]) for k, v in obs.items()},
                       np.stack([recent, calm]))
    np.testing.assert_array_equal(batch[0], capped)
    assert batch[1][0] == map_action("forward", full)[0]
    with pytest.raises(ValueError, match="needs the agent's recent scans"):
        map_action("cautious", full, obs)
    with pytest.raises(ValueError, match="needs recent scans of shape"):
        map_action("cautious", full, obs, recent[:, :-2])  # no motion columns
    with pytest.raises(ValueError, match="needs recent scans of shape"):
        map_action("cautious", np.stack([full, full]), {k: np.stack([v, v]) for k, v in obs.items()}, recent)
    with pytest.raises(ValueError, match="needs recent scans of shape"):
        map_action("cautious", full, obs, recent[-CAUTION_GAP_STEPS:])
    with pytest.raises(ValueError, match="one finite velocity"):
        map_action("cautious", full, {**obs, "velocity": np.array([np.nan, 0.0], np.float32)}, recent)
    with pytest.raises(ValueError, match="needs the observation's lidar and velocity"):
        map_action("cautious", full, {"lidar": now}, recent)
    with pytest.raises(ValueError, match="LidarHistory with motion"):
        MappedActions(gym.make("proxemo_sim/SocialNav-v6"), "cautious")
    with pytest.raises(ValueError, match="LidarHistory with motion"):
        MappedActions(LidarHistory(gym.make("proxemo_sim/SocialNav-v6"), 3, 2), "cautious")
    with pytest.raises(ValueError, match="control steps of 0.1 s; this environment steps every 0.05 s"):
        MappedActions(LidarHistory(gym.make("proxemo_sim/SocialNav-v6", control_period=0.05), 3, 2, motion=True),
                      "cautious")
    from proxemo_sim.rl.train import RLTrainConfig

    with pytest.raises(ValueError, match="--action-map cautious compares scans 2 steps apart"):
        RLTrainConfig(action_map="cautious").validate()
    with pytest.raises(ValueError, match="--action-map cautious compares scans 2 steps apart"):
        RLTrainConfig(action_map="cautious", lidar_history=2, lidar_history_stride=1).validate()


def test_the_history_with_motion_keeps_velocities_beside_the_scans_and_hides_them_from_the_policy():
    history = ScanHistory(2, 2, motion=True)
    scans, velocity = np.arange(2 * BEAMS, dtype=np.float32).reshape(2, BEAMS), np.ones((2, 2), np.float32)
    earlier, buffer = history.observe(None, scans, velocities=velocity)
    assert earlier.shape == (2, 2, BEAMS) and buffer.shape == (2, 4, BEAMS + 2)
    np.testing.assert_array_equal(buffer[:, -1, -2:], velocity)
    with pytest.raises(ValueError, match="needs the velocity observation"):
        history.observe(buffer, scans)
    # without motion the buffer is the scans alone, as before
    assert ScanHistory(2, 2).observe(None, scans)[1].shape == (2, 4, BEAMS)
    assert ScanHistory(2, 2).description() == {"frames": 2, "stride": 2}
    assert history.description() == {"frames": 2, "stride": 2, "motion": True}


def test_an_agent_trained_cautious_acts_through_its_history(tmp_path):
    out = tmp_path / "cautious"
    assert main(["train-rl", "--out", str(out), "--env", "proxemo_sim/Crossing-v6", "--timesteps", "256",
                 "--n-steps", "128", "--batch-size", "64", "--eval-every", "0", "--lidar-history", "2",
                 "--lidar-history-stride", "2", "--action-map", "cautious", "--no-progress"]) == 0
    description = json.loads((out / "agent.json").read_text())
    assert description["action_map"] == "cautious"
    assert description["lidar_history"] == {"frames": 2, "stride": 2, "motion": True}
    agent = load_agent(out)
    assert agent.model.observation_space["lidar_history"].shape == (2, BEAMS)  # the policy sees the scans only
    env = gym.make("proxemo_sim/Crossing-v6")
    obs, _ = env.reset(seed=4)
    state = None
    for step in range(20):  # the map reads the buffer the agent keeps, the policy the scans in it
        seen, after = with_history(obs, agent.history, state, step == 0)
        action, state = agent.predict(obs, state=state, episode_start=step == 0)
        assert state.shape == (1, 4, BEAMS + 2)
        # the map reads the buffer after this observation: its last row is this step's scan and velocity
        np.testing.assert_array_equal(after[0, -1], np.concatenate([obs["lidar"], obs["velocity"]]))
        np.testing.assert_array_equal(state, after)
        raw = agent.model.predict({k: seen[k] for k in agent.model.observation_space.spaces}, deterministic=True)[0]
        np.testing.assert_array_equal(action, map_action("cautious", raw, seen, after[0]))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    # in training, the wrapper's map: with walkers crossing ahead, full speed is capped at some steps, and the
    # wrapper and an agent's state hold the same buffer
    wrapped = MappedActions(LidarHistory(gym.make("proxemo_sim/Crossing-v6"), frames=2, stride=2, motion=True),
                            "cautious")
    obs, _ = wrapped.reset(seed=4)
    full, capped = np.array([1.0, 0.0], np.float32), 0
    mine = with_history({k: obs[k] for k in ("lidar", "velocity")}, agent.history, None, True)[1]
    for _ in range(60):
        np.testing.assert_array_equal(wrapped.env.recent, mine)
        capped += wrapped.action(full)[0] < 1.0
        obs, _, terminated, truncated, _ = wrapped.step(full)
        if terminated or truncated:
            break
        mine = with_history({k: obs[k] for k in ("lidar", "velocity")}, agent.history, mine, False)[1]
    assert capped > 0
    # without the motion in its history the agent cannot run its map: refused at load
    (out / "agent.json").write_text(json.dumps({**description, "lidar_history": {"frames": 2, "stride": 2}}))
    with pytest.raises(ValueError, match='needs a lidar_history with "motion": true'):
        load_agent(out)


def test_a_history_agent_can_start_a_cautious_run_and_a_bad_motion_agent_is_refused(tmp_path):
    # the motion beside the scans is the map's, not the policy's: ppo_mixed_history's weights start a cautious run
    out = tmp_path / "fine"
    assert main(["train-rl", "--out", str(out), "--env", "proxemo_sim/Mixed-v5", "--timesteps", "128", "--n-envs",
                 "1", "--n-steps", "128", "--batch-size", "64", "--eval-every", "0", "--extractor", "social",
                 "--net-arch", "256", "256", "--lidar-history", "3", "--lidar-history-stride", "2", "--action-map",
                 "cautious", "--init-from", "policies/ppo_mixed_history", "--no-progress"]) == 0
    import shutil

    folder = tmp_path / "agent"
    shutil.copytree("policies/ppo_mixed_cautious", folder)
    description = json.loads((folder / "agent.json").read_text())
    (folder / "agent.json").write_text(json.dumps({**description, "env_kwargs": {"observations": ["lidar", "goal"]}}))
    with pytest.raises(ValueError, match=r"agent.json: its action map 'cautious_shielded' or lidar history reads the "
                                         r"observation's velocity"):
        load_agent(folder)
