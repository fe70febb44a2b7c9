"""Scenario files: TOML descriptions of an arena, the robot's task and the pedestrian groups.

The format is documented in ``envs/README.md``. :func:`load_scenario` reads a file with ``tomllib``
and validates every field; a problem raises :class:`ScenarioError` naming the file, the field and
what was expected. Angles in files are in degrees; everything here is in metres and radians.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from proxemo_sim import paths
from proxemo_sim.gait.skeleton import EMOTIONS


class ScenarioError(ValueError):
    """A scenario file (or name) that cannot be used; the message says where and why."""


@dataclass(frozen=True)
class Region:
    """An axis-aligned rectangle to sample positions from, with an optional yaw range (radians)."""

    center: tuple[float, float]
    size: tuple[float, float]
    yaw: tuple[float, float] = (-math.pi, math.pi)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        # x then y, each low + (high - low) u: the draws and values of rng.uniform(-half, half) for
        # the half-size vector, at a third of its cost (placement samples dozens of points a reset).
        hx, hy = 0.5 * float(self.size[0]), 0.5 * float(self.size[1])
        u = rng.uniform(-hx, hx)
        v = rng.uniform(-hy, hy)
        return np.array([float(self.center[0]) + u, float(self.center[1]) + v])

    def sample_yaw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(*self.yaw))

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> bool:
        return bool(np.all(np.abs(np.asarray(xy) - self.center) <= 0.5 * np.asarray(self.size) + margin))


@dataclass(frozen=True)
class Wall:
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float


@dataclass(frozen=True)
class Box:
    center: tuple[float, float]
    size: tuple[float, float, float]  # full extents x, y, z
    yaw: float  # radians


@dataclass(frozen=True)
class Cylinder:
    center: tuple[float, float]
    radius: float
    height: float


@dataclass(frozen=True)
class Arena:
    size: tuple[float, float]  # interior extent, centred on the origin; walls around it
    wall_thickness: float
    wall_height: float
    walls: tuple[Wall, ...] = ()
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()

    def outer_walls(self) -> tuple[Wall, ...]:
        hx, hy = 0.5 * self.size[0], 0.5 * self.size[1]
        t = self.wall_thickness
        # Segments along the wall centre lines, just outside the interior, overlapping at the corners.
        return (
            Wall((-hx - t, hy + t / 2), (hx + t, hy + t / 2), t, self.wall_height),
            Wall((-hx - t, -hy - t / 2), (hx + t, -hy - t / 2), t, self.wall_height),
            Wall((hx + t / 2, -hy), (hx + t / 2, hy), t, self.wall_height),
            Wall((-hx - t / 2, -hy), (-hx - t / 2, hy), t, self.wall_height),
        )


@dataclass(frozen=True)
class RobotTask:
    start: Region
    goal: Region
    min_goal_distance: float
    goal_tolerance: float


@dataclass(frozen=True)
class PedestrianGroup:
    count: int
    emotions: dict[str, float]  # probabilities over EMOTIONS, summing to 1
    start: Region
    goal: Region
    waypoints: tuple[tuple[float, float], ...]
    aware_of_robot: float  # share of the group that treats the robot as an agent to avoid
    loop: bool  # walk back and forth between start and goal for the whole episode


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    path: Path
    arena: Arena
    robot: RobotTask
    pedestrians: tuple[PedestrianGroup, ...] = field(default=())

    @property
    def n_pedestrians(self) -> int:
        return sum(g.count for g in self.pedestrians)


# ----------------------------------------------------------------------------------------------
# Reading and validation


class _Reader:
    """Reads typed fields from a TOML table, reporting errors as ``file: field: problem``."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {where}: {message}")

    def table(self, data: dict, key: str, where: str, required: bool = True) -> dict:
        value = data.get(key)
        if value is None:
            if required:
                raise self.fail(f"{where}{key}", "missing table")
            return {}
        if not isinstance(value, dict):
            raise self.fail(f"{where}{key}", f"expected a table, got {type(value).__name__}")
        return value

    def check_keys(self, data: dict, allowed: set[str], where: str) -> None:
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise self.fail(where or "top level",
                            f"unknown field(s) {', '.join(map(repr, unknown))}; expected only "
                            f"{', '.join(sorted(allowed))}")

    def number(self, data: dict, key: str, where: str, default: float | None = None, *,
               low: float | None = None, high: float | None = None, positive: bool = False) -> float:
        if key not in data:
            if default is None:
                raise self.fail(f"{where}{key}", "missing number")
            return float(default)
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"{where}{key}", f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(f"{where}{key}", f"expected a number > 0, got {value!r}")
        if low is not None and value < low:
            raise self.fail(f"{where}{key}", f"expected a number >= {low}, got {value!r}")
        if high is not None and value > high:
            raise self.fail(f"{where}{key}", f"expected a number <= {high}, got {value!r}")
        return float(value)

    def vector(self, data: dict, key: str, where: str, n: int, default: Any = None,
               positive: bool = False) -> tuple[float, ...]:
        if key not in data:
            if default is None:
                raise self.fail(f"{where}{key}", f"missing array of {n} numbers")
            return tuple(float(x) for x in default)
        value = data[key]
        if (not isinstance(value, list) or len(value) != n
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                           for x in value)):
            raise self.fail(f"{where}{key}", f"expected an array of {n} finite numbers, got {value!r}")
        if positive and any(x <= 0 for x in value):
            raise self.fail(f"{where}{key}", f"expected numbers > 0, got {value!r}")
        return tuple(float(x) for x in value)

    def string(self, data: dict, key: str, where: str, default: str | None = None) -> str:
        if key not in data:
            if default is None:
                raise self.fail(f"{where}{key}", "missing string")
            return default
        value = data[key]
        if not isinstance(value, str):
            raise self.fail(f"{where}{key}", f"expected a string, got {value!r}")
        return value

    def array_of_tables(self, data: dict, key: str, where: str) -> list[dict]:
        value = data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(f"{where}{key}", "expected an array of tables ([[...]] entries)")
        return value

    def region(self, data: dict, key: str, where: str, with_yaw: bool = False) -> Region:
        table = self.table(data, key, where)
        w = f"{where}{key}."
        allowed = {"center", "size", "yaw"} if with_yaw else {"center", "size"}
        self.check_keys(table, allowed, f"{where}{key}")
        center = self.vector(table, "center", w, 2)
        size = self.vector(table, "size", w, 2, default=(0.0, 0.0))
        if any(s < 0 for s in size):
            raise self.fail(f"{w}size", f"expected sizes >= 0, got {list(size)}")
        yaw = (-180.0, 180.0)
        if with_yaw:
            yaw = self.vector(table, "yaw", w, 2, default=yaw)
            if yaw[0] > yaw[1]:
                raise self.fail(f"{w}yaw", f"expected [low, high] with low <= high, got {list(yaw)}")
        return Region(center, size, (math.radians(yaw[0]), math.radians(yaw[1])))


