"""Training of the gait classifiers (``proxemo-sim train-proxemo``).

Defaults follow the paper (REFERENCE sections 1-2): Adam (0.9, 0.999), lr 0.009, weight decay 1e-5,
batch 16, 10% learning-rate decay every 250 epochs, softmax cross-entropy over the 16 cells.

The split is by gait identity (``gait.dataset.split_by_gait``): every view of a gait lies in one
part only. Training uses the training gaits at the training angles and distances; validation and
test use their own gaits at angles and distances that training never sees.

An epoch is one pass over ``samples_per_epoch`` views drawn without replacement from the training
set (all of it by default). Every random draw is seeded from (seed, epoch, step), so training
resumed from a checkpoint continues exactly as it would have run without the interruption.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from proxemo_sim.files import read_json, read_safetensors, write_safetensors
from proxemo_sim.gait.dataset import generator_fingerprint
from proxemo_sim.provenance import git_revision

from .augment import augment, camera_imperfections, shift_conventions
from .checkpoint import (
    CONFIG_FILE,
    WEIGHTS_FILE,
    check_tensors,
    load_model,
    load_optimizer,
    optimizer_tensors,
    save_model,
    write_json,
)
from .classifier import fill_missing
from .config import AugmentConfig, TrainConfig
from .embedding import embed_for
from .evaluate import predict_dataset, view_groups_of
from .metrics import score
from .network import build_model, cell_logits, count_parameters

CHECKPOINT_FILE = "checkpoint.safetensors"
STATE_FILE = "checkpoint.json"
SPLIT_FILE = "split.json"
LOG_FILE = "train_log.jsonl"


def package_versions() -> dict[str, str]:
    import h5py
    import safetensors

    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__,
            "h5py": h5py.__version__, "safetensors": safetensors.__version__}


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {platform.system()}, {torch.get_num_threads()} torch thread(s)"


def bf16_native() -> bool:
    """Whether oneDNN runs bf16 on this processor's own instructions (AVX-512 BF16 or AMX)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def uses_bf16(precision: str, device: torch.device | None = None) -> bool:
    if device is not None and device.type == "cuda":
        return precision == "bf16" or (precision == "auto" and torch.cuda.is_bf16_supported(including_emulation=False))
    return precision == "bf16" or (precision == "auto" and bf16_native())


