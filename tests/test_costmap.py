"""The proxemic costmap: hand-computed cells, the Minkowski sums, and the scipy distance transform."""

import math

import numpy as np
import pytest
from scipy import ndimage

from proxemo_sim.fusion.costmap import LIDAR_OFFSET, CostmapConfig, build_costmap
from proxemo_sim.fusion.proxemics import FIXED_INNER_SPACE, comfort_space, inflation_radius
from proxemo_sim.policies.benchmarks import default_angles, legs, room_segments, synthetic_scan

FOOT = math.hypot(0.254, 0.215)
RES = 0.05


def band_cost(e: float, cfg: CostmapConfig | None = None) -> int:
    cfg = CostmapConfig() if cfg is None else cfg
    return max(1, min(252, round(252 * math.exp(-cfg.decay * (e - cfg.inscribed_margin)))))


def single_point(x: float, y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """One beam whose return lies at robot-frame (x, y)."""
    dx, dy = x - LIDAR_OFFSET[0], y - LIDAR_OFFSET[1]
    return np.array([math.hypot(dx, dy)]), np.array([math.atan2(dy, dx)])


def test_geometry_of_the_grid():
    cm = build_costmap(np.array([30.0]), np.array([0.0]))
    assert cm.grid.shape == (201, 201) and cm.grid.dtype == np.uint8
    assert cm.size == pytest.approx(201 * RES)
    assert not cm.grid.any()  # a beam without a return marks nothing
    rows, cols = cm.world_to_cell(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-0.52, -0.49]]))
    np.testing.assert_array_equal(rows, [100, 100, 120, 90])  # row = y (left +)
    np.testing.assert_array_equal(cols, [100, 120, 100, 90])  # col = x (forward +)


def test_one_obstacle_point_by_hand():
    """A point 3 m ahead: lethal out to the footprint radius, then 253, then the decaying band."""
    cm = build_costmap(*single_point(3.0))
    row = cm.grid[100]
    # Distances from cell centres (x = 0.05 col offset) to the point at x = 3.0 (col 160).
    assert row[160] == 254 and row[166] == 254  # 0.30 m <= 0.333
    assert row[167] == 253  # 0.35 m: 0.017 beyond lethal, within the 0.05 margin
    assert row[168] == band_cost(0.40 - FOOT)  # 212
    assert row[172] == band_cost(0.60 - FOOT)  # 29
    assert row[173] == 0  # 0.65 m: beyond lethal + 0.30
    assert row[154] == 254 and row[153] == 253  # symmetric behind the point
    assert cm.grid[106, 160] == 254 and cm.grid[107, 160] == 253  # and sideways
    assert cm.grid[100, 100] == 0 and cm.cost_at(np.array([0.0, 0.0])) == 0
    assert cm.cost_at(np.array([3.3, 0.0])) == 254
    assert cm.cost_at(np.array([30.0, 0.0])) == 0  # off the map: free
    assert cm.clearance_at(np.array([3.4, 0.0])) == pytest.approx(0.40 - FOOT, abs=1e-6)
    assert cm.clearance_at(np.array([3.0, 0.0])) == pytest.approx(-FOOT, abs=1e-6)
    assert cm.clearance_at(np.array([0.0, 0.0])) == pytest.approx(cm.clearance_cap)


def test_a_point_just_off_the_map_still_inflates_its_edge():
    cm = build_costmap(*single_point(5.2))
    assert cm.grid[100, 200] == 254  # x = 5.0, 0.2 m from the point
    assert cm.grid[100, 196] == band_cost(0.4 - FOOT)


def test_person_points_are_dilated_by_r_eff_plus_footprint():
    cm = build_costmap(*single_point(3.0), humans=[(np.array([0]), 0.5)])
    row = cm.grid[100]
    assert row[144] == 254 and row[143] == 253  # 0.80 m <= 0.833, 0.85 m beyond it
    assert row[176] == 254 and row[177] == 253
    assert row[138] == band_cost(1.10 - 0.5 - FOOT)


