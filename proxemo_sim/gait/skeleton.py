"""The 16-joint skeleton shared by the gait generator, the datasets, the camera and ProxEmo.

Joint order and parents are fixed (REFERENCE section 3, the Emotion-Gait layout). Inside the
simulator joints are in metres with z up; the Emotion-Gait files use y up (see ``gait.dataset``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

EMOTIONS: tuple[str, ...] = ("happy", "sad", "angry", "neutral")
"""Canonical emotion order: the order of the paper's comfort constants. Label i means EMOTIONS[i]."""

JOINT_NAMES: tuple[str, ...] = (
    "root", "spine", "neck", "head",
    "l_shoulder", "l_elbow", "l_hand",
    "r_shoulder", "r_elbow", "r_hand",
    "l_hip", "l_knee", "l_foot",
    "r_hip", "r_knee", "r_foot",
)
PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 2, 4, 5, 2, 7, 8, 0, 10, 11, 0, 13, 14)
N_JOINTS = len(JOINT_NAMES)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

BONES: tuple[tuple[int, int], ...] = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)
"""(parent, child) joint index pairs, 15 bones, in child order."""

# ---------------------------------------------------------------------------------------------
# Body sizes
# ---------------------------------------------------------------------------------------------
# Segment lengths as fractions of stature H, from the anthropometric figure of Drillis & Contini
# (1966, "Body segment parameters", NYU Tech. Rep. 1166-03) as reproduced by Winter (2009,
# "Biomechanics and Motor Control of Human Movement", 4th ed., fig. 4.1):
#   ankle height 0.039 H, knee 0.285 H, hip (greater trochanter) 0.530 H, shoulder 0.818 H,
#   chin 0.870 H, eye 0.936 H, upper arm 0.186 H, forearm 0.146 H, foot length 0.152 H,
#   shoulder breadth 0.259 H, hip breadth 0.191 H.
# Joint-centre widths are narrower than the outer breadths: hip joint centres sit about 0.10 H
# apart (Harrington et al. 2007, J Biomech 40:595, regression on pelvic width gives ~0.17-0.19 m
# in adults) and shoulder joint centres about 0.20 H apart (biacromial breadth minus the deltoids).
# Our joints: "foot" is the ankle, "hand" the wrist, "neck" the base of the neck (C7), "head" the
# head's pivot at the skull base (as in the CMU skeletons, whose neck -> head bone is about 0.12 of
# the leg length), "spine" the thoracolumbar junction midway up the trunk.
_RATIOS: dict[str, float] = {
    "ankle_height": 0.039,
    "shin": 0.246,            # knee 0.285 - ankle 0.039
    "thigh": 0.245,           # hip 0.530 - knee 0.285
    "pelvis_height": 0.020,   # root (pelvis centre) above the hip joint centres
    "lower_trunk": 0.150,     # root 0.550 -> spine 0.700
    "upper_trunk": 0.130,     # spine 0.700 -> neck 0.830
    "neck_head": 0.060,       # neck 0.830 -> head joint (skull base) 0.890
    "head_top": 0.110,        # head joint -> vertex (1.000)
    "hip_half_width": 0.050,
    "shoulder_half_width": 0.100,
    "shoulder_drop": 0.012,   # shoulder joint 0.818 below the neck joint 0.830
    "upper_arm": 0.186,
    "forearm": 0.146,
    "foot_length": 0.152,
}
_VERTICAL = ("ankle_height", "shin", "thigh", "pelvis_height", "lower_trunk", "upper_trunk",
             "neck_head", "head_top")
PROPORTION_CV = 0.03
"""Coefficient of variation of each segment ratio between people (a few percent in adult samples)."""
HEIGHT_RANGE = (1.50, 1.95)
"""Statures that ``sample_body`` draws from, metres."""

LIMB_RADII: np.ndarray = np.array([
    0.120,  # root -> spine: lower trunk
    0.130,  # spine -> neck: chest
    0.050,  # neck -> head: neck
    0.055,  # neck -> l_shoulder
    0.045,  # l upper arm
    0.040,  # l forearm
    0.055,  # neck -> r_shoulder
    0.045,  # r upper arm
    0.040,  # r forearm
    0.090,  # root -> l_hip: pelvis
    0.070,  # l thigh
    0.050,  # l shin
    0.090,  # root -> r_hip
    0.070,  # r thigh
    0.050,  # r shin
])
"""Capsule radius of each bone (BONES order), metres, for a 1.75 m adult; see ``limb_radii``."""
HEAD_RADIUS = 0.055
"""Head sphere radius as a fraction of stature (0.096 m at 1.75 m)."""
HEAD_CENTER_OFFSET = 0.050
"""The head sphere's centre lies this fraction of stature beyond the head joint along neck -> head
(the head joint is the skull base; centre at ~0.94 H, top at ~1.0 H when upright)."""
REFERENCE_HEIGHT = 1.75


