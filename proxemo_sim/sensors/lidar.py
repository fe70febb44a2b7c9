"""A planar 2D lidar (SICK LMS1xx on the Jackal) that casts only against what its plane can hit.

``mj_multiRay`` tests every beam against every geom of the scene, so its cost grows with the
crowd (about 450 us for 360 beams against 172 geoms). This lidar casts the same rays but culls
first: a geom is tested only if it reaches the scan plane within range, and then only by the beams
inside the angle it subtends (the hull of a box's corners; a capsule's or cylinder's axis segment
widened by its radius). The surviving (beam, geom) pairs, one or two per beam, are intersected
exactly in the geom's own frame, in a numba-compiled loop: at this size numpy's per-call overhead
(2-10 us a call) would cost more than the arithmetic. ``tests/test_lidar.py`` checks every beam
against ``mj_multiRay`` on the same scene.

Beam order: beam 0 points ``-fov/2`` (to the robot's right), angles increase counter-clockwise,
beam ``n-1`` points ``+fov/2``; angles are in the lidar site's frame (x forward, y left).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import mujoco
import numba
import numpy as np

from proxemo_sim.sensors.raycast import BOX, CAPSULE, CYLINDER, PLANE, SPHERE, ray_box, ray_round, ray_sphere
from proxemo_sim.sim.arena import (
    GROUP_ARENA,
    GROUP_PEDESTRIAN,
    OBSTACLE_PREFIX,
    PEDESTRIAN_PREFIX,
    WALL_PREFIX,
)


class HitKind(enum.IntEnum):
    """What a beam hit. ``LidarScan.hit_id`` then holds the wall, obstacle or pedestrian index."""

    NOTHING = 0
    WALL = 1
    OBSTACLE = 2
    PEDESTRIAN = 3
    FLOOR = 4  # only when the robot tilts far enough for the plane to meet the ground


MAX_BEAMS = 100_000  # far beyond any 2D lidar; bounds what a config file can make us allocate


@dataclass(frozen=True)
class LidarConfig:
    """The scanner's figures; defaults are the Jackal's SICK LMS1xx (REFERENCE section 6)."""

    fov_deg: float = 270.0
    n_beams: int = 720
    min_range: float = 0.1  # m; closer returns read as min_range
    max_range: float = 30.0  # m; beams that hit nothing read max_range
    noise_std: float = 0.001  # m, Gaussian range noise on returns
    groups: tuple[int, ...] = (GROUP_ARENA, GROUP_PEDESTRIAN)  # geom groups the beams can hit

    def __post_init__(self) -> None:
        if not (0 < self.fov_deg <= 360):
            raise ValueError(f"LidarConfig.fov_deg must be in (0, 360], got {self.fov_deg!r}")
        if (isinstance(self.n_beams, bool) or not isinstance(self.n_beams, int) or not
                1 <= self.n_beams <= MAX_BEAMS):
            raise ValueError(f"LidarConfig.n_beams must be an integer in [1, {MAX_BEAMS}], got {self.n_beams!r}")
        if not (0 <= self.min_range < self.max_range) or not np.isfinite(self.max_range):
            raise ValueError("LidarConfig needs 0 <= min_range < max_range < inf, got "
                             f"min_range={self.min_range!r}, max_range={self.max_range!r}")
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ValueError(f"LidarConfig.noise_std must be a finite number >= 0, got {self.noise_std!r}")

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (radians) in the site frame, in beam order."""
        half = np.radians(self.fov_deg) / 2
        if self.fov_deg >= 360:  # a full circle would repeat its first beam at the end
            return -half + np.arange(self.n_beams) * (2 * half / self.n_beams)
        return np.linspace(-half, half, self.n_beams)


@dataclass
class LidarScan:
    ranges: np.ndarray  # (n,) float64 metres, noise included, clipped to [min_range, max_range]
    hit_kind: np.ndarray  # (n,) int8 HitKind
    hit_id: np.ndarray  # (n,) int16: wall / obstacle / pedestrian index, -1 for nothing or floor
    origin: np.ndarray  # (3,) world position of the scan
    rotation: np.ndarray  # (3, 3) world orientation of the scan frame


_INF = np.inf
@numba.njit(cache=True)
def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@numba.njit(cache=True)
def _scan(site, site_xpos, site_xmat, geom_xpos, geom_xmat, origin, rot, geom_size, geoms, types, kinds, hit_ids,
          floors, cos_a, sin_a, a0, da, min_range, max_range, noise, noise_std, best, winner, ranges, kind, hit_id):
    """:func:`_cast` from the lidar site's pose, copied into ``origin`` and ``rot`` (3 x 3)."""
    for i in range(3):
        origin[i] = site_xpos[site, i]
        for j in range(3):
            rot[i, j] = site_xmat[site, 3 * i + j]
    _cast(origin, rot, geom_xpos, geom_xmat, geom_size, geoms, types, kinds, hit_ids, floors, cos_a, sin_a, a0, da,
          min_range, max_range, noise, noise_std, best, winner, ranges, kind, hit_id)


