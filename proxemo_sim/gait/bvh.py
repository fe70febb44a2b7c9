"""BVH motion files: import to the 16-joint skeleton (z up, metres) and export of our gaits.

Import reads any valid BVH hierarchy: per-joint channel lists with position and rotation channels in any
order (so any Euler order, applied intrinsically in the listed order, as BVH defines), End Sites, any frame
time, CRLF or LF line ends. Forward kinematics runs over all frames at once, joint by joint. A position
channel sets that coordinate of the joint's local translation (replacing the OFFSET value, as Blender and
three.js read it). The BVH joints are matched to the 16 joints by name (CMU, Daz, Mixamo-like, ``_L`` /
``l_`` / ``Left`` conventions), or by an explicit ``mapping``. Units are detected from the leg length
(metres, centimetres, millimetres or the CMU "MB" unit), y up is turned into the simulator's z up
(:func:`proxemo_sim.gait.views.yup_to_zup`), and frames can be resampled to a target rate.

Export writes our (T, 16, 3) gaits in centimetres, y up. Every joint carries position channels, so the file
reproduces the joints exactly whatever the bone lengths; the rotations turn each joint's rest bone onto its
actual bone, so viewers that ignore non-root translations still show the right pose.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from proxemo_sim.files import atomic_write_text
from proxemo_sim.gait.skeleton import JOINT_INDEX, JOINT_NAMES, N_JOINTS, PARENTS
from proxemo_sim.gait.views import yup_to_zup, zup_to_yup

UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "mb": 0.056444}
"""Metres per file unit. "mb": CMU's MotionBuilder-friendly BVH unit, (1 / 0.45) inch."""

TYPICAL_LEG_M = 0.85
"""Hip-to-ankle length of an adult in metres, used to guess the unit of a file."""

LEAD_IN_FACTOR = 1.5
"""A leading frame step faster than this many times the clip's median step is not part of the motion."""

MAX_DEPTH = 256
"""Deepest joint nesting read (real skeletons are under 40 deep); deeper files are refused, not recursed."""

FRAME_TIME_RANGE = (1e-4, 60.0)
"""Accepted Frame Time in seconds: 10 kHz down to one frame a minute."""

MAX_COORDINATE_M = 1e4
"""Joints farther than this from the origin (in metres, after the unit is applied) are not a recording."""

POSITION_CHANNELS = ("xposition", "yposition", "zposition")
ROTATION_CHANNELS = ("xrotation", "yrotation", "zrotation")

# Name stems that identify each of the 16 joints, best first. Side-specific joints use the stem left after
# the side marker has been removed (see _split_side). "shoulder" comes after "arm": in CMU files
# LeftShoulder is the clavicle and LeftArm the shoulder joint; "leg" is CMU's shin (LeftLeg).
_STEMS: dict[str, tuple[str, ...]] = {
    "root": ("hips", "hip", "pelvis", "root"),
    "spine": ("spine1", "chest", "spine", "abdomen", "spine2", "torso", "upperchest", "lowerback"),
    "neck": ("neck1", "neck"),
    "head": ("head",),
    "shoulder": ("upperarm", "arm", "shldr", "humerus", "shoulder"),
    "elbow": ("forearm", "lowerarm", "elbow", "lowarm"),
    "hand": ("hand", "wrist"),
    "hip": ("upleg", "upperleg", "thigh", "femur", "hip"),
    "knee": ("leg", "lowerleg", "shin", "knee", "calf", "lowleg"),
    "foot": ("foot", "ankle"),
}


class BvhError(ValueError):
    """A malformed BVH file; the message names the file and the line."""


