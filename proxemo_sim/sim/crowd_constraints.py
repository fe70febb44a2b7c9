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

All 2D points are complex numbers (x + iy), as in ``crowd.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Relative and absolute slack added to the targets of the projection, so the strict checks of the
# validation (and of any caller) hold after rounding.
_REL_SLACK = 1e-9
_ABS_SLACK = 1e-9
# Extra distance (m) a pair is pushed apart beyond the minimum, so that the next push of a
# neighbour does not at once undo it.
_PAIR_SLACK = 1e-3
# Gauss-Seidel sweeps over the overlapping pairs per projection round.
_PAIR_SWEEPS = 4
# A pedestrian that moved less than this many body radii (< 2) and ends clear of a wall segment,
# having started clear of it, cannot have crossed it: the crossing alone takes two radii of travel.
NO_CROSSING_RADII = 1.9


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
    """Per-pedestrian push (N,) that moves overlapping pairs apart to the minimum distance.

    The overlapping pairs are found vectorised, then resolved one after the other (Gauss-Seidel, a
    few sweeps, in index order: deterministic), which settles a jam of many contacts much faster
    than pushing all pairs at once. The deficit is shared half and half, except that a pedestrian
    ``pinned`` against an obstacle (pushed out of one in an earlier round) does not move while its
    partner can.
    """
    n = p1.shape[0]
    target = min_dist * (1.0 + _REL_SLACK) + _PAIR_SLACK
    dist = np.abs(p1[:, None] - p1[None, :])
    close = np.triu(dist < target, 1)
    if not close.any():
        return np.zeros(n, dtype=np.complex128)
    pairs = list(zip(*(idx.tolist() for idx in np.nonzero(close)), strict=True))
    pts = p1.tolist()
    start = p1.copy()
    free = (~pinned).tolist()
    for _ in range(_PAIR_SWEEPS):
        moved = False
        for i, j in pairs:
            rel = pts[i] - pts[j]
            d = abs(rel)
            if d >= target:
                continue
            # Coincident centres get a fixed direction: the lower index toward -x.
            unit = rel / d if d > 0 else complex(-1.0 if i < j else 1.0, 0.0)
            share_i = 0.5 if free[i] == free[j] else (1.0 if free[i] else 0.0)
            push = (target - d) * unit
            pts[i] += share_i * push
            pts[j] -= (1.0 - share_i) * push
            moved = True
        if not moved:
            break
    p1[:] = pts
    return p1 - start


def _wall_push(p0: np.ndarray, p1: np.ndarray, obs: Obstacles, radius: float) -> np.ndarray:
    """Per-pedestrian push (N,) out of the segments' and cylinders' clearance zones.

    For a segment, the side to stay on is the side the step started on when the step crossed the
    segment, and the side the end point is on otherwise (a step that went round the segment's end).
    End points beyond the segment's ends are pushed radially away from the nearest end point.
    """
    push = np.zeros(p1.shape[0], dtype=np.complex128)
    clear = radius * (1.0 + _REL_SLACK) + _ABS_SLACK
    if obs.seg_start.size:
        conj_u = np.conj(obs.seg_unit)
        loc0 = (p0[:, None] - obs.seg_start) * conj_u  # t + i h in each segment's frame
        loc1 = (p1[:, None] - obs.seg_start) * conj_u
        t0, h0, t1, h1 = loc0.real, loc0.imag, loc1.real, loc1.imag
        length = obs.seg_length
        crossed = _crossed(t0, h0, t1, h1, length)
        side = np.where(crossed, np.sign(h0), np.sign(h1))
        side = np.where(side == 0, np.where(h0 == 0, 1.0, np.sign(h0)), side)
        interior = (t1 >= 0) & (t1 <= length)
        across = crossed | interior
        # Inside the band along the segment (or crossed it): set the normal offset to side * clear.
        need_normal = across & (side * h1 < clear)
        normal_push = np.where(need_normal, 1j * (side * clear - h1), 0.0)
        # Beyond an end: radial push from the nearest end point.
        end_t = np.where(t1 < 0, 0.0, length)
        rel_end = loc1 - end_t
        d_end = np.abs(rel_end)
        need_radial = ~across & (d_end < clear)
        safe_d = np.where(d_end > 0, d_end, 1.0)
        radial_dir = np.where(d_end > 0, rel_end / safe_d, 1j * side)
        radial_push = np.where(need_radial, radial_dir * (clear - d_end), 0.0)
        push += ((normal_push + radial_push) * obs.seg_unit).sum(axis=1)
    if obs.circle_center.size:
        rel = p1[:, None] - obs.circle_center
        dist = np.abs(rel)
        target = obs.circle_radius + clear
        need = dist < target
        if need.any():
            start_rel = p0[:, None] - obs.circle_center
            fallback = start_rel / np.maximum(np.abs(start_rel), 1e-12)
            direction = np.where(dist > 0, rel / np.where(dist > 0, dist, 1.0), fallback)
            push += np.where(need, direction * (target - dist), 0.0).sum(axis=1)
    return push


def _crossed(
    t0: np.ndarray, h0: np.ndarray, t1: np.ndarray, h1: np.ndarray, length: np.ndarray
) -> np.ndarray:
    """Whether the motion from (t0, h0) to (t1, h1) crosses the segment [0, length] x {0} strictly."""
    change = h0 * h1 < 0
    denom = np.where(change, h0 - h1, 1.0)
    t_cross = t0 + (t1 - t0) * (h0 / denom)
    return change & (t_cross >= 0) & (t_cross <= length)


def violations(p0: np.ndarray, p1: np.ndarray, obs: Obstacles, radius: float, min_dist: float) -> np.ndarray:
    """(N,) bool: pedestrians whose step p0 -> p1 breaks a hard guarantee."""
    n = p1.shape[0]
    bad = np.zeros(n, dtype=bool)
    if n > 1:
        dist = np.abs(p1[:, None] - p1[None, :])
        dist[np.arange(n), np.arange(n)] = np.inf
        bad |= (dist < min_dist).any(axis=1)
    if obs.seg_start.size:
        conj_u = np.conj(obs.seg_unit)
        loc0 = (p0[:, None] - obs.seg_start) * conj_u
        loc1 = (p1[:, None] - obs.seg_start) * conj_u
        nearest_t = np.clip(loc1.real, 0.0, obs.seg_length)
        bad |= (np.abs(loc1 - nearest_t) < radius).any(axis=1)
        t0, h0, t1, h1 = loc0.real, loc0.imag, loc1.real, loc1.imag
        bad |= _crossed(t0, h0, t1, h1, obs.seg_length).any(axis=1)
        # A motion along a segment's own line that overlaps the segment walked through it.
        along = (h0 == 0) & (h1 == 0) & (np.minimum(t0, t1) <= obs.seg_length) & (np.maximum(t0, t1) >= 0)
        bad |= along.any(axis=1)
    if obs.circle_center.size:
        rel1 = p1[:, None] - obs.circle_center
        bad |= (np.abs(rel1) < obs.circle_radius + radius).any(axis=1)
        # The motion must not pass through the cylinder itself: closest approach of p0 -> p1.
        rel0 = p0[:, None] - obs.circle_center
        motion = (p1 - p0)[:, None]
        m2 = np.abs(motion) ** 2
        s = np.clip(-(rel0 * np.conj(motion)).real / np.where(m2 > 0, m2, 1.0), 0.0, 1.0)
        bad |= (np.abs(rel0 + s * motion) < obs.circle_radius).any(axis=1)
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
