"""What the environment knows about the people around the robot, beyond the lidar.

- ground truth for ``info`` and the metrics: each pedestrian's true view group seen from the robot's
  camera, their true comfort space (from their true emotion and that view, REFERENCE section 1),
  their clearance to the robot and whether the robot is inside that comfort space;
- the optional observations built from perception (camera tracks, classifier, lidar association):
  the ``pedestrians`` table and the proxemic costmap.
"""

from __future__ import annotations

import math

import numpy as np

from proxemo_sim.gait.skeleton import EMOTIONS
from proxemo_sim.gait.views import view_angle, view_group
from proxemo_sim.nav.policies import PEDESTRIAN_FIELDS
from proxemo_sim.nav.proxemics import (
    COMFORT_CONSTANTS,
    FIXED_INNER_SPACE,
    VIEW_GROUP_WEIGHTS,
    comfort_space,
    inflation_radius_from_spread,
)
from proxemo_sim.sim import jackal
from proxemo_sim.sim.world import PEDESTRIAN_RADIUS, World

_C = np.array([COMFORT_CONSTANTS[e] for e in EMOTIONS])
_V = np.array(VIEW_GROUP_WEIGHTS)



def true_social_state(world: World) -> dict[str, np.ndarray]:
    """Per pedestrian (true index): view group from the robot's camera, comfort radius, clearance.

    Clearance is the gap between the robot's footprint rectangle (the manual's outer size) and the
    person's body circle (radius ``PEDESTRIAN_RADIUS``, the crowd model's 0.25 m); it is 0 or less
    only in, or very near, contact.
    """
    pos = world.pedestrian_positions()
    n = len(pos)
    if n == 0:
        empty = np.zeros(0)
        return {"view_groups": np.zeros(0, np.int64), "comfort": empty, "clearance": empty,
                "intrusion": np.zeros(0, bool)}
    vel = world.pedestrian_velocities()
    cam = world.data.site_xpos[world.robot.camera_site][:2]
    x, y, yaw = world.robot.pose2d(world.data)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    # A standing person "walks" the way they face: use the gait's heading when nearly still.
    heading = world.gait.heading if world.gait is not None else np.zeros(n)
    direction = np.where(speed[:, None] > 0.05, vel, np.stack([np.cos(heading), np.sin(heading)], axis=1))
    groups = np.asarray(view_group(view_angle(direction, pos, np.broadcast_to(cam, pos.shape))), dtype=np.int64)
    comfort = np.maximum(_V[groups] * _C[world.pedestrians.emotions], FIXED_INNER_SPACE)
    # Distance from each person's centre to the robot's footprint rectangle (robot frame).
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = pos[:, 0] - x, pos[:, 1] - y
    fx, fy = np.abs(c * dx + s * dy), np.abs(-s * dx + c * dy)
    to_footprint = np.hypot(np.maximum(fx - jackal.FOOTPRINT_HALF_LENGTH, 0.0),
                            np.maximum(fy - jackal.FOOTPRINT_HALF_WIDTH, 0.0))
    clearance = to_footprint - PEDESTRIAN_RADIUS
    # Inside the comfort space: the robot's footprint reaches within c of the person's centre.
    intrusion = to_footprint < comfort
    return {"view_groups": groups, "comfort": comfort, "clearance": clearance, "intrusion": intrusion}


def marginals(probs: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    if probs is None:
        return np.zeros(4), np.zeros(4)
    p = np.asarray(probs, dtype=np.float64)
    return p.sum(axis=1), p.sum(axis=0)


def estimate_comfort(probs: np.ndarray | None) -> float:
    """The comfort radius the robot believes in: from the classifier's table, else the fixed space."""
    if probs is None:
        return FIXED_INNER_SPACE
    return float(comfort_space(np.asarray(probs, dtype=np.float64)))


def pedestrian_table(estimates: list, max_tracked: int) -> np.ndarray:
    """The (K, 17) ``pedestrians`` observation from perception estimates, nearest first, zero-padded.

    Columns: ``PEDESTRIAN_FIELDS`` (defined with the policies that read them)."""
    table = np.zeros((max_tracked, len(PEDESTRIAN_FIELDS)), np.float32)
    table[:, 13:15] = -1.0
    order = sorted(estimates, key=lambda e: math.hypot(*e.position))[:max_tracked]
    for row, est in enumerate(order):
        emo, grp = marginals(est.emotion_probs)
        beams = np.asarray(est.beams)
        spread = float(np.ptp(est.dh)) if len(est.dh) else 0.0
        table[row] = (*est.position, *est.velocity, *emo, *grp, estimate_comfort(est.emotion_probs),
                      beams.min() if beams.size else -1, beams.max() if beams.size else -1, spread, 1.0)
    return table


def proxemic_humans(estimates: list, use_emotions: bool) -> list[tuple[np.ndarray, float]]:
    """(beam indices, r_eff) per tracked person with lidar beams, for ``build_costmap``."""
    humans = []
    for est in estimates:
        beams = np.asarray(est.beams, dtype=np.int64)
        if beams.size == 0:
            continue
        comfort = estimate_comfort(est.emotion_probs if use_emotions else None)
        spread = float(np.ptp(est.dh)) if len(est.dh) else 0.0
        humans.append((beams, float(inflation_radius_from_spread(comfort, spread))))
    return humans