@dataclass
class BvhMotion:
    """A BVH motion on the 16-joint skeleton.

    joints: (T, 16, 3) float64, z up, metres. fps: frame rate of ``joints``. source: the file read.
    names: the mapping used, our joint name -> BVH joint name (or names, averaged). units: the unit of
    the file ("m", "cm", "mm", "mb"); scale: metres per file unit; start_frame: file frames dropped.
    """

    joints: np.ndarray
    fps: float
    source: str
    names: dict[str, str | tuple[str, ...]]
    units: str = "m"
    scale: float = 1.0
    start_frame: int = 0
    all_names: tuple[str, ...] = field(default=(), repr=False)


@dataclass
class _Node:
    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    first_channel: int
    is_end: bool
    line: int


@dataclass
class _Bvh:
    nodes: list[_Node]
    frame_time: float
    motion: np.ndarray  # (T, n_channels) float64


# ---------------------------------------------------------------------------------------------- parsing


def _tokens(lines: list[str]):
    """Yield (token, line number, rest of that line's tokens) for the hierarchy part."""
    for number, line in enumerate(lines, start=1):
        parts = line.replace("{", " { ").replace("}", " } ").split()
        for i, tok in enumerate(parts):
            yield tok, number, parts[i + 1:]


class _Parser:
    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        self.source = source
        self.stream = _tokens(self.lines)
        self.skip = 0
        self.line = 0
        self.nodes: list[_Node] = []
        self.n_channels = 0

    def error(self, message: str, line: int | None = None) -> BvhError:
        return BvhError(f"{self.source}: line {self.line if line is None else line}: {message}")

    def next(self, expected: str) -> tuple[str, list[str]]:
        while True:
            try:
                tok, self.line, rest = next(self.stream)
            except StopIteration:
                raise self.error(f"unexpected end of file; expected {expected}", len(self.lines)) from None
            if self.skip:
                self.skip -= 1
                continue
            return tok, rest

    def expect(self, word: str) -> None:
        tok, _ = self.next(repr(word))
        if tok.lower() != word.lower():
            raise self.error(f"expected {word!r}, got {tok!r}")

    def number(self, what: str) -> float:
        tok, _ = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"expected a number for {what}, got {tok!r}") from None
        if not np.isfinite(value):
            raise self.error(f"{what} is {tok!r}; expected a finite number")
        return value

    def parse(self) -> _Bvh:
        self.expect("HIERARCHY")
        tok, rest = self.next("ROOT")
        if tok.upper() != "ROOT":
            raise self.error(f"expected 'ROOT', got {tok!r}")
        self.joint(rest, parent=-1)
        tok, _ = self.next("MOTION")
        if tok.upper() == "ROOT":
            raise self.error("a second ROOT; only files with one skeleton are supported")
        if tok.upper() != "MOTION":
            raise self.error(f"expected 'MOTION' after the hierarchy, got {tok!r}")
        self.expect("Frames:")
        frames_line = self.line
        n_frames = self.number("the frame count")
        if n_frames < 0 or n_frames != int(n_frames):
            raise self.error(f"Frames: must be a non-negative integer, got {n_frames}")
        self.expect("Frame")
        self.expect("Time:")
        frame_time = self.number("the frame time")
        if frame_time <= 0:
            raise self.error(f"Frame Time: must be positive seconds, got {frame_time}")
        low, high = FRAME_TIME_RANGE
        if not low <= frame_time <= high:
            raise self.error(f"Frame Time: {frame_time} s is outside {low}..{high} s")
        motion = self.motion(self.line, int(n_frames), frames_line)
        return _Bvh(self.nodes, frame_time, motion)

    def joint(self, rest: list[str], parent: int, depth: int = 0) -> None:
        if depth > MAX_DEPTH:
            raise self.error(f"joints nested more than {MAX_DEPTH} levels deep")
        name_tokens = rest[: rest.index("{")] if "{" in rest else rest
        if not name_tokens:
            raise self.error("a joint without a name")
        name = " ".join(name_tokens)
        self.skip = len(name_tokens)  # the name's tokens are still in the stream
        line = self.line
        if any(n.name == name and not n.is_end for n in self.nodes):
            raise self.error(f"joint name {name!r} used twice")
        self.expect("{")
        # OFFSET and CHANNELS (optional: no channels) in either order, before any child.
        offset: np.ndarray | None = None
        channels: tuple[str, ...] | None = None
        index: int | None = None
        while True:
            tok, rest = self.next("OFFSET, CHANNELS, JOINT, End Site or '}'")
            word = tok.upper()
            if word in ("OFFSET", "CHANNELS"):
                if index is not None:
                    raise self.error(f"{word} of joint {name!r} after its child joints")
                if (offset if word == "OFFSET" else channels) is not None:
                    raise self.error(f"{word} given twice for joint {name!r}")
                if word == "OFFSET":
                    offset = self.offset()
                else:
                    channels = self.channels(name)
            elif word in ("JOINT", "END", "}"):
                if index is None:
                    if offset is None:
                        raise self.error(f"joint {name!r} has no OFFSET")
                    index = len(self.nodes)
                    channels = channels or ()
                    self.nodes.append(_Node(name, parent, offset, channels, self.n_channels, False, line))
                    self.n_channels += len(channels)
                if word == "JOINT":
                    self.joint(rest, parent=index, depth=depth + 1)
                elif word == "END":
                    self.expect("Site")
                    self.end_site(index)
                else:
                    return
            else:
                raise self.error(
                    f"expected OFFSET, CHANNELS, JOINT, End Site or '}}' in joint {name!r}, got {tok!r}")

    def offset(self) -> np.ndarray:
        return np.array([self.number("OFFSET x"), self.number("OFFSET y"), self.number("OFFSET z")])

    def channels(self, name: str) -> tuple[str, ...]:
        count = self.number("the channel count")
        if count != int(count) or not 0 <= count <= 6:
            raise self.error(f"CHANNELS count must be an integer 0..6, got {count}")
        channels: list[str] = []
        for _ in range(int(count)):
            tok, _ = self.next("a channel name")
            low = tok.lower()
            if low not in POSITION_CHANNELS + ROTATION_CHANNELS:
                raise self.error(f"unknown channel {tok!r}; expected X/Y/Z position or rotation")
            if low in channels:
                raise self.error(f"channel {tok!r} listed twice for joint {name!r}")
            channels.append(low)
        return tuple(channels)

    def end_site(self, parent: int) -> None:
        line = self.line
        self.expect("{")
        self.expect("OFFSET")
        offset = self.offset()
        self.expect("}")
        name = f"{self.nodes[parent].name}_end"
        self.nodes.append(_Node(name, parent, offset, (), self.n_channels, True, line))

    def motion(self, time_line: int, n_frames: int, frames_line: int) -> np.ndarray:
        rows: list[list[str]] = []
        numbers: list[int] = []
        for number in range(time_line + 1, len(self.lines) + 1):
            parts = self.lines[number - 1].split()
            if not parts:
                continue
            if len(rows) == n_frames:
                raise self.error(f"more frame lines than 'Frames: {n_frames}' (line {frames_line})", number)
            if len(parts) != self.n_channels:
                raise self.error(
                    f"frame has {len(parts)} numbers; the hierarchy has {self.n_channels} channels", number)
            rows.append(parts)
            numbers.append(number)
        if len(rows) != n_frames:
            raise self.error(f"'Frames: {n_frames}' but the file has {len(rows)} frame lines", frames_line)
        if n_frames == 0:
            raise self.error("the file has no frames", frames_line)
        try:
            motion = np.array(rows, dtype=float)  # one conversion for the whole block
        except ValueError:
            for parts, number in zip(rows, numbers, strict=True):  # find the line to name
                bad = next((p for p in parts if not _is_number(p)), None)
                if bad is not None:
                    raise self.error(f"frame value {bad!r} is not a number", number) from None
            # Python's float() accepts a few spellings numpy does not (e.g. "1_0").
            raise self.error("frame values are not all plain decimal numbers", numbers[0]) from None
        finite = np.isfinite(motion).all(axis=1)
        if not finite.all():
            raise self.error("frame contains NaN or infinite values", numbers[int(np.argmin(finite))])
        return motion


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _parse(path: Path) -> _Bvh:
    data = path.read_bytes()
    if b"\0" in data:
        raise BvhError(f"{path}: a binary file, not BVH text")
    try:
        text = data.decode("utf-8-sig")  # tolerate a byte-order mark
    except UnicodeDecodeError:
        text = data.decode("latin-1")  # joint names from old tools; the rest is ASCII
    return _Parser(text, str(path)).parse()


