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
from typing import NamedTuple

import numba
import numpy as np
from numba import njit

from .skeleton import ARM_ABDUCTION_DEG, EMOTIONS, N_JOINTS, BodyShape, clamp, sample_body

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
        return clamp(rng.normal(mean, sd), lo, hi)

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
EMOTION_CUES = tuple(dict.fromkeys(k for effects in EMOTION_EFFECTS.values() for k in effects))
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


def apply_emotion(style: GaitStyle, emotion: str, rng: np.random.Generator,
                  neutral_cues: tuple[str, ...] = ()) -> GaitParams:
    """``style`` walked with ``emotion``: each cue drawn from that emotion's distribution. Cues named in
    ``neutral_cues`` are drawn from the neutral walk's instead (an ablation: what the others carry alone);
    the generator's draws stay aligned, so everything else about the gait is unchanged."""
    _check_emotion(emotion)
    unknown = set(neutral_cues) - set(EMOTION_CUES) if neutral_cues else ()
    if unknown:
        raise ValueError(f"unknown cues {sorted(unknown)}; expected some of {EMOTION_CUES}")
    values = dict(vars(style))  # the fields, all floats (asdict's deep copy costs 10x more)
    speed0 = values["speed"]
    for name, (mean, sd) in EMOTION_EFFECTS[emotion].items():
        effect = rng.normal(mean, sd)
        if name in neutral_cues:
            neutral = EMOTION_EFFECTS["neutral"].get(name)
            if neutral is None:  # a cue neutral walkers do not have (stomp): no effect
                continue
            # The same standard-normal draw, on the neutral walk's distribution.
            effect = neutral[0] + neutral[1] * (effect - mean) / sd
        if name in MULTIPLIED:
            values[name] *= max(effect, 0.3)
        else:
            values[name] += effect
    values["speed"] = clamp(values["speed"], 0.5, 2.3)
    speed_gain = (values["speed"] / speed0) ** ARM_SPEED_EXPONENT
    values["arm_swing"] = clamp(values["arm_swing"] * speed_gain, 2.0, 40.0)
    values["elbow_flexion"] = clamp(values["elbow_flexion"], 0.0, 70.0)
    values["jitter"] = clamp(values["jitter"], 0.1, 4.0)
    values["stomp"] = clamp(values["stomp"], 0.0, 1.0)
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


def speed_matched(params: GaitParams, style_speed: float, rng: np.random.Generator) -> GaitParams:
    """``params`` at a walking speed that says nothing of the emotion: the person's own speed times a
    multiplier drawn from the four emotions' speed effects pooled (an emotion drawn at random, then its
    multiplier), the arm swing rescaled with the speed as ``apply_emotion`` does. Posture, arm and
    smoothness cues stay the emotion's."""
    mean, sd = EMOTION_EFFECTS[EMOTIONS[int(rng.integers(len(EMOTIONS)))]]["speed"]
    speed = clamp(style_speed * max(rng.normal(mean, sd), 0.3), 0.5, 2.3)
    swing = clamp(params.arm_swing * (speed / params.speed) ** ARM_SPEED_EXPONENT, 2.0, 40.0)
    return with_speed(replace(params, arm_swing=float(swing)), speed)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.minimum(np.maximum(x, 0.0), 1.0)  # np.clip costs ten times more on small arrays
    return x * x * (3.0 - 2.0 * x)


def _bump_scale(exponent: np.ndarray) -> np.ndarray:
    """Makes the peak of the swing clearance profile s (1 - s)^q, at s = 1 / (1 + q), equal to 1."""
    peak = 1.0 / (1.0 + exponent)
    return 1.0 / (peak * (1.0 - peak) ** exponent)


