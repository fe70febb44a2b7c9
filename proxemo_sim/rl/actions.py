"""How an agent's actions map to the environment's, as part of the agent.

``forward``: the agent's first action component a0 in [-1, 1] becomes the forward command
(a0 + 1) / 2 in [0, 1], so the robot never reverses; the yaw command passes unchanged. The scan
covers 270 degrees ahead: an agent that may reverse can learn to drive backwards, blind (a PPO run
with ``identity`` did: mean speed -1.3 m/s, most episodes ending on an obstacle behind it).
Training wraps the environments with :class:`MappedActions`; a saved agent applies the same map in
``predict``, so the environment itself is unchanged.

``shielded``: ``forward``, then a safety shield on the last scan, the kind of filter a real robot's base
controller runs under a learnt policy: the commanded arc (constant v and omega) is rolled out for
``SHIELD_HORIZON`` s; if the Jackal's footprint, grown by ``SHIELD_MARGIN``, would touch a lidar point on the
way, the forward speed is cut to the largest of ``SHIELD_SCALES`` that stays clear; where even a stop leaves the
commanded turn sweeping a corner onto a point within the next step, the turn is cut likewise. The scan covers
270 degrees: what lies behind the rear corners the shield cannot see.
Lidar points are static to it: a person walking into a stopped robot is still the person's doing.

``shielded_braking``: the same shield, with the robot's own speed (the observation's ``velocity``) in the rollout:
the forward speed goes from what it is now toward the command at ``SHIELD_BRAKING`` m/s^2 instead of taking the
command at once (the yaw rate still takes its command at once). Under a step command the Jackal goes from 2 m/s to
rest in 0.5 s and about 0.5 m (about 4 m/s^2, measured in the simulator); the shield assumes 3.5, a margin.
``shielded``, which assumes an instant stop, lets a fast robot carry on into someone it has already been told to stop
short of; from rest, on the other hand, the braking model is the less cautious, since the robot gathers speed over
the arc. Where one step's drift at the robot's speed reaches a point whatever the turn, the turn is left as
commanded: cutting it would not avoid the contact.

``cautious``: ``forward``, with the forward speed capped near people walking: a point of the current scan within
``CAUTION_RANGE`` ahead counts as moving if, ``CAUTION_GAP_STEPS`` control steps earlier, the lidar saw through the
place where it is now (that beam read more than ``CAUTION_MOVED`` farther) and no point of that earlier scan lay
within ``CAUTION_MOVED`` of it. Both tests take out the robot's own motion, integrated step by step from the
velocity observations between the two scans (the agent's lidar history keeps them: ``motion``, rl/history.py).
The speed is then held to max(``CAUTION_MIN_SPEED``, ``CAUTION_SLOPE`` (d - ``CAUTION_OFFSET``)), with d the
distance to the nearest moving point. A wall coming into view past a door's jamb was hidden, not seen through, so
it does not slow the robot; a person stepping toward its path does, before the contact that ``shielded``, which
takes points as fixed, cannot foresee. The map is meant to be trained with, so that the policy learns to turn
through a door at the speeds it will be held to. ``cautious_shielded``: ``cautious``, then the shield.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np

ACTION_MAPS = ("identity", "forward", "shielded", "shielded_braking", "cautious", "cautious_shielded")
# The observation keys each map reads (a saved agent is checked against them when it loads).
MAP_READS = {"identity": (), "forward": (), "shielded": ("lidar",), "shielded_braking": ("lidar", "velocity"),
             "cautious": ("lidar", "velocity"), "cautious_shielded": ("lidar", "velocity")}
# The maps that also read the agent's recent scans with the robot's motion (a lidar history with motion, whose
# buffer ``map_action`` takes as ``recent``).
MAPS_WITH_RECENT = ("cautious", "cautious_shielded")
SHIELDS = {"shielded": "fixed", "shielded_braking": "braking", "cautious_shielded": "fixed"}  # the shield each runs
SHIELD_HORIZON = 0.8  # s of the commanded arc checked (0.8 m at 1 m/s; the Jackal stops in 0.1 s)
SHIELD_MARGIN = 0.05  # m around the footprint
SHIELD_SCALES = (1.0, 0.75, 0.5, 0.25, 0.0)  # forward-speed cuts tried, largest first
SHIELD_STEP = 0.1  # s between checked poses
# The forward speed change the braking shield assumes, m/s^2: the Jackal goes 2 -> 0 m/s in 0.5 s and 0 -> 2 in
# 0.6 s under a step command (SocialNav-v6, no one about, control steps of 0.1 s), about 4; 3.5 leaves a margin.
# The controller's own limit (20 m/s^2) is not what binds.
SHIELD_BRAKING = 3.5
SHIELD_SUBSTEPS = 5  # integration steps per checked pose for a speed that changes along the arc
# The env's action scaling (SocialNavEnv's max_linear_speed, max_angular_speed) and lidar field of view.
ENV_MAX_SPEEDS = (2.0, 4.0)
LIDAR_FOV_DEG = 270.0
LIDAR_MAX_RANGE = 30.0  # m: a beam that hits nothing reads this
CONTROL_STEP = 0.1  # s between the env's actions (SocialNavEnv's control_period; MappedActions checks it)
# The cautious maps' speed cap near moving lidar points (an evaluation-only probe of the idea in session 15, with
# the motion from the last velocity alone: ppo_mixed_history's robot-caused collisions in Corridor 0.16 -> 0.06).
CAUTION_GAP_STEPS = 2  # control steps between the two scans compared (0.2 s)
CAUTION_RANGE = 2.5  # m from the robot's centre: points farther away do not slow it
CAUTION_AHEAD = -0.1  # m: points behind this x (robot frame) are left out
CAUTION_MOVED = 0.15  # m: how far a point must have come (0.75 m/s over the gap), both tests
CAUTION_SLOPE = 1.5  # 1/s: the speed allowed per metre beyond CAUTION_OFFSET
CAUTION_OFFSET = 0.5  # m
CAUTION_MIN_SPEED = 0.5  # m/s: the cap never goes below this (the robot can always edge on)


def map_action(name: str, action: np.ndarray, observation: dict | None = None,
               recent: np.ndarray | None = None) -> np.ndarray:
    """The env's action for an agent's ``action`` under map ``name``. The shields and the cautious maps need the
    ``observation`` the agent acted on (the keys of ``MAP_READS``); the cautious maps also its ``recent`` scans:
    the buffer of a lidar history with motion after this observation, (batch, rows, beams + 2) or (rows, beams + 2)
    for one action, whose last row is this step's scan and velocity."""
    if name == "identity":
        return action
    if name not in ACTION_MAPS:
        raise ValueError(f"unknown action map {name!r}; expected one of {', '.join(ACTION_MAPS)}")
    a = np.array(action, dtype=np.float32, copy=True)
    a[..., 0] = (np.clip(a[..., 0], -1.0, 1.0) + 1.0) * 0.5
    if name == "forward":
        return a
    needed = MAP_READS[name]
    if observation is None or any(key not in observation for key in needed):
        raise ValueError(f"the {name} action map needs the observation's {' and '.join(needed)}")
    lidar = np.asarray(observation["lidar"], dtype=np.float64)
    if lidar.shape[:-1] != a.shape[:-1]:
        raise ValueError(f"the {name} action map needs one scan per action: actions {a.shape}, lidar "
                         f"{lidar.shape}")
    rows = a.reshape(-1, 2)
    batch = rows.shape[0]
    scans = lidar.reshape(batch, -1)
    speeds = [None] * batch
    if "velocity" in needed:
        velocity = np.asarray(observation["velocity"], dtype=np.float64)
        if velocity.shape != a.shape or not np.all(np.isfinite(velocity)):
            raise ValueError(f"the {name} action map needs one finite velocity (forward speed, yaw rate) per action: "
                             f"actions {a.shape}, velocity {velocity.shape}")
        speeds = velocity.reshape(batch, 2)[:, 0]
    if name in MAPS_WITH_RECENT:
        history = _checked_recent(name, recent, a.shape[:-1], scans.shape[1])
        for i in range(batch):
            cap = caution_speed(history[i])
            rows[i, 0] = min(rows[i, 0], cap / ENV_MAX_SPEEDS[0])
    shield = SHIELDS.get(name)
    if shield is not None:
        for i in range(batch):
            forward, turn = shield_scales(rows[i, 0], rows[i, 1], scans[i], speeds[i] if shield == "braking" else None)
            rows[i, 0] *= forward
            rows[i, 1] *= turn
    return a