# ----------------------------------------------------------------------------------- forward kinematics


def _forward_kinematics(bvh: _Bvh, wanted: list[int] | None = None) -> np.ndarray:
    """(T, n_nodes, 3) global positions in file units, all frames at once.

    With ``wanted`` (node indices) only those nodes and their ancestors are computed (fingers and eyes
    are skipped); the other rows stay zero.
    """
    motion = bvh.motion
    t = len(motion)
    needed = np.ones(len(bvh.nodes), dtype=bool)
    if wanted is not None:
        needed[:] = False
        for j in wanted:
            while j >= 0 and not needed[j]:
                needed[j] = True
                j = bvh.nodes[j].parent
    positions = np.zeros((t, len(bvh.nodes), 3))
    rotations = np.zeros((t, len(bvh.nodes), 3, 3))
    for j, node in enumerate(bvh.nodes):
        if not needed[j]:
            continue
        local_t = np.broadcast_to(node.offset, (t, 3)).copy()
        rot_axes = ""
        rot_cols = []
        for k, ch in enumerate(node.channels):
            col = motion[:, node.first_channel + k]
            if ch in POSITION_CHANNELS:
                local_t[:, POSITION_CHANNELS.index(ch)] = col
            else:
                rot_axes += ch[0].upper()
                rot_cols.append(col)
        if rot_axes:
            # Upper-case axes: intrinsic rotations in the listed order, R = R_1 R_2 R_3 (BVH semantics).
            local_r = Rotation.from_euler(rot_axes, np.stack(rot_cols, axis=1), degrees=True).as_matrix()
        else:
            local_r = np.broadcast_to(np.eye(3), (t, 3, 3))
        if node.parent < 0:
            positions[:, j] = local_t
            rotations[:, j] = local_r
        else:
            parent_r = rotations[:, node.parent]
            positions[:, j] = positions[:, node.parent] + np.einsum("tij,tj->ti", parent_r, local_t)
            rotations[:, j] = parent_r @ local_r
    return positions