# Packed per-person constants of the step kernel: rows of CrowdGait._const (N_CONST, N).
(C_STRIDE_K, C_DUTY_K, C_BOUNCE_K, C_HIP_MID, C_ANKLE_H, C_REACH2, C_HIP_LAT, C_FOOT_LAT, C_BALL_DX,
 C_CLEARANCE, C_BUMP_Q, C_BUMP_K, C_JITTER_K, C_ARM_K, C_SPEED_REF, C_SWAY_K, C_SWAY_LO, C_SWAY_HI,
 C_HIP_BASE, C_HIP_GAIN, C_REACH_FULL, C_LEG_TOE_OFF, C_BALL_R, C_BALL_A0, C_TWO_R, C_IK_LO, C_IK_HI,
 C_IK_AB, C_THIGH) = range(29)
N_CONST = 29
# Rows of the per-person state CrowdGait._state (N_STATE, N).
S_PHASE, S_HEADING, S_VS, S_T, S_X, S_Y = range(6)
N_STATE = 6
# Rows of the per-foot state CrowdGait._feet (N_FEET, 2, N): planted ankle (x, y, z), foot direction
# (x, y), ball of the foot (x, y), lift-off point relative to the root (x, y) and its height, last ankle.
F_PLANTED, F_DIR, F_BALL, F_LIFT, F_LIFT_Z, F_ANKLE = 0, 3, 5, 7, 9, 10
N_FEET = 13
_COS_TO_SIN = -0.5 * np.pi  # cos(ph - pi / 2) = sin(ph)
_BOUNCE_LAG = -0.2 * np.pi  # the lowest root lags the double support a little


