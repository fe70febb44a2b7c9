"""Evaluation of a trained model folder (``proxemo-sim eval-proxemo``).

The test part of the training split (``split.json`` in the model folder) is seen at the test
angles and distances of the training config, i.e. gaits and views that training never saw. The
figures are those of ``metrics.score``, overall and per distance, plus a confusion-matrix PNG.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from proxemo_sim.files import atomic_write_text, read_json
from proxemo_sim.gait.skeleton import EMOTIONS
from proxemo_sim.gait.views import view_group

from .checkpoint import load_model
from .embedding import embed_for
from .metrics import score, score_by


def view_groups_of(angles_deg: np.ndarray, n_groups: int) -> np.ndarray:
    """View group of each view angle for ``n_groups`` centred bins (``gait.views.view_group``)."""
    return np.asarray(view_group(np.asarray(angles_deg, dtype=float), n_groups), dtype=np.int64)


def predict_dataset(model: torch.nn.Module, kind: str, n_groups: int, dataset, indices: np.ndarray,
                    batch_size: int = 64, progress: bool = False,
                    model_input: str | None = None) -> dict[str, np.ndarray]:
    """Cell probabilities and labels for ``dataset`` (an AugmentedGaits) items ``indices``."""
    from tqdm import tqdm

    model.eval()
    keys = ("probs", "emotion", "view_group", "angle", "distance", "gait_index")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    starts = range(0, len(indices), batch_size)
    device = next(model.parameters()).device
    with torch.inference_mode():
        for s in tqdm(starts, desc=f"eval {kind}", unit="batch", disable=not progress):
            batch = dataset.batch(indices[s:s + batch_size])
            logits = model(embed_for(kind, batch["joints"], model_input).to(device)).float().cpu()
            probs = torch.softmax(logits.reshape(len(logits), -1).double(), dim=1)
            parts["probs"].append(probs.numpy().reshape(len(logits), len(EMOTIONS), n_groups))
            parts["emotion"].append(batch["emotion"].numpy())
            parts["view_group"].append(view_groups_of(batch["angle"].numpy(), n_groups))
            for key in ("angle", "distance", "gait_index"):
                parts[key].append(batch[key].numpy())
    return {k: np.concatenate(v) for k, v in parts.items()}


def plot_confusion(figures: dict, n_groups: int, path: Path, title: str) -> None:
    """Cell (emotion x view group) and emotion confusion matrices, row-normalised, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = np.asarray(figures["cell_confusion"], dtype=float)
    emo = np.asarray(figures["emotion_confusion"], dtype=float)
    labels = [f"{e[:3]}-{g + 1}" for e in EMOTIONS for g in range(n_groups)]
    fig, axes = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1.6, 1]})
    for ax, mat, names, what in ((axes[0], cells, labels, "emotion-view group cell"),
                                 (axes[1], emo, list(EMOTIONS), "emotion")):
        rows = mat.sum(axis=1, keepdims=True)
        norm = np.divide(mat, rows, out=np.zeros_like(mat), where=rows > 0)
        ax.imshow(norm, vmin=0, vmax=1, cmap="Blues")
        ax.set_xticks(range(len(names)), names, rotation=90 if len(names) > 4 else 0, fontsize=8)
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(f"{what} (row-normalised)")
        if len(names) <= 8:
            for i in range(len(names)):
                for j in range(len(names)):
                    ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center",
                            color="white" if norm[i, j] > 0.5 else "black", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)


def evaluate(model_dir: Path, data: Path, split: str = "test", max_samples: int = 0, seed: int = 0,
             angles: list[float] | None = None, distances: list[float] | None = None,
             progress: bool = True) -> tuple[dict, dict]:
    """Evaluate a model folder on a data folder; returns (figures, predictions)."""
    from proxemo_sim.gait.dataset import AugmentedGaits, data_fingerprint, load_emotion_gait

    model_dir, data = Path(model_dir), Path(data)
    model, config = load_model(model_dir)
    train_cfg = config.get("train", {})
    features = data / "features.h5" if data.is_dir() else data
    gaits = load_emotion_gait(features, label_order=train_cfg.get("label_order", EMOTIONS))
    if split == "all":
        chosen = gaits
    elif split in ("train", "val", "test"):
        split_path = model_dir / "split.json"
        if not split_path.is_file():
            raise FileNotFoundError(f"{split_path} not found; use --split all for a model without a split")
        parts = read_json(split_path)
        keys = parts.get(split) if isinstance(parts, dict) else None
        if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
            raise ValueError(f"{split_path}: expected a list of gait keys under {split!r}")
        by_key = {g.key: g for g in gaits}
        missing = [k for k in keys if k not in by_key]
        if missing:
            raise ValueError(f"{features} lacks {len(missing)} gaits of the model's {split} split (e.g. "
                             f"{missing[:3]}); is it the data the model was trained on? Use --split all "
                             f"otherwise")
        chosen = [by_key[k] for k in keys]
    else:
        raise ValueError(f"--split must be train, val, test or all, got {split!r}")
    if not chosen:
        raise ValueError(f"the {split} split of {model_dir} is empty")
    angles = angles if angles is not None else train_cfg.get("test_angles", list(range(5, 360, 10)))
    distances = distances if distances is not None else train_cfg.get("test_distances", [1.5, 2.5, 3.5])
    dataset = AugmentedGaits(chosen, angles, distances, window=int(config["window"]))
    n = len(dataset)
    if max_samples and max_samples < n:
        idx = np.sort(np.random.default_rng(seed).choice(n, size=max_samples, replace=False))
    else:
        idx = np.arange(n)
    n_groups = int(config["n_groups"])
    pred = predict_dataset(model, config["model"], n_groups, dataset, idx, progress=progress,
                           model_input=config["input"])
    figures = score(pred["probs"], pred["emotion"], pred["view_group"])
    figures["per_distance"] = score_by(pred["probs"], pred["emotion"], pred["view_group"], pred["distance"])
    figures.update({"model": config["model"], "model_dir": str(model_dir), "data": str(features),
                    "data_sha256": data_fingerprint(features), "trained_on_sha256": config.get("data_sha256"),
                    "split": split, "n_gaits": len(chosen), "angles": [float(a) for a in angles],
                    "distances": [float(d) for d in distances], "max_samples": int(max_samples),
                    "sample_seed": int(seed), "n_groups": n_groups})
    return figures, pred


def write_report(figures: dict, json_path: Path, png_path: Path | None = None) -> None:
    json_path = Path(json_path)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    png_path = Path(png_path) if png_path is not None else json_path.with_suffix(".png")
    title = (f"{figures['model']} on {figures['split']} ({figures['n_samples']} views): "
             f"mean acc {figures['mean_accuracy']:.3f}, emotion acc {figures['emotion_accuracy']:.3f}")
    plot_confusion(figures, figures["n_groups"], png_path, title)
    figures = {**figures, "confusion_png": str(png_path)}
    atomic_write_text(json_path, json.dumps(figures, indent=2, allow_nan=False) + "\n")
