"""The emotional gait generator: rigid bones, planted feet, commanded speed, continuity, emotion cues."""

import json
from pathlib import Path

import numpy as np
import pytest

from proxemo_sim.gait.compare import gait_metrics, load_mocap_walks, neutral_population, walking_direction
from proxemo_sim.gait.generator import (
    CrowdGait,
    GaitParams,
    apply_emotion,
    sample_gait_params,
    sample_style,
    walk,
    with_speed,
)
from proxemo_sim.gait.skeleton import BONES, EMOTIONS, JOINT_INDEX, sample_body

PARENTS = [p for p, _ in BONES]
CHILDREN = [c for _, c in BONES]


def _person(seed: int, emotion: str = "neutral"):
    rng = np.random.default_rng(seed)
    body = sample_body(rng)
    return body, sample_gait_params(emotion, rng, body)


def _drive(crowd: CrowdGait, positions: np.ndarray, velocities: np.ndarray, dt: float):
    """Run a crowd along given root paths (T, N, 2); returns joints (T, N, 16, 3) and stance (T, N, 2)."""
    frames = [crowd.reset(positions[0], np.arctan2(velocities[0, :, 1], velocities[0, :, 0]),
                          np.hypot(velocities[0, :, 0], velocities[0, :, 1]))]
    stance = [crowd.stance.copy()]
    for t in range(1, len(positions)):
        frames.append(crowd.step(dt, positions[t], velocities[t]))
        stance.append(crowd.stance.copy())
    return np.array(frames), np.array(stance)


def _path(speed: np.ndarray, heading: np.ndarray, dt: float):
    vel = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1)
    pos = np.concatenate([np.zeros((1,) + vel.shape[1:]), np.cumsum(vel[1:] * dt, axis=0)])
    return pos, vel


@pytest.mark.parametrize("emotion", EMOTIONS)
def test_bones_stay_rigid(emotion):
    body, params = _person(1, emotion)
    joints = walk(body, params, 150, 30.0, np.random.default_rng(2), turn_rate=0.4)
    lengths = np.linalg.norm(joints[:, CHILDREN] - joints[:, PARENTS], axis=-1)
    assert np.abs(lengths - body.bone_lengths()).max() < 1e-3


@pytest.mark.parametrize("speed", [0.6, 1.0, 1.4, 2.0])
def test_root_mean_speed_matches_command(speed):
    body, params = _person(3)
    fps = 30.0
    joints = walk(body, params, 150, fps, np.random.default_rng(4), speed=speed, heading=0.7)
    measured = np.linalg.norm(joints[-1, 0, :2] - joints[0, 0, :2]) / ((len(joints) - 1) / fps)
    assert abs(measured / speed - 1.0) < 0.05
    np.testing.assert_allclose(walking_direction(joints), [np.cos(0.7), np.sin(0.7)], atol=0.02)


def test_stance_feet_stay_planted():
    """While a foot is in stance and flat (ankle within 1 cm of its floor height) it moves < 3 cm."""
    rng = np.random.default_rng(7)
    n, dt = 6, 1 / 60
    bodies = [sample_body(rng) for _ in range(n)]
    params = [sample_gait_params(EMOTIONS[i % 4], rng, b) for i, b in enumerate(bodies)]
    steps = 240
    speed = np.tile([p.speed for p in params], (steps, 1))
    heading = np.linspace(0.0, 1.0, steps)[:, None] * np.linspace(-1, 1, n)  # some turn
    pos, vel = _path(speed, heading, dt)
    joints, stance = _drive(CrowdGait(bodies, params, rng), pos, vel, dt)
    worst, checked = 0.0, 0
    for i, body in enumerate(bodies):
        for k, foot in enumerate((JOINT_INDEX["l_foot"], JOINT_INDEX["r_foot"])):
            on = stance[:, i, k]
            starts = np.flatnonzero(on[1:] & ~on[:-1]) + 1
            for s in starts:
                e = s + np.argmax(~on[s:]) if not on[s:].all() else len(on)
                seg = joints[s:e, i, foot]
                flat = seg[seg[:, 2] < body.ankle_height + 0.01]
                if len(flat) > 2:
                    worst = max(worst, np.ptp(flat[:, 0]), np.ptp(flat[:, 1]))
                    checked += 1
    assert checked > 20
    assert worst < 0.03


def _max_frame_motion(joints: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(joints, axis=0), axis=-1).max(axis=-1)  # (T-1, ...) over joints


