"""The simulated world of one scenario: the compiled scene, the Jackal, the crowd and their step.

Roles follow dm_control: the Jackal and the pedestrians are entities, the scenario's room is the
arena, and navigation (rewards, observations, episode ends) is the task, which lives in
:mod:`proxemo_sim.envs`. The world owns every piece of state that MuJoCo does not: the crowd
model, the gait animator, the drive's rate limiter. Randomness comes only from the generator
passed to :meth:`World.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from proxemo_sim.gait.generator import CrowdGait
from proxemo_sim.sim import _world_kernels, jackal
from proxemo_sim.sim import step as sim_step
from proxemo_sim.sim.arena import PHYSICS_TIMESTEP, WALL_PREFIX, WHEEL_ARMATURE, SceneOptions, build_model
from proxemo_sim.sim.crowd import SocialForceConfig, SocialForceCrowd
from proxemo_sim.sim.pedestrians import PedestrianBodies, cull_far, restore_masks
from proxemo_sim.sim.placement import (  # noqa: F401  (arena_geometry, clearance_to_arena, PlacementError: as before)
    Placement,
    PlacementError,
    arena_geometry,
    clearance_to_arena,
    place_crowd,
    place_robot,
    segment_walls,
)
from proxemo_sim.sim.scenario import Scenario

# Pedestrians' body radius as an agent for the robot's clearance (shoulder half-width).
PEDESTRIAN_RADIUS = 0.25
# Rounds of settling overlapping bodies per step at most (solid_bodies): on every scene with 10 people the
# pair-by-pair settling ends within four (session 10); the bound only guards a pile-up.
SOLID_ROUNDS = 8
_BAD_STATE_WARNINGS = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                         mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)]


_CONTACT_KINDS = {1: "pedestrian", 2: "wall", 3: "obstacle"}
_STEP_ERRORS = {
    sim_step.STEP_CROWD_NOT_FINITE: "positions or velocities contain NaN or infinite values",
    sim_step.STEP_JOINTS_NOT_FINITE: "pedestrian joints contain NaN or inf",
}


@dataclass
class PedestrianState:
    """Ground truth about each pedestrian of the current episode (index = pedestrian id)."""

    emotions: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # EMOTIONS index
    aware: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    desired_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joints: np.ndarray = field(default_factory=lambda: np.zeros((0, 16, 3)))  # world, z up


class World:
    """One scenario's scene and everything that moves in it."""

    def __init__(self, scenario: Scenario, max_pedestrians: int | None = None, timestep: float = PHYSICS_TIMESTEP,
                 wheel_armature: float = WHEEL_ARMATURE, gait_rate: float = 30.0,
                 limits: jackal.JackalLimits | None = None, crowd_config: SocialForceConfig | None = None,
                 render_size: tuple[int, int] = (640, 480), loop_to_start: bool = True,
                 whole_bodies: bool = True, view_from_heading: bool = True, solid_bodies: bool = True):
        """``loop_to_start``: a looping group walks its route back to where each person started (True),
        or, as before version 2, only between its waypoints and goal, so that a group without waypoints
        stops at its goal for good (False; v0 and v1 environments). ``whole_bodies``: pedestrians have a
        chest, hips and shins down to the floor (True), or the capsules of v0 and v1, where the chest
        and hip capsules had zero length and the shins ended at the ankle
        (:meth:`~proxemo_sim.sim.pedestrians.PedestrianBodies.set_bodies`). ``view_from_heading``: a person's
        view group (the truth the classifier is scored on, and the comfort space's) follows the way their
        body faces, the gait's heading (True), or their crowd velocity, which swerves with every push of
        the social forces (False; v0 and v1). ``solid_bodies``: people do not pass through each other's bodies
        (after each step, those whose capsules overlap are moved apart, as far as the crowd's walls allow:
        :func:`~proxemo_sim.sim.step.solid_bodies`; the v6 environments), or they may, their centres kept only
        ``SocialForceConfig.min_center_distance`` apart (False; v0-v5). Fixed for the world's life: the compiled
        step's bundles hold it."""
        self.scenario = scenario
        self._solid_bodies = bool(solid_bodies)
        self.loop_to_start = bool(loop_to_start)
        self.whole_bodies = bool(whole_bodies)
        self.view_from_heading = bool(view_from_heading)
        self.n_pedestrians = scenario.n_pedestrians if max_pedestrians is None else max_pedestrians
        if self.n_pedestrians < 0:
            raise ValueError(f"max_pedestrians must be >= 0, got {max_pedestrians!r}")
        self.model = build_model(scenario, SceneOptions(max_pedestrians=self.n_pedestrians, timestep=timestep,
                                                        wheel_armature=wheel_armature,
                                                        render_width=render_size[0],
                                                        render_height=render_size[1]))
        self.data = mujoco.MjData(self.model)
        self.robot = jackal.JackalHandles(self.model)
        self.drive = jackal.SkidSteerDrive(limits)
        self.pedestrian_bodies = PedestrianBodies(self.model)
        self.segments, self.circles = arena_geometry(scenario)
        self.placement = Placement(scenario, self.segments, self.circles)
        self.crowd = SocialForceCrowd(crowd_config or SocialForceConfig(), self.segments, self.circles,
                                      walls=segment_walls(self.segments))
        self.gait: CrowdGait | None = None
        self.pedestrians = PedestrianState()
        self.floor_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._robot_geom = np.zeros(self.model.ngeom, bool)
        self._robot_geom[self.robot.geoms] = True
        self._geom_owner = np.full(self.model.ngeom, -1, np.int64)  # pedestrian index per geom
        for g, p in self.pedestrian_bodies.geom_owner().items():
            self._geom_owner[g] = p
        self._wall_geom = np.array([(mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
                                    .startswith(WALL_PREFIX) for g in range(self.model.ngeom)])
        self.n_substeps = 0
        # Views of the data kept once (the bindings return the same arrays; the checks run every step).
        self._warning_number = self.data.warning.number
        self._bad_warnings = np.array(_BAD_STATE_WARNINGS, np.int64)
        self._bad_counts = np.zeros(len(_BAD_STATE_WARNINGS), self._warning_number.dtype)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self.robot_state = np.zeros(6)  # filled by after_step: x, y, yaw, v forward, v lateral, yaw rate
        self._touch = np.zeros(2, np.int64)
        self._after_state = (self._warning_number, self._bad_warnings, self._bad_counts, self._qpos, self._qvel,
                             self.robot.qpos_adr, self.robot.qvel_adr)
        self._after_contacts = (self._robot_geom, self.floor_geom, self._geom_owner, self._wall_geom,
                                self.robot_state, self._touch)
        if not (math.isfinite(gait_rate) and gait_rate > 0):
            raise ValueError(f"gait_rate must be a positive number of frames per second, got {gait_rate!r}")
        self.gait_rate = float(gait_rate)
        self.camera_frames = False  # set by whoever needs skeleton frames at gait_rate (the camera)
        # Robot-to-pedestrian distance (m) within which limbs are posed every physics substep:
        # the robot's circumscribed radius, a limb's reach, and two control steps of closing speed.
        self.contact_range = 2.0
        # Collision culling: a pedestrian beyond contact_range cannot touch the robot within one
        # control step, so during the step's substeps its body leaves MuJoCo's broadphase
        # (body_contype/conaffinity 0); the model is whole again between steps, for anyone who
        # moves things and calls mj_forward. Contacts are the same either way (a test compares
        # whole episodes); the broadphase costs about 5 us less per physics step at 10 pedestrians.
        self.cull_far_pedestrians = True
        # How a control step runs (sim/step.py): "compiled" (one call), "staged" (its hooks one by one,
        # to time them) or "python" (the reference, substeps in Python). The same states either way.
        self.step_impl = "compiled" if sim_step.available() else "python"
        self._physics = sim_step.physics_bundle(self.model, self.data) if sim_step.available() else None
        self._robot_bundle = self.robot.bundle(self.data, self.drive)
        self._step_key: tuple | None = None  # what the bundles below were built for
        self._step_entry = None  # control_step compiled for the bundles' types (sim_step.control_step_entry)
        self._bodies_bundle = self._gait_bundle = self._buffers = None
        self._frames_start, self._frames_step = 0.0, 0.0
        self._opt = self.model.opt  # a live view (each model.opt access builds a new one)
        # Skeleton frames of the last step, at the gait rate (what a 30 Hz camera sees): (F, N, 16, 3)
        # and their simulation times.
        self.joint_frames = np.zeros((0, 0, 16, 3))

    # ------------------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode: robot at a random start pose facing roughly along its start yaw range,
        a goal, and the crowd with emotions, bodies and gaits drawn from ``rng``."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))
        self._bad_counts[:] = self._warning_number[self._bad_warnings]
        start, goal, yaw = place_robot(self.placement, rng)
        self.robot.set_pose2d(m, d, start[0], start[1], yaw)
        self.goal = goal
        self.drive.reset()
        crowd = place_crowd(self.placement, rng, start, self.n_pedestrians, self.loop_to_start)
        waypoints, bodies, params = crowd.waypoints, crowd.bodies, crowd.params
        state = PedestrianState(emotions=np.array(crowd.emotions, np.int64), aware=np.array(crowd.aware, bool),
                                desired_speed=np.array([p.speed for p in params]))
        self.pedestrian_bodies.set_bodies(bodies, whole=self.whole_bodies)
        if crowd.positions:
            pos = np.array(crowd.positions)
            first = np.array([w[1] if (len(w) > 1 and np.array_equal(w[0], p)) else w[0]
                              for w, p in zip(waypoints, crowd.positions, strict=True)])
            heading = np.arctan2(first[:, 1] - pos[:, 1], first[:, 0] - pos[:, 0])
            # Everyone is already walking toward their first waypoint when the episode starts.
            velocity = state.desired_speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
            self.crowd.reset(pos, velocity, state.desired_speed, waypoints, state.aware, np.array(crowd.loops, bool))
            self.gait = CrowdGait(bodies, params, np.random.default_rng(rng.integers(2**63)))
            state.joints = self.gait.reset(pos, heading, speeds=state.desired_speed)
        else:
            self.gait = None
            state.joints = np.zeros((0, 16, 3))
        self.pedestrians = state
        self.pedestrian_bodies.pose(d, state.joints)
        self._step_key = None  # the step's bundles belong to this episode's crowd and bodies
        self.joint_frames = state.joints[None].copy()
        self._frames_start, self._frames_step = float(d.time), 0.0
        mujoco.mj_forward(m, d)

    @property
    def solid_bodies(self) -> bool:
        """Whether people are kept out of each other's bodies (set at construction)."""
        return self._solid_bodies

    # ------------------------------------------------------------------------------------------
    @property
    def step_impl(self) -> str:
        return self._step_impl

    @step_impl.setter
    def step_impl(self, value: str) -> None:
        if value not in sim_step.STEP_IMPLS:
            raise ValueError(f"step_impl must be one of {sim_step.STEP_IMPLS}, got {value!r}")
        if value != "python" and not sim_step.available():
            raise ValueError(f"step_impl {value!r} needs MuJoCo's shared library, which was not found "
                             "(or PROXEMO_SIM_NATIVE_STEP=0); use 'python'")
        self._step_impl = value

    def step(self, command: np.ndarray, duration: float) -> None:
        """Drive with the (v, omega) target for ``duration`` s: the pedestrians advance (see
        :meth:`advance_pedestrians`), then the physics runs in substeps of the model's timestep.

        Pedestrians near the robot (within ``contact_range``) are posed at every physics substep,
        their joints interpolated between the two control steps, so that contacts see limbs move
        continuously; the others are posed once per control step, where only the sensors see them.
        The composition is ``sim/step.py``'s; ``step_impl`` picks how it runs.
        """
        target = self.drive.clip(command[0], command[1])
        key = self._ready_bundles(duration)
        if self._step_impl == "compiled" and self.gait is not None:
            self._compiled_step(duration, target)
        else:
            self.drive.ready(target, key[1])
            self._reference_step(duration, target)
        self.n_substeps = self._buffers.n_substeps

    def _ready_bundles(self, duration: float) -> tuple:
        """The bundles for a step of ``duration`` s under the current settings, built when those changed."""
        key = (duration, self._opt.timestep, self.contact_range, self.cull_far_pedestrians, self.camera_frames,
               self.gait_rate)
        if key != self._step_key:
            self._build_bundles(key)
        return key

    def _build_bundles(self, key: tuple) -> None:
        """The bundles of this episode, step length, physics timestep and culling settings (``key``)."""
        duration = key[0]
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"dt must be a positive number of seconds, got {duration!r}")
        n = len(self.pedestrians.joints) if self.gait is not None else 0
        n_frames = self._gait_frames(duration)
        self._buffers = sim_step.StepBuffers(float(duration), max(1, int(round(duration / key[1]))), n_frames,
                                             np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2)),
                                             np.empty((n, 2)), np.empty((16, 3)), np.zeros((n, 2)), True)
        self._bodies_bundle = self.pedestrian_bodies.bundle(self.data, self.contact_range, self.cull_far_pedestrians,
                                                            SOLID_ROUNDS if self._solid_bodies else 0)
        self._gait_bundle = self.gait.bundle() if self.gait is not None else None
        self.drive.set_timestep(key[1])
        self._step_key = key

    def _gait_frames(self, duration: float) -> int:
        """Gait frames in a step of ``duration`` s: the camera's rate when it needs the frames, else one."""
        return max(1, int(round(duration * self.gait_rate))) if self.camera_frames else 1

    def _compiled_step(self, duration: float, target: tuple[float, float]) -> None:
        """:meth:`step` as one compiled call (``sim_step.control_step``)."""
        buffers = self._buffers
        previous = self.pedestrians.joints
        if not previous.flags.c_contiguous:  # the compiled entry's types (a copy never happens in practice)
            previous = np.ascontiguousarray(previous)
        frames = np.empty((buffers.n_frames, *previous.shape))
        start = float(self.data.time)
        args = (self._physics, self._robot_bundle, self.crowd.bundle(duration, jackal.FOOTPRINT_RADIUS),
                self._gait_bundle, self._bodies_bundle, buffers, previous, frames, *target)
        if self._step_entry is None:
            self._step_entry = sim_step.control_step_entry(*args)
        code = self._step_entry(*args)
        if code == sim_step.STEP_ROBOT_NOT_FINITE:
            a, b = self.robot.qpos_adr, self.robot.qvel_adr
            raise ValueError(f"robot state must be finite (a physics fault: reset()), got pos {self._qpos[a:a + 2]}, "
                             f"vel {self._qvel[b:b + 2]}")
        if code != sim_step.STEP_OK:
            raise ValueError(_STEP_ERRORS[code])
        self.joint_frames = frames
        self._frames_start, self._frames_step = start, duration / buffers.n_frames
        self.pedestrians.joints = frames[-1]

    def _reference_step(self, duration: float, target: tuple[float, float]) -> None:
        """:meth:`step` as the same hooks called one by one from Python ("staged"; also without
        pedestrians), with the substeps in a Python loop ("python", the reference)."""
        m, d, bodies, n_sub = self.model, self.data, self._bodies_bundle, self._buffers.n_substeps
        previous = self.pedestrians.joints
        try:  # the collision masks come back whatever fails (as in the compiled control step)
            a = self.robot.qpos_adr
            cull_far(bodies, previous, float(self._qpos[a]), float(self._qpos[a + 1]))
            near = np.flatnonzero(bodies.near)
            self.advance_pedestrians(duration)
            final = self.pedestrians.joints
            if self._step_impl != "python":
                sim_step.substeps(self._physics, self._robot_bundle, bodies, n_sub, near, previous, final,
                                  self._buffers.scratch)
            else:
                before_step = None
                if near.size:
                    # Only the near ones move between control steps; the others stay at ``final``.
                    joints = final.copy()

                    def before_step(k: int) -> None:
                        joints[near] = previous[near] + (k / n_sub) * (final[near] - previous[near])
                        self.pedestrian_bodies.pose(d, joints)

                jackal.drive_substeps(m, d, self.robot, self.drive, target, n_sub, before_step)
        finally:
            restore_masks(bodies)

    def advance_pedestrians(self, duration: float) -> None:
        """The crowd moves once over ``duration``; the gaits follow; the bodies are posed.

        With ``camera_frames`` on, the gaits advance at ``gait_rate`` along the crowd's motion (roots
        interpolated linearly), giving ``joint_frames`` for a 30 Hz camera; otherwise in one step,
        since nothing looks at the frames in between.
        """
        if self.gait is None:
            return
        d = self.data
        robot_xy = d.qpos[self.robot.qpos_adr:self.robot.qpos_adr + 2]
        vel = d.qvel[self.robot.qvel_adr:self.robot.qvel_adr + 2]
        n_frames = self._gait_frames(duration)
        start = self.crowd.positions.copy() if n_frames > 1 else None
        pos, velocity = self.crowd.step(duration, robot_xy, vel, jackal.FOOTPRINT_RADIUS)
        if n_frames == 1:
            frames = self.gait.step(duration, pos, velocity)[None]
        else:
            frames = np.empty((n_frames, len(start), 16, 3))
            for k in range(1, n_frames + 1):
                f = k / n_frames
                frames[k - 1] = self.gait.step(duration / n_frames, start + f * (pos - start), velocity)
        self.pedestrian_bodies.pose(d, frames[-1])
        if self._solid_bodies:
            self._ready_bundles(duration)
            buffers = self._buffers
            positions, velocities = np.array(pos), np.array(velocity)
            sim_step.solid_bodies(self.crowd.bundle(duration, jackal.FOOTPRINT_RADIUS), self._gait_bundle,
                                  self._bodies_bundle, frames, positions, velocities, buffers.moves)
        self.joint_frames = frames
        self._frames_start, self._frames_step = float(d.time), duration / n_frames
        self.pedestrians.joints = frames[-1]

    @property
    def frame_times(self) -> np.ndarray:
        """Simulation times of ``joint_frames`` (the end of each gait frame of the last step)."""
        return self._frames_start + self._frames_step * np.arange(1, len(self.joint_frames) + 1)

    # ------------------------------------------------------------------------------------------
    def robot_contacts(self) -> tuple[bool, str | None, int]:
        """Whether the robot touches anything but the floor: (touching, kind, pedestrian id or -1)."""
        d = self.data
        if d.ncon == 0:
            return False, None, -1
        code, who = _world_kernels.robot_touch(d.contact.geom, d.ncon, self._robot_geom, self.floor_geom,
                                               self._geom_owner, self._wall_geom)
        if code == 0:
            return False, None, -1
        return True, _CONTACT_KINDS[code], int(who)

    def after_step(self) -> tuple[bool, bool, str | None, int]:
        """The checks of every step in one compiled call: (physics fault, touching, kind, pedestrian id),
        the fault being a MuJoCo warning of a bad state (it then resets the state itself, so the robot
        has jumped) or a non-finite state, the contacts as :meth:`robot_contacts`; ``robot_state`` gets
        the robot's (x, y, yaw, v forward, v lateral, yaw rate)."""
        d, touch = self.data, self._touch
        fault = _world_kernels.after_step(*self._after_state, d.contact.geom, d.ncon, *self._after_contacts)
        code = int(touch[0])
        if code == 0:
            return bool(fault), False, None, -1
        return bool(fault), True, _CONTACT_KINDS[code], int(touch[1])

    def pedestrian_positions(self) -> np.ndarray:
        if self.gait is None:
            return np.zeros((0, 2))
        return np.array(self.crowd.positions)

    def pedestrian_headings(self) -> np.ndarray:
        """(N,) rad: the way each person's body faces (their gait's heading; the crowd velocity swerves)."""
        if self.gait is None:
            return np.zeros(0)
        return np.array(self.gait.heading, dtype=np.float64)

    def pedestrian_velocities(self) -> np.ndarray:
        if self.gait is None:
            return np.zeros((0, 2))
        return np.array(self.crowd.velocities)