def training_device(name: str) -> torch.device:
    """The device a run trains on: ``name`` is "cpu", "cuda" or "auto" (cuda where torch sees a GPU)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: torch sees no CUDA GPU here (use --device auto or cpu)")
    return torch.device(name)


def _init_weights(model: torch.nn.Module, cfg: TrainConfig) -> None:
    """Start from the weights of the model folder ``cfg.init_from`` (same kind, groups and input)."""
    folder = Path(cfg.init_from)
    start, config = load_model(folder)
    mismatch = [key for key, want in (("model", cfg.model), ("n_groups", cfg.n_groups),
                                      ("input", cfg.model_input())) if config.get(key) != want]
    if mismatch:
        raise ValueError(f"--init-from {folder}: its {', '.join(mismatch)} differ from this run's "
                         f"({cfg.model}, {cfg.n_groups} groups, input {cfg.model_input()})")
    weights = start.state_dict()
    check_tensors(folder / WEIGHTS_FILE, weights, model.state_dict(), f"the {cfg.model} model of --init-from")
    model.load_state_dict(weights)


def _seed(*parts: int) -> int:
    return int(np.random.SeedSequence(list(parts)).generate_state(1, dtype=np.uint64)[0] % (2**63))


class _Data:
    """Gaits of a data folder, split by identity, as the three augmented datasets."""

    def __init__(self, cfg: TrainConfig) -> None:
        from proxemo_sim.gait.dataset import AugmentedGaits, data_fingerprint, load_emotion_gait, split_by_gait

        data = Path(cfg.data)
        features = data / "features.h5" if data.is_dir() else data
        gaits = load_emotion_gait(features, label_order=cfg.label_order)
        if len(gaits) < 3:
            raise ValueError(f"{features}: {len(gaits)} gaits; need at least 3 for a train/val/test split")
        parts = split_by_gait(len(gaits), cfg.split, np.random.default_rng(cfg.seed))
        names = ("train", "val", "test")
        self.keys = {name: [gaits[i].key for i in idx] for name, idx in zip(names, parts, strict=True)}
        pick = {name: [gaits[i] for i in idx] for name, idx in zip(names, parts, strict=True)}
        if not pick["train"] or not pick["test"]:
            raise ValueError(f"{features}: too few gaits ({len(gaits)}) for split {cfg.split}")
        shortest = min(len(g.joints) for g in pick["train"])
        self.source_window = int(np.clip(shortest, cfg.window, max(cfg.window, cfg.max_source_window)))
        self.train = AugmentedGaits(pick["train"], cfg.train_angles, cfg.train_distances,
                                    window=self.source_window if cfg.augment else cfg.window)
        self.val = (AugmentedGaits(pick["val"], cfg.test_angles, cfg.test_distances, window=cfg.window)
                    if pick["val"] else None)
        self.n_gaits = len(gaits)
        self.fingerprint = data_fingerprint(features)
        self.loop = read_loop_windows(cfg.loop_data) if cfg.loop_data else None
        self.loop_val = read_loop_windows(cfg.loop_val_data) if cfg.loop_val_data else None


LOOP_KEYS = ("windows", "emotion", "view_group")


def read_loop_windows(path: str | Path) -> dict[str, np.ndarray]:
    """Windows the robot's camera delivered, with their truth (``proxemo-sim eval-perception --harvest``):
    an ``.npz`` read without pickle."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in LOOP_KEYS}
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a loop-window file with arrays {LOOP_KEYS} ({exc})") from exc
    w, e, v = data["windows"], data["emotion"], data["view_group"]
    if w.ndim != 4 or w.shape[2:] != (16, 3) or len(e) != len(w) or len(v) != len(w) or len(w) == 0:
        raise ValueError(f"{path}: expected windows (K, T, 16, 3) and K emotions and view groups, got "
                         f"{w.shape}, {e.shape}, {v.shape}")
    if e.min() < 0 or e.max() > 3 or v.min() < 0 or v.max() > 3:
        raise ValueError(f"{path}: emotions and view groups must be integers 0..3")
    return {"windows": w, "emotion": e.astype(np.int64), "view_group": v.astype(np.int64)}


