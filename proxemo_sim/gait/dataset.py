"""The Emotion-Gait data layout, its loader, the paper's lazy view augmentation and gait-identity splits.

Layout (REFERENCE section 4): ``features.h5`` holds one dataset per gait, shape (T, 48) = T frames x
16 joints x (x, y, z), y up, root at the origin in the first frame; ``labels.h5`` holds one integer per
gait under the same key. ``params.json`` (written by ``proxemo-sim gaits make``) maps each key to the
generator parameters of that gait. Real Emotion-Gait files use the same layout with varying T and an
inconsistent label order, hence ``label_order``.

The augmentation of the paper (72 rotations x 4 distances per gait) is computed on access by
:class:`AugmentedGaits`: each item is one precomputed 3x3 matrix applied to one precomputed window.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from proxemo_sim.files import first_line, read_json
from proxemo_sim.gait.skeleton import EMOTIONS, JOINT_INDEX, N_JOINTS
from proxemo_sim.gait.views import YUP_TO_WORLD, view_group, world_to_camera_matrix, zup_to_yup

FEATURES_FILE = "features.h5"
LABELS_FILE = "labels.h5"
PARAMS_FILE = "params.json"

STEP_LABEL_ORDER: tuple[str, ...] = ("angry", "neutral", "happy", "sad")
"""The label order of the STEP code's Emotion-Gait files (REFERENCE section 4)."""


@dataclass
class Gait:
    """One gait: joints (T, 16, 3) float32 in the y-up file frame, label in the canonical EMOTIONS order."""

    key: str
    joints: np.ndarray
    label: int


