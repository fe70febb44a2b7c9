"""One control step of the world as one compiled call, composed of the entities' hooks.

A control step is: the crowd's social forces move everyone (``crowd.crowd_step``), their gaits follow
(``generator.advance_gaits``, once, or at the camera's 30 Hz when it needs the frames), their bodies are
posed (``pedestrians.pose_all``), people whose bodies overlap are moved out of each other where the bodies are
solid (``solid_bodies``, v6), those beyond the contact range leave MuJoCo's broadphase
(``pedestrians.cull_far``), and the physics runs its substeps, each preceded by the Jackal's drive law
(``jackal.drive_substep``) and by posing the near pedestrians on the way to their new joints
(``pedestrians.pose_near``); then the collision masks come back (``pedestrians.restore_masks``). Each
entity owns its state as a named bundle (``JackalBundle``, ``CrowdBundle``, ``GaitBundle``,
``BodiesBundle``, and here ``PhysicsBundle`` and ``StepBuffers``) built once per episode.

:func:`control_step` is that composition inside one numba function, which calls ``mj_step`` from
MuJoCo's shared library (loaded into LLVM's symbol table, linked by name) on the addresses of the model
and data the Python bindings own: in Python the per-substep work costs about as much as ``mj_step``
itself. ``World.step_impl`` picks how a step runs: "compiled" (this, the production path), "staged"
(the same hooks called one by one from Python, so that the bench can time each), or "python" (the
reference: the same hooks from Python with the substeps in a Python loop over ``mujoco.mj_step``). All
three give the same states bit for bit (``tests/test_control_step.py``).

If MuJoCo's library cannot be found (a platform or build where it is not a separate file), or
``PROXEMO_SIM_NATIVE_STEP=0`` is set, ``available()`` is False and the world runs "python". The symbol
is resolved by name in each process, so the compiled loop is cached on disk like the other kernels.
MuJoCo errors (``mju_error``) inside this loop cannot become Python exceptions; the scenes here stay far
from the limits that raise them (arena size, contact count).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
from typing import NamedTuple

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types

from proxemo_sim.gait.generator import advance_gaits, shift_gait
from proxemo_sim.sim.crowd import crowd_displace, crowd_positions, crowd_step
from proxemo_sim.sim.jackal import drive_substep
from proxemo_sim.sim.pedestrians import body_overlap_moves, cull_far, pose_all, pose_near, restore_masks

# What control_step returns (0: the step ran).
STEP_OK, STEP_ROBOT_NOT_FINITE, STEP_CROWD_NOT_FINITE, STEP_JOINTS_NOT_FINITE = range(4)
STEP_IMPLS = ("compiled", "staged", "python")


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
    """Whether the compiled substeps can call MuJoCo (else only the "python" step runs)."""
    return _MJ_STEP is not None


# MuJoCo's sensors (the Jackal's IMU: its accelerometer needs the whole-body accelerations and forces
# after the constraint solve) cost about 1.5 us a physics step here, and nothing reads them between
# two control steps: the compiled loop switches them off for all substeps but the last, so
# ``data.sensordata`` after a control step holds what it always held. The physics never reads
# sensors, so states are the same (tests/test_control_step.py).
SENSORS_AT_LAST_SUBSTEP = os.environ.get("PROXEMO_SIM_SENSORS_EVERY_SUBSTEP", "0") != "1"
_SENSOR_BIT = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


class PhysicsBundle(NamedTuple):
    """MuJoCo's side of the compiled step."""

    model: int  # address of the mjModel
    data: int  # address of the mjData
    disable_flags: np.ndarray  # (1,) int32 view of model.opt.disableflags (or a scratch word)
    skip_bits: int  # flags switched off for every substep but the last (the sensors), or 0


class StepBuffers(NamedTuple):
    """One episode's scratch arrays and this step length's counts, for :func:`control_step`."""

    dt: float  # s, the control step
    n_substeps: int  # physics substeps in it
    n_frames: int  # gait frames in it: 1, or the camera's frames
    start: np.ndarray  # (N, 2) the crowd's positions before the step (for the camera's frames)
    positions: np.ndarray  # (N, 2) after it
    velocities: np.ndarray  # (N, 2)
    between: np.ndarray  # (N, 2) the roots at one of the camera's frames
    scratch: np.ndarray  # (16, 3) one person's interpolated joints
    moves: np.ndarray  # (N, 2) the moves that take people out of each other's bodies
    advance: bool  # True (from Python: numba would compile a literal as another specialisation)


# Passes of solid_bodies: a move the walls cut short (a person against a door jamb) is measured and tried again,
# so that the free partner takes the rest (each pass halves what a pinned pair still overlaps).
SOLID_PASSES = 3