def _inside(arena: Arena, region: Region) -> bool:
    hx, hy = 0.5 * arena.size[0], 0.5 * arena.size[1]
    cx, cy = region.center
    sx, sy = 0.5 * region.size[0], 0.5 * region.size[1]
    return cx - sx >= -hx and cx + sx <= hx and cy - sy >= -hy and cy + sy <= hy


def parse_scenario(data: dict, path: Path) -> Scenario:
    """Validate a scenario read from TOML; ``path`` is used in error messages."""
    r = _Reader(path)
    r.check_keys(data, {"name", "description", "arena", "robot", "pedestrians"}, "")
    name = r.string(data, "name", "")
    description = r.string(data, "description", "", default="")

    a = r.table(data, "arena", "")
    r.check_keys(a, {"size", "wall_thickness", "wall_height", "walls", "boxes", "cylinders"}, "arena")
    walls = []
    for i, w in enumerate(r.array_of_tables(a, "walls", "arena.")):
        where = f"arena.walls[{i}]."
        r.check_keys(w, {"start", "end", "thickness", "height"}, where[:-1])
        start, end = r.vector(w, "start", where, 2), r.vector(w, "end", where, 2)
        if math.dist(start, end) < 1e-6:
            raise r.fail(f"{where}end", "a wall needs distinct start and end points")
        walls.append(Wall(start, end, r.number(w, "thickness", where, 0.2, positive=True),
                          r.number(w, "height", where, 1.2, positive=True)))
    boxes = []
    for i, b in enumerate(r.array_of_tables(a, "boxes", "arena.")):
        where = f"arena.boxes[{i}]."
        r.check_keys(b, {"center", "size", "yaw"}, where[:-1])
        boxes.append(Box(r.vector(b, "center", where, 2), r.vector(b, "size", where, 3, positive=True),
                         math.radians(r.number(b, "yaw", where, 0.0))))
    cylinders = []
    for i, c in enumerate(r.array_of_tables(a, "cylinders", "arena.")):
        where = f"arena.cylinders[{i}]."
        r.check_keys(c, {"center", "radius", "height"}, where[:-1])
        cylinders.append(Cylinder(r.vector(c, "center", where, 2),
                                  r.number(c, "radius", where, positive=True),
                                  r.number(c, "height", where, 1.0, positive=True)))
    arena = Arena(
        size=r.vector(a, "size", "arena.", 2, positive=True),
        wall_thickness=r.number(a, "wall_thickness", "arena.", 0.2, positive=True),
        wall_height=r.number(a, "wall_height", "arena.", 1.2, positive=True),
        walls=tuple(walls), boxes=tuple(boxes), cylinders=tuple(cylinders),
    )

    rb = r.table(data, "robot", "")
    r.check_keys(rb, {"start", "goal", "min_goal_distance", "goal_tolerance"}, "robot")
    robot = RobotTask(
        start=r.region(rb, "start", "robot.", with_yaw=True),
        goal=r.region(rb, "goal", "robot."),
        min_goal_distance=r.number(rb, "min_goal_distance", "robot.", 0.0, low=0.0),
        goal_tolerance=r.number(rb, "goal_tolerance", "robot.", 0.3, positive=True),
    )
    for key, region in (("start", robot.start), ("goal", robot.goal)):
        if not _inside(arena, region):
            raise r.fail(f"robot.{key}", f"region centred at {list(region.center)} with size "
                         f"{list(region.size)} is not inside the arena of size {list(arena.size)}")

    groups = []
    for i, g in enumerate(r.array_of_tables(data, "pedestrians", "")):
        where = f"pedestrians[{i}]."
        r.check_keys(g, {"count", "emotion", "emotions", "start", "goal", "waypoints",
                         "aware_of_robot", "loop"}, where[:-1])
        count = g.get("count", 1)
        if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= 64:
            raise r.fail(f"{where}count", f"expected an integer from 0 to 64, got {count!r}")
        if "emotion" in g and "emotions" in g:
            raise r.fail(where[:-1], "give either 'emotion' (one name) or 'emotions' (weights), not both")
        if "emotion" in g:
            emo = r.string(g, "emotion", where)
            if emo not in EMOTIONS:
                raise r.fail(f"{where}emotion", f"unknown emotion {emo!r}; expected one of {', '.join(EMOTIONS)}")
            weights = {e: float(e == emo) for e in EMOTIONS}
        else:
            table = r.table(g, "emotions", where, required=False) or {e: 1.0 for e in EMOTIONS}
            r.check_keys(table, set(EMOTIONS), f"{where}emotions")
            weights = {e: r.number(table, e, f"{where}emotions.", 0.0, low=0.0) for e in EMOTIONS}
            total = sum(weights.values())
            if total <= 0:
                raise r.fail(f"{where}emotions", "expected at least one weight > 0")
            weights = {e: w / total for e, w in weights.items()}
        waypoints = g.get("waypoints", [])
        if not isinstance(waypoints, list):
            raise r.fail(f"{where}waypoints", "expected an array of [x, y] points")
        wps = tuple(r.vector({"p": p}, "p", f"{where}waypoints[{j}]", 2) for j, p in enumerate(waypoints))
        loop = g.get("loop", True)
        if not isinstance(loop, bool):
            raise r.fail(f"{where}loop", f"expected true or false, got {loop!r}")
        group = PedestrianGroup(
            count=count, emotions=weights,
            start=r.region(g, "start", where), goal=r.region(g, "goal", where), waypoints=wps,
            aware_of_robot=r.number(g, "aware_of_robot", where, 1.0, low=0.0, high=1.0), loop=loop,
        )
        for key, region in (("start", group.start), ("goal", group.goal)):
            if not _inside(arena, region):
                raise r.fail(f"{where}{key}", f"region centred at {list(region.center)} with size "
                             f"{list(region.size)} is not inside the arena of size {list(arena.size)}")
        groups.append(group)
    total = sum(g.count for g in groups)
    if total > MAX_PEDESTRIANS:
        raise r.fail("pedestrians", f"{len(groups)} groups of {total} people in all; at most {MAX_PEDESTRIANS} "
                     "pedestrians in a scenario")

    return Scenario(name=name, description=description, path=path, arena=arena, robot=robot,
                    pedestrians=tuple(groups))


