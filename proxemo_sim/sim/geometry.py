"""Small geometric kernels shared by the simulation and the sensors (numba, no allocation)."""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def segment_distance2(px, py, pz, ux, uy, uz, qx, qy, qz, vx, vy, vz):
    """Squared distance between segments p + s u and q + t v (s, t in [0, 1]); either may be a point."""
    dx, dy, dz = segment_gap(px, py, pz, ux, uy, uz, qx, qy, qz, vx, vy, vz)
    return dx * dx + dy * dy + dz * dz


@numba.njit(cache=True)
def segment_gap(px, py, pz, ux, uy, uz, qx, qy, qz, vx, vy, vz):
    """The vector from the closest point of segment q + t v to the closest point of p + s u (s, t in
    [0, 1]; either segment may be a point)."""
    rx, ry, rz = px - qx, py - qy, pz - qz
    a = ux * ux + uy * uy + uz * uz
    e = vx * vx + vy * vy + vz * vz
    f = vx * rx + vy * ry + vz * rz
    if a <= 1e-12 and e <= 1e-12:
        s = t = 0.0
    elif a <= 1e-12:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = ux * rx + uy * ry + uz * rz
        if e <= 1e-12:
            t, s = 0.0, min(max(-c / a, 0.0), 1.0)
        else:
            b = ux * vx + uy * vy + uz * vz
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > 1e-12 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return rx + s * ux - t * vx, ry + s * uy - t * vy, rz + s * uz - t * vz
