"""Small per-step checks of the World as compiled loops (numpy's per-call cost dominated them)."""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def robot_touch(pairs, ncon, is_robot, floor, owner, is_wall):
    """First contact of a robot geom with something other than the floor or the robot:
    (0 none, 1 pedestrian, 2 wall, 3 obstacle; pedestrian index or -1). A pedestrian contact
    wins over others, a wall over an obstacle, as in the order of the checks before."""
    result, who = 0, -1
    for c in range(ncon):
        a, b = pairs[c, 0], pairs[c, 1]
        ra, rb = is_robot[a], is_robot[b]
        if ra == rb:
            continue
        other = b if ra else a
        if other == floor:
            continue
        if owner[other] >= 0:
            return 1, owner[other]
        if is_wall[other]:
            result = 2
        elif result == 0:
            result = 3
    return result, who


@numba.njit(cache=True)
def state_went_bad(number, bad_warnings, last_counts, qpos, qvel):
    """Whether MuJoCo raised one of ``bad_warnings`` since ``last_counts`` (updated in place) or the
    state holds a non-finite value."""
    bad = False
    for k in range(bad_warnings.size):
        count = number[bad_warnings[k]]
        if count != last_counts[k]:
            bad = True
            last_counts[k] = count
    return bad or not all_finite(qpos, qvel)


@numba.njit(cache=True)
def all_finite(a, b):
    for x in a:
        if not np.isfinite(x):
            return False
    for x in b:
        if not np.isfinite(x):
            return False
    return True


@numba.njit(cache=True)
def point_is_free(x, y, segments, circles, boxes, clearance, others, n_others, spacing):
    """Whether (x, y) is outside every box, at least ``clearance`` from every wall or box outline
    and cylinder surface, and at least ``spacing`` from the first ``n_others`` points of ``others``.
    The arithmetic is ``world.clearance_to_arena``'s, point by point; a point inside a box
    (where the outline distance says nothing) is never free.
    ``boxes`` rows: centre x, y, cos yaw, sin yaw, half sizes x, y."""
    for b in range(boxes.shape[0]):
        rx, ry = x - boxes[b, 0], y - boxes[b, 1]
        c, s = boxes[b, 2], boxes[b, 3]
        if abs(c * rx + s * ry) <= boxes[b, 4] and abs(-s * rx + c * ry) <= boxes[b, 5]:
            return False
    best = np.inf
    for m in range(segments.shape[0]):
        ax, ay = segments[m, 0, 0], segments[m, 0, 1]
        abx, aby = segments[m, 1, 0] - ax, segments[m, 1, 1] - ay
        t = ((x - ax) * abx + (y - ay) * aby) / (abx * abx + aby * aby)
        t = min(max(t, 0.0), 1.0)
        dx, dy = x - (ax + t * abx), y - (ay + t * aby)
        best = min(best, np.sqrt(dx * dx + dy * dy))
    for k in range(circles.shape[0]):
        dx, dy = x - circles[k, 0], y - circles[k, 1]
        best = min(best, np.sqrt(dx * dx + dy * dy) - circles[k, 2])
    if best < clearance:
        return False
    for i in range(n_others):
        dx, dy = x - others[i, 0], y - others[i, 1]
        if math.hypot(dx, dy) < spacing:  # np.hypot's function, as the check it replaces
            return False
    return True


@numba.njit(cache=True)
def after_step(number, bad_warnings, last_counts, qpos, qvel, qpos_adr, qvel_adr, pairs, ncon, is_robot, floor,
               owner, is_wall, robot_state, touch):
    """What the env reads after every step, in one call: whether the state went bad
    (:func:`state_went_bad`, returned), the robot's (x, y, yaw, v forward, v lateral, yaw rate)
    into ``robot_state`` (as ``JackalHandles.pose2d`` and ``body_velocity``), and
    :func:`robot_touch`'s (code, pedestrian) into ``touch``."""
    bad = state_went_bad(number, bad_warnings, last_counts, qpos, qvel)
    a, b = qpos_adr, qvel_adr
    w, qx, qy, qz = qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]
    yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    c, s = math.cos(yaw), math.sin(yaw)
    vx, vy = qvel[b], qvel[b + 1]
    robot_state[0] = qpos[a]
    robot_state[1] = qpos[a + 1]
    robot_state[2] = yaw
    robot_state[3] = c * vx + s * vy
    robot_state[4] = -s * vx + c * vy
    robot_state[5] = qvel[b + 5]
    code, who = robot_touch(pairs, ncon, is_robot, floor, owner, is_wall)
    touch[0] = code
    touch[1] = who
    return bad
