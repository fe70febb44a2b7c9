"""Numba kernels of the social force crowd (``crowd.py``) and of its hard constraints
(``crowd_constraints.py``): the whole substep (desired directions, forces, integration, speed cap,
the exact clearance check) and the projection of its rare violation path, as loops over
pedestrians and partners on preallocated buffers.

**Same numbers as the numpy implementation** (commit 07bff4a, checked by
``tests/test_crowd_kernels.py``): the crowd is chaotic enough that a 1e-15 m change grows to
metres within 30 s, so the kernels repeat numpy's floating-point operations one for one, as numpy
2.4 (and its OpenBLAS) does them on x86-64 with AVX2/FMA:

- complex products ``a * b`` are ``(fma(ar, br, -(ai bi)), fma(ar, bi, ai br))`` (numpy's SIMD
  loop); a float times a complex is that with the float as ``(x, 0)``;
- ``abs`` of a complex is numpy's SIMD ``larger * sqrt(fma(ratio, ratio, 1))``, not ``hypot``
  (the pair projection, written in Python complex arithmetic before, uses ``hypot``);
- a complex divided by a float is a product with its reciprocal (numpy's Smith division);
- the sum of the pair forces is OpenBLAS' Haswell ``zdotc`` order (8 FMA lanes, pairwise
  combined, then a plain tail); the projection's sums over obstacles are numpy's pairwise sum.

- ``exp`` is libm's, as numpy's (its SIMD float64 exp is AVX-512 only); sqrt and division are
  correctly rounded everywhere.

LLVM does not contract ``a * b + c`` into an FMA without fastmath, so everything else rounds as
numpy does. The kernels' own numbers depend only on correct FMA (an instruction, or libm's ``fma``
on CPUs without it) and libm's ``exp`` and ``hypot``, not on numpy's SIMD loops: on an AVX-512
machine, where numpy itself may round some operations differently, the crowd should still step as
recorded here (not verified: no such machine at hand).
A pair whose force is exactly 0 (oneself, a robot one is unaware of) is skipped: adding 0 * z to
the sum changes nothing but the sign of an exact zero, which nothing downstream can see.
The two options of SocialNavEnv's v4 (a wall pushing from its nearest segment only, the robot as a solid
obstacle to everyone) have no numpy reference: their numbers are the kernels' own (``tests/test_crowd.py``
checks what they do); with both off the kernels are the reference's.

The kernels use numba's numpy error model: no zero-division checks (every division here has a
divisor bounded away from 0), which saves a test and branch per division.

Kernels: ``step`` (one ``SocialForceCrowd.step``: the robot's state, then the substeps), and in it
``advance_waypoints``, ``directions``, ``geometry`` (r, |r| and the exact clearance check) and
``project`` (the projection: ``pair_push``, ``wall_push`` and the fallback on ``violations``).

All 2D points are complex numbers (x + iy), as in ``crowd.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit, typeof, types
from numba.extending import intrinsic

# Shared with crowd.py: a pedestrian is this far from itself; floor of distances divided by.
FAR = 1e9
TINY = 1e-12
# Floor of 2b in the elliptical potential (see crowd.py), squared as the kernel compares it.
B_FLOOR_SQ = 0.1**2
# Relative and absolute slack added to the targets of the projection, so the strict checks of the
# validation (and of any caller) hold after rounding.
REL_SLACK = 1e-9
ABS_SLACK = 1e-9
# Extra distance (m) a pair is pushed apart beyond the minimum, so that the next push of a
# neighbour does not at once undo it.
PAIR_SLACK = 1e-3
# Gauss-Seidel sweeps over the overlapping pairs per projection round.
PAIR_SWEEPS = 4
# A pedestrian that moved less than this many body radii (< 2) and ends clear of a wall segment,
# having started clear of it, cannot have crossed it: the crossing alone takes two radii of travel.
NO_CROSSING_RADII = 1.9

# Slots of the float parameter block of the step kernel (the tail of its float buffer).
# P_SOLID_*: the robot as a solid obstacle that everyone avoids at short range, noticed or not (a circular
# potential on top of the social one of those aware of it): the log amplitude of the substep (-inf: off)
# and 1 / (2 R).
(P_H, P_DAMPING, P_H_OVER_TAU, P_VIEW_LIMIT, P_LOOKAHEAD, P_RADIUS, P_MIN_DIST, P_HAS_H, P_SOLID_LOG_AMP,
 P_SOLID_HALF_INV) = range(10)
N_PARAMS = 10
# Slots of the int header of the step kernel (the head of its int buffer).
I_N, I_C, I_M, I_K, I_ITERATIONS, I_PROJECTIONS, I_REVERTED = range(7)
N_HEADER = 7


@intrinsic
def _fma(typingctx, a, b, c):  # noqa: ARG001  (numba's intrinsic protocol)
    """Fused multiply-add a * b + c, rounded once (an FMA instruction on this CPU)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        return builder.fma(*args)

    return sig, codegen


@njit(cache=True, inline="always", error_model="numpy")
def cmul(ar: float, ai: float, br: float, bi: float) -> tuple[float, float]:
    """numpy's complex product (a * b) on AVX2/FMA."""
    return _fma(ar, br, -(ai * bi)), _fma(ar, bi, ai * br)


