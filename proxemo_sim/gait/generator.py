"""Phase-driven emotional walking for the 16-joint skeleton (z up, metres).

How a pose is made
------------------
A gait cycle runs from left heel strike (phase 0) to the next one; the right foot is half a cycle
later. The phase advances with the distance walked divided by the current stride length, so feet
stay planted whatever speed the crowd model gives the root. Each foot is either

* in stance: its ankle stays on the floor where it landed; late in stance, when the hip has moved
  too far ahead for the leg to reach, the heel rises and the ankle rolls about the ball of the foot
  (the forefoot rocker), which is what lets a real trailing leg stay on the ground; or
* in swing: the ankle moves from where it lifted off to the predicted next touchdown (the root's
  path one remaining-phase ahead, plus a foot placement in front of the hip and half the step
  width to the side), with a minimum-jerk profile and a clearance bump peaking early in swing.

The pelvis rides at a height set by the stance knee flexion, bounces twice per cycle (lowest in
double support; amplitude a fraction of the inverted-pendulum drop step^2 / 8L, so it grows with
step length), sways toward the stance foot, rotates about the vertical and tilts (obliquity). Legs
are solved by analytic two-link inverse kinematics from the hip to the ankle, knee forward; trunk,
head and arms are posed by forward kinematics from joint angles (trunk pitch, counter-rotation of
the thorax, head pitch, shoulder flexion swinging opposite the legs, elbow flexion). Every bone is a
fixed-length vector, so bone lengths are exact by construction.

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
trunk +deg     -2 +- 2                6 +- 3                 1 +- 2.5               0 +- 1.5
head +deg      -3 +- 3                14 +- 6                0 +- 4                 0 +- 2.5
jitter x       0.85 +- 0.15           1.5 +- 0.3             1.1 +- 0.2             1 +- 0.1
============== ====================== ====================== ====================== =========

(multipliers x or additions + of the person's neutral value; trunk and head angles are forward /
downward flexion.) Directions: speed angry > happy > neutral > sad, longer strides for happy and
angry, shorter for sad, cadence highest for angry (Montepare et al. 1987, J Nonverbal Behav 11:33;
Roether et al. 2009, J Vision 9(6):15; Gross, Crane & Fredrickson 2012, Hum Mov Sci 31:202;
Halovic & Kroos 2018, Hum Mov Sci 57:478). Cadence and stride follow from speed through the
person's walk ratio (step length / step rate, nearly constant across speeds: Sekiya & Nagasaki
1998, Gait Posture 7:225), with the small emotion change above tilting angry toward quicker steps
and happy toward longer ones. Arm swing grows with speed ((v / v_neutral)^0.8) and has an emotion
part on top, since only part of the effect is speed (Roether 2009); elbows are more flexed in anger
(Roether 2009, Montepare 1987: "heavy-footed", tense); sad walkers flex neck and thorax and look
down, happy ones walk upright with the head up (Gross 2012, Roether 2009); sad gait is the least
smooth (Gross 2012), modelled as a larger band-limited irregularity (``jitter``) on trunk, head and
arm angles. The magnitudes are our choices, sized to the reported effects and kept overlapping.
Vertical bounce, lateral sway, pelvis rotation and obliquity carry no emotion term of their own:
they change only through speed and step length, as in normal gait (no offsets nobody observed).

Neutral style (per person): preferred speed N(1.30, 0.14) m/s scaled by sqrt(leg / 0.86 m)
(Bohannon 1997: 1.27-1.46; Moussaid 2009: 1.29 +- 0.19), walk ratio 0.00365 H +- 8% m per
step/min (about 0.0064 m/(steps/min) at 1.75 m, cadence ~1.8 steps/s at 1.3 m/s), stance 60% of
the cycle at the preferred speed, falling with speed (Perry & Burnfield 2010), shoulder swing
amplitude N(15, 4) deg (total arc ~30 deg), elbow flexion N(18, 5) deg, pelvis rotation
N(5, 1.5) deg and obliquity N(4, 1.2) deg (Perry & Burnfield), thorax counter-rotation N(4, 1.5)
deg, stance knee flexion N(12, 3) deg at midstance, bounce gain N(0.55, 0.08) of the inverted
pendulum drop (about 4 cm peak to peak at 1.3 m/s), sway N(0.022, 0.005) m, step width
N(0.10, 0.02) m x H / 1.75.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .skeleton import ARM_ABDUCTION_DEG, EMOTIONS, N_JOINTS, BodyShape, sample_body, standing_pose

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
        head_pitch=n(5.0, 4.0, -5.0, 15.0),
        jitter=n(0.8, 0.2, 0.3, 1.5),
        knee_midstance=n(12.0, 3.0, 5.0, 20.0),
        bounce_gain=n(0.33, 0.06, 0.2, 0.5),
        sway=n(0.036, 0.008, 0.018, 0.055),
        pelvis_rotation=n(5.0, 1.5, 2.0, 9.0),
        pelvis_obliquity=n(4.0, 1.2, 1.5, 7.0),
        thorax_rotation=n(4.0, 1.5, 1.0, 8.0),
        step_width=h * n(0.10, 0.02, 0.05, 0.15),
        clearance=h * n(0.15, 0.02, 0.10, 0.20),
    )


# Emotion effects: (mean, sd) of a multiplier ("x") or an addition in degrees ("+").
EMOTION_EFFECTS: dict[str, dict[str, tuple[float, float]]] = {
    "happy": {"speed": (1.10, 0.08), "walk_ratio": (1.03, 0.04), "arm_swing": (1.15, 0.12),
              "elbow_flexion": (2.0, 4.0), "trunk_pitch": (-2.0, 2.0), "head_pitch": (-3.0, 3.0),
              "jitter": (0.85, 0.15)},
    "sad": {"speed": (0.78, 0.08), "walk_ratio": (0.98, 0.04), "arm_swing": (0.75, 0.12),
            "elbow_flexion": (-3.0, 4.0), "trunk_pitch": (6.0, 3.0), "head_pitch": (14.0, 6.0),
            "jitter": (1.5, 0.3)},
    "angry": {"speed": (1.18, 0.09), "walk_ratio": (0.96, 0.04), "arm_swing": (1.15, 0.12),
              "elbow_flexion": (10.0, 5.0), "trunk_pitch": (1.0, 2.5), "head_pitch": (0.0, 4.0),
              "jitter": (1.1, 0.2)},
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

    def to_dict(self) -> dict:
        return {k: (v if isinstance(v, str) else float(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> GaitParams:
        names = {f.name for f in fields(cls)}
        missing = names - set(data)
        if missing:
            raise ValueError(f"gait parameters lack {sorted(missing)}")
        return cls(**{k: data[k] for k in names})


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
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _lift_bump(s: np.ndarray) -> np.ndarray:
    """Swing clearance profile: 0 at lift-off, peak 1 at a third of the swing, 0 with zero slope at
    touchdown (the peak knee flexion of real gait comes early in swing)."""
    return 6.75 * s * (1.0 - s) ** 2


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class CrowdGait:
    """Animates N pedestrians at once; the crowd model (someone else's) moves their roots.

    All per-person quantities are arrays of shape (N,), every step is one vectorised pass.
    ``phase`` (N,) is the gait phase (0 = left heel strike) and ``stance`` (N, 2) tells which feet
    (left, right) are on the floor after the last call.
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
        self.body, self.params = b, p
        self.thigh, self.shin = b["thigh"], b["shin"]
        self.leg = self.thigh + self.shin
        self.ankle_h = b["ankle_height"]
        self.ball_dx = BALL_FRACTION * b["foot_length"]
        self.ball_r = np.hypot(self.ball_dx, self.ankle_h)
        self.ball_a0 = np.arctan2(self.ankle_h, self.ball_dx)
        deg = np.radians
        knee = deg(p["knee_midstance"])
        self.hip_mid = self.ankle_h + self._hip_to_ankle(knee)
        knee_off = deg(KNEE_TOE_OFF)
        self.leg_toe_off = self._hip_to_ankle(knee_off)
        stand_knee = deg(3.0)
        self.hip_stand = self.ankle_h + np.sqrt(
            self.thigh**2 + self.shin**2 + 2 * self.thigh * self.shin * np.cos(stand_knee))
        self.foot_lat = p["step_width"] / 2.0
        self.hip_lat = b["hip_half_width"]
        self.speed_ref = p["speed"]
        self.arm_amp = deg(p["arm_swing"])
        self.elbow_mean = deg(p["elbow_flexion"])
        self.trunk = deg(p["trunk_pitch"])
        self.head = deg(p["head_pitch"])
        self.jitter = deg(p["jitter"])
        self.pelvis_rot = deg(p["pelvis_rotation"])
        self.pelvis_obl = deg(p["pelvis_obliquity"])
        self.thorax_rot = deg(p["thorax_rotation"])
        self.abduction = np.radians(ARM_ABDUCTION_DEG)
        shape = (n, self.NOISE_CHANNELS, self.N_NOISE)
        self.noise_freq = rng.uniform(1.0, 4.0, size=shape)
        self.noise_phase = rng.uniform(0.0, TWO_PI, size=shape)
        self._standing = np.stack([standing_pose(body) for body in bodies])
        self.side = np.array([1.0, -1.0])  # left, right: +y is left
        self.phase = np.zeros(n)

    def _hip_to_ankle(self, knee_flexion: float | np.ndarray) -> np.ndarray:
        """Hip-to-ankle distance with the knee flexed by ``knee_flexion`` rad."""
        a, b = self.thigh, self.shin
        return np.sqrt(a * a + b * b + 2.0 * a * b * np.cos(knee_flexion))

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
        fwd = np.stack([np.cos(headings), np.sin(headings)], axis=-1)
        lat = np.stack([-fwd[:, 1], fwd[:, 0]], axis=-1)
        local = np.mod(self.phase[:, None] - FOOT_OFFSETS, 1.0)  # (N, 2)
        self.stance = local < duty[:, None]
        # Each foot where it landed at its last heel strike, for a straight walk at this speed.
        d_front = self._front_offset(stride, walk_w) * walk_w
        along = d_front[:, None] - local * stride[:, None] * walk_w[:, None]
        lat_off = self._lateral(walk_w)[:, None] * self.side
        self.planted = np.empty((n, 2, 3))
        self.planted[..., :2] = (positions[:, None, :] + along[..., None] * fwd[:, None, :]
                                 + lat_off[..., None] * lat[:, None, :])
        self.planted[..., 2] = self.ankle_h[:, None]
        self.foot_dir = np.repeat(fwd[:, None, :], 2, axis=1)
        # Swinging feet lifted off at the end of their stance, relative to the root at that time
        # (the swing path is root-relative), with the heel raised about TYPICAL_TOE_OFF_HEEL_RISE.
        lift_along = (d_front - duty * stride * walk_w)[:, None]
        self.lift_rel = np.where(self.stance[..., None], self.planted[..., :2] - positions[:, None, :],
                                 lift_along[..., None] * fwd[:, None, :] + lat_off[..., None] * lat[:, None, :])
        rise = self.ball_r * (np.sin(self.ball_a0 + TYPICAL_TOE_OFF_HEEL_RISE * walk_w) - np.sin(self.ball_a0))
        self.lift_z = np.where(self.stance, self.ankle_h[:, None], (self.ankle_h + rise)[:, None])
        swing = self._swing(positions, fwd, lat, local, stride, duty, walk_w)
        return self._pose(stride, duty, walk_w, swing)

    def _gait_scalars(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stride length, stance fraction and walking weight (0 standing .. 1 walking) at the speed."""
        v = np.maximum(self.vs, 0.1)
        stride = 2.0 * np.sqrt(60.0 * self.params["walk_ratio"] * v)
        duty = np.clip(self.params["duty"] - 0.05 * (self.vs - self.speed_ref), 0.54, 0.68)
        walk_w = _smoothstep((self.vs - MIN_SPEED) / (WALK_SPEED_FULL - MIN_SPEED))
        return stride, duty, walk_w

    def _lateral(self, walk_w: np.ndarray) -> np.ndarray:
        """Foot offset from the root path: under the hips when standing, half the step width walking."""
        return self.hip_lat + (self.foot_lat - self.hip_lat) * walk_w

    def _bounce(self, stride: np.ndarray, walk_w: np.ndarray) -> np.ndarray:
        step = 0.5 * stride
        return self.params["bounce_gain"] * step * step / (8.0 * self.leg) * walk_w

    def _front_offset(self, stride: np.ndarray, walk_w: np.ndarray) -> np.ndarray:
        """How far ahead of the root path a foot lands: part of a step, less if the leg cannot reach."""
        hip_low = self.hip_mid - self._bounce(stride, walk_w)
        vertical = hip_low - self.ankle_h
        lateral = self.hip_lat - self.foot_lat
        reach2 = (REACH * self.leg) ** 2 - vertical**2 - lateral**2
        return np.minimum(FRONT_FRACTION * 0.5 * stride, np.sqrt(np.maximum(reach2, 0.0)))

    def _swing(self, positions: np.ndarray, fwd_v: np.ndarray, lat: np.ndarray, local: np.ndarray,
               stride: np.ndarray, duty: np.ndarray, walk_w: np.ndarray, events: bool = False) -> np.ndarray:
        """Swing-foot ankles (N, 2, 3) toward the predicted touchdown; with ``events``, plant the feet
        that just landed there and remember where lifting feet left the floor."""
        n = self.n
        d_front = self._front_offset(stride, walk_w) * walk_w
        stance = local < duty[:, None]
        lat_off = self._lateral(walk_w)[:, None] * self.side
        # Touchdown point relative to the root path, and, ``remaining`` ahead, in the world.
        land_rel = d_front[:, None, None] * fwd_v[:, None, :] + lat_off[..., None] * lat[:, None, :]
        if events:
            landed = stance & ~self.stance
            lifted = ~stance & self.stance
            if landed.any():
                self.planted[landed, :2] = (positions[:, None, :] + land_rel)[landed]
                self.planted[landed, 2] = np.broadcast_to(self.ankle_h[:, None], (n, 2))[landed]
                self.foot_dir[landed] = np.broadcast_to(fwd_v[:, None, :], (n, 2, 2))[landed]
            if lifted.any():
                self.lift_rel[lifted] = (self._ankles[..., :2] - positions[:, None, :])[lifted]
                self.lift_z[lifted] = self._ankles[..., 2][lifted]
            self.stance = stance
        # The swing path is laid out relative to the moving root, from where the foot lifted to where it
        # lands, so it stays under the hip and within the leg's reach.
        s = np.clip((local - duty[:, None]) / (1.0 - duty[:, None]), 0.0, 1.0)
        e = _min_jerk(s)
        swing = np.empty((n, 2, 3))
        swing[..., :2] = positions[:, None, :] + self.lift_rel + (land_rel - self.lift_rel) * e[..., None]
        lift_height = self.params["clearance"][:, None] * (0.3 + 0.7 * walk_w[:, None])
        swing[..., 2] = self.lift_z + (self.ankle_h[:, None] - self.lift_z) * e + lift_height * _lift_bump(s)
        return swing

    def step(self, dt: float, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """Advance by ``dt`` s to ground root ``positions`` (N, 2) moving at ``velocities`` (N, 2) m/s;
        returns the (N, 16, 3) world joints."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        n = self.n
        positions = _check_array("positions", positions, (n, 2))
        velocities = _check_array("velocities", velocities, (n, 2))
        delta = positions - self.pos
        dist = np.hypot(delta[:, 0], delta[:, 1])
        self.pos = positions.copy()
        speed = np.hypot(velocities[:, 0], velocities[:, 1])
        self.vs += (speed - self.vs) * (1.0 - np.exp(-dt / SPEED_TAU))
        moving = speed > MIN_SPEED
        target = np.where(moving, np.arctan2(velocities[:, 1], velocities[:, 0]), self.heading)
        turn = np.mod(target - self.heading + np.pi, TWO_PI) - np.pi
        self.heading = self.heading + turn * (1.0 - np.exp(-dt / HEADING_TAU))
        self.t += dt
        stride, duty, walk_w = self._gait_scalars()
        # A walker who slows down keeps stepping until both feet are down beside each other.
        lat = np.stack([-np.sin(self.heading), np.cos(self.heading)], axis=-1)
        home = positions[:, None, :] + (self._lateral(walk_w)[:, None] * self.side)[..., None] * lat[:, None, :]
        off_home = np.hypot(*np.moveaxis(self.planted[..., :2] - home, -1, 0)) > SETTLED_DISTANCE
        unsettled = ~np.all(self.stance, axis=1) | np.any(off_home, axis=1)
        advance = np.maximum(dist / stride, unsettled * (1.0 - walk_w) * FINISH_STEP_RATE * dt)
        self.phase = np.mod(self.phase + advance, 1.0)
        local = np.mod(self.phase[:, None] - FOOT_OFFSETS, 1.0)
        body_fwd = np.stack([np.cos(self.heading), np.sin(self.heading)], axis=-1)
        fwd_v = np.where(moving[:, None], velocities / np.maximum(speed, 1e-9)[:, None], body_fwd)
        swing = self._swing(positions, fwd_v, lat, local, stride, duty, walk_w, events=True)
        return self._pose(stride, duty, walk_w, swing)

    # --- posing ----------------------------------------------------------------------------
    def _pose(self, stride: np.ndarray, duty: np.ndarray, walk_w: np.ndarray,
              swing: np.ndarray) -> np.ndarray:
        n = self.n
        local = np.mod(self.phase[:, None] - FOOT_OFFSETS, 1.0)
        out = np.empty((n, N_JOINTS, 3))
        ph = TWO_PI * self.phase
        cos1, sin1 = np.cos(ph), np.sin(ph)
        h = self.heading
        # Irregularity: band-limited noise, unit SD per channel, times the person's jitter.
        noise = np.sin(TWO_PI * self.noise_freq * self.t[:, None, None] + self.noise_phase).sum(axis=-1)
        noise *= (self.jitter * (0.25 + 0.75 * walk_w) / np.sqrt(0.5 * self.N_NOISE))[:, None]
        # Pelvis.
        bounce = self._bounce(stride, walk_w)
        hip_z = self.hip_stand + (self.hip_mid - self.hip_stand) * walk_w
        hip_z = hip_z - bounce * 0.5 * (1.0 + np.cos(2.0 * ph - TWO_PI * 0.1))
        sway = self.params["sway"] * np.clip(np.sqrt(1.3 / np.maximum(self.vs, 0.1)), 0.7, 1.6) * walk_w
        lat = np.stack([-np.sin(h), np.cos(h)], axis=-1)
        root_xy = self.pos + (sway * sin1)[:, None] * lat
        out[:, 0, :2] = root_xy
        out[:, 0, 2] = hip_z + self.body["pelvis_height"]
        yaw_p = h - self.pelvis_rot * walk_w * cos1
        roll_p = self.pelvis_obl * walk_w * sin1
        cy, sy = np.cos(yaw_p), np.sin(yaw_p)
        for j, side in ((10, 1.0), (13, -1.0)):
            y_loc = side * self.hip_lat * np.cos(roll_p) + self.body["pelvis_height"] * np.sin(roll_p)
            z_loc = side * self.hip_lat * np.sin(roll_p) - self.body["pelvis_height"] * np.cos(roll_p)
            out[:, j, 0] = root_xy[:, 0] - y_loc * sy
            out[:, j, 1] = root_xy[:, 1] + y_loc * cy
            out[:, j, 2] = out[:, 0, 2] + z_loc
        hips = out[:, [10, 13], :]  # (N, 2, 3)
        # Ankles: planted (with heel rise) in stance, on the swing path otherwise.
        ankles = np.where(self.stance[..., None], self._stance_ankles(hips, local, duty, walk_w), swing)
        knee_dir = np.stack([cy, sy, np.zeros(n)], axis=-1)
        knees, ankles = self._leg_ik(hips, ankles, knee_dir)
        self._ankles = ankles
        out[:, [11, 14], :] = knees
        out[:, [12, 15], :] = ankles
        # Trunk and head (forward kinematics).
        yaw_t = h + self.thorax_rot * walk_w * cos1
        pitch = self.trunk + noise[:, 0] + np.radians(1.0) * walk_w * np.cos(2.0 * ph)
        yaw_low = 0.5 * (yaw_p + yaw_t)
        head_pitch = pitch + self.head + noise[:, 1]
        for j, parent, length, yaw, pit in ((1, 0, self.body["lower_trunk"], yaw_low, pitch),
                                            (2, 1, self.body["upper_trunk"], yaw_t, pitch),
                                            (3, 2, self.body["neck_head"], h, head_pitch)):
            sp = np.sin(pit)
            out[:, j, 0] = out[:, parent, 0] + length * sp * np.cos(yaw)
            out[:, j, 1] = out[:, parent, 1] + length * sp * np.sin(yaw)
            out[:, j, 2] = out[:, parent, 2] + length * np.cos(pit)
        ct, st = np.cos(yaw_t), np.sin(yaw_t)
        sp, cp = np.sin(pitch), np.cos(pitch)
        drop = self.body["shoulder_drop"]
        arm_amp = self.arm_amp * np.clip(self.vs / self.speed_ref, 0.0, 1.6) ** ARM_SPEED_EXPONENT
        arm_amp = arm_amp * walk_w
        for sh, el, ha, side, chan, arm_phase in ((4, 5, 6, 1.0, 2, np.pi), (7, 8, 9, -1.0, 3, 0.0)):
            # Shoulder on the thorax: (0, side * w, -drop) pitched then yawed.
            xl, yl, zl = -drop * sp, side * self.body["shoulder_half_width"], -drop * cp
            out[:, sh, 0] = out[:, 2, 0] + xl * ct - yl * st
            out[:, sh, 1] = out[:, 2, 1] + xl * st + yl * ct
            out[:, sh, 2] = out[:, 2, 2] + zl
            swing_c = np.cos(ph - arm_phase - 0.05 * TWO_PI)
            flex = arm_amp * swing_c + noise[:, chan]
            elbow = self.elbow_mean + 0.5 * arm_amp * swing_c
            ca, sa = np.cos(self.abduction), side * np.sin(self.abduction)
            for joint, parent, length, ang in ((el, sh, self.body["upper_arm"], flex),
                                               (ha, el, self.body["forearm"], flex + elbow)):
                xl, zl = np.sin(ang) * ca, -np.cos(ang) * ca
                out[:, joint, 0] = out[:, parent, 0] + length * (xl * ct - sa * st)
                out[:, joint, 1] = out[:, parent, 1] + length * (xl * st + sa * ct)
                out[:, joint, 2] = out[:, parent, 2] + length * zl
        return out

    def _stance_ankles(self, hips: np.ndarray, local: np.ndarray, duty: np.ndarray,
                       walk_w: np.ndarray) -> np.ndarray:
        """Planted ankles, rolled about the ball of the foot where the hip is out of reach.

        In pre-swing (the last ``PRESWING`` of stance) the usable reach shrinks to the leg length at
        the toe-off knee flexion, so the knee bends and the heel rises before the foot lifts.
        """
        planted = self.planted
        u = self.foot_dir  # (N, 2, 2) horizontal foot direction
        r = self.ball_r[:, None]
        a0 = self.ball_a0[:, None]
        ball_xy = planted[..., :2] + self.ball_dx[:, None, None] * u
        rel_xy = hips[..., :2] - ball_xy
        h_u = (rel_xy * u).sum(axis=-1)
        h_z = hips[..., 2]
        norm2 = (rel_xy * rel_xy).sum(axis=-1) + h_z * h_z
        full = REACH * self.leg[:, None]
        toe_off = full + (self.leg_toe_off[:, None] - full) * walk_w[:, None]
        pre = _smoothstep((local - (duty[:, None] - PRESWING)) / PRESWING)
        reach = full + (toe_off - full) * pre
        d0 = np.linalg.norm(hips - planted, axis=-1)
        k = (reach * reach - norm2 - r * r) / (2.0 * r)
        rho = np.hypot(h_u, h_z)
        gamma = np.arccos(np.clip(k / rho, -1.0, 1.0)) - np.arctan2(h_z, h_u)
        theta = np.where(d0 > reach, np.clip(gamma - a0, 0.0, MAX_HEEL_RISE), 0.0)
        g = a0 + theta
        ankles = np.empty_like(planted)
        ankles[..., :2] = ball_xy - (r * np.cos(g))[..., None] * u
        ankles[..., 2] = r * np.sin(g)
        return ankles

    def _leg_ik(self, hips: np.ndarray, ankles: np.ndarray,
                knee_dir: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Two-link IK, knee toward ``knee_dir``; a target out of reach is pulled in along the leg line."""
        a, b = self.thigh[:, None], self.shin[:, None]
        d = ankles - hips
        length = np.linalg.norm(d, axis=-1)
        u = d / np.maximum(length, 1e-9)[..., None]
        length = np.clip(length, np.abs(a - b) + 1e-3, 0.9999 * (a + b))
        ankles = hips + u * length[..., None]
        cos_a = (a * a + length * length - b * b) / (2.0 * a * length)
        sin_a = np.sqrt(np.maximum(1.0 - cos_a * cos_a, 0.0))
        k = knee_dir[:, None, :]
        nrm = k - (k * u).sum(axis=-1, keepdims=True) * u
        nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-9)
        knees = hips + a[..., None] * (cos_a[..., None] * u + sin_a[..., None] * nrm)
        return knees, ankles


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
