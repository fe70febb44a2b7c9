"""Environments in other processes: pickling, vector envs (gymnasium, SB3), same episodes, dead workers."""

import functools
import json
import pickle
import subprocess
import sys
import textwrap
from copy import deepcopy

import gymnasium as gym
import numpy as np
import pytest

import proxemo_sim  # noqa: F401

ENV_ID = "proxemo_sim/SocialNav-v1"
# A spawned or forkserver worker starts with an empty registry: "module:id" makes gym.make import us first.
WORKER_ENV_ID = "proxemo_sim:" + ENV_ID
# Perception on (the classifier's marginals are in the observation), so torch runs in the workers too.
KWARGS = dict(num_pedestrians=10, observations=("lidar", "goal", "velocity", "pedestrians"), classifier="fast")
SEEDS = (1, 2)  # seeds whose first 50 steps at ACTION see pedestrians classified and end no episode
ACTION = np.array([0.3, 0.0], np.float32)
STEPS = 50


def _main_process_rollout(seed):
    """Observations of the reset and of STEPS steps at ACTION, here in this process."""
    env = gym.make(ENV_ID, **KWARGS)
    obs, _ = env.reset(seed=seed)
    frames, classified = [obs], 0
    for _ in range(STEPS):
        obs, _, terminated, truncated, info = env.step(ACTION)
        assert not (terminated or truncated)
        frames.append(obs)
        classified += int((info["predicted_emotions"] >= 0).sum())
    env.close()
    assert classified > 0  # the classifier ran, so its output is part of what is compared
    return frames


@pytest.fixture(scope="module")
def reference():
    return {seed: _main_process_rollout(seed) for seed in SEEDS}


def _assert_same(batched, index, single, what):
    for key, value in single.items():
        assert np.array_equal(batched[key][index], value), f"{what}: {key} differs from the main process"


def test_an_env_pickles_and_its_copy_replays_the_same_episode():
    env = gym.make(ENV_ID, **KWARGS)
    env.reset(seed=4)
    env.step(ACTION)  # mid-episode: the copy starts fresh and needs a reset
    pickle.dumps(env)  # what a worker process is sent
    # The copy goes through the same reduce / __setstate__ path as unpickling, without loading bytes.
    copy = deepcopy(env)
    assert copy.unwrapped.spec.id == ENV_ID and copy.unwrapped.observation_keys == KWARGS["observations"]
    pairs = [(env.reset(seed=9)[0], copy.reset(seed=9)[0])]
    pairs += [(env.step(ACTION)[0], copy.step(ACTION)[0]) for _ in range(10)]
    for original, copied in pairs:
        assert all(np.array_equal(original[k], copied[k]) for k in original)
    env.close()
    copy.close()


@pytest.mark.parametrize("context", [None, "forkserver"])
def test_async_vector_env_workers_give_the_main_process_episodes(reference, context):
    make = functools.partial(gym.make, WORKER_ENV_ID, **KWARGS)
    venv = gym.vector.AsyncVectorEnv([make, make], context=context)
    try:
        venv.reset_async(seed=list(SEEDS))
        obs, _ = venv.reset_wait(timeout=120)  # a hung worker fails the test instead of stalling it
        for step in range(STEPS + 1):
            for i, seed in enumerate(SEEDS):
                _assert_same(obs, i, reference[seed][step], f"worker {i}, step {step}")
            if step < STEPS:
                venv.step_async(np.stack([ACTION, ACTION]))
                obs, *_ = venv.step_wait(timeout=60)
    finally:
        venv.close(terminate=True)


def test_sb3_subproc_vec_env_workers_give_the_main_process_episodes(reference):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    make = functools.partial(gym.make, WORKER_ENV_ID, **KWARGS)
    venv = SubprocVecEnv([make, make])  # SB3's default start method (forkserver on Linux)
    try:
        venv.seed(SEEDS[0])  # worker i resets with SEEDS[0] + i
        obs = venv.reset()
        for step in range(STEPS + 1):
            for i, seed in enumerate(SEEDS):
                _assert_same(obs, i, reference[seed][step], f"SB3 worker {i}, step {step}")
            if step < STEPS:
                obs, _, dones, _ = venv.step(np.stack([ACTION, ACTION]))
                assert not dones.any()
    finally:
        venv.close()


# Run in a child process, so a hang is a timeout here rather than a stuck test session. Worker 0's
# env calls os._exit in its third step, as a crashed worker would.
DEAD_WORKER_SCRIPT = textwrap.dedent("""
    import json, os, sys
    import gymnasium as gym
    import numpy as np
    import proxemo_sim

    class DiesOnThirdStep(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.steps = 0
        def step(self, action):
            self.steps += 1
            if self.steps == 3:
                os._exit(3)
            return self.env.step(action)

    def dying():
        return DiesOnThirdStep(gym.make("proxemo_sim/SocialNav-v1", num_pedestrians=2))

    def healthy():
        return gym.make("proxemo_sim/SocialNav-v1", num_pedestrians=2)

    def outcome(call):
        try:
            call()
        except Exception as exc:
            return type(exc).__name__
        return None

    def five_steps(venv):
        for _ in range(5):
            venv.step(np.zeros((2, 2), np.float32))

    report = {}
    venv = gym.vector.AsyncVectorEnv([dying, healthy], context="fork")
    venv.reset(seed=0)
    report["gymnasium"] = outcome(lambda: five_steps(venv))
    report["gymnasium_close"] = outcome(lambda: venv.close(terminate=True))  # may re-raise; must not hang
    for process in venv.processes:
        process.terminate()

    from stable_baselines3.common.vec_env import SubprocVecEnv
    venv = SubprocVecEnv([dying, healthy], start_method="fork")
    venv.reset()
    report["sb3"] = outcome(lambda: five_steps(venv))
    for process in venv.processes:
        process.terminate()
    print(json.dumps(report))
""")


def test_a_worker_that_dies_is_reported_not_hung_on():
    proc = subprocess.run([sys.executable, "-c", DEAD_WORKER_SCRIPT], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["gymnasium"] in ("EOFError", "BrokenPipeError", "ConnectionResetError"), report
    assert report["sb3"] in ("EOFError", "BrokenPipeError", "ConnectionResetError"), report
