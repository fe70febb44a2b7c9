"""What the environment knows about the people around the robot, beyond the lidar.

- ground truth for ``info`` and the metrics: each pedestrian's true view group seen from the robot's
  camera, their true comfort space (from their true emotion and that view, REFERENCE section 1),
  their clearance to the robot and whether the robot is inside that comfort space;
- the optional observations built from perception (camera tracks, classifier, lidar association):
  the ``pedestrians`` table and the proxemic costmap.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from proxemo_sim.envs.observations import PEDESTRIAN_FIELDS
from proxemo_sim.fusion.proxemics import (
    COMFORT_BY_EMOTION,
    FIXED_INNER_SPACE,
    VIEW_WEIGHTS,
    comfort_space,
    inflation_radius_of,
)
from proxemo_sim.gait.views import view_angle_of, view_group_of
from proxemo_sim.sim import jackal
from proxemo_sim.sim.world import PEDESTRIAN_RADIUS, World

_C, _V = COMFORT_BY_EMOTION, VIEW_WEIGHTS



def true_social_state(world: World, pose: tuple[float, float, float] | None = None,
                      positions: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per pedestrian (true index): view group from the robot's camera, comfort radius, clearance.

    The view group is :func:`proxemo_sim.gait.views.view_group` of
    :func:`~proxemo_sim.gait.views.view_angle` between the way the person faces and the direction to
    the camera: their body's heading (``World.view_from_heading``, v2), or, in v0 and v1, their
    crowd velocity (the heading when nearly still) (``tests/test_social_features.py`` checks the two
    agree). Clearance is the gap between the robot's footprint rectangle (the manual's outer size)
    and the person's body circle (radius ``PEDESTRIAN_RADIUS``, the crowd model's 0.25 m); it is 0 or
    less only in, or very near, contact. The robot intrudes when its footprint reaches within the
    comfort radius of the person's centre. The env's every step goes through :class:`StepTruth`,
    which runs the same kernel on arrays gathered once per episode.
    """
    pos = world.pedestrian_positions() if positions is None else positions
    n = len(pos)
    groups, comfort, clearance, intrusion = np.zeros(n, np.int64), np.zeros(n), np.zeros(n), np.zeros(n, bool)
    if n:
        x, y, yaw = world.robot.pose2d(world.data) if pose is None else pose
        cam = world.data.site_xpos[world.robot.camera_site]
        _social_kernel(pos, world.pedestrian_velocities(), world.pedestrian_headings(),
                       world.pedestrians.emotions, float(cam[0]), float(cam[1]), x, y, yaw, _C, _V,
                       FIXED_INNER_SPACE, jackal.FOOTPRINT_HALF_LENGTH, jackal.FOOTPRINT_HALF_WIDTH,
                       PEDESTRIAN_RADIUS, world.view_from_heading, groups, comfort, clearance, intrusion)
    return {"view_groups": groups, "comfort": comfort, "clearance": clearance, "intrusion": intrusion}


@numba.njit(cache=True)
def _social_kernel(pos, vel, heading, emotions, cam_x, cam_y, x, y, yaw, comfort_constants, view_weights,
                   r_fixed, half_length, half_width, body_radius, use_heading, groups, comfort, clearance, intrusion):
    c, s = math.cos(yaw), math.sin(yaw)
    for i in range(pos.shape[0]):
        wx, wy = vel[i, 0], vel[i, 1]
        if use_heading or math.sqrt(wx * wx + wy * wy) <= 0.05:
            wx, wy = math.cos(heading[i]), math.sin(heading[i])
        tx, ty = cam_x - pos[i, 0], cam_y - pos[i, 1]
        g = view_group_of(view_angle_of(tx, ty, wx, wy), 4)
        groups[i] = g
        comfort[i] = max(view_weights[g] * comfort_constants[emotions[i]], r_fixed)
        dx, dy = pos[i, 0] - x, pos[i, 1] - y
        fx, fy = abs(c * dx + s * dy), abs(-s * dx + c * dy)
        gap = math.hypot(max(fx - half_length, 0.0), max(fy - half_width, 0.0))
        clearance[i] = gap - body_radius
        intrusion[i] = gap < comfort[i]


