"""The robot's perception of people: skeleton camera -> tracks -> ProxEmo -> lidar association.

Call :meth:`Perception.camera_frame` once per camera frame (30 Hz) with that frame's pedestrian
joints (or :meth:`Perception.camera_frames` with a control step's frames at once, as the env does: the same
result, one visibility pass), and :meth:`Perception.update` once per control step after the lidar scan. ``update``

1. takes the alive tracks, nearest first, at most ``max_tracks`` of them;
2. when the classifier period has elapsed (a fixed grid of ``period`` s from the first update),
   classifies every ready track (a full 75-frame window) among them in **one batch**; each track
   keeps its last probabilities until the next run. ``classifier`` is a shipped model ("fast",
   the default, or "full"), a model folder, ``"oracle"`` (one-hot at the true emotion and the
   true view group) or ``"none"`` (no probabilities). With ``window_frame="centred"`` (default)
   the network sees each window as a level camera at the robot camera's current position looking
   at the person would: the robot's own motion during the window is removed (its odometry is
   known) and the person sits on the optical axis, as in the training views, where the view group
   is the walking direction against the line of sight. ``"camera"`` passes the raw per-frame
   camera-frame joints. (In social_nav with the robot driving, the shipped "fast" model's view
   group agreed with the truth 68% of the time centred against 53% raw.);
3. finds each track's lidar beams from the camera detection's bearing and distance in the lidar
   frame (``association="camera"``): the beams within the angle that a body of
   ``body_half_width`` subtends at that distance (plus ``bearing_margin_deg``) whose range is within
   ``depth_gate`` of it, split into contiguous runs, runs whose facing end points are closer than
   ``merge_distance`` joined (the two legs), and the group nearest the bearing kept.
   ``association="oracle"`` takes the beams whose ``hit_id`` says they hit that person instead;
4. returns one :class:`PedestrianEstimate` per track, with ``dh`` the ranges of its beams (the
   quantity of REFERENCE section 1: r = c - (max(dh) - min(dh))).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numba
import numpy as np

from proxemo_sim.gait.skeleton import EMOTIONS, JOINT_INDEX
from proxemo_sim.gait.views import N_VIEW_GROUPS, view_angle, view_angle_of, view_group, world_to_camera_matrix
from proxemo_sim.perception.tracking import Track, Tracker, TrackerConfig
from proxemo_sim.proxemo.config import MODEL_KINDS
from proxemo_sim.sensors.camera import CameraConfig, CameraFrame, SkeletonCamera, nanmean_rows, world_to_robot_xy
from proxemo_sim.sensors.lidar import HitKind, Lidar, LidarScan

if TYPE_CHECKING:
    from proxemo_sim.sim.jackal import JackalHandles
    from proxemo_sim.sim.pedestrians import PedestrianBodies
    from proxemo_sim.sim.world import World


class GroundTruth(Protocol):
    """What only the oracle classifier and the evaluation read: the true people (a World is one)."""

    pedestrians: Any  # .emotions (N,) EMOTIONS index, .joints (N, 16, 3) world
    view_from_heading: bool  # a true view group from the body's heading (v2 on) or the crowd velocity

    def pedestrian_headings(self) -> np.ndarray: ...

    def pedestrian_velocities(self) -> np.ndarray: ...


@dataclass(frozen=True)
class PerceptionInputs:
    """The explicit handles perception works from: the compiled model and its data (the camera's and the robot's
    poses), the robot's element ids, the pedestrians' bodies (the camera's occluders) and the ground truth."""

    model: Any  # mujoco.MjModel
    data: Any  # mujoco.MjData
    robot: JackalHandles
    bodies: PedestrianBodies
    truth: GroundTruth

    @classmethod
    def of(cls, world: World) -> PerceptionInputs:
        return cls(world.model, world.data, world.robot, world.pedestrian_bodies, world)

CLASSIFIER_MODES = (*MODEL_KINDS, "oracle", "none")  # a shipped network, the truth, or no classifier
EMOTION_FUSIONS = ("last", "track")
VIEW_FUSIONS = ("classifier", "motion")
# A walker's tracked motion as evidence of their view group (view_fusion="motion"): a von Mises likelihood
# of the bins' centres around the view angle of the tracked velocity, when they walk at least this fast.
MOTION_VIEW_KAPPA = 4.0
MOTION_VIEW_MIN_SPEED = 0.3  # m/s
ASSOCIATION_MODES = ("camera", "oracle")
WINDOW_FRAMES = ("centred", "camera")


@dataclass(frozen=True)
class PerceptionConfig:
    classifier: str = "fast"  # "fast" | "full" | a model folder | "oracle" | "none"
    period: float = 0.5  # s between classifier runs
    window: int = 75  # frames per gait window (the classifier's input length)
    camera: CameraConfig = field(default_factory=CameraConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    association: str = "camera"  # "camera" (bearing and depth) or "oracle" (the lidar's hit ids)
    window_frame: str = "centred"  # classifier input: "centred" (see the module docstring) or "camera"
    body_radius: float = 0.5  # m: how far from the detected centre a person's lidar returns can lie
    bearing_margin_deg: float = 1.0  # deg added on each side of the beams' window (camera-lidar calibration)
    depth_gate: float = 0.6  # m: a beam's range must be within this of the detection's distance
    max_tracks: int = 8  # estimates returned, nearest first
    # "last": a track's table is its last classifier run's (v0, v1); "track": its emotion is the evidence
    # of every run on the track (the mean log emotion marginal), its view group the last run's (v2).
    emotion_fusion: str = "last"
    # "classifier": a track's view group is the classifier's alone (v0-v2); "motion": the classifier's view
    # marginal times the likelihood of the track's walking direction (motion_view_likelihood; v3).
    view_fusion: str = "classifier"

    def __post_init__(self) -> None:
        if self.view_fusion not in VIEW_FUSIONS:
            raise ValueError(f"PerceptionConfig.view_fusion must be one of {VIEW_FUSIONS}, got {self.view_fusion!r}")
        if not isinstance(self.classifier, str) or not self.classifier:
            raise ValueError(f"PerceptionConfig.classifier must be one of {CLASSIFIER_MODES} or a model "
                             f"folder, got {self.classifier!r}")
        if self.window_frame not in WINDOW_FRAMES:
            raise ValueError(f"PerceptionConfig.window_frame must be one of {WINDOW_FRAMES}, "
                             f"got {self.window_frame!r}")
        if self.emotion_fusion not in EMOTION_FUSIONS:
            raise ValueError(f"PerceptionConfig.emotion_fusion must be one of {EMOTION_FUSIONS}, "
                             f"got {self.emotion_fusion!r}")
        if self.association not in ASSOCIATION_MODES:
            raise ValueError(f"PerceptionConfig.association must be one of {ASSOCIATION_MODES}, "
                             f"got {self.association!r}")
        for name in ("period", "body_radius", "depth_gate"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"PerceptionConfig.{name} must be a positive finite number, got {value!r}")
        for name in ("bearing_margin_deg",):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"PerceptionConfig.{name} must be a finite number >= 0, got {value!r}")
        for name in ("window", "max_tracks"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PerceptionConfig.{name} must be a positive integer, got {value!r}")


@dataclass
class PedestrianEstimate:
    track_id: int
    true_index: int  # the person the track follows now (evaluation and oracle only)
    position: np.ndarray  # (2,) robot frame, m (the last detection, moved on by the velocity while coasting)
    velocity: np.ndarray  # (2,) ground velocity in the robot frame's axes, m/s
    emotion_probs: np.ndarray | None  # (4, G) rows EMOTIONS, columns view groups; None if not classified
    beams: np.ndarray  # (k,) sorted lidar beam indices of this person (may be empty)
    dh: np.ndarray  # (k,) lidar ranges of those beams, m
    missed: int = 0  # camera frames since the person was last detected
    n_frames: int = 0  # frames in the track so far
    classified_at: float | None = None  # s, time of the classifier run that gave emotion_probs


def motion_view_likelihood(track: Track, camera_xy: np.ndarray, n_groups: int = N_VIEW_GROUPS) -> np.ndarray:
    """(G,) how well each view group fits the way the track walks, seen from the camera at ``camera_xy``
    (world): exp(kappa cos(centre_g - angle)), normalised, with ``angle`` the view angle of the tracked
    ground velocity; uniform when the person walks slower than ``MOTION_VIEW_MIN_SPEED`` or stands on the
    camera. The body faces where it walks, most of the time; the classifier reads the posture."""
    vx, vy = float(track.world_velocity[0]), float(track.world_velocity[1])
    px, py = float(track.world_position[0]), float(track.world_position[1])
    tx, ty = float(camera_xy[0]) - px, float(camera_xy[1]) - py
    if math.hypot(vx, vy) < MOTION_VIEW_MIN_SPEED or math.hypot(tx, ty) < 1e-6:
        return np.full(n_groups, 1.0 / n_groups)
    angle = view_angle_of(tx, ty, vx, vy)
    centres = np.arange(n_groups) * (2.0 * math.pi / n_groups)
    like = np.exp(MOTION_VIEW_KAPPA * np.cos(centres - math.radians(angle)))
    return like / like.sum()


def with_view_prior(table: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """A (4, G) table whose view marginal is multiplied by ``prior`` (G,), renormalised."""
    out = np.asarray(table) * prior[None, :]
    return out / out.sum()


def fuse_emotion(track: Track, probs: np.ndarray) -> np.ndarray:
    """The track's (4, G) table after one more classifier run ``probs``: a person's emotion does not change
    while they walk, so its marginal is the normalised geometric mean of every run's emotion marginal on
    this track (each window's evidence counted alike; overlapping windows are not independent, so the
    mean, not the sum, of the log-probabilities); the view group changes as they turn, so its marginal
    is this run's. The two are combined as independent."""
    emotion = probs.sum(axis=1)
    view = probs.sum(axis=0)
    log = np.log(np.clip(emotion, 1e-6, 1.0))
    track.emotion_log_sum = log if track.emotion_log_sum is None else track.emotion_log_sum + log
    track.n_runs += 1
    mean = track.emotion_log_sum / track.n_runs
    fused = np.exp(mean - mean.max())
    fused /= fused.sum()
    return np.outer(fused, view)


@dataclass(frozen=True)
class ClassifierRun:
    """What the classifier saw and said in the last run of this control step (None in steps without
    one): for in-the-loop evaluation (``proxemo_sim.eval.perception_accuracy``)."""

    time: float  # s
    tracks: tuple[Track, ...]  # the classified tracks, in batch order
    windows: np.ndarray  # (B, W, 16, 3) the classifier's input, NaN where missing
    probs: np.ndarray  # (B, 4, G) its output
    motion_views: np.ndarray | None  # (B, G) each track's motion_view_likelihood at the run (view_fusion "motion")


class Perception:
    """Camera, tracker, classifier and lidar association over :class:`PerceptionInputs` (or a World's)."""

    def __init__(self, world: World | PerceptionInputs, config: PerceptionConfig | None = None, classifier=None,
                 lidar: Lidar | None = None):
        """``classifier``: an object with ``predict_proba`` to use instead of loading ``config.classifier``
        (tests, or a model already in memory). ``lidar``: the robot's lidar whose scans :meth:`update`
        gets (the env's); by default one with ``LidarConfig()`` on the world's model."""
        self.inputs = inputs = world if isinstance(world, PerceptionInputs) else PerceptionInputs.of(world)
        self.config = cfg = config or PerceptionConfig()
        self.camera = SkeletonCamera(inputs.model, inputs.robot.camera, cfg.camera, base_body=inputs.robot.body,
                                     bodies=inputs.bodies)
        self.tracker = Tracker(cfg.tracker, cfg.window)
        self.mode = cfg.classifier if cfg.classifier in ("oracle", "none") else "model"
        if self.mode != "model" and classifier is not None:
            raise ValueError(f"a classifier object was given but PerceptionConfig.classifier is "
                             f"{cfg.classifier!r}; pass it with a model name such as 'fast'")
        if classifier is None and self.mode == "model":
            from proxemo_sim.proxemo.classifier import load_classifier

            classifier = load_classifier(cfg.classifier)
        if classifier is not None:
            window = getattr(classifier, "window", cfg.window)
            if window != cfg.window:
                raise ValueError(f"the classifier takes {window}-frame windows but "
                                 f"PerceptionConfig.window is {cfg.window}")
        self.classifier = classifier
        self.lidar = lidar if lidar is not None else Lidar(inputs.model, inputs.robot.lidar_site)
        angles = self.lidar.angles
        self._lidar_angles = angles
        self._lidar_a0 = float(angles[0])
        self._lidar_da = float(angles[1] - angles[0]) if len(angles) > 1 else 1.0
        self._lidar_cos, self._lidar_sin = np.cos(angles), np.sin(angles)
        self.reset()

    def reset(self) -> None:
        """Forget every track and restart the classifier's clock (call at each episode start)."""
        self.tracker.reset()
        self.last_frame: CameraFrame | None = None
        self._next_run: float | None = None
        self.n_classifier_runs = 0
        self.last_batch_size = 0
        self.last_run: ClassifierRun | None = None

    # -----------------------------------------------------------------------------------------
    def frame_times(self, start: float, duration: float) -> np.ndarray:
        """Times of the camera frames in (start, start + duration]: the grid k / rate_hz, so a 0.1 s
        control step holds 3 frames at 30 Hz."""
        rate = self.config.camera.rate_hz
        first = math.floor(start * rate + 1e-6) + 1
        last = math.floor((start + duration) * rate + 1e-6)
        return np.arange(first, last + 1) / rate

    def camera_frame(self, data, joints_world: np.ndarray, rng: np.random.Generator | None,
                     sim_time: float, seen: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """One camera frame (call at the camera's rate) with the world joints (N, 16, 3) of that instant
        (``seen``: its part of :meth:`SkeletonCamera.visibility_frames`, see :meth:`camera_frames`)."""
        frame = self.camera.observe(data, joints_world, rng, time=sim_time, seen=seen)
        self.tracker.update(frame, rng)
        self.last_frame = frame

    def camera_frames(self, data, joint_frames: np.ndarray, rng: np.random.Generator | None,
                      times: np.ndarray) -> None:
        """A control step's camera frames, (F, N, 16, 3) world joints at ``times``, all seen from the camera's
        pose in ``data``: the same as :meth:`camera_frame` for each in turn (the same draws, in the same order),
        with the deterministic visibility pass of all of them in one call."""
        if len(joint_frames) != len(times):
            raise ValueError(f"{len(joint_frames)} frames of joints but {len(times)} frame times")
        cam, visible = self.camera.visibility_frames(data, joint_frames)
        for f, (joints, sim_time) in enumerate(zip(joint_frames, times, strict=True)):
            self.camera_frame(data, joints, rng, float(sim_time), seen=(cam[f], visible[f]))

    def update(self, scan: LidarScan, sim_time: float, rng: np.random.Generator | None = None,
               true_view: np.ndarray | None = None) -> list[PedestrianEstimate]:
        """Estimates of the tracked people, nearest first (call once per control step, after the scan).

        ``true_view``: (N,) true view-group index per pedestrian for the oracle classifier; when None
        it is computed from the crowd's velocities and the camera position. ``rng`` is not drawn
        from (the classifier and the association are deterministic); it is accepted so that every
        sensing call takes the same generator.
        """
        del rng
        cfg = self.config
        self.last_run = None
        if self._next_run is None:
            self._next_run = sim_time
        run_classifier = sim_time >= self._next_run - 1e-9
        if run_classifier:
            while self._next_run <= sim_time + 1e-9:
                self._next_run += cfg.period
        base_pose = self.inputs.robot.pose2d(self.inputs.data)
        tracks = self.tracker.tracks
        if not tracks:
            self.last_batch_size = 0
            return []
        centres = self._centres_now(tracks, sim_time)
        rel = world_to_robot_xy(centres, base_pose)
        order = sorted(range(len(tracks)), key=lambda i: (float(rel[i] @ rel[i]), tracks[i].track_id))
        order = order[:cfg.max_tracks]
        chosen = [tracks[i] for i in order]
        if run_classifier:
            self._classify(chosen, sim_time, true_view)

        c, sn = math.cos(base_pose[2]), math.sin(base_pose[2])
        estimates = []
        beams_of = self._associate(chosen, centres[order], scan)
        for track, row, beams in zip(chosen, order, beams_of, strict=True):
            vx, vy = track.world_velocity
            estimates.append(PedestrianEstimate(
                track_id=track.track_id, true_index=track.true_index, position=rel[row],
                velocity=np.array([c * vx + sn * vy, -sn * vx + c * vy]), emotion_probs=track.emotion_probs,
                beams=beams, dh=scan.ranges[beams], missed=track.missed, n_frames=track.n_frames,
                classified_at=track.classified_at))
        return estimates

    # -----------------------------------------------------------------------------------------
    def _classify(self, tracks: list[Track], sim_time: float, true_view: np.ndarray | None) -> None:
        ready = [t for t in tracks if t.ready]
        self.last_batch_size = len(ready)
        if not ready or self.mode == "none":
            return
        if self.mode == "oracle":
            views = self.true_view_groups() if true_view is None else np.asarray(true_view)
            emotions = self.inputs.truth.pedestrians.emotions
            if views.shape != emotions.shape:
                raise ValueError(f"true_view must hold one view group per pedestrian, shape {emotions.shape}, "
                                 f"got {views.shape}")
            for track in ready:
                probs = np.zeros((len(EMOTIONS), N_VIEW_GROUPS))
                probs[int(emotions[track.true_index]), int(views[track.true_index])] = 1.0
                track.emotion_probs = probs
                track.classified_at = sim_time
        else:
            if self.config.window_frame == "camera":
                batch = np.stack([t.window() for t in ready])
            else:
                batch = np.stack([self.centred_window(t) for t in ready])
            probs = self.classifier.predict_proba(batch)
            fuse = self.config.emotion_fusion == "track"
            priors = self.motion_views(ready, probs.shape[2]) if self.config.view_fusion == "motion" else None
            for k, (track, p) in enumerate(zip(ready, probs, strict=True)):
                table = fuse_emotion(track, p) if fuse else p
                track.emotion_probs = table if priors is None else with_view_prior(table, priors[k])
                track.classified_at = sim_time
            self.last_run = ClassifierRun(sim_time, tuple(ready), batch, np.asarray(probs), priors)
        self.n_classifier_runs += 1

    def motion_views(self, tracks: list[Track], n_groups: int = N_VIEW_GROUPS) -> np.ndarray:
        """(B, G) each track's :func:`motion_view_likelihood`, seen from the camera's last frame."""
        camera_xy = (self.last_frame.position if self.last_frame is not None
                     else self.camera.pose(self.inputs.data)[0])[:2]
        return np.stack([motion_view_likelihood(t, camera_xy, n_groups) for t in tracks])

    def centred_window(self, track: Track) -> np.ndarray:
        """The track's window seen by a level camera at the camera's current position, looking at the
        window's mean position: ego-motion removed (odometry is known) and the person on the optical
        axis, as in the classifier's training views."""
        world = track.world_window()
        position = self.last_frame.position if self.last_frame is not None else self.camera.pose(
            self.inputs.data)[0]
        centre = nanmean_rows(np.ascontiguousarray(world[..., :2].reshape(-1, 2)))
        yaw = math.atan2(centre[1] - position[1], centre[0] - position[0])
        return (world - position) @ world_to_camera_matrix(yaw).T

    def true_view_groups(self) -> np.ndarray:
        """(N,) view group of each pedestrian seen from the camera: from the body's heading where the world
        says so (v2), else from the walking direction (the hips' facing when standing still)."""
        truth = self.inputs.truth
        joints = truth.pedestrians.joints
        if len(joints) == 0:
            return np.zeros(0, dtype=np.int64)
        if truth.view_from_heading:  # the body's heading (v2)
            heading = truth.pedestrian_headings()
            walk = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        else:  # the crowd velocity, the hips' facing when still (v0, v1)
            walk = np.array(truth.pedestrian_velocities(), dtype=float).reshape(-1, 2)
            hips = joints[:, JOINT_INDEX["l_hip"], :2] - joints[:, JOINT_INDEX["r_hip"], :2]
            facing = np.stack([hips[:, 1], -hips[:, 0]], axis=1)  # the left-hip vector turned -90 deg
            still = np.linalg.norm(walk, axis=1) < 1e-3
            walk[still] = facing[still]
        cam_xy = self.inputs.data.cam_xpos[self.camera.camera, :2]
        return np.asarray(view_group(view_angle(walk, joints[:, 0, :2], cam_xy)), dtype=np.int64).reshape(-1)

    @staticmethod
    def _centres_now(tracks: list[Track], sim_time: float) -> np.ndarray:
        """(K, 2) world position of each person now: the last detection, moved on by the velocity
        while the track coasts."""
        ages = np.array([max(sim_time - t.last_time, 0.0) for t in tracks])
        velocities = np.array([t.world_velocity for t in tracks])
        return np.array([t.world_position for t in tracks]) + velocities * ages[:, None]

    def _associate(self, tracks: list[Track], centres: np.ndarray, scan: LidarScan) -> list[np.ndarray]:
        """Each track's lidar beams (sorted indices), all tracks at once so that no beam goes to two;
        ``centres`` (K, 2) are the people's world positions now."""
        cfg = self.config
        if cfg.association == "oracle":
            ped = scan.hit_kind == HitKind.PEDESTRIAN
            return [np.flatnonzero(ped & (scan.hit_id == t.true_index)) for t in tracks]
        if not tracks:
            return []
        if len(scan.ranges) != len(self._lidar_cos):
            raise ValueError(f"the scan has {len(scan.ranges)} beams but the world's lidar has "
                             f"{len(self._lidar_cos)}; pass scans of Perception.lidar")
        # Into the scan frame, in its plane: R^T (p - origin) with p at the scan's height.
        rot = scan.rotation
        rel = centres - scan.origin[:2]
        local = np.ascontiguousarray(rel @ rot[:2, :2])
        windows = np.empty((len(tracks), 2), dtype=np.int64)
        label = np.empty(len(scan.ranges), dtype=np.int64)
        _label_beams(local, scan.ranges, self._lidar_cos, self._lidar_sin, self._lidar_a0, self._lidar_da,
                     cfg.body_radius, math.radians(cfg.bearing_margin_deg), cfg.depth_gate, windows, label)
        beams, ends = _beams_by_track(label, windows)
        bounds = [0, *ends.tolist()]
        return [beams[bounds[k]:bounds[k + 1]] for k in range(len(tracks))]


@numba.njit(cache=True)
def _beams_by_track(label, windows):
    """Every track's beams (those labelled with it inside its window, ascending) one track after the
    other, and where each track's run ends."""
    k_tracks = windows.shape[0]
    ends = np.empty(k_tracks, dtype=np.int64)
    out = np.empty(label.size, dtype=np.int64)
    n = 0
    for k in range(k_tracks):
        for i in range(windows[k, 0], windows[k, 1] + 1):  # _label_beams keeps the windows inside the scan
            if label[i] == k:
                out[n] = i
                n += 1
        ends[k] = n
    return out[:n], ends


@numba.njit(cache=True)
def _label_beams(centres, ranges, cos_a, sin_a, a0, da, reach, margin, gate, windows, label):
    """Label each beam with the track (row of ``centres``, scan frame) it belongs to, or -1.

    A beam can be track k's if it lies in the angle that a disc of radius ``reach`` around the
    centre subtends (plus ``margin``), its range is within ``gate`` of the centre's distance and it
    ends within ``reach`` of the centre; among several tracks the nearest centre takes it. Then a
    run of a track's beams that goes on past the track's window at about the same range (a wall or
    an obstacle beside the person, not a leg) is dropped. ``windows`` (K, 2) gets each track's
    first and last beam (last < first when the person is outside the scan's field).
    """
    n = ranges.size
    gap_best = np.full(n, np.inf)
    label[:] = -1
    for k in range(centres.shape[0]):
        cx, cy = centres[k, 0], centres[k, 1]
        distance = math.sqrt(cx * cx + cy * cy)
        bearing = math.atan2(cy, cx)
        half = math.atan2(reach, distance) + margin if distance > reach else math.pi
        lo = max(int(math.ceil((bearing - half - a0) / da)), 0)
        hi = min(int(math.floor((bearing + half - a0) / da)), n - 1)
        windows[k, 0], windows[k, 1] = lo, hi
        for i in range(lo, hi + 1):
            r = ranges[i]
            if abs(r - distance) > gate:
                continue
            ex, ey = r * cos_a[i] - cx, r * sin_a[i] - cy
            gap = math.sqrt(ex * ex + ey * ey)
            if gap <= reach and gap < gap_best[i]:
                gap_best[i] = gap
                label[i] = k
    for k in range(centres.shape[0]):
        lo, hi = windows[k, 0], windows[k, 1]
        i = lo
        while i <= hi:
            if label[i] != k:
                i += 1
                continue
            a = i
            while i + 1 <= hi and label[i + 1] == k:
                i += 1
            b = i
            extended = (a == lo and a > 0 and abs(ranges[a - 1] - ranges[a]) < gate / 2) or \
                (b == hi and b < n - 1 and abs(ranges[b + 1] - ranges[b]) < gate / 2)
            if extended:
                for j in range(a, b + 1):
                    label[j] = -1
            i += 1