@njit(cache=True)
def _crowd_kernel(dt: float, positions: np.ndarray, velocities: np.ndarray, const: np.ndarray,
                  coef: np.ndarray, same_angle: np.ndarray, fk: np.ndarray, noise: np.ndarray,
                  state: np.ndarray, feet: np.ndarray, flags: np.ndarray, out: np.ndarray,
                  advance: bool) -> bool:
    """One CrowdGait step for every pedestrian, posed into ``out`` (N, 16, 3).

    With ``advance`` the state moves on by ``dt`` to the roots ``positions`` moving at
    ``velocities`` (N, 2) and feet land and lift; without it (after a reset) the current state is
    only posed. ``flags`` (2, 2, N) are the stance and early-lift flags of each foot. Angle row r has
    the same coefficients as row ``same_angle[r]`` <= r, whose sine and cosine it reuses (half the
    rows are such copies). Returns False, changing nothing, if a position or velocity is not finite.
    """
    n = out.shape[0]
    if advance:
        for i in range(n):
            for c in range(2):
                if not (math.isfinite(positions[i, c]) and math.isfinite(velocities[i, c])):
                    return False
    speed_gain = 1.0 - math.exp(-dt / SPEED_TAU)
    heading_gain = 1.0 - math.exp(-dt / HEADING_TAU)
    basis = np.empty(N_BASIS)
    basis[B_ONE] = 1.0
    sin_a = np.empty(2 * N_FK)
    cos_a = np.empty(2 * N_FK)
    bones = np.empty((3, N_FK))
    land = np.empty((2, 2))
    local = np.empty(2)
    ease = np.empty(2)
    swing_z = np.empty(2)
    stance = np.empty(2, dtype=np.bool_)
    for i in range(n):
        px, py = positions[i, 0], positions[i, 1]
        if advance:
            vx, vy = velocities[i, 0], velocities[i, 1]
            dist = math.hypot(px - state[S_X, i], py - state[S_Y, i])
            state[S_X, i], state[S_Y, i] = px, py
            speed = math.hypot(vx, vy)
            state[S_VS, i] += (speed - state[S_VS, i]) * speed_gain
            if speed > MIN_SPEED:  # turn toward the velocity direction (held when not moving)
                turn = (math.atan2(vy, vx) - state[S_HEADING, i] + math.pi) % TWO_PI - math.pi
                state[S_HEADING, i] += turn * heading_gain
            state[S_T, i] += dt
        vs, heading, t = state[S_VS, i], state[S_HEADING, i], state[S_T, i]
        # Gait scalars at the smoothed speed (as CrowdGait._gait_scalars).
        stride = math.sqrt(const[C_STRIDE_K, i] * max(vs, 0.1))
        duty = min(max(const[C_DUTY_K, i] - 0.05 * vs, 0.54), 0.68)
        walk_w = min(max((vs - MIN_SPEED) * (1.0 / (WALK_SPEED_FULL - MIN_SPEED)), 0.0), 1.0)
        walk_w = walk_w * walk_w * (3.0 - 2.0 * walk_w)
        bounce = const[C_BOUNCE_K, i] * stride * stride * walk_w
        ch, sh = math.cos(heading), math.sin(heading)
        hip_lat = const[C_HIP_LAT, i]
        lat = hip_lat + (const[C_FOOT_LAT, i] - hip_lat) * walk_w  # left foot's offset, right is -lat
        if advance:
            step = dist / stride
            if walk_w < 1.0:
                # A walker who slows down keeps stepping until both feet are down beside each other.
                unsettled = not (flags[0, 0, i] and flags[0, 1, i])
                for k in range(2):
                    lat_k = lat if k == 0 else -lat
                    off_x = feet[F_PLANTED, k, i] - (px - lat_k * sh)
                    off_y = feet[F_PLANTED + 1, k, i] - (py + lat_k * ch)
                    if off_x * off_x + off_y * off_y > SETTLED_DISTANCE**2:
                        unsettled = True
                if unsettled:
                    step = max(step, (1.0 - walk_w) * (FINISH_STEP_RATE * dt))
            state[S_PHASE, i] = (state[S_PHASE, i] + step) % 1.0
        phase = state[S_PHASE, i]
        # Feet: touchdown point relative to the root path; foot events; swing paths.
        ankle_h = const[C_ANKLE_H, i]
        vertical = const[C_HIP_MID, i] - bounce - ankle_h
        reach = math.sqrt(max(const[C_REACH2, i] - vertical * vertical, 0.0))
        d_front = min((0.5 * FRONT_FRACTION) * stride, reach) * walk_w
        lift_k = const[C_CLEARANCE, i] * (0.3 + 0.7 * walk_w)
        for k in range(2):
            lat_k = lat if k == 0 else -lat
            land[0, k] = d_front * ch - lat_k * sh
            land[1, k] = d_front * sh + lat_k * ch
            local[k] = (phase - FOOT_OFFSETS[k]) % 1.0
            if advance:
                on = local[k] < duty
                early = flags[1, k, i] and on
                flags[1, k, i] = early
                on = on and not early
                was_on = flags[0, k, i]
                if on and not was_on:  # heel strike
                    feet[F_PLANTED, k, i] = px + land[0, k]
                    feet[F_PLANTED + 1, k, i] = py + land[1, k]
                    feet[F_DIR, k, i], feet[F_DIR + 1, k, i] = ch, sh
                    for c in range(2):
                        feet[F_BALL + c, k, i] = (feet[F_PLANTED + c, k, i]
                                                  + const[C_BALL_DX, i] * feet[F_DIR + c, k, i])
                if was_on and not on:  # toe-off: the swing path starts where the ankle was
                    feet[F_LIFT, k, i] = feet[F_ANKLE, k, i] - px
                    feet[F_LIFT + 1, k, i] = feet[F_ANKLE + 1, k, i] - py
                    feet[F_LIFT_Z, k, i] = feet[F_ANKLE + 2, k, i]
                flags[0, k, i] = on
            stance[k] = flags[0, k, i]
            s = min(max((local[k] - duty) / (1.0 - duty), 0.0), 1.0)
            ease[k] = s * s * s * (10.0 + s * (-15.0 + 6.0 * s))  # minimum jerk
            # Clearance profile scale s (1 - s)^q: 0 at lift-off, peak 1 early in the swing (where real
            # gait has its peak knee flexion), 0 at touchdown; with q = 2 the foot arrives with zero
            # vertical speed, with q = 1 it comes down with speed (a stomp).
            bump = const[C_BUMP_K, i] * s * (1.0 - s) ** const[C_BUMP_Q, i]
            lift_z = feet[F_LIFT_Z, k, i]
            swing_z[k] = lift_z + (ankle_h - lift_z) * ease[k] + lift_k * bump
        # The basis signals of all trunk, arm and pelvis angles (see CrowdGait._angle_coefficients).
        ph = TWO_PI * phase
        trig_cos, trig_sin = math.cos(ph), math.cos(ph + _COS_TO_SIN)
        trig_cos2, trig_bounce = math.cos(2.0 * ph), math.cos(2.0 * ph + _BOUNCE_LAG)
        basis[B_COS] = trig_cos * walk_w
        basis[B_SIN] = trig_sin * walk_w
        basis[B_COS2] = trig_cos2 * walk_w
        jitter = const[C_JITTER_K, i] * (0.25 + 0.75 * walk_w)
        for c in range(4):
            wave = 0.0
            for j in range(noise.shape[2]):
                wave += math.sin(noise[0, c, j, i] * t + noise[1, c, j, i])
            basis[B_NOISE + c] = wave * jitter
        arm = const[C_ARM_K, i] * min(vs, 1.6 * const[C_SPEED_REF, i]) ** ARM_SPEED_EXPONENT * walk_w
        basis[B_ARM_COS] = trig_cos * arm
        basis[B_ARM_SIN] = trig_sin * arm
        basis[B_HEADING] = heading
        for r in range(2 * N_FK):
            q = same_angle[r]
            if q != r:
                sin_a[r], cos_a[r] = sin_a[q], cos_a[q]
                continue
            angle = 0.0
            for b in range(N_BASIS):
                angle += coef[r, b, i] * basis[b]
            sin_a[r], cos_a[r] = math.sin(angle), math.cos(angle)
        # Bones: Rz(yaw) (A sin(angle) + B cos(angle) + C).
        for r in range(N_FK):
            b0 = fk[0, 0, r, i] * sin_a[r] + fk[1, 0, r, i] * cos_a[r] + fk[2, 0, r, i]
            b1 = fk[0, 1, r, i] * sin_a[r] + fk[1, 1, r, i] * cos_a[r] + fk[2, 1, r, i]
            b2 = fk[0, 2, r, i] * sin_a[r] + fk[1, 2, r, i] * cos_a[r] + fk[2, 2, r, i]
            cy, sy = cos_a[N_FK + r], sin_a[N_FK + r]
            bones[0, r] = b0 * cy - b1 * sy
            bones[1, r] = b0 * sy + b1 * cy
            bones[2, r] = b2
        # Joints: the root, then down the chains.
        sway = min(max(const[C_SWAY_K, i] / math.sqrt(max(vs, 0.1)), const[C_SWAY_LO, i]),
                   const[C_SWAY_HI, i]) * (walk_w * trig_sin)
        joints = out[i]
        joints[0, 0] = px - sway * sh
        joints[0, 1] = py + sway * ch
        # The obliquity raises the stance-side hip: lower the root by as much, so that hip stays at its height.
        joints[0, 2] = (const[C_HIP_BASE, i] + const[C_HIP_GAIN, i] * walk_w
                        - bounce * 0.5 * (1.0 + trig_bounce) - hip_lat * abs(sin_a[FK_HIP]))
        for c in range(3):
            joints[1, c] = joints[0, c] + bones[c, FK_SPINE]
            joints[2, c] = joints[1, c] + bones[c, FK_NECK]
            joints[3, c] = joints[2, c] + bones[c, FK_HEAD]
            for k in range(2):  # arms: shoulder, elbow, hand; hips
                joints[4 + 3 * k, c] = joints[2, c] + bones[c, FK_SHOULDER + k]
                joints[5 + 3 * k, c] = joints[4 + 3 * k, c] + bones[c, FK_UPPER_ARM + k]
                joints[6 + 3 * k, c] = joints[5 + 3 * k, c] + bones[c, FK_FOREARM + k]
                joints[10 + 3 * k, c] = joints[0, c] + bones[c, FK_HIP + k]
        ball_r, ball_a0 = const[C_BALL_R, i], const[C_BALL_A0, i]
        reach_full = const[C_REACH_FULL, i]
        ik_lo, ik_hi, thigh = const[C_IK_LO, i], const[C_IK_HI, i], const[C_THIGH, i]
        for k in range(2):
            hip = 10 + 3 * k
            hx, hy, hz = joints[hip, 0], joints[hip, 1], joints[hip, 2]
            # The planted ankle, rolled about the ball of the foot where the hip is out of reach. In
            # pre-swing (the last PRESWING of stance) the usable reach shrinks to the leg length at the
            # toe-off knee flexion, so the knee bends and the heel rises before the foot lifts.
            ax, ay, az = feet[F_PLANTED, k, i], feet[F_PLANTED + 1, k, i], feet[F_PLANTED + 2, k, i]
            pre = min(max((local[k] - duty + PRESWING) * (1.0 / PRESWING), 0.0), 1.0)
            pre = pre * pre * (3.0 - 2.0 * pre)
            reach = reach_full + (const[C_LEG_TOE_OFF, i] - reach_full) * (walk_w * pre)
            reach2 = reach * reach
            dx, dy, dz = hx - ax, hy - ay, hz - az
            if dx * dx + dy * dy + dz * dz > reach2:
                ux, uy = feet[F_DIR, k, i], feet[F_DIR + 1, k, i]
                ball_x, ball_y = feet[F_BALL, k, i], feet[F_BALL + 1, k, i]
                rel_x, rel_y = hx - ball_x, hy - ball_y
                h_u = rel_x * ux + rel_y * uy
                norm2 = rel_x * rel_x + rel_y * rel_y + hz * hz
                kk = (reach2 - norm2 - ball_r * ball_r) / const[C_TWO_R, i]
                ratio = min(max(kk / math.hypot(h_u, hz), -1.0), 1.0)
                theta = math.acos(ratio) - math.atan2(hz, h_u) - ball_a0
                g = ball_a0 + min(max(theta, 0.0), MAX_HEEL_RISE)
                back = ball_r * math.cos(g)
                ax, ay, az = ball_x - back * ux, ball_y - back * uy, ball_r * math.sin(g)
            if advance and stance[k]:
                # A foot the leg cannot reach even with the heel fully raised leaves the floor now (an
                # early toe-off) instead of being dragged; it waits at the lift point until its swing.
                gx, gy, gz = ax - hx, ay - hy, az - hz
                if gx * gx + gy * gy + gz * gz > ik_hi * ik_hi:
                    flags[1, k, i] = True
                    flags[0, k, i] = False
                    stance[k] = False
                    feet[F_LIFT, k, i], feet[F_LIFT + 1, k, i] = ax - px, ay - py
                    feet[F_LIFT_Z, k, i] = az
            if stance[k]:
                tx, ty, tz = ax, ay, az
            else:
                lift_x, lift_y = feet[F_LIFT, k, i], feet[F_LIFT + 1, k, i]
                tx = px + lift_x + (land[0, k] - lift_x) * ease[k]
                ty = py + lift_y + (land[1, k] - lift_y) * ease[k]
                tz = swing_z[k]
            # Two-link IK, knee toward the pelvis' forward direction; a target out of reach is pulled
            # in along the hip-target line.
            dx, dy, dz = tx - hx, ty - hy, tz - hz
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            scale = max(length, 1e-9)
            ux, uy, uz = dx / scale, dy / scale, dz / scale
            length = min(max(length, ik_lo), ik_hi)
            cos_k = (const[C_IK_AB, i] + length * length) / (2.0 * thigh * length)
            sin_k = math.sqrt(max(1.0 - cos_k * cos_k, 0.0))
            kx, ky = cos_a[N_FK + FK_HIP + k], sin_a[N_FK + FK_HIP + k]
            along = kx * ux + ky * uy
            nx, ny, nz = kx - along * ux, ky - along * uy, -along * uz
            scale = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-9)
            nx, ny, nz = nx / scale, ny / scale, nz / scale
            joints[hip + 1, 0] = hx + thigh * (cos_k * ux + sin_k * nx)
            joints[hip + 1, 1] = hy + thigh * (cos_k * uy + sin_k * ny)
            joints[hip + 1, 2] = hz + thigh * (cos_k * uz + sin_k * nz)
            joints[hip + 2, 0] = hx + ux * length
            joints[hip + 2, 1] = hy + uy * length
            joints[hip + 2, 2] = hz + uz * length
            for c in range(3):
                feet[F_ANKLE + c, k, i] = joints[hip + 2, c]
    return True