def _checked_recent(name: str, recent, batch_shape: tuple, beams: int) -> np.ndarray:
    """``recent`` as (batch, rows, beams + 2) float64, checked against the actions and the scan."""
    if recent is None:
        raise ValueError(f"the {name} action map needs the agent's recent scans with the robot's motion (a lidar "
                         "history with motion)")
    history = np.asarray(recent, dtype=np.float64)
    if history.shape[:-2] != batch_shape or history.ndim < 2 or history.shape[-1] != beams + 2 or \
            history.shape[-2] <= CAUTION_GAP_STEPS:
        raise ValueError(f"the {name} action map needs recent scans of shape {(*batch_shape, 'rows', beams + 2)} "
                         f"with more than {CAUTION_GAP_STEPS} rows, got {history.shape}")
    if not np.all(np.isfinite(history)):
        raise ValueError(f"the {name} action map's recent scans hold NaN or infinite values")
    return history.reshape(-1, history.shape[-2], beams + 2)


def motion_since(velocities: np.ndarray, dt: float = CONTROL_STEP) -> tuple[float, float, float]:
    """The robot's pose now (x, y, yaw) in its frame at the first of ``velocities`` (k + 1, 2) (forward speed,
    yaw rate, one per control step): each step an arc at the mean of the speeds at its two ends."""
    x = y = yaw = 0.0
    for k in range(len(velocities) - 1):
        v = 0.5 * (float(velocities[k, 0]) + float(velocities[k + 1, 0]))
        w = 0.5 * (float(velocities[k, 1]) + float(velocities[k + 1, 1]))
        turn = w * dt
        if abs(turn) > 1e-9:
            dx, dy = v / w * math.sin(turn), v / w * (1.0 - math.cos(turn))
        else:
            dx, dy = v * dt, 0.0
        c, s = math.cos(yaw), math.sin(yaw)
        x, y, yaw = x + c * dx - s * dy, y + s * dx + c * dy, yaw + turn
    return x, y, yaw


