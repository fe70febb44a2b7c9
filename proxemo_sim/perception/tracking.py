"""Tracks over camera frames: ids, 75-frame gait windows, positions and velocities, with tracker errors.

Detections carry the true pedestrian index (:attr:`CameraFrame.index`), so association itself is
perfect; a real tracker's failures are then injected on purpose, each frame, with the
generator passed in:

* **drops** (``drop_prob`` per track and frame): the track ends and the person, when next seen,
  starts a new track with a new id and an empty window;
* **id switches** (``id_switch_prob`` per pair of tracks closer than ``switch_distance``, per frame):
  the two tracks swap the people they follow, so each keeps its id and window but the frames that
  follow are the other person's (what a switch does to a real gait window);
* **short occlusions**: a person not seen in a frame keeps the track for ``max_missed`` frames
  (the window gets an all-NaN frame, so time stays uniform); after that the track ends.
* **re-identification** (``reid_seconds`` > 0, v3): a track that ended (or was dropped) is remembered
  for ``reid_seconds``; when its person is detected again in that time, the new track takes back the
  old id and its emotion evidence (a fresh window: the frames in between are gone), as an appearance
  re-identifier lets a pose tracker do. Each such re-identification fails with ``reid_miss_prob``
  (drawn from the generator; none without one), and the person then starts a new track.

Positions are tracked in the world (the robot's odometry is taken as known) and reported in the
robot frame; the velocity is the pedestrian's ground velocity, a least-squares slope of the last
``velocity_frames`` positions, expressed in the robot frame's axes (not relative to the moving robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from proxemo_sim.gait.skeleton import N_JOINTS
from proxemo_sim.sensors.camera import CameraFrame, detection_centres


@dataclass(frozen=True)
class TrackerConfig:
    drop_prob: float = 0.0  # per track and frame: the track is lost and restarts with a new id
    id_switch_prob: float = 0.0  # per nearby pair and frame: the two tracks swap people
    switch_distance: float = 1.0  # m: tracks closer than this can switch
    max_missed: int = 15  # frames without a detection before a track ends (0.5 s at 30 Hz)
    velocity_frames: int = 15  # detections in the velocity fit (0.5 s at 30 Hz)
    reid_seconds: float = 0.0  # s an ended track can be re-identified (0: never; v0-v2)
    reid_miss_prob: float = 0.1  # per re-identification: it fails and the person starts a new track

    def __post_init__(self) -> None:
        if not (isinstance(self.reid_seconds, (int, float)) and np.isfinite(self.reid_seconds)
                and 0 <= self.reid_seconds <= 600):
            raise ValueError(f"TrackerConfig.reid_seconds must be from 0 to 600 s, got {self.reid_seconds!r}")
        for name in ("drop_prob", "id_switch_prob", "reid_miss_prob"):
            value = getattr(self, name)
            if not (0 <= value <= 1):
                raise ValueError(f"TrackerConfig.{name} must be a probability in [0, 1], got {value!r}")
        if not (np.isfinite(self.switch_distance) and self.switch_distance >= 0):
            raise ValueError(f"TrackerConfig.switch_distance must be a finite number >= 0, got "
                             f"{self.switch_distance!r}")
        for name, low in (("max_missed", 0), ("velocity_frames", 2)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"TrackerConfig.{name} must be an integer >= {low}, got {value!r}")


@dataclass
class Track:
    """One tracked person. ``true_index`` is for evaluation (and the oracle) only."""

    track_id: int
    true_index: int
    ring: np.ndarray  # (W, 16, 3) camera-frame joints, NaN where missing; frame k at (start + k) % W
    n_frames: int = 0  # frames since the track started (missed ones included)
    missed: int = 0  # consecutive frames without a detection
    last_time: float = 0.0  # s, time of the last detection
    world_position: np.ndarray = field(default_factory=lambda: np.zeros(2))  # at the last detection
    last_joints: np.ndarray = field(default_factory=lambda: np.full((N_JOINTS, 3), np.nan))  # camera frame
    emotion_probs: np.ndarray | None = None  # (4, G) from the last classifier run, None before
    classified_at: float | None = None  # s, time of that run
    history: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (time, x, y) ring of detections
    n_history: int = 0  # detections written to ``history`` so far
    world_ring: np.ndarray | None = None  # (W, 16, 3) the same frames in world coordinates
    emotion_log_sum: np.ndarray | None = None  # (4,) summed log emotion marginals of the classifier runs
    n_runs: int = 0  # classifier runs on this track

    def __post_init__(self) -> None:
        if self.world_ring is None:
            self.world_ring = np.full_like(self.ring, np.nan)
        # Computed when read (a step's three frames would otherwise compute them three times): the velocity
        # fit of the history as it is (it changes only with a detection), and the robot-frame position and
        # velocity in the pose of the last frame the track was alive in.
        self._world_velocity = np.zeros(2)
        self._velocity_stale = False
        self._robot_frame: tuple[float, float, float, float] | None = None  # (cos, sin, x, y) of the base pose
        self._robot_xy = (np.zeros(2), np.zeros(2))

    @property
    def world_velocity(self) -> np.ndarray:
        """(2,) ground velocity in the world, m/s: the least-squares slope of the last detections."""
        if self._velocity_stale:
            self._world_velocity = _slope(self.history, min(self.n_history, len(self.history)))
            self._velocity_stale = False
        return self._world_velocity

    @world_velocity.setter
    def world_velocity(self, value: np.ndarray) -> None:
        self._world_velocity, self._velocity_stale = value, False

    @property
    def position(self) -> np.ndarray:
        """(2,) robot frame, m: the last detection, in the base pose of the last frame the track was alive in."""
        return self._robot_values()[0]

    @position.setter
    def position(self, value: np.ndarray) -> None:
        self._robot_xy, self._robot_frame = (value, self._robot_values()[1]), None

    @property
    def velocity(self) -> np.ndarray:
        """(2,) the ground velocity in the robot frame's axes, m/s (that frame's)."""
        return self._robot_values()[1]

    @velocity.setter
    def velocity(self, value: np.ndarray) -> None:
        self._robot_xy, self._robot_frame = (self._robot_values()[0], value), None

    def _robot_values(self) -> tuple[np.ndarray, np.ndarray]:
        if self._robot_frame is not None:
            c, sn, bx, by = self._robot_frame
            wp, wv = self.world_position, self.world_velocity
            px, py, vx, vy = float(wp[0]) - bx, float(wp[1]) - by, float(wv[0]), float(wv[1])
            self._robot_xy = (np.array([c * px + sn * py, -sn * px + c * py]),
                              np.array([c * vx + sn * vy, -sn * vx + c * vy]))
            self._robot_frame = None
        return self._robot_xy

    @property
    def window_length(self) -> int:
        return len(self.ring)

    @property
    def ready(self) -> bool:
        """The window holds a full ``window_length`` frames."""
        return self.n_frames >= len(self.ring)

    def window(self) -> np.ndarray:
        """(W, 16, 3) camera-frame joints (each in its own frame's camera pose), oldest frame first
        (NaN before the track started)."""
        return self._ordered(self.ring)

    def world_window(self) -> np.ndarray:
        """(W, 16, 3) the window's joints in the world frame, oldest frame first."""
        return self._ordered(self.world_ring)

    def _ordered(self, ring: np.ndarray) -> np.ndarray:
        head = self.n_frames % len(ring)
        return np.roll(ring, -head, axis=0) if head else ring.copy()

    def push(self, joints_cam: np.ndarray | None, joints_world: np.ndarray | None = None) -> None:
        """Append one frame (None: not seen in it)."""
        slot = self.n_frames % len(self.ring)
        if joints_cam is None:
            self.ring[slot] = np.nan
            self.world_ring[slot] = np.nan
        else:
            self.ring[slot] = joints_cam
            self.world_ring[slot] = np.nan if joints_world is None else joints_world
        self.n_frames += 1


class Tracker:
    """Keeps one track per seen person across frames and injects the configured errors."""

    def __init__(self, config: TrackerConfig | None = None, window: int = 75):
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"the tracker's window must be a positive integer of frames, got {window!r}")
        self.config = config or TrackerConfig()
        self.window = window
        self.reset()

    def reset(self) -> None:
        self.tracks: list[Track] = []  # alive tracks, in id order
        self.lost: dict[int, tuple[Track, float]] = {}  # person -> (ended track, when), for re-identification
        self.n_reids = 0
        self._next_id = 0
        self.n_drops = 0
        self.n_switches = 0

    def _new_track(self, index: int) -> Track:
        track = Track(self._next_id, index, np.full((self.window, N_JOINTS, 3), np.nan),
                      history=np.zeros((self.config.velocity_frames, 3)))
        self._next_id += 1
        return track

    def update(self, frame: CameraFrame, rng: np.random.Generator | None) -> list[Track]:
        """Fold one camera frame into the tracks; returns the alive tracks in id order.

        ``rng`` draws the drops and switches (None: an error-free tracker).
        """
        cfg = self.config
        tracks = self.tracks
        if rng is not None and cfg.drop_prob > 0 and tracks:
            keep = rng.random(len(tracks)) >= cfg.drop_prob
            self.n_drops += int(len(tracks) - keep.sum())
            if cfg.reid_seconds > 0:
                for t, k in zip(tracks, keep, strict=True):
                    if not k:
                        self.lost[t.true_index] = (t, frame.time)
            tracks = [t for t, k in zip(tracks, keep, strict=True) if k]
        if rng is not None and cfg.id_switch_prob > 0 and len(tracks) > 1:
            self._switch(tracks, rng)

        by_person = {t.true_index: t for t in tracks}
        seen = set()
        if len(frame.index):
            centres = frame.to_world(detection_centres(frame.joints))[:, :2]
            joints_world = frame.to_world(frame.joints)
        for row, index in enumerate(frame.index.tolist()):
            track = by_person.get(index)
            if track is None:
                track = self._new_track(index)
                if cfg.reid_seconds > 0:
                    self._reidentify(track, frame.time, rng)
                tracks.append(track)
            track.push(frame.joints[row], joints_world[row])
            track.missed = 0
            track.last_time = frame.time
            track.last_joints = frame.joints[row]
            track.world_position = centres[row]
            slot = track.n_history % len(track.history)
            track.history[slot] = (frame.time, centres[row, 0], centres[row, 1])
            track.n_history += 1
            track._velocity_stale = True  # the slope of the new history, when read
            seen.add(track.track_id)
        alive = []
        c, sn = math.cos(frame.base_pose[2]), math.sin(frame.base_pose[2])
        robot_frame = (c, sn, float(frame.base_pose[0]), float(frame.base_pose[1]))
        for track in tracks:
            if track.track_id not in seen:
                track.push(None)
                track.missed += 1
                if track.missed > cfg.max_missed:
                    if cfg.reid_seconds > 0:
                        self.lost[track.true_index] = (track, frame.time)
                    continue
            track._robot_frame = robot_frame  # position and velocity in this frame's pose, when read
            alive.append(track)
        alive.sort(key=lambda t: t.track_id)
        self.tracks = alive
        if self.lost:
            self.lost = {k: v for k, v in self.lost.items() if frame.time - v[1] <= cfg.reid_seconds}
        return alive

    def _reidentify(self, track: Track, now: float, rng: np.random.Generator | None) -> None:
        """Give a new ``track`` the id and emotion evidence of its person's ended track, if one ended within
        ``reid_seconds`` and the re-identification does not miss."""
        old = self.lost.pop(track.true_index, None)
        if old is None or now - old[1] > self.config.reid_seconds:
            return
        if rng is not None and rng.random() < self.config.reid_miss_prob:
            return
        previous = old[0]
        track.track_id = previous.track_id
        track.emotion_log_sum, track.n_runs = previous.emotion_log_sum, previous.n_runs
        track.emotion_probs, track.classified_at = previous.emotion_probs, previous.classified_at
        self.n_reids += 1

    def _switch(self, tracks: list[Track], rng: np.random.Generator) -> None:
        """Swap the people of nearby pairs, each track at most once per frame."""
        cfg = self.config
        pos = np.array([t.world_position for t in tracks])
        gap = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        pairs = [(i, j) for i in range(len(tracks)) for j in range(i + 1, len(tracks))
                 if gap[i, j] < cfg.switch_distance]
        if not pairs:
            return
        draws = rng.random(len(pairs))
        used = set()
        for (i, j), u in zip(pairs, draws, strict=True):
            if u < cfg.id_switch_prob and i not in used and j not in used:
                tracks[i].true_index, tracks[j].true_index = tracks[j].true_index, tracks[i].true_index
                used.update((i, j))
                self.n_switches += 1


def rotate_to_robot(vector_xy: np.ndarray, yaw: float) -> np.ndarray:
    """A world horizontal vector expressed in the axes of a robot heading ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * vector_xy[0] + s * vector_xy[1], -s * vector_xy[0] + c * vector_xy[1]])


@numba.njit(cache=True)
def _slope(history: np.ndarray, count: int) -> np.ndarray:
    """Least-squares velocity (2,) of the first ``count`` (time, x, y) rows (any order); zero with
    fewer than two. Compiled: it runs for every detection of every frame."""
    out = np.zeros(2)
    if count < 2:
        return out
    mt = mx = my = 0.0
    for i in range(count):
        mt += history[i, 0] / count
        mx += history[i, 1] / count
        my += history[i, 2] / count
    stt = stx = sty = 0.0
    for i in range(count):
        dt = history[i, 0] - mt
        stt += dt * dt
        stx += dt * (history[i, 1] - mx)
        sty += dt * (history[i, 2] - my)
    if stt > 0:
        out[0], out[1] = stx / stt, sty / stt
    return out
