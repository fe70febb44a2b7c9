"""Earlier lidar scans beside the current one: how a feed-forward agent sees motion.

One scan tells a wall from a person only by shape, and says nothing about where a person is going; the field's
lidar agents see motion by stacking recent scans (frame stacking) or by a recurrent policy. ``LidarHistory`` adds
the key ``lidar_history`` to a SocialNav observation: ``frames`` earlier scans, ``stride`` control steps apart,
oldest first, so that at step t it holds the scans of steps t - frames * stride, ..., t - stride. At a reset every
earlier scan is the first one (the robot has not seen the scene move yet).

The environment is unchanged: training wraps it (:class:`LidarHistory`), and a saved agent keeps the same scans in
the ``state`` of its ``predict`` (:class:`ScanHistory`), so the evaluation harness, which passes ``state`` and
``episode_start`` back as for a recurrent SB3 policy, drives it without a wrapper. Both go through
:func:`ScanHistory.observe`, so that the agent sees at evaluation exactly what it saw in training.

With ``motion`` the history also keeps each step's ``velocity`` observation beside its scan (two more columns of
the buffer, not shown to the policy): the robot's own motion between the scans, which an action map that compares
scans needs (``cautious``, rl/actions.py). A wheel-odometry record, as a real robot keeps one beside its lidar.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

HISTORY_KEY = "lidar_history"
MAX_FRAMES = 16  # earlier scans at most
MAX_STRIDE = 50  # control steps between them at most (5 s at the env's 0.1 s step)


def check_history(frames: int, stride: int, where: str = "lidar history") -> None:
    for name, value, top in (("frames", frames, MAX_FRAMES), ("stride", stride, MAX_STRIDE)):
        if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= top:
            raise ValueError(f"{where}: {name} must be an integer from 1 to {top}, got {value!r:.40}")


class ScanHistory:
    """The last ``frames * stride`` scans of a batch of episodes, as an array of shape (batch, frames * stride,
    beams) whose last row is the latest scan (with ``motion``: (batch, frames * stride, beams + 2), each row ending
    in that step's forward speed and yaw rate); ``observe`` reads the earlier scans and appends the current one."""

    def __init__(self, frames: int, stride: int, motion: bool = False):
        check_history(frames, stride)
        if not isinstance(motion, bool):
            raise ValueError(f"lidar history: motion must be true or false, got {motion!r:.40}")
        self.frames = frames
        self.stride = stride
        self.motion = motion

    @property
    def length(self) -> int:
        return self.frames * self.stride

    def description(self) -> dict:
        """As ``agent.json`` stores it (``motion`` only when kept, so older files read the same)."""
        return {"frames": self.frames, "stride": self.stride, **({"motion": True} if self.motion else {})}

    def _rows(self, scans: np.ndarray, velocities) -> np.ndarray:
        if not self.motion:
            return scans
        if velocities is None:
            raise ValueError("this lidar history keeps the robot's motion: it needs the velocity observation too")
        velocities = np.asarray(velocities, dtype=np.float32)
        if velocities.shape != (scans.shape[0], 2):
            raise ValueError(f"velocities must be (batch, 2) beside scans {scans.shape}, got shape {velocities.shape}")
        return np.concatenate([scans, velocities], axis=1)

    def _filled(self, rows: np.ndarray) -> np.ndarray:
        """A buffer for episodes that start at ``rows``: every earlier scan is the first (nothing has moved yet)."""
        return np.repeat(rows[:, None, :], self.length, axis=1)

    def observe(self, buffer: np.ndarray | None, scans: np.ndarray, starts: np.ndarray | None = None,
                velocities: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(earlier scans (batch, frames, beams), the buffer after ``scans``) for the current ``scans`` (batch,
        beams) and, with ``motion``, the current ``velocities`` (batch, 2). ``buffer`` None starts every episode
        here; ``starts`` (batch,) marks the rows that start one."""
        scans = np.asarray(scans, dtype=np.float32)
        if scans.ndim != 2:
            raise ValueError(f"scans must be (batch, beams), got shape {scans.shape}")
        rows = self._rows(scans, velocities)
        if buffer is None:
            buffer = self._filled(rows)
        else:
            buffer = np.asarray(buffer, dtype=np.float32)
            expected = (scans.shape[0], self.length, rows.shape[1])
            if buffer.shape != expected:
                what = "beams + 2 (the motion)" if self.motion else "beams"
                raise ValueError(f"lidar history state of shape {buffer.shape}; expected {expected} (batch, "
                                 f"frames x stride, {what})")
            if starts is not None and np.any(starts):
                starts = np.asarray(starts, dtype=bool).reshape(-1)
                buffer = np.where(starts[:, None, None], self._filled(rows), buffer)
        # rows length - stride, length - 2 stride, ...: the scans stride, 2 stride, ... steps ago, oldest first
        earlier = buffer[:, self.length - self.stride::-self.stride, :scans.shape[1]][:, ::-1]
        updated = np.concatenate([buffer[:, 1:], rows[:, None, :]], axis=1)
        return np.ascontiguousarray(earlier), updated


def history_space(observation_space: gym.spaces.Dict, frames: int) -> gym.spaces.Box:
    lidar = observation_space["lidar"]
    return gym.spaces.Box(low=np.repeat(lidar.low[None], frames, axis=0), high=np.repeat(lidar.high[None], frames,
                          axis=0), dtype=np.float32)


class LidarHistory(gym.ObservationWrapper):
    """Adds ``lidar_history`` (frames, beams), the scans ``stride``, ..., ``frames * stride`` steps ago, oldest
    first, to a Dict observation with a ``lidar`` key."""

    def __init__(self, env: gym.Env, frames: int, stride: int = 1, motion: bool = False):
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Dict) or "lidar" not in space.spaces:
            raise ValueError("LidarHistory needs a Dict observation with a 'lidar' key")
        if HISTORY_KEY in space.spaces:
            raise ValueError(f"the observation already has a {HISTORY_KEY!r} key")
        self.history = ScanHistory(frames, stride, motion)
        if motion and "velocity" not in space.spaces:
            raise ValueError("a LidarHistory with motion needs the velocity observation")
        self.observation_space = gym.spaces.Dict({**space.spaces, HISTORY_KEY: history_space(space, frames)})
        self._buffer = None

    def reset(self, **kwargs):
        self._buffer = None
        return super().reset(**kwargs)

    @property
    def recent(self) -> np.ndarray | None:
        """The buffer after the last observation, (1, frames x stride, beams [+ 2]): its last row is that step's."""
        return self._buffer

    def observation(self, observation: dict) -> dict:
        velocities = np.asarray(observation["velocity"])[None] if self.history.motion else None
        earlier, self._buffer = self.history.observe(self._buffer, np.asarray(observation["lidar"])[None],
                                                     velocities=velocities)
        return {**observation, HISTORY_KEY: earlier[0]}


def with_history(observation: dict, history: ScanHistory, state, episode_start) -> tuple[dict, np.ndarray]:
    """``observation`` (one or a batch) with the earlier scans of ``state`` added, and the state after it: what a
    saved agent does in ``predict``. ``state`` None or ``episode_start`` true starts an episode."""
    lidar = np.asarray(observation["lidar"], dtype=np.float32)
    single = lidar.ndim == 1
    scans = lidar[None] if single else lidar
    starts = None if episode_start is None else np.broadcast_to(np.asarray(episode_start, dtype=bool),
                                                                (scans.shape[0],))
    velocities = None
    if history.motion:
        if "velocity" not in observation:
            raise ValueError("this agent's lidar history keeps the robot's motion: it needs the velocity observation")
        velocities = np.asarray(observation["velocity"], dtype=np.float32).reshape(scans.shape[0], -1)
    earlier, state = history.observe(state, scans, starts, velocities)
    return {**observation, HISTORY_KEY: earlier[0] if single else earlier}, state