def moving_distance(recent: np.ndarray) -> float:
    """The distance (m, from the robot's centre) to the nearest point of the latest scan in ``recent`` (rows,
    beams + 2: scans with the velocity of their step, the last row now) within ``CAUTION_RANGE`` ahead that moved
    over the last ``CAUTION_GAP_STEPS`` steps (the module docstring's two tests). Infinity when there is none."""
    from scipy.spatial import cKDTree

    from proxemo_sim.fusion.costmap import LIDAR_OFFSET, scan_points

    beams = recent.shape[1] - 2
    angles = _beam_angles(beams)
    now, hit = scan_points(recent[-1, :beams], angles, LIDAR_MAX_RANGE - 0.05)
    now = now[hit]
    now = now[(now[:, 0] > CAUTION_AHEAD) & (np.hypot(now[:, 0], now[:, 1]) < CAUTION_RANGE)]
    if len(now) == 0:
        return math.inf
    earlier = recent[-1 - CAUTION_GAP_STEPS, :beams]
    x, y, yaw = motion_since(recent[-1 - CAUTION_GAP_STEPS:, beams:])
    c, s = math.cos(yaw), math.sin(yaw)
    # Today's points in the earlier robot frame, then seen from the earlier lidar: was the place empty then?
    back = np.column_stack([x + c * now[:, 0] - s * now[:, 1], y + s * now[:, 0] + c * now[:, 1]])
    lx, ly = back[:, 0] - LIDAR_OFFSET[0], back[:, 1] - LIDAR_OFFSET[1]
    bearing, distance = np.arctan2(ly, lx), np.hypot(lx, ly)
    beam = np.clip(np.rint((bearing - angles[0]) / (angles[-1] - angles[0]) * (beams - 1)), 0, beams - 1).astype(int)
    in_view = (bearing >= angles[0]) & (bearing <= angles[-1])
    seen_through = in_view & (earlier[beam] > distance + CAUTION_MOVED)
    if not np.any(seen_through):
        return math.inf
    candidates, back = now[seen_through], back[seen_through]
    before, hit = scan_points(earlier, angles, LIDAR_MAX_RANGE - 0.05)
    before = before[hit]
    if len(before):  # and no earlier point near where it is now (a body, not the edge of a surface)
        gap, _ = cKDTree(before).query(back, distance_upper_bound=CAUTION_MOVED)
        candidates = candidates[~np.isfinite(gap)]
    return float(np.min(np.hypot(candidates[:, 0], candidates[:, 1]))) if len(candidates) else math.inf