# ------------------------------------------------------------------------------------------ retargeting


_SIDE_PATTERNS = (
    (re.compile(r"^(left|right)[_\.\- ]?(.+)$", re.I), 1, 2),
    (re.compile(r"^(.+?)[_\.\- ]?(left|right)$", re.I), 2, 1),
    (re.compile(r"^([lr])[_\.\- ](.+)$", re.I), 1, 2),
    (re.compile(r"^(.+)[_\.\- ]([lr])$", re.I), 2, 1),
    (re.compile(r"^([lrLR])([A-Z].*)$"), 1, 2),  # CMU LHipJoint, Daz lThigh
)


def _split_side(name: str) -> tuple[str | None, str]:
    """('l' | 'r' | None, normalised stem) of a joint name, e.g. 'mixamorig:LeftUpLeg' -> ('l', 'upleg')."""
    base = name.rsplit(":", 1)[-1].rsplit("|", 1)[-1].strip()
    for pattern, side_group, stem_group in _SIDE_PATTERNS:
        m = pattern.match(base)
        if m:
            side = m.group(side_group)[0].lower()
            return side, _normalise(m.group(stem_group))
    return None, _normalise(base)


def _normalise(text: str) -> str:
    return re.sub(r"[^a-z0-9]", "", text.lower())


