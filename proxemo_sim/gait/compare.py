"""Gait metrics of any (T, 16, 3) z-up walk, and our neutral gait side by side with real mocap.

The metrics need only joint positions, so they apply alike to generated walks and to imported
motion capture (``gait.bvh``). All angles are in degrees, measured in the sagittal plane (the
vertical plane along the walking direction) unless said otherwise:

* speed: straight-line root displacement / duration (m/s);
* cadence: steps/s, from the zero crossings of the fore-aft distance between the two ankles
  (one crossing per step);
* stride length: 2 x speed / cadence (m);
* hip range: range of the thigh (hip -> knee) angle from the vertical, mean of both legs;
* knee range / knee max: range and peak of knee flexion (180 deg minus the hip-knee-ankle angle);
* arm swing: range of the upper arm (shoulder -> elbow) angle from the vertical, mean of both;
* elbow: mean elbow flexion;
* bounce: 5-95 percentile range of the root height after removing its linear trend (m);
* sway: half the 5-95 percentile range of the root's sideways offset from its straight path (m);
* trunk / head inclination: mean forward angle from the vertical of root -> neck and of
  neck -> head.

Run ``python -m proxemo_sim.gait.compare [MOCAP_DIR]`` to print the table of ``docs/gaits.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .skeleton import BONES, JOINT_INDEX, N_JOINTS

J = JOINT_INDEX
METRICS: tuple[str, ...] = ("speed", "cadence", "stride_length", "hip_range", "knee_range", "knee_max",
                            "arm_swing", "elbow", "bounce", "sway", "trunk_inclination", "head_inclination")
UNITS = {"speed": "m/s", "cadence": "steps/s", "stride_length": "m", "bounce": "m", "sway": "m"}
MOCAP_DIR = Path("/work/shared/data/mocap")
MOCAP_START_FRAMES = {"mb": 1, "daz": 7}
"""Frames to drop: the reference frame of the MB files, the T-pose blend-in of the daz files."""


def _check_joints(joints: np.ndarray, fps: float) -> np.ndarray:
    joints = np.asarray(joints, dtype=float)
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f"joints must have shape (T, {N_JOINTS}, 3), got {joints.shape}")
    if len(joints) < 10:
        raise ValueError(f"need at least 10 frames to measure a gait, got {len(joints)}")
    if not np.all(np.isfinite(joints)):
        raise ValueError("joints contain NaN or infinite values")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    return joints


def walking_direction(joints: np.ndarray) -> np.ndarray:
    """Unit horizontal vector from the first to the last root position."""
    d = joints[-1, 0, :2] - joints[0, 0, :2]
    norm = np.linalg.norm(d)
    if norm < 1e-6:
        raise ValueError("the root does not move: cannot find a walking direction")
    return d / norm


def sagittal_angle(vectors: np.ndarray, direction: np.ndarray, down: bool = True) -> np.ndarray:
    """Angle (deg) of ``vectors`` (..., 3) from the vertical, positive toward ``direction``;
    measured from straight down if ``down`` (limbs), else from straight up (trunk, head)."""
    fwd = vectors[..., 0] * direction[0] + vectors[..., 1] * direction[1]
    vert = -vectors[..., 2] if down else vectors[..., 2]
    return np.degrees(np.arctan2(fwd, vert))


def joint_flexion(joints: np.ndarray, a: int, b: int, c: int) -> np.ndarray:
    """Flexion (deg) at joint b: 180 minus the angle a-b-c."""
    u = joints[:, a] - joints[:, b]
    v = joints[:, c] - joints[:, b]
    cos = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return 180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def cadence(joints: np.ndarray, fps: float, direction: np.ndarray | None = None) -> float:
    """Steps per second from the zero crossings of the ankles' fore-aft separation."""
    joints = _check_joints(joints, fps)
    direction = walking_direction(joints) if direction is None else direction
    sep = (joints[:, J["l_foot"], :2] - joints[:, J["r_foot"], :2]) @ direction
    sep = sep - sep.mean()
    sign = np.signbit(sep)
    idx = np.flatnonzero(sign[1:] != sign[:-1])
    if len(idx) < 2:
        raise ValueError("fewer than two steps in the walk: cannot measure cadence")
    # Linear interpolation of each crossing time (in frames).
    times = idx + sep[idx] / (sep[idx] - sep[idx + 1])
    return float(fps / np.median(np.diff(times)))


