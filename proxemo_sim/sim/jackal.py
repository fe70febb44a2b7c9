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

import mujoco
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


class SkidSteerDrive:
    """Rate-limits a (v, omega) command and converts it into wheel-speed targets (rad/s).

    Skid steering turns by dragging the wheels sideways. MuJoCo's soft contacts let the wheels
    slip more than rubber on concrete does, so the open-loop kinematics reach only about 45% of the
    commanded yaw rate in place (measured; see ``assets/jackal/README.md``). The drive therefore closes
    a PI loop on the IMU gyro's yaw rate, as a robot fusing its gyro into odometry would; set
    ``yaw_kp = yaw_ki = 0`` for the bare kinematics.
    """

    def __init__(self, limits: JackalLimits | None = None):
        self.limits = limits or JackalLimits()
        # The rate-limited command currently applied (v, omega), as plain floats: this runs every
        # physics substep, where numpy's per-call overhead would cost more than the arithmetic.
        self.v = 0.0
        self.omega = 0.0
        self._yaw_integral = 0.0

    @property
    def command(self) -> np.ndarray:
        return np.array([self.v, self.omega])

    def reset(self) -> None:
        self.v = self.omega = self._yaw_integral = 0.0

    def clip_target(self, v: float, omega: float) -> np.ndarray:
        return np.array(self.clip(v, omega))

    def clip(self, v: float, omega: float) -> tuple[float, float]:
        """(v, omega) within the speed limits, as floats."""
        lim = self.limits
        return (min(max(float(v), -lim.max_linear_speed), lim.max_linear_speed),
                min(max(float(omega), -lim.max_angular_speed), lim.max_angular_speed))

    def advance(self, target: np.ndarray, dt: float) -> np.ndarray:
        """Move the applied command toward ``target`` within the acceleration limits over ``dt``."""
        lim = self.limits
        dv, dw = lim.max_linear_accel * dt, lim.max_angular_accel * dt
        self.v += min(max(float(target[0]) - self.v, -dv), dv)
        self.omega += min(max(float(target[1]) - self.omega, -dw), dw)
        return self.command

    def yaw_corrected(self, measured_yaw_rate: float, dt: float) -> np.ndarray:
        """The applied command with omega corrected by the gyro loop over ``dt``."""
        return np.array([self.v, self._corrected_omega(float(measured_yaw_rate), dt)])

    def _corrected_omega(self, measured_yaw_rate: float, dt: float) -> float:
        lim = self.limits
        error = self.omega - measured_yaw_rate
        cap = lim.yaw_boost_limit
        if lim.yaw_ki > 0:
            # Clamp the integral so it can never ask for more than the cap (anti wind-up).
            bound = cap / lim.yaw_ki
            self._yaw_integral = min(max(self._yaw_integral + error * dt, -bound), bound)
        boost = min(max(lim.yaw_kp * error + lim.yaw_ki * self._yaw_integral, -cap), cap)
        return self.omega + boost

    def wheel_speeds(self, command: np.ndarray | None = None) -> np.ndarray:
        """Wheel angular speeds (rad/s) in WHEEL_NAMES order for a (v, omega) command."""
        v, omega = (self.v, self.omega) if command is None else command
        half = 0.5 * self.limits.effective_separation
        return (v - WHEEL_SIDE * omega * half) / self.limits.wheel_radius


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

    def set_pose2d(self, model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        a = self.qpos_adr
        data.qpos[a:a + 3] = (x, y, 0.0635)
        data.qpos[a + 3:a + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        data.qvel[self.qvel_adr:self.qvel_adr + 6] = 0.0


def drive_substeps(model: mujoco.MjModel, data: mujoco.MjData, robot: JackalHandles, drive: SkidSteerDrive,
                   target: np.ndarray, n_substeps: int, before_step: Callable[[int], None] | None = None) -> None:
    """Step the physics ``n_substeps`` times, driving the wheels toward the (v, omega) ``target``.

    ``before_step(k)``, if given, runs before substep k (1-based), e.g. to move other bodies.

    The same arithmetic as :meth:`SkidSteerDrive.advance` and ``yaw_corrected``, inlined on local
    floats: at 20 substeps per control step the method calls cost more than the physics.
    """
    dt = model.opt.timestep
    lim = drive.limits
    fl, fr, rl, rr = (int(a) for a in robot.actuators)  # WHEEL_NAMES order: left, right, left, right
    yaw_rate = robot.qvel_adr + 5
    half = 0.5 * lim.effective_separation
    inv_r = 1.0 / lim.wheel_radius
    dv, dw = lim.max_linear_accel * dt, lim.max_angular_accel * dt
    tv, tw = float(target[0]), float(target[1])
    kp, ki, cap = lim.yaw_kp, lim.yaw_ki, lim.yaw_boost_limit
    bound = cap / ki if ki > 0 else 0.0
    v, w, integral = drive.v, drive.omega, drive._yaw_integral
    ctrl, qvel = data.ctrl, data.qvel
    for k in range(1, n_substeps + 1):
        if before_step is not None:
            before_step(k)
        v += min(max(tv - v, -dv), dv)
        w += min(max(tw - w, -dw), dw)
        error = w - qvel[yaw_rate]
        if ki > 0:
            integral = min(max(integral + error * dt, -bound), bound)
        omega = w + min(max(kp * error + ki * integral, -cap), cap)
        ctrl[fl] = ctrl[rl] = (v - omega * half) * inv_r
        ctrl[fr] = ctrl[rr] = (v + omega * half) * inv_r
        mujoco.mj_step(model, data)
    drive.v, drive.omega, drive._yaw_integral = v, w, integral
