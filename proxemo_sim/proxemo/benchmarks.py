"""Speed of the classifiers as the simulator calls them, and of the full network's training
(``proxemo-sim bench``).

Per-pedestrian figures: one call of ``EmotionClassifier.predict_proba`` on a batch of 16 pedestrians
(embedding included), on CPU with one torch thread; the median over repeats, divided by 16, in
microseconds. Random weights when no shipped weights are found: speed does not depend on the weight values.

The full network's figures use every core the process may run on: a training step (forward, backward and
Adam, batch 16) with today's code path and with the whole-batch channels-last path used before session 7,
timed alternately so that their ratio is measured under the same load; a forward pass's arithmetic rate; and
the rate of a large fp32 matrix product on the same threads (what the cores can attain), each rate also as a
share of the matmul's.
"""

from __future__ import annotations

import os
import time

import numpy as np
import torch
import torch.nn.functional as F

BATCH = 16
MATMUL_SIZE = 2048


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


def conv_macs_per_sample(model: torch.nn.Module, example: torch.Tensor) -> int:
    """Multiply-accumulates of every convolution of ``model`` for one sample of ``example``'s shape."""
    total = 0

    def count(module: torch.nn.Conv2d, _inputs, output: torch.Tensor) -> None:
        nonlocal total
        kh, kw = module.kernel_size
        total += output[0].numel() * (module.in_channels // module.groups) * kh * kw

    hooks = [m.register_forward_hook(count) for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    try:
        with torch.inference_mode():
            model(example[:1])
    finally:
        for h in hooks:
            h.remove()
    return total


def matmul_gflops(repeats: int, size: int = MATMUL_SIZE) -> float:
    """Median rate of a ``size`` x ``size`` fp32 matrix product on the current torch threads."""
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(size, size, generator=gen)
    b = torch.randn(size, size, generator=gen)
    a @ b
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t0)
    return 2 * size**3 / float(np.median(times)) / 1e9


def _train_step(model: torch.nn.Module, opt: torch.optim.Optimizer, images: torch.Tensor,
                target: torch.Tensor) -> float:
    from .network import cell_logits

    t0 = time.perf_counter()
    loss = F.cross_entropy(cell_logits(model(images)), target)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return time.perf_counter() - t0


def full_network_figures(repeats: int, batch: int = BATCH) -> dict[str, float]:
    """Training-step seconds (today's path and the whole-batch one), forward and matmul GFLOP/s."""
    from .network import FULL_INPUT_SIZE, ProxEmoNet

    gen = torch.Generator().manual_seed(0)
    images = torch.rand(batch, 3, FULL_INPUT_SIZE, FULL_INPUT_SIZE, generator=gen)
    target = torch.randint(0, 16, (batch,), generator=gen)
    torch.manual_seed(0)
    model = ProxEmoNet()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    macs = conv_macs_per_sample(model, images)
    times: dict[int, list[float]] = {0: [], model.micro_batch: []}
    paths = list(times)
    for path in paths:  # warm-up: oneDNN picks and caches its kernels for each shape
        model.micro_batch = path
        _train_step(model, opt, images, target)
    for _ in range(repeats):
        for path in paths:
            model.micro_batch = path
            times[path].append(_train_step(model, opt, images, target))
    model.micro_batch = paths[1]
    model.eval()
    forward = []
    with torch.inference_mode():
        model(images)
        for _ in range(repeats):
            t0 = time.perf_counter()
            model(images)
            forward.append(time.perf_counter() - t0)
    mm = matmul_gflops(max(3, repeats))
    new, old = float(np.median(times[paths[1]])), float(np.median(times[0]))
    fwd = 2 * macs * batch / float(np.median(forward)) / 1e9
    return {"proxemo_full_train_batch": batch, "proxemo_full_train_threads": torch.get_num_threads(),
            "proxemo_full_train_step_s": new, "proxemo_full_train_step_whole_batch_s": old,
            "proxemo_full_train_speedup": old / new, "proxemo_full_forward_gflops": fwd,
            "matmul_gflops": mm, "proxemo_full_forward_share_of_matmul": fwd / mm,
            "proxemo_full_gmac_per_sample": macs / 1e9}


def run(quick: bool = False) -> dict[str, float]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rng = np.random.default_rng(0)
        result = {
            "proxemo_fast_us_per_ped": _median_us_per_ped("fast", 20 if quick else 200, 5 if quick else 20, rng),
            "proxemo_lstm_us_per_ped": _median_us_per_ped("lstm", 3 if quick else 20, 1 if quick else 3, rng),
            "proxemo_full_us_per_ped": _median_us_per_ped("full", 1 if quick else 5, 1, rng),
        }
        torch.set_num_threads(len(os.sched_getaffinity(0)))
        # The quick run times a batch of 2 once: the figures' shape, in a few seconds.
        result.update(full_network_figures(1 if quick else 5, batch=2 if quick else BATCH))
        return result
    finally:
        torch.set_num_threads(threads)
