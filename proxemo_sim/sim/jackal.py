"""The Clearpath Jackal as a simulation entity: its MJCF, its limits and its skid-steer drive.

The robot's MJCF is ``assets/jackal/jackal.xml`` (numbers and sources in its README). This module
turns a body-frame command (v, omega) into the four wheel-speed targets the way Clearpath's
``diff_drive_controller`` does: the command is rate limited by the acceleration limits, clipped to the
speed limits, and each side's wheels turn at ``(v -+ omega * W / 2) / r`` with W the effective wheel
separation (1.5 x the track, the controller's multiplier for skid steering).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numba
import numpy as np

from proxemo_sim import paths

WHEEL_NAMES = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
WHEEL_SIDE = np.array([1.0, -1.0, 1.0, -1.0])  # +1 left, -1 right


@dataclass(frozen=True)
class JackalLimits:
    """Speed and acceleration limits of the Jackal's controller (REFERENCE section 6)."""

    max_linear_speed: float = 2.0  # m/s
    max_angular_speed: float = 4.0  # rad/s
    max_linear_accel: float = 20.0  # m/s^2
    max_angular_accel: float = 25.0  # rad/s^2
    wheel_radius: float = 0.098  # m
    track: float = 0.37559  # m, between left and right wheel centres
    separation_multiplier: float = 1.5  # effective separation / track, for skid steering
    yaw_kp: float = 2.0  # gyro yaw-rate loop, proportional gain (rad/s per rad/s); 0 turns it off
    yaw_ki: float = 8.0  # integral gain (1/s)
    yaw_boost_limit: float = 6.0  # rad/s: cap on the loop's correction of the kinematic yaw command

    @property
    def effective_separation(self) -> float:
        return self.track * self.separation_multiplier

    def __post_init__(self) -> None:
        for name in ("max_linear_speed", "max_angular_speed", "max_linear_accel", "max_angular_accel",
                     "wheel_radius", "track", "separation_multiplier"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"JackalLimits.{name} must be a positive finite number, got {value!r}")
        for name in ("yaw_kp", "yaw_ki", "yaw_boost_limit"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"JackalLimits.{name} must be a finite number >= 0, got {value!r}")


# The robot's footprint for planning and clearance: the chassis box plus the wheels' outer edges.
FOOTPRINT_HALF_LENGTH = 0.254  # m, half the manual's 508 mm outer length (bumpers)
FOOTPRINT_HALF_WIDTH = 0.215  # m, half the manual's 430 mm outer width (wheels)
FOOTPRINT_RADIUS = float(np.hypot(FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH))  # circumscribed


def robot_xml_path() -> str:
    return str(paths.asset("jackal", "jackal.xml"))


def scene_xml_path() -> str:
    return str(paths.asset("jackal", "scene.xml"))


# The drive's one record (a numpy structured array of length 1, which numba reads field by field): the
# controller's constants for one physics timestep, this control step's target, and the rate-limited
# command and gyro-loop integral it carries from substep to substep.
DRIVE_RECORD = np.dtype([
    ("half_separation", np.float64),  # m, half the effective wheel separation
    ("inv_wheel_radius", np.float64),  # 1/m
    ("max_dv", np.float64),  # m/s per substep (linear acceleration limit x timestep)
    ("max_dw", np.float64),  # rad/s per substep
    ("kp", np.float64), ("ki", np.float64),  # gyro yaw-rate loop gains
    ("boost_limit", np.float64),  # rad/s, cap on the loop's correction
    ("integral_bound", np.float64),  # rad, anti wind-up: boost_limit / ki (0 without an integral)
    ("timestep", np.float64),  # s, the physics timestep the constants are for
    ("target_v", np.float64), ("target_omega", np.float64),  # this control step's clipped (v, omega)
    ("v", np.float64), ("omega", np.float64),  # the rate-limited command applied now
    ("yaw_integral", np.float64),  # the gyro loop's integral
])


@numba.njit(cache=True)
def drive_law(drive, yaw_rate):
    """One physics substep of the drive, the only place its law is written: the applied command moves
    toward the target within the acceleration limits, the gyro PI loop corrects omega from the measured
    ``yaw_rate`` (rad/s), and each side's wheels get ``(v -+ omega * W / 2) / r``. Updates ``drive``
    (a ``DRIVE_RECORD`` array) in place; returns the (left, right) wheel speeds in rad/s."""
    d = drive[0]
    d.v += min(max(d.target_v - d.v, -d.max_dv), d.max_dv)
    d.omega += min(max(d.target_omega - d.omega, -d.max_dw), d.max_dw)
    error = d.omega - yaw_rate
    if d.ki > 0:
        d.yaw_integral = min(max(d.yaw_integral + error * d.timestep, -d.integral_bound), d.integral_bound)
    omega = d.omega + min(max(d.kp * error + d.ki * d.yaw_integral, -d.boost_limit), d.boost_limit)
    half, inv_r = d.half_separation, d.inv_wheel_radius
    return (d.v - omega * half) * inv_r, (d.v + omega * half) * inv_r