@numba.njit(cache=True)
def solid_bodies(crowd, gait, bodies, frames, positions, velocities, moves):
    """The bodies' hook after posing (with ``bodies.solid_rounds`` > 0): people whose posed bodies overlap are
    moved apart (``pedestrians.body_overlap_moves``) as far as the crowd's walls allow (``crowd.crowd_displace``:
    ``positions`` and ``velocities`` become the crowd's after it); their gaits' world-frame state
    (``generator.shift_gait``) and the step's gait frames move with them (the camera's frames in between by their
    share of the step, so the bodies are clear of each other at the end of the step, not necessarily in between)
    and the bodies are posed again; up to ``SOLID_PASSES`` times while anyone still overlaps and can move.
    Returns whether anyone moved."""
    n = positions.shape[0]
    if bodies.solid_rounds == 0 or n < 2:
        return False
    anyone = False
    n_frames = frames.shape[0]
    for _ in range(SOLID_PASSES):
        left = body_overlap_moves(bodies, moves)
        wanted = False
        for i in range(n):
            wanted |= moves[i, 0] != 0.0 or moves[i, 1] != 0.0
        if not wanted:
            break
        before = bodies.roots  # free again: body_overlap_moves's scratch
        for i in range(n):
            before[i, 0], before[i, 1] = positions[i, 0], positions[i, 1]
        crowd_displace(crowd, moves, positions, velocities)
        moved, cut = False, left > 0.0
        for i in range(n):
            mx, my = positions[i, 0] - before[i, 0], positions[i, 1] - before[i, 1]
            cut |= abs(mx - moves[i, 0]) > 1e-9 or abs(my - moves[i, 1]) > 1e-9  # the crowd held someone back
            if mx == 0.0 and my == 0.0:
                continue
            moved = True
            shift_gait(gait, i, mx, my)
            for f in range(n_frames):
                frac = (f + 1) / n_frames
                for j in range(frames.shape[2]):
                    frames[f, i, j, 0] += frac * mx
                    frames[f, i, j, 1] += frac * my
        if not moved:
            break
        anyone = True
        pose_all(bodies, frames[n_frames - 1])
        if not cut:  # every move applied in full, and they leave everyone clear: no need to look again
            break
    return anyone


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


def physics_bundle(model: mujoco.MjModel, data: mujoco.MjData) -> PhysicsBundle:
    flags = disable_flags_view(model)
    if flags is not None and SENSORS_AT_LAST_SUBSTEP:
        return PhysicsBundle(model._address, data._address, flags, _SENSOR_BIT)
    return PhysicsBundle(model._address, data._address, np.zeros(1, np.int32), 0)  # a scratch word: nothing switched


if _MJ_STEP is not None:
    _mj_step = _MJ_STEP
    # numba's on-disk cache (cache=True) checks only this file's timestamp, but these functions compile the
    # entities' kernels into themselves: after editing a kernel of crowd, gait, pedestrians or jackal in a
    # checkout, delete proxemo_sim/sim/__pycache__/*.nb[ic] (or touch this file), or the old kernel keeps
    # running here (a fresh clone or install has no cache; tests/test_control_step.py would show the mismatch).

    @numba.njit(cache=True)
    def substeps(physics, robot, bodies, n_substeps, near, previous, final, scratch):
        """The physics substeps of one control step: before each, the Jackal's drive law and the ``near``
        pedestrians (indices) posed on their way from ``previous`` to ``final`` joints."""
        flags = physics.disable_flags[0]
        for k in range(1, n_substeps + 1):
            pose_near(bodies, near, previous, final, k / n_substeps, scratch)
            drive_substep(robot)
            # Sensors only where anyone can read them, at the last substep (see SENSORS_AT_LAST_SUBSTEP).
            physics.disable_flags[0] = flags if k == n_substeps else flags | physics.skip_bits
            _mj_step(physics.model, physics.data)
        physics.disable_flags[0] = flags

    @numba.njit(cache=True)
    def control_step(physics, robot, crowd, gait, bodies, buffers, previous, frames, target_v, target_omega):
        """One control step (the module docstring's composition) in one call, driving toward the clipped
        (``target_v``, ``target_omega``): ``previous`` (N, 16, 3), the joints before it; ``frames``
        (n_frames, N, 16, 3) gets the gait frames, the last being the new joints. Returns a ``STEP_*`` code."""
        drive = robot.drive[0]
        drive.target_v, drive.target_omega = target_v, target_omega
        rx, ry = robot.qpos[robot.qpos_adr], robot.qpos[robot.qpos_adr + 1]
        vx, vy = robot.qvel[robot.qvel_adr], robot.qvel[robot.qvel_adr + 1]
        if not math.isfinite(rx + ry + vx + vy):
            return STEP_ROBOT_NOT_FINITE
        n_frames, start, positions = buffers.n_frames, buffers.start, buffers.positions
        if n_frames > 1:
            crowd_positions(crowd, start, buffers.velocities)
        crowd_step(crowd, rx, ry, vx, vy, positions, buffers.velocities)
        if n_frames == 1:
            if not advance_gaits(gait, buffers.dt, positions, buffers.velocities, frames[0], buffers.advance):
                return STEP_CROWD_NOT_FINITE
        else:
            # The camera's frames: roots moved linearly from start to the new positions.
            between = buffers.between
            for f in range(n_frames):
                frac = (f + 1) / n_frames
                for i in range(positions.shape[0]):
                    for c in range(2):
                        between[i, c] = start[i, c] + frac * (positions[i, c] - start[i, c])
                if not advance_gaits(gait, buffers.dt / n_frames, between, buffers.velocities, frames[f],
                                     buffers.advance):
                    return STEP_CROWD_NOT_FINITE
        final = frames[n_frames - 1]
        if not pose_all(bodies, final):
            return STEP_JOINTS_NOT_FINITE
        solid_bodies(crowd, gait, bodies, frames, positions, buffers.velocities, buffers.moves)
        cull_far(bodies, previous, rx, ry)
        substeps(physics, robot, bodies, buffers.n_substeps, np.flatnonzero(bodies.near), previous, final,
                 buffers.scratch)
        restore_masks(bodies)
        return STEP_OK


def control_step_entry(*example_args):
    """:func:`control_step` compiled for arguments of these types, as a function that skips numba's
    per-call type dispatch (about 15 us for the bundles here). Later calls must pass the same types:
    the same bundle classes with C-contiguous float64 joints."""
    return control_step.compile(tuple(numba.typeof(arg) for arg in example_args))
