"""``proxemo_sim/SocialNav-v4``: drive a Clearpath Jackal to a goal through a crowd."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from proxemo_sim.envs.config import (  # noqa: F401  (names re-exported from here as before)
    CLASSIFIER_WEIGHTS,
    CLASSIFIERS,
    MAX_CONTROL_PERIOD,
    MAX_PHYSICS_TIMESTEP,
    MIN_PHYSICS_TIMESTEP,
    RENDER_CAMERAS,
    SocialNavConfig,
)
from proxemo_sim.envs.observations import OBSERVATION_KEYS, PEDESTRIAN_FIELDS  # noqa: F401
from proxemo_sim.envs.social_features import StepTruth, marginals
from proxemo_sim.sensors.lidar import Lidar, LidarConfig
from proxemo_sim.sim import jackal
from proxemo_sim.sim.arena import PHYSICS_TIMESTEP, WHEEL_ARMATURE
from proxemo_sim.sim.scenario import Scenario, load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import PEDESTRIAN_RADIUS, World


@dataclass
class _Scene:
    """One scenario's compiled world and what senses it (a mixture env holds several)."""

    scenario: Scenario
    world: World
    lidar: Lidar
    perception: Any  # Perception | None
    truth: StepTruth
    goal_tolerance: float


# info["reward_<name>"] for each term of SocialNavEnv.reward_terms
_REWARD_INFO_KEYS = {name: f"reward_{name}" for name in ("progress", "goal", "collision", "time", "comfort",
                                                          "discomfort")}
# A contact with a person is the robot's doing when it moved toward them faster than this (SEAN 2.0's
# robot-on-person against person-on-robot; below it the person walked into a stopped or retreating robot).
ROBOT_CAUSED_SPEED = 0.1  # m/s


