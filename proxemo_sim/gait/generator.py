"""Phase-driven emotional walking for the 16-joint skeleton (z up, metres).

How a pose is made
------------------
A gait cycle runs from left heel strike (phase 0) to the next one; the right foot is half a cycle
later. The phase advances with the distance walked divided by the current stride length, so feet
stay planted whatever speed the crowd model gives the root. Each foot is either

* in stance: its ankle stays on the floor where it landed; late in stance, when the hip has moved
  too far ahead for the leg to reach, the heel rises and the ankle rolls about the ball of the foot
  (the forefoot rocker), which is what lets a real trailing leg stay on the ground; or
* in swing: the ankle moves, relative to the moving root, from where it lifted off to where it will
  land (half a step ahead of the hip along the body's heading, less if the leg could not reach, and
  half the step width to the side), with a minimum-jerk profile and a clearance bump early in swing.

The pelvis rides at a height set by the stance knee flexion, bounces twice per cycle (lowest in
double support; amplitude a fraction of the inverted-pendulum drop step^2 / 8L, so it grows with
step length), sways toward the stance foot, rotates about the vertical and tilts (obliquity). Legs
are solved by analytic two-link inverse kinematics from the hip to the ankle, knee forward; trunk,
head and arms are posed by forward kinematics from joint angles (trunk pitch, counter-rotation of
the thorax, head pitch, shoulder flexion swinging opposite the legs, elbow flexion). Every bone is a
fixed-length vector, so bone lengths are exact by construction. The body turns toward the velocity
with a 0.2 s time constant and the pattern adapts to the speed smoothed over 0.25 s, so sudden
commands give no jumps; below 0.4 m/s it blends into standing, and a walker that stops keeps
stepping until both feet are under the hips. Above about 2.2 m/s (running speeds) the legs can no
longer reach the feet and stance feet start to slide.

Emotion
-------
A person has a neutral style (``sample_style``); an emotion changes it through the cues reported
in the literature (REFERENCE section 5), each as a distribution, so classes overlap:

============== ====================== ====================== ====================== =========
cue            happy                  sad                    angry                  neutral
============== ====================== ====================== ====================== =========
speed x        1.10 +- 0.08           0.78 +- 0.08           1.18 +- 0.09           1 +- 0.04
walk ratio x   1.03 +- 0.04           0.98 +- 0.04           0.96 +- 0.04           1 +- 0.02
arm swing x    1.15 +- 0.12           0.75 +- 0.12           1.15 +- 0.12           1 +- 0.08
elbow +deg     2 +- 4                 -3 +- 4                10 +- 5                0 +- 3
trunk +deg     -2 +- 2                4 +- 3                 1 +- 2.5               0 +- 1.5
head +deg      -3 +- 3                10 +- 6                0 +- 4                 0 +- 2.5
jitter x       0.85 +- 0.15           1.5 +- 0.3             1.1 +- 0.2             1 +- 0.1
stomp +        0                      0                      0.35 +- 0.2            0
============== ====================== ====================== ====================== =========

(multipliers x or additions + of the person's neutral value; trunk and head angles are forward /
downward flexion.) The directions are those of REFERENCE section 5 and its sources (Montepare et
al. 1987, J Nonverbal Behav 11:33; Roether et al. 2009, J Vision 9(6):15; Gross, Crane &
Fredrickson 2012, Hum Mov Sci 31:202; Halovic & Kroos 2018, Hum Mov Sci 57:478; Kang & Gross 2016):
speed angry > happy > neutral > sad; longer strides for happy and angry, shorter for sad; cadence
highest for angry; larger arm swing for happy and angry, smaller for sad; more flexed elbows in
anger, and a heavy-footed, stomping gait (``stomp``: the swinging foot comes down with vertical
speed instead of settling); upright trunk and raised head for happy, flexed neck and thorax with the head down for sad;
sad the least smooth. Cadence and stride follow from speed through the person's walk ratio (step
length / step rate, nearly constant across speeds: Sekiya & Nagasaki 1998, Gait Posture 7:225);
the small walk-ratio changes above are our way to give angry the highest cadence and happy the
longer step. Arm swing grows with speed ((v / v_neutral)^0.8) and the emotion multiplies it on
top, since only part of the effect is speed; the posture terms are independent of speed, as
reported. Smoothness is a band-limited irregularity (``jitter``: three sinusoids of 1-4 Hz per
channel) on trunk, head and arm angles, largest for sad. The magnitudes are our choices, sized to
the reported effects and wide enough that classes overlap. Vertical bounce, lateral sway, pelvis
rotation and obliquity have no emotion term: they change only through speed and step length, as in
normal gait, so no emotion carries an offset nobody observed.

Neutral style (per person; the CMU figures are those of docs/gaits.md): preferred speed
N(1.30, 0.14) m/s times sqrt(leg / 0.86 m) (Bohannon 1997, Age Ageing 26:15: 1.27-1.46;
Moussaid 2009: 1.29 +- 0.19); walk ratio 0.00365 H +- 8% m per step/min (about 0.0064 at 1.75 m,
so ~1.8 steps/s at 1.3 m/s); stance 60% of the cycle at the preferred speed, less when faster
(Perry & Burnfield 2010, Gait Analysis, 2nd ed.); shoulder swing amplitude N(15, 4) deg (total arc
~30 deg, REFERENCE section 5); elbow flexion N(35, 8) deg (CMU walks: 24-48 deg); trunk pitch
N(0.5, 1.5) deg and head pitch N(4, 6) deg (CMU: -1 to 3 and -11 to 17 deg); pelvis rotation
N(5, 1.5) and obliquity N(4, 1.2) deg (Perry & Burnfield); thorax counter-rotation N(4, 1.5) deg;
stance knee flexion N(16, 3) deg at midstance (at least 12, so the stance leg is within reach; CMU
minimum knee flexion: 0-22 deg, mean 11) and 40 deg at toe-off (Perry & Burnfield); bounce gain
N(0.33, 0.06) of the inverted-pendulum drop (about 2 cm of root travel at 1.3 m/s; CMU: 1.5-2.7
cm); sway N(0.036, 0.008) m (CMU: 2.5-4.8 cm); step width N(0.10, 0.02) m and swing clearance
N(0.15, 0.02) m, both times H / 1.75 (the clearance sets the early-swing knee peak,
CMU: 73-84 deg); stomp N(0.15, 0.1).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .skeleton import ARM_ABDUCTION_DEG, EMOTIONS, N_JOINTS, BodyShape, sample_body

TWO_PI = 2.0 * np.pi
HEADING_TAU = 0.2
"""s: time constant with which the body turns toward the velocity direction."""
SPEED_TAU = 0.25
"""s: time constant of the speed the gait adapts to (stride, swing amplitudes, standing blend)."""
WALK_SPEED_FULL = 0.4
"""m/s: at and above this (smoothed) speed the full walking pattern is used; below it blends to standing."""
MIN_SPEED = 0.05
"""m/s: below this the velocity is treated as zero (heading is held)."""
FINISH_STEP_RATE = 0.7
"""cycles/s: a walker who stops keeps stepping at this rate until both feet are down under the hips."""
SETTLED_DISTANCE = 0.05
"""m: a stopped walker's foot this close to its place under the hip needs no further step."""
REACH = 0.995
"""Fraction of the straight leg the IK may use; beyond it the heel rises (stance) or the foot falls short."""
MAX_HEEL_RISE = np.radians(75.0)
TYPICAL_TOE_OFF_HEEL_RISE = np.radians(40.0)
"""Only used to start a walker whose foot is in the air."""
PRESWING = 0.12
"""Fraction of the cycle before toe-off in which the knee flexes toward ``KNEE_TOE_OFF``."""
KNEE_TOE_OFF = 40.0
"""deg, knee flexion at toe-off (Perry & Burnfield 2010: about 40 deg)."""
FRONT_FRACTION = 0.5
"""Wanted ankle position at heel strike, ahead of the root, as a fraction of the step length."""
FOOT_OFFSETS = np.array([0.0, 0.5])
"""Phase of each foot's heel strike (left, right)."""
STANDING_PHASE = 0.02
"""A phase in double support, where a pedestrian placed standing starts."""
BALL_FRACTION = 0.53
"""Ankle-to-ball distance / foot length (ankle ~0.2, metatarsal heads ~0.73 of the way from the heel)."""