def auto_mapping(names: list[str]) -> dict[str, str]:
    """Our joint name -> BVH joint name for the joints found by name (possibly fewer than 16)."""
    parsed = [(_split_side(n), n) for n in names]
    mapping: dict[str, str] = {}
    for target in JOINT_NAMES:
        side, stem_key = (None, target) if target in ("root", "spine", "neck", "head") else (
            target[0], target[2:])
        for stem in _STEMS[stem_key]:
            hit = next((n for (s, st), n in parsed if s == side and st == stem), None)
            if hit is not None:
                mapping[target] = hit
                break
    return mapping


def _resolve_mapping(bvh: _Bvh, mapping: dict | None, source: str) -> dict[str, str | tuple[str, ...]]:
    joint_names = [n.name for n in bvh.nodes if not n.is_end]
    all_names = [n.name for n in bvh.nodes]
    resolved: dict[str, str | tuple[str, ...]] = dict(auto_mapping(joint_names))
    if mapping is not None and not _is_mapping(mapping):
        raise ValueError(f"{source}: mapping must be a dict of our joint name -> BVH joint name or list of "
                         f"names, got {mapping!r:.200}")
    if mapping:
        bad_keys = sorted(set(mapping) - set(JOINT_NAMES))
        if bad_keys:
            raise ValueError(f"{source}: mapping keys {bad_keys} are not joint names; expected keys from "
                             f"{JOINT_NAMES}")
        explicit = {k: v if isinstance(v, str) else tuple(v) for k, v in mapping.items()}
        listed = [n for v in explicit.values() for n in ((v,) if isinstance(v, str) else v)]
        bad_values = sorted({n for n in listed if n not in all_names})
        if bad_values or any(v == () for v in explicit.values()):
            raise ValueError(f"{source}: mapping names {bad_values} are not in the file; it has {all_names}")
        resolved.update(explicit)
    missing = [j for j in JOINT_NAMES if j not in resolved]
    if missing:
        raise ValueError(
            f"{source}: could not match joints {missing} by name; pass mapping={{our name: BVH name}} "
            f"(the file's joints are {joint_names})"
        )
    used = list(resolved.values())
    dup = sorted({v for v in used if used.count(v) > 1})
    if dup:
        raise ValueError(f"{source}: BVH joints {dup} are mapped to more than one of our joints: {resolved}")
    return {j: resolved[j] for j in JOINT_NAMES}


def _is_mapping(mapping) -> bool:
    return isinstance(mapping, dict) and all(
        isinstance(k, str) and (isinstance(v, str) or (isinstance(v, (list, tuple)) and
                                                       all(isinstance(n, str) for n in v)))
        for k, v in mapping.items())


def _detect_units(joints16: np.ndarray, source: str) -> str:
    """The unit whose scale makes the median hip-to-ankle length closest (in ratio) to an adult's."""
    legs = []
    for side in "lr":
        hip, knee, foot = (joints16[:, JOINT_INDEX[f"{side}_{j}"]] for j in ("hip", "knee", "foot"))
        legs.append(np.linalg.norm(knee - hip, axis=-1) + np.linalg.norm(foot - knee, axis=-1))
    leg = float(np.median(np.concatenate(legs)))
    if not leg > 0:
        raise ValueError(f"{source}: cannot detect units: the legs have zero length; pass units explicitly")
    return min(UNIT_SCALES, key=lambda u: abs(np.log(leg * UNIT_SCALES[u] / TYPICAL_LEG_M)))


MAX_RESAMPLED_FRAMES = 100_000
"""Most frames a resampling may make (about 55 minutes at 30 fps): a few kilobytes of file with a long frame
time would otherwise ask for gigabytes."""


