"""Earlier lidar scans (rl/history.py): the right scans, the same in training's wrapper and a saved agent's state."""

import json

import gymnasium as gym
import numpy as np
import pytest

from proxemo_sim.cli import main
from proxemo_sim.eval.runner import run_episode
from proxemo_sim.rl.agents import load_agent
from proxemo_sim.rl.history import HISTORY_KEY, LidarHistory, ScanHistory, with_history


def test_the_history_holds_the_scans_stride_steps_apart_oldest_first():
    history = ScanHistory(frames=3, stride=2)
    buffer = None
    seen = []
    for t in range(10):
        earlier, buffer = history.observe(buffer, np.full((1, 4), t, dtype=np.float32))
        seen.append(earlier[0, :, 0])
    # at step t: steps t-6, t-4, t-2, each clamped to the first scan (step 0) before the episode began
    for t, rows in enumerate(seen):
        assert rows.tolist() == [max(t - 6, 0), max(t - 4, 0), max(t - 2, 0)]
    # a row that starts an episode forgets what came before; the others go on
    two = np.stack([buffer[0], buffer[0]])
    earlier, _ = history.observe(two, np.full((2, 4), 99, dtype=np.float32), starts=np.array([True, False]))
    assert earlier[0, :, 0].tolist() == [99, 99, 99] and earlier[1, :, 0].tolist() == [4, 6, 8]


def test_bad_histories_are_named():
    for frames, stride in ((0, 1), (2, 0), (17, 1), (2, 51), (2.0, 1)):
        with pytest.raises(ValueError, match="must be an integer"):
            ScanHistory(frames, stride)
    with pytest.raises(ValueError, match="expected"):
        ScanHistory(2, 1).observe(np.zeros((1, 5, 4)), np.zeros((1, 4)))


def test_the_wrapper_and_a_saved_agents_state_see_the_same_scans():
    # Training sees the wrapper's observations, evaluation the agent's own: over an episode and into the next
    # they must be equal, so that a saved agent acts as it was trained.
    env = LidarHistory(gym.make("proxemo_sim/SocialNav-v6"), frames=2, stride=3)
    raw_env = gym.make("proxemo_sim/SocialNav-v6")
    assert env.observation_space[HISTORY_KEY].shape == (2, 720)
    history = ScanHistory(2, 3)
    state = None
    for seed in (4, 5):
        obs, _ = env.reset(seed=seed)
        raw, _ = raw_env.reset(seed=seed)
        start = True
        for step in range(12):
            seen, state = with_history(raw, history, state, start)
            start = False
            assert np.array_equal(seen[HISTORY_KEY], obs[HISTORY_KEY]) and np.array_equal(seen["lidar"], obs["lidar"])
            assert env.observation_space.contains(obs)
            if step == 11:
                break
            action = np.array([0.6, 0.2 * np.sin(step)], dtype=np.float32)
            obs = env.step(action)[0]
            raw = raw_env.step(action)[0]
        assert not np.array_equal(obs[HISTORY_KEY][0], obs[HISTORY_KEY][1])  # the robot moved: the scans differ


def test_an_agent_trained_with_a_history_saves_loads_and_evaluates(tmp_path):
    out = tmp_path / "hist"
    assert main(["train-rl", "--out", str(out), "--timesteps", "256", "--n-steps", "128", "--batch-size", "64",
                 "--eval-every", "128", "--eval-episodes", "1", "--lidar-history", "2", "--lidar-history-stride", "2",
                 "--no-progress"]) == 0
    description = json.loads((out / "agent.json").read_text())
    assert description["lidar_history"] == {"frames": 2, "stride": 2}
    agent = load_agent(out)
    assert agent.model.observation_space[HISTORY_KEY].shape == (2, 720)
    env = gym.make("proxemo_sim/SocialNav-v6")
    obs, _ = env.reset(seed=0)
    action, state = agent.predict(obs)
    assert action.shape == (2,) and state.shape == (1, 4, 720)
    # the state passed back is the past the policy reads
    other, _ = agent.predict(obs, state=np.zeros_like(state), episode_start=False)
    raw = agent.model.predict({**obs, HISTORY_KEY: np.zeros((2, 720), np.float32)}, deterministic=True)[0]
    from proxemo_sim.rl.actions import map_action

    assert np.allclose(other, map_action("forward", raw))
    assert run_episode(str(out), "proxemo_sim/Corridor-v6", seed=3)["path_length"] > 0
    description["lidar_history"] = {"frames": 40, "stride": 1}
    (out / "agent.json").write_text(json.dumps(description))
    with pytest.raises(ValueError, match="frames must be an integer from 1 to 16"):
        load_agent(out)


def test_a_vector_of_envs_with_auto_reset_sees_what_the_agents_state_gives():
    # SB3's vectorised envs reset an env that ends at once; predict then gets episode_start = done for that row.
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make(wrapped: bool):
        def build():
            env = gym.make("proxemo_sim/SocialNav-v6", max_episode_steps=4)
            return LidarHistory(env, frames=2, stride=1) if wrapped else env
        return build

    wrapped, raw = DummyVecEnv([make(True)] * 2), DummyVecEnv([make(False)] * 2)
    wrapped.seed(3)
    raw.seed(3)
    seen, obs = wrapped.reset(), raw.reset()
    history, state, starts = ScanHistory(2, 1), None, np.ones(2, dtype=bool)
    actions = np.array([[0.8, 0.3], [0.5, -0.4]], np.float32)
    for _ in range(9):  # across two auto-resets of each env
        mine, state = with_history(obs, history, state, starts)
        assert np.array_equal(mine[HISTORY_KEY], seen[HISTORY_KEY])
        seen = wrapped.step(actions)[0]
        obs, _, starts, _ = raw.step(actions)


def test_the_shipped_history_agent_acts_on_its_earlier_scans():
    agent = load_agent("policies/ppo_mixed_history")
    env = gym.make("proxemo_sim/Crossing-v6")
    obs, _ = env.reset(seed=20003)
    state, changed = None, 0
    for step in range(30):
        action, state = agent.predict(obs, state=state, episode_start=step == 0)
        forgetful, _ = agent.predict(obs, state=None)  # the same scan, as if the scene had stood still
        changed += not np.allclose(action, forgetful, atol=1e-3)
        obs = env.step(action)[0]
    assert changed >= 10  # with people moving, what it remembers changes what it does


def test_an_agent_whose_observation_lacks_what_it_reads_is_refused_at_load(tmp_path):
    import shutil

    folder = tmp_path / "agent"
    shutil.copytree("policies/ppo_mixed_history", folder)
    description = json.loads((folder / "agent.json").read_text())
    (folder / "agent.json").write_text(json.dumps({**description, "action_map": "shielded_braking",
                                                   "env_kwargs": {"observations": ["lidar", "goal"]}}))
    with pytest.raises(ValueError, match="reads the observation's velocity"):
        load_agent(folder)
    with pytest.raises(ValueError, match="--lidar-history-stride needs --lidar-history"):
        from proxemo_sim.rl.train import RLTrainConfig

        RLTrainConfig(lidar_history_stride=2).validate()
