"""The compiled control step (sim/step.py: crowd, gaits, posing, culling and substeps in one call)
reaches exactly the states of its hooks called one by one ("staged") and of the Python reference."""

import sys

import mujoco
import numpy as np
import pytest

from proxemo_sim.sim import step as sim_step
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import World


def test_the_compiled_loop_is_used_on_linux():
    if not sys.platform.startswith("linux"):
        pytest.skip("MuJoCo's library is looked up as libmujoco.so* here")
    assert sim_step.available()
    assert World(with_pedestrian_count(load_scenario("social_nav"), 1)).step_impl == "compiled"


def _trajectory(impl: str, seed: int, camera: bool = False, solid: bool = False) -> list[np.ndarray]:
    world = World(with_pedestrian_count(load_scenario("social_nav"), 6), solid_bodies=solid)
    world.step_impl = impl
    world.camera_frames = camera
    rng = np.random.default_rng(seed)
    world.reset(rng)
    # Park the robot right beside a walker so that limbs are posed substep by substep.
    x, y = world.pedestrian_positions()[0]
    world.robot.set_pose2d(world.model, world.data, x - 0.9, y, 0.0)
    mujoco.mj_forward(world.model, world.data)
    states, touched = [], False
    for _ in range(25):
        world.step(np.array([rng.uniform(0.0, 1.0), rng.uniform(-2.0, 2.0)]), 0.1)
        d = world.data
        touched |= world.robot_contacts()[0]
        states.append(np.concatenate([d.qpos, d.qvel, d.ctrl, d.sensordata, world.model.geom_pos.ravel(),
                                      d.mocap_pos.ravel(), world.pedestrians.joints.ravel(),
                                      world.crowd.positions.ravel(), world.crowd.velocities.ravel(),
                                      [world.drive.v, world.drive.omega, world.drive.yaw_integral],
                                      world.joint_frames.ravel()]))
    return states, touched


@pytest.mark.skipif(not sim_step.available(), reason="MuJoCo's shared library not found")
@pytest.mark.parametrize("seed,camera,solid", [(0, False, False), (1, False, False), (0, True, False),
                                               (0, False, True), (0, True, True)])
def test_compiled_staged_and_python_steps_agree_bit_for_bit(seed, camera, solid):
    compiled, touched = _trajectory("compiled", seed, camera, solid)
    assert touched  # the robot beside a walker: limbs posed substep by substep did touch it
    for impl in ("staged", "python"):
        other, touched_other = _trajectory(impl, seed, camera, solid)
        assert touched == touched_other
        assert all(np.array_equal(a, b) for a, b in zip(compiled, other, strict=True)), impl
    if solid:  # people were pushed out of each other's bodies in these 25 steps
        passing, _ = _trajectory("compiled", seed, camera, False)
        assert not all(np.array_equal(a, b) for a, b in zip(compiled, passing, strict=True))


def _env_episode(impl: str, env_id: str = "proxemo_sim/SocialNav-v1", **kwargs) -> list:
    import gymnasium as gym

    env = gym.make(env_id, num_pedestrians=8, **kwargs).unwrapped
    env.world.step_impl = impl
    obs, info = env.reset(seed=4)
    rng = np.random.default_rng(4)
    steps = [(obs, info)]
    for _ in range(120):
        obs, reward, terminated, _, info = env.step(rng.uniform([-0.2, -1.0], [1.0, 1.0]))
        steps.append((obs, info, reward, terminated))
        if terminated:
            steps.append(env.reset())
    return steps


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b or (a != a and b != b)


@pytest.mark.skipif(not sim_step.available(), reason="MuJoCo's shared library not found")
def test_env_episodes_are_the_same_on_the_compiled_and_python_paths():
    assert _same(_env_episode("compiled"), _env_episode("python"))
    # With the camera (its 30 Hz gait frames come out of the compiled step too).
    kwargs = {"env_id": "proxemo_sim/SocialNav-v2", "observations": ("lidar", "goal", "velocity", "pedestrians")}
    assert _same(_env_episode("compiled", **kwargs), _env_episode("python", **kwargs))
    # Solid bodies (v6), with the camera.
    kwargs["env_id"] = "proxemo_sim/SocialNav-v6"
    assert _same(_env_episode("compiled", **kwargs), _env_episode("python", **kwargs))


def test_step_impl_is_checked():
    world = World(with_pedestrian_count(load_scenario("social_nav"), 1))
    with pytest.raises(ValueError, match="step_impl must be one of"):
        world.step_impl = "fast"


@pytest.mark.skipif(not sim_step.available(), reason="MuJoCo's shared library not found")
def test_sensors_are_switched_off_only_inside_the_step():
    world = World(with_pedestrian_count(load_scenario("social_nav"), 2))
    assert sim_step.physics_bundle(world.model, world.data).skip_bits != 0  # sensors at the last substep only
    view = sim_step.disable_flags_view(world.model)
    world.model.opt.disableflags = world.model.opt.disableflags | int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    assert view[0] == world.model.opt.disableflags  # a live view of the option
    before = int(world.model.opt.disableflags)
    world.reset(np.random.default_rng(0))
    world.step(np.array([1.0, 0.5]), 0.1)
    assert world.model.opt.disableflags == before
    assert np.any(world.data.sensordata != 0)  # the IMU was read at the last substep


def test_a_robot_state_gone_bad_is_an_error_and_the_collision_masks_come_back():
    world = World(with_pedestrian_count(load_scenario("social_nav"), 3))
    world.reset(np.random.default_rng(0))
    contype = world.model.body_contype.copy()
    world.data.qvel[world.robot.qvel_adr] = np.nan
    with pytest.raises(ValueError, match="robot state must be finite"):
        world.step(np.array([0.5, 0.0]), 0.1)
    assert np.array_equal(world.model.body_contype, contype)


def test_the_env_follows_a_world_reset_made_behind_its_back():
    import gymnasium as gym

    env = gym.make("proxemo_sim/SocialNav-v1", num_pedestrians=4).unwrapped
    env.reset(seed=0)
    env.world.reset(np.random.default_rng(9))
    _, _, _, _, info = env.step(np.zeros(2))
    assert np.array_equal(info["pedestrian_positions"], env.world.pedestrian_positions())
    assert np.array_equal(info["goal_position"], env.world.goal)
