"""The numba gait kernels reproduce the original vectorised-numpy ``CrowdGait`` to 1e-9 m.

``tests/data/gait_reference.npz`` holds the joints (every second frame), stance, phase, heading and
smoothed speed of a crowd that starts (some standing, some walking), speeds up to running, turns
sharply, stops and walks again, with a mid-run reset and changing time steps. It was recorded with
the numpy implementation before the port (``python tests/test_gait_kernels.py --record``, run at
commit 34b110f); re-recording it with the current code would make this test compare the code with
itself.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from proxemo_sim.gait.generator import CrowdGait, _crowd_kernel, sample_gait_params
from proxemo_sim.gait.skeleton import EMOTIONS, sample_body

REFERENCE = Path(__file__).parent / "data" / "gait_reference.npz"
N_PEOPLE = 4
N_STEPS = 300
RESET_AT = 170  # a second reset, mid-run, with explicit phases and speeds


def _scenario(seed: int = 2024) -> dict[str, np.ndarray]:
    """Drive a small crowd through the reference manoeuvres; returns the recorded arrays."""
    rng = np.random.default_rng(seed)
    bodies = [sample_body(rng) for _ in range(N_PEOPLE)]
    params = [sample_gait_params(EMOTIONS[i % len(EMOTIONS)], rng, b) for i, b in enumerate(bodies)]
    crowd = CrowdGait(bodies, params, rng)
    preferred = np.array([p.speed for p in params])
    # Time steps: camera rate, then finer, then coarser.
    dts = np.where(np.arange(N_STEPS) < 120, 1 / 30, np.where(np.arange(N_STEPS) < 220, 1 / 60, 1 / 20))
    t = np.concatenate([[0.0], np.cumsum(dts[1:])])
    ramp = np.clip(t / 1.5, 0.0, 1.0)[:, None]
    speed = preferred * ramp  # speed up from standing
    speed = np.where((t > 2.0)[:, None] & (t < 3.0)[:, None], [2.6, 1.8, 0.9, 2.4], speed)  # sprints
    speed = np.where((t > 4.0)[:, None] & (t < 5.2)[:, None], 0.0, speed)  # stop
    speed = np.where((t > 6.5)[:, None], 0.5 * preferred, speed)  # slow walk at the end
    speed[:, 2] = np.where(t > 5.8, 0.0, speed[:, 2])  # one stays stopped
    rate = np.array([0.0, 0.6, -1.2, 2.5])  # rad/s, gentle to sharp turning
    heading = np.array([0.3, -2.0, 1.0, 3.0]) + rate * t[:, None]
    heading = np.where((t > 3.3)[:, None], heading + np.array([np.pi / 2, -np.pi / 2, np.pi, 0.0]), heading)
    vel = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1)
    pos = np.concatenate([np.zeros((1, N_PEOPLE, 2)), np.cumsum(vel[1:] * dts[1:, None, None], axis=0)])
    pos += np.array([[0.0, 0.0], [3.0, 1.0], [-2.0, 4.0], [1.0, -3.0]])
    joints = np.empty((N_STEPS, N_PEOPLE, 16, 3))
    stance = np.empty((N_STEPS, N_PEOPLE, 2), dtype=bool)
    state = np.empty((N_STEPS, 3, N_PEOPLE))  # phase, heading, smoothed speed
    start_speed = np.array([0.0, preferred[1], 0.0, preferred[3]])  # two start walking at random phases
    for i in range(N_STEPS):
        if i == 0:
            joints[i] = crowd.reset(pos[0], heading[0], start_speed)
        elif i == RESET_AT:
            joints[i] = crowd.reset(pos[i], heading[i], speed[i], np.array([0.1, 0.45, 0.8, 0.99]))
        else:
            joints[i] = crowd.step(float(dts[i]), pos[i], vel[i])
        stance[i] = crowd.stance
        state[i] = crowd.phase, crowd.heading, crowd.vs
    # Every second frame of joints keeps the file small; the state of every step is kept, and any
    # error in the feet would carry into the following frames through the planted and lift points.
    return {"joints": joints[::2], "stance": stance, "state": state}


def test_kernels_reproduce_the_numpy_reference():
    reference = np.load(REFERENCE)
    ours = _scenario()
    assert np.abs(ours["joints"] - reference["joints"]).max() < 1e-9
    assert np.array_equal(ours["stance"], reference["stance"])
    assert np.abs(ours["state"] - reference["state"]).max() < 1e-9


def test_reference_covers_the_manoeuvres():
    """The recorded run exercises what the kernels must get right: both feet in and out of stance,
    standing still, running (feet lost from reach) and sharp turns."""
    reference = np.load(REFERENCE)
    stance, state = reference["stance"], reference["state"]
    assert stance.all(axis=-1).any() and (~stance).any()
    assert (state[:, 2] > 2.0).any() and (state[:, 2] < 0.05).any()
    lifts = (stance[:-1] & ~stance[1:]).sum()
    assert lifts > 40


def test_same_seed_same_result_bit_for_bit():
    a, b = _scenario(7), _scenario(7)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    c = _scenario(8)
    assert not np.array_equal(a["joints"], c["joints"])


def test_step_returns_fresh_arrays_and_rejects_bad_values_without_changing_state():
    rng = np.random.default_rng(3)
    body = sample_body(rng)
    crowd = CrowdGait([body], [sample_gait_params("happy", rng, body)], rng)
    crowd.reset(np.zeros((1, 2)), np.zeros(1), np.array([1.2]))
    first = crowd.step(1 / 30, np.array([[0.04, 0.0]]), np.array([[1.2, 0.0]]))
    kept = first.copy()
    phase, heading, vs, pos = crowd.phase.copy(), crowd.heading.copy(), crowd.vs.copy(), crowd.pos.copy()
    with pytest.raises(ValueError, match="NaN"):
        crowd.step(1 / 30, np.array([[0.08, np.inf]]), np.array([[1.2, 0.0]]))
    assert np.array_equal(crowd.phase, phase) and np.array_equal(crowd.heading, heading)
    assert np.array_equal(crowd.vs, vs) and np.array_equal(crowd.pos, pos)
    second = crowd.step(1 / 30, np.array([[0.08, 0.0]]), np.array([[1.2, 0.0]]))
    assert np.array_equal(first, kept) and not np.array_equal(first, second)
    # non-contiguous, read-only and integer inputs are accepted like arrays of floats, without
    # compiling the kernel again
    third = crowd.step(1 / 30, np.array([[0.12, 7.0, 0.0]])[:, ::2], np.array([[1, 0]]))
    fourth = crowd.step(1 / 30, np.broadcast_to([0.16, 0.0], (1, 2)), np.broadcast_to([1.2, 0.0], (1, 2)))
    assert np.all(np.isfinite(third)) and np.all(np.isfinite(fourth))
    assert len(_crowd_kernel.signatures) == 1


if __name__ == "__main__" and "--record" in sys.argv:
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **_scenario())
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes)")
