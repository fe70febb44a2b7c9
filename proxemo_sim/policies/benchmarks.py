"""Bench figures of the local navigation stack, and the synthetic scans the bench and tests use.

``run(quick)`` times, on a realistic scene (720-beam scan of a 12 x 8 m room with five people, each
two leg circles, four walking), the two per-step costs of a Dynamic Window policy: building the
costmap with the proxemic fusion and the walkers' predicted sweeps (``costmap_us``), and planning
over it (``planner_us``). Medians, microseconds.
"""

from __future__ import annotations

import numpy as np

from proxemo_sim.fusion.costmap import LIDAR_OFFSET, CostmapConfig, build_costmap
from proxemo_sim.policies.dwa import DWAConfig, DWAPlanner
from proxemo_sim.timing import median_us

LEG_RADIUS = 0.07  # m
LEG_SEPARATION = 0.22  # m between the two leg centres


def default_angles(n_beams: int = 720, fov_deg: float = 270.0) -> np.ndarray:
    """Beam angles (radians, lidar frame) of the Jackal's scanner: beam 0 at -fov/2, counter-clockwise."""
    half = np.radians(fov_deg) / 2
    return np.linspace(-half, half, n_beams)


def synthetic_scan(angles: np.ndarray, circles: np.ndarray | None = None, segments: np.ndarray | None = None,
                   max_range: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Exact ranges of beams from the lidar (at ``LIDAR_OFFSET``) against circles and line segments.

    ``circles`` (m, 3): centre x, y and radius in the robot frame; ``segments`` (s, 4): x1, y1, x2, y2.
    Returns ranges (n,) (``max_range`` where nothing is hit) and hit (n,): the index of the circle hit,
    ``-1`` for a segment or nothing.
    """
    a = np.asarray(angles, dtype=np.float64)
    d = np.stack([np.cos(a), np.sin(a)], axis=-1)  # (n, 2) unit directions
    o = np.asarray(LIDAR_OFFSET, dtype=np.float64)
    best = np.full(a.shape, np.inf)
    hit = np.full(a.shape, -1, dtype=np.int64)
    if circles is not None and len(circles):
        c = np.asarray(circles, dtype=np.float64)
        f = o - c[:, :2]  # (m, 2)
        b = d @ f.T  # (n, m)
        disc = b**2 - (np.sum(f**2, axis=1) - c[:, 2] ** 2)
        t = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
        t = np.where(t > 0, t, np.inf)
        k = np.argmin(t, axis=1)
        tk = t[np.arange(a.size), k]
        closer = tk < best
        best[closer], hit[closer] = tk[closer], k[closer]
    if segments is not None and len(segments):
        s = np.asarray(segments, dtype=np.float64)
        p, e = s[:, :2], s[:, 2:] - s[:, :2]  # (s, 2)
        denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # cross(d, e)
        w = p - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / denom
            u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / denom
        t = np.where((np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf).min(axis=1)
        closer = t < best
        best[closer], hit[closer] = t[closer], -1
    ranges = np.where(best <= max_range, best, max_range)
    return ranges, np.where(best <= max_range, hit, -1)


def legs(x: float, y: float, facing: float) -> np.ndarray:
    """The two leg circles (2, 3) of a person standing at (x, y) facing ``facing`` radians."""
    side = 0.5 * LEG_SEPARATION * np.array([-np.sin(facing), np.cos(facing)])
    return np.array([[x + side[0], y + side[1], LEG_RADIUS], [x - side[0], y - side[1], LEG_RADIUS]])


def room_segments(x_min: float, x_max: float, y_min: float, y_max: float) -> np.ndarray:
    """The four walls (4, 4) of an axis-aligned room in the robot frame."""
    return np.array([[x_min, y_min, x_max, y_min], [x_max, y_min, x_max, y_max],
                     [x_max, y_max, x_min, y_max], [x_min, y_max, x_min, y_min]])


def benchmark_scene(prediction_horizon: float = 1.5) -> tuple[np.ndarray, np.ndarray, list[tuple]]:
    """Ranges, angles and the ``humans`` of five people in a 12 x 8 m room, four of them walking.

    Each person gets ``(beam indices, r_eff, sweep)`` as the social DWA policies build it: the sweep
    is their velocity times ``prediction_horizon`` (none for the one standing, or with 0).
    """
    angles = default_angles()
    # x, y, facing, r_eff, velocity
    people = [(2.5, 0.3, np.pi, 0.95, (-1.3, 0.0)), (3.5, -1.5, 2.5, 0.6, (-0.8, 0.9)),
              (1.5, 2.0, -1.2, 0.45, (0.4, -1.2)), (4.5, 1.2, np.pi, 0.8, (-1.2, 0.2)),
              (-1.0, -2.0, 0.5, 0.3, (0.0, 0.0))]
    circles = np.concatenate([legs(x, y, f) for x, y, f, _, _ in people])
    ranges, hit = synthetic_scan(angles, circles, room_segments(-4.0, 8.0, -4.0, 4.0))
    humans: list[tuple] = []
    for i, (*_, r_eff, velocity) in enumerate(people):
        beams = np.flatnonzero((hit == 2 * i) | (hit == 2 * i + 1))
        sweep = prediction_horizon * np.asarray(velocity)
        humans.append((beams, r_eff, sweep) if np.any(sweep != 0) else (beams, r_eff))
    return ranges, angles, humans


def run(quick: bool = False) -> dict[str, float]:
    """``costmap_us`` and ``planner_us``: median microseconds per call on the benchmark scene."""
    ranges, angles, humans = benchmark_scene()
    config = CostmapConfig()
    planner = DWAPlanner(DWAConfig())
    goal = np.array([6.0, 0.1])
    velocity = np.array([0.6, 0.0])
    costmap = build_costmap(ranges, angles, humans, config, 30.0)  # compiles the numba kernels
    planner.plan(costmap, goal, velocity)
    repeats = 20 if quick else 200
    costmap_us = median_us(lambda: build_costmap(ranges, angles, humans, config, 30.0), repeats)
    planner_us = median_us(lambda: planner.plan(costmap, goal, velocity), repeats)
    return {"costmap_us": costmap_us, "planner_us": planner_us}