def _loop_order(labels: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` loop-window indices drawn with each emotion equally likely (the loop's crowds are not balanced)."""
    counts = np.bincount(labels, minlength=4).astype(float)
    weight = np.where(counts[labels] > 0, 1.0 / np.maximum(counts[labels], 1), 0.0)
    return rng.choice(len(labels), size=n, p=weight / weight.sum())


def _loop_batch(loop: dict, idx: np.ndarray, window: int, n_groups: int) -> tuple[np.ndarray, torch.Tensor]:
    joints = loop["windows"][idx, -window:].astype(np.float32)
    joints, _ = fill_missing(joints)
    target = torch.as_tensor(loop["emotion"][idx] * n_groups + loop["view_group"][idx])
    return joints.astype(np.float32), target


def _read_state(path: Path, steps_per_epoch: int) -> dict:
    """checkpoint.json of an interrupted run, checked field by field (``train`` then continues from it)."""
    state = read_json(path)
    if not isinstance(state, dict) or not isinstance(state.get("config"), dict):
        raise ValueError(f"{path}: expected an object with the run's config")
    for key in ("epoch", "step_in_epoch", "global_step", "samples_seen"):
        value = state.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{path}: {key} must be an integer >= 0, got {value!r:.80}")
    if state["step_in_epoch"] > steps_per_epoch:
        raise ValueError(f"{path}: step_in_epoch {state['step_in_epoch']} is beyond the {steps_per_epoch} "
                         f"steps of an epoch")
    seconds = state.get("train_seconds")
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 <= seconds < 1e12:
        raise ValueError(f"{path}: train_seconds must be a number >= 0, got {seconds!r:.80}")
    history = state.get("history")
    if not isinstance(history, list) or not all(
            isinstance(h, dict) and all(v is None or isinstance(v, (int, float, str)) for v in h.values())
            for h in history):
        raise ValueError(f"{path}: history must be a list of flat objects (one per epoch)")
    return state


def _resolved(cfg: TrainConfig) -> dict:
    d = dataclasses.asdict(cfg)
    d["split"] = list(d["split"])
    d["label_order"] = list(d["label_order"])
    return d


# Settings that may change between a run and its resumption (they do not change what is computed
# up to the point where the run stopped).
_RESUMABLE_CHANGES = ("epochs", "time_limit_min", "checkpoint_every", "out", "data", "threads", "device",
                      "precision", "init_from")


def train(cfg: TrainConfig, resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) a model into ``cfg.out``; returns the final config.json contents. A run folder this
    call created goes again if the run fails before its first checkpoint."""
    from proxemo_sim.files import removed_on_failure

    with removed_on_failure(cfg.out, keep=(STATE_FILE,)):
        return _train(cfg, resume, progress)


def _train(cfg: TrainConfig, resume: bool, progress: bool) -> dict:
    from tqdm import tqdm

    cfg.validate()
    out = Path(cfg.out)
    state_path = out / STATE_FILE
    if state_path.exists() and not resume:
        raise ValueError(f"{out} already holds a training run ({STATE_FILE}); pass --resume to continue it "
                         f"or choose another --out folder")
    if resume and not state_path.exists():
        raise FileNotFoundError(f"--resume: no {STATE_FILE} in {out}")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    device = training_device(cfg.device)
    bf16 = uses_bf16(cfg.precision, device)
    resolved = _resolved(cfg)

    data = _Data(cfg)
    torch.manual_seed(_seed(cfg.seed, 1))
    model = build_model(cfg.model, cfg.n_groups, **cfg.model_kwargs)
    if cfg.init_from and not resume:
        _init_weights(model, cfg)
    model.to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2),
                           weight_decay=cfg.weight_decay)
    n_train = len(data.train)
    per_epoch = n_train if cfg.samples_per_epoch <= 0 else min(cfg.samples_per_epoch, n_train)
    steps_per_epoch = -(-per_epoch // cfg.batch_size)

    state = {"epoch": 0, "step_in_epoch": 0, "global_step": 0, "samples_seen": 0, "train_seconds": 0.0,
             "history": []}
    if resume:
        state = _read_state(state_path, steps_per_epoch)
        old = dict(state["config"])
        # A setting added after the run started counts as its default there (an augmentation setting too, on
        # both sides: a partial augment_config means the defaults for the rest).
        defaults = _resolved(TrainConfig())
        augment_defaults = dataclasses.asdict(AugmentConfig())
        if isinstance(old.get("augment_config"), dict):
            old["augment_config"] = {**augment_defaults, **old["augment_config"]}
        now = {**resolved, "augment_config": {**augment_defaults, **resolved["augment_config"]}} \
            if isinstance(resolved.get("augment_config"), dict) else resolved
        changed = [k for k in now if k not in _RESUMABLE_CHANGES and old.get(k, defaults[k]) != now[k]]
        if changed:
            raise ValueError(f"--resume: settings {changed} differ from the run in {out}; only "
                             f"{_RESUMABLE_CHANGES} may change")
        checkpoint = out / CHECKPOINT_FILE
        tensors = read_safetensors(checkpoint)
        weights = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
        check_tensors(checkpoint, weights, model.state_dict(), f"the {cfg.model} model of {state_path}")
        model.load_state_dict(weights)
        load_optimizer(opt, tensors, checkpoint)
    split_text = {"seed": cfg.seed, "fractions": list(cfg.split), **data.keys}
    write_json(out / SPLIT_FILE, split_text)

    run_info = {"seeds": {"split": cfg.seed, "model_init": _seed(cfg.seed, 1)},
                "versions": package_versions(),
                "git_revision": git_revision(), "machine": machine_description(),
                "n_parameters": count_parameters(model), "n_gaits": data.n_gaits,
                "data_sha256": data.fingerprint, "generator": generator_fingerprint(),
                "precision": "bf16" if bf16 else "fp32", "device": str(device),
                "n_train_views": n_train, "steps_per_epoch": steps_per_epoch,
                "source_window": data.source_window}

    def model_config(stopped: str) -> dict:
        return {"model": cfg.model, "input": cfg.model_input(), "n_groups": cfg.n_groups, "window": cfg.window,
                "model_kwargs": cfg.model_kwargs, "train": resolved, **run_info,
                "epochs_done": state["epoch"] + state["step_in_epoch"] / steps_per_epoch,
                "global_step": state["global_step"], "samples_seen": state["samples_seen"],
                "train_seconds": round(state["train_seconds"], 1), "stopped": stopped,
                "history": state["history"]}

    def save_checkpoint(stopped: str) -> None:
        tensors = {f"model.{k}": v for k, v in model.state_dict().items()} | optimizer_tensors(opt)
        write_safetensors(out / CHECKPOINT_FILE, tensors)
        write_json(state_path, {**state, "config": resolved})
        save_model(out, model, model_config(stopped))

    augment_cfg = AugmentConfig(**cfg.augment_config)
    camera_aug = augment_cfg.camera_noise or augment_cfg.dropout_max > 0 or augment_cfg.occlusion_prob > 0
    n_loop = int(round(cfg.batch_size * cfg.loop_share)) if data.loop is not None else 0
    total_steps = cfg.epochs * steps_per_epoch
    bar = tqdm(total=total_steps, initial=min(state["global_step"], total_steps), unit="step",
               desc=f"train {cfg.model}", disable=not progress, dynamic_ncols=True)
    deadline = time.monotonic() + 60 * cfg.time_limit_min if cfg.time_limit_min > 0 else None
    stopped = "done"
    running_loss = None
    last_save = state["global_step"]
    while state["epoch"] < cfg.epochs:
        epoch = state["epoch"]
        for group in opt.param_groups:
            group["lr"] = cfg.lr * (1.0 - cfg.lr_decay) ** (epoch // cfg.decay_every)
        order = np.random.default_rng(_seed(cfg.seed, 2, epoch)).permutation(n_train)[:per_epoch]
        if data.loop is not None:
            loop_order = _loop_order(data.loop["emotion"], steps_per_epoch * n_loop,
                                     np.random.default_rng(_seed(cfg.seed, 6, epoch)))
        model.train()
        while state["step_in_epoch"] < steps_per_epoch:
            if deadline is not None and time.monotonic() > deadline:
                stopped = "time_limit"
                break
            step = state["step_in_epoch"]
            t0 = time.perf_counter()
            idx = order[step * cfg.batch_size:(step + 1) * cfg.batch_size]
            if data.loop is not None:
                idx = idx[:max(len(idx) - n_loop, 0)]
            batch = data.train.batch(idx)
            gen = torch.Generator().manual_seed(_seed(cfg.seed, 3, epoch, step))
            joints = batch["joints"]
            if cfg.augment:
                joints = augment(joints, cfg.window, gen, augment_cfg)
                if camera_aug:
                    joints = torch.as_tensor(fill_missing(camera_imperfections(joints, gen, augment_cfg)
                                                          .numpy())[0], dtype=torch.float32)
            view = view_groups_of(batch["angle"].numpy(), cfg.n_groups)
            target = torch.as_tensor(batch["emotion"].numpy() * cfg.n_groups + view)
            if data.loop is not None and n_loop:
                loop_idx = loop_order[step * n_loop:(step + 1) * n_loop]
                loop_joints, loop_target = _loop_batch(data.loop, loop_idx, cfg.window, cfg.n_groups)
                joints = torch.cat([torch.as_tensor(joints, dtype=torch.float32), torch.as_tensor(loop_joints)])
                target = torch.cat([target, loop_target])
                idx = np.concatenate([idx, loop_idx])
            if cfg.augment and augment_cfg.convention > 0:  # its own stream: the other draws stay as they were
                joints = shift_conventions(torch.as_tensor(joints, dtype=torch.float32),
                                           torch.Generator().manual_seed(_seed(cfg.seed, 7, epoch, step)),
                                           augment_cfg.convention)
            torch.manual_seed(_seed(cfg.seed, 4, epoch, step))  # dropout
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                logits = model(embed_for(cfg.model, joints, cfg.model_input()).to(device))
            loss = F.cross_entropy(cell_logits(logits).float(), target.to(device))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            state["step_in_epoch"] += 1
            state["global_step"] += 1
            state["samples_seen"] += len(idx)
            state["train_seconds"] += time.perf_counter() - t0
            value = loss.item()
            running_loss = value if running_loss is None else 0.98 * running_loss + 0.02 * value
            bar.update(1)
            bar.set_postfix(loss=f"{running_loss:.3f}", epoch=epoch)
            if state["global_step"] - last_save >= cfg.checkpoint_every:
                save_checkpoint("running")
                last_save = state["global_step"]
        if stopped == "time_limit":
            break
        entry = {"epoch": epoch + 1, "global_step": state["global_step"], "train_loss": running_loss,
                 "lr": opt.param_groups[0]["lr"], "train_seconds": round(state["train_seconds"], 1)}
        if data.val is not None:
            entry.update(_validate(model, cfg, data))
        if data.loop_val is not None:
            entry.update(_validate_loop(model, cfg, data.loop_val))
        state["history"].append(entry)
        with open(out / LOG_FILE, "a") as log:
            log.write(json.dumps(entry) + "\n")
        bar.write(json.dumps(entry))
        state["epoch"] += 1
        state["step_in_epoch"] = 0
    bar.close()
    save_checkpoint(stopped)
    return json.loads((out / CONFIG_FILE).read_text())


def _validate(model: torch.nn.Module, cfg: TrainConfig, data: _Data) -> dict:
    n = min(cfg.val_samples, len(data.val))
    idx = np.sort(np.random.default_rng(_seed(cfg.seed, 5)).choice(len(data.val), size=n, replace=False))
    result = predict_dataset(model, cfg.model, cfg.n_groups, data.val, idx, model_input=cfg.model_input())
    figures = score(result["probs"], result["emotion"], result["view_group"])
    return {"val_mean_accuracy": round(figures["mean_accuracy"], 4),
            "val_emotion_accuracy": round(figures["emotion_accuracy"], 4),
            "val_view_group_accuracy": round(figures["view_group_accuracy"], 4)}


def _validate_loop(model: torch.nn.Module, cfg: TrainConfig, loop: dict, batch_size: int = 256) -> dict:
    """Emotion and view-group accuracy on held-out windows of the robot's camera."""
    model.eval()
    hits_e = hits_v = 0
    device = next(model.parameters()).device
    with torch.inference_mode():
        for s in range(0, len(loop["emotion"]), batch_size):
            idx = np.arange(s, min(s + batch_size, len(loop["emotion"])))
            joints, _ = _loop_batch(loop, idx, cfg.window, cfg.n_groups)
            logits = model(embed_for(cfg.model, joints, cfg.model_input()).to(device)).float().cpu()
            probs = torch.softmax(logits.reshape(len(idx), -1), dim=1).reshape(len(idx), 4, cfg.n_groups)
            hits_e += int((probs.sum(2).argmax(1).numpy() == loop["emotion"][idx]).sum())
            hits_v += int((probs.sum(1).argmax(1).numpy() == loop["view_group"][idx]).sum())
    model.train()
    n = len(loop["emotion"])
    return {"val_loop_emotion_accuracy": round(hits_e / n, 4), "val_loop_view_group_accuracy": round(hits_v / n, 4)}