def resample(joints: np.ndarray, fps: float, target_fps: float,
             max_frames: int = MAX_RESAMPLED_FRAMES) -> np.ndarray:
    """Linear resampling of (T, ...) frames from fps to target_fps over the same time span; refused, before
    anything is allocated, when it would make more than ``max_frames`` frames."""
    if not (target_fps > 0 and np.isfinite(target_fps)):
        raise ValueError(f"target fps must be a positive number, got {target_fps}")
    t = len(joints)
    if t < 2 or target_fps == fps:
        return joints.copy()
    n_out = int(np.floor((t - 1) / fps * target_fps + 1e-9)) + 1
    if n_out > max_frames:
        raise ValueError(f"{t} frames at {fps:g} fps span {(t - 1) / fps:.0f} s, {n_out} frames at {target_fps:g} fps; "
                         f"at most {max_frames} are made (check the file's frame time or --fps)")
    pos = np.arange(n_out) * (fps / target_fps)
    lo = np.minimum(np.floor(pos).astype(int), t - 2)
    w = (pos - lo).reshape((-1,) + (1,) * (joints.ndim - 1))
    return joints[lo] * (1.0 - w) + joints[lo + 1] * w


def _snap_fps(frame_time: float) -> float:
    # Frame times are written with few digits (".0083333"); snap to the nearest whole rate within 0.05%.
    fps = 1.0 / frame_time
    return float(round(fps)) if abs(fps - round(fps)) < 5e-4 * fps else fps


def detect_lead_in(joints: np.ndarray, factor: float = LEAD_IN_FACTOR) -> int:
    """Number of leading frames that are not part of the motion: the first steps whose fastest joint moves
    more than ``factor`` times the clip's median. This catches the CMU MB reference pose (one jump) and the
    Daz T-pose blend (arms swinging down over ~5 frames)."""
    if len(joints) < 3:
        return 0
    step = np.linalg.norm(np.diff(joints, axis=0), axis=-1).max(axis=1)
    fast = step > factor * np.median(step)
    lead = int(np.argmin(fast)) if not fast.all() else len(fast)
    return min(lead, len(joints) - 1)


