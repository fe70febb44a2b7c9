"""Rays against MuJoCo's primitive geoms, in the geom's own frame: the one ray-casting code of the lidar
(a beam's first hit) and the camera (whether a joint is hidden behind a wall or an obstacle).

Each function takes the ray's origin (ox, oy, oz) and unit direction (dx, dy, dz) in the geom's frame and
returns the entry distance along the ray (m), ``inf`` where it misses.
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np

# mjtGeom values as plain ints (the pybind enum does not compare equal to numpy integers).
PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
BOX = int(mujoco.mjtGeom.mjGEOM_BOX)


@numba.njit(cache=True)
def ray_box(ox, oy, oz, dx, dy, dz, sx, sy, sz):
    """Entry distance of a ray (geom frame, unit direction) into a box of half-sizes s; inf if none."""
    tmin, tmax = 0.0, np.inf
    for o, d, h in ((ox, dx, sx), (oy, dy, sy), (oz, dz, sz)):
        if abs(d) < 1e-12:
            if o < -h or o > h:
                return np.inf
        else:
            t1, t2 = (-h - o) / d, (h - o) / d
            if t1 > t2:
                t1, t2 = t2, t1
            tmin = max(tmin, t1)
            tmax = min(tmax, t2)
            if tmax < tmin:
                return np.inf
    return tmin


@numba.njit(cache=True)
def ray_sphere(ox, oy, oz, dx, dy, dz, r):
    """Entry distance into a sphere of radius r at the origin."""
    b = ox * dx + oy * dy + oz * dz
    disc = b * b - (ox * ox + oy * oy + oz * oz - r * r)
    if disc < 0:
        return np.inf
    t = -b - np.sqrt(disc)
    return t if t >= 0 else np.inf


@numba.njit(cache=True)
def ray_round(ox, oy, oz, dx, dy, dz, r, h, flat):
    """Entry distance into a z-aligned capsule (flat=False) or cylinder (flat=True)."""
    best = np.inf
    a = dx * dx + dy * dy
    if a > 1e-12:
        b = ox * dx + oy * dy
        disc = b * b - a * (ox * ox + oy * oy - r * r)
        if disc >= 0:
            t = (-b - np.sqrt(disc)) / a
            if t >= 0 and abs(oz + t * dz) <= h:
                best = t
    for sign in (-1.0, 1.0):
        if flat:
            if abs(dz) > 1e-12:
                t = (sign * h - oz) / dz
                x, y = ox + t * dx, oy + t * dy
                if t >= 0 and x * x + y * y <= r * r and t < best:
                    best = t
        else:
            t = ray_sphere(ox, oy, oz - sign * h, dx, dy, dz, r)
            if t < best:
                best = t
    return best


@numba.njit(cache=True)
def ray_geom(geom_type, ox, oy, oz, dx, dy, dz, s0, s1, s2):
    """Entry distance into a box, sphere, capsule or cylinder of MuJoCo size (s0, s1, s2): half-sizes, or
    radius and half-length. Scalars, not a size row: this runs per beam, where a slice costs more."""
    if geom_type == BOX:
        return ray_box(ox, oy, oz, dx, dy, dz, s0, s1, s2)
    if geom_type == SPHERE:
        return ray_sphere(ox, oy, oz, dx, dy, dz, s0)
    return ray_round(ox, oy, oz, dx, dy, dz, s0, s1, geom_type == CYLINDER)