@njit(cache=True, inline="always", error_model="numpy")
def cabs(re: float, im: float) -> float:
    """numpy's complex abs on AVX2 (finite inputs; inf stays inf)."""
    re, im = abs(re), abs(im)
    if re == np.inf or im == np.inf:
        return np.inf
    larger, smaller = max(re, im), min(re, im)
    if larger == 0.0:
        return 0.0
    ratio = smaller / larger
    return math.sqrt(_fma(ratio, ratio, 1.0)) * larger


@njit(cache=True, error_model="numpy")
def _pairwise_block(re: np.ndarray, im: np.ndarray, start: int, count: int) -> tuple[float, float]:
    """numpy's pairwise sum of at most 64 complex numbers re + i im [start, start + count)."""
    if count < 4:
        rr, ri = -0.0, -0.0
        for e in range(start, start + count):
            rr += re[e]
            ri += im[e]
        return rr, ri
    r0, r1, r2, r3 = re[start], im[start], re[start + 1], im[start + 1]
    r4, r5, r6, r7 = re[start + 2], im[start + 2], re[start + 3], im[start + 3]
    e = start + 4
    stop = start + count - count % 4
    while e < stop:
        r0 += re[e]
        r1 += im[e]
        r2 += re[e + 1]
        r3 += im[e + 1]
        r4 += re[e + 2]
        r5 += im[e + 2]
        r6 += re[e + 3]
        r7 += im[e + 3]
        e += 4
    rr, ri = (r0 + r2) + (r4 + r6), (r1 + r3) + (r5 + r7)
    while e < start + count:
        rr += re[e]
        ri += im[e]
        e += 1
    return rr, ri


@njit(cache=True, error_model="numpy")
def _pairwise(re: np.ndarray, im: np.ndarray, start: int, count: int) -> tuple[float, float]:
    """numpy's pairwise sum of the complex numbers re + i im [start, start + count): blocks of up
    to 64, halves (a multiple of 4 numbers on the left) added up the tree. Walked with explicit
    stacks (numba cannot cache a recursive function called from others)."""
    if count <= 64:
        return _pairwise_block(re, im, start, count)
    nodes = np.empty((64, 3), dtype=np.int64)  # start, count, children done
    sums = np.empty((64, 2))
    top, depth = 0, 0
    nodes[0, 0], nodes[0, 1], nodes[0, 2] = start, count, 0
    while top >= 0:
        s, n, done = nodes[top, 0], nodes[top, 1], nodes[top, 2]
        if n <= 64:
            sums[depth, 0], sums[depth, 1] = _pairwise_block(re, im, s, n)
            depth += 1
            top -= 1
        elif done:
            depth -= 1
            sums[depth - 1, 0] += sums[depth, 0]
            sums[depth - 1, 1] += sums[depth, 1]
            top -= 1
        else:
            half = (n - n % 8) // 2  # numpy's split: half the doubles, a multiple of 8 of them
            nodes[top, 2] = 1
            nodes[top + 1, 0], nodes[top + 1, 1], nodes[top + 1, 2] = s + half, n - half, 0
            nodes[top + 2, 0], nodes[top + 2, 1], nodes[top + 2, 2] = s, half, 0
            top += 2
    return sums[0, 0], sums[0, 1]


# ---------------------------------------------------------------- hard constraints


@njit(cache=True, inline="always", error_model="numpy")
def _crossed(t0: float, h0: float, t1: float, h1: float, length: float) -> bool:
    """Whether the motion from (t0, h0) to (t1, h1) crosses the segment [0, length] x {0} strictly."""
    if not h0 * h1 < 0:
        return False
    t_cross = t0 + (t1 - t0) * (h0 / (h0 - h1))
    return t_cross >= 0 and t_cross <= length


@njit(cache=True, inline="always", error_model="numpy")
def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@njit(cache=True, error_model="numpy")
def violations(
    p0: np.ndarray, p1: np.ndarray, seg_start: np.ndarray, seg_unit: np.ndarray, seg_length: np.ndarray,
    circle_center: np.ndarray, circle_radius: np.ndarray, radius: float, min_dist: float, bad: np.ndarray,
) -> None:
    """bad[i] = whether pedestrian i's step p0 -> p1 breaks a hard guarantee (see crowd_constraints)."""
    n = p1.shape[0]
    for a in range(n):
        x0r, x0i, x1r, x1i = p0[a].real, p0[a].imag, p1[a].real, p1[a].imag
        hit = False
        if n > 1:
            for b in range(n):
                if b != a and cabs(x1r - p1[b].real, x1i - p1[b].imag) < min_dist:
                    hit = True
        for s in range(seg_start.shape[0]):
            sr, si, ur, ui = seg_start[s].real, seg_start[s].imag, seg_unit[s].real, -seg_unit[s].imag
            length = seg_length[s]
            t0, h0 = cmul(x0r - sr, x0i - si, ur, ui)
            t1, h1 = cmul(x1r - sr, x1i - si, ur, ui)
            nearest = min(max(t1, 0.0), length)
            if cabs(t1 - nearest, h1 - 0.0) < radius or _crossed(t0, h0, t1, h1, length):
                hit = True
            # A motion along a segment's own line that overlaps the segment walked through it.
            if h0 == 0 and h1 == 0 and min(t0, t1) <= length and max(t0, t1) >= 0:
                hit = True
        mr, mi = x1r - x0r, x1i - x0i
        m2 = cabs(mr, mi)
        m2 = m2 * m2
        for k in range(circle_center.shape[0]):
            cr, ci, rad = circle_center[k].real, circle_center[k].imag, circle_radius[k]
            if cabs(x1r - cr, x1i - ci) < rad + radius:
                hit = True
            # The motion must not pass through the cylinder itself: closest approach of p0 -> p1.
            r0r, r0i = x0r - cr, x0i - ci
            s = -cmul(r0r, r0i, mr, -mi)[0] / (m2 if m2 > 0 else 1.0)
            s = min(max(s, 0.0), 1.0)
            dr, di = cmul(s, 0.0, mr, mi)
            if cabs(r0r + dr, r0i + di) < rad:
                hit = True
        bad[a] = hit


