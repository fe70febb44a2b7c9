"""Model folders: ``model.safetensors`` (weights) beside ``config.json`` (what the weights are).

config.json has at least ``model`` (full / fast / lstm), ``n_groups``, ``window``, ``emotions`` and
``model_kwargs``; training adds its resolved settings, seeds, versions and metrics. Files are written
to a temporary name and renamed, so an interrupted write never leaves half a file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from proxemo_sim.files import atomic_write_text
from proxemo_sim.gait.skeleton import EMOTIONS

from .network import MODEL_KINDS, build_model

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


def write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")


def save_tensors(path: Path, tensors: dict[str, torch.Tensor],
                 metadata: dict[str, str] | None = None) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, tmp, metadata=metadata)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_config(model_dir: Path) -> dict:
    path = Path(model_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found; a model folder holds {WEIGHTS_FILE} and {CONFIG_FILE}")
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(config, dict):
        raise ValueError(f"{path}: expected a JSON object")
    for key in ("model", "n_groups", "window"):
        if key not in config:
            raise ValueError(f"{path}: missing key {key!r}")
    if config["model"] not in MODEL_KINDS:
        raise ValueError(f"{path}: model {config['model']!r} is not one of {MODEL_KINDS}")
    if tuple(config.get("emotions", EMOTIONS)) != EMOTIONS:
        raise ValueError(f"{path}: emotions {config.get('emotions')} differ from the package order "
                         f"{EMOTIONS}")
    return config


def save_model(model_dir: Path, model: nn.Module, config: dict) -> None:
    """Write weights and config of a model folder (creating the folder)."""
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    config = {"emotions": list(EMOTIONS), **config}
    save_tensors(model_dir / WEIGHTS_FILE, model.state_dict(), {"model": str(config["model"])})
    write_json(model_dir / CONFIG_FILE, config)


def load_model(model_dir: Path) -> tuple[nn.Module, dict]:
    """Rebuild the model of a folder from its config and load its weights (eval mode)."""
    model_dir = Path(model_dir)
    config = read_config(model_dir)
    weights = model_dir / WEIGHTS_FILE
    if not weights.is_file():
        raise FileNotFoundError(f"{weights} not found")
    model = build_model(config["model"], int(config["n_groups"]), **config.get("model_kwargs", {}))
    state = load_file(str(weights))
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # shape mismatches
        raise ValueError(f"{weights} does not fit the {config['model']} model of {CONFIG_FILE}: "
                         f"{exc}") from exc
    if missing or unexpected:
        raise ValueError(f"{weights} does not fit a {config['model']} model: missing {missing[:3]}, "
                         f"unexpected {unexpected[:3]}")
    model.eval()
    return model, config