# Rows of the forward-kinematics bones (see CrowdGait._bone_templates): each row is one bone.
FK_SPINE, FK_NECK, FK_HEAD, FK_SHOULDER, FK_UPPER_ARM, FK_FOREARM, FK_HIP = 0, 1, 2, 3, 5, 7, 9
N_FK = 11
# Basis signals from which all angles are combined: constant, w cos(ph), w sin(ph), w cos(2 ph),
# 4 noise channels, arm amplitude x cos(ph) and x sin(ph), heading.
B_ONE, B_COS, B_SIN, B_COS2, B_NOISE, B_ARM_COS, B_ARM_SIN, B_HEADING = 0, 1, 2, 3, 4, 8, 9, 10
N_BASIS = 11
_TRIG_MULT = np.array([1.0, 1.0, 2.0, 2.0])[:, None]
_TRIG_SHIFT = np.array([0.0, -0.5 * np.pi, 0.0, -0.2 * np.pi])[:, None]
ARM_LAG = 0.05 * TWO_PI
"""Arm swing lags the opposite leg by 5% of the cycle."""
ELBOW_SWING = 0.5
"""The elbow flexes by half the shoulder swing, more when the arm is forward."""
TRUNK_PITCH_OSCILLATION = 1.0
"""deg, trunk pitch oscillation twice per cycle."""


@dataclass(frozen=True)
class GaitStyle:
    """A person's neutral way of walking (see the module docstring for the distributions)."""

    speed: float            # m/s
    walk_ratio: float       # step length (m) / step rate (steps/min)
    duty: float             # stance fraction of the cycle at the preferred speed
    arm_swing: float        # deg, shoulder flexion amplitude
    elbow_flexion: float    # deg, mean
    trunk_pitch: float      # deg forward
    head_pitch: float       # deg down, relative to the trunk
    jitter: float           # deg, SD of the irregularity on trunk, head and arm angles
    knee_midstance: float   # deg
    bounce_gain: float      # fraction of the inverted-pendulum drop
    sway: float             # m, lateral pelvis amplitude at 1.3 m/s
    pelvis_rotation: float  # deg amplitude
    pelvis_obliquity: float  # deg amplitude
    thorax_rotation: float  # deg amplitude
    step_width: float       # m between the ankle lines
    clearance: float        # m, ankle lift in swing above the line from lift-off to touchdown
    stomp: float            # 0..1: 0 sets the foot down softly, 1 comes down with speed (heavy-footed)


