"""Observation preprocessing for RL agents, as part of the policy network.

Raw SocialNav observations span very different scales (ranges up to 30 m over 720 beams, a goal
distance of ~10 m, yaw rates of a few rad/s). Untuned PPO on them learnt nothing in 400k steps
(docs/NOTES.md). ``SocialNavFeatures`` scales every key to about [-1, 1] with fixed constants and
min-pools the scan, so the preprocessing lives in the saved weights' module (nothing to pickle,
unlike VecNormalize's running statistics) and is the same at training and evaluation time.

| key           | features                                                               |
|---------------|------------------------------------------------------------------------|
| lidar         | min over groups of ``lidar_pool`` beams of min(range, ``lidar_clip``) / ``lidar_clip`` |
| lidar_history | the same for each earlier scan (rl/history.py), oldest first                |
| goal          | distance / ``goal_scale`` clipped to 2, cos(bearing), sin(bearing)     |
| velocity      | forward speed / 2 m/s, yaw rate / 4 rad/s                              |
| pedestrians   | per row: x, y / 5 m; vx, vy / 2 m/s; marginals as given; comfort / 1 m; |
|               | beam_start, beam_end / n_beams; dh_spread / 1 m; valid                 |
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

SUPPORTED_KEYS = ("lidar", "lidar_history", "goal", "velocity", "pedestrians")


class SocialNavFeatures(BaseFeaturesExtractor):
    """Fixed scaling of a SocialNav Dict observation into one flat vector (no trainable weights)."""

    def __init__(self, observation_space: gym.spaces.Dict, lidar_pool: int = 8, lidar_clip: float = 5.0,
                 goal_scale: float = 10.0):
        keys = tuple(observation_space.spaces)
        unsupported = [k for k in keys if k not in SUPPORTED_KEYS]
        if unsupported:
            raise ValueError(f"SocialNavFeatures handles {', '.join(SUPPORTED_KEYS)}; got {', '.join(unsupported)} "
                             "(use the flat extractor for image observations)")
        if lidar_pool < 1 or lidar_clip <= 0 or goal_scale <= 0:
            raise ValueError("lidar_pool must be >= 1, lidar_clip and goal_scale > 0")
        dim = 0
        n_beams = 0
        if "lidar" in keys:
            n_beams = observation_space["lidar"].shape[0]
            if n_beams % lidar_pool:
                raise ValueError(f"lidar_pool ({lidar_pool}) must divide the number of beams ({n_beams})")
            dim += n_beams // lidar_pool
        if "lidar_history" in keys:
            frames, history_beams = observation_space["lidar_history"].shape
            if "lidar" not in keys or history_beams != n_beams:
                raise ValueError(f"lidar_history needs the lidar key and its {n_beams} beams, got {history_beams}")
            dim += frames * (n_beams // lidar_pool)
        dim += 3 * ("goal" in keys) + 2 * ("velocity" in keys)
        ped_scale = None
        if "pedestrians" in keys:
            rows, cols = observation_space["pedestrians"].shape
            if cols != 17:
                raise ValueError(f"pedestrians observation must have 17 columns, got {cols}")
            dim += rows * cols
            beams = max(n_beams, 1)
            ped_scale = torch.tensor([1 / 5, 1 / 5, 1 / 2, 1 / 2] + [1.0] * 8 + [1.0, 1 / beams, 1 / beams, 1.0, 1.0])
        super().__init__(observation_space, features_dim=dim)
        self.keys = keys
        self.lidar_pool = int(lidar_pool)
        self.lidar_clip = float(lidar_clip)
        self.goal_scale = float(goal_scale)
        self.register_buffer("velocity_scale", torch.tensor([1 / 2, 1 / 4]), persistent=False)
        if ped_scale is not None:
            self.register_buffer("pedestrian_scale", ped_scale, persistent=False)
        self.pool = nn.MaxPool1d(self.lidar_pool) if "lidar" in keys else None

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = []
        if "lidar" in self.keys:
            scan = observations["lidar"].clamp(0.0, self.lidar_clip) / self.lidar_clip
            # min-pooling keeps the nearest return of each group: -maxpool(-x)
            parts.append(-self.pool(-scan.unsqueeze(1)).squeeze(1))
        if "lidar_history" in self.keys:  # (batch, frames, beams): each earlier scan pooled alike
            scans = observations["lidar_history"].clamp(0.0, self.lidar_clip) / self.lidar_clip
            parts.append(-self.pool(-scans).flatten(1))
        if "goal" in self.keys:
            goal = observations["goal"]
            parts += [(goal[:, :1] / self.goal_scale).clamp(max=2.0), torch.cos(goal[:, 1:2]), torch.sin(goal[:, 1:2])]
        if "velocity" in self.keys:
            parts.append(observations["velocity"] * self.velocity_scale)
        if "pedestrians" in self.keys:
            parts.append((observations["pedestrians"] * self.pedestrian_scale).flatten(1))
        return torch.cat(parts, dim=1)


EXTRACTORS = {"social": SocialNavFeatures, "flat": None}


POLICY_KWARGS = ("net_arch", "features_extractor", "features_extractor_kwargs")
MAX_LAYERS, MAX_UNITS = 8, 4096


def _check_layers(layers, where: str) -> None:
    if (not isinstance(layers, list) or len(layers) > MAX_LAYERS
            or not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_UNITS for n in layers)):
        raise ValueError(f"{where} must be a list of at most {MAX_LAYERS} layer sizes from 1 to {MAX_UNITS}, "
                         f"got {layers!r:.80}")


def _check_extractor_kwargs(kwargs) -> None:
    allowed = ("lidar_pool", "lidar_clip", "goal_scale")
    numbers = isinstance(kwargs, dict) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in kwargs.values())
    if not numbers or set(kwargs) - set(allowed) or not isinstance(kwargs.get("lidar_pool", 1), int):
        raise ValueError(f"features_extractor_kwargs must map some of {', '.join(allowed)} to numbers "
                         f"(lidar_pool an integer), got {kwargs!r:.80}")


def policy_kwargs_from_json(description: dict) -> dict:
    """Policy kwargs as stored in ``agent.json`` (extractor by name) -> kwargs for SB3.

    Only the arguments ``train-rl`` writes are accepted, with bounded layer sizes, so a hostile file can
    neither reach other SB3 arguments nor ask for a network that does not fit in memory.
    """
    if not isinstance(description, dict):
        raise ValueError(f"policy_kwargs must be an object, got {description!r:.80}")
    unknown = sorted(set(description) - set(POLICY_KWARGS))
    if unknown:
        raise ValueError(f"policy_kwargs {unknown} are not supported; expected some of {', '.join(POLICY_KWARGS)}")
    kwargs = dict(description)
    net_arch = kwargs.get("net_arch", [64, 64])
    if isinstance(net_arch, dict):
        if not net_arch or set(net_arch) - {"pi", "vf", "qf"}:
            raise ValueError(f"net_arch as an object takes pi, vf and qf layer lists, got {net_arch!r:.80}")
        for key, layers in net_arch.items():
            _check_layers(layers, f"net_arch.{key}")
    else:
        _check_layers(net_arch, "net_arch")
    name = kwargs.pop("features_extractor", "flat")
    if not isinstance(name, str) or name not in EXTRACTORS:
        raise ValueError(f"unknown features extractor {name!r:.80}; expected one of {', '.join(EXTRACTORS)}")
    extractor_kwargs = kwargs.pop("features_extractor_kwargs", {})
    if EXTRACTORS[name] is not None:
        _check_extractor_kwargs(extractor_kwargs)
        kwargs["features_extractor_class"] = EXTRACTORS[name]
        kwargs["features_extractor_kwargs"] = dict(extractor_kwargs)
    elif extractor_kwargs:
        raise ValueError("features_extractor_kwargs need the social extractor")
    return kwargs