@dataclass(frozen=True)
class BodyShape:
    """One person's segment lengths in metres (see ``_RATIOS`` for what each one spans)."""

    height: float
    ankle_height: float
    shin: float
    thigh: float
    pelvis_height: float
    lower_trunk: float
    upper_trunk: float
    neck_head: float
    hip_half_width: float
    shoulder_half_width: float
    shoulder_drop: float
    upper_arm: float
    forearm: float
    foot_length: float

    @property
    def leg_length(self) -> float:
        """Hip joint to ankle with a straight knee."""
        return self.thigh + self.shin

    @property
    def hip_height(self) -> float:
        """Hip joint centre above the floor when standing."""
        return self.ankle_height + self.shin + self.thigh

    @property
    def head_radius(self) -> float:
        return HEAD_RADIUS * self.height

    @property
    def head_center_offset(self) -> float:
        return HEAD_CENTER_OFFSET * self.height

    def bone_lengths(self) -> np.ndarray:
        """(15,) bone lengths in BONES order."""
        shoulder = float(np.hypot(self.shoulder_half_width, self.shoulder_drop))
        hip = float(np.hypot(self.hip_half_width, self.pelvis_height))
        return np.array([
            self.lower_trunk, self.upper_trunk, self.neck_head,
            shoulder, self.upper_arm, self.forearm,
            shoulder, self.upper_arm, self.forearm,
            hip, self.thigh, self.shin,
            hip, self.thigh, self.shin,
        ])

    def limb_radii(self) -> np.ndarray:
        """``LIMB_RADII`` scaled to this person's stature."""
        return LIMB_RADII * (self.height / REFERENCE_HEIGHT)

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` limited to [lo, hi] as a float: np.clip's value, without its cost on scalars (~4 us)."""
    return min(max(float(x), lo), hi)


def body_from_height(height: float, ratios: dict[str, float] | None = None) -> BodyShape:
    """A body of stature ``height`` with the given (default: average) segment ratios.

    The vertical ratios are rescaled to sum to one, so the vertex is exactly at ``height``.
    """
    if not np.isfinite(height) or not HEIGHT_RANGE[0] - 0.2 <= height <= HEIGHT_RANGE[1] + 0.2:
        raise ValueError(f"height must be a finite stature in metres (about 1.3-2.15), got {height!r}")
    r = dict(_RATIOS if ratios is None else ratios)
    total = sum(r[k] for k in _VERTICAL)
    for k in _VERTICAL:
        r[k] /= total
    del r["head_top"]
    return BodyShape(height=float(height), **{k: float(v * height) for k, v in r.items()})


def sample_body(rng: np.random.Generator, height: float | None = None) -> BodyShape:
    """Draw one adult: stature from a 50/50 mix of male N(1.76, 0.07) and female N(1.63, 0.065)
    statures (adult European-descent samples; clipped to ``HEIGHT_RANGE``) unless ``height`` is
    given, and every segment ratio varied independently by ``PROPORTION_CV``."""
    if height is None:
        male = rng.random() < 0.5
        height = clamp(rng.normal(1.76, 0.07) if male else rng.normal(1.63, 0.065), *HEIGHT_RANGE)
    noise = rng.normal(0.0, PROPORTION_CV, size=len(_RATIOS))
    ratios = {k: v * (1.0 + clamp(e, -2.5 * PROPORTION_CV, 2.5 * PROPORTION_CV))
              for (k, v), e in zip(_RATIOS.items(), noise, strict=True)}
    return body_from_height(height, ratios)


def standing_pose(body: BodyShape) -> np.ndarray:
    """(16, 3) quiet standing, z up, facing +x (left is +y), feet on the floor below the hips,
    arms hanging with a slight abduction; the root is above the origin."""
    b = body
    hip_z = b.hip_height
    root_z = hip_z + b.pelvis_height
    pose = np.zeros((N_JOINTS, 3))
    pose[0] = (0.0, 0.0, root_z)
    pose[1] = pose[0] + (0.0, 0.0, b.lower_trunk)
    pose[2] = pose[1] + (0.0, 0.0, b.upper_trunk)
    pose[3] = pose[2] + (0.0, 0.0, b.neck_head)
    abd = np.radians(ARM_ABDUCTION_DEG)
    elbow = np.radians(STANDING_ELBOW_DEG)
    for side, (sh, el, ha) in ((1.0, (4, 5, 6)), (-1.0, (7, 8, 9))):
        pose[sh] = pose[2] + (0.0, side * b.shoulder_half_width, -b.shoulder_drop)
        pose[el] = pose[sh] + b.upper_arm * np.array([0.0, side * np.sin(abd), -np.cos(abd)])
        pose[ha] = pose[el] + b.forearm * np.array(
            [np.sin(elbow) * np.cos(abd), side * np.sin(abd), -np.cos(elbow) * np.cos(abd)])
    for side, (hp, kn, ft) in ((1.0, (10, 11, 12)), (-1.0, (13, 14, 15))):
        pose[hp] = (0.0, side * b.hip_half_width, hip_z)
        pose[kn] = pose[hp] - (0.0, 0.0, b.thigh)
        pose[ft] = pose[kn] - (0.0, 0.0, b.shin)
    return pose


ARM_ABDUCTION_DEG = 6.0
"""Arms hang slightly away from the body so the hands clear the hips."""
STANDING_ELBOW_DEG = 10.0