def reference_clearance(points_per_set, radii, cfg: CostmapConfig) -> np.ndarray:
    """The same field from scipy's Euclidean distance transform of each set's point cells."""
    h = cfg.half_cells
    pad = 60
    side = 2 * h + 1
    field = np.full((side, side), cfg.clearance_cap)
    for pts, radius in zip(points_per_set, radii, strict=True):
        mask = np.ones((side + 2 * pad, side + 2 * pad), bool)
        cols = np.floor(pts[:, 0] / cfg.resolution + 0.5).astype(int) + h + pad
        rows = np.floor(pts[:, 1] / cfg.resolution + 0.5).astype(int) + h + pad
        ok = (rows >= 0) & (rows < mask.shape[0]) & (cols >= 0) & (cols < mask.shape[1])
        mask[rows[ok], cols[ok]] = False
        dist = ndimage.distance_transform_edt(mask, sampling=cfg.resolution)[pad:-pad, pad:-pad]
        field = np.minimum(field, dist - radius)
    return field


def test_matches_the_scipy_distance_transform_on_a_room_with_people():
    angles = default_angles(360)
    people = [(2.0, 0.5, np.pi, 0.9), (1.0, -2.0, 1.0, 0.3), (4.6, -1.0, 0.0, 0.6)]
    circles = np.concatenate([legs(x, y, f) for x, y, f, _ in people])
    ranges, hit = synthetic_scan(angles, circles, room_segments(-3.0, 5.5, -3.0, 2.5))
    humans = [(np.flatnonzero((hit == 2 * i) | (hit == 2 * i + 1)), r) for i, (*_, r) in enumerate(people)]
    assert all(len(b) > 0 for b, _ in humans)
    cfg = CostmapConfig()
    cm = build_costmap(ranges, angles, humans, cfg)
    xy = np.stack([LIDAR_OFFSET[0] + ranges * np.cos(angles), LIDAR_OFFSET[1] + ranges * np.sin(angles)], axis=1)
    person = hit >= 0
    sets = [xy[~person]] + [xy[b] for b, _ in humans]
    radii = [cfg.footprint_radius] + [r + cfg.footprint_radius for _, r in humans]
    ref = reference_clearance(sets, radii, cfg)
    np.testing.assert_allclose(cm.clearance, ref, atol=1e-5)
    np.testing.assert_array_equal(cm.grid == 254, ref <= 0)


def angry_scan():
    angles = default_angles()
    ranges, hit = synthetic_scan(angles, legs(3.0, 0.0, np.pi))
    beams = np.flatnonzero(hit >= 0)
    return ranges, angles, beams


@pytest.mark.parametrize(("group", "expected_r"), [(0, None), (2, FIXED_INNER_SPACE)])
def test_angry_walker_at_3m_is_its_minkowski_sum(group, expected_r):
    ranges, angles, beams = angry_scan()
    probs = np.zeros((4, 4))
    probs[2, group] = 1.0
    r_eff = float(inflation_radius(comfort_space(probs), ranges[beams]))
    if expected_r is not None:
        assert r_eff == expected_r
    cm = build_costmap(ranges, angles, [(beams, r_eff)])
    pts = np.stack([LIDAR_OFFSET[0] + ranges[beams] * np.cos(angles[beams]),
                    LIDAR_OFFSET[1] + ranges[beams] * np.sin(angles[beams])], axis=1)
    ax = (np.arange(201) - 100) * RES
    cx, cy = np.meshgrid(ax, ax)  # cell centres, [row, col]
    d = np.min(np.hypot(cx[..., None] - pts[:, 0], cy[..., None] - pts[:, 1]), axis=-1)
    boundary = r_eff + FOOT
    slack = RES  # rasterising a point moves it by at most half a cell diagonal
    assert np.all(cm.grid[d < boundary - slack] == 254)
    assert not np.any(cm.grid[d > boundary + slack] == 254)
    assert np.all(cm.grid[d > boundary + 0.30 + slack] == 0)


