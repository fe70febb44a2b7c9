"""A control step's physics substeps in one compiled loop.

Between two control steps the simulation runs 20 MuJoCo steps; before each, the skid-steer drive
updates the wheel commands from the gyro (rate limits, yaw-rate PI loop) and the pedestrians near
the robot are re-posed (joints interpolated between the control steps). In Python this per-substep
work costs about as much as ``mj_step`` itself. Here the whole loop is one numba function that calls
``mj_step`` from MuJoCo's shared library (loaded into LLVM's symbol table, linked by name), on the
addresses of the model and data the Python bindings own. The arithmetic is the same, operation for operation, as
:func:`proxemo_sim.sim.jackal.drive_substeps` and the Python posing path, so both give identical
states (``tests/test_native_step.py``).

If MuJoCo's library cannot be found (a platform or build where it is not a separate file), or
``PROXEMO_SIM_NATIVE_STEP=0`` is set, ``available()`` is False and callers use the Python loop.
The symbol is resolved by name in each process, so the compiled loop is cached on disk like the
other kernels. MuJoCo errors (``mju_error``) inside this loop cannot become Python exceptions; the
scenes here stay far from the limits that raise them (arena size, contact count).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types

from proxemo_sim.gait.generator import _crowd_kernel
from proxemo_sim.sim import _crowd_kernels as crowd_kernels
from proxemo_sim.sim._world_kernels import cull
from proxemo_sim.sim.pedestrians import _pose_kernel, pose_person

# What control_step returns (0: the step ran).
STEP_OK, STEP_ROBOT_NOT_FINITE, STEP_CROWD_NOT_FINITE, STEP_JOINTS_NOT_FINITE = range(4)


def _load_mj_step():
    if os.environ.get("PROXEMO_SIM_NATIVE_STEP", "1") == "0":
        return None
    folder = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")) +
                   glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    for path in names:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        if mujoco.mj_version() != lib.mj_version():  # the bindings' own library, not another copy
            continue
        llvmlite.binding.load_library_permanently(path)
        return types.ExternalFunction("mj_step", types.void(types.uintp, types.uintp))  # (mjModel*, mjData*)
    return None


_MJ_STEP = _load_mj_step()


def available() -> bool:
    return _MJ_STEP is not None


# MuJoCo's sensors (the Jackal's IMU: its accelerometer needs the whole-body accelerations and forces
# after the constraint solve) cost about 1.5 us a physics step here, and nothing reads them between
# two control steps: the compiled loop switches them off for all substeps but the last, so
# ``data.sensordata`` after a control step holds what it always held. The physics never reads
# sensors, so states are the same (tests/test_native_step.py).
SENSORS_AT_LAST_SUBSTEP = os.environ.get("PROXEMO_SIM_SENSORS_EVERY_SUBSTEP", "0") != "1"
_SENSOR_BIT = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


def disable_flags_view(model: mujoco.MjModel) -> np.ndarray | None:
    """A one-element int32 array over ``model.opt.disableflags``, for the compiled loop to switch a
    flag per substep. The bindings give no address for it, so it is found: the word of the model's
    struct that follows the field through two different values. None if that fails."""
    original = int(model.opt.disableflags)
    words = np.ctypeslib.as_array((ctypes.c_int32 * _SCANNED_WORDS).from_address(model._address))
    try:
        found = None
        for probe in (0x2AAAA, 0x15555):
            before = words.copy()
            model.opt.disableflags = probe
            changed = np.flatnonzero(words != before) if found is None else np.array([found])
            if changed.size != 1 or words[changed[0]] != probe:
                return None
            found = int(changed[0])
            model.opt.disableflags = original
            if words[found] != original:
                return None
    finally:
        model.opt.disableflags = original
    word = (ctypes.c_int32 * 1).from_address(model._address + 4 * found)
    word.model = model  # the view's buffer keeps the model (and so the memory under it) alive
    return np.ctypeslib.as_array(word)


_SCANNED_WORDS = 512  # 2 KB from the start of mjModel: its sizes and then mjOption lie within


if _MJ_STEP is not None:
    _mj_step = _MJ_STEP

    @numba.njit(cache=True)
    def _substeps(model_addr, data_addr, n_sub, ctrl, qvel, wheels, yaw_index, params, state, near, previous, final,
                  head_offset, shin_extension, geoms, mocap, geom_pos, geom_quat, mocap_pos, mocap_quat, disable_flags,
                  skip_bits):
        half, inv_r, dv, dw, tv, tw, kp, ki, cap, bound, dt = (params[0], params[1], params[2], params[3], params[4],
                                                               params[5], params[6], params[7], params[8], params[9],
                                                               params[10])
        v, w, integral = state[0], state[1], state[2]
        fl, fr, rl, rr = wheels[0], wheels[1], wheels[2], wheels[3]
        joints = np.empty((previous.shape[1], 3))
        flags = disable_flags[0]
        for k in range(1, n_sub + 1):
            frac = k / n_sub
            for i in range(near.size):
                p = near[i]
                for j in range(joints.shape[0]):
                    for c in range(3):
                        joints[j, c] = previous[p, j, c] + frac * (final[p, j, c] - previous[p, j, c])
                pose_person(p, joints, head_offset, shin_extension, geoms, mocap, geom_pos, geom_quat, mocap_pos,
                            mocap_quat)
            v += min(max(tv - v, -dv), dv)
            w += min(max(tw - w, -dw), dw)
            error = w - qvel[yaw_index]
            if ki > 0:
                integral = min(max(integral + error * dt, -bound), bound)
            omega = w + min(max(kp * error + ki * integral, -cap), cap)
            left = (v - omega * half) * inv_r
            right = (v + omega * half) * inv_r
            ctrl[fl] = left
            ctrl[rl] = left
            ctrl[fr] = right
            ctrl[rr] = right
            # Sensors only where anyone can read them, at the last substep (see SENSORS_AT_LAST_SUBSTEP).
            disable_flags[0] = flags if k == n_sub else flags | skip_bits
            _mj_step(model_addr, data_addr)
        disable_flags[0] = flags
        state[0], state[1], state[2] = v, w, integral

    @numba.njit(cache=True)
    def _control_step(model_addr, data_addr, n_sub, ctrl, qpos, qvel, wheels, yaw_index, qpos_adr, qvel_adr, params,
                      state, cbuf, fbuf, ibuf, reached, waypoints, crowd_substeps, dt, const, coef, same_angle,
                      fk, noise, gait_state, feet, flags, positions, velocities, advance, previous, joints,
                      head_offset, shin_extension, geoms, mocap, n_active, geom_pos, geom_quat, mocap_pos, mocap_quat,
                      park_depth,
                      range_sq, cull_far, ped_contype, ped_conaffinity, body_ids, body_contype, body_conaffinity, near,
                      disable_flags, skip_bits):
        """``World.step`` without a camera, in one call: the crowd moves (``crowd.step``), the gaits
        follow into ``joints`` (``CrowdGait.step``), the bodies are posed, pedestrians beyond the
        contact range leave the broadphase (from ``previous``, their joints before the step), the
        substeps run (:func:`_substeps`) and the collision masks are restored. The same calls, in
        the same order, as the Python path; returns a ``STEP_*`` code."""
        rx, ry = qpos[qpos_adr], qpos[qpos_adr + 1]
        vx, vy = qvel[qvel_adr], qvel[qvel_adr + 1]
        if not math.isfinite(rx + ry + vx + vy):
            return STEP_ROBOT_NOT_FINITE
        crowd_kernels.step(cbuf, fbuf, ibuf, reached, waypoints, rx, ry, vx, vy, crowd_substeps)
        anchor = crowd_kernels._zb(cbuf, ibuf, crowd_kernels.Z_ANCHOR)
        vel = crowd_kernels._zb(cbuf, ibuf, crowd_kernels.Z_VEL)
        for i in range(positions.shape[0]):
            positions[i, 0], positions[i, 1] = anchor[i].real, anchor[i].imag
            velocities[i, 0], velocities[i, 1] = vel[i].real, vel[i].imag
        if not _crowd_kernel(dt, positions, velocities, const, coef, same_angle, fk, noise, gait_state, feet, flags,
                             joints, advance):
            return STEP_CROWD_NOT_FINITE
        if not _pose_kernel(joints, head_offset, shin_extension, geoms, mocap, n_active, geom_pos, geom_quat,
                            mocap_pos, mocap_quat, park_depth):
            return STEP_JOINTS_NOT_FINITE
        cull(previous, n_active, rx, ry, range_sq, cull_far, ped_contype, ped_conaffinity, body_ids, body_contype,
             body_conaffinity, near)
        _substeps(model_addr, data_addr, n_sub, ctrl, qvel, wheels, yaw_index, params, state,
                  np.flatnonzero(near), previous, joints, head_offset, shin_extension, geoms, mocap, geom_pos,
                  geom_quat,
                  mocap_pos, mocap_quat, disable_flags, skip_bits)
        for i in range(body_ids.size):
            body_contype[body_ids[i]] = ped_contype[i]
            body_conaffinity[body_ids[i]] = ped_conaffinity[i]
        return STEP_OK


class SubstepLoop:
    """``jackal.drive_substeps`` plus posing the pedestrians ``near`` at every substep, for one
    model and data. The arrays the loop reads are looked up once here: the call happens every
    control step, where each Python-side lookup and allocation shows."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, robot, drive, bodies) -> None:
        self.model, self.data, self.drive = model, data, drive
        self._opt = model.opt  # a live view of the options (each model.opt builds a new one)
        self._set_params(model.opt.timestep)
        self._state = np.zeros(3)
        self._head = (model._address, data._address)
        self._robot = (data.ctrl, data.qvel, np.asarray(robot.actuators, np.int64), int(robot.qvel_adr + 5))
        self._robot_step = (data.ctrl, data.qpos, data.qvel, self._robot[2], self._robot[3], int(robot.qpos_adr),
                            int(robot.qvel_adr))
        self._arrays = (bodies.head_offset, bodies.shin_extension, bodies.geoms, bodies.mocap, model.geom_pos,
                        model.geom_quat, data.mocap_pos, data.mocap_quat)
        flags = disable_flags_view(model)
        self.sensors_at_last_substep = flags is not None and SENSORS_AT_LAST_SUBSTEP
        self._flags = ((flags, _SENSOR_BIT) if self.sensors_at_last_substep
                       else (np.zeros(1, np.int32), 0))  # a scratch word: nothing switched

    def _set_params(self, dt: float) -> None:
        lim = self._limits = self.drive.limits
        self._dt = dt
        ki, cap = lim.yaw_ki, lim.yaw_boost_limit
        self._params = np.array([0.5 * lim.effective_separation, 1.0 / lim.wheel_radius, lim.max_linear_accel * dt,
                                 lim.max_angular_accel * dt, 0.0, 0.0, lim.yaw_kp, ki, cap,
                                 cap / ki if ki > 0 else 0.0, dt])

    def run(self, target: np.ndarray, n_substeps: int, near: np.ndarray, previous: np.ndarray,
            final: np.ndarray) -> None:
        """Substeps toward the (v, omega) ``target``; ``near``: pedestrian indices (may be empty)
        whose joints are interpolated from ``previous`` to ``final`` across the substeps."""
        params, state = self._load_drive(target)
        if near.dtype != np.int64:
            near = near.astype(np.int64)
        if previous.dtype != np.float64 or not previous.flags.c_contiguous:
            previous = np.ascontiguousarray(previous, np.float64)
        if final.dtype != np.float64 or not final.flags.c_contiguous:
            final = np.ascontiguousarray(final, np.float64)
        _substeps(*self._head, int(n_substeps), *self._robot, params, state, near, previous, final, *self._arrays,
                  *self._flags)
        self._store_drive()

    def control_step(self, target: tuple[float, float], n_substeps: int, crowd_args: tuple, gait_args: tuple,
                     pose_args: tuple, cull_args: tuple, previous: np.ndarray, joints: np.ndarray) -> int:
        """``World.step``'s compiled path (see :func:`_control_step`); the argument tuples are the
        World's, gathered once per episode. Returns a ``STEP_*`` code."""
        params, state = self._load_drive(target)
        code = _control_step(*self._head, n_substeps, *self._robot_step, params, state, *crowd_args, *gait_args,
                             previous, joints, *pose_args, *cull_args, *self._flags)
        self._store_drive()
        return code

    def _load_drive(self, target) -> tuple[np.ndarray, np.ndarray]:
        """The loop's parameters (refreshed if the timestep or the limits changed) with the (v, omega)
        ``target``, and its state from the drive's."""
        if self._opt.timestep != self._dt or self.drive.limits is not self._limits:
            self._set_params(self._opt.timestep)
        drive, params, state = self.drive, self._params, self._state
        params[4], params[5] = float(target[0]), float(target[1])
        state[0], state[1], state[2] = drive.v, drive.omega, drive._yaw_integral
        return params, state

    def _store_drive(self) -> None:
        drive, state = self.drive, self._state
        drive.v, drive.omega, drive._yaw_integral = float(state[0]), float(state[1]), float(state[2])