class StepTruth:
    """:func:`true_social_state` for the env's every step, with ``info``'s other per-person and robot
    arrays, in one compiled call; what it reads is gathered once per episode (:meth:`reset`)."""

    def __init__(self, world: World):
        self.world = world
        self._cam = (world.data.site_xpos, int(world.robot.camera_site))
        self._constants = (_C, _V, FIXED_INNER_SPACE, jackal.FOOTPRINT_HALF_LENGTH, jackal.FOOTPRINT_HALF_WIDTH,
                           PEDESTRIAN_RADIUS, bool(world.view_from_heading))
        self.n = 0
        self._people: tuple = ()
        self._gait = None

    def reset(self) -> None:
        w = self.world
        self._gait = w.gait  # the episode these views belong to (World.reset makes a new gait)
        self.n = 0 if w.gait is None else len(w.crowd.positions)
        self._people = (w.crowd.positions, w.crowd.velocities, w.gait.heading, w.pedestrians.emotions) if self.n else ()

    def fill(self, robot: tuple[float, ...], positions: np.ndarray, reals: np.ndarray, ints: np.ndarray,
             intrusion: np.ndarray, robot_block: np.ndarray) -> float:
        """Fill ``positions`` (N, 2), ``reals`` rows (comfort, clearance; row 2 untouched), ``ints``
        rows (view group, true emotion, -1), ``intrusion`` and ``robot_block`` (the 7 floats of
        ``robot``: x, y, yaw, v, yaw rate, goal x, goal y); returns the smallest clearance (inf if
        nobody)."""
        if self.world.gait is not self._gait:  # the world was reset by someone other than the env
            self.reset()
        if not self.n:
            robot_block[:] = robot
            return math.inf
        return _step_truth_kernel(*self._people, *self._cam, *robot, *self._constants, positions, reals, ints,
                                  intrusion, robot_block)


@numba.njit(cache=True)
def _step_truth_kernel(pos, vel, heading, emotions, site_xpos, cam_site, x, y, yaw, v, yaw_rate, goal_x, goal_y,
                       comfort_constants, view_weights, r_fixed, half_length, half_width, body_radius, use_heading,
                       positions, reals, ints, intrusion, robot_block):
    for i in range(pos.shape[0]):
        positions[i, 0], positions[i, 1] = pos[i, 0], pos[i, 1]
        ints[1, i] = emotions[i]
        ints[2, i] = -1
    _social_kernel(positions, vel, heading, emotions, site_xpos[cam_site, 0], site_xpos[cam_site, 1], x, y, yaw,
                   comfort_constants, view_weights, r_fixed, half_length, half_width, body_radius, use_heading, ints[0],
                   reals[0], reals[1], intrusion)
    robot_block[0], robot_block[1], robot_block[2], robot_block[3] = x, y, yaw, v
    robot_block[4], robot_block[5], robot_block[6] = yaw_rate, goal_x, goal_y
    return reals[1].min()


