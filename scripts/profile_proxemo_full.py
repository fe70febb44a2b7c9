"""Where a training step of the full ProxEmo network spends its time (docs/proxemo.md, "The full network on a CPU").

    .venv/bin/python scripts/profile_proxemo_full.py [--threads N] [--batch 16]

Profiles one training step (forward, backward, Adam) of each code path with torch.profiler and prints, per
operator and input shape, the time and, for convolutions, the arithmetic rate; then the rate of a 2048 x 2048
fp32 matrix product on the same threads, which is what the cores can attain.
"""

from __future__ import annotations

import argparse
import os

import torch
import torch.nn.functional as F
from torch.profiler import ProfilerActivity, profile

from proxemo_sim.proxemo.benchmarks import matmul_gflops
from proxemo_sim.proxemo.network import FULL_INPUT_SIZE, ProxEmoNet, cell_logits


def conv_gflop(shapes: list, name: str) -> float:
    """Floating-point operations of a forward conv (input, weight) or of its backward (grad out, input, weight)."""
    if name == "aten::mkldnn_convolution":
        (b, _, h, w), (o, i, kh, kw) = shapes[0], shapes[1]
        return 2 * b * o * (h - kh + 1) * (w - kw + 1) * i * kh * kw / 1e9
    if name == "aten::convolution_backward":
        (b, o, h, w), (_, c, _, _), (_, i, kh, kw) = shapes[0], shapes[1], shapes[2]
        passes = 1 if c == 3 else 2  # the first conv needs no gradient for its input image
        return passes * 2 * b * o * h * w * i * kh * kw / 1e9
    return 0.0


def profile_path(micro_batch: int, batch: int) -> None:
    torch.manual_seed(0)
    model = ProxEmoNet(micro_batch=micro_batch)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    images = torch.rand(batch, 3, FULL_INPUT_SIZE, FULL_INPUT_SIZE)
    target = torch.randint(0, 16, (batch,))

    def step() -> None:
        loss = F.cross_entropy(cell_logits(model(images)), target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        step()
    events = prof.key_averages(group_by_input_shape=True)
    total = sum(e.self_cpu_time_total for e in events) / 1e6
    label = ("whole batch, channels-last (before)" if micro_batch <= 0
             else f"micro-batches of {micro_batch}, NCHW first block")
    print(f"\n### {label}: {total:.2f} s of operator time, batch {batch}, {torch.get_num_threads()} thread(s)\n")
    print("| operator | input shapes | calls | ms | share | GFLOP/s |\n|---|---|---|---|---|---|")
    for e in sorted(events, key=lambda e: -e.self_cpu_time_total)[:14]:
        shapes = [s for s in e.input_shapes if s][:3]
        seconds = e.self_cpu_time_total / 1e6
        flop = conv_gflop(e.input_shapes, e.key) * e.count
        rate = f"{flop / seconds:.0f}" if flop else ""
        print(f"| {e.key} | {shapes} | {e.count} | {1e3 * seconds:.0f} | {100 * seconds / total:.0f}% | {rate} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=len(os.sched_getaffinity(0)))
    parser.add_argument("--batch", type=int, default=16)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for micro_batch in (0, 1):
        profile_path(micro_batch, args.batch)
    print(f"\nfp32 matmul 2048 x 2048: {matmul_gflops(5):.0f} GFLOP/s on {args.threads} thread(s)")


if __name__ == "__main__":
    main()
