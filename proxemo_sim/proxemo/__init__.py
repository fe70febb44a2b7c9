"""ProxEmo gait emotion classifiers: the released network, a real-time variant and an LSTM baseline.

``load_classifier("fast")`` gives the shipped real-time model; ``EmotionClassifier.predict_proba``
maps (B, 75, 16, 3) camera-frame joints to (B, 4, 4) probabilities over (emotion, view group).
See docs/proxemo.md.
"""

from __future__ import annotations

from .classifier import EmotionClassifier, fill_missing, load_classifier
from .embedding import embed_gaits, embed_sequence, embed_small, normalise_gaits
from .network import FastProxEmoNet, GaitLSTM, ProxEmoNet, build_model, count_parameters

__all__ = [
    "EmotionClassifier", "FastProxEmoNet", "GaitLSTM", "ProxEmoNet", "build_model", "count_parameters",
    "embed_gaits", "embed_sequence", "embed_small", "fill_missing", "load_classifier", "normalise_gaits",
]
