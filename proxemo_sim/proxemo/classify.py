"""Classify the walk in a file (``proxemo-sim classify``): BVH, Emotion-Gait features (.h5) or .npy.

The walk is brought to the simulator frame (z up, metres) at the classifier's frame rate (30 fps).
For each 75-frame window a virtual level camera stands ``camera_distance`` metres from the window's
mean root position, at ``camera_yaw`` degrees from the walker's heading (0: in front, facing the
walker; 180: behind; counter-clockwise seen from above), at the root's height, looking at the
walker. The windows' probability tables are averaged for the overall answer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from proxemo_sim.gait.skeleton import EMOTIONS, JOINT_INDEX, N_JOINTS
from proxemo_sim.gait.views import to_camera_frame, yup_to_zup

from .classifier import EmotionClassifier

CLASSIFIER_FPS = 30.0
MIN_TRAVEL_M = 0.2


@dataclass
class Walk:
    joints: np.ndarray  # (T, 16, 3) z up, metres
    fps: float
    source: str


def _check_skeleton(joints: np.ndarray, source: str, up_hint: str) -> None:
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f"{source}: expected a gait of shape (T, {N_JOINTS}, 3) (16 joints x xyz), "
                         f"got {joints.shape}")
    if not np.isfinite(joints).all():
        raise ValueError(f"{source}: the gait contains NaN or infinite coordinates")
    head = joints[:, JOINT_INDEX["head"]]
    feet = (joints[:, JOINT_INDEX["l_foot"]] + joints[:, JOINT_INDEX["r_foot"]]) / 2
    height = float(np.median(head[:, 2] - feet[:, 2]))
    extent = float(np.median(np.linalg.norm(head - feet, axis=1)))
    if not extent > 0 or height < 0.7 * extent:
        raise ValueError(f"{source}: no recognisable upright 16-joint skeleton (the head is not above "
                         f"the feet along the up axis); the joints must follow the Emotion-Gait order "
                         f"(root, spine, neck, head, ...){up_hint}")


def trim_start_transient(joints: np.ndarray, max_frames: int = 15, factor: float = 4.0) -> np.ndarray:
    """Drop leading frames that jump to the walk (a mocap reference pose or T-pose blend-in).

    A frame is dropped while its largest joint displacement relative to the root, to the next frame,
    exceeds ``factor`` times the walk's median, within the first ``max_frames`` frames.
    """
    if len(joints) < 3:
        return joints
    rel = joints - joints[:, :1]
    jump = np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1)
    typical = float(np.median(jump))
    start = 0
    while start < min(max_frames, len(jump)) and jump[start] > factor * typical > 0:
        start += 1
    return joints[start:]


def load_walk(path: Path, key: str | None = None, up: str = "y", fps: float = CLASSIFIER_FPS,
              start_frame: int = 0, trim_start: bool = True) -> Walk:
    """Read a walk from a BVH file, an Emotion-Gait features file or a (T, 16, 3) .npy array.

    ``up`` (the file's up axis, "y" or "z") and ``fps`` apply to .h5 and .npy files; a BVH file states
    its frame rate and is read by ``gait.bvh.load_bvh``. ``start_frame`` drops file frames at the start;
    ``trim_start`` then drops a leading transient (``trim_start_transient``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"walk file {path} not found")
    if up not in ("y", "z"):
        raise ValueError(f"--up must be 'y' or 'z', got {up!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be a positive number, got {fps}")
    if start_frame < 0:
        raise ValueError(f"--start-frame must be >= 0, got {start_frame}")
    suffix = path.suffix.lower()
    hint = "; pass --up z if the file is z-up" if up == "y" else "; pass --up y if the file is y-up"
    if suffix == ".bvh":
        from proxemo_sim.gait.bvh import load_bvh, resample

        motion = load_bvh(path, start_frame=start_frame)
        joints = resample(motion.joints, motion.fps, CLASSIFIER_FPS)
        _check_skeleton(joints, str(path), "")
        return Walk(trim_start_transient(joints) if trim_start else joints, CLASSIFIER_FPS, str(path))
    if suffix in (".h5", ".hdf5"):
        import h5py

        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise ValueError(f"{path} is not a readable HDF5 file: {exc}") from exc
        with f:
            keys = list(f.keys())
            if not keys:
                raise ValueError(f"{path}: no gaits in the file")
            if key is None:
                key = keys[0]
            elif key not in f:
                raise ValueError(f"{path}: no gait {key!r} (first keys: {keys[:5]})")
            item = f[key]
            if not isinstance(item, h5py.Dataset):
                raise ValueError(f"{path}: {key!r} is a group; expected one (T, 48) dataset per gait")
            raw = np.asarray(item[()], dtype=np.float64)
        source = f"{path}[{key}]"
    elif suffix == ".npy":
        try:
            raw = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise ValueError(f"{path} is not a readable .npy array: {exc}") from exc
        raw = np.asarray(raw, dtype=np.float64) if np.issubdtype(np.asarray(raw).dtype, np.number) else raw
        source = str(path)
    else:
        raise ValueError(f"{path}: unknown file type {suffix!r}; expected .bvh, .h5 (Emotion-Gait features) "
                         f"or .npy (T, 16, 3)")
    if not isinstance(raw, np.ndarray) or raw.dtype.kind not in "fiu":
        raise ValueError(f"{source}: expected a numeric (T, 16, 3) array")
    if raw.ndim == 2 and raw.shape[1] == 3 * N_JOINTS:  # the Emotion-Gait (T, 48) layout
        raw = raw.reshape(len(raw), N_JOINTS, 3)
    if raw.ndim != 3 or raw.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f"{source}: expected a gait of shape (T, {N_JOINTS}, 3) or (T, 48), got {raw.shape}")
    raw = raw[start_frame:]
    joints = yup_to_zup(raw) if up == "y" and np.isfinite(raw).all() else raw
    _check_skeleton(joints, source, hint)
    if fps != CLASSIFIER_FPS:
        from proxemo_sim.gait.bvh import resample

        joints = resample(joints, fps, CLASSIFIER_FPS)
    return Walk(trim_start_transient(joints) if trim_start else joints, CLASSIFIER_FPS, source)