@numba.njit(cache=True)
def _cast(origin, rot, geom_xpos, geom_xmat, geom_size, geoms, types, kinds, hit_ids, floors,
          cos_a, sin_a, a0, da, min_range, max_range, noise, noise_std, best, winner, ranges, kind, hit_id):
    """Cast every beam against the geoms, culling by the angle each geom subtends in the scan plane.

    ``best``/``winner`` are scratch (nearest distance and geom row per beam); the results go to
    ``ranges``, ``kind`` and ``hit_id``. The scan frame is ``rot`` (columns x, y, z); beams lie in
    its x-y plane. ``noise`` holds one standard normal draw per beam (or nothing).
    """
    n = cos_a.size
    best[:] = np.inf
    winner[:] = -1
    corner = np.empty(3)
    az = np.empty(2)
    ax = np.empty(2)
    ay = np.empty(2)
    xpos = geom_xpos
    size = geom_size
    for row in range(geoms.size):
        g = geoms[row]
        gt = types[row]
        R = geom_xmat[g].reshape(3, 3)
        cx, cy, cz = xpos[g, 0] - origin[0], xpos[g, 1] - origin[1], xpos[g, 2] - origin[2]
        # Geom centre in the scan frame.
        sx_ = cx * rot[0, 0] + cy * rot[1, 0] + cz * rot[2, 0]
        sy_ = cx * rot[0, 1] + cy * rot[1, 1] + cz * rot[2, 1]
        full = False
        lo = 0.0
        hi = 0.0
        if gt == BOX:  # box: the angular hull of its eight corners
            zmin, zmax = np.inf, -np.inf
            bearing = np.arctan2(sy_, sx_)
            dlo, dhi = np.inf, -np.inf
            for k in range(8):
                for i in range(3):
                    corner[i] = xpos[g, i] - origin[i]
                    for j in range(3):
                        sgn = 1.0 if (k >> j) & 1 else -1.0
                        corner[i] += R[i, j] * sgn * size[g, j]
                px = corner[0] * rot[0, 0] + corner[1] * rot[1, 0] + corner[2] * rot[2, 0]
                py = corner[0] * rot[0, 1] + corner[1] * rot[1, 1] + corner[2] * rot[2, 1]
                pz = corner[0] * rot[0, 2] + corner[1] * rot[1, 2] + corner[2] * rot[2, 2]
                zmin = min(zmin, pz)
                zmax = max(zmax, pz)
                dlt = _wrap(np.arctan2(py, px) - bearing)
                dlo = min(dlo, dlt)
                dhi = max(dhi, dlt)
            if zmin > 0 or zmax < 0:
                continue
            if np.sqrt(sx_ * sx_ + sy_ * sy_) - np.sqrt(size[g, 0] ** 2 + size[g, 1] ** 2 + size[g, 2] ** 2) \
                    > max_range:
                continue
            full = dhi - dlo > np.pi - 1e-6
            lo, hi = bearing + dlo, bearing + dhi
        else:  # sphere, capsule, cylinder: the axis segment widened by the radius
            r = size[g, 0]
            h = 0.0 if gt == SPHERE else size[g, 1]
            for e in range(2):
                sgn = 1.0 if e == 0 else -1.0
                qx, qy, qz = cx + sgn * h * R[0, 2], cy + sgn * h * R[1, 2], cz + sgn * h * R[2, 2]
                ax[e] = qx * rot[0, 0] + qy * rot[1, 0] + qz * rot[2, 0]
                ay[e] = qx * rot[0, 1] + qy * rot[1, 1] + qz * rot[2, 1]
                az[e] = qx * rot[0, 2] + qy * rot[1, 2] + qz * rot[2, 2]
            if min(az[0], az[1]) - r > 0 or max(az[0], az[1]) + r < 0:
                continue
            ux, uy = ax[1] - ax[0], ay[1] - ay[0]
            den = ux * ux + uy * uy
            s = 0.0 if den < 1e-18 else min(max(-(ax[0] * ux + ay[0] * uy) / den, 0.0), 1.0)
            px, py = ax[0] + s * ux, ay[0] + s * uy
            dist = np.sqrt(px * px + py * py)
            if dist - r > max_range:
                continue
            if dist <= r:
                full = True
            else:
                b0 = np.arctan2(ay[0], ax[0])
                spread = _wrap(np.arctan2(ay[1], ax[1]) - b0)
                pad = np.arcsin(min(r / dist, 1.0))
                lo = b0 + min(spread, 0.0) - pad
                hi = b0 + max(spread, 0.0) + pad
        # Ray origin and in-plane axes in the geom frame: R^T (p - c), R^T ex, R^T ey.
        ox = -(cx * R[0, 0] + cy * R[1, 0] + cz * R[2, 0])
        oy = -(cx * R[0, 1] + cy * R[1, 1] + cz * R[2, 1])
        oz = -(cx * R[0, 2] + cy * R[1, 2] + cz * R[2, 2])
        ux_ = rot[0, 0] * R[0, 0] + rot[1, 0] * R[1, 0] + rot[2, 0] * R[2, 0]
        uy_ = rot[0, 0] * R[0, 1] + rot[1, 0] * R[1, 1] + rot[2, 0] * R[2, 1]
        uz_ = rot[0, 0] * R[0, 2] + rot[1, 0] * R[1, 2] + rot[2, 0] * R[2, 2]
        vx_ = rot[0, 1] * R[0, 0] + rot[1, 1] * R[1, 0] + rot[2, 1] * R[2, 0]
        vy_ = rot[0, 1] * R[0, 1] + rot[1, 1] * R[1, 1] + rot[2, 1] * R[2, 1]
        vz_ = rot[0, 1] * R[0, 2] + rot[1, 1] * R[1, 2] + rot[2, 1] * R[2, 2]
        for shift in range(3):
            if full:
                if shift > 0:
                    break
                i0, i1 = 0, n - 1
            else:
                off = (shift - 1) * 2 * np.pi
                i0 = max(int(np.ceil((lo + off - a0) / da - 1e-9)), 0)
                i1 = min(int(np.floor((hi + off - a0) / da + 1e-9)), n - 1)
            s0, s1, s2 = size[g, 0], size[g, 1], size[g, 2]
            for i in range(i0, i1 + 1):
                dx = cos_a[i] * ux_ + sin_a[i] * vx_
                dy = cos_a[i] * uy_ + sin_a[i] * vy_
                dz = cos_a[i] * uz_ + sin_a[i] * vz_
                # The dispatch of raycast.ray_geom, written out: a call per beam cost 20% of the scan.
                if gt == BOX:
                    t = ray_box(ox, oy, oz, dx, dy, dz, s0, s1, s2)
                elif gt == SPHERE:
                    t = ray_sphere(ox, oy, oz, dx, dy, dz, s0)
                else:
                    t = ray_round(ox, oy, oz, dx, dy, dz, s0, s1, gt == CYLINDER)
                if t < best[i]:
                    best[i] = t
                    winner[i] = row
    for f in floors:
        # Ground planes: reached only when the scan plane tilts down.
        nx, ny, nz = geom_xmat[f, 2], geom_xmat[f, 5], geom_xmat[f, 8]
        h = (geom_xpos[f, 0] - origin[0]) * nx + (geom_xpos[f, 1] - origin[1]) * ny \
            + (geom_xpos[f, 2] - origin[2]) * nz
        for i in range(n):
            den = (cos_a[i] * rot[0, 0] + sin_a[i] * rot[0, 1]) * nx \
                + (cos_a[i] * rot[1, 0] + sin_a[i] * rot[1, 1]) * ny \
                + (cos_a[i] * rot[2, 0] + sin_a[i] * rot[2, 1]) * nz
            if den < -1e-12:
                t = h / den
                if 0 <= t < best[i]:
                    best[i] = t
                    winner[i] = -2
    for i in range(n):
        t = best[i]
        if t <= max_range:
            if noise.size:
                t += noise_std * noise[i]
            ranges[i] = min(max(t, min_range), max_range)
            w = winner[i]
            if w == -2:
                kind[i] = 4  # HitKind.FLOOR
                hit_id[i] = -1
            else:
                kind[i] = kinds[w]
                hit_id[i] = hit_ids[w]
        else:
            ranges[i] = max_range
            kind[i] = 0
            hit_id[i] = -1


