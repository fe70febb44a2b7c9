"""Model folders: ``model.safetensors`` (weights) beside ``config.json`` (what the weights are).

config.json has at least ``model`` (full / fast / lstm), ``n_groups``, ``window``, ``emotions`` and
``model_kwargs``; training adds its resolved settings, seeds, versions and metrics. Files are written
to a temporary name and renamed, so an interrupted write never leaves half a file.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn

from proxemo_sim.files import atomic_write_text, read_json, read_safetensors, write_safetensors
from proxemo_sim.gait.skeleton import EMOTIONS

from .config import DEFAULT_INPUT, INPUTS
from .network import FAST_STEP, FAST_TIME, MODEL_KINDS, build_model

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


def write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")


# Arguments a config.json may pass to each model's constructor: name -> (type, lowest, highest). The
# bounds keep a hostile file from asking for a network that does not fit in memory.
MODEL_KWARGS: dict[str, dict[str, tuple[type, float, float]]] = {
    "full": {"dropout": (float, 0.0, 0.99)},
    "fast": {"per_group": (int, 1, 64), "dropout": (float, 0.0, 0.99)},
    "lstm": {"hidden": (int, 1, 2048), "layers": (int, 1, 8), "dropout": (float, 0.0, 0.99),
             "frame_pool": (int, 1, 25)},
}
MAX_WINDOW = 1000


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_model_kwargs(path: Path, kind: str, kwargs) -> None:
    if not isinstance(kwargs, dict):
        raise ValueError(f"{path}: model_kwargs must be an object, got {kwargs!r:.80}")
    allowed = MODEL_KWARGS[kind]
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(f"{path}: model_kwargs {unknown} are not arguments of the {kind} model; expected "
                         f"some of {sorted(allowed)}")
    for name, value in kwargs.items():
        kind_of, low, high = allowed[name]
        ok = _is_int(value) if kind_of is int else (_is_int(value) or isinstance(value, float))
        if not ok or not low <= value <= high:
            raise ValueError(f"{path}: model_kwargs.{name} must be {'an integer' if kind_of is int else 'a number'} "
                             f"from {low} to {high}, got {value!r:.80}")


def read_config(model_dir: Path) -> dict:
    """config.json of a model folder, validated: anything that would not build a usable model raises
    ValueError naming the file."""
    path = Path(model_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found; a model folder holds {WEIGHTS_FILE} and {CONFIG_FILE}")
    config = read_json(path)
    if not isinstance(config, dict):
        raise ValueError(f"{path}: expected a JSON object")
    for key in ("model", "n_groups", "window"):
        if key not in config:
            raise ValueError(f"{path}: missing key {key!r}")
    kind = config["model"]
    if not isinstance(kind, str) or kind not in MODEL_KINDS:
        raise ValueError(f"{path}: model {kind!r:.80} is not one of {MODEL_KINDS}")
    if not _is_int(config["n_groups"]) or config["n_groups"] not in (4, 6, 8):
        raise ValueError(f"{path}: n_groups must be 4, 6 or 8, got {config['n_groups']!r:.80}")
    window = config["window"]
    if not _is_int(window) or not 2 <= window <= MAX_WINDOW:
        raise ValueError(f"{path}: window must be an integer from 2 to {MAX_WINDOW} frames, got {window!r:.80}")
    if kind == "fast" and len(range(0, window, FAST_STEP)) != FAST_TIME:
        low, high = (FAST_TIME - 1) * FAST_STEP + 1, FAST_TIME * FAST_STEP
        raise ValueError(f"{path}: window {window} does not give the fast model's {FAST_TIME} rows (one frame "
                         f"in {FAST_STEP}); expected {low} to {high}")
    emotions = config.get("emotions", list(EMOTIONS))
    if not isinstance(emotions, list) or tuple(emotions) != EMOTIONS:
        raise ValueError(f"{path}: emotions {emotions!r:.80} differ from the package order {EMOTIONS}")
    _check_model_kwargs(path, kind, config.get("model_kwargs", {}))
    if kind == "lstm" and config.get("input") not in INPUTS["lstm"]:
        raise ValueError(f"{path}: this LSTM was trained on input {config.get('input', 'min-max sequence')!r:.80}; "
                         f"the package's LSTM reads one of {INPUTS['lstm']} (embedding.embed_sequence): retrain it")
    # Image models written before "input" existed read the released min-max image.
    config.setdefault("input", DEFAULT_INPUT[kind])
    if config["input"] not in INPUTS[kind]:
        raise ValueError(f"{path}: input {config['input']!r:.80} is not one the {kind} model reads; expected one "
                         f"of {INPUTS[kind]}")
    if not isinstance(config.get("train", {}), dict):
        raise ValueError(f"{path}: train must be an object of training settings")
    return config


def save_model(model_dir: Path, model: nn.Module, config: dict) -> None:
    """Write weights and config of a model folder (creating the folder)."""
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    config = {"emotions": list(EMOTIONS), **config}
    config.setdefault("input", DEFAULT_INPUT[config["model"]])
    write_safetensors(model_dir / WEIGHTS_FILE, model.state_dict(), {"model": str(config["model"])})
    write_json(model_dir / CONFIG_FILE, config)


def check_tensors(path: Path, tensors: dict[str, torch.Tensor], expected: dict[str, torch.Tensor],
                  what: str) -> None:
    """Raise ValueError naming ``path`` unless ``tensors`` has exactly the keys of ``expected`` (a state
    dict) with the same shapes and dtypes, and finite floating-point values."""
    missing, unexpected = sorted(set(expected) - set(tensors)), sorted(set(tensors) - set(expected))
    if missing or unexpected:
        raise ValueError(f"{path} does not fit {what}: missing {missing[:3]}, unexpected {unexpected[:3]}")
    for key, tensor in tensors.items():
        want = expected[key]
        if tensor.shape != want.shape or tensor.dtype != want.dtype:
            raise ValueError(f"{path} does not fit {what}: {key} is {tensor.dtype} {tuple(tensor.shape)}, "
                             f"expected {want.dtype} {tuple(want.shape)}")
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise ValueError(f"{path}: {key} contains NaN or infinite values")


def load_model(model_dir: Path) -> tuple[nn.Module, dict]:
    """Rebuild the model of a folder from its config and load its weights (eval mode).

    The weights must name exactly the model's tensors, with the same shapes and dtypes, and be finite.
    """
    model_dir = Path(model_dir)
    config = read_config(model_dir)
    weights = model_dir / WEIGHTS_FILE
    if not weights.is_file():
        raise FileNotFoundError(f"{weights} not found")
    model = build_model(config["model"], int(config["n_groups"]), **config.get("model_kwargs", {}))
    state = read_safetensors(weights)
    check_tensors(weights, state, model.state_dict(), f"a {config['model']} model of {CONFIG_FILE}")
    model.load_state_dict(state, strict=True)
    model.eval()
    return model, config


def optimizer_tensors(opt: torch.optim.Optimizer, prefix: str = "optim") -> dict[str, torch.Tensor]:
    """An optimizer's state as ``<prefix>.<parameter index>.<name>`` tensors (for a safetensors checkpoint)."""
    out = {}
    for i, st in opt.state_dict()["state"].items():
        for name, value in st.items():
            out[f"{prefix}.{i}.{name}"] = torch.as_tensor(value)
    return out