def test_no_jumps_when_speed_and_heading_change():
    rng = np.random.default_rng(11)
    body = sample_body(rng)
    params = sample_gait_params("angry", rng, body)
    dt, steps = 1 / 30, 240
    t = np.arange(steps) * dt
    # steady, then a sudden 90 deg turn and speed drop, then a sudden stop, then walking again
    speed = np.where(t < 2, 1.6, np.where(t < 4, 0.7, np.where(t < 6, 0.0, 1.2)))
    heading = np.where(t < 2, 0.0, np.pi / 2)
    pos, vel = _path(speed[:, None], heading[:, None], dt)
    joints, _ = _drive(CrowdGait([body], [params], rng), pos, vel, dt)
    motion = _max_frame_motion(joints[:, 0])
    steady = motion[5:59].max()  # the fastest part: 1.6 m/s straight
    assert motion[59:].max() < 1.25 * steady
    assert steady < (4.5 * 1.6 + 0.5) * dt  # the swing foot peaks near 3.5x the walking speed


def test_stopping_blends_into_standing():
    rng = np.random.default_rng(12)
    body = sample_body(rng)
    params = sample_gait_params("neutral", rng, body)
    dt, steps = 1 / 30, 150
    t = np.arange(steps) * dt
    speed = np.where(t < 2, params.speed, 0.0)
    pos, vel = _path(speed[:, None], np.zeros((steps, 1)), dt)
    crowd = CrowdGait([body], [params], rng)
    joints, stance = _drive(crowd, pos, vel, dt)
    final = joints[-1, 0]
    assert stance[-1, 0].all()  # both feet down
    j = JOINT_INDEX
    np.testing.assert_allclose(final[[j["l_foot"], j["r_foot"]], 2], body.ankle_height, atol=0.005)
    assert abs(final[j["root"], 2] - (body.hip_height + body.pelvis_height)) < 0.01
    assert np.abs(joints[-1] - joints[-10]).max() < 0.01  # still, up to the small irregularity
    assert _max_frame_motion(joints[:, 0])[60:].max() < 0.1


def test_same_seed_same_walk():
    body, params = _person(5, "sad")
    a = walk(body, params, 40, 30.0, np.random.default_rng(9))
    b = walk(body, params, 40, 30.0, np.random.default_rng(9))
    assert np.array_equal(a, b)
    c = walk(body, params, 40, 30.0, np.random.default_rng(10))
    assert not np.array_equal(a, c)


def test_params_are_consistent_and_serialisable():
    rng = np.random.default_rng(0)
    for emotion in EMOTIONS:
        p = sample_gait_params(emotion, rng)
        assert p.emotion == emotion
        assert abs(p.cadence * p.stride_length / 2 - p.speed) < 1e-9
        d = json.loads(json.dumps(p.to_dict()))
        assert GaitParams.from_dict(d) == p
    with pytest.raises(ValueError, match="emotion"):
        sample_gait_params("bored", rng)
    slower = with_speed(p, 0.8 * p.speed)  # same person, slower: shorter steps and lower cadence
    assert slower.stride_length < p.stride_length and slower.cadence < p.cadence
    assert abs(slower.cadence * slower.stride_length / 2 - slower.speed) < 1e-9