@njit(cache=True, error_model="numpy")
def pair_push(p1: np.ndarray, min_dist: float, pinned: np.ndarray, push: np.ndarray) -> None:
    """Moves overlapping pairs of ``p1`` apart to the minimum distance (in place); push = p1 - before.

    The overlapping pairs (at the start) are resolved one after the other, a few Gauss-Seidel
    sweeps in index order (deterministic), which settles a jam of many contacts much faster than
    pushing all pairs at once. The deficit is shared half and half, except that a pedestrian
    ``pinned`` against an obstacle (pushed out of one in an earlier round) does not move while its
    partner can. Arithmetic as Python complex numbers (``hypot``, true division).
    """
    n = p1.shape[0]
    target = min_dist * (1.0 + REL_SLACK) + PAIR_SLACK
    pairs = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
    count = 0
    for i in range(n):
        for j in range(i + 1, n):
            if cabs(p1[i].real - p1[j].real, p1[i].imag - p1[j].imag) < target:
                pairs[count, 0], pairs[count, 1] = i, j
                count += 1
    for i in range(n):
        push[i] = p1[i]  # the start, for the difference at the end
    if count == 0:
        for i in range(n):
            push[i] = 0.0
        return
    for _ in range(PAIR_SWEEPS):
        moved = False
        for c in range(count):
            i, j = pairs[c, 0], pairs[c, 1]
            rr, ri = p1[i].real - p1[j].real, p1[i].imag - p1[j].imag
            d = math.hypot(rr, ri)
            if d >= target:
                continue
            # Coincident centres get a fixed direction: the lower index toward -x.
            ur, ui = (rr / d, ri / d) if d > 0 else (-1.0, 0.0)
            free_i, free_j = not pinned[i], not pinned[j]
            share = 0.5 if free_i == free_j else (1.0 if free_i else 0.0)
            pr, pi = (target - d) * ur, (target - d) * ui
            p1[i] = complex(p1[i].real + share * pr, p1[i].imag + share * pi)
            rest = 1.0 - share
            p1[j] = complex(p1[j].real - rest * pr, p1[j].imag - rest * pi)
            moved = True
        if not moved:
            break
    for i in range(n):
        push[i] = complex(p1[i].real - push[i].real, p1[i].imag - push[i].imag)


@njit(cache=True, error_model="numpy")
def wall_push(
    p0: np.ndarray, p1: np.ndarray, seg_start: np.ndarray, seg_unit: np.ndarray, seg_length: np.ndarray,
    circle_center: np.ndarray, circle_radius: np.ndarray, radius: float, push: np.ndarray,
) -> None:
    """push[i] = the move of pedestrian i out of the segments' and cylinders' clearance zones.

    For a segment, the side to stay on is the side the step started on when the step crossed the
    segment, and the side the end point is on otherwise (a step that went round the segment's end).
    End points beyond the segment's ends are pushed radially away from the nearest end point.
    """
    n, m, k = p1.shape[0], seg_start.shape[0], circle_center.shape[0]
    clear = radius * (1.0 + REL_SLACK) + ABS_SLACK
    w = max(m, k)
    term_r, term_i = np.empty(w), np.empty(w)
    for a in range(n):
        push[a] = 0.0
    if m:
        for a in range(n):
            x0r, x0i, x1r, x1i = p0[a].real, p0[a].imag, p1[a].real, p1[a].imag
            for s in range(m):
                sr, si, length = seg_start[s].real, seg_start[s].imag, seg_length[s]
                ur, ui = seg_unit[s].real, seg_unit[s].imag
                t0, h0 = cmul(x0r - sr, x0i - si, ur, -ui)
                t1, h1 = cmul(x1r - sr, x1i - si, ur, -ui)
                crossed = _crossed(t0, h0, t1, h1, length)
                side = _sign(h0) if crossed else _sign(h1)
                if side == 0:
                    side = 1.0 if h0 == 0 else _sign(h0)
                across = crossed or (t1 >= 0 and t1 <= length)
                # Inside the band along the segment (or crossed it): set the normal offset to side * clear.
                nr, ni = 0.0, 0.0
                if across and side * h1 < clear:
                    nr, ni = cmul(0.0, 1.0, side * clear - h1, 0.0)
                # Beyond an end: radial push from the nearest end point.
                er, ei = t1 - (0.0 if t1 < 0 else length), h1 - 0.0
                d_end = cabs(er, ei)
                rr, ri = 0.0, 0.0
                if not across and d_end < clear:
                    if d_end > 0:
                        inv = 1.0 / d_end
                        dr, di = er * inv, ei * inv
                    else:
                        dr, di = cmul(0.0, 1.0, side, 0.0)
                    rr, ri = cmul(dr, di, clear - d_end, 0.0)
                term_r[s], term_i[s] = cmul(nr + rr, ni + ri, ur, ui)
            sr_, si_ = _pairwise(term_r, term_i, 0, m)
            push[a] = complex(0.0 + sr_, 0.0 + si_)
    if k:
        need_any = False
        for a in range(n):
            for c in range(k):
                dist = cabs(p1[a].real - circle_center[c].real, p1[a].imag - circle_center[c].imag)
                if dist < circle_radius[c] + clear:
                    need_any = True
        if need_any:
            for a in range(n):
                for c in range(k):
                    cr, ci = circle_center[c].real, circle_center[c].imag
                    rr, ri = p1[a].real - cr, p1[a].imag - ci
                    dist = cabs(rr, ri)
                    target = circle_radius[c] + clear
                    term_r[c], term_i[c] = 0.0, 0.0
                    if dist < target:
                        if dist > 0:
                            inv = 1.0 / dist
                            dr, di = rr * inv, ri * inv
                        else:
                            sr, si = p0[a].real - cr, p0[a].imag - ci
                            inv = 1.0 / max(cabs(sr, si), 1e-12)
                            dr, di = sr * inv, si * inv
                        term_r[c], term_i[c] = cmul(dr, di, target - dist, 0.0)
                sr_, si_ = _pairwise(term_r, term_i, 0, k)
                push[a] = complex(push[a].real + sr_, push[a].imag + si_)