def test_front_view_keeps_the_robot_farther_than_back_view():
    ranges, angles, beams = angry_scan()
    spread = np.ptp(ranges[beams])
    front = build_costmap(ranges, angles, [(beams, 0.9975 - spread)])
    back = build_costmap(ranges, angles, [(beams, FIXED_INNER_SPACE)])
    plain = build_costmap(ranges, angles, [])
    probe = np.array([3.0 - 0.07 - 0.9, 0.0])  # 0.9 m in front of the legs
    assert front.cost_at(probe) == 254
    assert back.cost_at(probe) < 253
    assert plain.cost_at(probe) == 0
    assert (front.grid == 254).sum() > (back.grid == 254).sum() > (plain.grid == 254).sum()


def test_bad_input_is_refused():
    r, a = single_point(3.0)
    with pytest.raises(ValueError, match="same length"):
        build_costmap(r, np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        build_costmap(np.array([np.nan]), a)
    with pytest.raises(ValueError, match="beam indices must lie"):
        build_costmap(r, a, [(np.array([3]), 0.5)])
    with pytest.raises(ValueError, match="r_eff"):
        build_costmap(r, a, [(np.array([0]), -1.0)])
    with pytest.raises(ValueError, match="integer"):
        build_costmap(r, a, [(np.array([0.0]), 0.5)])
    with pytest.raises(ValueError, match="tuple"):
        build_costmap(r, a, [np.array([0])])
    with pytest.raises(ValueError, match="sweep"):
        build_costmap(r, a, [(np.array([0]), 0.5, np.array([np.inf, 0.0]))])
    with pytest.raises(ValueError, match="resolution"):
        CostmapConfig(resolution=0.0)
    with pytest.raises(ValueError, match="inscribed_margin"):
        CostmapConfig(inscribed_margin=0.5)
    with pytest.raises(ValueError, match="size"):
        CostmapConfig(size=float("nan"))


def test_small_map_and_coarse_resolution():
    cfg = CostmapConfig(size=2.0, resolution=0.1)
    cm = build_costmap(*single_point(0.8), config=cfg)
    assert cm.grid.shape == (21, 21)
    assert cm.cost_at(np.array([0.5, 0.0])) == 254  # 0.3 m from the point
    assert cm.cost_at(np.array([0.3, 0.0])) == band_cost(0.5 - FOOT, cfg)


def test_sweep_adds_the_capsule_of_the_centroid():
    """A walker's sweep: the segment from their points' centroid along the sweep, dilated alike."""
    angles = default_angles()
    ranges, hit = synthetic_scan(angles, legs(3.0, 0.0, np.pi))
    beams = np.flatnonzero(hit >= 0)
    r_eff = 0.5
    static = build_costmap(ranges, angles, [(beams, r_eff)])
    swept = build_costmap(ranges, angles, [(beams, r_eff, np.array([-1.5, 0.4]))])
    assert np.all(swept.clearance <= static.clearance)  # the static Minkowski sum is kept
    pts = np.stack([LIDAR_OFFSET[0] + ranges[beams] * np.cos(angles[beams]),
                    LIDAR_OFFSET[1] + ranges[beams] * np.sin(angles[beams])], axis=1)
    a = np.floor(pts.mean(axis=0) / RES + 0.5) * RES
    b = a + np.array([-1.5, 0.4])  # already whole cells
    ax = (np.arange(201) - 100) * RES
    cx, cy = np.meshgrid(ax, ax)
    t = np.clip(((cx - a[0]) * (b - a)[0] + (cy - a[1]) * (b - a)[1]) / np.sum((b - a) ** 2), 0, 1)
    capsule = np.hypot(cx - a[0] - t * (b - a)[0], cy - a[1] - t * (b - a)[1]) - (r_eff + FOOT)
    expected = np.minimum(static.clearance, np.minimum(capsule, swept.clearance_cap))
    np.testing.assert_allclose(swept.clearance, expected, atol=1e-5)
    assert swept.cost_at(b + np.array([-0.7, 0.0])) == 254  # ahead of the walker's predicted place
    assert static.cost_at(b + np.array([-0.7, 0.0])) == 0
    # Zero sweep: the centroid's disc lies within the static dilation here (deep inside it only
    # the depth changes: the centroid is a point of its own).
    still = build_costmap(ranges, angles, [(beams, r_eff, np.zeros(2))])
    np.testing.assert_array_equal(still.grid == 254, static.grid == 254)
    outside = static.clearance > -0.1
    np.testing.assert_allclose(still.clearance[outside], static.clearance[outside], atol=0.005)


def test_a_graded_comfort_space_is_a_cost_toward_the_person_lethal_only_at_the_body():
    from proxemo_sim.policies.benchmarks import default_angles, legs, synthetic_scan

    angles = default_angles()
    ranges, hit = synthetic_scan(angles, legs(3.0, 0.0, np.pi))
    person = [(np.flatnonzero(hit >= 0), 0.9)]
    lethal = build_costmap(ranges, angles, person, CostmapConfig())
    graded = build_costmap(ranges, angles, person, CostmapConfig(comfort="graded"))
    centre = graded.half_cells
    row = centre  # the line from the robot to the person, x forward
    cols = centre + np.round(np.arange(1.2, 2.9, 0.05) / 0.05).astype(int)  # 1.2 m .. 2.85 m ahead
    # The paper's dilation: lethal out to r_eff + footprint (0.9 + 0.33 m from the legs at ~2.9 m).
    assert (lethal.grid[row, cols[cols * 0.05 - centre * 0.05 > 1.75]] == 254).all()
    costs = graded.grid[row, cols].astype(int)
    x = (cols - centre) * 0.05
    core = x > 2.9 - 0.30 - 0.333 - 0.1  # within the hard radius and footprint of the front leg
    assert (costs[core] >= 253).any() and (costs[~core] < 253).all()
    soft = (~core) & (x > 1.75)
    assert (costs[soft] > 0).all() and (np.diff(costs[soft]) >= 0).all()  # grows toward the person
    assert (graded.grid >= 253).sum() < (lethal.grid >= 253).sum()
    with pytest.raises(ValueError, match="comfort"):
        CostmapConfig(comfort="soft")


def test_the_social_planner_passes_a_person_in_a_narrow_corridor_instead_of_freezing():
    from proxemo_sim.policies.benchmarks import default_angles, legs, synthetic_scan
    from proxemo_sim.policies.dwa import DWAPlanner

    angles = default_angles()
    walls = np.array([[-2.0, -0.55, 12.0, -0.55], [-2.0, 1.45, 12.0, 1.45]])  # a 2 m corridor
    ranges, hit = synthetic_scan(angles, legs(2.5, 1.0, np.pi), walls)  # someone by the left wall, facing us
    person = [(np.flatnonzero(hit >= 0), 0.9)]
    speeds = {}
    for comfort in ("lethal", "graded"):
        costmap = build_costmap(ranges, angles, person, CostmapConfig(comfort=comfort))
        planner = DWAPlanner()
        velocity = np.array([0.5, 0.0])
        for _ in range(5):  # settle from a walking start
            command, _ = planner.plan(costmap, np.array([8.0, 0.0]), velocity)
            velocity = command
        speeds[comfort] = float(command[0])
    assert speeds["lethal"] < 0.2  # the comfort space (0.9 m) closes the corridor: it crawls, turning away
    assert speeds["graded"] > 0.3  # it goes on, past the person, 0.9 m from their legs


def _disc_reference(field, xs, ys, use, radius, group, cap, res, half):
    """The stamping rule spelt out: each used point, rasterised to its cell, lowers every cell within
    radius + cap of it to (distance between cell centres) - radius (float32, the kernel's table values)."""
    n = field.shape[0]
    rows, cols = np.mgrid[0:n, 0:n]
    for p in np.flatnonzero(use):
        c0 = int(math.floor(xs[p] / res + 0.5)) + half
        r0 = int(math.floor(ys[p] / res + 0.5)) + half
        d = (np.sqrt(((rows - r0) ** 2 + (cols - c0) ** 2).astype(np.float64)) * np.float64(np.float32(res)))
        value = d.astype(np.float32) - np.float32(radius[p])
        near = d <= radius[p] + cap + res
        field[near] = np.minimum(field[near], value[near])


def test_the_disc_stamp_equals_the_rule_bit_for_bit():
    """The square stamp (one array minimum per point) gives exactly what the disc rule gives, for
    points on and off the map and several radii."""
    from proxemo_sim.fusion.costmap import _stamp_discs

    rng = np.random.default_rng(4)
    cap, res, half = np.float32(0.35), np.float32(0.05), 20
    for _ in range(20):
        m = 60
        xs, ys = rng.uniform(-1.5, 1.5, m), rng.uniform(-1.5, 1.5, m)
        use = rng.random(m) < 0.9
        group = rng.integers(0, 3, m).astype(np.int32)
        radius = np.array([0.333, 0.5, 1.2], np.float32)[group]
        a = np.full((2 * half + 1,) * 2, cap, np.float32)
        b = a.copy()
        _stamp_discs(a, xs, ys, use, radius, group, 3, cap, res, half)
        _disc_reference(b, xs, ys, use, radius, group, float(cap), float(res), half)
        np.testing.assert_array_equal(a, b)


def test_scan_points_are_numpys_formula_and_the_trig_cache_follows_the_values():
    from proxemo_sim.fusion.costmap import scan_points

    rng = np.random.default_rng(0)
    angles = default_angles()
    ranges = rng.uniform(0.0, 12.0, angles.size)
    xy, has = scan_points(ranges, angles, 10.0)
    np.testing.assert_array_equal(xy[:, 0], LIDAR_OFFSET[0] + ranges * np.cos(angles))
    np.testing.assert_array_equal(xy[:, 1], LIDAR_OFFSET[1] + ranges * np.sin(angles))
    np.testing.assert_array_equal(has, (ranges > 0) & (ranges < 10.0))
    turned = angles.copy()
    turned += 0.1  # new values in an array the cache has not seen: new trigonometry
    xy2, _ = scan_points(ranges, turned, 10.0)
    np.testing.assert_array_equal(xy2[:, 0], LIDAR_OFFSET[0] + ranges * np.cos(turned))
    turned[3] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        scan_points(ranges, turned, 10.0)
    bad = ranges.copy()
    bad[5] = -1.0
    with pytest.raises(ValueError, match=">= 0"):
        scan_points(bad, angles, 10.0)


def test_the_trig_cache_sees_an_angles_array_changed_in_place():
    from proxemo_sim.fusion.costmap import scan_points

    angles = default_angles()
    ranges = np.full(angles.size, 2.0)
    scan_points(ranges, angles, 10.0)
    angles *= 0.5  # the same array, new values
    xy, _ = scan_points(ranges, angles, 10.0)
    np.testing.assert_array_equal(xy[:, 1], LIDAR_OFFSET[1] + ranges * np.sin(angles))


@pytest.mark.parametrize("comfort", ["lethal", "graded"])
def test_the_obstacles_apart_are_the_costs_without_the_people(comfort):
    angles = default_angles()
    walls = room_segments(-3.0, 9.0, -2.0, 2.0)
    circles = np.concatenate([legs(2.5, 0.4, np.pi), legs(4.0, -1.0, 0.0)])
    ranges, hit = synthetic_scan(angles, circles, walls)
    humans = [(np.flatnonzero(hit // 2 == k), 0.9, np.array([-1.0, 0.2]) * k) for k in range(2)]
    cfg = CostmapConfig(comfort=comfort)
    plain = build_costmap(ranges, angles, humans, cfg)
    kept = build_costmap(ranges, angles, humans, cfg, keep_obstacles=True)
    assert plain.obstacles is None
    np.testing.assert_array_equal(kept.grid, plain.grid)  # the same map: only the order of the minima differs
    np.testing.assert_array_equal(kept.clearance.view(np.int32), plain.clearance.view(np.int32))
    # The obstacles alone: the map of the same scan with the people's beams returning nothing.
    blind = np.where(hit >= 0, 30.0, ranges)
    np.testing.assert_array_equal(kept.obstacles, build_costmap(blind, angles, (), cfg).grid)
    assert (kept.grid >= 253).sum() > (kept.obstacles >= 253).sum()  # the people forbid cells of their own