class SkidSteerDrive:
    """Rate-limits a (v, omega) command and converts it into wheel-speed targets (rad/s).

    Skid steering turns by dragging the wheels sideways. MuJoCo's soft contacts let the wheels
    slip more than rubber on concrete does, so the open-loop kinematics reach only about 45% of the
    commanded yaw rate in place (measured; see ``assets/jackal/README.md``). The drive therefore closes
    a PI loop on the IMU gyro's yaw rate, as a robot fusing its gyro into odometry would; set
    ``yaw_kp = yaw_ki = 0`` for the bare kinematics. Its state and constants live in one
    ``DRIVE_RECORD`` (``record``), stepped by :func:`drive_law`.
    """

    def __init__(self, limits: JackalLimits | None = None):
        self.record = np.zeros(1, DRIVE_RECORD)
        self.limits = limits or JackalLimits()

    @property
    def limits(self) -> JackalLimits:
        return self._limits

    @limits.setter
    def limits(self, limits: JackalLimits) -> None:
        self._limits = limits
        self.set_timestep(float(self.record[0]["timestep"]))

    def set_timestep(self, dt: float) -> None:
        """The per-substep constants for a physics timestep of ``dt`` s (0: not yet known)."""
        lim, r = self._limits, self.record[0]
        ki, cap = lim.yaw_ki, lim.yaw_boost_limit
        r["half_separation"] = 0.5 * lim.effective_separation
        r["inv_wheel_radius"] = 1.0 / lim.wheel_radius
        r["max_dv"], r["max_dw"] = lim.max_linear_accel * dt, lim.max_angular_accel * dt
        r["kp"], r["ki"], r["boost_limit"] = lim.yaw_kp, ki, cap
        r["integral_bound"] = cap / ki if ki > 0 else 0.0
        r["timestep"] = dt

    def ready(self, target: tuple[float, float], dt: float) -> None:
        """Load a clipped (v, omega) ``target`` for substeps of ``dt`` s."""
        r = self.record[0]
        if dt != r["timestep"]:
            self.set_timestep(dt)
        r["target_v"], r["target_omega"] = target

    @property
    def v(self) -> float:
        return float(self.record[0]["v"])

    @property
    def omega(self) -> float:
        return float(self.record[0]["omega"])

    @property
    def yaw_integral(self) -> float:
        return float(self.record[0]["yaw_integral"])

    @property
    def command(self) -> np.ndarray:
        return np.array([self.v, self.omega])

    def reset(self) -> None:
        r = self.record[0]
        r["v"] = r["omega"] = r["yaw_integral"] = 0.0

    def clip_target(self, v: float, omega: float) -> np.ndarray:
        return np.array(self.clip(v, omega))

    def clip(self, v: float, omega: float) -> tuple[float, float]:
        """(v, omega) within the speed limits, as floats."""
        lim = self._limits
        return (min(max(float(v), -lim.max_linear_speed), lim.max_linear_speed),
                min(max(float(omega), -lim.max_angular_speed), lim.max_angular_speed))

    def wheel_speeds(self, command: np.ndarray | None = None) -> np.ndarray:
        """Wheel angular speeds (rad/s) in WHEEL_NAMES order for a (v, omega) command, without the gyro
        loop (the kinematics alone)."""
        v, omega = (self.v, self.omega) if command is None else command
        half = 0.5 * self._limits.effective_separation
        return (v - WHEEL_SIDE * omega * half) / self._limits.wheel_radius


class JackalBundle(NamedTuple):
    """What the compiled step reads and writes of the Jackal, by name (built once per model and data)."""

    ctrl: np.ndarray  # data.ctrl
    qpos: np.ndarray  # data.qpos
    qvel: np.ndarray  # data.qvel
    wheels: np.ndarray  # (4,) actuator ids in WHEEL_NAMES order: front left, front right, rear left, rear right
    qpos_adr: int  # the free joint's first qpos (x)
    qvel_adr: int  # its first dof (vx); + 5 is the yaw rate
    drive: np.ndarray  # the SkidSteerDrive's DRIVE_RECORD


