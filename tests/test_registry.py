"""Every registered environment passes Gymnasium's and SB3's checkers and survives 1,000 random steps."""

import gymnasium as gym
import numpy as np
import pytest

import proxemo_sim  # noqa: F401

IDS = sorted(k for k in gym.registry if k.startswith("proxemo_sim/"))


def test_every_scenario_file_is_registered():
    from proxemo_sim.sim.scenario import available_scenarios

    registered = {gym.spec(i).kwargs["scenario"] for i in IDS}
    assert registered == set(available_scenarios())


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


def test_versions_differ_only_in_their_physics_settings():
    from proxemo_sim.envs.registration import DEFAULT_ENV, latest_ids

    assert DEFAULT_ENV == "proxemo_sim/SocialNav-v1" and DEFAULT_ENV in latest_ids()
    for v1 in latest_ids():
        v0 = v1.replace("-v1", "-v0")
        old, new = gym.make(v0).unwrapped, gym.make(v1).unwrapped
        assert old.world.model.opt.timestep == 0.005 and new.world.model.opt.timestep == 0.01
        wheel = old.world.model.joint("front_left_wheel").dofadr[0]
        assert old.world.model.dof_armature[wheel] == 0.001 and new.world.model.dof_armature[wheel] == 0.02
        assert gym.spec(v0).max_episode_steps == gym.spec(v1).max_episode_steps
        assert old.observation_space == new.observation_space and old.action_space == new.action_space


def test_v0_keeps_the_first_real_time_classifier_weights():
    table = ("lidar", "goal", "velocity", "pedestrians")
    old = gym.make("proxemo_sim/SocialNav-v0", observations=table).unwrapped
    new = gym.make("proxemo_sim/SocialNav-v1", observations=table).unwrapped
    assert old.perception.classifier.name == "fast_v0" and old.perception.classifier.input == "minmax"
    assert new.perception.classifier.name == "fast" and new.perception.classifier.input == "root_relative"
