"""The classifier the simulator calls: a trained model plus its config behind ``predict_proba``.

``load_classifier("fast")`` loads the shipped weights from ``policies/proxemo/fast``; any other
argument is a model folder written by ``proxemo-sim train-proxemo``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np
import torch

from proxemo_sim.gait.skeleton import EMOTIONS, N_JOINTS
from proxemo_sim.paths import policy_dir

from .checkpoint import load_model
from .config import DEFAULT_INPUT
from .embedding import embed_for
from .network import MODEL_KINDS

# Shipped model folders under policies/proxemo/: one per kind (the newest weights), and the weights
# that older environment versions load (envs.config.CLASSIFIER_WEIGHTS): fast_v0 (min-max input,
# v0), fast_v1 and lstm_v1 (trained on an earlier generator's gaits, v0 and v1), lstm_v2 (every frame,
# v2-v4); full_relative is the full network reading root-relative joints (session 7), beside ``full``,
# the released embedding.
SHIPPED = (*MODEL_KINDS, "fast_v0", "fast_v1", "lstm_v1", "lstm_v2", "full_relative")


def fill_missing(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fill NaN / infinite joints of a (B, T, 16, 3) batch from neighbouring frames.

    Each joint coordinate is linearly interpolated in time between its valid frames (held constant
    beyond the first / last one). A joint never seen in a window takes the mean position of the
    other joints in each frame. Returns the filled copy
    and a (B,) mask of the windows that had no valid joint at all (those cannot be classified).
    """
    x = np.asarray(joints)
    if x.ndim != 4 or x.shape[2:] != (N_JOINTS, 3):
        raise ValueError(f"expected joints of shape (B, T, {N_JOINTS}, 3), got {x.shape}")
    if np.isfinite(x).all():  # the common case: no copy
        return x, np.zeros(len(x), dtype=bool)
    x = x.astype(np.float64)
    bad = ~np.isfinite(x).all(axis=3)  # (B, T, 16): a joint is missing if any coordinate is
    empty = bad.all(axis=(1, 2))
    _interpolate_gaps(x, bad)
    # Joints missing in every frame: the mean of the joints present in that frame.
    _fill_unseen_joints(x, empty)
    x[empty] = 0.0
    return x, empty


@numba.njit(cache=True)
def _interpolate_gaps(x, bad):
    """In place: each missing joint (``bad``, (B, T, 16)) of a (B, T, 16, 3) batch from its valid frames, as
    ``np.interp(t, t[ok], x[b, ok, j, c])`` gives it (the same formula, so the same bits): linear between the
    valid frames around it, the nearest valid frame's value before the first and after the last. A joint
    with no valid frame is left as it is."""
    n_b, n_t, n_j = bad.shape
    valid = np.empty(n_t, dtype=np.int64)
    for b in range(n_b):
        for j in range(n_j):
            n = 0
            for t in range(n_t):
                if not bad[b, t, j]:
                    valid[n] = t
                    n += 1
            if n == 0 or n == n_t:
                continue
            k = 0  # valid[k] is the first valid frame after t
            for t in range(n_t):
                while k < n and valid[k] < t:
                    k += 1
                if not bad[b, t, j]:
                    continue
                for c in range(3):
                    if k == 0:
                        x[b, t, j, c] = x[b, valid[0], j, c]
                    elif k == n:
                        x[b, t, j, c] = x[b, valid[n - 1], j, c]
                    else:
                        t0, t1 = valid[k - 1], valid[k]
                        y0, y1 = x[b, t0, j, c], x[b, t1, j, c]
                        slope = (y1 - y0) / (float(t1) - float(t0))
                        x[b, t, j, c] = slope * (float(t) - float(t0)) + y0