def load_bvh(
    path,
    mapping: dict[str, str | list[str]] | None = None,
    fps: float | None = None,
    start_frame: int | str = 0,
    units: str = "auto",
    up: str = "y",
) -> BvhMotion:
    """Read a BVH file onto the 16-joint skeleton: (T, 16, 3) metres, z up.

    mapping: our joint name -> BVH joint (or End Site, named '<joint>_end') name, or a list of names
    whose mean is taken, for joints the name rules miss or get wrong; the rest are matched by name.
    fps: resample to this rate (None keeps the file's). start_frame: drop that many file frames at the
    start (CMU MB files: 1, the reference pose; CMU Daz files: 6, the T-pose blend), or "auto" for
    :func:`detect_lead_in`. units: "auto" (from the leg length), or one of UNIT_SCALES. up: the file's
    up axis, "y" or "z".
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"BVH file {path} not found")
    if units != "auto" and units not in UNIT_SCALES:
        raise ValueError(f"units must be 'auto' or one of {tuple(UNIT_SCALES)}, got {units!r}")
    if up not in ("y", "z"):
        raise ValueError(f"up must be 'y' or 'z', got {up!r}")
    if start_frame != "auto" and (isinstance(start_frame, (bool, str)) or start_frame != int(start_frame)):
        raise ValueError(f"start_frame must be a frame count or 'auto', got {start_frame!r}")
    bvh = _parse(path)
    names = _resolve_mapping(bvh, mapping, str(path))
    index = {n.name: i for i, n in enumerate(bvh.nodes)}
    sources = [[index[n] for n in ((v,) if isinstance(v, str) else v)]
               for v in (names[j] for j in JOINT_NAMES)]
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported just below
        fk = _forward_kinematics(bvh, wanted=[i for group in sources for i in group])
        # A joint mapped to several BVH nodes sits at their mean (e.g. the head centre between the Head
        # joint and its End Site).
        joints = np.stack([fk[:, group].mean(axis=1) for group in sources], axis=1)
    if not np.isfinite(joints).all():
        raise BvhError(f"{path}: joint positions overflow (offsets or position channels too large)")
    start = detect_lead_in(joints) if start_frame == "auto" else int(start_frame)
    if not 0 <= start < len(joints):
        raise ValueError(f"{path}: start_frame {start_frame} is outside the file's {len(joints)} frames")
    joints = joints[start:]
    if units == "auto":
        units = _detect_units(joints, str(path))
    scale = UNIT_SCALES[units]
    joints = joints * scale
    if not np.all(np.abs(joints) <= MAX_COORDINATE_M):  # also catches overflow to inf / nan
        raise BvhError(f"{path}: joint positions reach beyond {MAX_COORDINATE_M:g} m (offsets or position "
                       f"channels too large for units {units!r})")
    if up == "y":
        joints = yup_to_zup(joints)
    src_fps = _snap_fps(bvh.frame_time)
    out_fps = src_fps if fps is None else float(fps)
    joints = resample(joints, src_fps, out_fps)
    return BvhMotion(joints=joints, fps=out_fps, source=str(path), names=names, units=units, scale=scale,
                     start_frame=start, all_names=tuple(n.name for n in bvh.nodes))


# ---------------------------------------------------------------------------------------------- export

# Rest pose of the export (y up, facing +z, left = +x), as unit bone directions parent -> joint.
_REST_DIRECTIONS = {
    "spine": (0, 1, 0), "neck": (0, 1, 0), "head": (0, 1, 0),
    "l_shoulder": (1, 0, 0), "l_elbow": (0, -1, 0), "l_hand": (0, -1, 0),
    "r_shoulder": (-1, 0, 0), "r_elbow": (0, -1, 0), "r_hand": (0, -1, 0),
    "l_hip": (1, 0, 0), "l_knee": (0, -1, 0), "l_foot": (0, -1, 0),
    "r_hip": (-1, 0, 0), "r_knee": (0, -1, 0), "r_foot": (0, -1, 0),
}
# The child whose bone a joint's rotation aligns; leaves keep their parent's orientation.
_PRIMARY_CHILD = {"spine": "neck", "neck": "head", "l_shoulder": "l_elbow", "l_elbow": "l_hand",
                  "r_shoulder": "r_elbow", "r_elbow": "r_hand", "l_hip": "l_knee", "l_knee": "l_foot",
                  "r_hip": "r_knee", "r_knee": "r_foot"}
_END_SITES = {"head": (0.0, 10.0, 0.0), "l_hand": (0.0, -8.0, 0.0), "r_hand": (0.0, -8.0, 0.0),
              "l_foot": (0.0, -3.0, 12.0), "r_foot": (0.0, -3.0, 12.0)}  # cm
_EXPORT_CHANNELS = "Xposition Yposition Zposition Zrotation Yrotation Xrotation"


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise ValueError("save_bvh: two joints coincide (zero-length bone); cannot orient the skeleton")
    return v / n


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) smallest rotations taking unit vectors a to unit vectors b (T, 3)."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * b, axis=-1)
    angle = np.arctan2(s, c)
    # Opposite vectors: any axis perpendicular to a will do.
    fallback = np.cross(a, np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    axis = np.where((s < 1e-9)[:, None] & (c < 0)[:, None], fallback, axis)
    norm = np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
    return Rotation.from_rotvec(axis / norm * angle[:, None]).as_matrix()


def save_bvh(path, joints: np.ndarray, fps: float) -> None:
    """Write (T, 16, 3) joints (z up, metres) as a BVH file (y up, centimetres) at fps frames per second."""
    joints = np.asarray(joints, dtype=float)
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3) or len(joints) == 0:
        raise ValueError(f"save_bvh: joints must have shape (T, {N_JOINTS}, 3), got {joints.shape}")
    if not np.all(np.isfinite(joints)):
        raise ValueError("save_bvh: joints contain NaN or infinite values")
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"save_bvh: fps must be a positive number, got {fps}")
    p = zup_to_yup(joints) * 100.0  # y up, cm
    t = len(p)
    J = JOINT_INDEX

    # Global orientation of every joint, (T, 16, 3, 3): the pelvis frame for the root, then swings.
    glob = np.zeros((t, N_JOINTS, 3, 3))
    x = _unit(p[:, J["l_hip"]] - p[:, J["r_hip"]])
    up = p[:, J["spine"]] - p[:, J["root"]]
    y = _unit(up - np.sum(up * x, axis=-1, keepdims=True) * x)
    glob[:, 0] = np.stack([x, y, np.cross(x, y)], axis=-1)
    for j in range(1, N_JOINTS):
        name, parent = JOINT_NAMES[j], PARENTS[j]
        child = _PRIMARY_CHILD.get(name)
        if child is None:
            glob[:, j] = glob[:, parent]
            continue
        rest_dir = np.einsum("tij,j->ti", glob[:, parent], np.asarray(_REST_DIRECTIONS[child], dtype=float))
        glob[:, j] = _swing(rest_dir, _unit(p[:, J[child]] - p[:, j])) @ glob[:, parent]

    channels = np.zeros((t, N_JOINTS, 6))
    channels[:, 0, :3] = p[:, 0]
    channels[:, 0, 3:] = Rotation.from_matrix(glob[:, 0]).as_euler("ZYX", degrees=True)
    rest_offsets = {}
    for j in range(1, N_JOINTS):
        parent = PARENTS[j]
        inv = np.swapaxes(glob[:, parent], 1, 2)
        channels[:, j, :3] = np.einsum("tij,tj->ti", inv, p[:, j] - p[:, parent])
        channels[:, j, 3:] = Rotation.from_matrix(inv @ glob[:, j]).as_euler("ZYX", degrees=True)
        # A bone its parent's rotation aligns lies along its rest direction; any other (hips, shoulders,
        # spine) gets its mean local translation, so the rotations alone pose a rigid body exactly.
        if _PRIMARY_CHILD.get(JOINT_NAMES[parent]) == JOINT_NAMES[j]:
            length = float(np.median(np.linalg.norm(p[:, j] - p[:, parent], axis=-1)))
            rest_offsets[j] = np.asarray(_REST_DIRECTIONS[JOINT_NAMES[j]], dtype=float) * length
        else:
            rest_offsets[j] = channels[:, j, :3].mean(axis=0)

    lines = ["HIERARCHY"]

    def write_joint(j: int, depth: int) -> None:
        pad = "  " * depth
        if j == 0:
            lines.append(f"ROOT {JOINT_NAMES[j]}")
            offset = np.zeros(3)
        else:
            lines.append(f"{pad}JOINT {JOINT_NAMES[j]}")
            offset = rest_offsets[j]
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        lines.append(f"{pad}  CHANNELS 6 {_EXPORT_CHANNELS}")
        children = [c for c in range(N_JOINTS) if PARENTS[c] == j]
        for c in children:
            write_joint(c, depth + 1)
        if not children:
            e = _END_SITES[JOINT_NAMES[j]]
            lines.extend([f"{pad}  End Site", f"{pad}  {{",
                          f"{pad}    OFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    write_joint(0, 0)
    # Channel columns follow the hierarchy's depth-first order, which is not the joint index order.
    order = []

    def visit(j: int) -> None:
        order.append(j)
        for c in range(N_JOINTS):
            if PARENTS[c] == j:
                visit(c)

    visit(0)
    # Each joint's channels are written as X Y Z position then Z Y X rotation (as_euler gave Z, Y, X).
    frames = channels[:, order].reshape(t, -1)
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / fps:.10f}"]
    body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in frames)
    atomic_write_text(Path(path), "\n".join(lines) + "\n" + body + "\n")