def write_emotion_gait(out_dir, gaits: Sequence[Gait], params: dict[str, dict] | None = None) -> None:
    """Write features.h5, labels.h5 and params.json into out_dir.

    The files are written into a temporary folder and moved into place only once all three are complete,
    so a failure leaves no half-written file. params, when given, must have exactly
    the gait keys.
    """
    out = Path(out_dir)
    if not gaits:
        raise ValueError("write_emotion_gait: no gaits to write")
    keys = [g.key for g in gaits]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"write_emotion_gait: duplicate gait keys {dup[:5]}")
    for g in gaits:
        _check_gait(g)
    params = {} if params is None else params
    if params and set(params) != set(keys):
        missing = sorted(set(keys) - set(params))[:5]
        extra = sorted(set(params) - set(keys))[:5]
        raise ValueError(
            f"write_emotion_gait: params keys differ from gait keys (missing {missing}, extra {extra})")
    params_text = json.dumps(params, indent=1, sort_keys=True, allow_nan=False)

    # A new folder is built beside its final place and renamed in one step; into an existing folder the
    # three finished files are moved one by one.
    fresh = not out.exists()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent if fresh else out))
    try:
        # HDF5 files are built in memory and written by Python: a full disk is then an OSError, where
        # HDF5's own writes crashed the process (h5py dies in a destructor) and left the folder behind.
        (tmp / FEATURES_FILE).write_bytes(_h5_image(
            {g.key: g.joints.reshape(len(g.joints), N_JOINTS * 3).astype(np.float32) for g in gaits}))
        (tmp / LABELS_FILE).write_bytes(_h5_image({g.key: np.int64(g.label) for g in gaits}))
        (tmp / PARAMS_FILE).write_text(params_text)
        if fresh:
            os.rename(tmp, out)
        else:
            for name in (FEATURES_FILE, LABELS_FILE, PARAMS_FILE):
                os.replace(tmp / name, out / name)
    except OSError as exc:
        raise OSError(f"could not write the dataset in {out} ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _h5_image(datasets: dict[str, np.ndarray]) -> bytes:
    """The bytes of an HDF5 file holding ``datasets`` (name -> array), built in memory."""
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        for key, value in datasets.items():
            f.create_dataset(key, data=value)
    return buffer.getvalue()


def data_fingerprint(features: str | Path) -> str:
    """sha256 (first 16 hex digits) of a features file's gaits: keys and joint values, in key order.
    Two files with the same fingerprint hold the same gaits, whatever HDF5 wrote around them."""
    import hashlib

    digest = hashlib.sha256()
    with open_h5(Path(features)) as f:
        for key in sorted(f.keys()):
            digest.update(key.encode())
            digest.update(np.ascontiguousarray(f[key][()], dtype=np.float32).tobytes())
    return digest.hexdigest()[:16]


def generator_fingerprint() -> str:
    """sha256 (first 16 hex digits) of the source of the modules that shape synthetic gaits
    (generator, skeleton, dataset layout): it changes whenever ``gaits make`` may make other gaits."""
    import hashlib

    from proxemo_sim.gait import generator, skeleton

    digest = hashlib.sha256()
    for module in (generator, skeleton):
        digest.update(Path(module.__file__).read_bytes())
    digest.update(Path(__file__).read_bytes())
    return digest.hexdigest()[:16]


MAX_GAIT_FRAMES = 100_000
"""Longest gait read from a file (about 55 minutes at 30 fps); longer datasets are refused before reading."""


def open_h5(path: Path) -> h5py.File:
    """Open an HDF5 file for reading; a file that is not HDF5 raises ValueError naming it."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path}: not a readable HDF5 file ({first_line(exc)})") from None


def _dataset(h5: h5py.File, key: str, path: Path, what: str) -> h5py.Dataset:
    """The dataset stored under ``key``. Groups and links (soft, or to other files) are refused."""
    try:
        link = h5.get(key, getlink=True)
        if not isinstance(link, h5py.HardLink):
            raise ValueError(f"{path}: {what} {key!r} is a {type(link).__name__}; expected a dataset stored in "
                             f"the file")
        item = h5[key]
    except (KeyError, OSError, RuntimeError) as exc:
        raise ValueError(f"{path}: {what} {key!r} cannot be opened ({first_line(exc)})") from None
    if not isinstance(item, h5py.Dataset):
        raise ValueError(f"{path}: {what} {key!r} is a group; expected one dataset per gait")
    return item


def _read(item: h5py.Dataset, key: str, path: Path, what: str) -> np.ndarray:
    try:
        return np.asarray(item[()])
    except (OSError, RuntimeError, ValueError, TypeError) as exc:  # corrupt or unsupported storage
        raise ValueError(f"{path}: {what} {key!r} cannot be read ({first_line(exc)})") from None


def read_gait_array(h5: h5py.File, key: str, path: Path) -> np.ndarray:
    """Gait ``key`` of an open Emotion-Gait features file as (T, 16, 3) float64, y up.

    Dtype and shape are checked before anything is read: a (T, 48) or (T, 16, 3) array of numbers with
    1 <= T <= MAX_GAIT_FRAMES. Values are not checked (NaN stays NaN).
    """
    item = _dataset(h5, key, path, "gait")
    shape = item.shape  # None for an empty (null) dataset
    if item.dtype.kind not in "fiu":
        raise ValueError(f"{path}: gait {key!r} holds {item.dtype} values; expected numbers")
    if shape is None or not ((len(shape) == 2 and shape[1] == 3 * N_JOINTS) or
                             (len(shape) == 3 and shape[1:] == (N_JOINTS, 3))) or shape[0] == 0:
        raise ValueError(f"{path}: gait {key!r} has shape {shape}; expected (T, 48) or (T, 16, 3), T >= 1")
    if shape[0] > MAX_GAIT_FRAMES:
        raise ValueError(f"{path}: gait {key!r} has {shape[0]} frames; at most {MAX_GAIT_FRAMES} are read")
    joints = _read(item, key, path, "gait").astype(np.float64)
    return joints.reshape(len(joints), N_JOINTS, 3)


def _read_label(h5: h5py.File, key: str, path: Path) -> float:
    item = _dataset(h5, key, path, "label of")
    if item.dtype.kind not in "fiu" or item.shape is None or int(np.prod(item.shape)) != 1:
        raise ValueError(f"{path}: label of {key!r} is a {item.dtype} array of shape {item.shape}; expected "
                         f"one integer")
    return _read(item, key, path, "label of").reshape(-1)[0]


def load_emotion_gait(features_path, labels_path=None, label_order: Sequence[str] = EMOTIONS) -> list[Gait]:
    """Read an Emotion-Gait features file and its labels into a list of gaits (in key order).

    labels_path defaults to the features file's name with "features" replaced by "labels" (so
    ``features_ELMD.h5`` pairs with ``labels_ELMD.h5``). label_order names the emotion of each integer label
    in the file (e.g. :data:`STEP_LABEL_ORDER`); labels are converted to the canonical EMOTIONS order.
    A file that is not HDF5, holds no gaits, or holds anything but (T, 48) numeric arrays and one
    integer label per gait raises ValueError naming the file.
    """
    features_path = Path(features_path)
    if not features_path.is_file():
        raise FileNotFoundError(f"Emotion-Gait features file {features_path} not found")
    if labels_path is None:
        if "features" not in features_path.name:
            raise ValueError(f"cannot guess the labels file for {features_path}; pass labels_path")
        labels_path = features_path.with_name(features_path.name.replace("features", "labels"))
    labels_path = Path(labels_path)
    if not labels_path.is_file():
        raise FileNotFoundError(f"Emotion-Gait labels file {labels_path} not found")
    to_canonical = _label_map(label_order)

    gaits = []
    with open_h5(features_path) as feats, open_h5(labels_path) as labs:
        try:
            keys, label_keys = list(feats.keys()), set(labs.keys())
        except (OSError, RuntimeError) as exc:
            raise ValueError(f"{features_path} or {labels_path}: cannot list the gaits ({first_line(exc)})") from None
        if not keys:
            raise ValueError(f"{features_path}: no gaits in the file")
        missing = sorted(set(keys) - label_keys)
        if missing:
            raise ValueError(f"{labels_path}: no label for gaits {missing[:5]} of {features_path}")
        for key in keys:
            joints = read_gait_array(feats, key, features_path)
            if not np.all(np.isfinite(joints)):
                raise ValueError(f"{features_path}: gait {key!r} contains NaN or infinite values")
            if np.abs(joints).max() > np.finfo(np.float32).max:
                raise ValueError(f"{features_path}: gait {key!r} has values beyond float32's range")
            raw = _read_label(labs, key, labels_path)
            if not np.isfinite(raw) or raw != int(raw):
                raise ValueError(f"{labels_path}: label of {key!r} is {raw!r}; expected one integer")
            file_label = int(raw)
            if not 0 <= file_label < len(to_canonical):
                raise ValueError(
                    f"{labels_path}: label {file_label} of {key!r} is outside label_order "
                    f"{tuple(label_order)}"
                )
            gaits.append(Gait(key=key, joints=joints.astype(np.float32), label=to_canonical[file_label]))
    return gaits


def load_params(out_dir) -> dict[str, dict]:
    """Read params.json of a dataset folder written by write_emotion_gait (gait key -> parameters)."""
    path = Path(out_dir) / PARAMS_FILE
    params = read_json(path)
    if not isinstance(params, dict) or not all(isinstance(v, dict) for v in params.values()):
        raise ValueError(f"{path}: expected a JSON object of gait key -> parameter object")
    return params


def synthesize_gaits(
    per_emotion: int,
    seed: int,
    n_frames: int = 75,
    fps: float = 30.0,
    max_heading_deg: float = 15.0,
    max_turn_rate_deg: float = 0.0,
    progress: bool = False,
    speed_matched: bool | float = False,
    neutral_cues: tuple[str, ...] = (),
) -> tuple[list[Gait], dict[str, dict]]:
    """Generate per_emotion gaits of each emotion in the Emotion-Gait layout, with their parameters.

    Every gait is a new random person (``sample_body``) walking from the origin with a heading drawn
    uniformly in +-max_heading_deg and a turn rate in +-max_turn_rate_deg per second. Gait i draws from its
    own child of ``SeedSequence(seed)``, so a gait does not depend on how many others are made. Joints are
    converted to y up with the root of the first frame at the origin (the walk's translation is kept).
    With ``speed_matched`` every emotion's walking speed comes from one distribution
    (:func:`gait.generator.speed_matched`), so that speed says nothing of the emotion; the other draws of a
    gait are those of the ordinary dataset up to its speed (the heading and what follows then differ). A share
    in (0, 1) speed-matches the last share of each emotion's gaits; the others are exactly the gaits of the
    ordinary dataset with the same seed and per-emotion index.
    ``neutral_cues`` (names of ``gait.generator.EMOTION_CUES``) are drawn as for a neutral walker whatever the
    emotion: an ablation, to measure what the other cues carry.
    """
    from tqdm import tqdm

    from proxemo_sim.gait.generator import apply_emotion, sample_style, walk
    from proxemo_sim.gait.generator import speed_matched as match_speed
    from proxemo_sim.gait.skeleton import sample_body

    if isinstance(per_emotion, bool) or not isinstance(per_emotion, (int, np.integer)) or per_emotion < 1:
        raise ValueError(f"per_emotion must be a positive integer, got {per_emotion!r}")
    if not isinstance(n_frames, (int, np.integer)) or n_frames < 2:
        raise ValueError(f"n_frames must be an integer of at least 2, got {n_frames!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    for name, value in (("max_heading_deg", max_heading_deg), ("max_turn_rate_deg", max_turn_rate_deg)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a non-negative number of degrees, got {value!r}")
    share = float(speed_matched)
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"speed_matched must be a bool or a share in [0, 1], got {speed_matched!r}")
    n_total = per_emotion * len(EMOTIONS)
    n_matched = round(per_emotion * share)  # per emotion, the last ones
    children = np.random.SeedSequence(seed).spawn(n_total)
    gaits: list[Gait] = []
    params: dict[str, dict] = {}
    for i in tqdm(range(n_total), desc="gaits", unit="gait", disable=not progress):
        label = i % len(EMOTIONS)
        emotion = EMOTIONS[label]
        rng = np.random.default_rng(children[i])
        body = sample_body(rng)
        style = sample_style(rng, body)
        gait_params = apply_emotion(style, emotion, rng, tuple(neutral_cues))  # = sample_gait_params(...)
        matched = i // len(EMOTIONS) >= per_emotion - n_matched
        if matched:
            gait_params = match_speed(gait_params, style.speed, rng)
        heading = np.radians(rng.uniform(-max_heading_deg, max_heading_deg))
        turn_rate = np.radians(rng.uniform(-max_turn_rate_deg, max_turn_rate_deg))
        joints = walk(body, gait_params, int(n_frames), float(fps), rng, heading=heading, turn_rate=turn_rate)
        joints = joints - joints[0, JOINT_INDEX["root"]]
        key = f"{i:06d}_{emotion.capitalize()}"
        gaits.append(Gait(key=key, joints=zup_to_yup(joints).astype(np.float32), label=label))
        params[key] = {
            **gait_params.to_dict(),
            "heading_deg": float(np.degrees(heading)),
            "turn_rate_deg_s": float(np.degrees(turn_rate)),
            "fps": float(fps),
            "n_frames": int(n_frames),
            "speed_matched": bool(matched), "neutral_cues": list(neutral_cues),
            "body": body.to_dict(),
        }
    return gaits, params


def gaits_from_walk(joints_zup: np.ndarray, key: str, label: int, fps: float, window: int = 75,
                    stride: int | None = None) -> tuple[list[Gait], dict[str, dict]]:
    """Cut a long (T, 16, 3) z-up walk (e.g. from :func:`gait.bvh.load_bvh`) into gaits of ``window`` frames.

    Windows start every ``stride`` frames (default: ``window``, no overlap); a walk shorter than ``window``
    gives one gait. Each gait has its first root at the origin and is y up. The params of each key hold the
    emotion and the measured speed (root travel over the window, m/s).
    """
    joints = np.asarray(joints_zup, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3) or len(joints) < 2:
        raise ValueError(f"gaits_from_walk: joints must be (T >= 2, {N_JOINTS}, 3), got {joints.shape}")
    label = _check_label(label, key)
    stride = window if stride is None else stride
    if window < 2 or stride < 1:
        raise ValueError(f"gaits_from_walk: window must be >= 2 and stride >= 1, got {window}, {stride}")
    starts = range(0, max(len(joints) - window, 0) + 1, stride)
    gaits, params = [], {}
    for k, start in enumerate(starts):
        part = joints[start:start + window]
        part = part - part[0, JOINT_INDEX["root"]]
        travel = np.linalg.norm(part[-1, JOINT_INDEX["root"], :2])
        name = f"{key}_{k:03d}"
        gaits.append(Gait(key=name, joints=zup_to_yup(part).astype(np.float32), label=label))
        params[name] = {"emotion": EMOTIONS[label], "speed": float(travel * fps / (len(part) - 1)),
                        "fps": float(fps), "first_frame": int(start), "n_frames": len(part)}
    return gaits, params


def split_by_gait(
    n_gaits: int,
    fractions: Sequence[float] = (0.8, 0.1, 0.1),
    rng: np.random.Generator | None = None,
    groups: Sequence | None = None,
) -> tuple[np.ndarray, ...]:
    """Split gait indices 0..n_gaits-1 into len(fractions) disjoint sorted index arrays.

    The split is by gait identity: all augmented copies of one gait land in the same part (use the returned
    indices to pick the gaits given to :class:`AugmentedGaits`). With ``groups`` (one id per gait, e.g. the
    walker), all gaits of a group stay together too.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("split_by_gait: pass rng, a numpy.random.Generator (np.random.default_rng(seed))")
    if n_gaits < 1:
        raise ValueError(f"split_by_gait: n_gaits must be at least 1, got {n_gaits}")
    frac = np.asarray(fractions, dtype=float)
    if frac.ndim != 1 or len(frac) == 0 or np.any(frac < 0) or abs(frac.sum() - 1.0) > 1e-6:
        raise ValueError(f"split_by_gait: fractions must be >= 0 and sum to 1, got {tuple(fractions)}")
    if groups is None:
        group_ids = np.arange(n_gaits)
    else:
        group_ids = np.asarray(groups)
        if len(group_ids) != n_gaits:
            raise ValueError(f"split_by_gait: {len(group_ids)} group ids for {n_gaits} gaits")
    unique, inverse = np.unique(group_ids, return_inverse=True)
    order = rng.permutation(len(unique))
    sizes = np.bincount(inverse, minlength=len(unique))[order]
    # Cut the shuffled groups where the cumulative gait count crosses each fraction boundary.
    cum = np.cumsum(sizes)
    bounds = np.searchsorted(cum, np.round(np.cumsum(frac)[:-1] * n_gaits), side="right")
    parts = np.split(order, bounds)
    return tuple(np.flatnonzero(np.isin(inverse, part)) for part in parts)


class AugmentedGaits(Dataset):
    """The paper's view augmentation as a lazy dataset over gaits (rotations x distances per gait).

    Item i is (gait, angle, distance) = np.unravel_index(i, (n_gaits, n_angles, n_distances)). It is
    the gait's window of ``window`` frames seen by a level camera at that view angle (module ``views``)
    with the walker's mean root position at that distance along the optical axis, in the camera frame
    (x right, y up, z forward; no perspective; the camera is at the root height of the window's first
    frame). Items are dicts: ``joints`` (window, 16, 3) float32 tensor, ``emotion``, ``view_group``,
    ``target`` (= n_view_groups * emotion + view_group, the ProxEmo cell), ``angle`` (deg),
    ``distance`` (m), ``gait_index``. View groups are those of :func:`views.view_group` (4 by default).

    Gaits longer than ``window`` are cropped (``crop`` = "start" or "centre"; to use all of a long gait,
    cut it first with :func:`gaits_from_walk`); shorter ones are resampled in time to ``window`` frames.
    The walking direction of each gait is its root's horizontal displacement over the window, or the
    facing direction of its hips when it moves less than ``min_travel`` metres.

    Indexing with a list or array of indices returns :meth:`batch` (one vectorised transform), so
    ``DataLoader(ds, sampler=BatchSampler(RandomSampler(ds, generator=g), 256, False), batch_size=None)``
    yields ready batches, about 4x faster than per-item collation.
    """

    def __init__(
        self,
        gaits: Sequence[Gait],
        angles_deg: Sequence[float] = range(0, 360, 5),
        distances: Sequence[float] = (1.0, 2.0, 3.0, 4.0),
        window: int = 75,
        crop: str = "start",
        min_travel: float = 0.2,
        n_view_groups: int = 4,
    ) -> None:
        if len(gaits) == 0:
            raise ValueError("AugmentedGaits: no gaits")
        if window < 2:
            raise ValueError(f"AugmentedGaits: window must be at least 2 frames, got {window}")
        if crop not in ("start", "centre"):
            raise ValueError(f"AugmentedGaits: crop must be 'start' or 'centre', got {crop!r}")
        self.angles = np.asarray(list(angles_deg), dtype=float)
        self.distances = np.asarray(list(distances), dtype=float)
        if self.angles.ndim != 1 or len(self.angles) == 0 or not np.all(np.isfinite(self.angles)):
            raise ValueError(f"AugmentedGaits: angles_deg must be finite degrees, got {angles_deg!r}")
        if self.distances.ndim != 1 or len(self.distances) == 0 or not np.all(self.distances > 0):
            raise ValueError(f"AugmentedGaits: distances must be positive metres, got {distances!r}")
        self.window = int(window)
        for g in gaits:
            _check_gait(g)
        self.keys = [g.key for g in gaits]
        self.emotions = np.array([_check_label(g.label, g.key) for g in gaits], dtype=np.int64)
        self.n_view_groups = int(n_view_groups)
        self.view_groups = np.asarray(view_group(self.angles, self.n_view_groups), dtype=np.int64).reshape(-1)
        self.shape = (len(gaits), len(self.angles), len(self.distances))

        windows = np.stack([_window(np.asarray(g.joints, dtype=np.float64), self.window, crop)
                            for g in gaits])
        world = windows @ YUP_TO_WORLD.T  # (n, W, 16, 3) z up
        root = world[:, :, JOINT_INDEX["root"], :]
        centre = root.mean(axis=1)  # mean root position over the window
        headings = np.array([_heading(w, min_travel) for w in world])

        # Per (gait, angle): rotate the walker about the vertical so that, with the camera at the world
        # origin looking along +x and the walker on that axis, its walking direction makes the view angle.
        # To-camera direction is -x (angle pi), so the walking direction must have yaw pi + angle.
        yaw = np.pi + np.radians(self.angles)[None, :] - headings[:, None]  # (n, A)
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.zeros(yaw.shape + (3, 3))
        rot[..., 0, 0], rot[..., 0, 1], rot[..., 1, 0], rot[..., 1, 1], rot[..., 2, 2] = c, -s, s, c, 1.0
        cam = world_to_camera_matrix(0.0)
        # File (y-up) window, centred horizontally on the mean root and vertically on the first root.
        shift = np.concatenate([centre[:, :2], root[:, :1, 2]], axis=1) @ YUP_TO_WORLD  # world -> y-up
        # Stored as (n, window * 16, 3) so that a transform is one (window * 16, 3) x (3, 3) product.
        self._windows = (windows - shift[:, None, None, :]).astype(np.float32).reshape(len(gaits), -1, 3)
        self._matrices = np.einsum("ij,najk,kl->nail", cam, rot, YUP_TO_WORLD).astype(np.float32)
        self._len = int(np.prod(self.shape))
        # Python copies of the per-item labels for the single-item path (numpy scalar access is slow).
        self._item_labels = (self.emotions.tolist(), self.view_groups.tolist(), self.angles.tolist(),
                             self.distances.tolist())

    def __len__(self) -> int:
        return self._len

    def _indices(self, index) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = np.asarray(index, dtype=np.int64)
        n = len(self)
        if np.any(idx < -n) or np.any(idx >= n):
            raise IndexError(f"AugmentedGaits index {index} out of range for {n} items")
        return np.unravel_index(np.mod(idx, n), self.shape)

    def batch(self, indices) -> dict[str, torch.Tensor]:
        """Items for an index array as a dict of stacked tensors (one vectorised transform)."""
        g, a, d = self._indices(np.atleast_1d(indices))
        joints = self._windows[g] @ self._matrices[g, a].transpose(0, 2, 1)
        joints[..., 2] += self.distances[d].astype(np.float32)[:, None]
        joints = joints.reshape(len(g), self.window, N_JOINTS, 3)
        vg = self.view_groups[a]
        return {
            "joints": torch.from_numpy(joints),
            "emotion": torch.from_numpy(self.emotions[g]),
            "view_group": torch.from_numpy(vg),
            "target": torch.from_numpy(self.n_view_groups * self.emotions[g] + vg),
            "angle": torch.from_numpy(self.angles[a]),
            "distance": torch.from_numpy(self.distances[d]),
            "gait_index": torch.from_numpy(np.asarray(g, dtype=np.int64)),
        }

    def __getitem__(self, index) -> dict:
        if isinstance(index, (list, tuple, np.ndarray, torch.Tensor)):
            return self.batch(np.asarray(index, dtype=np.int64))
        n = self._len
        if not isinstance(index, (int, np.integer)) or not -n <= index < n:
            raise IndexError(f"AugmentedGaits index {index!r} out of range for {n} items")
        # Plain integer arithmetic: this is the per-sample hot path of a DataLoader.
        g, rest = divmod(int(index) % n, self.shape[1] * self.shape[2])
        a, d = divmod(rest, self.shape[2])
        joints = self._windows[g] @ self._matrices[g, a].T
        joints[:, 2] += self._item_labels[3][d]  # along the optical axis
        emotions, groups, angles, distances = self._item_labels
        emotion, vg = emotions[g], groups[a]
        return {
            "joints": torch.from_numpy(joints.reshape(self.window, N_JOINTS, 3)),
            "emotion": emotion,
            "view_group": vg,
            "target": self.n_view_groups * emotion + vg,
            "angle": angles[a],
            "distance": distances[d],
            "gait_index": g,
        }

    def __getitems__(self, indices: list[int]) -> list[dict]:
        # DataLoader's batched fetch: one vectorised transform, then split into items for collate.
        b = self.batch(indices)
        return [
            {
                "joints": b["joints"][i],
                "emotion": int(b["emotion"][i]),
                "view_group": int(b["view_group"][i]),
                "target": int(b["target"][i]),
                "angle": float(b["angle"][i]),
                "distance": float(b["distance"][i]),
                "gait_index": int(b["gait_index"][i]),
            }
            for i in range(len(indices))
        ]


def _label_map(label_order: Sequence[str]) -> list[int]:
    names = [str(n).lower() for n in label_order]
    unknown = [n for n in names if n not in EMOTIONS]
    if unknown or len(set(names)) != len(names) or not names:
        raise ValueError(
            f"label_order must list distinct emotions from {EMOTIONS}, got {tuple(label_order)}"
        )
    return [EMOTIONS.index(n) for n in names]


def _check_label(label, key: str) -> int:
    if isinstance(label, bool) or not isinstance(label, (int, np.integer)) or not 0 <= label < len(EMOTIONS):
        raise ValueError(f"gait {key!r}: label must be an int in 0..{len(EMOTIONS) - 1}, got {label!r}")
    return int(label)


def _check_gait(g: Gait) -> None:
    if not isinstance(g.key, str) or not g.key or "/" in g.key:
        raise ValueError(f"gait key must be a non-empty string without '/', got {g.key!r}")
    _check_label(g.label, g.key)
    j = np.asarray(g.joints)
    if j.ndim != 3 or j.shape[1:] != (N_JOINTS, 3) or len(j) == 0:
        raise ValueError(f"gait {g.key!r}: joints must have shape (T, {N_JOINTS}, 3), got {j.shape}")
    if not np.all(np.isfinite(j)):
        raise ValueError(f"gait {g.key!r}: joints contain NaN or infinite values")


def _window(joints: np.ndarray, window: int, crop: str) -> np.ndarray:
    """A (window, 16, 3) slice of a gait: cropped when longer, linearly resampled in time when shorter."""
    t = len(joints)
    if t >= window:
        start = 0 if crop == "start" else (t - window) // 2
        return joints[start:start + window]
    if t == 1:
        return np.repeat(joints, window, axis=0)
    pos = np.linspace(0.0, t - 1, window)
    lo = np.minimum(np.floor(pos).astype(int), t - 2)
    w = (pos - lo)[:, None, None]
    return joints[lo] * (1.0 - w) + joints[lo + 1] * w


def _heading(world: np.ndarray, min_travel: float) -> float:
    """Walking direction (yaw, rad) of a (T, 16, 3) z-up window."""
    travel = world[-1, JOINT_INDEX["root"], :2] - world[0, JOINT_INDEX["root"], :2]
    if np.linalg.norm(travel) >= min_travel:
        return float(np.arctan2(travel[1], travel[0]))
    # Walking in place: face forward, i.e. the hip line (right to left) turned by -90 deg.
    left = (world[:, JOINT_INDEX["l_hip"], :2] - world[:, JOINT_INDEX["r_hip"], :2]).mean(axis=0)
    return float(np.arctan2(-left[0], left[1]))