def gait_metrics(joints: np.ndarray, fps: float) -> dict[str, float]:
    """The metrics listed in the module docstring for one straight walk."""
    joints = _check_joints(joints, fps)
    direction = walking_direction(joints)
    side = np.array([-direction[1], direction[0]])
    duration = (len(joints) - 1) / fps
    speed = float(np.linalg.norm(joints[-1, 0, :2] - joints[0, 0, :2]) / duration)
    steps = cadence(joints, fps, direction)
    thighs = [sagittal_angle(joints[:, J[k]] - joints[:, J[h]], direction)
              for h, k in (("l_hip", "l_knee"), ("r_hip", "r_knee"))]
    knees = [joint_flexion(joints, J[h], J[k], J[f])
             for h, k, f in (("l_hip", "l_knee", "l_foot"), ("r_hip", "r_knee", "r_foot"))]
    arms = [sagittal_angle(joints[:, J[e]] - joints[:, J[s]], direction)
            for s, e in (("l_shoulder", "l_elbow"), ("r_shoulder", "r_elbow"))]
    elbows = [joint_flexion(joints, J[s], J[e], J[h])
              for s, e, h in (("l_shoulder", "l_elbow", "l_hand"), ("r_shoulder", "r_elbow", "r_hand"))]
    t = np.arange(len(joints))
    z = joints[:, 0, 2]
    z = z - np.polyval(np.polyfit(t, z, 1), t)
    lateral = (joints[:, 0, :2] - joints[0, 0, :2]) @ side
    lateral = lateral - np.polyval(np.polyfit(t, lateral, 1), t)
    trunk = sagittal_angle(joints[:, J["neck"]] - joints[:, J["root"]], direction, down=False)
    head = sagittal_angle(joints[:, J["head"]] - joints[:, J["neck"]], direction, down=False)
    return {
        "speed": speed,
        "cadence": steps,
        "stride_length": 2.0 * speed / steps,
        "hip_range": float(np.mean([np.ptp(a) for a in thighs])),
        "knee_range": float(np.mean([np.ptp(a) for a in knees])),
        "knee_max": float(np.mean([a.max() for a in knees])),
        "arm_swing": float(np.mean([np.ptp(a) for a in arms])),
        "elbow": float(np.mean(elbows)),
        "bounce": float(np.subtract(*np.percentile(z, [95, 5]))),
        "sway": float(0.5 * np.subtract(*np.percentile(lateral, [95, 5]))),
        "trunk_inclination": float(trunk.mean()),
        "head_inclination": float(head.mean()),
    }


def bone_proportions(joints: np.ndarray) -> np.ndarray:
    """(15,) mean bone lengths over the frames divided by the mean leg (thigh + shin) length."""
    parents = [p for p, _ in BONES]
    children = [c for _, c in BONES]
    lengths = np.linalg.norm(joints[:, children] - joints[:, parents], axis=-1).mean(axis=0)
    leg = 0.5 * (lengths[10] + lengths[11] + lengths[13] + lengths[14])
    return lengths / leg


def load_mocap_walks(mocap_dir: Path = MOCAP_DIR) -> dict[str, tuple[np.ndarray, float]]:
    """The CMU walks of ``mocap_dir`` as {name: (joints, fps)}, lead-in frames dropped."""
    from .bvh import load_bvh  # only needed with mocap files

    files = sorted(Path(mocap_dir).glob("*.bvh"))
    if not files:
        raise FileNotFoundError(f"no .bvh files in {mocap_dir}")
    walks = {}
    for path in files:
        start = MOCAP_START_FRAMES["daz" if "daz" in path.stem else "mb"]
        motion = load_bvh(path, start_frame=start)
        walks[path.stem] = (motion.joints, motion.fps)
    return walks


