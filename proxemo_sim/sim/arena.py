"""Scenes built in code with ``mujoco.MjSpec``: the arena, the Jackal and the pedestrian bodies.

Geom groups and contact bits are the scene's conventions, shared with the sensors:

=====  ================================  ====================  =================
group  what                              contype / conaffinity  seen by the lidar
=====  ================================  ====================  =================
0      floor, walls, obstacles           1 / 0                  walls, obstacles
1      robot visual geoms                0 / 0                  no
2      pedestrian limbs (mocap capsules)  4 / 0                  yes
3      robot collision geoms             2 / 5                  no
=====  ================================  ====================  =================

The robot (contype 2, conaffinity 1|4) touches the arena and the pedestrians; pedestrians and
arena never touch each other (the crowd model keeps them apart), which keeps the contact count,
and so the physics cost, independent of the crowd size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from proxemo_sim.gait.skeleton import BONES
from proxemo_sim.sim import jackal
from proxemo_sim.sim.scenario import Scenario

GROUP_ARENA, GROUP_ROBOT_VISUAL, GROUP_PEDESTRIAN, GROUP_ROBOT_COLLISION = 0, 1, 2, 3
CONTYPE_ARENA, CONTYPE_ROBOT, CONTYPE_PEDESTRIAN = 1, 2, 4

# Geom name prefixes: the lidar and the contact check classify what they touch by these.
WALL_PREFIX, OBSTACLE_PREFIX, PEDESTRIAN_PREFIX = "wall", "obstacle", "ped"

N_BONES = len(BONES)
PHYSICS_TIMESTEP = 0.01  # s; steady with the wheels' reflected motor inertia (assets/jackal/README.md)
WHEEL_ARMATURE = 0.02  # kg m^2, as in jackal.xml; the v0 environments used 0.001 with a 5 ms step


@dataclass(frozen=True)
class SceneOptions:
    """Scene-level settings that are not in the scenario file."""

    max_pedestrians: int | None = None  # bodies to create; None = the scenario's count
    timestep: float = PHYSICS_TIMESTEP
    wheel_armature: float = WHEEL_ARMATURE  # kg m^2 on each wheel joint
    render_width: int = 640
    render_height: int = 480


def _rgba(r: float, g: float, b: float, a: float = 1.0) -> list[float]:
    return [r, g, b, a]


def build_spec(scenario: Scenario, options: SceneOptions | None = None) -> mujoco.MjSpec:
    """The scene for ``scenario`` as an uncompiled spec (compile with ``spec.compile()``)."""
    options = options or SceneOptions()
    spec = mujoco.MjSpec.from_file(jackal.robot_xml_path())
    spec.modelname = f"proxemo_sim {scenario.name}"
    spec.option.timestep = options.timestep
    for name in jackal.WHEEL_NAMES:
        spec.joint(name).armature = options.wheel_armature
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Pedestrian limbs are posed by rewriting their geoms' local poses; the midphase's per-body
    # bounding-volume trees are built at compile time and would then prune real contacts (measured:
    # a chassis among a person's legs reported no contact). Broadphase bounds are computed at run time.
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
    # Every pedestrian bone is a mocap body with one geom, so the default arena sizes suffice,
    # but contacts must not overflow when the robot drives into a crowd.
    spec.visual.global_.offwidth = options.render_width
    spec.visual.global_.offheight = options.render_height
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.headlight.ambient = [0.4, 0.4, 0.4]

    # A sky for the robot camera (without it the top of every frame is black): visual only.
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.55, 0.70, 0.90], rgb2=[0.92, 0.94, 0.98], width=256, height=1536)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.55, 0.55, 0.55], rgb2=[0.62, 0.62, 0.62], width=256, height=256)
    grid = spec.add_material(name="grid", texrepeat=[0.5 * scenario.arena.size[0],
                                                     0.5 * scenario.arena.size[1]])
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"

    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 6], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    arena = scenario.arena
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                   size=[0.5 * arena.size[0] + 1.0, 0.5 * arena.size[1] + 1.0, 0.05], material="grid",
                   contype=CONTYPE_ARENA, conaffinity=0, group=GROUP_ARENA, friction=[1.0, 0.005, 0.0001])

    wall_rgba = _rgba(0.78, 0.76, 0.72)
    for i, wall in enumerate(arena.outer_walls() + arena.walls):
        (x0, y0), (x1, y1) = wall.start, wall.end
        length = math.hypot(x1 - x0, y1 - y0)
        yaw = math.atan2(y1 - y0, x1 - x0)
        world.add_geom(name=f"{WALL_PREFIX}{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                       pos=[0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * wall.height],
                       quat=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)],
                       size=[0.5 * length, 0.5 * wall.thickness, 0.5 * wall.height],
                       contype=CONTYPE_ARENA, conaffinity=0, group=GROUP_ARENA, rgba=wall_rgba)
    obstacle_rgba = _rgba(0.35, 0.45, 0.6)
    n_obstacles = 0
    for box in arena.boxes:
        world.add_geom(name=f"{OBSTACLE_PREFIX}{n_obstacles}", type=mujoco.mjtGeom.mjGEOM_BOX,
                       pos=[box.center[0], box.center[1], 0.5 * box.size[2]],
                       quat=[math.cos(box.yaw / 2), 0, 0, math.sin(box.yaw / 2)],
                       size=[0.5 * s for s in box.size],
                       contype=CONTYPE_ARENA, conaffinity=0, group=GROUP_ARENA, rgba=obstacle_rgba)
        n_obstacles += 1
    for cyl in arena.cylinders:
        world.add_geom(name=f"{OBSTACLE_PREFIX}{n_obstacles}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                       pos=[cyl.center[0], cyl.center[1], 0.5 * cyl.height],
                       size=[cyl.radius, 0.5 * cyl.height, 0],
                       contype=CONTYPE_ARENA, conaffinity=0, group=GROUP_ARENA, rgba=obstacle_rgba)
        n_obstacles += 1

    n_peds = scenario.n_pedestrians if options.max_pedestrians is None else options.max_pedestrians
    for p in range(n_peds):
        add_pedestrian(spec, p)

    world.add_camera(name="top_down", pos=[0, 0, top_down_height(arena, options)],
                    xyaxes=[1, 0, 0, 0, 1, 0], fovy=TOP_DOWN_FOVY)
    return spec


TOP_DOWN_FOVY = 60.0  # deg


def top_down_height(arena, options: SceneOptions) -> float:
    """Height of the top-down camera that frames the arena with a 5% margin in the render's aspect ratio
    (walls included: the frame is measured at the walls' top)."""
    aspect = options.render_width / options.render_height
    tall = max(arena.size[1], arena.size[0] / aspect) + 2 * arena.wall_thickness
    return 1.05 * tall / (2 * math.tan(math.radians(TOP_DOWN_FOVY) / 2)) + max(
        [w.height for w in arena.outer_walls()] or [0.0])


def add_pedestrian(spec: mujoco.MjSpec, index: int) -> None:
    """One pedestrian: a mocap body carrying a capsule per bone and a sphere for the head.

    One body per person, not per limb: MuJoCo's cost per step grows with the body count (measured:
    10 pedestrians as 160 one-geom bodies cost about 2.5x the same geoms on 10 bodies). The limbs
    are posed by writing their geoms' local poses; sizes are placeholders until
    :class:`proxemo_sim.sim.pedestrians.PedestrianBodies` sets each person's at reset. Bodies start
    parked far below the floor, out of every sensor's reach.
    """
    rgba = _rgba(0.8, 0.6, 0.45)
    body = spec.worldbody.add_body(name=f"{PEDESTRIAN_PREFIX}{index}", mocap=True, pos=[0, 0, -10.0 - index])
    for b in range(N_BONES):
        body.add_geom(name=f"{PEDESTRIAN_PREFIX}{index}_bone{b}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      size=[0.05, 0.2, 0], pos=[0, 0, 0.1 * b], contype=CONTYPE_PEDESTRIAN, conaffinity=0,
                      group=GROUP_PEDESTRIAN, rgba=rgba)
    body.add_geom(name=f"{PEDESTRIAN_PREFIX}{index}_head", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                  size=[0.1, 0, 0], pos=[0, 0, 1.6], contype=CONTYPE_PEDESTRIAN, conaffinity=0,
                  group=GROUP_PEDESTRIAN, rgba=rgba)


def build_model(scenario: Scenario, options: SceneOptions | None = None) -> mujoco.MjModel:
    return build_spec(scenario, options).compile()
