"""The three gait classifiers: ProxEmo as released, a real-time variant and a vanilla LSTM baseline.

Every model maps a batch of embedded gaits to logits of shape (B, 4, n_groups): rows are the
emotions in ``EMOTIONS`` order, columns the view groups. The softmax is taken over all cells
together (the paper's 16-way cross-entropy for 4 groups); see ``cell_logits``.
"""

from __future__ import annotations

import torch
from torch import nn

from proxemo_sim.gait.skeleton import EMOTIONS, N_JOINTS

from .config import MODEL_KINDS

N_EMOTIONS = len(EMOTIONS)
FULL_INPUT_SIZE = 244
FAST_STEP = 3   # the real-time variant keeps every third frame (10 of the camera's 30 fps)
FAST_TIME = 25  # rows of its embedding: frames 0, 3, ..., 72 of a 75-frame window


def _conv(c_in: int, c_out: int, groups: int = 1, stride: int | tuple[int, int] = 1,
          kernel: int | tuple[int, int] = 3, padding: int | tuple[int, int] = 0) -> nn.Conv2d:
    return nn.Conv2d(c_in, c_out, kernel_size=kernel, stride=stride, padding=padding, groups=groups)


def _final_kernel_stride(n_groups: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """Kernel and stride of the last conv so that a 10 x 10 map becomes 4 emotions x n_groups.

    For 4 groups this is the released 3x3 stride-2 conv; for other counts only the width changes
    (10 columns -> n_groups columns), so the reading "one channel, rows = emotions, columns = view
    groups" stays the same for every group count.
    """
    widths = {4: (3, 2), 6: (5, 1), 8: (3, 1)}
    if n_groups not in widths:
        raise ValueError(f"n_groups must be one of {sorted(widths)}, got {n_groups!r}")
    kw, sw = widths[n_groups]
    return (3, kw), (2, sw)


# The first block (conv 3 -> 32, conv 32 -> 128, pool, grouped conv, ReLU) holds 90% of the network's
# arithmetic and activations of 30 MB per sample (128 x 240 x 240 floats). Run one sample at a time in the
# plain (NCHW) layout, its tensors stay in the 32 MB L3 cache and oneDNN's backward convolutions run at about
# 80 GFLOP/s where whole batches in channels-last reach 50 (docs/proxemo.md, "The full network on a CPU").
# BatchNorm comes after the block, so it still sees the whole batch: the function and its gradients are the
# same as the whole-batch path's up to float rounding (tests/test_proxemo_network.py).
EARLY_LAYERS = 7
MICRO_BATCH = 1


class _PoolChannelsLast(torch.autograd.Function):
    """3 x 3 stride-2 max pool of an NCHW tensor, computed in channels-last (16x faster forward there) with
    its backward in NCHW (faster there); the indices are per channel, so both layouts share them. Output and
    gradient equal ``F.max_pool2d``'s bit for bit (tests/test_proxemo_network.py)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        out, idx = torch.ops.aten.max_pool2d_with_indices(x.contiguous(memory_format=torch.channels_last),
                                                          [3, 3], [2, 2])
        idx = idx.contiguous()
        ctx.save_for_backward(x, idx)
        return out.contiguous()

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        x, idx = ctx.saved_tensors
        return torch.ops.aten.max_pool2d_with_indices_backward(grad.contiguous(), x, [3, 3], [2, 2], [0, 0],
                                                               [1, 1], False, idx)


class ProxEmoNet(nn.Module):
    """ProxEmo as released (REFERENCE section 2), without the ReLU on the logits.

    Input (B, 3, 244, 244); output (B, 4, n_groups) logits. Channel widths are 32 per view group
    (128 for 4 groups), so the group convolutions keep one channel group per view group.
    ``micro_batch`` samples at a time go through the first block (0: the whole batch at once in
    channels-last, the code path before session 7, kept for the benchmark's ratio).
    """

    def __init__(self, n_groups: int = 4, dropout: float = 0.2, micro_batch: int = MICRO_BATCH) -> None:
        super().__init__()
        kernel, stride = _final_kernel_stride(n_groups)
        g = n_groups
        w = 32 * g  # 128 for the released 4-group network
        self.n_groups = g
        self.micro_batch = int(micro_batch)
        self.features = nn.Sequential(
            _conv(3, 32), nn.ReLU(inplace=True),
            _conv(32, w), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),
            _conv(w, w, groups=g), nn.ReLU(inplace=True),
            # -- EARLY_LAYERS: the block above runs per micro-batch --
            nn.MaxPool2d(3, 2),
            nn.BatchNorm2d(w),
            nn.Dropout(dropout),
            _conv(w, 2 * w, groups=g), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),
            _conv(2 * w, 2 * w, groups=g), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),
            nn.BatchNorm2d(2 * w),
            nn.Dropout(dropout),
            _conv(2 * w, w // 2, groups=g), nn.ReLU(inplace=True),
            # The released model has a ReLU after this conv too; logits must be free to go negative.
            _conv(w // 2, 1, kernel=kernel, stride=stride),
        )
        init_released(self)
        self.features[EARLY_LAYERS:].to(memory_format=torch.channels_last)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1:] != (3, FULL_INPUT_SIZE, FULL_INPUT_SIZE):
            raise ValueError(f"ProxEmoNet expects (B, 3, 244, 244) images, got {tuple(images.shape)}")
        early, late = self.features[:EARLY_LAYERS], self.features[EARLY_LAYERS:]
        if self.micro_batch <= 0 or images.is_cuda:
            # Whole batch, channels-last throughout (1.7x faster than NCHW for whole batches).
            h = early(images.contiguous(memory_format=torch.channels_last))
        else:
            h = torch.cat([self._early_nchw(chunk) for chunk in images.contiguous().split(self.micro_batch)])
        # The small later layers run faster in channels-last.
        return late(h.contiguous(memory_format=torch.channels_last))[:, 0]  # (B, 4, n_groups)

    def _early_nchw(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.features[:EARLY_LAYERS]:
            x = _PoolChannelsLast.apply(x) if isinstance(layer, nn.MaxPool2d) else layer(x)
        return x


class FastProxEmoNet(nn.Module):
    """Real-time variant: the same group-convolution idea on a small (3, 25, 16) embedding.

    The image is time (every third frame, 25 rows) by joint (16 columns) with channels (z, y, x),
    as for the full network but not upsampled. Strided convolutions replace the max pools (pooling dominated the
    run time at these sizes); the group convolutions keep one channel group per view group, and
    the last conv reads one channel as a 4 x n_groups map, like ProxEmoNet.
    """

    def __init__(self, n_groups: int = 4, per_group: int = 4, dropout: float = 0.2) -> None:
        super().__init__()
        if n_groups not in (4, 6, 8):
            raise ValueError(f"n_groups must be 4, 6 or 8, got {n_groups!r}")
        g = n_groups
        w = per_group * g  # 16 channels for 4 groups
        self.n_groups = g
        self.features = nn.Sequential(
            _conv(3, w, stride=2, padding=1), nn.ReLU(inplace=True),  # 13 x 8
            _conv(w, 2 * w, groups=g, stride=2, padding=1), nn.ReLU(inplace=True),  # 7 x 4
            nn.BatchNorm2d(2 * w),
            _conv(2 * w, 4 * w, groups=g, padding=1), nn.ReLU(inplace=True),
            nn.BatchNorm2d(4 * w),
            nn.Dropout(dropout),
            # 7 x 4 -> 4 rows (emotions) x n_groups columns: width 4 + 2 (g/2 - 1) - 3 + 1 = g.
            _conv(4 * w, 1, stride=(2, 1), padding=(1, g // 2 - 1)),
        )
        init_released(self)
        self.to(memory_format=torch.channels_last)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1:] != (3, FAST_TIME, N_JOINTS):
            raise ValueError(f"FastProxEmoNet expects (B, 3, {FAST_TIME}, {N_JOINTS}), "
                             f"got {tuple(images.shape)}")
        return self.features(images.contiguous(memory_format=torch.channels_last))[:, 0]


class GaitLSTM(nn.Module):
    """The vanilla LSTM baseline of the paper's Table I: joints per frame in, 4 x n_groups logits out.

    Input (B, T, 48): the root-relative camera-frame joints, flattened per frame. The last
    hidden state of a stacked LSTM feeds one linear layer. ``frame_pool`` k > 1 first averages each
    k consecutive frames (a ragged tail is dropped): the recurrence runs k times fewer steps, and the
    camera's per-frame depth noise, independent from frame to frame, shrinks by sqrt(k) while a
    gait's slowest cues (about 1 Hz) pass.
    """

    def __init__(self, n_groups: int = 4, hidden: int = 128, layers: int = 2, dropout: float = 0.2,
                 frame_pool: int = 1) -> None:
        super().__init__()
        if n_groups not in (4, 6, 8):
            raise ValueError(f"n_groups must be 4, 6 or 8, got {n_groups!r}")
        if isinstance(frame_pool, bool) or not isinstance(frame_pool, int) or frame_pool < 1:
            raise ValueError(f"frame_pool must be a positive integer of frames, got {frame_pool!r}")
        self.n_groups = n_groups
        self.frame_pool = frame_pool
        self.lstm = nn.LSTM(3 * N_JOINTS, hidden, num_layers=layers, batch_first=True,
                            dropout=dropout if layers > 1 else 0.0)
        self.out = nn.Linear(hidden, N_EMOTIONS * n_groups)

    def forward(self, sequences: torch.Tensor) -> torch.Tensor:
        if sequences.ndim != 3 or sequences.shape[2] != 3 * N_JOINTS:
            raise ValueError(f"GaitLSTM expects (B, T, {3 * N_JOINTS}), got {tuple(sequences.shape)}")
        if self.frame_pool > 1:
            k = self.frame_pool
            if sequences.shape[1] < k:
                raise ValueError(f"GaitLSTM with frame_pool {k} needs at least {k} frames, "
                                 f"got {sequences.shape[1]}")
            steps = sequences.shape[1] // k
            sequences = sequences[:, :steps * k].reshape(sequences.shape[0], steps, k, -1).mean(dim=2)
        _, (h, _) = self.lstm(sequences)
        return self.out(h[-1]).view(-1, N_EMOTIONS, self.n_groups)


def init_released(model: nn.Module) -> None:
    """The released initialisation: conv weights N(0, 0.02), BatchNorm weights N(1, 0.02), zero biases.

    Draws from torch's global generator, so seed it (``torch.manual_seed``) before building a model.
    """
    for m in model.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.normal_(m.weight, 0.0, 0.02)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.normal_(m.weight, 1.0, 0.02)
            nn.init.zeros_(m.bias)




def build_model(kind: str, n_groups: int = 4, **kwargs: float | int) -> nn.Module:
    """Construct the model named ``kind`` ("full", "fast" or "lstm")."""
    if kind == "full":
        return ProxEmoNet(n_groups=n_groups, **kwargs)
    if kind == "fast":
        return FastProxEmoNet(n_groups=n_groups, **kwargs)
    if kind == "lstm":
        return GaitLSTM(n_groups=n_groups, **kwargs)
    raise ValueError(f"unknown model kind {kind!r}; expected one of {MODEL_KINDS}")


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def cell_logits(logits: torch.Tensor) -> torch.Tensor:
    """(B, 4, G) -> (B, 4 G): cell index = G * emotion + view_group (the released target index)."""
    return logits.reshape(logits.shape[0], -1)