@numba.njit(cache=True)
def _fill_unseen_joints(x, empty):
    """In place: in each frame of a window that is not ``empty``, the joints still missing (any coordinate not
    finite) take the mean of the frame's complete joints, summed in order as numpy's ``mean(axis=0)`` does."""
    n_b, n_t, n_j, _ = x.shape
    ok = np.empty(n_j, dtype=np.bool_)
    for b in range(n_b):
        if empty[b]:
            continue
        for t in range(n_t):
            n_ok = 0
            for j in range(n_j):
                ok[j] = math.isfinite(x[b, t, j, 0]) and math.isfinite(x[b, t, j, 1]) and math.isfinite(x[b, t, j, 2])
                n_ok += ok[j]
            if n_ok == 0 or n_ok == n_j:
                continue
            for c in range(3):
                total = 0.0  # from +0.0, as numpy's sum
                for j in range(n_j):
                    if ok[j]:
                        total = total + x[b, t, j, c]
                mean = total / n_ok
                for j in range(n_j):
                    if not ok[j]:
                        x[b, t, j, c] = mean


class EmotionClassifier:
    """A trained gait classifier: camera-frame windows in, (B, 4, G) cell probabilities out."""

    def __init__(self, model: torch.nn.Module, config: dict, name: str) -> None:
        self.model = model.eval()
        self.config = config
        self.name = name
        self.kind: str = config["model"]
        self.input: str = config.get("input") or DEFAULT_INPUT[self.kind]  # what the model reads
        self.n_groups = int(config["n_groups"])
        self.window = int(config["window"])
        self.emotions = EMOTIONS

    def predict_proba(self, joints_cam: np.ndarray) -> np.ndarray:
        """(B, T, 16, 3) camera-frame joints (x right, y up, z forward; T = the model's window, 75)
        -> (B, 4, G) softmax over all cells; rows = emotions in EMOTIONS order, columns = view groups.

        Missing joints (NaN) are filled from neighbouring frames; a window with no joint at all gets
        uniform probabilities.
        """
        x = np.asarray(joints_cam, dtype=np.float32)
        if x.ndim == 3:
            raise ValueError(f"predict_proba expects a batch (B, {self.window}, {N_JOINTS}, 3); got one "
                             f"window {x.shape}: add a leading batch axis")
        if x.ndim != 4 or x.shape[1:] != (self.window, N_JOINTS, 3):
            raise ValueError(f"predict_proba expects (B, {self.window}, {N_JOINTS}, 3) joints, got {x.shape}")
        cells = len(EMOTIONS) * self.n_groups
        if len(x) == 0:
            return np.zeros((0, len(EMOTIONS), self.n_groups))
        x, empty = fill_missing(x)
        with torch.inference_mode():
            logits = self.model(embed_for(self.kind, x.astype(np.float32, copy=False), self.input))
            probs = torch.softmax(logits.reshape(len(x), cells).double(), dim=1)
        out = probs.numpy().reshape(len(x), len(EMOTIONS), self.n_groups).copy()
        out[empty] = 1.0 / cells
        return out

    def predict(self, joints_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Emotion index (row sums) and view-group index (column sums) per window."""
        probs = self.predict_proba(joints_cam)
        return probs.sum(axis=2).argmax(axis=1), probs.sum(axis=1).argmax(axis=1)


def resolve_model_dir(name_or_dir: str | Path) -> Path:
    """A shipped model name ("fast", "full", "lstm") or a folder path -> the model folder."""
    if str(name_or_dir) in SHIPPED:
        return policy_dir() / "proxemo" / str(name_or_dir)
    path = Path(name_or_dir)
    if not path.is_dir():
        raise FileNotFoundError(f"model {str(name_or_dir)!r} is neither a shipped model {SHIPPED} "
                                f"nor a folder")
    return path


def load_classifier(name_or_dir: str | Path = "fast") -> EmotionClassifier:
    """Load a shipped model by name, or a model folder written by ``train-proxemo``."""
    model_dir = resolve_model_dir(name_or_dir)
    model, config = load_model(model_dir)
    name = str(name_or_dir) if str(name_or_dir) in SHIPPED else config["model"]
    return EmotionClassifier(model, config, name)
