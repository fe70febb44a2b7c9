"""Gymnasium registration of the proxemo_sim environments (string entry points, versioned ids)."""

from __future__ import annotations

import gymnasium as gym

_ENTRY = "proxemo_sim.envs.social_nav:SocialNavEnv"
# name -> (scenario file stem, max_episode_steps); Mixed (from v3) draws one of the others at each reset
_SCENES = {
    "SocialNav": ("social_nav", 600),
    "Plaza": ("plaza", 400),
    "Corridor": ("corridor", 500),
    "Crossing": ("crossing", 450),
    "Doorway": ("doorway", 500),
    "Overtake": ("overtake", 450),
    "AngryApproach": ("angry_approach", 300),
    "ShoppingStreet": ("shopping_street", 500),
}
# Scenes added after v0, with the first version that registers them.
_FIRST_VERSION = {"ShoppingStreet": "v5"}
# Scenario files that changed, with the version that first reads the new file and the frozen copy that the
# versions before it read (so that their results reproduce).
_FROZEN_SCENES = {"overtake": ("v4", "overtake_v0")}
# Each version's settings on top of the scenario (the constructor's defaults are the newest version's).
# v0 stepped the physics at 5 ms with a light wheel inertia and its real-time classifier read the
# min-max image; v1 steps at 10 ms and its classifier reads root-relative joints; v2's crowd loops back
# to its starts, its classifiers are retrained on the camera's windows and its pedestrians have whole bodies
# (SocialNavEnv's version history).
# v4: everyone avoids the robot at short range, noticed or not, and a wall pushes a
# pedestrian from its nearest point only (each face pushed before, so corners and door jambs pushed twice).
# v5: the LSTM reads the emotions (it meets the in-loop targets where the fast network does not, docs/proxemo.md),
# with weights of its own (classifier_weights v3: frames pooled by three); v2-v4 keep v2's weights.
# v6: people do not pass through each other's bodies (solid_bodies; before, only their centres kept 0.3 m apart).
_BEFORE_V6 = {"solid_bodies": False}
_BEFORE_V5 = {"classifier": "fast", **_BEFORE_V6}
_WEIGHTS_V2 = {"classifier_weights": "v2"}
_BEFORE_V4 = {"robot_is_obstacle": False, "wall_force": "faces", **_BEFORE_V5}
_BEFORE_V3 = {"view_fusion": "classifier", "comfort_reward": 0.0, "discomfort_reward": 0.0,
              "attribute_collisions": False, **_BEFORE_V4}
VERSIONS = {
    "v0": {"physics_timestep": 0.005, "wheel_armature": 0.001, "classifier_weights": "v0", "loop_to_start": False,
           "emotion_fusion": "last", "whole_bodies": False, "view_from_heading": False, **_BEFORE_V3},
    "v1": {"classifier_weights": "v1", "loop_to_start": False, "emotion_fusion": "last", "whole_bodies": False,
           "view_from_heading": False, **_BEFORE_V3},
    "v2": {**_WEIGHTS_V2, **_BEFORE_V3},
    "v3": {**_WEIGHTS_V2, **_BEFORE_V4},
    "v4": {**_WEIGHTS_V2, **_BEFORE_V5},
    "v5": {**_BEFORE_V6},
    "v6": {},
}
LATEST_VERSION = "v6"
MIXED_VERSIONS = ("v3", "v4", "v5", "v6")


def _order(version: str) -> int:
    return list(VERSIONS).index(version)


def scenes_of(version: str) -> dict[str, tuple[str, int]]:
    """name -> (scenario file stem, max_episode_steps) of the scenes that ``version`` registers."""
    return {name: scene for name, scene in _SCENES.items() if _order(version) >= _order(_FIRST_VERSION.get(name, "v0"))}


def scene_file(stem: str, version: str) -> str:
    """The scenario file that ``version`` reads for the scene whose current file is ``stem``."""
    if stem in _FROZEN_SCENES:
        first, frozen = _FROZEN_SCENES[stem]
        if _order(version) < _order(first):
            return frozen
    return stem


# id -> (entry point, kwargs, max_episode_steps)
ENVIRONMENTS = {
    f"proxemo_sim/{name}-{version}": (_ENTRY, {"scenario": scene_file(stem, version), **settings}, max_steps)
    for version, settings in VERSIONS.items() for name, (stem, max_steps) in scenes_of(version).items()
}
for _version in MIXED_VERSIONS:
    _scenes = scenes_of(_version).values()
    ENVIRONMENTS[f"proxemo_sim/Mixed-{_version}"] = (
        _ENTRY, {"scenario": [scene_file(stem, _version) for stem, _ in _scenes], **VERSIONS[_version]},
        max(steps for _, steps in _scenes))

DEFAULT_ENV = f"proxemo_sim/SocialNav-{LATEST_VERSION}"


def latest_ids(version: str = LATEST_VERSION) -> list[str]:
    """Every scene of ``version`` (default: the newest), in the order of ``_SCENES``."""
    if version not in VERSIONS:
        raise ValueError(f"unknown environment version {version!r}; expected one of {', '.join(VERSIONS)}")
    return [f"proxemo_sim/{name}-{version}" for name in scenes_of(version)]


def register_envs() -> None:
    """Register every environment id; safe to call more than once."""
    for env_id, (entry_point, kwargs, max_steps) in ENVIRONMENTS.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps, kwargs=dict(kwargs))
