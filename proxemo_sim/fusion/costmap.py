"""A robot-centred costmap from one lidar scan, with ProxEmo's proxemic fusion of the pedestrians.

The costmap is in configuration space for the robot CENTRE: a cell is lethal when the robot's
centre there would put its circumscribed footprint circle (radius ``footprint_radius``) on an
obstacle point, or a pedestrian inside their comfort space. So

- an ordinary lidar point (wall, obstacle, any beam not given to a person) is dilated by a disc of
  radius ``footprint_radius``;
- a person's lidar points are dilated by a disc of radius ``r_eff + footprint_radius``: the
  Minkowski sum of the person's points with their comfort disc ``r_eff``
  (:mod:`proxemo_sim.fusion.proxemics`), grown by the footprint like every obstacle;
- optionally, for a walking person, the segment their comfort space sweeps along a predicted walk
  (a capsule of the same radius from the centroid of their points; see ``build_costmap``).

With ``comfort="graded"`` a person's comfort space is a cost, not a wall: only their body plus a margin
(``hard_radius``, 0.30 m, the nav stack's inflation radius) is lethal; inside the comfort disc (and the swept
capsule) the cost grows with the depth, ``252 min(1, depth / comfort_depth)``, up to the lethal core. A
planner then passes a person at the largest distance the room allows instead of stopping where a comfort
space closes a corridor (the paper's lethal dilation, ``comfort="lethal"``, the default and the env's
``costmap`` observation).

Cost levels (uint8), from the signed clearance ``E`` of a cell centre (metres to the nearest
lethal boundary, negative inside):

| cost     | where                                   | meaning                                           |
|----------|-----------------------------------------|---------------------------------------------------|
| 254      | ``E <= 0``                              | lethal: the robot centre may not be here          |
| 253      | ``0 < E <= inscribed_margin``           | inscribed: one cell of margin for the rasterisation |
| 252 .. 1 | ``inscribed_margin < E <= inflation_radius`` | ``252 exp(-decay (E - inscribed_margin))``, at least 1 |
| 0        | beyond, and everything off the map      | free (nothing seen there)                        |

Geometry: x forward = +col, y left = +row; the grid has ``2 h + 1`` cells a side with
``h = round(size / (2 resolution))`` so the robot sits exactly on the centre cell ``(h, h)``
(201 cells, 10.05 m, by default).
Lidar points are rasterised to cell centres, and a cell's distance to a point is measured between
cell centres (as a Euclidean distance transform of the point cells would).

Why not ``scipy.ndimage.distance_transform_edt``: it does the same job exactly, but one transform of
the 201 x 201 grid took 6.3 ms on this machine (the feature transform is computed for every cell),
against a 2 ms budget for costmap and planner together. Distances matter only within
``r + inflation_radius`` of a point, so a numba loop stamps a disc around each distinct point cell
instead (about 10x faster here). ``tests/test_costmap.py`` checks it against the scipy transform.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

LIDAR_OFFSET: tuple[float, float] = (0.12, 0.0)
"""The lidar's position in the robot frame (m): the URDF's front laser mount."""


@dataclass(frozen=True)
class CostmapConfig:
    """Size and cost levels of the local costmap (metres and uint8 costs)."""

    size: float = 10.0  # m, side of the square map
    resolution: float = 0.05  # m per cell
    footprint_radius: float = math.hypot(0.254, 0.215)  # m, the Jackal's circumscribed radius (0.333)
    inflation_radius: float = 0.30  # m, width of the decaying band beyond lethal (nav stack)
    inscribed_margin: float = 0.05  # m, the 253 band just outside lethal (one cell)
    decay: float = 10.0  # 1/m, exponential fall-off of the band's cost
    lethal: int = 254
    inscribed: int = 253
    comfort: str = "lethal"  # a person's comfort space: "lethal" (the paper's dilation) or "graded" (a cost)
    hard_radius: float = 0.30  # m, graded: the lethal part around a person's points (body and margin)
    comfort_depth: float = 0.6  # m, graded: depth into a comfort space at which its cost reaches 252

    def __post_init__(self) -> None:
        if self.comfort not in ("lethal", "graded"):
            raise ValueError(f"CostmapConfig.comfort must be 'lethal' or 'graded', got {self.comfort!r}")
        for name in ("hard_radius", "comfort_depth"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"CostmapConfig.{name} must be a positive number of metres, got {value!r}")
        for name in ("size", "resolution", "footprint_radius", "inflation_radius", "inscribed_margin", "decay"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"CostmapConfig.{name} must be a finite number >= 0, got {value!r}")
        if self.resolution <= 0 or self.size < self.resolution or self.size / self.resolution > 4096:
            raise ValueError("CostmapConfig needs resolution > 0 and 1 <= size / resolution <= 4096 cells a side, "
                             f"got size={self.size!r}, resolution={self.resolution!r}")
        if self.inscribed_margin > self.inflation_radius:
            raise ValueError(f"CostmapConfig.inscribed_margin ({self.inscribed_margin}) must not exceed "
                             f"inflation_radius ({self.inflation_radius})")
        if not (0 < self.inscribed < self.lethal <= 255):
            raise ValueError(f"CostmapConfig needs 0 < inscribed < lethal <= 255, got inscribed={self.inscribed!r}, "
                             f"lethal={self.lethal!r}")

    @property
    def half_cells(self) -> int:
        """h: cells from the centre cell to the edge; the grid is (2h + 1) cells a side."""
        return int(round(self.size / (2 * self.resolution)))

    @property
    def clearance_cap(self) -> float:
        """The clearance field stops counting here (m): one cell beyond the cost band."""
        return self.inflation_radius + self.resolution


@dataclass
class Costmap:
    """A robot-centred costmap: ``grid[row, col]``, row = y (left +), col = x (forward +)."""

    grid: np.ndarray  # (H, W) uint8 costs, see the module table
    clearance: np.ndarray  # (H, W) float32 signed metres to the lethal boundary, capped at clearance_cap
    resolution: float
    size: float  # m, the grid's actual side: (2h + 1) * resolution
    clearance_cap: float  # m, the largest clearance the field records ("at least this far")
    # (H, W) uint8, only from a graded build with ``keep_comfort`` and at least one person: the comfort spaces'
    # own cost (0 outside them; ``grid`` holds the larger of it and the obstacle cost), for a planner that scores
    # how deep a path goes into people's spaces. None otherwise (no comfort cost anywhere).
    comfort: np.ndarray | None = None
    # (H, W) uint8, only from a build with ``keep_obstacles``: the costs of the points that are no tracked
    # person's (walls, obstacles, untracked people) alone, so that a planner can tell a cell forbidden by a
    # person, who will move, from one forbidden by a wall. None otherwise.
    obstacles: np.ndarray | None = None

    @property
    def half_cells(self) -> int:
        return (self.grid.shape[0] - 1) // 2

    def world_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame points (..., 2) -> (row, col) integer arrays (may fall outside the grid)."""
        p = np.asarray(xy, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"world_to_cell: expected points of shape (..., 2), got {p.shape}")
        h = self.half_cells
        cols = np.rint(p[..., 0] / self.resolution).astype(np.int64) + h
        rows = np.rint(p[..., 1] / self.resolution).astype(np.int64) + h
        return rows, cols

    def inside(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        n = self.grid.shape[0]
        return (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)

    def cost_at(self, xy: np.ndarray) -> np.ndarray:
        """Costs (uint8, shape ...) at robot-frame points (..., 2); 0 off the map."""
        rows, cols = self.world_to_cell(xy)
        ok = self.inside(rows, cols)
        out = np.zeros(rows.shape, dtype=np.uint8)
        out[ok] = self.grid[rows[ok], cols[ok]]
        return out[()] if out.ndim == 0 else out

    def clearance_at(self, xy: np.ndarray, off_map: float | None = None) -> np.ndarray:
        """Signed clearance (m) at robot-frame points (..., 2); ``off_map`` (default: the cap) off the map."""
        rows, cols = self.world_to_cell(xy)
        ok = self.inside(rows, cols)
        out = np.full(rows.shape, self.clearance_cap if off_map is None else off_map, dtype=np.float32)
        out[ok] = self.clearance[rows[ok], cols[ok]]
        return out[()] if out.ndim == 0 else out


@numba.njit(cache=True, fastmath=True)
def _stamp_discs(field, xs, ys, use, radius, group, n_groups, cap, resolution, half):
    """field = min(field, |cell - point cell| - radius) over the disc of radius + cap of each used point.

    Points are rasterised to their cell and taken group by group (one radius per group); a cell
    already stamped by its group is skipped. Each point lowers the whole square of side 2k + 1 around
    its cell (k = ceil((radius + cap) / resolution)) to a table of distances minus the radius, in one
    array minimum (which the compiler vectorises, unlike a loop over the disc's rows): a cell of the
    square beyond the disc gets a value above ``cap``, and ``field`` is never above ``cap``, so the
    square gives the disc's result exactly. (The row loop before session 11 wrote one cell too many when
    ``(radius + cap) / resolution`` was a whole number and the largest reach: a clearance one float step under
    ``cap`` beyond the disc, no cost; none of the registered configurations has such a radius.)
    """
    n_rows, n_cols = field.shape
    reach = np.zeros(xs.size, dtype=np.int64)  # each point's k, computed once (so never above k_max)
    k_max = 0
    for p in range(xs.size):
        if use[p]:
            reach[p] = int(math.ceil((radius[p] + cap) / resolution))
            k_max = max(k_max, reach[p])
    side = 2 * k_max + 1
    quadrant = np.empty((k_max + 1, k_max + 1), dtype=np.float32)  # quadrant[a, b]: the distance of offset (a, b)
    for a in range(k_max + 1):
        for b in range(k_max + 1):
            quadrant[a, b] = math.sqrt(a * a + b * b) * resolution
    # shifted[a, b]: the distance of offset (a - k_max, b - k_max) less the current radius, where it reaches
    shifted = np.empty((side, side), dtype=np.float32)
    shifted_for = np.float32(-1.0)  # the radius ``shifted`` holds (none yet; radii are >= 0, and no NaN test
    # under fastmath)
    seen = np.full((n_rows, n_cols), -1, dtype=np.int32)
    for g in range(n_groups):
        for p in range(xs.size):
            if not use[p] or group[p] != g:
                continue
            c0 = int(math.floor(xs[p] / resolution + 0.5)) + half
            r0 = int(math.floor(ys[p] / resolution + 0.5)) + half
            rad = radius[p]
            k = reach[p]
            if r0 + k < 0 or r0 - k >= n_rows or c0 + k < 0 or c0 - k >= n_cols:
                continue  # the disc misses the map
            if 0 <= r0 < n_rows and 0 <= c0 < n_cols:
                if seen[r0, c0] == g:
                    continue
                seen[r0, c0] = g
            if rad != shifted_for:
                for a in range(k_max - k, k_max + k + 1):
                    for b in range(k_max - k, k_max + k + 1):
                        shifted[a, b] = quadrant[abs(a - k_max), abs(b - k_max)] - rad
                shifted_for = rad
            i0, i1 = max(r0 - k, 0), min(r0 + k, n_rows - 1)
            j0, j1 = max(c0 - k, 0), min(c0 + k, n_cols - 1)
            block = field[i0:i1 + 1, j0:j1 + 1]
            np.minimum(block, shifted[i0 - r0 + k_max:i1 - r0 + k_max + 1, j0 - c0 + k_max:j1 - c0 + k_max + 1], block)


@numba.njit(cache=True, fastmath=True)
def _stamp_capsules(field, rows, cols, sweep_rows, sweep_cols, radius, cap, resolution):
    """field = min(field, distance(cell, segment) - radius) for segments from each cell (row, col)
    to (row + sweep_rows, col + sweep_cols), all in cells.

    A capsule is convex, so each grid row meets it in one interval, found from its two end discs and
    its two straight sides. Inside the interval a cell is nearest to an end (distance from a table) or
    to the segment's interior (distance to the line: linear along the row).
    """
    n_rows, n_cols = field.shape
    reach_max = 0.0
    for p in range(rows.size):
        reach_max = max(reach_max, (radius[p] + cap) / resolution)
    k_max = int(math.ceil(reach_max)) + 2
    table = np.empty((k_max + 1, k_max + 1), dtype=np.float32)
    for u in range(k_max + 1):
        for v in range(k_max + 1):
            table[u, v] = math.sqrt(u * u + v * v) * resolution
    for p in range(rows.size):
        sr, sc = sweep_rows[p], sweep_cols[p]
        length2 = sr * sr + sc * sc
        length = math.sqrt(length2)
        ar, ac = rows[p], cols[p]
        br, bc = ar + sr, ac + sc
        rad = radius[p]
        k = (rad + cap) / resolution  # reach in cells
        lo_i = max(int(math.floor(min(ar, br) - k)), 0)
        hi_i = min(int(math.ceil(max(ar, br) + k)), n_rows - 1)
        for i in range(lo_i, hi_i + 1):
            x_lo, x_hi = math.inf, -math.inf
            for er, ec in ((ar, ac), (br, bc)):  # the end discs
                h2 = k * k - (i - er) ** 2
                if h2 >= 0:
                    h = math.sqrt(h2)
                    x_lo, x_hi = min(x_lo, ec - h), max(x_hi, ec + h)
            if sr != 0:  # the two sides, offset by the reach along the normal
                for sgn in (1.0, -1.0):
                    off_c, off_r = -sr / length * k * sgn, sc / length * k * sgn
                    t = (i - ar - off_r) / sr
                    if 0.0 <= t <= 1.0:
                        x = ac + off_c + t * sc
                        x_lo, x_hi = min(x_lo, x), max(x_hi, x)
            elif sc != 0 and abs(i - ar) <= k:  # a segment along the row: its sides are rows
                x_lo, x_hi = min(x_lo, min(ac, bc)), max(x_hi, max(ac, bc))
            if x_lo > x_hi:
                continue
            j0 = max(int(math.floor(x_lo)), 0)
            j1 = min(int(math.ceil(x_hi)), n_cols - 1)
            di_a, di_b = abs(i - ar), abs(i - br)
            frow = field[i]
            for j in range(j0, j1 + 1):
                along = (j - ac) * sc + (i - ar) * sr  # t * length2
                if along <= 0:
                    d = table[min(di_a, k_max), min(abs(j - ac), k_max)]
                elif along >= length2:
                    d = table[min(di_b, k_max), min(abs(j - bc), k_max)]
                else:
                    d = abs((j - ac) * sr - (i - ar) * sc) / length * resolution
                frow[j] = min(frow[j], d - rad)


@numba.njit(cache=True)
def _costs_from_clearance(field, bits, grid, margin, band, decay, lethal, inscribed):
    """grid from the clearance field (the module table). ``bits`` is ``field`` viewed as int32: a band cell's
    cost is remembered by its clearance's exact bits (most clearances take few distinct values, a table distance
    less a group's radius; a swept capsule's are many), so the exponential runs about once per value."""
    top = inscribed - 1
    keys = np.full(4096, -1, dtype=np.int32)  # -1: the bits of a NaN, which no clearance is
    costs = np.zeros(4096, dtype=np.uint8)
    for i in range(field.shape[0]):
        frow, brow, grow = field[i], bits[i], grid[i]
        for j in range(field.shape[1]):
            e = frow[j]
            if e > band:  # most cells: free (e > band >= margin >= 0), tested first
                grow[j] = 0
            elif e <= 0.0:
                grow[j] = lethal
            elif e <= margin:
                grow[j] = inscribed
            else:
                b = brow[j]
                h = (b ^ (b >> 12)) & 4095
                if keys[h] != b:
                    keys[h] = b
                    costs[h] = max(1, min(top, int(round(top * math.exp(-decay * (e - margin))))))
                grow[j] = costs[h]


@numba.njit(cache=True)
def _points_of_scan(r, cos, sin, max_range, ox, oy, xy, has_return):
    """xy = lidar offset + r (cos, sin) and the return mask, in place; 1 for a non-finite range, 2 for a negative
    one, else 0. The same float operations as numpy's ``offset + r * cos(a)``, so the same bits."""
    for i in range(r.size):
        ri = r[i]
        if not math.isfinite(ri):
            return 1
        if ri < 0.0:
            return 2
        xy[i, 0] = ox + ri * cos[i]
        xy[i, 1] = oy + ri * sin[i]
        has_return[i] = ri > 0.0 and ri < max_range
    return 0


# The beam angles of the last scan (their bytes) and their cosines and sines: a lidar's angles do not change,
# and the trigonometry was a fifth of a costmap's time. Keyed by the values, not by the array object; one tuple,
# replaced whole.
_TRIG_CACHE: tuple = (b"", np.zeros(0), np.zeros(0))


def _beam_trig(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """cos and sin of the angles (float64, 1-D), or None if an angle is not finite."""
    global _TRIG_CACHE
    key, cos, sin = _TRIG_CACHE
    if key != angles.tobytes():
        if not np.all(np.isfinite(angles)):
            return None
        key, cos, sin = _TRIG_CACHE = (angles.tobytes(), np.cos(angles), np.sin(angles))
    return cos, sin


def scan_points(ranges: np.ndarray, angles: np.ndarray, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame (n, 2) points of a scan and the (n,) mask of beams with a return (range < max_range)."""
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    if r.ndim != 1 or a.shape != r.shape:
        raise ValueError(f"ranges and angles must be 1-D of the same length, got shapes {r.shape} and {a.shape}")
    trig = _beam_trig(a)
    xy = np.empty((r.size, 2))
    has_return = np.empty(r.size, dtype=np.bool_)
    code = _points_of_scan(r, *trig, float(max_range), LIDAR_OFFSET[0], LIDAR_OFFSET[1], xy, has_return) \
        if trig is not None else 1
    # The checks in their old order: anything not finite, then a negative range, then max_range.
    if code == 1 or (code == 2 and not np.all(np.isfinite(r))):
        raise ValueError("ranges and angles must be finite (no-return beams read max_range, not inf or NaN)")
    if code == 2:
        raise ValueError("ranges must be >= 0")
    if not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be a positive finite number, got {max_range!r}")
    return xy, has_return


def build_costmap(ranges: np.ndarray, angles: np.ndarray, humans: Sequence[tuple] = (),
                  config: CostmapConfig | None = None, max_range: float = 30.0, keep_comfort: bool = False,
                  keep_obstacles: bool = False) -> Costmap:
    """Costmap of one scan: ``humans`` lists ``(beam indices, r_eff)`` per person (r_eff in metres).

    A person's beams are taken out of the ordinary obstacle points and dilated by
    ``r_eff + footprint_radius`` instead; beams without a return (``range >= max_range``) are ignored.
    An optional third element ``sweep`` (2,), a robot-frame displacement in metres, adds the region
    the comfort space sweeps along a predicted walk: the segment from the centroid of the person's
    points to the centroid plus ``sweep`` (both rounded to cells), dilated by the same radius. One
    capsule per person rather than one per point: about 12 times cheaper, and within a few
    centimetres of the exact sweep for a person's points spread over 0.2-0.3 m.

    ``keep_comfort``: with graded comfort spaces and at least one person, also return their own cost
    (``Costmap.comfort``; a DWA comfort critic reads it), one more pass over the grid.
    ``keep_obstacles``: also return the costs of the points that belong to no person (``Costmap.obstacles``):
    the ordinary points are stamped first (the same field either way, a minimum in any order), the field is
    kept, and one more cost pass turns it into costs.
    """
    cfg = CostmapConfig() if config is None else config
    xy, has_return = scan_points(ranges, angles, max_range)
    n = xy.shape[0]
    h, res = cfg.half_cells, cfg.resolution
    cap = cfg.clearance_cap
    side = 2 * h + 1
    field = np.full((side, side), cap, dtype=np.float32)

    graded = cfg.comfort == "graded"
    radius = np.full(n, cfg.footprint_radius, dtype=np.float32)  # set from float64 values, as the kernels read them
    soft = np.zeros(n, dtype=np.float32)  # graded: the comfort disc's radius around each person point
    group = np.zeros(n, dtype=np.int32)  # 0: ordinary obstacle points, k + 1: person k
    capsules = []  # (row, col, sweep rows, sweep cols, radius) of walking people
    if len(humans):
        checked = [_checked_person(k, item, n) for k, item in enumerate(humans)]
        beams_of = [beams for beams, _, _ in checked]
        r_effs = np.array([r_eff for _, r_eff, _ in checked])
        # Written person after person (a beam given to two people keeps the later one's values).
        _fill_people(radius, soft, group, np.concatenate(beams_of), np.array([b.size for b in beams_of]),
                     np.minimum(cfg.hard_radius, r_effs) + cfg.footprint_radius if graded
                     else r_effs + cfg.footprint_radius, r_effs + cfg.footprint_radius)
        for beams, r_eff, sweep in checked:
            if sweep is None:
                continue
            pts = xy[beams[has_return[beams]]]
            if len(pts):
                centre = np.floor(pts.mean(axis=0) / res + 0.5).astype(np.int64) + h  # (col, row) cell
                move = np.floor(sweep / res + 0.5).astype(np.int64)  # rounded to whole cells
                capsules.append((centre[1], centre[0], move[1], move[0], r_eff + cfg.footprint_radius))
    # Graded: the swept capsules and the comfort discs go into a field of their own, which sets costs only.
    comfort_field = np.full((side, side), cap, dtype=np.float32) if graded and len(humans) else None
    if capsules:
        c = np.array(capsules)
        _stamp_capsules(field if comfort_field is None else comfort_field, c[:, 0].astype(np.int64),
                        c[:, 1].astype(np.int64), c[:, 2].astype(np.int64), c[:, 3].astype(np.int64),
                        c[:, 4].astype(np.float32), np.float32(cap), np.float32(res))
    obstacles = None
    if keep_obstacles:  # the ordinary points in a field of their own, then into the main one (a minimum: the same)
        ordinary = has_return & (group == 0)
        walls = np.full((side, side), cap, dtype=np.float32)
        _stamp_discs(walls, xy[:, 0], xy[:, 1], ordinary, radius, group, 1, np.float32(cap), np.float32(res), h)
        obstacles = np.empty((side, side), dtype=np.uint8)
        _costs_from_clearance(walls, walls.view(np.int32), obstacles, np.float32(cfg.inscribed_margin),
                              np.float32(cfg.inflation_radius), np.float32(cfg.decay), np.uint8(cfg.lethal),
                              np.uint8(cfg.inscribed))
        np.minimum(field, walls, out=field)
        _stamp_discs(field, xy[:, 0], xy[:, 1], has_return & ~ordinary, radius, group, len(humans) + 1,
                     np.float32(cap), np.float32(res), h)
    else:
        _stamp_discs(field, xy[:, 0], xy[:, 1], has_return, radius, group, len(humans) + 1,
                     np.float32(cap), np.float32(res), h)
    grid = np.empty((side, side), dtype=np.uint8)
    _costs_from_clearance(field, field.view(np.int32), grid, np.float32(cfg.inscribed_margin),
                          np.float32(cfg.inflation_radius), np.float32(cfg.decay), np.uint8(cfg.lethal),
                          np.uint8(cfg.inscribed))
    comfort = None
    if comfort_field is not None:
        people = group > 0
        _stamp_discs(comfort_field, xy[:, 0], xy[:, 1], has_return & people, soft, group,
                     len(humans) + 1, np.float32(cap), np.float32(res), h)
        _comfort_costs(comfort_field, grid, np.float32(cfg.comfort_depth), np.uint8(cfg.inscribed))
        if keep_comfort:
            comfort = np.zeros((side, side), dtype=np.uint8)
            _comfort_costs(comfort_field, comfort, np.float32(cfg.comfort_depth), np.uint8(cfg.inscribed))
    return Costmap(grid=grid, clearance=field, resolution=res, size=side * res, clearance_cap=cap, comfort=comfort,
                   obstacles=obstacles)


def _checked_person(k: int, item, n: int) -> tuple[np.ndarray, float, np.ndarray | None]:
    """``humans[k]`` of :func:`build_costmap` checked: (beam indices, r_eff, sweep or None)."""
    if not (isinstance(item, (tuple, list)) and len(item) in (2, 3)):
        raise ValueError(f"humans[{k}] must be a (beam indices, r_eff[, sweep]) tuple, got {item!r}")
    beams = np.asarray(item[0])
    r_eff = float(item[1])
    if beams.ndim != 1 or (beams.size and beams.dtype.kind not in "iu"):
        raise ValueError(f"humans[{k}]: beam indices must be a 1-D integer array, got {beams!r}")
    if beams.size and not _indices_below(beams, n):
        raise ValueError(f"humans[{k}]: beam indices must lie in [0, {n}), got {beams.min()}..{beams.max()}")
    if not (math.isfinite(r_eff) and r_eff >= 0):
        raise ValueError(f"humans[{k}]: r_eff must be a finite number >= 0 (metres), got {item[1]!r}")
    sweep = None
    if len(item) == 3:
        sweep = np.asarray(item[2], dtype=np.float64)
        if sweep.shape != (2,) or not np.all(np.isfinite(sweep)):
            raise ValueError(f"humans[{k}]: sweep must be a finite (dx, dy) displacement, got {item[2]!r}")
    return beams.astype(np.int64, copy=False), r_eff, sweep


@numba.njit(cache=True)
def _fill_people(radius, soft, group, beams, counts, hard, comfort):
    """radius, soft and group of each person's beams (``beams``: every person's indices one after the other,
    ``counts`` of them each), person k's values ``hard[k]``, ``comfort[k]`` and k + 1, in order."""
    start = 0
    for k in range(counts.size):
        for i in range(start, start + counts[k]):
            b = beams[i]
            radius[b] = hard[k]
            soft[b] = comfort[k]
            group[b] = k + 1
        start += counts[k]


@numba.njit(cache=True)
def _indices_below(indices, n):
    for i in indices:
        if i < 0 or i >= n:
            return False
    return True


@numba.njit(cache=True)
def _comfort_costs(comfort_field, grid, depth_scale, inscribed):
    """grid = max(grid, 252 min(1, depth / depth_scale)) inside the comfort spaces (field < 0), lethal and
    inscribed cells untouched."""
    top = inscribed - 1
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            e = comfort_field[i, j]
            if e < 0.0 and grid[i, j] < top:
                grid[i, j] = max(grid[i, j], max(1, min(top, int(round(top * (-e) / depth_scale)))))