class SocialNavEnv(gym.Env, EzPickle):
    """Socially aware navigation: a skid-steer Jackal crosses a room of walking people.

    The robot drives by its four wheels in MuJoCo; pedestrians walk by the social force model with
    emotional gaits (happy, sad, angry, neutral) and are solid to the lidar and to the robot.

    ## Action space

    ``Box(-1, 1, (2,), float32)``, scaled to the Jackal's limits:

    | index | meaning                        | scale                     | unit  |
    |-------|--------------------------------|---------------------------|-------|
    | 0     | forward speed command v        | x ``max_linear_speed``    | m/s   |
    | 1     | yaw rate command omega         | x ``max_angular_speed``   | rad/s |

    Values outside [-1, 1] are clipped (documented, not an error); NaN or inf raise ``ValueError``
    before the simulation is touched. The command is rate limited by the Jackal's acceleration
    limits (20 m/s^2, 25 rad/s^2) and turned into wheel speeds by skid-steer kinematics.

    ## Observation space

    ``Dict``:

    | key        | shape          | unit      | meaning                                                  |
    |------------|----------------|-----------|----------------------------------------------------------|
    | ``lidar``  | (n_beams,)     | m         | ranges, beam 0 at -fov/2 (robot's right), CCW; no return |
    |            |                |           | reads ``lidar_max_range``; float32                       |
    | ``goal``   | (2,)           | m, rad    | distance to the goal; bearing in the robot frame (CCW +) |
    | ``velocity`` | (2,)         | m/s, rad/s | measured forward speed and yaw rate (body frame)        |
    | ``pedestrians`` | (K, 17)     | m, m/s, - | optional: up to ``max_tracked`` camera tracks, nearest   |
    |            |                |           | first, robot frame; columns below; padding rows are 0    |
    | ``costmap``  | (1, H, W) uint8 | cost   | optional: robot-centred proxemic costmap, row = y (left  |
    |            |                |           | +), column = x (forward +), robot in the centre cell;    |
    |            |                |           | 254 lethal (for the robot's centre), decaying band, 0 free |

    Observations are chosen with ``observations`` (default ``("lidar", "goal", "velocity")``).
    ``pedestrians`` columns (``proxemo_sim.envs.observations.PEDESTRIAN_FIELDS``): x, y, vx, vy;
    the classifier's emotion marginals p_happy, p_sad, p_angry, p_neutral and view-group marginals
    g0..g3 (all 0 before the first classification or with ``classifier="none"``); comfort (the
    comfort radius c the robot believes, m; 0.30 without emotions); beam_start, beam_end (the lidar
    beams associated with the person, -1 if none); dh_spread (max - min of their ranges, m); valid.
    These come from perception: the mast camera's skeletons at 30 Hz, tracks, the classifier
    (``classifier``: fast, full, lstm, oracle = true emotion and view, none) every
    ``classifier_period`` s, and lidar association by the detection's bearing and depth.

    ## Rewards

    The reward is the sum of the terms below, each reported in ``info["reward_terms"]`` and as
    ``info["reward_<name>"]``:

    | term        | value                                                               |
    |-------------|---------------------------------------------------------------------|
    | progress    | ``progress_weight`` x (previous - current distance to the goal)     |
    | goal        | ``goal_reward`` on the step the goal is reached                     |
    | collision   | ``collision_reward`` on the step the robot touches anything but the floor |
    | time        | ``time_reward`` every step                                          |
    | comfort     | ``comfort_reward`` x summed depth (m) of the footprint in each true comfort space (v3) |
    | discomfort  | ``discomfort_reward`` x (``discomfort_distance`` - nearest clearance, m, where > 0) x step s (v3) |

    The social terms (v3) ask for what the paper's comfort space means: ``comfort`` grows with how far the robot
    is inside a person's *true* comfort space (emotion and view group; the observation stays what the robot
    perceives); ``discomfort`` is CrowdNav's (0.2 m, factor 0.5) so that results compare with CrowdNav-style
    rewards. Defaults: -1 per metre of depth per step is about ten steps of the time penalty per 10 cm, enough
    that a detour (which costs only time, since progress is net distance) pays before the robot cuts through
    someone's space, and small against the goal bonus (10). A weight of 0 turns a term off and drops it from
    ``reward_terms`` (v0-v2).

    ## Starting state

    The robot starts at rest at a uniform position in the scenario's start region, with a yaw
    uniform in its yaw range; the goal is uniform in the goal region, at least
    ``robot.min_goal_distance`` away. Pedestrians start in their groups' regions with emotions,
    body sizes, gait styles and robot awareness drawn per person. Everything comes from the
    environment's seeded ``np_random``.

    ## Info

    Every step: ``is_success``, ``collision``, ``collided_with`` (wall, obstacle, pedestrian),
    ``collision_cause`` (v3: "robot" when the robot moved into what it touched, faster than 0.1 m/s toward a
    person as the step began, "pedestrian" when a person walked into it; None without a contact),
    ``physics_fault``, ``reward_terms``, ``robot_pose`` (x, y, yaw), ``robot_velocity``,
    ``goal_position``, ``distance_to_goal``, ``sim_time``, ``pedestrian_positions``; per
    pedestrian (true index): ``clearances`` (robot footprint rectangle to body circle, m),
    ``true_emotions`` (EMOTIONS index), ``true_view_groups`` (0..3, from the robot's camera),
    ``true_comfort`` (max(v_g c_emotion, 0.30) m), ``comfort_intrusions`` (the footprint is within
    the true comfort radius of the person's centre), ``predicted_emotions`` (-1 when not
    classified) and ``predicted_confidence``; ``pedestrian_clearance`` (the minimum) and
    ``tracked`` (number of camera tracks).

    ## Episode end

    ``terminated`` when the robot is within ``goal_tolerance`` of the goal (``info["is_success"]``
    is then True), when it touches anything but the floor (``info["collision"]``), or when the
    physics goes unstable (``info["physics_fault"]``; the next reset is clean). Truncation comes from
    the registered time limit (``max_episode_steps``, 600 steps = 60 s for ``SocialNav-v4``).

    ## Arguments

    | argument            | default        | meaning                                                   |
    |---------------------|----------------|-----------------------------------------------------------|
    | scenario            | "social_nav"   | name of a file in ``envs/`` or a path to a scenario TOML  |
    | render_mode         | None           | None or "rgb_array" (EGL, off-screen)                     |
    | render_camera       | "top_down"     | "top_down" or "robot_camera"                              |
    | render_width/height | 640 / 480      | pixels                                                    |
    | num_pedestrians     | None           | crowd size, spread over the scenario's groups (None: as in the file) |
    | control_period      | 0.1            | s per ``step`` (at most 1)                                |
    | physics_timestep    | 0.01           | s per MuJoCo step, 1e-4 to 0.02 (v0: 0.005)               |
    | wheel_armature      | 0.02           | kg m^2, motor inertia reflected to each wheel (v0: 0.001) |
    | lidar_fov_deg       | 270            | degrees swept by the scan                                 |
    | lidar_beams         | 720            | beams per scan                                            |
    | lidar_min_range / lidar_max_range | 0.1 / 30 | m                                                  |
    | lidar_noise_std     | 0.001          | m, Gaussian range noise                                   |
    | max_linear_speed, max_angular_speed | 2.0, 4.0 | action scale, m/s and rad/s                      |
    | goal_tolerance      | None           | m; None: the scenario's ``robot.goal_tolerance`` (0.3)    |
    | progress_weight, goal_reward, collision_reward, time_reward | 1.0, 10.0, -10.0, -0.01 | reward terms |
    | comfort_reward, discomfort_reward | -1.0, -0.5 | social reward terms (v0-v2: 0, off)          |
    | discomfort_distance | 0.2            | m, CrowdNav's discomfort distance                         |
    | attribute_collisions | True          | ``info["collision_cause"]`` (v0-v2: False)                |
    | observations        | lidar, goal, velocity | which observations, from ``OBSERVATION_KEYS``      |
    | classifier          | "lstm"         | lstm, fast, full, oracle, none (perception only; v0-v4: fast) |
    | classifier_period   | 0.5            | s between classifier runs                                 |
    | classifier_weights  | "v3"           | weights of "fast" / "lstm": v3, v2, v1, v0 (v2-v4: v2)    |
    | loop_to_start       | True           | looping groups walk back to their start (v0/v1: False)    |
    | robot_is_obstacle   | True           | everyone avoids the robot at short range (v0-v3: False)    |
    | wall_force          | "nearest"      | a wall pushes people from its nearest point (v0-v3: "faces", each face) |
    | emotion_fusion      | "track"        | a track's emotion from all its windows, or the "last" one (v0/v1) |
    | view_fusion         | "motion"       | view group from classifier and walk, or "classifier" alone (v0-v2) |
    | whole_bodies        | True           | pedestrians with chest, hips and feet on the floor (v0/v1: False) |
    | view_from_heading   | True           | true view group from the body's heading (v0/v1: velocity) |
    | solid_bodies        | True           | people do not pass through each other's bodies (v0-v5: False) |
    | perception          | None           | None: run when an observation needs it; True: always      |
    | max_tracked         | 8              | rows K of the ``pedestrians`` observation                 |
    | costmap_size / costmap_resolution | 10.0 / 0.05 | m                                          |

    ## What each observation costs

    Nothing runs that no observation reads: the camera, its 30 Hz gait frames, tracking, the classifier and
    the lidar association only when ``pedestrians`` or ``costmap`` is observed (or ``perception=True``); the
    costmap only when it is observed (the planners build their own, graded one from the pedestrians table).
    Within a step each thing is computed once: the camera's pose for its three frames, the visibility pass
    of all three, each person's comfort and depth spread for both the table and the costmap, a track's
    velocity fit when it is read.

    | observations          | stages that run each step                                        | x lidar |
    |-----------------------|------------------------------------------------------------------|---------|
    | lidar, goal, velocity | physics, crowd, gaits (one frame), lidar, ground truth           | 1       |
    | + pedestrians         | + gaits at 30 Hz, camera, tracking, ProxEmo (0.5 s), association | 3.0-3.3 |
    | + costmap             | + the proxemic costmap                                           | 3.8-4.4 |

    (SocialNav-v6, 10 pedestrians, the robot standing so that everyone stays in view, medians of 150 steps,
    seven alternating rounds, two runs, on the 2-core development machine, session 11: 371-546 us
    lidar-only. The code before session 11, remeasured the same way on v6: 5.9 and 8.7. The costmap without
    the table costs the same as with it: perception runs for it either way. Driving, as ``proxemo-sim bench``
    does, the full row is about 3.0 of the lidar-only step.) ``perception=True`` runs the middle row's stages
    without the pedestrians observation (for ``info["predicted_emotions"]``).

    ## Pickling

    An environment pickles by its constructor arguments: unpickling builds a fresh one, which must be
    reset before it steps; the same seed then gives the same episode as in the original.

    ## Version history

    - v6: people do not pass through each other (``solid_bodies``). After the crowd's step, two people whose
      posed bodies (the capsules the lidar, the camera and the contacts see) overlap are moved apart along the
      line between them until they are clear, as far as the walls allow (``sim.step.solid_bodies``). In v0-v5
      only their centres were kept 0.3 m apart: arms, hands and shins went through other people (60 s with 10
      people, robot standing: overlaps of 15-17 cm, deeper than 1 cm in 13-57% of the steps; v6: at most 0.5
      cm, ``scripts/body_overlap.py``). The crowd walks as fast as before (0.94-1.05x). Spaces, rewards and
      scenarios as v5; ``Mixed-v6`` draws the v6 scenes.
    - v5: the emotions are read by the LSTM (``classifier="lstm"``; v0-v4: the fast network), which meets the
      in-loop targets on SocialNav with 10 pedestrians where the fast network does not (``docs/proxemo.md``,
      session 9), with new weights (``classifier_weights="v3"``): the LSTM reads the mean of every three frames
      (``frame_pool`` 3), as accurate in the loop as v2's and a third of its cost. A new scene,
      ``ShoppingStreet-v5`` (``envs/shopping_street.toml``): ten people of known emotions walk a street both
      ways; ``Mixed-v5`` draws it with the others. Spaces, rewards and the other scenes as v4.
    - v4: the crowd. Everyone avoids the robot at short range as they avoid any solid obstacle in their way,
      whether or not they have noticed it (``aware_of_robot``): the social force model's obstacle potential
      (Helbing & Molnar 1995's borders, U0 = 10 m^2/s^2, R = 0.2 m, the walls' own) around the robot's disc
      (``robot_is_obstacle``). In v0-v3 the unaware walked through its position, and the aware, whose
      anticipating (elliptical) potential is weak for a robot moving away, walked into it from behind when
      faster: most person-caused collisions of v3 (seen in Corridor, Crossing, Plaza). A wall pushes
      from its nearest point (``wall_force="nearest"``); before, each face of its outline pushed, so a wall's
      corners pushed twice and a door's jambs two to four times, and walkers slower than about 1 m/s stopped
      in front of Doorway's 1.4 m door for good. Spaces, rewards and scenarios as v3; ``Mixed-v4`` draws the v4
      scenes.
    - v3: a track's view group combines the classifier's view marginal with the likelihood of the
      direction the person walks (``view_fusion="motion"``; ``perception.pipeline.motion_view_likelihood``):
      on SocialNav with 10 pedestrians (30 episodes, robot standing) the fast classifier's view group in the
      loop goes from 79% to 85%, the LSTM's from 88% to 89% (``docs/proxemo.md``). The reward gains the
      social terms ``comfort`` and ``discomfort``, and contacts are attributed (``info["collision_cause"]``).
      Spaces and scenarios as v2.
    - v2: looping pedestrians walk back to where they started (``loop_to_start``); in v0 and v1 a
      looping group without waypoints stopped at its goal for good, so after about 10 s most of the
      crowd stood still and the camera saw no gait. The real-time classifier and the LSTM load
      weights trained on the current gait generator and on the windows the robot's camera delivers
      (``classifier_weights="v2"``), and a track's emotion sums the evidence of all its windows
      (``emotion_fusion="track"``; its view group is the last window's): ``docs/proxemo.md``. Pedestrians
      have whole bodies (``whole_bodies``): a chest and hips (zero-length capsules before) and shins
      down to the floor; the lidar, the camera's occlusion and the contacts see them. A person's true
      view group (``info["true_view_groups"]``, the true comfort space) follows the way their body
      faces (``view_from_heading``) instead of their crowd velocity, which disagreed with it in 16% of
      the classifier's windows.
      Spaces, rewards and scenarios are unchanged.
    - v1: the physics steps at 10 ms instead of 5 ms, half the substeps per control step (about
      1.4x faster), with the wheels' reflected motor inertia (0.02 kg m^2, was 0.001) that keeps
      the wheel servos and skid contacts steady at that step; the real-time classifier ("fast")
      reads root-relative joints (better on held-out and real walks, ``docs/proxemo.md``). Spaces,
      rewards and scenarios are unchanged; the robot tracks commands as before
      (``assets/jackal/README.md``).
    - v0: first release: lidar, goal and velocity observations; crowd of emotional walkers;
      optional ``pedestrians`` and ``costmap`` observations (off by default, so the default
      observation keeps its shape). Still registered (``physics_timestep=0.005``,
      ``wheel_armature=0.001``, ``classifier_weights="v0"``), so results measured on it reproduce.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Scenario = "social_nav",
        render_mode: str | None = None,
        render_camera: str = "top_down",
        render_width: int = 640,
        render_height: int = 480,
        num_pedestrians: int | None = None,
        control_period: float = 0.1,
        physics_timestep: float = PHYSICS_TIMESTEP,
        wheel_armature: float = WHEEL_ARMATURE,
        lidar_fov_deg: float = 270.0,
        lidar_beams: int = 720,
        lidar_min_range: float = 0.1,
        lidar_max_range: float = 30.0,
        lidar_noise_std: float = 0.001,
        max_linear_speed: float = 2.0,
        max_angular_speed: float = 4.0,
        goal_tolerance: float | None = None,
        progress_weight: float = 1.0,
        goal_reward: float = 10.0,
        collision_reward: float = -10.0,
        time_reward: float = -0.01,
        comfort_reward: float = -1.0,
        discomfort_reward: float = -0.5,
        discomfort_distance: float = 0.2,
        attribute_collisions: bool = True,
        observations: tuple[str, ...] = ("lidar", "goal", "velocity"),
        classifier: str = "lstm",
        classifier_period: float = 0.5,
        classifier_weights: str = "v3",
        loop_to_start: bool = True,
        robot_is_obstacle: bool = True,
        wall_force: str = "nearest",
        emotion_fusion: str = "track",
        view_fusion: str = "motion",
        whole_bodies: bool = True,
        view_from_heading: bool = True,
        solid_bodies: bool = True,
        perception: bool | None = None,
        max_tracked: int = 8,
        costmap_size: float = 10.0,
        costmap_resolution: float = 0.05,
        **unknown: Any,
    ):
        # Pickling keeps the constructor's arguments and builds a fresh environment from them (MuJoCo
        # state and numba kernels do not pickle); reset it after unpickling. Workers get theirs this way.
        arguments = dict(locals())
        super().__init__()  # (this reaches EzPickle.__init__ too, with no arguments: record them after it)
        EzPickle.__init__(self, **{k: v for k, v in arguments.items() if k not in ("self", "unknown", "__class__")})
        self._episode_ready = False  # True once a reset() has finished: step() needs an episode
        if unknown:
            import inspect

            accepted = [p for p in inspect.signature(SocialNavEnv.__init__).parameters if p not in ("self", "unknown")]
            raise TypeError(f"SocialNavEnv got unknown argument(s) {', '.join(sorted(unknown))}; "
                            f"accepted arguments: {', '.join(accepted)}")
        fields = SocialNavConfig.__dataclass_fields__
        self.config = cfg = SocialNavConfig(**{k: v for k, v in arguments.items() if k in fields})
        observations = cfg.observations
        # One scenario, or a list drawn from at each reset (each with its own compiled scene and sensors).
        names = list(scenario) if isinstance(scenario, (list, tuple)) else [scenario]
        scenarios = [s if isinstance(s, Scenario) else load_scenario(s) for s in names]
        if num_pedestrians is not None:
            scenarios = [with_pedestrian_count(s, num_pedestrians) for s in scenarios]
        limits = jackal.JackalLimits()
        self.lidar_config = LidarConfig(fov_deg=lidar_fov_deg, n_beams=lidar_beams, min_range=lidar_min_range,
                                        max_range=lidar_max_range, noise_std=lidar_noise_std)
        self.control_period = float(control_period)
        self.max_linear_speed = float(max_linear_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.reward_weights = cfg.reward_weights
        self.observation_keys = observations
        self.classifier_name = classifier
        self.max_tracked = max_tracked
        # Perception (camera, tracks, classifier, lidar association) costs time: it runs only when an
        # observation needs it, unless asked for explicitly (for info["predicted_emotions"]).
        self.perception_enabled = cfg.needs_perception if perception is None else bool(perception)
        # A scenario named more than once (a list that weights its draws) is built once and drawn as often.
        built: dict = {}
        self.scenes = [built[key] if key in built else built.setdefault(key, self._build_scene(sc, limits))
                       for key, sc in zip((n if isinstance(n, str) else id(n) for n in names), scenarios, strict=True)]
        self._use_scene(self.scenes[0])
        self.costmap_config = None
        if "costmap" in observations:
            from proxemo_sim.fusion.costmap import CostmapConfig

            self.costmap_config = CostmapConfig(size=costmap_size, resolution=costmap_resolution)
        self.render_mode = render_mode
        self.render_camera = render_camera
        self._render_size = (render_width, render_height)
        self._renderer = None

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        arena_diag = max(float(math.hypot(*sc.arena.size)) for sc in scenarios)  # one space for every scene
        all_spaces = {
            "lidar": spaces.Box(0.0, self.lidar_config.max_range, shape=(self.lidar_config.n_beams,),
                                dtype=np.float32),
            "goal": spaces.Box(np.array([0.0, -math.pi], np.float32),
                               np.array([2.0 * arena_diag, math.pi], np.float32), dtype=np.float32),
            "velocity": spaces.Box(np.array([-limits.max_linear_speed, -limits.max_angular_speed], np.float32),
                                   np.array([limits.max_linear_speed, limits.max_angular_speed], np.float32),
                                   dtype=np.float32),
        }
        if "pedestrians" in observations:

            all_spaces["pedestrians"] = spaces.Box(-1e3, 1e3, shape=(max_tracked, len(PEDESTRIAN_FIELDS)),
                                                   dtype=np.float32)
        if self.costmap_config is not None:
            cells = 2 * self.costmap_config.half_cells + 1
            all_spaces["costmap"] = spaces.Box(0, 255, shape=(1, cells, cells), dtype=np.uint8)
        self.observation_space = spaces.Dict({k: all_spaces[k] for k in observations})
        # Bounds of the goal and velocity boxes, as floats for clamping (the bearing is already in [-pi, pi]).
        self._goal_high = float(all_spaces["goal"].high[0])
        self._speed_high, self._yaw_rate_high = (float(v) for v in all_spaces["velocity"].high)
        self._default_observations = observations == ("lidar", "goal", "velocity")
        self._goal = [0.0, 0.0]
        # What the last step sensed, for loggers and viewers: the scan (LidarScan), perception's estimates
        # (a list of PedestrianEstimate) and the costmap (None without the costmap observation).
        self.last_scan = None
        self.estimates: list = []
        self.costmap = None
        self._prev_distance = 0.0
        self._steps = 0

    def _build_scene(self, scenario: Scenario, limits: jackal.JackalLimits) -> _Scene:
        """The world, lidar, perception and ground truth of one scenario."""
        cfg = self.config
        world = World(scenario, timestep=cfg.physics_timestep, wheel_armature=cfg.wheel_armature, limits=limits,
                      render_size=(cfg.render_width, cfg.render_height), loop_to_start=cfg.loop_to_start,
                      crowd_config=cfg.crowd_config, whole_bodies=cfg.whole_bodies,
                      view_from_heading=cfg.view_from_heading, solid_bodies=cfg.solid_bodies)
        lidar = Lidar(world.model, world.robot.lidar_site, self.lidar_config)
        perception = None
        if self.perception_enabled:
            from proxemo_sim.perception.pipeline import Perception, PerceptionConfig, PerceptionInputs

            world.camera_frames = True
            # Each version keeps the weights it was measured with (CLASSIFIER_WEIGHTS).
            model = CLASSIFIER_WEIGHTS[cfg.classifier_weights].get(cfg.classifier, cfg.classifier)
            config = PerceptionConfig(classifier=model, period=cfg.classifier_period, max_tracks=cfg.max_tracked,
                                      emotion_fusion=cfg.emotion_fusion, view_fusion=cfg.view_fusion)
            # Perception gets explicit handles (the model, data, robot, bodies, and the truth for the oracle).
            perception = Perception(PerceptionInputs.of(world), config, lidar=lidar)
        tolerance = float(scenario.robot.goal_tolerance if cfg.goal_tolerance is None else cfg.goal_tolerance)
        return _Scene(scenario, world, lidar, perception, StepTruth(world), tolerance)

    def _use_scene(self, scene: _Scene) -> None:
        if getattr(self, "world", None) is not scene.world and getattr(self, "_renderer", None) is not None:
            self._renderer.close()  # a renderer belongs to one compiled model
            self._renderer = None
        self.scene = scene
        self.scenario, self.world, self.lidar = scene.scenario, scene.world, scene.lidar
        self.perception, self._truth, self.goal_tolerance = scene.perception, scene.truth, scene.goal_tolerance

    def __getstate__(self) -> dict[str, Any]:
        return {**EzPickle.__getstate__(self), "spec": self.spec}

    def __setstate__(self, state: dict[str, Any]) -> None:
        EzPickle.__setstate__(self, state)
        self.spec = state["spec"]  # what gym.make recorded (id, max_episode_steps, kwargs)

    # ------------------------------------------------------------------------------------------
    def _read_pose(self) -> None:
        """The robot's pose after the physics moved, read once for the observation, reward and info,
        from the world's ``robot_state`` (filled by ``after_step``)."""
        x, y, yaw, v, v_lateral, yaw_rate = self.world.robot_state.tolist()
        self._pose = (x, y, yaw)
        self._velocity = (v, v_lateral, yaw_rate)
        self._goal = goal = self.world.goal.tolist()
        dx, dy = goal[0] - x, goal[1] - y
        bearing = math.atan2(dy, dx) - yaw
        self._distance, self._bearing = math.hypot(dx, dy), math.atan2(math.sin(bearing), math.cos(bearing))

    def _observation(self) -> dict[str, np.ndarray]:
        world = self.world
        scan = self.lidar.scan(world.data, self.np_random)
        self.last_scan = scan
        self.estimates = []
        if self.perception is not None:
            self.perception.camera_frames(world.data, world.joint_frames, self.np_random, world.frame_times)
            self.estimates = self.perception.update(scan, float(world.data.time), self.np_random)
        vel = self._velocity
        obs = {
            "lidar": scan.ranges.astype(np.float32),
            "goal": np.array([min(self._distance, self._goal_high), self._bearing], np.float32),
            "velocity": np.array([min(max(vel[0], -self._speed_high), self._speed_high),
                                  min(max(vel[2], -self._yaw_rate_high), self._yaw_rate_high)], np.float32),
        }
        if self._default_observations:
            return obs
        from proxemo_sim.envs.social_features import estimate_terms, pedestrian_table, proxemic_humans

        # Each person's comfort and depth spread, once for both readers (none when neither is observed).
        needs_terms = "pedestrians" in self.observation_keys or self.costmap_config is not None
        terms = estimate_terms(self.estimates) if needs_terms else None
        if "pedestrians" in self.observation_keys:
            obs["pedestrians"] = pedestrian_table(self.estimates, self.max_tracked, terms)
        if self.costmap_config is not None:
            from proxemo_sim.fusion.costmap import build_costmap

            humans = proxemic_humans(self.estimates, use_emotions=self.classifier_name != "none", terms=terms)
            self.costmap = build_costmap(scan.ranges, self.lidar.angles, humans, self.costmap_config,
                                         self.lidar_config.max_range)
            obs["costmap"] = self.costmap.grid[None]
        return {k: obs[k] for k in self.observation_keys}

    def _info(self) -> dict[str, Any]:
        x, y, yaw = self._pose
        vel = self._velocity
        truth = self._truth
        n = truth.n
        # Few allocations: the per-person arrays are rows of three blocks (contiguous views), the robot's
        # vectors slices of one; every step gets new blocks, so infos kept by the caller stay as they were.
        positions, reals, ints = np.empty((n, 2)), np.zeros((3, n)), np.empty((3, n), np.int64)
        intrusion, robot = np.empty(n, bool), np.empty(7)
        nearest = truth.fill((x, y, yaw, vel[0], vel[2], *self._goal), positions, reals, ints, intrusion, robot)
        predicted, confidence = ints[2], reals[2]
        for est in self.estimates:
            if est.emotion_probs is not None and 0 <= est.true_index < n:
                emo = marginals(est.emotion_probs)[0]
                predicted[est.true_index] = int(np.argmax(emo))
                confidence[est.true_index] = float(emo.max())
        return {
            "robot_pose": robot[0:3],
            "robot_velocity": robot[3:5],
            "goal_position": robot[5:7],
            "distance_to_goal": self._distance,
            "sim_time": float(self.world.data.time),
            "pedestrian_positions": positions,
            "pedestrian_clearance": float(nearest),
            "clearances": reals[1],
            "true_emotions": ints[1],
            "true_view_groups": ints[0],
            "true_comfort": reals[0],
            "comfort_intrusions": intrusion,
            "predicted_emotions": predicted,
            "predicted_confidence": confidence,
            "tracked": len(self.estimates),
            **({"scenario": self.scenario.name} if len(self.scenes) > 1 else {}),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._episode_ready = False  # until this reset has finished (a crowd that cannot be placed raises)
        super().reset(seed=seed)
        if len(self.scenes) > 1:  # a mixture: this episode's scenario, from the seeded generator
            self._use_scene(self.scenes[int(self.np_random.integers(len(self.scenes)))])
        self.world.reset(self.np_random)
        self._truth.reset()
        if self.perception is not None:
            self.perception.reset()
        self._steps = 0
        self.world.after_step()  # fills robot_state; the counts reset() just took stay as they are
        self._read_pose()
        obs = self._observation()
        self._prev_distance = self._distance
        info = self._info()
        info.update(is_success=False, collision=False, collided_with=None, physics_fault=False)
        self._episode_ready = True
        return obs, info

    def step(self, action):
        if not self._episode_ready:
            raise RuntimeError("SocialNavEnv.step: no episode to step; call reset() first (the last reset() "
                               "raised, or none was made)")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) (v, omega in [-1, 1]), got shape {a.shape}")
        v, w = a.tolist()
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"action must be finite (v, omega in [-1, 1]), got {action!r}")
        command = (min(max(v, -1.0), 1.0) * self.max_linear_speed, min(max(w, -1.0), 1.0) * self.max_angular_speed)
        moving = (self._pose[2], self._velocity)  # before the step: a contact's impulse changes the velocity
        self.world.step(command, self.control_period)
        self._steps += 1

        fault, touching, kind, who = self.world.after_step()
        self._read_pose()
        if fault:
            # Keep the observation inside its space; the episode ends and reset() starts clean.
            obs = {k: np.clip(np.zeros(s.shape, s.dtype), s.low, s.high).astype(s.dtype)
                   for k, s in self.observation_space.spaces.items()}
            collided, kind = False, None
            distance = self._prev_distance
        else:
            obs = self._observation()
            collided = touching
            distance = self._distance
        reached = (not fault) and distance <= self.goal_tolerance
        info = self._info() if not fault else {"sim_time": float(self.world.data.time)}
        terms = self.reward_terms(distance, reached, collided, info)
        self._prev_distance = distance
        reward = float(sum(terms.values()))
        terminated = bool(reached or collided or fault)
        info.update(is_success=bool(reached), collision=bool(collided), collided_with=kind,
                    physics_fault=bool(fault), reward_terms=terms,
                    **{_REWARD_INFO_KEYS[name]: value for name, value in terms.items()})
        if self.config.attribute_collisions:
            info["collision_cause"] = self.collision_cause(kind, who, *moving) if collided else None
        return obs, reward, terminated, False, info

    def reward_terms(self, distance: float, reached: bool, collided: bool, info: dict) -> dict[str, float]:
        """This step's reward as named terms (their sum is the reward; ``info["reward_terms"]``): progress
        toward the goal (``distance``, m, now against the last step's), the goal bonus, the collision
        penalty, the time penalty and, where their weights are not 0 (v3), the social terms, from this
        step's ``info``: ``comfort``, the depth (m) of the robot's footprint inside each person's true
        comfort space, summed over people; ``discomfort``, CrowdNav's, ``discomfort_distance`` minus the
        nearest clearance (m) where positive, times the step's seconds. Each is scaled by its weight
        (``reward_weights``)."""
        w = self.reward_weights
        terms = {"progress": w["progress"] * (self._prev_distance - distance),
                 "goal": w["goal"] if reached else 0.0,
                 "collision": w["collision"] if collided else 0.0,
                 "time": w["time"]}
        if "comfort" in w:
            clearance = info.get("clearances", ())
            depth = (np.maximum(info["true_comfort"] - (clearance + PEDESTRIAN_RADIUS), 0.0).sum()
                     if len(clearance) else 0.0)
            terms["comfort"] = w["comfort"] * float(depth)
        if "discomfort" in w:
            nearest = info.get("pedestrian_clearance", math.inf)
            terms["discomfort"] = w["discomfort"] * max(self.config.discomfort_distance - nearest, 0.0) * \
                self.control_period
        return terms

    def collision_cause(self, kind: str | None, who: int, yaw: float, velocity: tuple[float, float, float]) -> str:
        """Who caused this step's contact: "robot" (walls and obstacles; a person the robot was moving toward
        faster than ``ROBOT_CAUSED_SPEED`` when the step began, ``yaw`` and body ``velocity`` (v, v lateral,
        yaw rate) then) or "pedestrian" (they walked into a robot standing still or moving away)."""
        if kind != "pedestrian" or who < 0:
            return "robot"
        x, y = self.world.robot_state[:2].tolist()
        v, v_lateral = velocity[0], velocity[1]
        px, py = self.world.crowd.positions[who]
        dx, dy = px - x, py - y
        norm = math.hypot(dx, dy)
        if norm < 1e-9:
            return "robot"
        c, s = math.cos(yaw), math.sin(yaw)
        toward = ((c * v - s * v_lateral) * dx + (s * v + c * v_lateral) * dy) / norm
        return "robot" if toward > ROBOT_CAUSED_SPEED else "pedestrian"

    # ------------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.world.model, height=self._render_size[1], width=self._render_size[0])
        self._renderer.update_scene(self.world.data, camera=self.render_camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
