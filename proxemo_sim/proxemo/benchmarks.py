"""Speed of the classifiers as the simulator calls them (``proxemo-sim bench``).

One call of ``EmotionClassifier.predict_proba`` on a batch of 16 pedestrians (embedding included),
on CPU with one torch thread; the median over repeats, divided by 16, in microseconds. Random
weights when no shipped weights are found: speed does not depend on the weight values.
"""

from __future__ import annotations

import time

import numpy as np
import torch

BATCH = 16


def _classifier(kind: str):
    from .classifier import EmotionClassifier, load_classifier
    from .network import build_model

    try:
        return load_classifier(kind)
    except (FileNotFoundError, ValueError):
        return EmotionClassifier(build_model(kind), {"model": kind, "n_groups": 4, "window": 75}, kind)


def _median_us_per_ped(kind: str, repeats: int, warmup: int, rng: np.random.Generator) -> float:
    clf = _classifier(kind)
    joints = rng.normal(size=(BATCH, clf.window, 16, 3)).astype(np.float32)
    for _ in range(warmup):
        clf.predict_proba(joints)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        clf.predict_proba(joints)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / BATCH * 1e6


def run(quick: bool = False) -> dict[str, float]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rng = np.random.default_rng(0)
        return {
            "proxemo_fast_us_per_ped": _median_us_per_ped("fast", 20 if quick else 200, 5 if quick else 20, rng),
            "proxemo_lstm_us_per_ped": _median_us_per_ped("lstm", 3 if quick else 20, 1 if quick else 3, rng),
            "proxemo_full_us_per_ped": _median_us_per_ped("full", 1 if quick else 5, 1, rng),
        }
    finally:
        torch.set_num_threads(threads)