def neutral_population(n_people: int, seed: int, fps: float = 120.0, seconds: float = 4.0,
                       speeds: list[float] | None = None) -> list[dict[str, float]]:
    """Metrics of ``n_people`` random neutral walkers (each at its preferred speed, or at
    ``speeds[i % len(speeds)]``), ``seconds`` long, straight along +x."""
    from .generator import sample_gait_params, walk
    from .skeleton import sample_body

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n_people):
        body = sample_body(rng)
        params = sample_gait_params("neutral", rng, body)
        speed = None if speeds is None else speeds[i % len(speeds)]
        joints = walk(body, params, int(seconds * fps), fps, rng, speed=speed)
        out.append(gait_metrics(joints, fps))
    return out


def comparison_table(mocap_dir: Path = MOCAP_DIR, n_people: int = 30, seed: int = 0) -> str:
    """Markdown table: each mocap walk, their range, and our neutral walkers (mean, min-max)."""
    walks = load_mocap_walks(mocap_dir)
    real = {name: gait_metrics(j, fps) for name, (j, fps) in walks.items()}
    ours = neutral_population(n_people, seed)
    matched = neutral_population(len(real), seed + 1, speeds=[m["speed"] for m in real.values()])

    def fmt(x: float, key: str) -> str:
        return f"{x:.3f}" if key in ("bounce", "sway") else f"{x:.2f}" if key in UNITS else f"{x:.1f}"

    header = ["metric", *real, "real min-max", f"ours, {n_people} people: mean (min-max)",
              "ours at the real speeds (min-max)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key in METRICS:
        r = [m[key] for m in real.values()]
        o = [m[key] for m in ours]
        s = [m[key] for m in matched]
        unit = f" ({UNITS[key]})" if key in UNITS else " (deg)"
        row = [key + unit, *(fmt(x, key) for x in r), f"{fmt(min(r), key)}-{fmt(max(r), key)}",
               f"{fmt(np.mean(o), key)} ({fmt(min(o), key)}-{fmt(max(o), key)})",
               f"{fmt(min(s), key)}-{fmt(max(s), key)}"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def emotion_separability(n_per_emotion: int = 100, seed: int = 0, fps: float = 30.0,
                         n_frames: int = 75) -> tuple[float, np.ndarray]:
    """How well a linear discriminant on ``METRICS`` tells the four emotions of random generated
    walkers apart: (held-out accuracy, 4x4 confusion counts, rows true, columns predicted; EMOTIONS
    order). Trained on 3/4 of the walkers, tested on the rest."""
    from .generator import sample_gait_params, walk
    from .skeleton import EMOTIONS, sample_body

    rng = np.random.default_rng(seed)
    features, labels = [], []
    for _ in range(n_per_emotion):
        for label, emotion in enumerate(EMOTIONS):
            body = sample_body(rng)
            params = sample_gait_params(emotion, rng, body)
            m = gait_metrics(walk(body, params, n_frames, fps, rng), fps)
            features.append([m[k] for k in METRICS])
            labels.append(label)
    x, y = np.array(features), np.array(labels)
    order = rng.permutation(len(y))
    train, test = order[: 3 * len(y) // 4], order[3 * len(y) // 4:]
    means = np.array([x[train][y[train] == k].mean(axis=0) for k in range(len(EMOTIONS))])
    pooled = np.mean([np.cov(x[train][y[train] == k].T) for k in range(len(EMOTIONS))], axis=0)
    inv = np.linalg.pinv(pooled)
    diff = x[test][:, None, :] - means[None]
    predicted = np.argmin(np.einsum("nki,ij,nkj->nk", diff, inv, diff), axis=1)
    confusion = np.zeros((len(EMOTIONS), len(EMOTIONS)), dtype=int)
    np.add.at(confusion, (y[test], predicted), 1)
    return float(np.mean(predicted == y[test])), confusion


if __name__ == "__main__":
    print(comparison_table(Path(sys.argv[1]) if len(sys.argv) > 1 else MOCAP_DIR))