# ---------------------------------------------------------------- buffer layout of the step kernel

# The crowd's state lives in a few flat buffers (one complex, one float, one int), so that a step
# crosses the Python-numba boundary with five arrays (each costs about 0.1 us to pass). The crowd's
# attributes are views of their blocks; "pair_r" is r of every (pedestrian, partner) pair, (N, C),
# and "pair_f" four (N, C) planes of per-pair floats: the log amplitude of the substep, its
# out-of-view addend, the self-distance addend, and |r|; "lanes" the 2 x 8 FMA accumulators of the
# force sum.
Z_BLOCKS = ("anchor", "vel", "shift", "proj", "segvec", "target", "e", "goal", "p0", "force",
            "correction", "push", "seg_start", "seg_unit", "circle_center", "pair_r")
F_BLOCKS = ("vmax", "drive_speed", "drive", "tolerance", "goal_dist", "half_inv", "thr", "shift_sq",
            "seg_length", "circle_radius", "params", "pair_f", "lanes")
I_BLOCKS = ("wp_index", "wp_step", "wp_offset", "wp_len", "loop", "wall_first", "wall_len")
(Z_ANCHOR, Z_VEL, Z_SHIFT, Z_PROJ, Z_SEGVEC, Z_TARGET, Z_E, Z_GOAL, Z_P0, Z_FORCE, Z_CORRECTION,
 Z_PUSH, Z_SEG_START, Z_SEG_UNIT, Z_CIRCLE_CENTER, Z_PAIR_R) = range(len(Z_BLOCKS))
(F_VMAX, F_DRIVE_SPEED, F_DRIVE, F_TOLERANCE, F_GOAL_DIST, F_HALF_INV, F_THR, F_SHIFT_SQ, F_SEG_LENGTH,
 F_CIRCLE_RADIUS, F_PARAMS, F_PAIR_F, F_LANES) = range(len(F_BLOCKS))
# wall_first / wall_len, per segment: the first segment and the number of segments of the wall it outlines
# (a wall pushes from its nearest point only, its nearest segment's; length 1: every segment pushes).
I_WP_INDEX, I_WP_STEP, I_WP_OFFSET, I_WP_LEN, I_LOOP, I_WALL_FIRST, I_WALL_LEN = range(len(I_BLOCKS))
# Where the block offsets sit in the int buffer (after the header).
OFF_Z = N_HEADER
OFF_F = OFF_Z + len(Z_BLOCKS) + 1
OFF_I = OFF_F + len(F_BLOCKS) + 1
I_DATA = OFF_I + len(I_BLOCKS) + 1


def block_sizes(n: int, c: int, m: int, k: int) -> tuple[list[int], list[int], list[int]]:
    """Lengths of the blocks of the complex, float and int buffers for n pedestrians, c partners,
    m segments and k cylinders."""
    z = [c, n + 1, c, c, c, n, n, n, n, n, n, n, m, m, k, n * c]
    f = [n, n, n, n, n, c, c, c, m, k, N_PARAMS, 4 * n * c, 16]
    i = [n, n, n, n, n, m, m]
    return z, f, i