def sample_style(rng: np.random.Generator, body: BodyShape | None = None) -> GaitStyle:
    """Draw one person's neutral style (sizes scale with ``body``; a random body if None)."""
    body = sample_body(rng) if body is None else body
    h = body.height / 1.75

    def n(mean: float, sd: float, lo: float, hi: float) -> float:
        return float(np.clip(rng.normal(mean, sd), lo, hi))

    return GaitStyle(
        speed=n(1.30, 0.14, 0.95, 1.70) * float(np.sqrt(body.leg_length / 0.86)),
        walk_ratio=body.height * n(0.00365, 0.0003, 0.0029, 0.0044),
        duty=n(0.60, 0.01, 0.57, 0.63),
        arm_swing=n(15.0, 4.0, 5.0, 27.0),
        elbow_flexion=n(35.0, 8.0, 15.0, 60.0),
        trunk_pitch=n(0.5, 1.5, -3.0, 5.0),
        head_pitch=n(4.0, 6.0, -12.0, 20.0),
        jitter=n(0.8, 0.2, 0.3, 1.5),
        knee_midstance=n(16.0, 3.0, 12.0, 24.0),
        bounce_gain=n(0.33, 0.06, 0.2, 0.5),
        sway=n(0.036, 0.008, 0.018, 0.055),
        pelvis_rotation=n(5.0, 1.5, 2.0, 9.0),
        pelvis_obliquity=n(4.0, 1.2, 1.5, 7.0),
        thorax_rotation=n(4.0, 1.5, 1.0, 8.0),
        step_width=h * n(0.10, 0.02, 0.05, 0.15),
        clearance=h * n(0.15, 0.02, 0.10, 0.20),
        stomp=n(0.15, 0.1, 0.0, 1.0),
    )


# Emotion effects: (mean, sd) of a multiplier ("x") or an addition in degrees ("+").
EMOTION_EFFECTS: dict[str, dict[str, tuple[float, float]]] = {
    "happy": {"speed": (1.10, 0.08), "walk_ratio": (1.03, 0.04), "arm_swing": (1.15, 0.12),
              "elbow_flexion": (2.0, 4.0), "trunk_pitch": (-2.0, 2.0), "head_pitch": (-3.0, 3.0),
              "jitter": (0.85, 0.15)},
    "sad": {"speed": (0.78, 0.08), "walk_ratio": (0.98, 0.04), "arm_swing": (0.75, 0.12),
            "elbow_flexion": (-3.0, 4.0), "trunk_pitch": (4.0, 3.0), "head_pitch": (10.0, 6.0),
            "jitter": (1.5, 0.3)},
    "angry": {"speed": (1.18, 0.09), "walk_ratio": (0.96, 0.04), "arm_swing": (1.15, 0.12),
              "elbow_flexion": (10.0, 5.0), "trunk_pitch": (1.0, 2.5), "head_pitch": (0.0, 4.0),
              "jitter": (1.1, 0.2), "stomp": (0.35, 0.2)},
    "neutral": {"speed": (1.0, 0.04), "walk_ratio": (1.0, 0.02), "arm_swing": (1.0, 0.08),
                "elbow_flexion": (0.0, 3.0), "trunk_pitch": (0.0, 1.5), "head_pitch": (0.0, 2.5),
                "jitter": (1.0, 0.1)},
}
MULTIPLIED = ("speed", "walk_ratio", "arm_swing", "jitter")
ARM_SPEED_EXPONENT = 0.8
"""Arm swing amplitude grows with walking speed as (v / v_ref)^0.8."""