def _state_row(row: int, doc: str) -> property:
    """A CrowdGait attribute that is one row of its packed state (a live view; assigning writes it)."""

    def get(self: CrowdGait) -> np.ndarray:
        return self._state[row]

    def put(self: CrowdGait, value: np.ndarray) -> None:
        self._state[row] = value

    return property(get, put, doc=doc)


class CrowdGait:
    """Animates N pedestrians at once; the crowd model (someone else's) moves their roots.

    Per-person constants are folded once into packed arrays; each ``step`` is one call of the
    compiled ``_crowd_kernel``, looping over pedestrians and feet, which updates the packed state in
    place and writes a fresh (N, 16, 3) joint array. ``phase`` (N,) is the gait phase (0 = left heel
    strike), ``heading``, ``vs`` (smoothed speed), ``t`` and ``pos`` (N, 2) are views of the live
    state (changed in place by ``step``: copy them to keep a value), and ``stance`` (N, 2) is a copy
    telling which feet (left, right) are on the floor.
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
        # Many bones share an angle (the trunk segments, the arm yaws): each distinct row is computed once.
        coef = self._coef
        first: dict[bytes, int] = {}  # a row's values (+ 0.0 makes -0.0 and 0.0 one key) -> its first row
        self._same_angle = np.array([first.setdefault((coef[r] + 0.0).tobytes(), r) for r in range(2 * N_FK)],
                                    dtype=np.int64)
        self._fk = np.stack(self._bone_templates(b))  # (3 templates, 3, N_FK, N)
        # The kernel's packed inputs (few arguments keep the call cheap).
        rows = {C_STRIDE_K: self._stride_k, C_DUTY_K: self._duty_k, C_BOUNCE_K: self._bounce_k,
                C_HIP_MID: self.hip_mid, C_ANKLE_H: self.ankle_h, C_REACH2: self._reach2,
                C_HIP_LAT: self.hip_lat, C_FOOT_LAT: self.foot_lat, C_BALL_DX: self.ball_dx,
                C_CLEARANCE: p["clearance"], C_BUMP_Q: self._bump_q, C_BUMP_K: self._bump_k,
                C_JITTER_K: self._jitter_k, C_ARM_K: self._arm_k, C_SPEED_REF: self.speed_ref,
                C_SWAY_K: self._sway_k, C_SWAY_LO: self._sway_lo, C_SWAY_HI: self._sway_hi,
                C_HIP_BASE: self._hip_base, C_HIP_GAIN: self._hip_gain, C_REACH_FULL: self._reach_full,
                C_LEG_TOE_OFF: self.leg_toe_off, C_BALL_R: self.ball_r, C_BALL_A0: self.ball_a0,
                C_TWO_R: self._two_r, C_IK_LO: self._ik_lo, C_IK_HI: self._ik_hi, C_IK_AB: self._ik_ab,
                C_THIGH: self.thigh}
        assert sorted(rows) == list(range(N_CONST))
        self._const = np.stack([rows[row] for row in range(N_CONST)])
        self._noise = np.stack([self._noise_freq, self._noise_phase])  # (2, channels, sinusoids, N)
        self._state = np.zeros((N_STATE, n))
        self._feet = np.zeros((N_FEET, 2, n))
        self._flags = np.zeros((2, 2, n), dtype=bool)
        self.planted = self._feet[F_PLANTED:F_PLANTED + 3]  # (3, 2, N) views of the foot state
        self.foot_dir = self._feet[F_DIR:F_DIR + 2]
        self.ball = self._feet[F_BALL:F_BALL + 2]
        self.lift_rel = self._feet[F_LIFT:F_LIFT + 2]
        self.lift_z = self._feet[F_LIFT_Z]
        self._ankles = self._feet[F_ANKLE:F_ANKLE + 3]
        self._stance, self._early = self._flags[0], self._flags[1]
        self._placed = False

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

    # --- live state (views of the packed arrays the kernel updates) -------------------------
    phase = _state_row(S_PHASE, "(N,) gait phase in [0, 1), 0 = left heel strike.")
    heading = _state_row(S_HEADING, "(N,) body heading, rad counter-clockwise from +x.")
    vs = _state_row(S_VS, "(N,) speed the gait adapts to (m/s, smoothed over SPEED_TAU).")
    t = _state_row(S_T, "(N,) s since the last reset (drives the irregularity).")

    @property
    def pos(self) -> np.ndarray:
        """(N, 2) ground root positions of the last step or reset."""
        return self._state[S_X:S_Y + 1].T

    @pos.setter
    def pos(self, value: np.ndarray) -> None:
        self._state[S_X:S_Y + 1] = np.asarray(value, dtype=float).T

    @property
    def stance(self) -> np.ndarray:
        """(N, 2) whether each foot (left, right) is on the floor (a copy)."""
        return self._stance.T.copy()

    # --- per-step quantities (numpy forms, used by reset; the kernel has the same formulas) -----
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
        positions = np.ascontiguousarray(_check_array("positions", positions, (n, 2)))
        headings = _check_array("headings", headings, (n,))
        speeds = np.zeros(n) if speeds is None else _check_array("speeds", speeds, (n,))
        if np.any(speeds < 0):
            raise ValueError("speeds must be >= 0")
        if phases is None:
            phases = np.where(speeds > MIN_SPEED, self.rng.random(n), STANDING_PHASE)
        phases = _check_array("phases", phases, (n,))
        self.phase = np.mod(phases, 1.0)
        self.pos = positions
        self.heading = headings
        self.vs = speeds
        self.t = 0.0
        stride, duty, walk_w = self._gait_scalars()
        bounce = self._bounce_k * stride * stride * walk_w
        ch, sh = np.cos(headings), np.sin(headings)
        local = np.mod(self.phase - FOOT_OFFSETS[:, None], 1.0)  # (2, N)
        self._stance[:] = local < duty
        self._early[:] = False  # feet lifted before their phase's toe-off
        # Each foot where it landed at its last heel strike, for a straight walk at this speed.
        d_front = self._front_offset(stride, bounce, walk_w)
        along = d_front - local * stride * walk_w
        lat_off = self._lateral(walk_w)
        px, py = positions[:, 0], positions[:, 1]
        self.planted[0] = px + along * ch - lat_off * sh
        self.planted[1] = py + along * sh + lat_off * ch
        self.planted[2] = self.ankle_h
        self.foot_dir[0], self.foot_dir[1] = ch, sh
        self.ball[:] = self.planted[:2] + self.ball_dx * self.foot_dir  # ball of each planted foot
        # Swinging feet lifted off at the end of their stance, relative to the root at that time
        # (the swing path is root-relative), with the heel raised about TYPICAL_TOE_OFF_HEEL_RISE.
        lift_along = np.where(self._stance, along, d_front - duty * stride * walk_w)
        self.lift_rel[0] = lift_along * ch - lat_off * sh
        self.lift_rel[1] = lift_along * sh + lat_off * ch
        rise = self.ball_r * (np.sin(self.ball_a0 + TYPICAL_TOE_OFF_HEEL_RISE * walk_w) - np.sin(self.ball_a0))
        self.lift_z[:] = np.where(self._stance, self.ankle_h, self.ankle_h + rise)
        self._placed = True
        return self._run_kernel(0.0, positions, positions, advance=False)

    def step(self, dt: float, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """Advance by ``dt`` s to ground root ``positions`` (N, 2) moving at ``velocities`` (N, 2) m/s;
        returns the (N, 16, 3) world joints (a new array each step)."""
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not self._placed:
            raise ValueError("CrowdGait.step needs the pedestrians placed first: call reset()")
        # One dtype, layout and writeability, so that the kernel is compiled (and cached) once.
        positions = np.ascontiguousarray(positions, dtype=np.float64)
        velocities = np.ascontiguousarray(velocities, dtype=np.float64)
        if not (positions.flags.writeable and velocities.flags.writeable):
            positions, velocities = positions.copy(), velocities.copy()
        if positions.shape != (self.n, 2) or velocities.shape != (self.n, 2):
            raise ValueError(f"positions and velocities must have shape {(self.n, 2)}, got {positions.shape} "
                             f"and {velocities.shape}")
        return self._run_kernel(float(dt), positions, velocities, advance=True)

    def bundle(self) -> GaitBundle:
        """The per-person arrays :func:`advance_gaits` steps, for a caller that runs it inside a compiled
        loop (the World's control step). Valid for this generator's lifetime."""
        return GaitBundle(self._const, self._coef, self._same_angle, self._fk, self._noise, self._state, self._feet,
                          self._flags)

    def _run_kernel(self, dt: float, positions: np.ndarray, velocities: np.ndarray,
                    advance: bool) -> np.ndarray:
        joints = np.empty((self.n, N_JOINTS, 3))
        if not _crowd_kernel(dt, positions, velocities, self._const, self._coef, self._same_angle, self._fk,
                             self._noise, self._state, self._feet, self._flags, joints, advance):
            raise ValueError("positions or velocities contain NaN or infinite values")
        return joints


class GaitBundle(NamedTuple):
    """A crowd's gaits, by name: what :func:`_crowd_kernel` reads and steps, one row per person."""

    const: np.ndarray  # (N_CONST, N) per-person gait constants, rows C_* (stride, duty, bounce, ...)
    coef: np.ndarray  # (2 N_FK, N_BASIS, N) angle coefficients of each bone on the basis B_*
    same_angle: np.ndarray  # (2 N_FK,) the first row with the same coefficients (computed once)
    fk: np.ndarray  # (3, 3, N_FK, N) bone templates of each body
    noise: np.ndarray  # (2, channels, sinusoids, N) noise frequencies and phases
    state: np.ndarray  # (N_STATE, N) rows S_*: phase, heading, speed, time, x, y
    feet: np.ndarray  # (N_FEET, 2, N) the feet's planted points and directions
    flags: np.ndarray  # (2, 2, N) stance and early-lift flags of each foot


@numba.njit(cache=True)
def shift_gait(gait, i, dx, dy):
    """Person ``i`` moved bodily by (``dx``, ``dy``) m between two steps (pushed out of someone else's body):
    their world-frame gait state moves with them (root, planted and last ankles, balls of the feet), so that the
    next step neither walks the push as distance nor pulls a planted foot back to where it stood."""
    state, feet = gait.state, gait.feet
    state[S_X, i] += dx
    state[S_Y, i] += dy
    for k in range(2):
        for row in (F_PLANTED, F_BALL, F_ANKLE):
            feet[row, k, i] += dx
            feet[row + 1, k, i] += dy


@numba.njit(cache=True)
def advance_gaits(gait, dt, positions, velocities, joints, advance):
    """The crowd's gait hook: every person's gait over ``dt`` s to ground roots ``positions`` (N, 2)
    moving at ``velocities``; the (N, 16, 3) world joints into ``joints``. False if an input is not finite."""
    return _crowd_kernel(dt, positions, velocities, gait.const, gait.coef, gait.same_angle, gait.fk, gait.noise,
                         gait.state, gait.feet, gait.flags, joints, advance)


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
