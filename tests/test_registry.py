"""Every registered environment passes Gymnasium's and SB3's checkers and survives 1,000 random steps."""

import gymnasium as gym
import numpy as np
import pytest

import proxemo_sim  # noqa: F401

IDS = sorted(k for k in gym.registry if k.startswith("proxemo_sim/"))


def test_every_scenario_file_is_registered():
    from proxemo_sim.sim.scenario import available_scenarios

    registered = {gym.spec(i).kwargs["scenario"] for i in IDS if isinstance(gym.spec(i).kwargs["scenario"], str)}
    assert registered == set(available_scenarios())
    for version, count in (("v3", 7), ("v4", 7), ("v5", 8), ("v6", 8)):  # each mixture holds its version's scenes
        scenes = {gym.spec(i).kwargs["scenario"] for i in IDS if i.endswith(f"-{version}") and "Mixed" not in i}
        assert set(gym.spec(f"proxemo_sim/Mixed-{version}").kwargs["scenario"]) == scenes and len(scenes) == count
    # A scene added later is registered from its first version on only.
    assert "proxemo_sim/ShoppingStreet-v5" in IDS and "proxemo_sim/ShoppingStreet-v4" not in IDS
    # A scene whose file changed keeps a frozen copy for the versions before the change.
    assert gym.spec("proxemo_sim/Overtake-v3").kwargs["scenario"] == "overtake_v0"
    assert gym.spec("proxemo_sim/Overtake-v4").kwargs["scenario"] == "overtake"


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_and_a_random_rollout(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    resets = 0
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and all(np.all(np.isfinite(v)) for v in obs.values())
        assert env.observation_space.contains(obs)
        assert not info["physics_fault"]
        if terminated or truncated:
            obs, _ = env.reset()
            resets += 1
    assert resets >= 1  # random driving ends episodes (collisions) within 1,000 steps
    env.close()


def test_versions_differ_only_in_their_documented_settings():
    from proxemo_sim.envs.registration import DEFAULT_ENV, latest_ids

    assert DEFAULT_ENV == "proxemo_sim/SocialNav-v6" and DEFAULT_ENV in latest_ids()
    for v6 in latest_ids():
        v5 = v6.replace("-v6", "-v5")
        # v6 changes the bodies only: people do not pass through each other
        sixth, fifth = gym.make(v6).unwrapped, gym.make(v5).unwrapped
        assert (sixth.world.solid_bodies, fifth.world.solid_bodies) == (True, False)
        assert {k: v for k, v in vars(sixth.config).items() if k != "solid_bodies"} == \
            {k: v for k, v in vars(fifth.config).items() if k != "solid_bodies"}
        assert sixth.observation_space == fifth.observation_space and gym.spec(v6).max_episode_steps == \
            gym.spec(v5).max_episode_steps and gym.spec(v6).kwargs["scenario"] == gym.spec(v5).kwargs["scenario"]
        if v6.startswith("proxemo_sim/ShoppingStreet"):  # new in v5
            continue
        v0, v1, v2, v3, v4 = (v5.replace("-v5", f"-v{k}") for k in range(5))
        old, mid, new = gym.make(v0).unwrapped, gym.make(v1).unwrapped, gym.make(v2).unwrapped
        social, newest = gym.make(v3).unwrapped, gym.make(v4).unwrapped
        # v5 changes the classifier only: the LSTM reads the emotions
        fifth = gym.make(v5).unwrapped
        assert [e.config.classifier for e in (old, mid, new, social, newest, fifth)] == ["fast"] * 5 + ["lstm"]
        assert fifth.config.reward_weights == newest.config.reward_weights
        assert fifth.observation_space == newest.observation_space and gym.spec(v5).max_episode_steps == \
            gym.spec(v4).max_episode_steps
        assert fifth.world.crowd.config == newest.world.crowd.config
        assert gym.spec(v5).kwargs["scenario"] == gym.spec(v4).kwargs["scenario"]
        assert [e.config.view_fusion for e in (old, mid, new, social)] == ["classifier"] * 3 + ["motion"]
        assert gym.spec(v4).max_episode_steps == gym.spec(v3).max_episode_steps == gym.spec(v2).max_episode_steps
        assert newest.observation_space == social.observation_space == new.observation_space
        # v4 changes the crowd only: everyone avoids the robot at short range, walls push from one point
        crowds = [e.world.crowd.config for e in (old, mid, new, social, newest)]
        assert [(c.robot_obstacle_strength > 0, c.wall_force) for c in crowds] == [(False, "faces")] * 4 + [
            (True, "nearest")]
        assert social.config.reward_weights == newest.config.reward_weights
        assert old.world.model.opt.timestep == 0.005
        assert mid.world.model.opt.timestep == new.world.model.opt.timestep == 0.01
        wheel = old.world.model.joint("front_left_wheel").dofadr[0]
        assert old.world.model.dof_armature[wheel] == 0.001 and new.world.model.dof_armature[wheel] == 0.02
        for flag in ("loop_to_start", "whole_bodies", "view_from_heading"):
            assert not getattr(old.world, flag) and not getattr(mid.world, flag) and getattr(new.world, flag)
        assert not any(e.world.solid_bodies for e in (old, mid, new, social, newest))
        assert gym.spec(v0).max_episode_steps == gym.spec(v1).max_episode_steps == gym.spec(v2).max_episode_steps
        assert old.observation_space == new.observation_space and old.action_space == new.action_space


def test_each_version_keeps_its_classifier_weights():
    table = ("lidar", "goal", "velocity", "pedestrians")
    names = {}
    for version in ("v0", "v1", "v2"):
        env = gym.make(f"proxemo_sim/SocialNav-{version}", observations=table).unwrapped
        names[version] = (env.perception.classifier.name, env.perception.classifier.input)
    assert names == {"v0": ("fast_v0", "minmax"), "v1": ("fast_v1", "root_relative"),
                     "v2": ("fast", "root_relative")}
    lstm = gym.make("proxemo_sim/SocialNav-v1", observations=table, classifier="lstm").unwrapped
    assert lstm.perception.classifier.name == "lstm_v1"
    # v2-v4 keep v2's LSTM (every frame); v5 reads with its own (frames pooled by three), by default
    for version, name, pool in (("v2", "lstm_v2", 1), ("v4", "lstm_v2", 1), ("v5", "lstm", 3)):
        env = gym.make(f"proxemo_sim/SocialNav-{version}", observations=table, classifier="lstm").unwrapped
        assert (env.perception.classifier.name, env.perception.classifier.model.frame_pool) == (name, pool)
    newest = gym.make("proxemo_sim/SocialNav-v5", observations=table).unwrapped
    assert newest.perception.classifier.name == "lstm"


def test_v2_crowd_walks_back_to_its_start():
    """v0 and v1 keep their crowd that stops at its goals; in v2 a looping group keeps walking."""
    speeds = {}
    for version in ("v1", "v2"):
        env = gym.make(f"proxemo_sim/SocialNav-{version}")
        env.reset(seed=100)
        world = env.unwrapped.world
        late = []
        for t in range(300):
            env.step(np.zeros(2, np.float32))
            if t >= 150:
                late.append(np.linalg.norm(np.asarray(world.pedestrian_velocities()), axis=1))
        speeds[version] = float(np.median(late))
    assert speeds["v1"] < 0.2 < 0.8 < speeds["v2"]


def test_mixed_draws_a_scenario_per_episode_from_the_seed():
    env = gym.make("proxemo_sim/Mixed-v3")
    drawn = []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        drawn.append(info["scenario"])
    assert len(set(drawn)) >= 4  # several scenes in 12 draws
    again = gym.make("proxemo_sim/Mixed-v3")
    assert [again.reset(seed=s)[1]["scenario"] for s in range(12)] == drawn
    with pytest.raises(ValueError, match="scenario must be"):
        gym.make("proxemo_sim/SocialNav-v3", scenario=[])
