"""Small per-step checks of the World as compiled loops (numpy's per-call cost dominated them)."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def cull(joints, n, robot_x, robot_y, range_sq, cull_far, contype, conaffinity, body_ids, body_contype,
         body_conaffinity, near):
    """Mark pedestrians whose root is within the range (``near[:n]``); give far ones (and unused
    slots) collision bitmasks 0, near ones their own. Returns whether anyone is near."""
    anyone = False
    for i in range(body_ids.size):
        close = False
        if i < n:
            dx = joints[i, 0, 0] - robot_x
            dy = joints[i, 0, 1] - robot_y
            close = dx * dx + dy * dy < range_sq
            near[i] = close
            anyone |= close
        keep = close or (i < n and not cull_far)
        body_contype[body_ids[i]] = contype[i] if keep else 0
        body_conaffinity[body_ids[i]] = conaffinity[i] if keep else 0
    return anyone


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
def all_finite(a, b):
    for x in a:
        if not np.isfinite(x):
            return False
    for x in b:
        if not np.isfinite(x):
            return False
    return True
