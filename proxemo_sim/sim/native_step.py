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
import os

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types

from proxemo_sim.sim.pedestrians import pose_person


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


if _MJ_STEP is not None:
    _mj_step = _MJ_STEP

    @numba.njit(cache=True)
    def _substeps(model_addr, data_addr, n_sub, ctrl, qvel, wheels, yaw_index, params, state, near, previous, final,
                  head_offset, geoms, mocap, geom_pos, geom_quat, mocap_pos, mocap_quat):
        half, inv_r, dv, dw, tv, tw, kp, ki, cap, bound, dt = (params[0], params[1], params[2], params[3], params[4],
                                                               params[5], params[6], params[7], params[8], params[9],
                                                               params[10])
        v, w, integral = state[0], state[1], state[2]
        fl, fr, rl, rr = wheels[0], wheels[1], wheels[2], wheels[3]
        joints = np.empty((previous.shape[1], 3))
        for k in range(1, n_sub + 1):
            frac = k / n_sub
            for i in range(near.size):
                p = near[i]
                for j in range(joints.shape[0]):
                    for c in range(3):
                        joints[j, c] = previous[p, j, c] + frac * (final[p, j, c] - previous[p, j, c])
                pose_person(p, joints, head_offset, geoms, mocap, geom_pos, geom_quat, mocap_pos, mocap_quat)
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
            _mj_step(model_addr, data_addr)
        state[0], state[1], state[2] = v, w, integral


class SubstepLoop:
    """``jackal.drive_substeps`` plus posing the pedestrians ``near`` at every substep, for one
    model and data. The arrays the loop reads are looked up once here: the call happens every
    control step, where each Python-side lookup and allocation shows."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, robot, drive, bodies) -> None:
        self.model, self.data, self.drive = model, data, drive
        self._set_params(model.opt.timestep)
        self._state = np.zeros(3)
        self._head = (model._address, data._address)
        self._robot = (data.ctrl, data.qvel, np.asarray(robot.actuators, np.int64), int(robot.qvel_adr + 5))
        self._arrays = (bodies.head_offset, bodies.geoms, bodies.mocap, model.geom_pos, model.geom_quat,
                        data.mocap_pos, data.mocap_quat)

    def _set_params(self, dt: float) -> None:
        lim = self.drive.limits
        self._dt = dt
        ki, cap = lim.yaw_ki, lim.yaw_boost_limit
        self._params = np.array([0.5 * lim.effective_separation, 1.0 / lim.wheel_radius, lim.max_linear_accel * dt,
                                 lim.max_angular_accel * dt, 0.0, 0.0, lim.yaw_kp, ki, cap,
                                 cap / ki if ki > 0 else 0.0, dt])

    def run(self, target: np.ndarray, n_substeps: int, near: np.ndarray, previous: np.ndarray,
            final: np.ndarray) -> None:
        """Substeps toward the (v, omega) ``target``; ``near``: pedestrian indices (may be empty)
        whose joints are interpolated from ``previous`` to ``final`` across the substeps."""
        if self.model.opt.timestep != self._dt:
            self._set_params(self.model.opt.timestep)
        drive, params, state = self.drive, self._params, self._state
        params[4], params[5] = float(target[0]), float(target[1])
        state[0], state[1], state[2] = drive.v, drive.omega, drive._yaw_integral
        if near.dtype != np.int64:
            near = near.astype(np.int64)
        if previous.dtype != np.float64 or not previous.flags.c_contiguous:
            previous = np.ascontiguousarray(previous, np.float64)
        if final.dtype != np.float64 or not final.flags.c_contiguous:
            final = np.ascontiguousarray(final, np.float64)
        _substeps(*self._head, int(n_substeps), *self._robot, params, state, near, previous, final, *self._arrays)
        drive.v, drive.omega, drive._yaw_integral = float(state[0]), float(state[1]), float(state[2])
