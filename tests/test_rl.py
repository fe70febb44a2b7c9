"""train-rl: a short run writes a safe agent folder that loads, predicts and evaluates; same seed, same weights."""

import json

import gymnasium as gym
import numpy as np
import pytest
from safetensors.numpy import load_file

from proxemo_sim.cli import main
from proxemo_sim.eval.runner import run_episode
from proxemo_sim.rl.agents import load_agent

SHORT = ["--timesteps", "256", "--n-steps", "128", "--batch-size", "64", "--eval-every", "128",
         "--eval-episodes", "1", "--no-progress"]


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    assert main(["train-rl", "--algo", "ppo", "--out", str(out), *SHORT]) == 0
    return out


def test_the_run_folder_is_complete_and_safe(ppo_run):
    assert {p.name for p in ppo_run.iterdir()} >= {"agent.json", "policy.safetensors", "config.json",
                                                   "evaluations.npz"}
    record = json.loads((ppo_run / "config.json").read_text())
    assert record["config"]["timesteps"] == 256 and record["git_revision"] and record["packages"]["torch"]
    assert record["evaluations"] and record["evaluations"][0]["success_rate"] is not None
    assert not list(ppo_run.glob("*.zip"))  # nothing pickled
    # each evaluation leaves the latest and the best policy behind, loadable on their own
    for snapshot in ("latest", "best"):
        assert json.loads((ppo_run / snapshot / "agent.json").read_text())["snapshot_timesteps"] >= 128
        load_agent(ppo_run / snapshot)


def test_the_agent_loads_predicts_and_evaluates(ppo_run):
    agent = load_agent(ppo_run)
    env = gym.make("proxemo_sim/SocialNav-v1", **agent.env_kwargs)
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0 + 1e-6)
    result = run_episode(str(ppo_run), "proxemo_sim/Plaza-v1", seed=1)
    assert result["seed"] == 1 and result["path_length"] >= 0


def test_an_existing_agent_is_not_overwritten(ppo_run, capsys):
    from proxemo_sim.cli import main as cli

    before = (ppo_run / "policy.safetensors").read_bytes()
    assert cli(["train-rl", "--algo", "ppo", "--out", str(ppo_run), *SHORT]) == 2
    assert "already holds an agent" in capsys.readouterr().err
    assert (ppo_run / "policy.safetensors").read_bytes() == before


