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
from tokenize import TokenError

import numpy as np

from proxemo_sim.files import first_line
from proxemo_sim.gait.skeleton import EMOTIONS, JOINT_INDEX, N_JOINTS
from proxemo_sim.gait.views import to_camera_frame, yup_to_zup

from .classifier import EmotionClassifier

CLASSIFIER_FPS = 30.0
MIN_TRAVEL_M = 0.2
MAX_WALK_FRAMES = 100_000  # frames read from a .npy file (about 55 minutes at 30 fps)
MAX_COORDINATE_M = 1e4  # joints farther from the origin than this are not a walk in metres


@dataclass
class Walk:
    joints: np.ndarray  # (T, 16, 3) z up, metres
    fps: float
    source: str


def _check_skeleton(joints: np.ndarray, source: str, up_hint: str) -> None:
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f"{source}: expected a gait of shape (T, {N_JOINTS}, 3) (16 joints x xyz), "
                         f"got {joints.shape}")
    if len(joints) == 0:
        raise ValueError(f"{source}: the gait has no frames")
    if not np.isfinite(joints).all():
        raise ValueError(f"{source}: the gait contains NaN or infinite coordinates")
    if np.abs(joints).max() > MAX_COORDINATE_M:
        raise ValueError(f"{source}: coordinates reach {np.abs(joints).max():.3g}; expected metres (at most "
                         f"{MAX_COORDINATE_M:g})")
    head = joints[:, JOINT_INDEX["head"]]
    feet = (joints[:, JOINT_INDEX["l_foot"]] + joints[:, JOINT_INDEX["r_foot"]]) / 2
    height = float(np.median(head[:, 2] - feet[:, 2]))
    extent = float(np.median(np.linalg.norm(head - feet, axis=1)))
    if not extent > 0 or height < 0.7 * extent:
        raise ValueError(f"{source}: no recognisable upright 16-joint skeleton (the head is not above "
                         f"the feet along the up axis); the joints must follow the Emotion-Gait order "
                         f"(root, spine, neck, head, ...){up_hint}")


def read_npy_gait(path: Path) -> np.ndarray:
    """A (T, 16, 3) or (T, 48) numeric array from a .npy file, as (T, 16, 3) float64.

    Never unpickles: object arrays are refused, and the header's dtype and shape are checked against
    the file's size (through a read-only memory map) before the data is copied.
    """
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic != b"\x93NUMPY":
        raise ValueError(f"{path}: not a .npy array file (it does not start with the NUMPY magic bytes)")
    try:
        mapped = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError, OverflowError, SyntaxError, TokenError, RecursionError) as exc:
        # numpy parses the header with ast/tokenize, hence the syntax errors of a mangled one.
        raise ValueError(f"{path}: not a readable .npy array ({first_line(exc)})") from None
    try:
        if mapped.dtype.kind not in "fiu" or mapped.dtype.fields is not None:
            raise ValueError(f"{path}: holds {mapped.dtype} values; expected a numeric (T, 16, 3) array")
        shape = mapped.shape
        if not ((len(shape) == 2 and shape[1] == 3 * N_JOINTS) or (len(shape) == 3 and shape[1:] == (N_JOINTS, 3))):
            raise ValueError(f"{path}: expected a gait of shape (T, {N_JOINTS}, 3) or (T, 48), got {shape}")
        if shape[0] > MAX_WALK_FRAMES:
            raise ValueError(f"{path}: {shape[0]} frames; at most {MAX_WALK_FRAMES} are read")
        joints = np.array(mapped, dtype=np.float64)
    finally:
        del mapped  # closes the memory map
    return joints.reshape(len(joints), N_JOINTS, 3)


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
    if not (np.isfinite(fps) and 1.0 <= fps <= 10_000.0):
        raise ValueError(f"--fps must be a frame rate from 1 to 10000, got {fps}")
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
        from proxemo_sim.gait.dataset import open_h5, read_gait_array

        with open_h5(path) as f:
            keys = list(f.keys())
            if not keys:
                raise ValueError(f"{path}: no gaits in the file")
            if key is None:
                key = keys[0]
            elif key not in keys:
                raise ValueError(f"{path}: no gait {key!r} (first keys: {keys[:5]})")
            raw = read_gait_array(f, key, path)
        source = f"{path}[{key}]"
    elif suffix == ".npy":
        raw = read_npy_gait(path)
        source = str(path)
    else:
        raise ValueError(f"{path}: unknown file type {suffix!r}; expected .bvh, .h5 (Emotion-Gait features) "
                         f"or .npy (T, 16, 3)")
    raw = raw[start_frame:]  # (T, 16, 3) float64, checked by the readers
    if len(raw) == 0:
        raise ValueError(f"{source}: no frames left after dropping {start_frame} (--start-frame)")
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
