"""The compiled substep loop (sim/native_step.py) reaches exactly the states of the Python loop."""

import sys

import mujoco
import numpy as np
import pytest

from proxemo_sim.sim import native_step
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import World


def test_the_compiled_loop_is_used_on_linux():
    if not sys.platform.startswith("linux"):
        pytest.skip("MuJoCo's library is looked up as libmujoco.so* here")
    assert native_step.available()
    assert World(with_pedestrian_count(load_scenario("social_nav"), 1)).native_step


def _trajectory(native: bool, seed: int) -> list[np.ndarray]:
    world = World(with_pedestrian_count(load_scenario("social_nav"), 6))
    world.native_step = native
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
        states.append(np.concatenate([d.qpos, d.qvel, d.ctrl, world.model.geom_pos.ravel(), d.mocap_pos.ravel(),
                                      [world.drive.v, world.drive.omega, world.drive._yaw_integral]]))
    return states, touched


@pytest.mark.skipif(not native_step.available(), reason="MuJoCo's shared library not found")
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_and_python_loops_agree_bit_for_bit(seed):
    native, touched = _trajectory(True, seed)
    python, touched_python = _trajectory(False, seed)
    assert touched == touched_python
    assert all(np.array_equal(a, b) for a, b in zip(native, python, strict=True))
