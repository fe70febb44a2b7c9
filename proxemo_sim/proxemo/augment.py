"""Training-time augmentation of camera-frame gait windows, so the classifier leans on robust cues.

On top of the paper's view augmentation (``gait.dataset.AugmentedGaits``) each training window gets:

* speed / frame-rate jitter and a random window start: a random stretch of the source window, of
  ``window * rate`` frames, resampled to ``window`` frames;
* body-proportion variation: bone lengths scaled per body part (legs, arms, trunk, head, shoulder and
  hip widths), keeping joint angles (a uniform size change is cancelled by the min-max embedding);
* a slightly tilted camera (pitch and roll), as a robot camera is rarely perfectly level;
* joint noise: a constant per-joint offset (marker / keypoint placement) plus white noise per frame;
* optionally what the robot's camera adds (:func:`camera_imperfections`): its keypoint and stereo
  depth noise at a random distance, random joint misses and body parts hidden for a run of frames,
  then filled the way the classifier fills them in the loop;
* optionally other skeleton conventions (:func:`shift_conventions`): where a pose tracker or a motion
  capture file puts the spine, neck, head, hip and shoulder joints differs more between skeletons than
  between people, and a classifier that reads those placements as posture misreads real walkers.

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


# Body parts that an occluder (another person, a box, the image border) hides together.
_OCCLUDED_PARTS = (
    ("l_hip", "l_knee", "l_foot", "r_hip", "r_knee", "r_foot"),  # legs behind a low obstacle
    ("l_knee", "l_foot", "r_knee", "r_foot"),  # feet below the image or behind someone
    ("l_shoulder", "l_elbow", "l_hand", "l_hip", "l_knee", "l_foot"),  # the left side
    ("r_shoulder", "r_elbow", "r_hand", "r_hip", "r_knee", "r_foot"),  # the right side
    ("head", "neck", "l_shoulder", "r_shoulder"),  # the top, out of the image when close
)


def camera_imperfections(joints: torch.Tensor, gen: torch.Generator, config: AugmentConfig) -> torch.Tensor:
    """(B, T, 16, 3) clean camera-frame windows -> the same with the robot camera's noise and misses,
    NaN where missing (fill with ``classifier.fill_missing`` before embedding)."""
    from proxemo_sim.sensors.camera import CameraConfig  # the camera's own figures, one table

    x = joints.clone()
    b, t = x.shape[:2]
    if config.camera_noise:
        cam = CameraConfig()
        fx = cam.focal_px[0]
        distance = _uniform((b, 1, 1), 1.0, 8.0, gen)
        z = distance + x[..., 2] - x[..., 2].mean(dim=(1, 2), keepdim=True)
        stereo = z * z * cam.subpixel_rms / (cam.depth_focal_px * cam.stereo_baseline)
        sigma_z = torch.sqrt(stereo * stereo + cam.depth_noise_floor ** 2)
        sigma_xy = z * cam.pixel_noise / fx
        noise = torch.randn(x.shape, generator=gen)
        x[..., 0] += sigma_xy * noise[..., 0]
        x[..., 1] += sigma_xy * noise[..., 1]
        x[..., 2] += sigma_z * noise[..., 2]
    missing = torch.zeros((b, t, N_JOINTS), dtype=torch.bool)
    if config.dropout_max > 0:
        p = _uniform((b, 1, 1), 0.0, config.dropout_max, gen)
        missing |= torch.rand((b, t, N_JOINTS), generator=gen) < p
    if config.occlusion_prob > 0:
        hide = torch.rand(b, generator=gen) < config.occlusion_prob
        part = torch.randint(len(_OCCLUDED_PARTS), (b,), generator=gen)
        length = torch.randint(1, t + 1, (b,), generator=gen)
        start = (torch.rand(b, generator=gen) * (t - length + 1)).long()
        for i in torch.nonzero(hide).flatten().tolist():
            cols = [JOINT_INDEX[name] for name in _OCCLUDED_PARTS[int(part[i])]]
            s, n = int(start[i]), int(length[i])
            missing[i, s:s + n, cols] = True
    x[missing] = float("nan")
    return x


# The ranges of shift_conventions at convention = 1, from our skeleton against the two conventions of the
# CMU files (mean bone length / leg length; docs/gaits.md, "Skeleton conventions"): the spine joint sits at
# 54% of the root -> neck chain in ours, 59% (daz: chest) to 72% (CMU: Spine1) in theirs; hip joints 0.11 of
# the leg from the root in ours, 0.11-0.21 in theirs; shoulders 0.21, 0.15-0.30; neck -> head 0.12, 0.09-0.13
# (and trackers that give the head's centre, not the skull base, make it longer); the head joint's pitch about
# the neck differs by about 20 deg between the two conventions.
CONVENTION_RANGES = {
    "spine_shift": (-0.25, 0.45),    # the spine joint moves this fraction of spine -> neck
    "neck_shift": (-0.25, 0.35),     # the neck joint moves this fraction of neck -> head
    "head_length": (0.7, 1.6),       # neck -> head scaled
    "head_pitch_deg": (-12.0, 12.0),  # neck -> head turned about the body's left-right axis
    "hip_width": (0.85, 1.9),        # root -> hip joints scaled
    "shoulder_width": (0.7, 1.45),   # neck -> shoulder joints scaled
}


def shift_conventions(joints: torch.Tensor, gen: torch.Generator, amount: float = 1.0) -> torch.Tensor:
    """(B, T, 16, 3) joints with other skeleton conventions, one per sample for its whole window.

    The placements, as another skeleton labels the same body: the spine moves along spine -> neck, the neck along
    neck -> head, the hip joints out from the root and the shoulder joints out from the old neck, and no other
    joint moves with them; the head is the old neck -> head bone, scaled and pitched about the left-right axis
    of the shoulders, set on the *new* neck (so the neck's move carries the head: at amount 1 the head ends
    0.45-1.95 old bone lengths from the old neck). ``amount`` scales every range about its identity value (0:
    unchanged, up to float rounding). In training it runs after the camera's noise and the fill of missing
    joints, on the loop windows too (they come with their noise), so the noise of a moved joint is scaled with it.
    """
    if joints.ndim != 4 or joints.shape[2:] != (N_JOINTS, 3):
        raise ValueError(f"shift_conventions expects (B, T, {N_JOINTS}, 3) joints, got {tuple(joints.shape)}")
    if not (0.0 <= amount <= 2.0):
        raise ValueError(f"the convention amount must be from 0 to 2, got {amount!r}")
    b = joints.shape[0]
    draws = {}
    for name, (lo, hi) in CONVENTION_RANGES.items():
        centre = 0.0 if name.endswith(("shift", "deg")) else 1.0
        draws[name] = _uniform((b,), centre + amount * (lo - centre), centre + amount * (hi - centre), gen)
    j = {name: JOINT_INDEX[name] for name in ("root", "spine", "neck", "head", "l_hip", "r_hip",
                                               "l_shoulder", "r_shoulder")}
    x = joints.clone()

    def per_sample(v: torch.Tensor) -> torch.Tensor:
        return v.to(joints.dtype)[:, None, None]

    spine, neck, head, root = (joints[:, :, j[k]] for k in ("spine", "neck", "head", "root"))
    x[:, :, j["spine"]] = spine + per_sample(draws["spine_shift"]) * (neck - spine)
    x[:, :, j["neck"]] = neck + per_sample(draws["neck_shift"]) * (head - neck)
    # The head about the new neck: the old bone, scaled, turned about the shoulders' axis (Rodrigues).
    axis = (joints[:, :, j["l_shoulder"]] - joints[:, :, j["r_shoulder"]]).mean(dim=1)  # (B, 3)
    axis = axis / axis.norm(dim=1, keepdim=True).clamp_min(1e-6)
    angle = torch.deg2rad(draws["head_pitch_deg"]).to(joints.dtype)
    bone = (head - neck) * per_sample(draws["head_length"])
    k = axis[:, None, :].to(joints.dtype)
    cos, sin = torch.cos(angle)[:, None, None], torch.sin(angle)[:, None, None]
    turned = bone * cos + torch.cross(k.expand_as(bone), bone, dim=-1) * sin \
        + k * (k * bone).sum(dim=-1, keepdim=True) * (1.0 - cos)
    x[:, :, j["head"]] = x[:, :, j["neck"]] + turned
    for side in ("l_hip", "r_hip"):
        x[:, :, j[side]] = root + per_sample(draws["hip_width"]) * (joints[:, :, j[side]] - root)
    for side in ("l_shoulder", "r_shoulder"):
        x[:, :, j[side]] = neck + per_sample(draws["shoulder_width"]) * (joints[:, :, j[side]] - neck)
    return x