@dataclass(frozen=True)
class GaitParams:
    """One person walking with one emotion: the style after the emotion's changes."""

    emotion: str
    speed: float            # preferred walking speed, m/s
    cadence: float          # steps/s at that speed
    stride_length: float    # m (two steps) at that speed
    walk_ratio: float
    duty: float
    arm_swing: float        # deg at ``speed``
    elbow_flexion: float
    trunk_pitch: float
    head_pitch: float
    jitter: float
    knee_midstance: float
    bounce_gain: float
    sway: float
    pelvis_rotation: float
    pelvis_obliquity: float
    thorax_rotation: float
    step_width: float
    clearance: float
    stomp: float

    def to_dict(self) -> dict:
        return {k: (v if isinstance(v, str) else float(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> GaitParams:
        names = {f.name for f in fields(cls)}
        missing = names - set(data)
        if missing:
            raise ValueError(f"gait parameters lack {sorted(missing)}")
        _check_emotion(data["emotion"])
        values = {k: data[k] if k == "emotion" else float(data[k]) for k in names}
        bad = [k for k, v in values.items() if k != "emotion" and not math.isfinite(v)]
        if bad:
            raise ValueError(f"gait parameters {bad} are not finite numbers")
        return cls(**values)


def _check_emotion(emotion: str) -> None:
    if emotion not in EMOTIONS:
        raise ValueError(f"unknown emotion {emotion!r}; expected one of {EMOTIONS}")


def apply_emotion(style: GaitStyle, emotion: str, rng: np.random.Generator) -> GaitParams:
    """``style`` walked with ``emotion``: each cue drawn from that emotion's distribution."""
    _check_emotion(emotion)
    values = asdict(style)
    speed0 = values["speed"]
    for name, (mean, sd) in EMOTION_EFFECTS[emotion].items():
        effect = rng.normal(mean, sd)
        if name in MULTIPLIED:
            values[name] *= max(effect, 0.3)
        else:
            values[name] += effect
    values["speed"] = float(np.clip(values["speed"], 0.5, 2.3))
    speed_gain = (values["speed"] / speed0) ** ARM_SPEED_EXPONENT
    values["arm_swing"] = float(np.clip(values["arm_swing"] * speed_gain, 2.0, 40.0))
    values["elbow_flexion"] = float(np.clip(values["elbow_flexion"], 0.0, 70.0))
    values["jitter"] = float(np.clip(values["jitter"], 0.1, 4.0))
    values["stomp"] = float(np.clip(values["stomp"], 0.0, 1.0))
    step = np.sqrt(60.0 * values["walk_ratio"] * values["speed"])
    return GaitParams(emotion=emotion, cadence=float(values["speed"] / step), stride_length=float(2 * step),
                      **values)


def sample_gait_params(emotion: str, rng: np.random.Generator, body: BodyShape | None = None,
                       style: GaitStyle | None = None) -> GaitParams:
    """A random person's ``emotion`` gait; pass ``style`` to show one person in several emotions."""
    _check_emotion(emotion)
    style = sample_style(rng, body) if style is None else style
    return apply_emotion(style, emotion, rng)


def with_speed(params: GaitParams, speed: float) -> GaitParams:
    """The same person walking at another preferred speed (cadence and stride by the walk ratio)."""
    step = np.sqrt(60.0 * params.walk_ratio * speed)
    return replace(params, speed=float(speed), cadence=float(speed / step), stride_length=float(2 * step))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.minimum(np.maximum(x, 0.0), 1.0)  # np.clip costs ten times more on small arrays
    return x * x * (3.0 - 2.0 * x)


def _lift_bump(s: np.ndarray, exponent: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Swing clearance profile ``scale * s * (1 - s)^exponent``: 0 at lift-off, peak 1 early in the
    swing (where real gait has its peak knee flexion), 0 at touchdown; with ``exponent`` 2 the foot
    arrives with zero vertical speed, with 1 it comes down with speed (a stomp)."""
    return scale * s * (1.0 - s) ** exponent


def _bump_scale(exponent: np.ndarray) -> np.ndarray:
    """Makes the peak of s (1 - s)^q, at s = 1 / (1 + q), equal to 1."""
    peak = 1.0 / (1.0 + exponent)
    return 1.0 / (peak * (1.0 - peak) ** exponent)


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class CrowdGait:
    """Animates N pedestrians at once; the crowd model (someone else's) moves their roots.

    Every step is one vectorised pass over all N: per-person constants are precomputed arrays, the
    state is kept as (..., N) arrays (left/right foot first, components first), the joints are built
    as (3, 16, N) and returned as an (N, 16, 3) view. ``phase`` (N,) is the gait phase
    (0 = left heel strike) and ``stance`` (N, 2) tells which feet (left, right) are on the floor.
    """

    N_NOISE = 3  # sinusoids per irregularity channel
    NOISE_CHANNELS = 4  # trunk, head, left arm, right arm

    def __init__(self, bodies: list[BodyShape], params: list[GaitParams], rng: np.random.Generator):
        if len(bodies) != len(params) or not bodies:
            raise ValueError(f"need as many bodies as gait params (and at least one), got {len(bodies)} "
                             f"bodies and {len(params)} params")
        self.n = n = len(bodies)
        self.rng = rng

        def col(objs: list, name: str) -> np.ndarray:
            return np.array([getattr(o, name) for o in objs], dtype=float)

        b = {f.name: col(bodies, f.name) for f in fields(BodyShape)}
        p = {f.name: col(params, f.name) for f in fields(GaitParams) if f.name != "emotion"}
        for name, values in (*b.items(), *p.items()):
            if not np.all(np.isfinite(values)):
                raise ValueError(f"body or gait parameter {name!r} is not finite for some pedestrian")
        if np.any(p["speed"] <= 0) or np.any(p["walk_ratio"] <= 0) or np.any(b["height"] <= 0):
            raise ValueError("gait speed, walk ratio and body height must be positive")
        self.body, self.params = b, p
        deg = np.radians
        self.thigh, self.shin = b["thigh"], b["shin"]
        self.leg = self.thigh + self.shin
        self.ankle_h = b["ankle_height"]
        self.ball_dx = BALL_FRACTION * b["foot_length"]
        self.ball_r = np.hypot(self.ball_dx, self.ankle_h)
        self.ball_a0 = np.arctan2(self.ankle_h, self.ball_dx)
        self.hip_mid = self.ankle_h + self._hip_to_ankle(deg(p["knee_midstance"]))
        self.leg_toe_off = self._hip_to_ankle(deg(KNEE_TOE_OFF))
        self.hip_stand = self.ankle_h + self._hip_to_ankle(deg(3.0))
        self.foot_lat = p["step_width"] / 2.0
        self.hip_lat = b["hip_half_width"]
        self.speed_ref = p["speed"]
        self.side = np.array([1.0, -1.0])[:, None]  # left, right: +y is left
        # Constants of the per-step formulas, folded once.
        self._stride_k = 240.0 * p["walk_ratio"]  # stride = sqrt(240 W v)
        self._duty_k = p["duty"] + 0.05 * self.speed_ref
        self._bounce_k = p["bounce_gain"] / (32.0 * self.leg)  # bounce = k * stride^2 * w
        self._reach2 = (REACH * self.leg) ** 2 - (self.hip_lat - self.foot_lat) ** 2
        self._reach_full = REACH * self.leg
        self._two_r = 2.0 * self.ball_r
        self._ik_lo = np.abs(self.thigh - self.shin) + 1e-3
        self._ik_hi = 0.9999 * self.leg
        self._ik_ab = self.thigh**2 - self.shin**2
        self._arm_k = deg(p["arm_swing"]) / self.speed_ref**ARM_SPEED_EXPONENT
        self._jitter_k = deg(p["jitter"]) / np.sqrt(0.5 * self.N_NOISE)
        self._sway_k = p["sway"] * np.sqrt(1.3)  # sway grows at low speed as sqrt(1.3 / v), within bounds
        self._bump_q = 2.0 - p["stomp"]
        self._bump_k = _bump_scale(self._bump_q)
        self._sway_lo, self._sway_hi = 0.7 * p["sway"], 1.6 * p["sway"]
        self._hip_base = self.hip_stand + b["pelvis_height"]
        self._hip_gain = self.hip_mid - self.hip_stand
        shape = (self.NOISE_CHANNELS, self.N_NOISE, n)
        self._noise_freq = TWO_PI * rng.uniform(1.0, 4.0, size=shape)
        self._noise_phase = rng.uniform(0.0, TWO_PI, size=shape)
        self._coef = self._angle_coefficients(p)
        self._fk_a, self._fk_b, self._fk_c = self._bone_templates(b)
        self._basis = np.zeros((N_BASIS, n))
        self._basis[0] = 1.0
        self._knee_dir = np.zeros((3, 2, n))
        self.phase = np.zeros(n)

    def _hip_to_ankle(self, knee_flexion: float | np.ndarray) -> np.ndarray:
        """Hip-to-ankle distance with the knee flexed by ``knee_flexion`` rad."""
        a, b = self.thigh, self.shin
        return np.sqrt(a * a + b * b + 2.0 * a * b * np.cos(knee_flexion))

    @staticmethod
    def _angle_coefficients(p: dict[str, np.ndarray]) -> np.ndarray:
        """(22, N_BASIS, N): each FK bone's pitch-like angle (rows 0-10) and yaw (rows 11-21) as a
        linear combination of the per-step basis signals (see ``_BASIS``)."""
        n = len(p["speed"])
        deg = np.radians
        c = np.zeros((2 * N_FK, N_BASIS, n))
        cl, sl = np.cos(ARM_LAG), np.sin(ARM_LAG)
        trunk, head, elbow = deg(p["trunk_pitch"]), deg(p["head_pitch"]), deg(p["elbow_flexion"])
        for row in (FK_SPINE, FK_NECK, FK_HEAD, FK_SHOULDER, FK_SHOULDER + 1):
            c[row, B_ONE] = trunk
            c[row, B_COS2] = deg(TRUNK_PITCH_OSCILLATION)
            c[row, B_NOISE] = 1.0
        c[FK_HEAD, B_ONE] += head
        c[FK_HEAD, B_NOISE + 1] = 1.0
        for k, sign in ((0, -1.0), (1, 1.0)):  # left arm swings forward when the right leg does
            for row, gain, mean in ((FK_UPPER_ARM + k, 1.0, 0.0), (FK_FOREARM + k, 1.0 + ELBOW_SWING, elbow)):
                c[row, B_ONE] = mean
                c[row, B_NOISE + 2 + k] = 1.0
                c[row, B_ARM_COS] = sign * gain * cl
                c[row, B_ARM_SIN] = sign * gain * sl
        c[FK_HIP:FK_HIP + 2, B_SIN] = deg(p["pelvis_obliquity"])
        yaw = c[N_FK:]
        yaw[:, B_HEADING] = 1.0
        rot_p, rot_t = deg(p["pelvis_rotation"]), deg(p["thorax_rotation"])
        yaw[FK_SPINE, B_COS] = 0.5 * (rot_t - rot_p)
        for row in (FK_NECK, FK_SHOULDER, FK_SHOULDER + 1, FK_UPPER_ARM, FK_UPPER_ARM + 1, FK_FOREARM,
                    FK_FOREARM + 1):
            yaw[row, B_COS] = rot_t
        yaw[FK_HIP:FK_HIP + 2, B_COS] = -rot_p
        return c

    @staticmethod
    def _bone_templates(b: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(3, 11, N) vectors A, B, C with bone = Rz(yaw) (A sin(angle) + B cos(angle) + C)."""
        n = len(b["height"])
        a, bb, c = (np.zeros((3, N_FK, n)) for _ in range(3))
        for row, length in ((FK_SPINE, b["lower_trunk"]), (FK_NECK, b["upper_trunk"]), (FK_HEAD, b["neck_head"])):
            a[0, row], bb[2, row] = length, length
        ca, sa = np.cos(np.radians(ARM_ABDUCTION_DEG)), np.sin(np.radians(ARM_ABDUCTION_DEG))
        for k, side in ((0, 1.0), (1, -1.0)):
            a[0, FK_SHOULDER + k], bb[2, FK_SHOULDER + k] = -b["shoulder_drop"], -b["shoulder_drop"]
            c[1, FK_SHOULDER + k] = side * b["shoulder_half_width"]
            for row, length in ((FK_UPPER_ARM + k, b["upper_arm"]), (FK_FOREARM + k, b["forearm"])):
                a[0, row], bb[2, row], c[1, row] = length * ca, -length * ca, side * length * sa
            # hip joint: (0, side w, -h) rolled by the obliquity about the forward axis
            a[1, FK_HIP + k], a[2, FK_HIP + k] = b["pelvis_height"], side * b["hip_half_width"]
            bb[1, FK_HIP + k], bb[2, FK_HIP + k] = side * b["hip_half_width"], -b["pelvis_height"]
        return a, bb, c

    @property
    def stance(self) -> np.ndarray:
        return self._stance.T

    # --- per-step quantities -------------------------------------------------------------
    def _gait_scalars(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stride length, stance fraction and walking weight (0 standing .. 1 walking) at the speed."""
        stride = np.sqrt(self._stride_k * np.maximum(self.vs, 0.1))
        duty = np.minimum(np.maximum(self._duty_k - 0.05 * self.vs, 0.54), 0.68)
        walk_w = _smoothstep((self.vs - MIN_SPEED) * (1.0 / (WALK_SPEED_FULL - MIN_SPEED)))
        return stride, duty, walk_w

    def _lateral(self, walk_w: np.ndarray) -> np.ndarray:
        """(2, N) foot offsets from the root path: under the hips standing, half the step width walking."""
        return self.side * (self.hip_lat + (self.foot_lat - self.hip_lat) * walk_w)

    def _front_offset(self, stride: np.ndarray, bounce: np.ndarray, walk_w: np.ndarray) -> np.ndarray:
        """How far ahead of the root path a foot lands: part of a step, less if the leg cannot reach."""
        vertical = self.hip_mid - bounce - self.ankle_h
        reach = np.sqrt(np.maximum(self._reach2 - vertical * vertical, 0.0))
        return np.minimum((0.5 * FRONT_FRACTION) * stride, reach) * walk_w

    # --- state ---------------------------------------------------------------------------
    def reset(self, positions: np.ndarray, headings: np.ndarray, speeds: np.ndarray | None = None,
              phases: np.ndarray | None = None) -> np.ndarray:
        """Place the pedestrians at ground ``positions`` (N, 2) facing ``headings`` (N,) radians.

        ``speeds`` (N,) starts them already walking at that speed (default 0: standing);
        ``phases`` (N,) sets the gait phase (default: random for walkers, double support for
        standers). Returns the (N, 16, 3) pose.
        """
        n = self.n
        positions = _check_array("positions", positions, (n, 2))
        headings = _check_array("headings", headings, (n,))
        speeds = np.zeros(n) if speeds is None else _check_array("speeds", speeds, (n,))
        if np.any(speeds < 0):
            raise ValueError("speeds must be >= 0")
        if phases is None:
            phases = np.where(speeds > MIN_SPEED, self.rng.random(n), STANDING_PHASE)
        self.phase = np.mod(_check_array("phases", phases, (n,)), 1.0)
        self.pos = positions.copy()
        self.heading = headings.copy()
        self.vs = speeds.copy()
        self.t = np.zeros(n)
        stride, duty, walk_w = self._gait_scalars()
        bounce = self._bounce_k * stride * stride * walk_w
        ch, sh = np.cos(headings), np.sin(headings)
        local = np.mod(self.phase - FOOT_OFFSETS[:, None], 1.0)  # (2, N)
        self._stance = local < duty
        self._early = np.zeros((2, n), dtype=bool)  # feet lifted before their phase's toe-off
        # Each foot where it landed at its last heel strike, for a straight walk at this speed.
        d_front = self._front_offset(stride, bounce, walk_w)
        along = d_front - local * stride * walk_w
        lat_off = self._lateral(walk_w)
        px, py = positions[:, 0], positions[:, 1]
        self.planted = np.stack([px + along * ch - lat_off * sh, py + along * sh + lat_off * ch,
                                 np.broadcast_to(self.ankle_h, (2, n))])
        self.foot_dir = np.stack([np.broadcast_to(ch, (2, n)), np.broadcast_to(sh, (2, n))])
        self.ball = self.planted[:2] + self.ball_dx * self.foot_dir  # ball of each planted foot
        # Swinging feet lifted off at the end of their stance, relative to the root at that time
        # (the swing path is root-relative), with the heel raised about TYPICAL_TOE_OFF_HEEL_RISE.
        lift_along = np.where(self._stance, along, d_front - duty * stride * walk_w)
        self.lift_rel = np.stack([lift_along * ch - lat_off * sh, lift_along * sh + lat_off * ch])
        rise = self.ball_r * (np.sin(self.ball_a0 + TYPICAL_TOE_OFF_HEEL_RISE * walk_w) - np.sin(self.ball_a0))
        self.lift_z = np.where(self._stance, self.ankle_h, self.ankle_h + rise)
        return self._pose(positions, local, stride, duty, walk_w, bounce, ch, sh, events=False)

    def step(self, dt: float, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """Advance by ``dt`` s to ground root ``positions`` (N, 2) moving at ``velocities`` (N, 2) m/s;
        returns the (N, 16, 3) world joints."""
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        positions = np.asarray(positions, dtype=float)
        velocities = np.asarray(velocities, dtype=float)
        if positions.shape != (self.n, 2) or velocities.shape != (self.n, 2):
            raise ValueError(f"positions and velocities must have shape {(self.n, 2)}, got {positions.shape} "
                             f"and {velocities.shape}")
        if not math.isfinite(positions.sum() + velocities.sum()):
            raise ValueError("positions or velocities contain NaN or infinite values")
        px, py = positions[:, 0], positions[:, 1]
        vx, vy = velocities[:, 0], velocities[:, 1]
        dist = np.hypot(px - self.pos[:, 0], py - self.pos[:, 1])
        self.pos = positions.copy()
        speed = np.hypot(vx, vy)
        self.vs += (speed - self.vs) * (1.0 - math.exp(-dt / SPEED_TAU))
        # Turn toward the velocity direction (held when not moving).
        turn = np.mod(np.arctan2(vy, vx) - self.heading + np.pi, TWO_PI) - np.pi
        turn *= speed > MIN_SPEED
        self.heading += turn * (1.0 - math.exp(-dt / HEADING_TAU))
        self.t += dt
        stride, duty, walk_w = self._gait_scalars()
        bounce = self._bounce_k * stride * stride * walk_w
        ch, sh = np.cos(self.heading), np.sin(self.heading)
        advance = dist / stride
        if np.count_nonzero(walk_w < 1.0):  # (count_nonzero: the cheapest test on small arrays)
            # A walker who slows down keeps stepping until both feet are down beside each other.
            lat_off = self._lateral(walk_w)
            off_x = self.planted[0] - (px - lat_off * sh)
            off_y = self.planted[1] - (py + lat_off * ch)
            off_home = (off_x * off_x + off_y * off_y > SETTLED_DISTANCE**2).any(axis=0)
            unsettled = ~self._stance.all(axis=0) | off_home
            advance = np.maximum(advance, unsettled * (1.0 - walk_w) * (FINISH_STEP_RATE * dt))
        self.phase = np.mod(self.phase + advance, 1.0)
        local = np.mod(self.phase - FOOT_OFFSETS[:, None], 1.0)
        return self._pose(positions, local, stride, duty, walk_w, bounce, ch, sh, events=True)

    # --- posing ----------------------------------------------------------------------------
    def _pose(self, positions: np.ndarray, local: np.ndarray, stride: np.ndarray, duty: np.ndarray,
              walk_w: np.ndarray, bounce: np.ndarray, ch: np.ndarray, sh: np.ndarray,
              events: bool) -> np.ndarray:
        n = self.n
        px, py = positions[:, 0], positions[:, 1]
        # Feet: touchdown point relative to the root path; foot events; swing paths.
        d_front = self._front_offset(stride, bounce, walk_w)
        lat_off = self._lateral(walk_w)
        land_x = d_front * ch - lat_off * sh  # (2, N)
        land_y = d_front * sh + lat_off * ch
        stance = local < duty
        if events:
            self._early &= stance
            stance &= ~self._early
            landed = stance & ~self._stance
            if np.count_nonzero(landed):
                np.copyto(self.planted[0], px + land_x, where=landed)
                np.copyto(self.planted[1], py + land_y, where=landed)
                np.copyto(self.foot_dir[0], ch, where=landed)
                np.copyto(self.foot_dir[1], sh, where=landed)
                np.copyto(self.ball, self.planted[:2] + self.ball_dx * self.foot_dir, where=landed)
            lifted = self._stance & ~stance
            if np.count_nonzero(lifted):
                np.copyto(self.lift_rel[0], self._ankles[0] - px, where=lifted)
                np.copyto(self.lift_rel[1], self._ankles[1] - py, where=lifted)
                np.copyto(self.lift_z, self._ankles[2], where=lifted)
            self._stance = stance
        s = np.minimum(np.maximum((local - duty) / (1.0 - duty), 0.0), 1.0)
        e = _min_jerk(s)
        swing_z = (self.lift_z + (self.ankle_h - self.lift_z) * e
                   + self.params["clearance"] * (0.3 + 0.7 * walk_w) * _lift_bump(s, self._bump_q, self._bump_k))
        # The basis signals of all trunk, arm and pelvis angles (see _angle_coefficients).
        ph = TWO_PI * self.phase
        basis = self._basis
        trig = np.cos(ph * _TRIG_MULT + _TRIG_SHIFT)  # cos, sin, cos 2ph, cos(2ph - bounce lag)
        np.multiply(trig[:3], walk_w, out=basis[B_COS:B_COS2 + 1])
        noise = np.sin(self._noise_freq * self.t + self._noise_phase).sum(axis=1)
        np.multiply(noise, self._jitter_k * (0.25 + 0.75 * walk_w), out=basis[B_NOISE:B_NOISE + 4])
        arm = self._arm_k * np.minimum(self.vs, 1.6 * self.speed_ref) ** ARM_SPEED_EXPONENT * walk_w
        np.multiply(trig[:2], arm, out=basis[B_ARM_COS:B_ARM_SIN + 1])
        basis[B_HEADING] = self.heading
        angles = (self._coef * basis).sum(axis=1)  # (22, N)
        sin_a, cos_a = np.sin(angles), np.cos(angles)
        local_bones = self._fk_a * sin_a[:N_FK] + self._fk_b * cos_a[:N_FK] + self._fk_c
        cy, sy = cos_a[N_FK:], sin_a[N_FK:]
        bones = np.empty_like(local_bones)
        bones[0] = local_bones[0] * cy - local_bones[1] * sy
        bones[1] = local_bones[0] * sy + local_bones[1] * cy
        bones[2] = local_bones[2]
        # Joints, built as (3, 16, N).
        joints = np.empty((3, N_JOINTS, n))
        sway = np.minimum(np.maximum(self._sway_k / np.sqrt(np.maximum(self.vs, 0.1)), self._sway_lo),
                          self._sway_hi) * (walk_w * trig[1])
        joints[0, 0] = px - sway * sh
        joints[1, 0] = py + sway * ch
        # The obliquity raises the stance-side hip: lower the root by as much, so that hip stays at its height.
        joints[2, 0] = (self._hip_base + self._hip_gain * walk_w - bounce * 0.5 * (1.0 + trig[3])
                        - self.hip_lat * np.abs(sin_a[FK_HIP]))
        np.add(joints[:, 0], bones[:, FK_SPINE], out=joints[:, 1])
        np.add(joints[:, 1], bones[:, FK_NECK], out=joints[:, 2])
        np.add(joints[:, 2], bones[:, FK_HEAD], out=joints[:, 3])
        arms = joints[:, 4:10].reshape(3, 2, 3, n)  # side, (shoulder, elbow, hand)
        np.add(joints[:, 2, None], bones[:, FK_SHOULDER:FK_SHOULDER + 2], out=arms[:, :, 0])
        np.add(arms[:, :, 0], bones[:, FK_UPPER_ARM:FK_UPPER_ARM + 2], out=arms[:, :, 1])
        np.add(arms[:, :, 1], bones[:, FK_FOREARM:FK_FOREARM + 2], out=arms[:, :, 2])
        legs = joints[:, 10:16].reshape(3, 2, 3, n)  # side, (hip, knee, ankle)
        hips = legs[:, :, 0]
        np.add(joints[:, 0, None], bones[:, FK_HIP:FK_HIP + 2], out=hips)
        # Ankles: planted (heel rising when out of reach) in stance, on the swing path otherwise.
        stance_ankles = self._stance_ankles(hips, local, duty, walk_w)
        if events:
            # A foot the leg cannot reach even with the heel fully raised leaves the floor now (an
            # early toe-off) instead of being dragged; it waits at the lift point until its swing.
            gap = stance_ankles - hips
            lost = stance & ((gap * gap).sum(axis=0) > self._ik_hi * self._ik_hi)
            if np.count_nonzero(lost):
                self._early |= lost
                stance = stance & ~lost
                self._stance = stance
                np.copyto(self.lift_rel[0], stance_ankles[0] - px, where=lost)
                np.copyto(self.lift_rel[1], stance_ankles[1] - py, where=lost)
                np.copyto(self.lift_z, stance_ankles[2], where=lost)
        target = np.empty((3, 2, n))
        target[0] = px + self.lift_rel[0] + (land_x - self.lift_rel[0]) * e
        target[1] = py + self.lift_rel[1] + (land_y - self.lift_rel[1]) * e
        target[2] = swing_z
        np.copyto(target, stance_ankles, where=stance)
        self._knee_dir[0] = cy[FK_HIP:FK_HIP + 2]
        self._knee_dir[1] = sy[FK_HIP:FK_HIP + 2]
        self._leg_ik(hips, target, legs[:, :, 1], legs[:, :, 2])
        self._ankles = legs[:, :, 2].copy()
        return joints.transpose(2, 1, 0)

    def _stance_ankles(self, hips: np.ndarray, local: np.ndarray, duty: np.ndarray,
                       walk_w: np.ndarray) -> np.ndarray:
        """(3, 2, N) planted ankles, rolled about the ball of the foot where the hip is out of reach.

        In pre-swing (the last ``PRESWING`` of stance) the usable reach shrinks to the leg length at
        the toe-off knee flexion, so the knee bends and the heel rises before the foot lifts.
        """
        ux, uy = self.foot_dir
        ball_x, ball_y = self.ball
        rel_x, rel_y, h_z = hips[0] - ball_x, hips[1] - ball_y, hips[2]
        h_u = rel_x * ux + rel_y * uy
        full = self._reach_full
        pre = _smoothstep((local - duty + PRESWING) * (1.0 / PRESWING))
        reach = full + (self.leg_toe_off - full) * (walk_w * pre)
        reach2 = reach * reach
        dx, dy, dz = hips[0] - self.planted[0], hips[1] - self.planted[1], h_z - self.planted[2]
        out_of_reach = dx * dx + dy * dy + dz * dz > reach2
        ankles = np.empty((3, 2, self.n))
        ankles[0], ankles[1], ankles[2] = self.planted
        if np.count_nonzero(out_of_reach):
            norm2 = rel_x * rel_x + rel_y * rel_y + h_z * h_z
            k = (reach2 - norm2 - self.ball_r * self.ball_r) / self._two_r
            ratio = np.minimum(np.maximum(k / np.hypot(h_u, h_z), -1.0), 1.0)
            theta = np.arccos(ratio) - np.arctan2(h_z, h_u) - self.ball_a0
            theta = np.minimum(np.maximum(theta, 0.0), MAX_HEEL_RISE) * out_of_reach
            g = self.ball_a0 + theta
            back = self.ball_r * np.cos(g)
            ankles[0] = ball_x - back * ux
            ankles[1] = ball_y - back * uy
            ankles[2] = self.ball_r * np.sin(g)
        return ankles

    def _leg_ik(self, hips: np.ndarray, target: np.ndarray, knees: np.ndarray, ankles: np.ndarray) -> None:
        """Two-link IK into ``knees`` and ``ankles`` (3, 2, N), knee toward the pelvis' forward
        direction; a target out of reach is pulled in along the hip-target line."""
        d = target - hips
        length = np.sqrt((d * d).sum(axis=0))
        u = d / np.maximum(length, 1e-9)
        length = np.minimum(np.maximum(length, self._ik_lo), self._ik_hi)
        np.add(hips, u * length, out=ankles)
        cos_a = (self._ik_ab + length * length) / (2.0 * self.thigh * length)
        sin_a = np.sqrt(np.maximum(1.0 - cos_a * cos_a, 0.0))
        k = self._knee_dir
        nrm = k - (k * u).sum(axis=0) * u
        nrm /= np.maximum(np.sqrt((nrm * nrm).sum(axis=0)), 1e-9)
        np.add(hips, self.thigh * (cos_a * u + sin_a * nrm), out=knees)


def _check_array(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def walk(body: BodyShape, params: GaitParams, n_frames: int, fps: float, rng: np.random.Generator,
         speed: float | None = None, heading: float = 0.0, turn_rate: float = 0.0,
         start_phase: float | None = None) -> np.ndarray:
    """(n_frames, 16, 3) z-up joints of one person walking from the origin.

    ``heading`` (rad, counter-clockwise from +x) and ``turn_rate`` (rad/s) define an arc walked
    at ``speed`` (default ``params.speed``); ``start_phase`` defaults to a random phase.
    """
    if not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    speed = params.speed if speed is None else float(speed)
    if not (np.isfinite(speed) and 0.0 <= speed <= 3.0):
        raise ValueError(f"speed must be in [0, 3] m/s, got {speed!r}")
    for name, value in (("heading", heading), ("turn_rate", turn_rate)):
        if not np.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
    t = np.arange(n_frames) / fps
    yaw = heading + turn_rate * t
    if abs(turn_rate) > 1e-9:
        xy = speed / turn_rate * np.stack([np.sin(yaw) - np.sin(heading), np.cos(heading) - np.cos(yaw)],
                                          axis=-1)
    else:
        xy = speed * t[:, None] * np.array([np.cos(heading), np.sin(heading)])
    vel = speed * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    crowd = CrowdGait([body], [params], rng)
    phase = None if start_phase is None else np.array([start_phase], dtype=float)
    frames = np.empty((n_frames, N_JOINTS, 3))
    frames[0] = crowd.reset(xy[:1], np.array([heading]), np.array([speed]), phase)[0]
    for i in range(1, n_frames):
        frames[i] = crowd.step(1.0 / fps, xy[i:i + 1], vel[i:i + 1])[0]
    return frames