def caution_speed(recent: np.ndarray) -> float:
    """The cautious maps' forward speed limit (m/s) now, from ``recent`` as :func:`moving_distance` takes it."""
    # no moving point (d infinite): the env's top speed
    return min(ENV_MAX_SPEEDS[0], max(CAUTION_MIN_SPEED, CAUTION_SLOPE * (moving_distance(recent) - CAUTION_OFFSET)))


def shield_scale(v_action: float, omega_action: float, ranges: np.ndarray, speed: float | None = None) -> float:
    """The largest of ``SHIELD_SCALES`` by which the forward command may go on without the grown footprint
    touching a lidar point within ``SHIELD_HORIZON`` (actions normalised as the env's)."""
    return shield_scales(v_action, omega_action, ranges, speed)[0]


def shield_scales(v_action: float, omega_action: float, ranges: np.ndarray,
                  speed: float | None = None) -> tuple[float, float]:
    """(forward, turn) scales of the shield: the largest of ``SHIELD_SCALES`` for the forward command whose arc
    keeps the footprint, grown by ``SHIELD_MARGIN``, off every lidar point for ``SHIELD_HORIZON``; where even
    stopping leaves the commanded turn sweeping a corner onto a point within the next ``SHIELD_STEP``, the turn is
    cut the same way (only the next step's, so that the robot, which cannot reverse, can always turn away slowly).
    A point already inside the margin (a wall alongside) is held to the footprint itself: the robot may drive or
    turn beside it, not into it. With the robot's forward ``speed`` (m/s) the speed along each arc goes from it
    toward the command at ``SHIELD_BRAKING`` (``shielded_braking``); without, the command holds from the start."""
    from proxemo_sim.fusion.costmap import scan_points
    from proxemo_sim.sim.jackal import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH

    v = max(float(v_action), 0.0) * ENV_MAX_SPEEDS[0]
    omega = float(omega_action) * ENV_MAX_SPEEDS[1]
    xy, _ = scan_points(ranges, _beam_angles(len(ranges)), float(ranges.max()) + 1.0)
    hx, hy = FOOTPRINT_HALF_LENGTH + SHIELD_MARGIN, FOOTPRINT_HALF_WIDTH + SHIELD_MARGIN
    start = None if speed is None else max(float(speed), 0.0)
    reach = max(v, start or 0.0) * SHIELD_HORIZON + math.hypot(hx, hy)
    xy = xy[np.hypot(xy[:, 0], xy[:, 1]) < reach + 0.1]
    if len(xy) == 0:
        return 1.0, 1.0
    close = (np.abs(xy[:, 0]) < hx) & (np.abs(xy[:, 1]) < hy)  # inside the margin now
    box_x = np.where(close, FOOTPRINT_HALF_LENGTH, hx)[None, :]  # each point's half sizes of the box it must avoid
    box_y = np.where(close, FOOTPRINT_HALF_WIDTH, hy)[None, :]
    t = np.arange(1, int(round(SHIELD_HORIZON / SHIELD_STEP)) + 1) * SHIELD_STEP

    def clear(vs: float, ws: float, steps: np.ndarray) -> bool:
        yaw = ws * steps
        if start is not None:  # the speed moves from the robot's toward vs: integrate the arc
            px, py = _braking_arc(start, vs, ws, steps)
        elif abs(ws) > 1e-9:
            px, py = vs / ws * np.sin(yaw), vs / ws * (1 - np.cos(yaw))
        else:
            px, py = vs * steps, np.zeros_like(steps)
        dx = xy[None, :, 0] - px[:, None]
        dy = xy[None, :, 1] - py[:, None]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        lx, ly = c * dx + s * dy, -s * dx + c * dy  # the points in each pose's frame
        return not np.any((np.abs(lx) < box_x) & (np.abs(ly) < box_y))

    if v > 0.0:
        for scale in SHIELD_SCALES[:-1]:
            if clear(v * scale, omega, t):
                return scale, 1.0
    stop = 0.0 if v > 0.0 else 1.0
    if start is not None and not clear(0.0, 0.0, t[:1]):
        return stop, 1.0  # the next step's drift reaches a point whatever the turn: cutting it avoids nothing
    for scale in SHIELD_SCALES:
        if scale == 0.0 or clear(0.0, omega * scale, t[:1]):  # the next step's sweep only
            return stop, scale
    return 0.0, 0.0