@numba.njit(cache=True)
def drive_substep(robot):
    """The Jackal's hook before each physics substep: the drive law on the gyro's yaw rate, into the wheels."""
    left, right = drive_law(robot.drive, robot.qvel[robot.qvel_adr + 5])
    robot.ctrl[robot.wheels[0]] = left
    robot.ctrl[robot.wheels[2]] = left
    robot.ctrl[robot.wheels[1]] = right
    robot.ctrl[robot.wheels[3]] = right


class JackalHandles:
    """Indices of the Jackal's elements in a compiled model, looked up by name once."""

    def __init__(self, model: mujoco.MjModel, prefix: str = ""):
        def _id(kind: mujoco.mjtObj, name: str) -> int:
            idx = mujoco.mj_name2id(model, kind, prefix + name)
            if idx < 0:
                raise ValueError(f"the model has no {kind.name[6:].lower()} named {prefix + name!r}")
            return idx

        self.body = _id(mujoco.mjtObj.mjOBJ_BODY, "jackal")
        self.root_joint = _id(mujoco.mjtObj.mjOBJ_JOINT, "root")
        self.qpos_adr = int(model.jnt_qposadr[self.root_joint])
        self.qvel_adr = int(model.jnt_dofadr[self.root_joint])
        self.actuators = np.array([_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in WHEEL_NAMES])
        self.lidar_site = _id(mujoco.mjtObj.mjOBJ_SITE, "lidar")
        self.camera_site = _id(mujoco.mjtObj.mjOBJ_SITE, "camera")
        self.imu_site = _id(mujoco.mjtObj.mjOBJ_SITE, "imu")
        self.camera = _id(mujoco.mjtObj.mjOBJ_CAMERA, "robot_camera")
        # Every body of the robot's subtree, and their geoms: for "the robot never sees itself" and
        # for telling robot contacts apart.
        bodies = [b for b in range(model.nbody) if self._in_subtree(model, b, self.body)]
        self.bodies = np.array(bodies)
        self.geoms = np.flatnonzero(np.isin(model.geom_bodyid, self.bodies))

    @staticmethod
    def _in_subtree(model: mujoco.MjModel, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(model.body_parentid[body])
        return root == 0

    def pose2d(self, data: mujoco.MjData) -> np.ndarray:
        """(x, y, yaw) of base_link in the world."""
        # Plain floats: this runs several times per step, where numpy's per-call cost dominates.
        a = self.qpos_adr
        x, y, _, w, qx, qy, qz = data.qpos[a:a + 7].tolist()
        yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return np.array([x, y, yaw])

    def body_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """(v forward, v lateral, omega yaw) in the robot frame."""
        yaw = float(self.pose2d(data)[2])
        b = self.qvel_adr
        vx, vy, _, _, _, wz = data.qvel[b:b + 6].tolist()
        c, s = math.cos(yaw), math.sin(yaw)
        # The free joint's angular velocity is in the body frame; its z is the yaw rate on flat ground.
        return np.array([c * vx + s * vy, -s * vx + c * vy, wz])

    def bundle(self, data: mujoco.MjData, drive: SkidSteerDrive) -> JackalBundle:
        return JackalBundle(data.ctrl, data.qpos, data.qvel, np.asarray(self.actuators, np.int64), int(self.qpos_adr),
                            int(self.qvel_adr), drive.record)

    def set_pose2d(self, model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        a = self.qpos_adr
        data.qpos[a:a + 3] = (x, y, 0.0635)
        data.qpos[a + 3:a + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        data.qvel[self.qvel_adr:self.qvel_adr + 6] = 0.0


def drive_substeps(model: mujoco.MjModel, data: mujoco.MjData, robot: JackalHandles, drive: SkidSteerDrive,
                   target: np.ndarray, n_substeps: int, before_step: Callable[[int], None] | None = None) -> None:
    """Step the physics ``n_substeps`` times from Python, driving the wheels toward the (v, omega)
    ``target`` with :func:`drive_law`; ``before_step(k)``, if given, runs before substep k (1-based),
    e.g. to move other bodies. The reference for the compiled substep loop (``sim/step.py``)."""
    drive.ready((float(target[0]), float(target[1])), model.opt.timestep)
    bundle = robot.bundle(data, drive)
    for k in range(1, n_substeps + 1):
        if before_step is not None:
            before_step(k)
        drive_substep(bundle)
        mujoco.mj_step(model, data)
