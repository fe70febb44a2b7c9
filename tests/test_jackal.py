"""The Jackal model: tracking of straight and turning commands, limits, and stable stepping."""

import mujoco
import numpy as np
import pytest

from proxemo_sim.sim import jackal
from proxemo_sim.sim.arena import build_model
from proxemo_sim.sim.scenario import available_scenarios, load_scenario


def _run(command, seconds=3.0, model=None):
    m = model or mujoco.MjModel.from_xml_path(jackal.scene_xml_path())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    robot, drive = jackal.JackalHandles(m), jackal.SkidSteerDrive()
    log = []
    for _ in range(int(round(seconds / 0.1))):
        jackal.drive_substeps(m, d, robot, drive, drive.clip_target(*command), int(round(0.1 / m.opt.timestep)))
        log.append(np.r_[d.time, robot.pose2d(d), robot.body_velocity(d)])
    return np.array(log)


def test_model_files_load_with_home_keyframe_and_named_sites():
    m = mujoco.MjModel.from_xml_path(jackal.scene_xml_path())
    robot = jackal.JackalHandles(m)
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0
    assert m.body_mass[robot.body] == pytest.approx(16.523)
    wheel_mass = [m.body_mass[m.body(n).id] for n in jackal.WHEEL_NAMES]
    assert wheel_mass == pytest.approx([0.477] * 4)
    assert robot.lidar_site >= 0 and robot.camera_site >= 0 and robot.imu_site >= 0


def test_straight_line_is_tracked_within_5_percent_with_little_drift():
    log = _run((1.0, 0.0))
    after = log[log[:, 0] > 1.0]
    assert np.all(np.abs(after[:, 4] - 1.0) < 0.05), after[:, 4]
    distance = log[-1, 1]
    assert distance > 2.5
    assert abs(log[-1, 2]) / distance < 0.05  # lateral drift per metre travelled


@pytest.mark.parametrize("omega", [1.0, -1.0])
def test_turn_in_place_at_commanded_rate(omega):
    log = _run((0.0, omega))
    after = log[log[:, 0] > 1.0]
    # Mean yaw rate over the last two seconds, from the unwrapped heading.
    yaw = np.unwrap(after[:, 3])
    rate = (yaw[-1] - yaw[0]) / (after[-1, 0] - after[0, 0])
    assert rate == pytest.approx(omega, abs=0.15)
    assert np.hypot(*log[-1, 1:3]) < 0.15  # it turns on the spot


@pytest.mark.parametrize("command", [(1.0, 0.0), (2.0, 0.0), (0.0, 1.0), (1.0, 1.0)])
def test_the_10_ms_step_tracks_without_chatter(command):
    m = mujoco.MjModel.from_xml_path(jackal.scene_xml_path())
    assert m.opt.timestep == pytest.approx(0.01)
    log = _run(command, seconds=4.0, model=m)
    after = log[log[:, 0] > 1.5]
    # Without the wheels' reflected motor inertia this step oscillates: at 1 m/s the speed's standard
    # deviation was 0.26 m/s and the yaw rate's 1.1 rad/s (assets/jackal/README.md).
    assert after[:, 4].std() < 0.05 and abs(after[:, 4].mean() - command[0]) < 0.06
    assert after[:, 6].std() < 0.15 and abs(after[:, 6].mean() - command[1]) < 0.06


def test_commands_are_clipped_to_the_limits_and_rate_limited():
    drive = jackal.SkidSteerDrive()
    assert drive.clip_target(5.0, -9.0) == pytest.approx([2.0, -4.0])
    drive.ready(drive.clip(2.0, 4.0), 0.005)
    jackal.drive_law(drive.record, 0.0)  # one substep: the command moves by the acceleration limits only
    assert drive.command == pytest.approx([20.0 * 0.005, 25.0 * 0.005])
    log = _run((5.0, 0.0), seconds=2.0)
    assert log[-1, 4] <= 2.0 + 1e-3


def test_limits_reject_nonsense():
    with pytest.raises(ValueError, match="max_linear_speed"):
        jackal.JackalLimits(max_linear_speed=-1.0)


@pytest.mark.parametrize("scene", ["jackal_scene", *available_scenarios()])
def test_every_scene_steps_10_s_of_random_commands_without_warnings(scene):
    if scene == "jackal_scene":
        m = mujoco.MjModel.from_xml_path(jackal.scene_xml_path())
    else:
        m = build_model(load_scenario(scene))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    robot, drive = jackal.JackalHandles(m), jackal.SkidSteerDrive()
    rng = np.random.default_rng(0)
    for _ in range(100):
        target = drive.clip_target(rng.uniform(-2, 2), rng.uniform(-4, 4))
        jackal.drive_substeps(m, d, robot, drive, target, int(round(0.1 / m.opt.timestep)))
    assert all(w.number == 0 for w in d.warning), [(i, w.number) for i, w in enumerate(d.warning)]
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