def _braking_arc(v0: float, v1: float, omega: float, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions at ``times`` (evenly spaced from one step) of a robot turning at ``omega`` whose forward speed
    goes from ``v0`` toward ``v1`` at ``SHIELD_BRAKING`` (midpoint rule, ``SHIELD_SUBSTEPS`` per step)."""
    dt = times[0] / SHIELD_SUBSTEPS
    mid = (np.arange(len(times) * SHIELD_SUBSTEPS) + 0.5) * dt
    change = np.clip(v1 - v0, -SHIELD_BRAKING * mid, SHIELD_BRAKING * mid)
    speed, yaw = v0 + change, omega * mid
    x = np.cumsum(speed * np.cos(yaw)) * dt
    y = np.cumsum(speed * np.sin(yaw)) * dt
    return x[SHIELD_SUBSTEPS - 1::SHIELD_SUBSTEPS], y[SHIELD_SUBSTEPS - 1::SHIELD_SUBSTEPS]


@functools.lru_cache(maxsize=4)
def _beam_angles(n_beams: int) -> np.ndarray:
    """The env lidar's beam angles for a scan of ``n_beams`` (read-only: shared between calls)."""
    from proxemo_sim.sensors.lidar import LidarConfig

    angles = LidarConfig(fov_deg=LIDAR_FOV_DEG, n_beams=n_beams).angles
    angles.flags.writeable = False
    return angles


class MappedActions(gym.Wrapper):
    """The environment seen through an action map (the agent still acts in [-1, 1]^2); keeps the last
    observation for the maps that read it. The cautious maps read the recent scans of the
    :class:`~proxemo_sim.rl.history.LidarHistory` (with ``motion``) that this wrapper wraps directly."""

    def __init__(self, env: gym.Env, name: str = "forward"):
        super().__init__(env)
        if name not in ACTION_MAPS:
            raise ValueError(f"unknown action map {name!r}; expected one of {', '.join(ACTION_MAPS)}")
        missing = [key for key in MAP_READS[name] if key not in getattr(env.observation_space, "spaces", {})]
        if missing:
            raise ValueError(f"the {name} action map reads the observation's {', '.join(missing)}, which this "
                             "environment does not give")
        if name in MAPS_WITH_RECENT:
            from proxemo_sim.rl.history import LidarHistory

            if not (isinstance(env, LidarHistory) and env.history.motion):
                raise ValueError(f"the {name} action map reads the recent scans with the robot's motion: it wraps a "
                                 "LidarHistory with motion=True (train-rl --lidar-history FRAMES)")
            if env.history.length <= CAUTION_GAP_STEPS:
                raise ValueError(f"the {name} action map compares scans {CAUTION_GAP_STEPS} steps apart: the lidar "
                                 f"history must hold more than {CAUTION_GAP_STEPS} (frames x stride), got "
                                 f"{env.history.length}")
            period = getattr(env.unwrapped, "control_period", CONTROL_STEP)
            if not math.isclose(period, CONTROL_STEP):
                raise ValueError(f"the {name} action map integrates the motion over control steps of {CONTROL_STEP} "
                                 f"s; this environment steps every {period} s")
        self.map_name = name
        self._last_obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._last_obs = obs
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        self._last_obs = obs
        return obs, reward, terminated, truncated, info

    def action(self, action):
        recent = self.env.recent[0] if self.map_name in MAPS_WITH_RECENT else None
        return map_action(self.map_name, action, self._last_obs, recent)
