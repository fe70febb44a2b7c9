"""Episodes as animated GIFs (``proxemo-sim demo --gif FILE.gif``): the top-down view and the robot's
camera side by side, one frame per control step, written with Pillow (which matplotlib already brings)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

GIF_CAMERAS = ("top_down", "robot_camera")


class FrameCollector(gym.Wrapper):
    """Renders ``cameras`` of the wrapped env (made with ``render_mode="rgb_array"``) after reset and every
    step and keeps them side by side in ``frames`` (uint8 H x W x 3)."""

    def __init__(self, env: gym.Env, cameras: tuple[str, ...] = GIF_CAMERAS, every: int = 1):
        super().__init__(env)
        if env.unwrapped.render_mode != "rgb_array":
            raise ValueError("FrameCollector needs an env made with render_mode='rgb_array'")
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be a positive integer of steps, got {every!r}")
        self.cameras, self.every = tuple(cameras), every
        self.frames: list[np.ndarray] = []
        self._steps = 0

    def _grab(self) -> None:
        base = self.env.unwrapped
        views = []
        for camera in self.cameras:
            base.render_camera = camera
            views.append(base.render())
        self.frames.append(np.concatenate(views, axis=1))

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.frames, self._steps = [], 0
        self._grab()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._steps += 1
        if self._steps % self.every == 0 or out[2] or out[3]:
            self._grab()
        return out


def write_gif(path: str | Path, frames: list[np.ndarray], fps: float = 10.0) -> None:
    """Write ``frames`` as a looping GIF at ``fps``; nothing is left behind if it fails."""
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"the animation must be a .gif file, got {str(path)!r}")
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE, colors=255) for f in frames]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps),
                       loop=0, optimize=True)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def gif_env_kwargs(width: int = 480, height: int = 360) -> dict[str, Any]:
    """The env arguments an animated episode needs: off-screen rendering at the frame size."""
    return {"render_mode": "rgb_array", "render_width": width, "render_height": height}