def heading_of(window: np.ndarray) -> float:
    """Walking direction (yaw, rad) of a (T, 16, 3) z-up window: root travel, else the hips' facing."""
    root = window[:, JOINT_INDEX["root"], :2]
    travel = root[-1] - root[0]
    if np.linalg.norm(travel) >= MIN_TRAVEL_M:
        return float(np.arctan2(travel[1], travel[0]))
    left = (window[:, JOINT_INDEX["l_hip"], :2] - window[:, JOINT_INDEX["r_hip"], :2]).mean(axis=0)
    return float(np.arctan2(-left[0], left[1]))  # the hip line (right to left) turned by -90 deg


def camera_windows(joints: np.ndarray, window: int, stride: int, camera_yaw_deg: float,
                   camera_distance: float) -> tuple[np.ndarray, list[int]]:
    """(T, 16, 3) z-up walk -> (N, window, 16, 3) camera-frame windows and their start frames."""
    t = len(joints)
    if t < window:
        raise ValueError(f"the gait has {t} frames at {CLASSIFIER_FPS:g} fps; a window needs {window} "
                         f"({window / CLASSIFIER_FPS:.1f} s)")
    if stride < 1:
        raise ValueError(f"--stride must be at least 1, got {stride}")
    if not (np.isfinite(camera_distance) and camera_distance > 0):
        raise ValueError(f"--camera-distance must be a positive number of metres, got {camera_distance}")
    if not np.isfinite(camera_yaw_deg):
        raise ValueError(f"--camera-yaw must be finite degrees, got {camera_yaw_deg}")
    starts = list(range(0, t - window + 1, stride))
    out = np.empty((len(starts), window, N_JOINTS, 3))
    for i, s in enumerate(starts):
        w = joints[s:s + window]
        bearing = heading_of(w) + np.radians(camera_yaw_deg)  # direction walker -> camera
        centre = w[:, JOINT_INDEX["root"]].mean(axis=0)
        cam_pos = np.array([centre[0] + camera_distance * np.cos(bearing),
                            centre[1] + camera_distance * np.sin(bearing), w[0, JOINT_INDEX["root"], 2]])
        out[i] = to_camera_frame(w, cam_pos, bearing + np.pi)
    return out, starts


def _named(probs_row: np.ndarray) -> dict[str, float]:
    return {name: float(p) for name, p in zip(EMOTIONS, probs_row, strict=True)}


def classify_walk(classifier: EmotionClassifier, walk: Walk, camera_yaw_deg: float = 0.0,
                  camera_distance: float = 3.0, stride: int = 10) -> dict:
    """Per-window and overall emotion / view group of a walk (the ``classify --json`` document)."""
    windows, starts = camera_windows(walk.joints, classifier.window, stride, camera_yaw_deg, camera_distance)
    probs = classifier.predict_proba(windows)
    result = {"windows": []}
    for s, p in zip(starts, probs, strict=True):
        emo = p.sum(axis=1)
        result["windows"].append({"start_frame": int(s), "emotion": EMOTIONS[int(emo.argmax())],
                                  "emotion_probs": _named(emo), "view_group": int(p.sum(axis=0).argmax()) + 1,
                                  "probs": p.tolist()})
    mean = probs.mean(axis=0)
    emo = mean.sum(axis=1)
    result.update({"emotion": EMOTIONS[int(emo.argmax())], "emotion_probs": _named(emo),
                   "view_group": int(mean.sum(axis=0).argmax()) + 1})
    return result
