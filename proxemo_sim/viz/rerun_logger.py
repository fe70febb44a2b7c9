"""Log SocialNav episodes to rerun, from outside the environment.

Nothing here changes the environment: :class:`EpisodeRecorder` reads ``env.unwrapped`` (the world,
the last lidar scan, the costmap) and the ``info`` dicts after ``reset`` and ``step``, and writes to
an explicit :class:`rerun.RecordingStream` (never the global one, so several recordings can be open
at once). :class:`RerunWrapper` is the same as a Gymnasium wrapper; give it the policy to also log
the planner's trajectories and costmap (a policy's ``last_plan`` / ``last_costmap``, when it has them).

Entity tree (world frame z up, metres; robot frame x forward, y left):

| entity                              | what                                                  | logged       |
|-------------------------------------|-------------------------------------------------------|--------------|
| ``world/arena/walls``, ``boxes``    | walls and box obstacles (``Boxes3D``)                 | static       |
| ``world/arena/cylinders``           | cylinder obstacles (``Cylinders3D``)                  | static       |
| ``world/goal``                      | goal tolerance circle                                 | at reset     |
| ``world/robot``                     | base_link pose (``Transform3D``); chassis box static  | every step   |
| ``world/robot/lidar``               | scan points (lidar frame), coloured by what they hit  | every step   |
| ``world/robot/camera``              | mast camera pinhole (static); RGB frames if asked     | every step   |
| ``world/pedestrians/<id>``          | 16 joints and bones (annotation context) and the true | every step   |
|                                     | comfort circle; colour = true emotion; one label:     |              |
|                                     | "predicted: angry 0.97 (true: angry)", held after the |              |
|                                     | track ends ("last predicted: ...")                    |              |
| ``legend``                          | the colour key (markdown)                             | static       |
| ``world/costmap``                   | robot-centred costmap, a textured polygon on the      | with a costmap |
|                                     | ground, clipped to the arena                          |              |
| ``world/plan``                      | the planner's arcs at plan time: strip 0 the chosen   | with a plan  |
|                                     | one, then candidates (grey; dark red if forbidden)    |              |
| ``scalars/reward``                  | one series per reward term, and ``total``             | every step > 0 |
| ``scalars/speed``                   | forward speed (m/s), yaw rate (rad/s)                 | every step   |
| ``scalars/clearance``, ``scalars/distance_to_goal`` | m (clearance only with pedestrians)   | every step   |

Every temporal entity gets one log call, so one row, per step: archetypes that belong together
(a transform and its geometry, a skeleton and its circle, all reward terms) share the call, which
halves the logging time (each ``log`` costs about 0.2 ms here).

Timelines: ``step`` (0 at reset, then one per ``env.step``) and ``sim_time`` (simulated seconds).
The plan and costmap logged at step k are those computed from step k's observation, i.e. the
ones behind the action that leads to step k + 1. One recording holds one episode: ``begin_episode``
starts ``step`` at 0 again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import rerun as rr

from proxemo_sim.gait.skeleton import BONES, EMOTIONS, JOINT_NAMES
from proxemo_sim.sensors.lidar import HitKind

EMOTION_COLORS: dict[str, tuple[int, int, int]] = {
    "happy": (250, 200, 40),
    "sad": (60, 120, 230),
    "angry": (225, 50, 40),
    "neutral": (170, 170, 170),
}
"""Colour of each true emotion (skeleton, comfort circle)."""

HIT_COLORS: dict[HitKind, tuple[int, int, int]] = {
    HitKind.WALL: (150, 150, 160),
    HitKind.OBSTACLE: (90, 200, 120),
    HitKind.PEDESTRIAN: (240, 90, 200),
    HitKind.FLOOR: (120, 80, 40),
}
"""Colour of a lidar point by what its beam hit (beams that hit nothing are not drawn)."""

_HEAD_JOINT = JOINT_NAMES.index("head")  # where a person's label sits
ARENA_COLOR = (110, 110, 120)
GOAL_COLOR = (40, 220, 90)
CHOSEN_COLOR = (40, 230, 90)
CANDIDATE_COLOR = (140, 140, 140)
FORBIDDEN_COLOR = (120, 40, 40)

# The Jackal's chassis (assets/jackal/jackal.xml, geom "chassis"): half extents and centre in base_link.
CHASSIS_HALF_SIZE = (0.21, 0.155, 0.092)
CHASSIS_CENTER = (0.0, 0.0, 0.092)


@dataclass(frozen=True)
class RecorderConfig:
    """What to log and how densely."""

    lidar: bool = True
    pedestrians: bool = True
    costmap: bool = True
    plan: bool = True
    max_candidates: int = 48  # candidate arcs drawn per plan (evenly spread over the sampled ones)
    costmap_downsample: int = 2  # costmap cells pooled (max) per texture pixel side
    camera_frames: bool = False  # render the mast camera's RGB frame every step (EGL)
    camera_size: tuple[int, int] = (320, 240)  # width, height of those frames
    circle_segments: int = 48

    def __post_init__(self) -> None:
        for name in ("max_candidates", "costmap_downsample", "circle_segments"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"RecorderConfig.{name} must be a positive integer, got {value!r}")
        w, h = self.camera_size
        if not all(isinstance(v, int) and v >= 16 for v in (w, h)):
            raise ValueError(f"RecorderConfig.camera_size must be two integers >= 16, got {self.camera_size!r}")


def _yaw_quaternion(yaw: float) -> rr.Quaternion:
    return rr.Quaternion(xyzw=[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def _circle(center: np.ndarray, radius: float, z: float, segments: int) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    return np.stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t), np.full_like(t, z)], axis=-1)


def _costmap_colors(grid: np.ndarray) -> np.ndarray:
    """uint8 costs (H, W) -> RGB (H, W, 3): free dark, the band from yellow to orange, inscribed red, lethal purple."""
    cost = grid.astype(np.float32)
    band = np.clip(cost / 252.0, 0.0, 1.0)[..., None]
    low, high = np.array([230, 220, 60], np.float32), np.array([240, 110, 30], np.float32)
    rgb = low + band * (high - low)
    rgb[grid == 0] = (45, 45, 50)
    rgb[grid == 253] = (210, 30, 30)
    rgb[grid >= 254] = (120, 20, 120)
    return rgb.astype(np.uint8)


def _max_pool(grid: np.ndarray, k: int) -> np.ndarray:
    """Max over k x k blocks (the grid padded with free cells to a multiple of k)."""
    if k == 1:
        return grid
    h, w = grid.shape
    ph, pw = -(-h // k) * k, -(-w // k) * k
    padded = np.zeros((ph, pw), grid.dtype)
    padded[:h, :w] = grid
    return padded.reshape(ph // k, k, pw // k, k).max(axis=(1, 3))


def camera_pinhole(fovy_deg: float, size: tuple[int, int]) -> rr.Pinhole:
    """The mast camera's pinhole: MuJoCo cameras look down -z with y up and x right (RUB) and have square
    pixels and a vertical field of view, so the focal length in pixels is (h / 2) / tan(fovy / 2)."""
    w, h = size
    focal = 0.5 * h / math.tan(math.radians(fovy_deg) / 2)
    return rr.Pinhole(focal_length=focal, width=w, height=h, camera_xyz=rr.ViewCoordinates.RUB,
                      image_plane_distance=0.4)


def legend_markdown() -> str:
    """The colour key of a recording, as markdown."""
    names = {"happy": "yellow", "sad": "blue", "angry": "red", "neutral": "grey"}
    rows = "\n".join(f"| {name} | {names[name]} |" for name in EMOTIONS)
    return ("**Pedestrians**: skeleton and comfort circle in the colour of the person's *true* emotion; "
            "the label reads *predicted emotion and confidence (true emotion)*; the circle is the true comfort "
            "radius (emotion and view group).\n\n| emotion | colour |\n|---|---|\n" + rows +
            "\n\n**Lidar points**: grey wall, green obstacle, magenta pedestrian.\n\n**Costmap**: dark free, "
            "yellow to orange comfort space, red the robot's inscribed radius, purple lethal.\n\n**Plan**: green "
            "the chosen arc, grey candidates, dark red forbidden ones.")


def clip_to_rect(polygon: np.ndarray, rect: tuple[float, float, float, float]) -> np.ndarray:
    """A convex polygon (K, 2) clipped to the rectangle (x0, y0, x1, y1) (Sutherland-Hodgman); may be empty."""
    x0, y0, x1, y1 = rect
    out = [tuple(p) for p in polygon]
    for axis, bound, keep_below in ((0, x0, False), (0, x1, True), (1, y0, False), (1, y1, True)):
        if not out:
            break
        src, out = out, []
        for i, cur in enumerate(src):
            prev = src[i - 1]
            inside_cur = cur[axis] <= bound if keep_below else cur[axis] >= bound
            inside_prev = prev[axis] <= bound if keep_below else prev[axis] >= bound
            if inside_cur != inside_prev:
                t = (bound - prev[axis]) / (cur[axis] - prev[axis])
                out.append((prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])))
            if inside_cur:
                out.append(cur)
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def annotation_context() -> rr.AnnotationContext:
    """One class per emotion (its colour), with the 16 joints as keypoints and the 15 bones as connections."""
    keypoints = [rr.AnnotationInfo(id=i, label=name) for i, name in enumerate(JOINT_NAMES)]
    return rr.AnnotationContext([
        rr.ClassDescription(info=rr.AnnotationInfo(id=e, label=name, color=EMOTION_COLORS[name]),
                            keypoint_annotations=keypoints, keypoint_connections=list(BONES))
        for e, name in enumerate(EMOTIONS)
    ])


class EpisodeRecorder:
    """Logs one SocialNav episode per recording: call ``begin_episode`` after reset, ``log_step`` after each step."""

    def __init__(self, rec: rr.RecordingStream, config: RecorderConfig | None = None):
        if not isinstance(rec, rr.RecordingStream):
            raise TypeError(f"EpisodeRecorder needs a rerun.RecordingStream, got {type(rec).__name__}")
        self.rec = rec
        self.config = RecorderConfig() if config is None else config
        self.step = 0
        self._static_done = False
        self._renderer = None
        self._reward_names: list[str] = []
        self._arena_rect: tuple[float, float, float, float] | None = None
        self._last_label: dict[int, str] = {}  # person -> their last prediction, held after their track ends

    # -- timelines ------------------------------------------------------------------------------
    def _set_time(self, sim_time: float) -> None:
        self.rec.set_time("step", sequence=self.step)
        self.rec.set_time("sim_time", duration=float(sim_time))

    # -- static data ----------------------------------------------------------------------------
    def _log_static(self, env: Any) -> None:
        rec = self.rec
        arena = env.scenario.arena
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        walls = arena.outer_walls() + arena.walls
        centers, halves, quats = [], [], []
        for wall in walls:
            (x0, y0), (x1, y1) = wall.start, wall.end
            length = math.hypot(x1 - x0, y1 - y0)
            centers.append(((x0 + x1) / 2, (y0 + y1) / 2, wall.height / 2))
            halves.append((length / 2, wall.thickness / 2, wall.height / 2))
            quats.append(_yaw_quaternion(math.atan2(y1 - y0, x1 - x0)))
        rec.log("world/arena/walls", rr.Boxes3D(centers=centers, half_sizes=halves, quaternions=quats,
                                                colors=ARENA_COLOR, fill_mode="solid"), static=True)
        if arena.boxes:
            rec.log("world/arena/boxes", rr.Boxes3D(
                centers=[(b.center[0], b.center[1], b.size[2] / 2) for b in arena.boxes],
                half_sizes=[(b.size[0] / 2, b.size[1] / 2, b.size[2] / 2) for b in arena.boxes],
                quaternions=[_yaw_quaternion(b.yaw) for b in arena.boxes],
                colors=(90, 160, 110), fill_mode="solid"), static=True)
        if arena.cylinders:
            rec.log("world/arena/cylinders", rr.Cylinders3D(
                centers=[(c.center[0], c.center[1], c.height / 2) for c in arena.cylinders],
                lengths=[c.height for c in arena.cylinders], radii=[c.radius for c in arena.cylinders],
                colors=(90, 160, 110), fill_mode="solid"), static=True)
        rec.log("world/robot/chassis", rr.Boxes3D(centers=[CHASSIS_CENTER], half_sizes=[CHASSIS_HALF_SIZE],
                                                  colors=(240, 190, 30), fill_mode="solid"), static=True)
        rec.log("world/pedestrians", annotation_context(), static=True)
        rec.log("scalars/speed", rr.SeriesLines(names=["forward speed (m/s)", "yaw rate (rad/s)"]), static=True)
        rec.log("scalars/clearance", rr.SeriesLines(names=["closest pedestrian clearance (m)"]), static=True)
        rec.log("scalars/distance_to_goal", rr.SeriesLines(names=["distance to goal (m)"]), static=True)

        # Sensor mounts are fixed on base_link: their poses relative to it are logged once.
        world, data = env.world, env.world.data
        body = world.robot.body
        p_body, r_body = data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()
        scan = env.last_scan
        rec.log("world/robot/lidar", rr.Transform3D(translation=r_body.T @ (scan.origin - p_body),
                                                    mat3x3=r_body.T @ scan.rotation), static=True)
        cam = world.robot.camera
        cam_pos, cam_rot = data.cam_xpos[cam].copy(), data.cam_xmat[cam].reshape(3, 3).copy()
        rec.log("world/robot/camera", rr.Transform3D(translation=r_body.T @ (cam_pos - p_body),
                                                     mat3x3=r_body.T @ cam_rot), static=True)
        rec.log("world/robot/camera", camera_pinhole(float(world.model.cam_fovy[cam]), self.config.camera_size),
                static=True)
        rec.log("legend", rr.TextDocument(legend_markdown(), media_type=rr.MediaType.MARKDOWN), static=True)
        # The arena's inside (x0, y0, x1, y1): the costmap is drawn only there, not through the walls.
        half_x, half_y = arena.size[0] / 2, arena.size[1] / 2
        self._arena_rect = (-half_x, -half_y, half_x, half_y)
        self._static_done = True

    # -- per episode / per step -----------------------------------------------------------------
    def begin_episode(self, env: Any, info: dict) -> None:
        """Log the arena (first time only), the goal and the state at reset (step 0)."""
        env = env.unwrapped if isinstance(env, gym.Env) else env
        self.step = 0
        self._last_label = {}
        if not self._static_done:
            self._log_static(env)
        self._set_time(info["sim_time"])
        goal = np.asarray(info["goal_position"], dtype=float)
        tol = float(env.goal_tolerance)
        self.rec.log("world/goal", rr.LineStrips3D([_circle(goal, tol, 0.01, self.config.circle_segments)],
                                                   colors=GOAL_COLOR, radii=0.02, labels=["goal"]))
        self._log_state(env, info)

    def log_step(self, env: Any, reward: float, info: dict) -> None:
        """Log the state after one ``env.step`` (the next value of the ``step`` timeline)."""
        env = env.unwrapped if isinstance(env, gym.Env) else env
        self.step += 1
        self._set_time(info["sim_time"])
        terms = dict(info.get("reward_terms", {}))
        terms["total"] = float(reward)
        if self._reward_names != list(terms):
            self._reward_names = list(terms)
            self.rec.log("scalars/reward", rr.SeriesLines(names=self._reward_names), static=True)
        self.rec.log("scalars/reward", rr.Scalars([float(v) for v in terms.values()]))
        if "robot_pose" in info:  # a physics fault's info carries no state
            self._log_state(env, info)

    def log_policy(self, policy: Any, env: Any) -> None:
        """Log the plan and costmap the policy just computed (its ``last_plan`` / ``last_costmap``) at this step."""
        env = env.unwrapped if isinstance(env, gym.Env) else env
        plan = getattr(policy, "last_plan", None)
        costmap = getattr(policy, "last_costmap", None)
        x, y, yaw = env.world.robot.pose2d(env.world.data)
        if plan is not None and self.config.plan:
            self.log_plan(plan, (x, y, yaw))
        if costmap is not None and self.config.costmap and env.costmap is None:
            self.log_costmap(costmap.grid, costmap.resolution, (x, y, yaw))

    def log_plan(self, plan: Any, pose: tuple[float, float, float]) -> None:
        """A planner's chosen arc (T, 2) and candidate arcs (K, T, 2), robot frame at ``pose`` (x, y, yaw)."""
        chosen = np.asarray(plan.trajectory, dtype=np.float32)
        # The chosen arc starts at the robot (the rollout's poses start one time step ahead).
        path = np.vstack([np.zeros((1, 2), np.float32), chosen])
        cands = np.asarray(plan.candidates, dtype=np.float32)
        pick = np.unique(np.linspace(0, len(cands) - 1, min(len(cands), self.config.max_candidates)).astype(int))
        admissible = np.asarray(getattr(plan, "admissible", np.ones(len(cands), bool)), dtype=bool)[pick]
        strips = [np.column_stack([path, np.zeros(len(path), np.float32)])]
        strips += [np.column_stack([c, np.zeros(len(c), np.float32)]) for c in cands[pick]]
        colors = np.vstack([CHOSEN_COLOR, np.where(admissible[:, None], CANDIDATE_COLOR, FORBIDDEN_COLOR)])
        radii = np.concatenate([[0.025], np.full(len(pick), 0.006)]).astype(np.float32)
        # Strip 0 is the chosen arc, the others candidates; one log call keeps one row per step.
        frame = rr.Transform3D(translation=(pose[0], pose[1], 0.03), rotation=_yaw_quaternion(pose[2]))
        self.rec.log("world/plan", frame, rr.LineStrips3D(strips, colors=colors.astype(np.uint8), radii=radii))

    def log_costmap(self, grid: np.ndarray, resolution: float, pose: tuple[float, float, float]) -> None:
        """A robot-centred costmap (row = y, col = x, robot in the centre) as a textured quad on the ground."""
        rec = self.rec
        grid = np.asarray(grid)
        half_w = grid.shape[1] * resolution / 2
        half_h = grid.shape[0] * resolution / 2
        texture = _costmap_colors(_max_pool(grid, self.config.costmap_downsample))
        # Texture (0, 0) is the image's first row and column: row 0 is the most negative y, column 0 the
        # most negative x; pooling pads at the far end, so the pooled image spans a little more.
        k = self.config.costmap_downsample
        span_x = texture.shape[1] * k * resolution
        span_y = texture.shape[0] * k * resolution
        corners = np.array([[-half_w, -half_h], [-half_w + span_x, -half_h], [-half_w + span_x, -half_h + span_y],
                            [-half_w, -half_h + span_y]], np.float64)
        if self._arena_rect is not None:
            # Clip the quad to the arena in the world frame, then back to the robot frame: the part of the map
            # beyond the walls is not drawn.
            c, s_ = math.cos(pose[2]), math.sin(pose[2])
            rot = np.array([[c, -s_], [s_, c]])
            world_poly = clip_to_rect(corners @ rot.T + pose[:2], self._arena_rect)
            if len(world_poly) < 3:
                return
            corners = (world_poly - pose[:2]) @ rot
        uv = (corners - (-half_w, -half_h)) / (span_x, span_y)
        fan = [[0, k, k + 1] for k in range(1, len(corners) - 1)]
        quad = rr.Mesh3D(vertex_positions=np.column_stack([corners, np.zeros(len(corners))]).astype(np.float32),
                         triangle_indices=fan, vertex_texcoords=uv.astype(np.float32), albedo_texture=texture)
        # One log call, so each step is one row of the entity.
        rec.log("world/costmap", rr.Transform3D(translation=(pose[0], pose[1], 0.005),
                                                rotation=_yaw_quaternion(pose[2])), quad)

    def _log_state(self, env: Any, info: dict) -> None:
        rec, cfg = self.rec, self.config
        world, data = env.world, env.world.data
        body = world.robot.body
        q = data.xquat[body]  # w, x, y, z
        rec.log("world/robot", rr.Transform3D(translation=data.xpos[body].copy(),
                                              quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]])))
        velocity = np.asarray(info["robot_velocity"], dtype=float)
        rec.log("scalars/speed", rr.Scalars([float(velocity[0]), float(velocity[1])]))
        rec.log("scalars/distance_to_goal", rr.Scalars(float(info["distance_to_goal"])))
        clearance = float(info.get("pedestrian_clearance", math.inf))
        if math.isfinite(clearance):
            rec.log("scalars/clearance", rr.Scalars(clearance))

        if cfg.lidar:
            scan = env.last_scan
            hit = np.asarray(scan.hit_kind)
            seen = hit != HitKind.NOTHING
            angles = np.asarray(env.lidar.angles)[seen]
            r = np.asarray(scan.ranges)[seen]
            points = np.column_stack([r * np.cos(angles), r * np.sin(angles), np.zeros_like(r)])
            palette = np.zeros((max(HitKind) + 1, 3), np.uint8)
            for kind, color in HIT_COLORS.items():
                palette[kind] = color
            rec.log("world/robot/lidar", rr.Points3D(points, colors=palette[hit[seen]], radii=0.02))

        if cfg.pedestrians:
            joints = world.pedestrians.joints
            emotions = world.pedestrians.emotions
            predicted = np.asarray(info.get("predicted_emotions", np.full(len(joints), -1)))
            confidence = np.asarray(info.get("predicted_confidence", np.zeros(len(joints))))
            comfort = np.asarray(info.get("true_comfort", np.zeros(len(joints))), dtype=float)
            positions = np.asarray(info.get("pedestrian_positions", joints[:, 0, :2]), dtype=float)
            for i in range(len(joints)):
                emotion = int(emotions[i])
                label = self.person_label(i, int(predicted[i]), float(confidence[i]), emotion)
                circle = _circle(positions[i], float(comfort[i]), 0.015, cfg.circle_segments)
                # Skeleton and comfort circle in one call (one row per step), in the true emotion's colour; one
                # label per person, on the head.
                labels = [""] * len(JOINT_NAMES)
                labels[_HEAD_JOINT] = label
                rec.log(f"world/pedestrians/{i}",
                        rr.Points3D(joints[i], class_ids=emotion, keypoint_ids=np.arange(len(JOINT_NAMES)), radii=0.03,
                                    labels=labels, show_labels=True),
                        rr.LineStrips3D([circle], colors=EMOTION_COLORS[EMOTIONS[emotion]], radii=0.01,
                                        show_labels=False))

        if cfg.costmap and env.costmap is not None:
            self.log_costmap(env.costmap.grid, env.costmap.resolution, tuple(info["robot_pose"]))

        if cfg.camera_frames:
            self._log_camera_frame(env)

    def person_label(self, person: int, predicted: int, confidence: float, true: int) -> str:
        """"predicted: angry 0.97 (true: angry)"; once the person's track ends the last prediction is held and
        marked "last predicted"; "not classified yet" before the first."""
        truth = EMOTIONS[true]
        if predicted >= 0:
            text = f"{EMOTIONS[predicted]} {confidence:.2f}"
            self._last_label[person] = text
            return f"predicted: {text} (true: {truth})"
        if person in self._last_label:
            return f"last predicted: {self._last_label[person]} (true: {truth})"
        return f"not classified yet (true: {truth})"

    def _log_camera_frame(self, env: Any) -> None:
        import mujoco

        world = env.world
        w, h = self.config.camera_size
        if self._renderer is None:
            vis = world.model.vis.global_
            if w > vis.offwidth or h > vis.offheight:
                raise ValueError(f"camera frames of {w} x {h} exceed the model's offscreen buffer "
                                 f"({vis.offwidth} x {vis.offheight}); make the env with a larger render size")
            self._renderer = mujoco.Renderer(world.model, height=h, width=w)
        self._renderer.update_scene(world.data, camera=world.robot.camera)
        frame = self._renderer.render()
        self.rec.log("world/robot/camera", rr.Image(frame).compress(jpeg_quality=80))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class RerunWrapper(gym.Wrapper):
    """Logs every reset and step of ``env`` to ``rec``; with ``policy``, also its plan and costmap.

    Call the policy's ``predict`` on an observation before passing the action to ``step``: the wrapper
    logs what the policy computed (``last_plan``, ``last_costmap``) at the step of that observation.
    """

    def __init__(self, env: gym.Env, rec: rr.RecordingStream, config: RecorderConfig | None = None,
                 policy: Any = None):
        super().__init__(env)
        self.recorder = EpisodeRecorder(rec, config)
        self.policy = policy

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.recorder.begin_episode(self.env.unwrapped, info)
        return obs, info

    def step(self, action):
        if self.policy is not None:
            self.recorder.log_policy(self.policy, self.env.unwrapped)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.recorder.log_step(self.env.unwrapped, float(reward), info)
        return obs, reward, terminated, truncated, info

    def close(self):
        self.recorder.close()
        super().close()