def marginals(probs: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(emotion marginal (4,), view-group marginal (G,)) of a classifier table; zeros for none."""
    if probs is None:
        return np.zeros(4), np.zeros(4)
    return _table_terms(probs)[:2]


def estimate_comfort(probs: np.ndarray | None) -> float:
    """The comfort radius the robot believes in: from the classifier's table, else the fixed space."""
    if probs is None:
        return FIXED_INNER_SPACE
    return _table_terms(probs)[2]


# A track keeps its classifier table for the 0.5 s between runs, and every step reads its marginals and
# comfort: they are remembered per table, by the array and its values (a table changed in place is
# computed again). The entries hold the arrays, so an id is not reused while it is remembered.
_TABLE_MEMO: dict[int, tuple] = {}


def _table_terms(probs: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    key = id(probs)
    hit = _TABLE_MEMO.get(key)
    if hit is not None and hit[0] is probs and hit[1] == (probs.shape, probs.dtype.str, probs.tobytes()):
        return hit[2]
    p = np.asarray(probs, dtype=np.float64)
    terms = (p.sum(axis=1), p.sum(axis=0), float(comfort_space(p)))
    terms[0].flags.writeable = terms[1].flags.writeable = False  # shared by every reader of the table
    if isinstance(probs, np.ndarray):
        if len(_TABLE_MEMO) >= 256:
            _TABLE_MEMO.clear()
        _TABLE_MEMO[key] = (probs, (probs.shape, probs.dtype.str, probs.tobytes()), terms)
    return terms


def estimate_terms(estimates: list) -> list[tuple[float, float]]:
    """(comfort radius the robot believes in, lidar depth spread of the person's beams) per estimate, in m:
    what the pedestrians table and the costmap both read, computed once a step."""
    return [(estimate_comfort(est.emotion_probs), _spread(est.dh)) for est in estimates]


def _spread(dh) -> float:
    """max - min of a person's beam ranges (np.ptp), 0 for none."""
    dh = np.asarray(dh)
    if not dh.size:
        return 0.0
    return float(_ptp(dh)) if dh.ndim == 1 and dh.dtype.kind == "f" else float(np.ptp(dh))


@numba.njit(cache=True)
def _ptp(x):
    """np.ptp of a 1-D float array, in its own precision (NaN if any value is)."""
    lo = hi = x[0]
    for v in x:
        if math.isnan(v):
            return v
        lo, hi = min(lo, v), max(hi, v)
    return hi - lo


@numba.njit(cache=True)
def _beam_span(beams):
    """(first, last) beam index of a person: the smallest and the largest, (-1, -1) for none."""
    if beams.size == 0:
        return -1, -1
    lo = hi = beams[0]
    for b in beams:
        lo, hi = min(lo, b), max(hi, b)
    return lo, hi


def pedestrian_table(estimates: list, max_tracked: int, terms: list[tuple[float, float]] | None = None) -> np.ndarray:
    """The (K, 17) ``pedestrians`` observation from perception estimates, nearest first, zero-padded.

    Columns: ``PEDESTRIAN_FIELDS`` (``envs/observations.py``). ``terms``: :func:`estimate_terms` of the
    estimates, when the caller has them already."""
    terms = estimate_terms(estimates) if terms is None else terms
    table = np.zeros((max_tracked, len(PEDESTRIAN_FIELDS)), np.float32)
    table[:, 13:15] = -1.0
    order = sorted(range(len(estimates)), key=lambda i: math.hypot(*estimates[i].position))[:max_tracked]
    for row, i in enumerate(order):
        est = estimates[i]
        emo, grp = marginals(est.emotion_probs)
        first, last = _beam_span(np.asarray(est.beams, dtype=np.int64))
        comfort, spread = terms[i]
        table[row] = (*est.position, *est.velocity, *emo, *grp, comfort, first, last, spread, 1.0)
    return table


def proxemic_humans(estimates: list, use_emotions: bool,
                    terms: list[tuple[float, float]] | None = None) -> list[tuple[np.ndarray, float]]:
    """(beam indices, r_eff) per tracked person with lidar beams, for ``build_costmap``; ``terms`` as for
    :func:`pedestrian_table`."""
    humans = []
    for i, est in enumerate(estimates):
        beams = np.asarray(est.beams, dtype=np.int64)
        if beams.size == 0:
            continue
        if terms is None:
            comfort = estimate_comfort(est.emotion_probs if use_emotions else None)
            spread = _spread(est.dh)
        else:
            comfort, spread = terms[i] if use_emotions else (FIXED_INNER_SPACE, terms[i][1])
        humans.append((beams, inflation_radius_of(comfort, spread)))
    return humans