def test_bad_inputs_are_rejected():
    body, params = _person(0)
    rng = np.random.default_rng(0)
    crowd = CrowdGait([body], [params], rng)
    with pytest.raises(ValueError, match="positions"):
        crowd.reset(np.zeros((2, 2)), np.zeros(1))
    crowd.reset(np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(ValueError, match="NaN"):
        crowd.step(0.1, np.full((1, 2), np.nan), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="dt"):
        crowd.step(0.0, np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="n_frames"):
        walk(body, params, 0, 30.0, rng)
    with pytest.raises(ValueError, match="as many"):
        CrowdGait([body], [], rng)
    import dataclasses

    with pytest.raises(ValueError, match="not finite"):
        CrowdGait([body], [dataclasses.replace(params, arm_swing=float("nan"))], rng)
    with pytest.raises(ValueError, match="not finite"):
        GaitParams.from_dict({**params.to_dict(), "speed": "nan"})


def test_emotion_cues_order_like_the_literature_and_overlap():
    """Over many walkers, measured from the joints: speed angry > happy > neutral > sad; arm swing
    happy and angry > neutral > sad; head inclination sad > neutral > happy; and classes overlap."""
    rng = np.random.default_rng(21)
    fps, n = 30.0, 30
    metrics = {e: [] for e in EMOTIONS}
    for _ in range(n):
        body = sample_body(rng)
        style = sample_style(rng, body)  # the same person in every emotion
        for emotion in EMOTIONS:
            params = apply_emotion(style, emotion, rng)
            joints = walk(body, params, 75, fps, rng)
            metrics[emotion].append(gait_metrics(joints, fps))

    def mean(emotion, key):
        return np.mean([m[key] for m in metrics[emotion]])

    assert mean("angry", "speed") > mean("happy", "speed") > mean("neutral", "speed") > mean("sad", "speed")
    for e in ("happy", "angry"):
        assert mean(e, "arm_swing") > mean("neutral", "arm_swing") > mean("sad", "arm_swing")
    assert mean("sad", "head_inclination") > mean("neutral", "head_inclination") > mean("happy", "head_inclination")
    # overlap: some happy walkers are slower than some neutral ones, some sad ones swing their arms more
    happy = np.array([m["speed"] for m in metrics["happy"]])
    neutral = np.array([m["speed"] for m in metrics["neutral"]])
    assert happy.min() < np.percentile(neutral, 75)
    sad_arm = np.array([m["arm_swing"] for m in metrics["sad"]])
    neutral_arm = np.array([m["arm_swing"] for m in metrics["neutral"]])
    assert sad_arm.max() > np.percentile(neutral_arm, 25)


def test_metrics_recover_the_generators_cadence_and_stride():
    body, params = _person(8)
    fps = 60.0
    m = gait_metrics(walk(body, params, 240, fps, np.random.default_rng(1)), fps)
    assert abs(m["cadence"] / params.cadence - 1.0) < 0.03
    assert abs(m["stride_length"] / params.stride_length - 1.0) < 0.03
    with pytest.raises(ValueError, match="shape"):
        gait_metrics(np.zeros((20, 15, 3)), fps)


MOCAP = Path("/work/shared/data/mocap")


@pytest.mark.skipif(not MOCAP.is_dir(), reason="no CMU mocap folder on this machine")
def test_neutral_gait_against_real_walks():
    """Our neutral walkers, at the five CMU walkers' speeds, land within the real people's spread
    (widened by half of it) on the docs/gaits.md metrics."""
    real = [gait_metrics(j, fps) for j, fps in load_mocap_walks(MOCAP).values()]
    assert all(0.8 < m["speed"] < 1.9 and 1.4 < m["cadence"] < 2.4 for m in real)
    ours = neutral_population(5, seed=3, fps=60.0, seconds=3.0, speeds=[m["speed"] for m in real])
    for key in ("cadence", "stride_length", "hip_range", "knee_range", "knee_max", "arm_swing", "bounce"):
        lo, hi = min(m[key] for m in real), max(m[key] for m in real)
        margin = 0.5 * (hi - lo)
        mean = np.mean([m[key] for m in ours])
        assert lo - margin < mean < hi + margin, key


def test_a_crowd_poses_each_person_as_if_alone():
    """Vectorising over pedestrians must not mix them up (irregularity off, phases fixed)."""
    import dataclasses

    rng = np.random.default_rng(30)
    n, dt, steps = 4, 1 / 30, 60
    bodies = [sample_body(rng) for _ in range(n)]
    params = [dataclasses.replace(sample_gait_params(EMOTIONS[i], rng, b), jitter=0.0)
              for i, b in enumerate(bodies)]
    speed = np.array([p.speed for p in params]) * np.linspace(1.0, 0.3, steps)[:, None]
    heading = np.linspace(0.0, 1.5, steps)[:, None] * np.arange(1, n + 1)
    pos, vel = _path(speed, heading, dt)
    phases = np.array([0.1, 0.4, 0.7, 0.95])
    crowd = CrowdGait(bodies, params, rng)
    together = [crowd.reset(pos[0], heading[0], speed[0], phases)]
    together += [crowd.step(dt, pos[t], vel[t]) for t in range(1, steps)]
    together = np.array(together)
    for i in range(n):
        alone = CrowdGait([bodies[i]], [params[i]], rng)
        frames = [alone.reset(pos[0, i:i + 1], heading[0, i:i + 1], speed[0, i:i + 1], phases[i:i + 1])]
        frames += [alone.step(dt, pos[t, i:i + 1], vel[t, i:i + 1]) for t in range(1, steps)]
        np.testing.assert_allclose(np.array(frames)[:, 0], together[:, i], atol=1e-12)