def test_same_seed_same_weights(ppo_run, tmp_path):
    again = tmp_path / "again"
    assert main(["train-rl", "--algo", "ppo", "--out", str(again), *SHORT]) == 0
    a, b = load_file(str(ppo_run / "policy.safetensors")), load_file(str(again / "policy.safetensors"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_a_resumed_run_continues_bit_for_bit(tmp_path, capsys):
    """512 steps in one go against 256 steps, then --resume to 512: the same weights, the same evaluations."""
    run = ["--timesteps", "512", "--n-steps", "64", "--batch-size", "64", "--n-epochs", "2", "--eval-every", "128",
           "--eval-episodes", "1", "--checkpoint-every", "128", "--no-progress"]
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert main(["train-rl", "--out", str(straight), *run]) == 0
    first = [*run]
    first[1] = "256"
    assert main(["train-rl", "--out", str(split), *first]) == 0
    assert json.loads((split / "config.json").read_text())["config"]["timesteps"] == 256
    assert main(["train-rl", "--out", str(split), *first]) == 2  # a run is there: --resume or --overwrite
    assert "--resume" in capsys.readouterr().err
    assert main(["train-rl", "--out", str(split), *run, "--resume"]) == 0
    a, b = load_file(str(straight / "policy.safetensors")), load_file(str(split / "policy.safetensors"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    ra, rb = (json.loads((d / "config.json").read_text()) for d in (straight, split))
    assert ra["evaluations"] == rb["evaluations"] and len(ra["evaluations"]) == 4
    assert rb["resumed_from"] == 256 and rb["stopped"] == "done"
    # Ctrl-C in the middle of the third update: the checkpoint at 128 steps stays, the record says so, and the
    # resumed run still ends with the uninterrupted run's weights.
    from stable_baselines3 import PPO

    calls = {"n": 0}
    original = PPO.train

    def interrupted_train(self):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return original(self)

    broken = tmp_path / "interrupted"
    PPO.train = interrupted_train
    try:
        assert main(["train-rl", "--out", str(broken), *run]) == 130
    finally:
        PPO.train = original
    record = json.loads((broken / "config.json").read_text())
    assert record["stopped"] == "interrupted" and record["checkpoint_timesteps"] == 128
    assert not (broken / "agent.json").exists() and "interrupted" in capsys.readouterr().err
    assert main(["train-rl", "--out", str(broken), *run, "--resume"]) == 0
    c = load_file(str(broken / "policy.safetensors"))
    assert all(np.array_equal(a[k], c[k]) for k in a)
    # What a resumed run may not change, it may not.
    assert main(["train-rl", "--out", str(split), *run, "--resume", "--learning-rate", "0.001"]) == 2
    assert "learning_rate" in capsys.readouterr().err
    assert main(["train-rl", "--out", str(tmp_path / "none"), *run, "--resume"]) == 2
    assert "no checkpoint.safetensors" in capsys.readouterr().err


def test_sac_trains_and_resumes_bit_for_bit(tmp_path, capsys):
    """SAC, 2 envs, 240 steps in one go against 120 then --resume: the same networks (actor, critics and their
    targets), the same evaluations; the checkpoint carries the replay buffer and three optimizers."""
    run = ["--algo", "sac", "--n-envs", "2", "--timesteps", "240", "--batch-size", "32", "--eval-every", "80",
           "--eval-episodes", "1", "--checkpoint-every", "60", "--no-progress"]
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert main(["train-rl", "--out", str(straight), *run]) == 0
    load_agent(straight)
    first = [*run]
    first[first.index("240")] = "120"
    assert main(["train-rl", "--out", str(split), *first]) == 0
    saved = load_file(str(split / "checkpoint.safetensors"))
    assert {"actor_optim", "critic_optim", "ent_coef_optim"} <= {k.split(".")[0] for k in saved}
    assert saved["replay.actions"].shape[0] == 60  # 120 transitions, 2 per buffer row
    assert main(["train-rl", "--out", str(split), *run, "--resume"]) == 0
    a, b = load_file(str(straight / "policy.safetensors")), load_file(str(split / "policy.safetensors"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    ra, rb = (json.loads((d / "config.json").read_text()) for d in (straight, split))
    assert ra["evaluations"] == rb["evaluations"] and len(ra["evaluations"]) == 3
    assert rb["resumed_from"] == 120
    # From a checkpoint before learning starts (SB3's 100 steps of random warm-up actions) too.
    early = tmp_path / "early"
    first[first.index("120")] = "60"
    assert main(["train-rl", "--out", str(early), *first]) == 0
    assert main(["train-rl", "--out", str(early), *run, "--resume"]) == 0
    c = load_file(str(early / "policy.safetensors"))
    assert all(np.array_equal(a[k], c[k]) for k in a)
    # A checkpoint whose replay buffer was tampered with is refused by name.
    from safetensors.torch import load_file as load_tensors

    from proxemo_sim.files import write_safetensors

    saved = {k: v for k, v in load_tensors(str(split / "checkpoint.safetensors")).items() if k != "replay.rewards"}
    write_safetensors(split / "checkpoint.safetensors", saved)
    capsys.readouterr()
    assert main(["train-rl", "--out", str(split), *run[:4], "--timesteps", "300", *run[6:], "--resume"]) == 2
    assert "replay.rewards" in capsys.readouterr().err


def test_broken_agent_folders_are_named(tmp_path, capsys):
    (tmp_path / "agent.json").write_text("{not json")
    assert main(["eval", "--policy", str(tmp_path), "--episodes", "1", "--no-progress"]) == 2
    assert "agent.json: not valid JSON" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: invalid choice
        main(["train-rl", "--out", str(tmp_path / "x"), "--features", "smell"])
    assert "invalid choice: 'smell'" in capsys.readouterr().err


def test_social_features_scale_and_min_pool():
    import torch

    from proxemo_sim.rl.features import SocialNavFeatures

    env = gym.make("proxemo_sim/SocialNav-v1", observations=("lidar", "goal", "velocity", "pedestrians"),
                   classifier="none")
    extractor = SocialNavFeatures(env.observation_space, lidar_pool=8, lidar_clip=5.0)
    assert extractor.features_dim == 90 + 3 + 2 + 8 * 17
    obs, _ = env.reset(seed=0)
    batch = {k: torch.as_tensor(v[None]) for k, v in obs.items()}
    features = extractor(batch)[0].numpy()
    scan = np.minimum(obs["lidar"], 5.0) / 5.0
    np.testing.assert_allclose(features[:90], scan.reshape(90, 8).min(axis=1), rtol=1e-6)
    distance, bearing = obs["goal"]
    np.testing.assert_allclose(features[90:93], [distance / 10, np.cos(bearing), np.sin(bearing)], rtol=1e-5)
    assert np.all(np.abs(features) <= 2.0 + 1e-6)
    with pytest.raises(ValueError, match="must divide"):
        SocialNavFeatures(env.observation_space, lidar_pool=7)
    env.close()


def test_forward_action_map_never_reverses():
    from proxemo_sim.rl.actions import MappedActions, map_action

    mapped = map_action("forward", np.array([-1.0, -0.5], np.float32))
    assert mapped.tolist() == [0.0, -0.5]
    assert map_action("forward", np.array([1.0, 0.25], np.float32)).tolist() == [1.0, 0.25]
    env = MappedActions(gym.make("proxemo_sim/SocialNav-v1", num_pedestrians=0), "forward")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([-1.0, 0.0], np.float32))  # full reverse asked: the robot stays put
    assert abs(env.unwrapped.world.robot.body_velocity(env.unwrapped.world.data)[0]) < 1e-3
    with pytest.raises(ValueError, match="unknown action map"):
        map_action("backward", np.zeros(2))


def test_a_saved_agent_applies_its_action_map(ppo_run, tmp_path):
    import shutil

    folder = tmp_path / "agent"
    shutil.copytree(ppo_run, folder)
    agent = load_agent(folder)
    assert agent.action_map == "forward"  # train-rl's default
    env = gym.make("proxemo_sim/SocialNav-v1")
    obs, _ = env.reset(seed=0)
    raw, _ = agent.model.predict(obs, deterministic=True)
    mapped, _ = agent.predict(obs)
    assert mapped[0] == pytest.approx((np.clip(raw[0], -1, 1) + 1) / 2) and mapped[1] == pytest.approx(raw[1])
    description = json.loads((folder / "agent.json").read_text())
    description["action_map"] = "sideways"
    (folder / "agent.json").write_text(json.dumps(description))
    with pytest.raises(ValueError, match="action_map 'sideways' unknown"):
        load_agent(folder)


def test_subprocess_envs_give_the_weights_of_in_process_envs(tmp_path):
    # Same seeds, same episodes in worker processes: the trained weights are identical.
    args = ["--timesteps", "128", "--n-envs", "2", "--n-steps", "64", "--batch-size", "64", "--eval-every", "0",
            "--no-progress"]
    assert main(["train-rl", "--out", str(tmp_path / "dummy"), *args]) == 0
    assert main(["train-rl", "--out", str(tmp_path / "subproc"), "--vec-env", "subproc", *args]) == 0
    a = load_file(str(tmp_path / "dummy" / "policy.safetensors"))
    b = load_file(str(tmp_path / "subproc" / "policy.safetensors"))
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_feature_sets_read_the_versions_classifier_or_the_truth():
    import gymnasium as gym

    from proxemo_sim.rl.train import FEATURES

    modes = {}
    for features in ("pedestrians", "emotions", "true_emotions"):
        for version in ("v4", "v5"):
            env = gym.make(f"proxemo_sim/SocialNav-{version}", **FEATURES[features]).unwrapped
            classifier = env.perception.classifier
            modes[features, version] = env.perception.mode if classifier is None else classifier.name
            env.close()
    assert modes == {("pedestrians", "v4"): "none", ("pedestrians", "v5"): "none",
                     ("emotions", "v4"): "fast", ("emotions", "v5"): "lstm",
                     ("true_emotions", "v4"): "oracle", ("true_emotions", "v5"): "oracle"}


def test_an_agent_keeps_the_classifier_it_was_trained_with():
    from proxemo_sim.rl.train import FEATURES, resolved_env_kwargs

    assert resolved_env_kwargs("proxemo_sim/Mixed-v5", FEATURES["emotions"])["classifier"] == "lstm"
    v4 = resolved_env_kwargs("proxemo_sim/SocialNav-v4", FEATURES["emotions"])
    assert (v4["classifier"], v4["classifier_weights"]) == ("fast", "v2")
    assert resolved_env_kwargs("proxemo_sim/SocialNav-v1", FEATURES["emotions"])["classifier_weights"] == "v1"
    assert resolved_env_kwargs("proxemo_sim/SocialNav-v5", FEATURES["true_emotions"])["classifier"] == "oracle"
    assert resolved_env_kwargs("proxemo_sim/SocialNav-v5", FEATURES["lidar"]) == {}  # no table, no classifier


def test_scene_weights_and_training_rewards_reach_the_training_envs_only(tmp_path, capsys):
    from proxemo_sim.rl.train import RLTrainConfig, training_env_kwargs

    cfg = RLTrainConfig(env="proxemo_sim/Mixed-v6", scene_weights={"doorway": 3, "corridor": 0},
                        train_reward={"collision_reward": -20.0})
    cfg.validate()
    kwargs = training_env_kwargs(cfg, {})
    assert kwargs["collision_reward"] == -20.0
    scenes = kwargs["scenario"]
    assert scenes.count("doorway") == 3 and "corridor" not in scenes and scenes.count("plaza") == 1
    out = tmp_path / "weighted"
    assert main(["train-rl", "--env", "proxemo_sim/Mixed-v6", "--timesteps", "64", "--n-steps", "32", "--n-envs", "2",
                 "--batch-size", "32", "--eval-every", "0", "--checkpoint-every", "0", "--no-progress", "--out",
                 str(out), "--scene-weights", "doorway=3", "--train-reward", "collision_reward=-20"]) == 0
    record = json.loads((out / "config.json").read_text())
    assert record["training_env_kwargs"]["scenario"].count("doorway") == 3
    assert json.loads((out / "agent.json").read_text())["env_kwargs"] == {}  # evaluations use the registered env
    for bad, message in ((["--scene-weights", "door=3"], "door not among"),
                         (["--scene-weights", "doorway=x"], "expected NAME=INTEGER"),
                         (["--train-reward", "speed=1"], "unknown reward argument 'speed'"),
                         (["--train-reward", "collision_reward=nan"], "finite number")):
        assert main(["train-rl", "--env", "proxemo_sim/Mixed-v6", "--out", str(tmp_path / "bad"), *bad]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "bad").exists()
    with pytest.raises(ValueError, match="needs a mixture"):
        training_env_kwargs(RLTrainConfig(env="proxemo_sim/SocialNav-v6", scene_weights={"doorway": 2}), {})


def test_the_shield_cuts_the_speed_only_where_the_arc_would_touch_a_lidar_point():
    from proxemo_sim.rl.actions import MappedActions, map_action, shield_scale

    open_ranges = np.full(720, 30.0)
    assert shield_scale(0.5, 0.0, open_ranges) == 1.0  # nothing near: the command passes
    wall = open_ranges.copy()
    wall[350:370] = 0.6  # a point 0.6 m ahead of the lidar, straight on
    assert shield_scale(0.5, 0.0, wall) == 0.5  # 1 m/s for 0.8 s would reach it; 0.5 m/s stops short
    assert shield_scale(0.1, 0.0, wall) == 1.0  # 0.2 m/s does not reach it within 0.8 s
    wall[350:370] = 0.2  # right in front of the bumper: no forward speed at all
    assert shield_scale(0.5, 0.0, wall) == 0.0
    side = open_ranges.copy()
    side[0:10] = 0.45  # points beside and behind, off the arc of a straight run
    assert shield_scale(0.5, 0.0, side) == 1.0
    # in map_action: forward's speed mapping, then the cut (here of the speed only: turning in place is clear)
    action = np.array([0.0, 0.3], np.float32)  # forward 0.5 (1 m/s), turn
    free = map_action("shielded", action, {"lidar": open_ranges})
    np.testing.assert_array_equal(free, map_action("forward", action))
    blocked = map_action("shielded", action, {"lidar": wall})
    assert blocked[0] < free[0] and blocked[1] == free[1]
    with pytest.raises(ValueError, match="needs the observation's lidar"):
        map_action("shielded", action)
    # Stopped 1 cm short of a point dead ahead: a fast turn would swing the front corner onto it within one
    # step, a slow one does not; the speed stays 0
    from proxemo_sim.rl.actions import shield_scales
    from proxemo_sim.sim.jackal import FOOTPRINT_HALF_LENGTH

    near = open_ranges.copy()
    near[359:361] = FOOTPRINT_HALF_LENGTH + 0.05 + 0.01 - 0.12
    forward, turn = shield_scales(0.5, 1.0, near)
    assert forward == 0.0 and 0.0 < turn < 1.0
    assert shield_scales(0.0, 0.0, near) == (1.0, 1.0)  # standing still is always allowed
    # closer still, inside the 5 cm margin: the corner's sweep against the footprint itself still cuts a fast turn
    near[359:361] = FOOTPRINT_HALF_LENGTH + 0.015 - 0.12
    assert shield_scales(0.0, 1.0, near)[1] < 1.0
    # batched: one scan per action, each cut on its own
    both = map_action("shielded", np.stack([action, action]), {"lidar": np.stack([open_ranges, wall])})
    np.testing.assert_array_equal(both[0], free)
    np.testing.assert_array_equal(both[1], blocked)
    with pytest.raises(ValueError, match="one scan per action"):
        map_action("shielded", np.stack([action, action]), {"lidar": open_ranges})
    # the wrapper shields with the observation the agent acted on: the scan of the last reset or step
    env = MappedActions(gym.make("proxemo_sim/SocialNav-v6", num_pedestrians=0), "shielded")
    obs, _ = env.reset(seed=0)
    assert env._last_obs is obs
    full = np.array([1.0, 0.0], np.float32)
    np.testing.assert_array_equal(env.action(full), map_action("shielded", full, obs))
    obs, _, _, _, _ = env.step(full)
    assert env._last_obs is obs


def test_the_braking_shield_rolls_out_from_the_robots_own_speed():
    from proxemo_sim.rl.actions import map_action, shield_scale

    wall = np.full(720, 30.0)
    wall[350:370] = 0.6  # 0.6 m ahead of the lidar: 0.5 m/s for 0.8 s stops short, 1 m/s does not
    assert shield_scale(0.5, 0.0, wall) == 0.5
    # at the commanded speed already, the arc is the instant model's
    assert shield_scale(0.25, 0.0, wall) == shield_scale(0.25, 0.0, wall, speed=0.5) == 1.0
    # at 2 m/s, the Jackal needs 0.43 s and 0.54 m to slow to 0.5 m/s: only a stop is left
    assert shield_scale(0.5, 0.0, wall, speed=2.0) == 0.0
    action = np.array([0.0, 0.0], np.float32)  # forward 0.5 (1 m/s)
    fast = map_action("shielded_braking", action, {"lidar": wall, "velocity": np.array([2.0, 0.0], np.float32)})
    steady = map_action("shielded_braking", action, {"lidar": wall, "velocity": np.array([0.5, 0.0], np.float32)})
    assert fast[0] == 0.0 and steady[0] == map_action("shielded", action, {"lidar": wall})[0] > 0.0
    with pytest.raises(ValueError, match="needs the observation's lidar and velocity"):
        map_action("shielded_braking", action, {"lidar": wall})
    # a point so close ahead that one step's drift at 2 m/s reaches it whatever the turn: the turn is left alone
    # (cutting it avoids nothing)
    from proxemo_sim.rl.actions import shield_scales

    close = np.full(720, 30.0)
    close[355:365] = 0.35
    assert shield_scales(0.5, 1.0, close, speed=2.0) == (0.0, 1.0)
    assert shield_scales(0.0, 0.0, close, speed=2.0) == (1.0, 1.0)


def test_training_logs_its_throughput_as_it_runs(tmp_path, capsys, monkeypatch):
    import proxemo_sim.rl.train as train_module

    monkeypatch.setattr(train_module, "LOG_EVERY_S", 0.0)  # a line at every step
    assert main(["train-rl", "--algo", "ppo", "--out", str(tmp_path / "run"), "--timesteps", "128", "--n-steps",
                 "64", "--batch-size", "64", "--eval-every", "0", "--no-progress"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "steps/s over the last" in line]
    assert lines and "of 128 steps" in lines[-1]


def test_a_run_can_start_from_a_saved_agents_weights(ppo_run, tmp_path, capsys):
    tiny = ["--timesteps", "64", "--n-steps", "32", "--batch-size", "32", "--n-epochs", "1", "--eval-every", "0",
            "--checkpoint-every", "0", "--no-progress"]
    tuned = tmp_path / "tuned"
    # A learning rate of 1e-12 leaves the weights where they started: the saved agent's, not a fresh network's.
    assert main(["train-rl", "--out", str(tuned), "--init-from", str(ppo_run), "--learning-rate", "1e-12",
                 "--train-reward", "collision_reward=-50", *tiny]) == 0
    source, start = load_file(str(ppo_run / "policy.safetensors")), load_file(str(tuned / "policy.safetensors"))
    assert source.keys() == start.keys()
    assert all(np.allclose(source[k], start[k], atol=1e-6) for k in source)
    assert json.loads((tuned / "config.json").read_text())["config"]["init_from"] == str(ppo_run)
    fresh = tmp_path / "fresh"
    assert main(["train-rl", "--out", str(fresh), "--learning-rate", "1e-12", *tiny]) == 0
    other = load_file(str(fresh / "policy.safetensors"))
    assert not all(np.allclose(source[k], other[k], atol=1e-6) for k in source)
    for bad, message in ((["--init-from", str(ppo_run), "--net-arch", "32", "32"], "differs from this run in"),
                         (["--init-from", str(tmp_path)], "is not an agent folder")):
        assert main(["train-rl", "--out", str(tmp_path / "bad"), *tiny, *bad]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "bad").exists()