def make_buffers(n: int, c: int, m: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroed complex, float and int buffers with the block offsets written into the int header."""
    z, f, i = block_sizes(n, c, m, k)
    z_off, f_off = np.concatenate([[0], np.cumsum(z)]), np.concatenate([[0], np.cumsum(f)])
    i_off = I_DATA + np.concatenate([[0], np.cumsum(i)])
    ints = np.zeros(int(i_off[-1]), dtype=np.int64)
    ints[I_N], ints[I_C], ints[I_M], ints[I_K] = n, c, m, k
    ints[OFF_Z:OFF_F] = z_off
    ints[OFF_F:OFF_I] = f_off
    ints[OFF_I:I_DATA] = i_off
    return np.zeros(int(z_off[-1]), dtype=np.complex128), np.zeros(int(f_off[-1])), ints


def entry_point(dispatcher: Callable, *example_args: object) -> Callable:
    """The compiled function of numba ``dispatcher`` for arguments of these types: calling it skips
    numba's per-call type dispatch (about 0.5 us here). Later calls must pass the same types (the
    crowd passes its own buffers, Python floats and an int)."""
    return dispatcher.compile(tuple(typeof(arg) for arg in example_args))


def block(buf: np.ndarray, ints: np.ndarray, offsets_at: int, index: int) -> np.ndarray:
    """Block ``index`` of ``buf`` (a view), its offsets in ``ints`` from ``offsets_at`` (Python side)."""
    return buf[ints[offsets_at + index]:ints[offsets_at + index + 1]]


@njit(cache=True, inline="always", error_model="numpy")
def _zb(cbuf: np.ndarray, ibuf: np.ndarray, index: int) -> np.ndarray:
    return cbuf[ibuf[OFF_Z + index]:ibuf[OFF_Z + index + 1]]


@njit(cache=True, inline="always", error_model="numpy")
def _fb(fbuf: np.ndarray, ibuf: np.ndarray, index: int) -> np.ndarray:
    return fbuf[ibuf[OFF_F + index]:ibuf[OFF_F + index + 1]]


@njit(cache=True, inline="always", error_model="numpy")
def _ib(ibuf: np.ndarray, index: int) -> np.ndarray:
    return ibuf[ibuf[OFF_I + index]:ibuf[OFF_I + index + 1]]


# ---------------------------------------------------------------- the crowd step


@njit(cache=True, error_model="numpy")
def geometry(
    cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, pair_f: np.ndarray, pair_r: np.ndarray
) -> tuple[bool, bool]:
    """r (vector from every partner's nearest point to every pedestrian, in pair_r) and |r| (pair_f[3]) at the
    current positions, and the exact check of the hard guarantees on them: (pairs far enough apart,
    centres clear of the obstacles). For a segment the nearest point is start + clip(t, 0, 1) d
    with t = Re((x - start) conj(d)) / |d|^2; agents and cylinders have d = 0 (a cylinder's radius
    enters as an offset). A pedestrian is infinitely far from itself (no force, no constraint)."""
    n, c = pair_r.shape
    m = ibuf[I_M]
    anchor, proj, segvec = _zb(cbuf, ibuf, Z_ANCHOR), _zb(cbuf, ibuf, Z_PROJ), _zb(cbuf, ibuf, Z_SEGVEC)
    thr = _fb(fbuf, ibuf, F_THR)
    self_far, dist = pair_f[2], pair_f[3]
    pairs_ok, obstacles_ok = True, True
    for a in range(n):
        xr, xi = anchor[a].real, anchor[a].imag
        # Pedestrian pairs are symmetric: x_a - x_b = -(x_b - x_a) exactly, and so is |.|.
        for j in range(a):
            pair_r[a, j] = -pair_r[j, a]
            dist[a, j] = dist[j, a]
        for j in range(a, c):
            z1r, z1i = xr - anchor[j].real, xi - anchor[j].imag
            if n < j <= n + m:  # a segment's nearest point (elsewhere d = 0, so r = x - anchor)
                t = cmul(z1r, z1i, proj[j].real, proj[j].imag)[0]
                t = min(max(t, 0.0), 1.0)
                z2r, z2i = cmul(t, 0.0, segvec[j].real, segvec[j].imag)
                z1r, z1i = z1r - z2r, z1i - z2i
            pair_r[a, j] = complex(z1r, z1i)
            d = cabs(z1r, z1i) + self_far[a, j]
            dist[a, j] = d
            if d < thr[j]:
                if j < n:
                    pairs_ok = False
                elif j > n:
                    obstacles_ok = False
    return pairs_ok, obstacles_ok


@njit(cache=True, error_model="numpy")
def advance_waypoints(
    cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, reached: np.ndarray, wps: np.ndarray
) -> None:
    """Goals and their distances; moves arrived pedestrians on to their next waypoint (ping-pong
    when looping, else stop: no more driving nor arrival checks)."""
    pos, target, goal = _zb(cbuf, ibuf, Z_ANCHOR), _zb(cbuf, ibuf, Z_TARGET), _zb(cbuf, ibuf, Z_GOAL)
    goal_dist, tolerance = _fb(fbuf, ibuf, F_GOAL_DIST), _fb(fbuf, ibuf, F_TOLERANCE)
    drive_speed, drive, params = _fb(fbuf, ibuf, F_DRIVE_SPEED), _fb(fbuf, ibuf, F_DRIVE), _fb(fbuf, ibuf, F_PARAMS)
    wp_index, wp_step, wp_offset = _ib(ibuf, I_WP_INDEX), _ib(ibuf, I_WP_STEP), _ib(ibuf, I_WP_OFFSET)
    wp_len, loop = _ib(ibuf, I_WP_LEN), _ib(ibuf, I_LOOP)
    for a in range(ibuf[I_N]):
        gr, gi = target[a].real - pos[a].real, target[a].imag - pos[a].imag
        d = cabs(gr, gi)
        if d < tolerance[a]:
            last, idx, stp = wp_len[a] - 1, wp_index[a], wp_step[a]
            if idx == last and stp > 0:
                reached[a] = True
            nxt = idx + stp
            if last == 0 or (not 0 <= nxt <= last and not loop[a]):
                drive_speed[a] = 0.0
                tolerance[a] = -1.0
            else:
                if not 0 <= nxt <= last:
                    stp = -stp
                    nxt = idx + stp
                wp_index[a], wp_step[a] = nxt, stp
                target[a] = wps[wp_offset[a] + nxt]
            if params[P_HAS_H] != 0.0:
                drive[a] = drive_speed[a] * params[P_H_OVER_TAU]
            gr, gi = target[a].real - pos[a].real, target[a].imag - pos[a].imag
            d = cabs(gr, gi)
        goal[a] = complex(gr, gi)
        goal_dist[a] = d


@njit(cache=True, error_model="numpy")
def directions(cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray) -> None:
    """e = unit vector to the current waypoint (0 when standing on it), from the goals of
    ``advance_waypoints``."""
    goal, e, goal_dist = _zb(cbuf, ibuf, Z_GOAL), _zb(cbuf, ibuf, Z_E), _fb(fbuf, ibuf, F_GOAL_DIST)
    for a in range(ibuf[I_N]):
        d = max(goal_dist[a], TINY)
        goal_dist[a] = d
        inv = 1.0 / d
        e[a] = complex(goal[a].real * inv, goal[a].imag * inv)


@njit(cache=True, error_model="numpy")
def project(
    cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, pair_f: np.ndarray, pair_r: np.ndarray,
    pairs_ok: bool, obstacles_ok: bool,
) -> int:
    """The hard-constraint projection of the substep just taken (``crowd_constraints.enforce`` with
    the crowd's exact clearance check); edits positions and velocities, returns the number of
    pedestrians put back to their start of substep."""
    n = ibuf[I_N]
    params = _fb(fbuf, ibuf, F_PARAMS)
    radius, min_dist = params[P_RADIUS], params[P_MIN_DIST]
    p1, p0, vel = _zb(cbuf, ibuf, Z_ANCHOR)[:n], _zb(cbuf, ibuf, Z_P0), _zb(cbuf, ibuf, Z_VEL)
    correction, push = _zb(cbuf, ibuf, Z_CORRECTION), _zb(cbuf, ibuf, Z_PUSH)
    seg_start, seg_unit = _zb(cbuf, ibuf, Z_SEG_START), _zb(cbuf, ibuf, Z_SEG_UNIT)
    seg_length = _fb(fbuf, ibuf, F_SEG_LENGTH)
    circle_center, circle_radius = _zb(cbuf, ibuf, Z_CIRCLE_CENTER), _fb(fbuf, ibuf, F_CIRCLE_RADIUS)
    for a in range(n):
        correction[a] = 0.0
    pinned = np.zeros(n, dtype=np.bool_)
    settled = False
    for _ in range(ibuf[I_ITERATIONS]):
        if not pairs_ok and n > 1:
            pair_push(p1, min_dist, pinned, push)
            for a in range(n):
                correction[a] = complex(correction[a].real + push[a].real, correction[a].imag + push[a].imag)
            pairs_ok, obstacles_ok = geometry(cbuf, fbuf, ibuf, pair_f, pair_r)
        if not obstacles_ok:
            wall_push(p0, p1, seg_start, seg_unit, seg_length, circle_center, circle_radius, radius, push)
            for a in range(n):
                pr, pi = push[a].real, push[a].imag
                p1[a] = complex(p1[a].real + pr, p1[a].imag + pi)
                correction[a] = complex(correction[a].real + pr, correction[a].imag + pi)
                if pr != 0 or pi != 0:
                    pinned[a] = True
            pairs_ok, obstacles_ok = geometry(cbuf, fbuf, ibuf, pair_f, pair_r)
        if pairs_ok and obstacles_ok:
            farthest = 0.0
            for a in range(n):
                farthest = max(farthest, cabs(p1[a].real - p0[a].real, p1[a].imag - p0[a].imag))
            settled = farthest < NO_CROSSING_RADII * radius
            break
    # Cancel the velocity component into the push (never adds speed).
    for a in range(n):
        size = cabs(correction[a].real, correction[a].imag)
        if size > 0:
            inv = 1.0 / size
            nr, ni = correction[a].real * inv, correction[a].imag * inv
            into = min(cmul(vel[a].real, vel[a].imag, nr, -ni)[0], 0.0)
            cr, ci = cmul(into, 0.0, nr, ni)
            vel[a] = complex(vel[a].real - cr, vel[a].imag - ci)
    if settled:
        return 0
    # Fallback: put back whoever still breaks a guarantee, until nobody does (the start is valid).
    reverted = np.zeros(n, dtype=np.bool_)
    bad = np.zeros(n, dtype=np.bool_)
    count = 0
    while True:
        violations(p0, p1, seg_start, seg_unit, seg_length, circle_center, circle_radius, radius, min_dist, bad)
        fresh_any, bad_any = False, False
        for a in range(n):
            if bad[a]:
                bad_any = True
                if not reverted[a]:
                    fresh_any = True
                    p1[a] = p0[a]
                    vel[a] = 0.0
                    reverted[a] = True
                    count += 1
        if not bad_any:
            break
        if not fresh_any:  # only reverted pedestrians involved: cannot happen from a valid start
            raise RuntimeError("crowd hard constraints: the start of the step was not a valid state")
    if count:
        geometry(cbuf, fbuf, ibuf, pair_f, pair_r)
    return count


@njit(cache=True, inline="always", error_model="numpy")
def _pair_force(
    r: complex, dr: float, shift: complex, shift_sq: float, er: float, ei: float, limit: float,
    log_out_weight: float, log_amp: float, half_inv: float, still: bool,
) -> tuple[float, float, float]:
    """Magnitude factor and direction r/|r| + q/|q| of one partner's force on one pedestrian;
    (er, ei) is conj(e) of the pedestrian; ``still``: the partner has no look-ahead shift (an
    obstacle, or a pedestrian standing still) and is not the pedestrian itself."""
    dxr, dxi = r.real, r.imag
    inv_r = 1.0 / dr
    rur, rui = dxr * inv_r, dxi * inv_r
    if still:  # q = r - 0 = r, and |q| + TINY = |r| + TINY = dr: the same numbers, not recomputed
        dq, qur, qui = dr, rur, rui
    else:
        qr, qi = dxr - shift.real, dxi - shift.imag
        dq = cabs(qr, qi) + TINY
        inv_q = 1.0 / dq
        qur, qui = qr * inv_q, qi * inv_q
    # Out of view when the partner is outside the field of view around e (r points from the
    # partner to the pedestrian); out of view counts out_of_view_weight (in log space).
    out_of_view = 1.0 if cmul(rur, rui, er, ei)[0] > limit else 0.0
    # a = |r| + |q|, b = 2b of the model = sqrt(a^2 - s_b^2) (floored);
    # |f| / |r/|r| + q/|q|| = h (V0 / sigma) exp(-(b - offset) / sigma) a / (4 b).
    s = dr + dq
    b = s * s
    b = b - shift_sq
    b = math.sqrt(max(b, B_FLOOR_SQ))
    mag = out_of_view * log_out_weight
    mag = mag + log_amp
    mag = mag - b * half_inv
    mag = math.exp(mag)
    mag = mag * s
    mag = mag / b
    return mag, rur + qur, rui + qui


@njit(cache=True, inline="always", error_model="numpy")
def _nearest_of_wall(dist: np.ndarray, j: int, first_segment: int, wall_first: np.ndarray,
                     wall_len: np.ndarray) -> bool:
    """Whether partner column ``j`` (a segment) is the nearest segment of its wall by ``dist`` (the first of
    equals: at a corner two faces share the nearest point)."""
    s = j - first_segment
    count = wall_len[s]
    if count == 1:
        return True
    start = first_segment + wall_first[s]
    d = dist[j]
    for k in range(start, start + count):
        if (k < j and dist[k] <= d) or (k > j and dist[k] < d):
            return False
    return True


@njit(cache=True, inline="always", error_model="numpy")
def _lanes(acc: np.ndarray) -> float:
    """The sum of OpenBLAS' 8 FMA lanes, in its order."""
    return ((acc[0] + acc[2]) + (acc[4] + acc[6])) + ((acc[1] + acc[3]) + (acc[5] + acc[7]))


@njit(cache=True, error_model="numpy")
def _substep(cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, pair_f: np.ndarray, pair_r: np.ndarray,
             reached: np.ndarray, wps: np.ndarray) -> None:
    """One substep: directions, forces, integration with the speed cap, the exact clearance check
    and, when it fails, the projection."""
    n, c = pair_r.shape
    params = _fb(fbuf, ibuf, F_PARAMS)
    h, damping, limit, lookahead = params[P_H], params[P_DAMPING], params[P_VIEW_LIMIT], params[P_LOOKAHEAD]
    solid_log_amp, solid_half_inv = params[P_SOLID_LOG_AMP], params[P_SOLID_HALF_INV]
    pos, vel = _zb(cbuf, ibuf, Z_ANCHOR), _zb(cbuf, ibuf, Z_VEL)
    shift, e = _zb(cbuf, ibuf, Z_SHIFT), _zb(cbuf, ibuf, Z_E)
    p0, force = _zb(cbuf, ibuf, Z_P0), _zb(cbuf, ibuf, Z_FORCE)
    vmax, drive = _fb(fbuf, ibuf, F_VMAX), _fb(fbuf, ibuf, F_DRIVE)
    half_inv, shift_sq = _fb(fbuf, ibuf, F_HALF_INV), _fb(fbuf, ibuf, F_SHIFT_SQ)
    log_amp, log_out_weight, dist = pair_f[0], pair_f[1], pair_f[3]
    wall_first, wall_len = _ib(ibuf, I_WALL_FIRST), _ib(ibuf, I_WALL_LEN)

    advance_waypoints(cbuf, fbuf, ibuf, reached, wps)
    directions(cbuf, fbuf, ibuf)
    # Elliptical potential: q = r - s_b with s_b = v_b * lookahead (0 for obstacles); r and |r| are
    # the geometry left by the previous substep (or reset).
    for j in range(n + 1):
        sr, si = cmul(vel[j].real, vel[j].imag, lookahead, 0.0)
        shift[j] = complex(sr, si)
        s = cabs(sr, si)
        shift_sq[j] = s * s
    n8 = c & -8
    lanes = _fb(fbuf, ibuf, F_LANES)
    acc_r, acc_i = lanes[:8], lanes[8:]
    acc_r[:] = 0.0
    acc_i[:] = 0.0
    for a in range(n):
        er, ei = e[a].real, -e[a].imag  # conj(e)
        # h * sum of the interaction forces, in OpenBLAS' zdotc order: 8 FMA lanes over the first
        # multiple of 8 partners, the lanes summed, then a plain tail.
        for j in range(n8):
            if j == a or log_amp[a, j] == -np.inf:
                continue  # no force (oneself, or a robot one is unaware of): adding 0 * z changes nothing
            if n < j <= n + wall_len.size and not _nearest_of_wall(dist[a], j, n + 1, wall_first, wall_len):
                continue  # a wall pushes once, from its nearest point
            still = j > n or shift[j] == 0
            mag, zr, zi = _pair_force(pair_r[a, j], dist[a, j], shift[j], shift_sq[j], er, ei, limit,
                                      log_out_weight[a, j], log_amp[a, j], half_inv[j], still)
            lane = j & 7
            acc_r[lane] = _fma(mag, zr, acc_r[lane])
            acc_i[lane] = _fma(mag, zi, acc_i[lane])
        fr, fi = 0.0, 0.0
        if n8:
            fr, fi = _lanes(acc_r), _lanes(acc_i)
            acc_r[:] = 0.0
            acc_i[:] = 0.0
        for j in range(n8, c):
            if j == a or log_amp[a, j] == -np.inf:
                continue  # no force (oneself, or a robot one is unaware of): adding 0 * z changes nothing
            if n < j <= n + wall_len.size and not _nearest_of_wall(dist[a], j, n + 1, wall_first, wall_len):
                continue  # a wall pushes once, from its nearest point
            still = j > n or shift[j] == 0
            mag, zr, zi = _pair_force(pair_r[a, j], dist[a, j], shift[j], shift_sq[j], er, ei, limit,
                                      log_out_weight[a, j], log_amp[a, j], half_inv[j], still)
            fr = fr + mag * zr
            fi = fi + mag * zi
        if solid_log_amp != -np.inf:  # the robot as an obstacle: circular, never scaled out of view
            mag, zr, zi = _pair_force(pair_r[a, n], dist[a, n], shift[n], 0.0, er, ei, limit, 0.0, solid_log_amp,
                                      solid_half_inv, True)
            fr = fr + mag * zr
            fi = fi + mag * zi
        force[a] = complex(fr, fi)
    # Semi-implicit Euler, v += h ((v0 e - v) / tau + f), with the speed cap, then x += h v.
    for a in range(n):
        p0[a] = pos[a]
        vr, vi = cmul(vel[a].real, vel[a].imag, damping, 0.0)
        vr, vi = vr + force[a].real, vi + force[a].imag
        dr_, di_ = cmul(drive[a], 0.0, e[a].real, e[a].imag)
        vr, vi = vr + dr_, vi + di_
        speed = cabs(vr, vi)
        if speed > vmax[a]:
            vr, vi = cmul(vr, vi, vmax[a] / speed, 0.0)
        vel[a] = complex(vr, vi)
        sr, si = cmul(vr, vi, h, 0.0)
        pos[a] = complex(pos[a].real + sr, pos[a].imag + si)
    # Hard guarantees, checked exactly on the new geometry (which the next substep reuses). Nobody
    # moved 2 body radii, so a step that ends clear of an obstacle did not cross it.
    pairs_ok, obstacles_ok = geometry(cbuf, fbuf, ibuf, pair_f, pair_r)
    if not (pairs_ok and obstacles_ok):
        ibuf[I_PROJECTIONS] += 1
        ibuf[I_REVERTED] += project(cbuf, fbuf, ibuf, pair_f, pair_r, pairs_ok, obstacles_ok)


@njit(cache=True, error_model="numpy")
def displace(cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, moves: np.ndarray) -> None:
    """Moves the pedestrians by ``moves`` ((N, 2), m) between two steps, under the same hard guarantees as a
    substep: the geometry is measured at the new positions, and where a pair or an obstacle is too close, or a
    move is long enough to have crossed a wall unseen (``NO_CROSSING_RADII`` body radii), the projection runs
    from the positions before the move (counted like a substep's; its fallback puts back whoever crossed)."""
    n, c = ibuf[I_N], ibuf[I_C]
    pair_r = _zb(cbuf, ibuf, Z_PAIR_R).reshape((n, c))
    pair_f = _fb(fbuf, ibuf, F_PAIR_F).reshape((4, n, c))
    anchor, p0 = _zb(cbuf, ibuf, Z_ANCHOR), _zb(cbuf, ibuf, Z_P0)
    reach = NO_CROSSING_RADII * _fb(fbuf, ibuf, F_PARAMS)[P_RADIUS]
    far = False
    for a in range(n):
        p0[a] = anchor[a]
        anchor[a] = complex(anchor[a].real + moves[a, 0], anchor[a].imag + moves[a, 1])
        far |= cabs(moves[a, 0], moves[a, 1]) >= reach
    pairs_ok, obstacles_ok = geometry(cbuf, fbuf, ibuf, pair_f, pair_r)
    if far or not (pairs_ok and obstacles_ok):
        ibuf[I_PROJECTIONS] += 1
        ibuf[I_REVERTED] += project(cbuf, fbuf, ibuf, pair_f, pair_r, pairs_ok, obstacles_ok)


@njit(cache=True, error_model="numpy")
def step(
    cbuf: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, reached: np.ndarray, wps: np.ndarray,
    robot_x: float, robot_y: float, robot_vx: float, robot_vy: float, substeps: int,
) -> None:
    """One ``SocialForceCrowd.step``: the robot's state, then ``substeps`` substeps."""
    n, c = ibuf[I_N], ibuf[I_C]
    pair_r = _zb(cbuf, ibuf, Z_PAIR_R).reshape((n, c))
    pair_f = _fb(fbuf, ibuf, F_PAIR_F).reshape((4, n, c))
    anchor, vel, dist = _zb(cbuf, ibuf, Z_ANCHOR), _zb(cbuf, ibuf, Z_VEL), pair_f[3]
    if anchor[n].real != robot_x or anchor[n].imag != robot_y:  # the robot's column of the geometry
        anchor[n] = complex(robot_x, robot_y)
        for a in range(n):
            dr, di = anchor[a].real - robot_x, anchor[a].imag - robot_y
            pair_r[a, n] = complex(dr, di)
            dist[a, n] = cabs(dr, di) + TINY
    vel[n] = complex(robot_vx, robot_vy)
    for _ in range(substeps):
        _substep(cbuf, fbuf, ibuf, pair_f, pair_r, reached, wps)
