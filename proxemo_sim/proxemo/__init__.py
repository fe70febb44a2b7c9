"""ProxEmo gait emotion classifiers: the released network, a real-time variant and an LSTM baseline.

``load_classifier("fast")`` gives the shipped real-time model; ``EmotionClassifier.predict_proba``
maps (B, 75, 16, 3) camera-frame joints to (B, 4, 4) probabilities over (emotion, view group).
See docs/proxemo.md.

The names below are imported on first use, so that ``proxemo-sim --help`` (which imports this
package's ``commands``) does not pay for importing torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "EmotionClassifier": "classifier", "fill_missing": "classifier", "load_classifier": "classifier",
    "embed_gaits": "embedding", "embed_sequence": "embedding", "embed_small": "embedding",
    "embed_small_relative": "embedding", "normalise_gaits": "embedding", "relative_joints": "embedding",
    "FastProxEmoNet": "network", "GaitLSTM": "network", "ProxEmoNet": "network", "build_model": "network",
    "count_parameters": "network",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