def available_scenarios() -> dict[str, Path]:
    """Scenario names (file stems) shipped in the top-level ``envs/`` folder."""
    return {p.stem: p for p in sorted(paths.scenario_dir().glob("*.toml"))}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (e.g. ``"social_nav"``) or any TOML file by path."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    text = str(name_or_path)
    candidate = Path(text)
    if candidate.suffix == ".toml" or candidate.exists():
        path = candidate
        if not path.is_file():
            raise ScenarioError(f"scenario file {path} does not exist")
    else:
        shipped = available_scenarios()
        if text not in shipped:
            raise ScenarioError(
                f"unknown scenario {text!r}; expected one of {', '.join(shipped) or '(none shipped)'} "
                "or a path to a .toml file"
            )
        path = shipped[text]
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not valid UTF-8 text: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ScenarioError(f"{path}: arrays or tables nested too deeply for a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read: {exc}") from None
    return parse_scenario(data, path)


MAX_PEDESTRIANS = 256  # the crowd size bound, for arguments and for a file's groups together (each at most 64)


def with_pedestrian_count(scenario: Scenario, count: int) -> Scenario:
    """The same scenario with ``count`` pedestrians, spread over its groups in proportion."""
    if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= MAX_PEDESTRIANS:
        raise ScenarioError(f"pedestrian count must be an integer in [0, {MAX_PEDESTRIANS}], got {count!r}")
    if not scenario.pedestrians:
        if count:
            raise ScenarioError(f"{scenario.path}: has no pedestrian groups to put {count} pedestrians in")
        return scenario
    from dataclasses import replace

    total = scenario.n_pedestrians or len(scenario.pedestrians)
    shares = [(g.count or 1) / total * count for g in scenario.pedestrians]
    counts = [int(s) for s in shares]
    for i in sorted(range(len(shares)), key=lambda i: counts[i] - shares[i])[:count - sum(counts)]:
        counts[i] += 1
    groups = tuple(replace(g, count=c) for g, c in zip(scenario.pedestrians, counts, strict=True))
    return replace(scenario, pedestrians=groups)
