"""Training-time augmentation of camera-frame gait windows, so the classifier leans on robust cues.

On top of the paper's view augmentation (``gait.dataset.AugmentedGaits``) each training window gets:

* speed / frame-rate jitter and a random window start: a random stretch of the source window, of
  ``window * rate`` frames, resampled to ``window`` frames;
* body-proportion variation: bone lengths scaled per body part (legs, arms, trunk, head, shoulder and
  hip widths), keeping joint angles (a uniform size change is cancelled by the min-max embedding);
* a slightly tilted camera (pitch and roll), as a robot camera is rarely perfectly level;
* joint noise: a constant per-joint offset (marker / keypoint placement) plus white noise per frame.

All randomness comes from a ``torch.Generator`` passed in.
"""

from __future__ import annotations

import torch

from proxemo_sim.gait.skeleton import JOINT_INDEX, N_JOINTS, PARENTS

from .config import AugmentConfig

# Body part of each joint's parent bone (the bone ending at that joint); the root has none.
_PART_OF_JOINT = {
    "spine": "trunk", "neck": "trunk", "head": "head",
    "l_shoulder": "shoulder", "r_shoulder": "shoulder",
    "l_elbow": "arm", "r_elbow": "arm", "l_hand": "forearm", "r_hand": "forearm",
    "l_hip": "hip", "r_hip": "hip",
    "l_knee": "thigh", "r_knee": "thigh", "l_foot": "shin", "r_foot": "shin",
}
_PARTS = ("trunk", "head", "shoulder", "arm", "forearm", "hip", "thigh", "shin")
_PART_INDEX = [(_PARTS.index(_PART_OF_JOINT[name]) if name in _PART_OF_JOINT else -1)
               for name in sorted(JOINT_INDEX, key=JOINT_INDEX.get)]


def _uniform(shape: tuple[int, ...], lo: float, hi: float, gen: torch.Generator) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(shape, generator=gen)


def resample_windows(source: torch.Tensor, window: int, rate: torch.Tensor,
                     gen: torch.Generator) -> torch.Tensor:
    """Pick a random stretch of ``window * rate`` frames from each (B, W, 16, 3) source and resample it."""
    b, w = source.shape[:2]
    span = torch.clamp(torch.round(window * rate), 2, w)  # frames covered, per sample
    start = torch.floor(torch.rand(b, generator=gen) * (w - span + 1))
    pos = start[:, None] + torch.linspace(0.0, 1.0, window)[None, :] * (span[:, None] - 1)  # (B, window)
    lo = torch.clamp(torch.floor(pos).long(), 0, w - 2)
    frac = (pos - lo).clamp(0.0, 1.0)[:, :, None, None]
    rows = torch.arange(b)[:, None]
    return source[rows, lo] * (1.0 - frac) + source[rows, lo + 1] * frac


def scale_bones(joints: torch.Tensor, factors: torch.Tensor) -> torch.Tensor:
    """Scale each bone (parent -> joint) of (B, T, 16, 3) joints by factors (B, 16), keeping directions."""
    out = joints.clone()
    for j in range(1, N_JOINTS):  # parents come before children
        p = PARENTS[j]
        out[:, :, j] = out[:, :, p] + factors[:, None, j, None] * (joints[:, :, j] - joints[:, :, p])
    return out


def tilt(joints: torch.Tensor, pitch: torch.Tensor, roll: torch.Tensor) -> torch.Tensor:
    """Rotate camera-frame points by a camera pitch (about x) and roll (about z), radians, per sample."""
    cp, sp, cr, sr = torch.cos(pitch), torch.sin(pitch), torch.cos(roll), torch.sin(roll)
    one, zero = torch.ones_like(pitch), torch.zeros_like(pitch)
    rx = torch.stack([one, zero, zero, zero, cp, -sp, zero, sp, cp], dim=1).view(-1, 3, 3)
    rz = torch.stack([cr, -sr, zero, sr, cr, zero, zero, zero, one], dim=1).view(-1, 3, 3)
    rot = rz @ rx
    return torch.einsum("btjk,bik->btji", joints, rot)


def augment(source: torch.Tensor, window: int, gen: torch.Generator,
            config: AugmentConfig | None = None) -> torch.Tensor:
    """Augment a (B, W, 16, 3) batch of camera-frame windows (W >= window) into (B, window, 16, 3)."""
    if source.ndim != 4 or source.shape[2:] != (N_JOINTS, 3):
        raise ValueError(f"augment expects (B, W, {N_JOINTS}, 3) joints, got {tuple(source.shape)}")
    if source.shape[1] < window:
        raise ValueError(f"augment needs source windows of at least {window} frames, got {source.shape[1]}")
    config = config if config is not None else AugmentConfig()
    b = source.shape[0]
    x = resample_windows(source.float(), window, _uniform((b,), config.rate_min, config.rate_max, gen), gen)
    part_scale = _uniform((b, len(_PARTS)), 1.0 - config.bone_scale, 1.0 + config.bone_scale, gen)
    index = torch.tensor([max(i, 0) for i in _PART_INDEX])
    factors = part_scale[:, index]
    factors[:, 0] = 1.0
    x = scale_bones(x, factors)
    t = torch.deg2rad(torch.tensor(config.tilt_deg))
    x = tilt(x, _uniform((b,), -1.0, 1.0, gen) * t, _uniform((b,), -1.0, 1.0, gen) * t / 3)
    x = x + config.offset_std * torch.randn((b, 1, N_JOINTS, 3), generator=gen)
    sigma = _uniform((b, 1, 1, 1), 0.0, config.noise_max, gen)
    return x + sigma * torch.randn(x.shape, generator=gen)
