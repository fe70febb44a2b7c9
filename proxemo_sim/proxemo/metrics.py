"""Classification metrics of the paper (REFERENCE section 1) and the ones we add.

Predictions are (N, 4, G) softmax tables over (emotion, view group) cells. The paper's mean
accuracy is the mean over cells of TP / N (per-cell recall); its mean F1 is the mean of per-cell
F1. The emotion is read from the table's row sums, the view group from its column sums.
"""

from __future__ import annotations

import numpy as np

from proxemo_sim.gait.skeleton import EMOTIONS


def _check(probs: np.ndarray, emotion: np.ndarray, view_group: np.ndarray) -> tuple[np.ndarray, ...]:
    probs = np.asarray(probs, dtype=np.float64)
    emotion = np.asarray(emotion, dtype=np.int64)
    view_group = np.asarray(view_group, dtype=np.int64)
    if probs.ndim != 3 or probs.shape[1] != len(EMOTIONS):
        raise ValueError(f"probs must have shape (N, {len(EMOTIONS)}, G), got {probs.shape}")
    n, _, g = probs.shape
    if emotion.shape != (n,) or view_group.shape != (n,):
        raise ValueError(f"emotion and view_group must have shape ({n},), got {emotion.shape} and "
                         f"{view_group.shape}")
    if n == 0:
        raise ValueError("no samples to score")
    if emotion.min() < 0 or emotion.max() >= len(EMOTIONS) or view_group.min() < 0 or view_group.max() >= g:
        raise ValueError(f"labels out of range: emotions must be in 0..{len(EMOTIONS) - 1}, "
                         f"view groups in 0..{g - 1}")
    return probs, emotion, view_group


def confusion(true: np.ndarray, pred: np.ndarray, n_classes: int) -> np.ndarray:
    """Counts, rows = true class, columns = predicted class."""
    out = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(out, (true, pred), 1)
    return out


def per_class_f1(conf: np.ndarray) -> np.ndarray:
    tp = np.diag(conf).astype(np.float64)
    support = conf.sum(axis=1)
    predicted = conf.sum(axis=0)
    denom = support + predicted
    return np.divide(2 * tp, denom, out=np.zeros_like(tp), where=denom > 0)


def score(probs: np.ndarray, emotion: np.ndarray, view_group: np.ndarray) -> dict:
    """All figures for one prediction set; cells and classes without test samples are left out of means."""
    probs, emotion, view_group = _check(probs, emotion, view_group)
    g = probs.shape[2]
    n_cells = len(EMOTIONS) * g
    true_cell = emotion * g + view_group
    pred_cell = probs.reshape(len(probs), -1).argmax(axis=1)
    pred_emotion = probs.sum(axis=2).argmax(axis=1)
    pred_view = probs.sum(axis=1).argmax(axis=1)

    cell_conf = confusion(true_cell, pred_cell, n_cells)
    support = cell_conf.sum(axis=1)
    present = support > 0
    recall = np.diag(cell_conf)[present] / support[present]
    f1 = per_class_f1(cell_conf)[present]
    emotion_conf = confusion(emotion, pred_emotion, len(EMOTIONS))
    front = view_group == 0
    out = {
        "n_samples": int(len(probs)),
        "mean_accuracy": float(recall.mean()),
        "mean_f1": float(f1.mean()),
        "cell_accuracy": float((pred_cell == true_cell).mean()),
        "emotion_accuracy": float((pred_emotion == emotion).mean()),
        "emotion_mean_f1": float(per_class_f1(emotion_conf)[emotion_conf.sum(axis=1) > 0].mean()),
        "view_group_accuracy": float((pred_view == view_group).mean()),
        "single_view_accuracy": (float((pred_emotion[front] == emotion[front]).mean()) if front.any()
                                 else None),
        "single_view_samples": int(front.sum()),
        "cell_confusion": cell_conf.tolist(),
        "emotion_confusion": emotion_conf.tolist(),
    }
    return out


def score_by(probs: np.ndarray, emotion: np.ndarray, view_group: np.ndarray, key: np.ndarray) -> dict:
    """``score`` split by the values of ``key`` (e.g. camera distance), without the confusion tables."""
    key = np.asarray(key)
    out = {}
    for value in np.unique(key):
        mask = key == value
        figures = score(np.asarray(probs)[mask], np.asarray(emotion)[mask], np.asarray(view_group)[mask])
        out[f"{float(value):g}"] = {k: v for k, v in figures.items() if not k.endswith("confusion")}
    return out
