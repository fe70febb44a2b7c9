"""The SocialNav environments' settings, in one validated record: ``SocialNavEnv``'s constructor arguments
(their table is in its docstring), checked once here with errors that name the argument and what it takes."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from proxemo_sim.envs.observations import OBSERVATION_KEYS
from proxemo_sim.perception.pipeline import CLASSIFIER_MODES as CLASSIFIERS
from proxemo_sim.perception.pipeline import VIEW_FUSIONS
from proxemo_sim.sim.arena import PHYSICS_TIMESTEP, WHEEL_ARMATURE
from proxemo_sim.sim.crowd import WALL_FORCES, SocialForceConfig
from proxemo_sim.sim.jackal import JackalLimits
from proxemo_sim.sim.scenario import Scenario

RENDER_CAMERAS = ("top_down", "robot_camera")

# Bounds of the work per step: at most MAX_CONTROL_PERIOD / MIN_PHYSICS_TIMESTEP = 10,000 MuJoCo steps a
# control step (the Jackal's contacts are stable up to 10 ms, the v1 default).
MIN_PHYSICS_TIMESTEP, MAX_PHYSICS_TIMESTEP, MAX_CONTROL_PERIOD = 1e-4, 0.02, 1.0
# classifier_weights -> the shipped model folder (policies/proxemo/) each classifier name loads; a
# version keeps the weights its results were measured with.
CLASSIFIER_WEIGHTS = {
    "v0": {"fast": "fast_v0", "lstm": "lstm_v1"},
    "v1": {"fast": "fast_v1", "lstm": "lstm_v1"},
    "v2": {"fast": "fast", "lstm": "lstm_v2"},
    "v3": {"fast": "fast", "lstm": "lstm"},  # env v5 on: the LSTM reading the mean of every three frames
}


@dataclass(frozen=True)
class SocialNavConfig:
    """Every argument of :class:`~proxemo_sim.envs.social_nav.SocialNavEnv`, validated."""

    scenario: str | Scenario | tuple = "social_nav"  # a name, a TOML path, a Scenario, or a list to draw from
    render_mode: str | None = None
    render_camera: str = "top_down"
    render_width: int = 640
    render_height: int = 480
    num_pedestrians: int | None = None
    control_period: float = 0.1
    physics_timestep: float = PHYSICS_TIMESTEP
    wheel_armature: float = WHEEL_ARMATURE
    lidar_fov_deg: float = 270.0
    lidar_beams: int = 720
    lidar_min_range: float = 0.1
    lidar_max_range: float = 30.0
    lidar_noise_std: float = 0.001
    max_linear_speed: float = 2.0
    max_angular_speed: float = 4.0
    goal_tolerance: float | None = None
    progress_weight: float = 1.0
    goal_reward: float = 10.0
    collision_reward: float = -10.0
    time_reward: float = -0.01
    comfort_reward: float = -1.0
    discomfort_reward: float = -0.5
    discomfort_distance: float = 0.2
    attribute_collisions: bool = True
    observations: tuple[str, ...] = ("lidar", "goal", "velocity")
    classifier: str = "lstm"
    classifier_period: float = 0.5
    classifier_weights: str = "v3"
    loop_to_start: bool = True
    robot_is_obstacle: bool = True
    wall_force: str = "nearest"
    emotion_fusion: str = "track"
    view_fusion: str = "motion"
    whole_bodies: bool = True
    view_from_heading: bool = True
    solid_bodies: bool = True
    perception: bool | None = None
    max_tracked: int = 8
    costmap_size: float = 10.0
    costmap_resolution: float = 0.05

    def __post_init__(self) -> None:
        # Frozen: normalise through object.__setattr__.
        object.__setattr__(self, "observations", tuple(self.observations))
        if isinstance(self.scenario, (list, tuple)):
            object.__setattr__(self, "scenario", tuple(self.scenario))
            if not self.scenario or not all(isinstance(s, (str, Scenario)) for s in self.scenario):
                raise ValueError(f"scenario must be a name, a TOML path, a Scenario or a non-empty list of them, "
                                 f"got {self.scenario!r}")
        elif not isinstance(self.scenario, (str, Scenario)):
            raise ValueError(f"scenario must be a name, a TOML path, a Scenario or a non-empty list of them, "
                             f"got {self.scenario!r}")
        if self.render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {self.render_mode!r}")
        if self.render_camera not in RENDER_CAMERAS:
            raise ValueError(f"render_camera must be one of {RENDER_CAMERAS}, got {self.render_camera!r}")
        for name, value in (("control_period", self.control_period), ("physics_timestep", self.physics_timestep),
                            ("wheel_armature", self.wheel_armature),
                            ("max_linear_speed", self.max_linear_speed),
                            ("max_angular_speed", self.max_angular_speed)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.physics_timestep > self.control_period:
            raise ValueError(f"physics_timestep ({self.physics_timestep}) must not exceed control_period "
                             f"({self.control_period})")
        # Work per step is bounded: a long control period or a tiny physics step would make one step take minutes.
        if not (MIN_PHYSICS_TIMESTEP <= self.physics_timestep <= MAX_PHYSICS_TIMESTEP):
            raise ValueError(f"physics_timestep must be from {MIN_PHYSICS_TIMESTEP} to {MAX_PHYSICS_TIMESTEP} s, "
                             f"got {self.physics_timestep!r}")
        if self.control_period > MAX_CONTROL_PERIOD:
            raise ValueError(f"control_period must be at most {MAX_CONTROL_PERIOD} s, got {self.control_period!r}")
        for name, value in (("progress_weight", self.progress_weight), ("goal_reward", self.goal_reward),
                            ("collision_reward", self.collision_reward), ("time_reward", self.time_reward),
                            ("comfort_reward", self.comfort_reward), ("discomfort_reward", self.discomfort_reward)):
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        for name, value in (("render_width", self.render_width), ("render_height", self.render_height)):
            if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 8192:
                raise ValueError(f"{name} must be an integer from 16 to 8192 pixels, got {value!r}")
        if isinstance(self.discomfort_distance, bool) or not (
                isinstance(self.discomfort_distance, (int, float)) and 0 <= self.discomfort_distance <= 5):
            raise ValueError(f"discomfort_distance must be from 0 to 5 m, got {self.discomfort_distance!r}")
        if not isinstance(self.attribute_collisions, bool):
            raise ValueError(f"attribute_collisions must be True or False, got {self.attribute_collisions!r}")
        self._check_sensors()
        tolerance = self.goal_tolerance  # None: the scenario's
        if tolerance is not None and not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance)
                                          and tolerance > 0):
            raise ValueError(f"goal_tolerance must be a positive number, got {tolerance!r}")
        observations = self.observations
        bad = [k for k in observations if k not in OBSERVATION_KEYS]
        if bad or len(set(observations)) != len(observations) or not observations:
            raise ValueError(f"observations must be distinct names from {OBSERVATION_KEYS}, got {observations!r}")
        if self.classifier not in CLASSIFIERS:
            raise ValueError(f"classifier must be one of {CLASSIFIERS}, got {self.classifier!r}")
        if self.classifier_weights not in CLASSIFIER_WEIGHTS:
            raise ValueError(f"classifier_weights must be one of {tuple(CLASSIFIER_WEIGHTS)}, "
                             f"got {self.classifier_weights!r}")
        if self.wall_force not in WALL_FORCES:
            raise ValueError(f"wall_force must be one of {WALL_FORCES}, got {self.wall_force!r}")
        if self.emotion_fusion not in ("last", "track"):
            raise ValueError(f"emotion_fusion must be 'last' or 'track', got {self.emotion_fusion!r}")
        if self.view_fusion not in VIEW_FUSIONS:
            raise ValueError(f"view_fusion must be one of {VIEW_FUSIONS}, got {self.view_fusion!r}")
        for name, value in (("loop_to_start", self.loop_to_start), ("robot_is_obstacle", self.robot_is_obstacle),
                            ("whole_bodies", self.whole_bodies),
                            ("view_from_heading", self.view_from_heading), ("solid_bodies", self.solid_bodies)):
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be True or False, got {value!r}")
        tracked = self.max_tracked
        if isinstance(tracked, bool) or not isinstance(tracked, int) or not 1 <= tracked <= 256:
            raise ValueError(f"max_tracked must be an integer in [1, 256], got {self.max_tracked!r}")
        limits = JackalLimits()
        if self.max_linear_speed > limits.max_linear_speed or self.max_angular_speed > limits.max_angular_speed:
            raise ValueError(f"max_linear_speed / max_angular_speed may not exceed the Jackal's limits "
                             f"({limits.max_linear_speed} m/s, {limits.max_angular_speed} rad/s), got "
                             f"{self.max_linear_speed}, {self.max_angular_speed}")
        if self.needs_perception and self.perception is False:
            raise ValueError("the 'pedestrians' and 'costmap' observations need perception; drop perception=False")

    def _check_sensors(self) -> None:
        """The lidar's, the crowd size's and the costmap's arguments, under the env's names (their own config
        classes check them again under theirs)."""
        from proxemo_sim.sensors.lidar import MAX_BEAMS
        from proxemo_sim.sim.scenario import MAX_PEDESTRIANS

        def number(name: str, low: float, high: float, integer: bool = False, low_open: bool = False) -> None:
            value = getattr(self, name)
            kind = int if integer else (int, float)
            ok = not isinstance(value, bool) and isinstance(value, kind) and math.isfinite(value)
            if not ok or not ((low < value) if low_open else (low <= value)) or value > high:
                what = "an integer" if integer else "a number"
                bound = f"({low}, {high}]" if low_open else f"[{low}, {high}]"
                raise ValueError(f"{name} must be {what} in {bound}, got {value!r}")

        number("lidar_beams", 1, MAX_BEAMS, integer=True)
        number("lidar_fov_deg", 0, 360, low_open=True)
        number("lidar_min_range", 0, 1e3)
        number("lidar_max_range", 0, 1e3, low_open=True)
        if self.lidar_min_range >= self.lidar_max_range:
            raise ValueError(f"lidar_min_range ({self.lidar_min_range}) must be below lidar_max_range "
                             f"({self.lidar_max_range})")
        number("lidar_noise_std", 0, 10)
        if self.num_pedestrians is not None:
            number("num_pedestrians", 0, MAX_PEDESTRIANS, integer=True)
        number("classifier_period", 0, 60, low_open=True)
        number("costmap_size", 0, 100, low_open=True)
        number("costmap_resolution", 0, 1, low_open=True)
        if self.costmap_size / self.costmap_resolution > 4096:
            raise ValueError(f"costmap_size / costmap_resolution must be at most 4096 cells a side, got "
                             f"{self.costmap_size} / {self.costmap_resolution}")

    @property
    def crowd_config(self) -> SocialForceConfig:
        """The crowd's social force settings: the defaults, with the walls' force and, when the robot is an
        obstacle to everyone, the potential of a wall around it (people avoid any solid obstacle in their way,
        whether or not they have noticed what it is)."""
        base = SocialForceConfig(wall_force=self.wall_force)
        if not self.robot_is_obstacle:
            return base
        return replace(base, robot_obstacle_strength=base.wall_strength, robot_obstacle_range=base.wall_range)

    @property
    def needs_perception(self) -> bool:
        """Whether an observation needs the camera, tracks and classifier."""
        return "pedestrians" in self.observations or "costmap" in self.observations

    @property
    def reward_weights(self) -> dict[str, float]:
        """The reward's named terms' weights (``SocialNavEnv.reward_terms``)."""
        weights = {"progress": float(self.progress_weight), "goal": float(self.goal_reward),
                   "collision": float(self.collision_reward), "time": float(self.time_reward)}
        # The social terms are reported only where they are on (a weight of 0 turns one off; v0-v2).
        for name, value in (("comfort", self.comfort_reward), ("discomfort", self.discomfort_reward)):
            if value != 0:
                weights[name] = float(value)
        return weights