_ADAM_STATE = ("step", "exp_avg", "exp_avg_sq")


def load_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], path: Path,
                   prefix: str = "optim") -> None:
    """Put the ``<prefix>.<param index>.<name>`` tensors of a checkpoint into the Adam optimizer, after checking
    that each parameter has its complete state with the parameter's shape (``path`` names the file)."""
    params = [p for group in opt.param_groups for p in group["params"]]
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        if not key.startswith(prefix + "."):
            continue
        parts = key.split(".", 2)
        if len(parts) != 3 or not parts[1].isdecimal() or int(parts[1]) >= len(params) or parts[2] not in _ADAM_STATE:
            raise ValueError(f"{path}: {key} is not Adam state of one of the model's {len(params)} parameters")
        i, name = int(parts[1]), parts[2]
        shape = torch.Size([]) if name == "step" else params[i].shape
        if value.shape != shape or value.dtype != torch.float32 or not torch.isfinite(value).all():
            raise ValueError(f"{path}: {key} is {value.dtype} {tuple(value.shape)}; expected finite float32 "
                             f"{tuple(shape)}")
        state.setdefault(i, {})[name] = value
    incomplete = sorted(i for i, st in state.items() if len(st) != len(_ADAM_STATE))
    if incomplete:
        raise ValueError(f"{path}: incomplete Adam state for parameters {incomplete[:5]}")
    state_dict = opt.state_dict()
    state_dict["state"] = state
    opt.load_state_dict(state_dict)