class Lidar:
    """Casts a scan from a site; look-ups by name happen once, at construction."""

    def __init__(self, model: mujoco.MjModel, site: int | str = "lidar", config: LidarConfig | None = None):
        self.model = model
        self.config = config or LidarConfig()
        if isinstance(site, str):
            site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
            if site_id < 0:
                raise ValueError(f"the model has no site named {site!r} for the lidar")
            site = site_id
        self.site = int(site)
        cfg = self.config
        a = cfg.angles
        self.angles = a
        self._dirs_local = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        self._a0 = float(a[0])
        self._da = float(a[1] - a[0]) if cfg.n_beams > 1 else 1.0

        groups = np.isin(model.geom_group, cfg.groups)
        visible = model.geom_rgba[:, 3] > 0  # mj_ray ignores fully transparent geoms too
        candidates = np.flatnonzero(groups & visible)
        kinds, ids, floors, keep = [], [], [], []
        for g in candidates:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or ""
            gtype = int(model.geom_type[g])
            if gtype == PLANE:
                floors.append(int(g))
                continue
            if gtype not in (BOX, CYLINDER, CAPSULE, SPHERE):
                raise ValueError(f"lidar: geom {name!r} has type {mujoco.mjtGeom(gtype).name}, which this "
                                 "lidar cannot intersect; use box, cylinder, capsule or sphere, or move it "
                                 "out of the lidar's geom groups")
            if name.startswith(PEDESTRIAN_PREFIX):
                kinds.append(HitKind.PEDESTRIAN)
                ids.append(int(name[len(PEDESTRIAN_PREFIX):].split("_")[0]))
            elif name.startswith(WALL_PREFIX):
                kinds.append(HitKind.WALL)
                ids.append(int(name[len(WALL_PREFIX):] or -1))
            elif name.startswith(OBSTACLE_PREFIX):
                kinds.append(HitKind.OBSTACLE)
                ids.append(int(name[len(OBSTACLE_PREFIX):] or -1))
            else:
                kinds.append(HitKind.OBSTACLE)
                ids.append(-1)
            keep.append(int(g))
        self.geoms = np.array(keep, dtype=np.int64)
        self.geom_kind = np.array(kinds, dtype=np.int8)
        self.geom_hit_id = np.array(ids, dtype=np.int16)
        self.floor_geoms = np.array(floors, dtype=np.int64)
        self._type = model.geom_type[self.geoms]
        # Geoms are grouped by primitive type once; each scan intersects one batch per type.
        self._type = self._type.astype(np.int64)
        self._cos, self._sin = np.cos(a), np.sin(a)
        self._best = np.empty(cfg.n_beams)
        self._winner = np.empty(cfg.n_beams, np.int64)
        self._no_noise = np.empty(0)
        self._data = self._bound_config = None
        self._fov_deg, self._groups = cfg.fov_deg, tuple(cfg.groups)  # what the tables above were built for

    def scan(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> LidarScan:
        """One scan; ``rng`` adds the configured range noise (None: noise-free)."""
        if data is not self._data or self.config is not self._bound_config:
            self._bind(data)
        n = self._n
        noise = rng.standard_normal(out=self._noise) if (rng is not None and self._noise_std > 0) else self._no_noise
        origin, rot = np.empty(3), np.empty((3, 3))
        ranges, kind, hit_id = np.empty(n), np.empty(n, np.int8), np.empty(n, np.int16)
        _scan(self.site, *self._views, origin, rot, *self._static, noise, self._noise_std, self._best, self._winner,
              ranges, kind, hit_id)
        return LidarScan(ranges, kind, hit_id, origin, rot)

    def _bind(self, data: mujoco.MjData) -> None:
        """Keep the arrays every scan reads (the bindings build a new array object on each attribute
        access; every scan would pay for a dozen)."""
        cfg, m = self.config, self.model
        if cfg.n_beams != self._cos.size or cfg.fov_deg != self._fov_deg or tuple(cfg.groups) != self._groups:
            raise ValueError(f"lidar.config changed its beams or geom groups (n_beams {cfg.n_beams}, fov_deg "
                             f"{cfg.fov_deg}, groups {tuple(cfg.groups)}); expected those it was built with "
                             f"({self._cos.size}, {self._fov_deg}, {self._groups}): build a new Lidar")
        self._data, self._bound_config = data, cfg
        self._n = cfg.n_beams
        self._noise = np.empty(cfg.n_beams)
        self._noise_std = float(cfg.noise_std)
        self._views = (data.site_xpos, data.site_xmat, data.geom_xpos, data.geom_xmat)
        self._static = (m.geom_size, self.geoms, self._type, self.geom_kind, self.geom_hit_id, self.floor_geoms,
                        self._cos, self._sin, self._a0, self._da, float(cfg.min_range), float(cfg.max_range))

    def scan_multiray(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The same scan through ``mj_multiRay`` over the whole scene: (distances, geom ids).

        The reference for tests and benchmarks; -1 distance means no hit.
        """
        n = self.config.n_beams
        origin = data.site_xpos[self.site].copy()
        rot = data.site_xmat[self.site].reshape(3, 3)
        dirs = np.ascontiguousarray((self._dirs_local @ rot.T).reshape(-1))
        groups = np.zeros(6, np.uint8)
        groups[list(self.config.groups)] = 1
        geomid = np.zeros(n, np.int32)
        dist = np.zeros(n)
        mujoco.mj_multiRay(self.model, data, origin, dirs, groups, 1, -1, geomid, dist, None, n,
                           self.config.max_range)
        return dist, geomid
