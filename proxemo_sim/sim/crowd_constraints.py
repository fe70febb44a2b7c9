"""Hard constraints of the crowd: position projections applied after the social-force step.

The social forces are soft: a fast walker squeezed between others or pushed toward a wall can still
end a step too close. These functions enforce two guarantees geometrically, after the force step:

- no pedestrian centre comes within the body radius of a wall segment or of an inflated cylinder,
  and no step's motion crosses a wall segment or passes through a cylinder;
- no two pedestrian centres are closer than the minimum centre distance.

It is a projection, not physics: overlapping pairs are pushed apart (Gauss-Seidel, half the
deficit each unless one is pinned against an obstacle), centres are pushed out of obstacles to the
clearance on the side they came from, the velocity component into the push is cancelled, and a
pedestrian whose step still breaks a guarantee after a few rounds is put back where it started the
step, at rest. The start of a step is valid by induction (``reset`` checks the initial positions), so
the result is always valid. The projection only runs when the exact distances at the end of a
substep show a violation (see ``SocialForceCrowd``). In a jam with the soft forces switched off,
the fallback can hold several pedestrians in place for a while; with the forces on it is rare.

The pushes and the full check (``violations``) are numba kernels (``_crowd_kernels``). The crowd
runs the loop of ``enforce`` there too (``_crowd_kernels.project``, its exact clearance check
inlined); ``enforce`` here is the same loop for callers with their own clearance check.

All 2D points are complex numbers (x + iy), as in ``crowd.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from proxemo_sim.sim import _crowd_kernels as kernels

# A pedestrian that moved less than this many body radii (< 2) and ends clear of a wall segment,
# having started clear of it, cannot have crossed it: the crossing alone takes two radii of travel.
NO_CROSSING_RADII = kernels.NO_CROSSING_RADII


@dataclass(frozen=True)
class Obstacles:
    """Wall segments and cylinders in the complex-number form the projection works with."""

    seg_start: np.ndarray  # (M,) complex
    seg_unit: np.ndarray  # (M,) complex, unit direction start -> end
    seg_length: np.ndarray  # (M,) float
    circle_center: np.ndarray  # (K,) complex
    circle_radius: np.ndarray  # (K,) float

    @staticmethod
    def from_arrays(segments: np.ndarray, circles: np.ndarray) -> Obstacles:
        start = segments[:, 0, 0] + 1j * segments[:, 0, 1]
        vec = (segments[:, 1, 0] + 1j * segments[:, 1, 1]) - start
        length = np.abs(vec)
        return Obstacles(
            seg_start=start,
            seg_unit=vec / np.where(length > 0, length, 1.0),
            seg_length=length,
            circle_center=circles[:, 0] + 1j * circles[:, 1],
            circle_radius=circles[:, 2].astype(np.float64),
        )


def _pair_push(p1: np.ndarray, min_dist: float, pinned: np.ndarray) -> np.ndarray:
    """Per-pedestrian push (N,) that moves overlapping pairs apart to the minimum distance; moves
    ``p1`` itself (Gauss-Seidel in index order, see ``_crowd_kernels.pair_push``)."""
    push = np.empty(p1.shape[0], dtype=np.complex128)
    kernels.pair_push(p1, min_dist, pinned, push)
    return push


def _wall_push(p0: np.ndarray, p1: np.ndarray, obs: Obstacles, radius: float) -> np.ndarray:
    """Per-pedestrian push (N,) out of the segments' and cylinders' clearance zones, on the side
    each step came from (see ``_crowd_kernels.wall_push``)."""
    push = np.empty(p1.shape[0], dtype=np.complex128)
    kernels.wall_push(p0, p1, obs.seg_start, obs.seg_unit, obs.seg_length, obs.circle_center,
                      obs.circle_radius, radius, push)
    return push


def violations(p0: np.ndarray, p1: np.ndarray, obs: Obstacles, radius: float, min_dist: float) -> np.ndarray:
    """(N,) bool: pedestrians whose step p0 -> p1 breaks a hard guarantee: a centre closer than
    ``min_dist`` to another, within ``radius`` of a segment or a cylinder's surface, a motion
    across a segment (or along its line through it), or through a cylinder."""
    p0 = np.ascontiguousarray(p0, dtype=np.complex128)
    p1 = np.ascontiguousarray(p1, dtype=np.complex128)
    bad = np.empty(p1.shape[0], dtype=bool)
    kernels.violations(p0, p1, obs.seg_start, obs.seg_unit, obs.seg_length, obs.circle_center,
                       obs.circle_radius, float(radius), float(min_dist), bad)
    return bad


def enforce(
    p0: np.ndarray,
    p1: np.ndarray,
    vel: np.ndarray,
    obs: Obstacles,
    radius: float,
    min_dist: float,
    iterations: int,
    clearance: Callable[[], tuple[bool, bool]],
) -> int:
    """Make the step p0 -> p1 satisfy the hard guarantees; edits ``p1`` and ``vel`` in place.

    ``clearance()`` measures the current ``p1`` exactly and says whether (all pairs are far enough
    apart, all centres are clear of the obstacles). Rounds of pair and obstacle pushes run until it
    says both, and nobody has moved ``NO_CROSSING_RADII`` body radii from ``p0`` (so a clear end
    point cannot have crossed a wall); otherwise the full check of ``violations`` decides, and
    whoever still breaks a guarantee is put back to ``p0`` at rest.
    Returns the number of pedestrians put back (0 in the usual case).
    """
    correction = np.zeros(p1.shape[0], dtype=np.complex128)
    pairs_ok, obstacles_ok = clearance()
    settled = False
    pinned = np.zeros(p1.shape[0], dtype=bool)
    for _ in range(iterations):
        if not pairs_ok and p1.shape[0] > 1:
            correction += _pair_push(p1, min_dist, pinned)  # moves p1 itself
            pairs_ok, obstacles_ok = clearance()
        if not obstacles_ok:
            wall = _wall_push(p0, p1, obs, radius)
            p1 += wall
            correction += wall
            pinned |= wall != 0
            pairs_ok, obstacles_ok = clearance()
        if pairs_ok and obstacles_ok:
            settled = bool(np.abs(p1 - p0).max() < NO_CROSSING_RADII * radius)
            break
    # Cancel the velocity component into the push (never adds speed).
    size = np.abs(correction)
    pushed = size > 0
    if pushed.any():
        normal = correction[pushed] / size[pushed]
        into = np.minimum((vel[pushed] * np.conj(normal)).real, 0.0)
        vel[pushed] -= into * normal
    if settled:
        return 0
    # Fallback: put back whoever still breaks a guarantee, until nobody does (the start is valid).
    reverted = np.zeros(p1.shape[0], dtype=bool)
    bad = violations(p0, p1, obs, radius, min_dist)
    while bad.any():
        fresh = bad & ~reverted
        if not fresh.any():  # only reverted pedestrians involved: cannot happen from a valid start
            raise RuntimeError("crowd hard constraints: the start of the step was not a valid state")
        p1[fresh] = p0[fresh]
        vel[fresh] = 0.0
        reverted |= fresh
        bad = violations(p0, p1, obs, radius, min_dist)
    return int(reverted.sum())
