"""Rerun recordings of episodes, read back from the .rrd files: entities, one row per step, verify."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from rerun.chunk import RrdReader

import proxemo_sim  # noqa: F401  (registers the environments)
from proxemo_sim.cli import main
from proxemo_sim.gait.skeleton import EMOTIONS, JOINT_NAMES
from proxemo_sim.sensors.lidar import HitKind
from proxemo_sim.viz.episode import record_to_file
from proxemo_sim.viz.rerun_logger import (
    CHOSEN_COLOR,
    EMOTION_COLORS,
    HIT_COLORS,
    RecorderConfig,
    _costmap_colors,
    _max_pool,
    camera_pinhole,
    clip_to_rect,
)

ENV = "proxemo_sim/SocialNav-v2"
STEPS = 28
RERUN = Path(sys.executable).with_name("rerun")


def _rgba(rgb: tuple[int, int, int]) -> int:
    """rerun's packed 0xRRGGBBAA colour of an opaque RGB triple."""
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | 255


def read_recording(path: Path) -> tuple[dict[str, list], set[str]]:
    """{entity: [record batches of its temporal chunks]}, and the entities with static data."""
    temporal: dict[str, list] = {}
    static: set[str] = set()
    for chunk in RrdReader(path).stream():
        entity = str(chunk.entity_path)
        if chunk.is_static:
            static.add(entity)
        else:
            temporal.setdefault(entity, []).append(chunk.to_record_batch())
    return temporal, static


def steps_of(batches: list) -> list[int]:
    return sorted(int(s) for b in batches for s in b.column("step").to_pylist())


def column(batches: list, name: str) -> list:
    return [v for b in batches for v in b.column(name).to_pylist()]


@pytest.fixture(scope="module")
def dwa_recording(tmp_path_factory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("viz") / "episode.rrd"
    result = record_to_file(path, ENV, "dwa-proxemo", 3, RecorderConfig(), max_steps=STEPS)
    return path, result


def test_every_entity_is_present_with_one_row_per_step(dwa_recording):
    path, result = dwa_recording
    n = result["steps"]
    assert 1 <= n <= STEPS and result["outcome"] in ("success", "collision", "timeout")
    temporal, static = read_recording(path)
    env = gym.make(ENV)
    _, info = env.reset(seed=3)
    n_peds = len(env.unwrapped.world.pedestrians.emotions)
    env.close()
    assert n_peds > 0

    for entity in ("/world", "/world/arena/walls", "/world/arena/boxes", "/world/arena/cylinders",
                   "/world/robot/chassis", "/world/robot/lidar", "/world/robot/camera", "/world/pedestrians",
                   "/scalars/reward", "/scalars/speed"):
        assert entity in static, f"{entity} has no static data"
    states = ["/world/robot", "/world/robot/lidar", "/scalars/speed", "/scalars/distance_to_goal",
              "/scalars/clearance"]
    states += [f"/world/pedestrians/{i}" for i in range(n_peds)]
    for entity in states:  # reset (step 0) and every step after it
        assert steps_of(temporal[entity]) == list(range(n + 1)), entity
    for entity in ("/world/plan", "/world/costmap"):
        # One plan per action, computed from the observation of steps 0 .. n-1.
        assert steps_of(temporal[entity]) == list(range(n)), entity
    assert steps_of(temporal["/scalars/reward"]) == list(range(1, n + 1))
    rewards = column(temporal["/scalars/reward"], "Scalars:scalars")
    assert all(len(r) == 5 and abs(sum(r[:4]) - r[4]) < 1e-9 for r in rewards)  # four terms and their total
    assert len(column(temporal["/scalars/speed"], "Scalars:scalars")[0]) == 2
    assert steps_of(temporal["/world/goal"]) == [0]
    assert f"/world/pedestrians/{n_peds}" not in temporal

    # sim_time runs with the step: 0.1 s control period (durations are stored in nanoseconds).
    batches = temporal["/world/robot"]
    pairs = sorted(zip(column(batches, "step"), column(batches, "sim_time"), strict=True))
    times = np.array([t.total_seconds() if hasattr(t, "total_seconds") else t * 1e-9 for _, t in pairs])
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-6)


def test_contents_match_the_episode(dwa_recording):
    path, result = dwa_recording
    temporal, _ = read_recording(path)
    env = gym.make(ENV)
    env.reset(seed=3)
    emotions = env.unwrapped.world.pedestrians.emotions.copy()
    scan0 = env.unwrapped.last_scan
    env.close()

    # Pedestrians: 16 keypoints, class = true emotion, one label.
    for i, emotion in enumerate(emotions):
        batches = temporal[f"/world/pedestrians/{i}"]
        first = batches[0]
        assert len(first.column("Points3D:positions")[0]) == 16
        assert first.column("Points3D:class_ids")[0].as_py() == [int(emotion)]
        assert first.column("Points3D:keypoint_ids")[0].as_py() == list(range(16))
        labels = first.column("Points3D:labels")[0].as_py()
        shown = [lab for lab in labels if lab]
        assert len(shown) == 1 and labels.index(shown[0]) == JOINT_NAMES.index("head")  # one label, on the head
        assert shown[0] == f"not classified yet (true: {EMOTIONS[emotion]})"
        # The comfort circle is in the true emotion's colour, without a second label.
        assert first.column("LineStrips3D:colors")[0].as_py() == [_rgba(EMOTION_COLORS[EMOTIONS[emotion]])]
        assert len(first.column("LineStrips3D:strips")[0]) == 1
    # Someone gets classified within the episode, and says so on their label: "predicted: angry 0.97 (true: ...)".
    labels = [lab for i in range(len(emotions))
              for row in column(temporal[f"/world/pedestrians/{i}"], "Points3D:labels") for lab in row if lab]
    predicted = [lab.split() for lab in labels if lab.startswith("predicted: ")]
    assert predicted and all(p[1] in EMOTIONS and 0 < float(p[2]) <= 1 and p[4].rstrip(")") in EMOTIONS
                             for p in predicted)

    # Lidar at reset: one point per beam that hit something, coloured by what it hit.
    lidar = sorted(((b, i) for b in temporal["/world/robot/lidar"] for i in range(b.num_rows)),
                   key=lambda bi: bi[0].column("step")[bi[1]].as_py())
    batch, row = lidar[0]
    hit = scan0.hit_kind[scan0.hit_kind != HitKind.NOTHING]
    colors = batch.column("Points3D:colors")[row].as_py()
    assert len(colors) == len(hit) > 0
    assert colors == [_rgba(HIT_COLORS[HitKind(k)]) for k in hit]

    # The plan: the chosen arc (green, thick) first, then the candidates, starting at the robot.
    for strips, colors, radii in zip(column(temporal["/world/plan"], "LineStrips3D:strips"),
                                     column(temporal["/world/plan"], "LineStrips3D:colors"),
                                     column(temporal["/world/plan"], "LineStrips3D:radii"), strict=True):
        assert len(strips) > 10 and strips[0][0] == [0.0, 0.0, 0.0] and len(strips[0]) > 2
        assert colors[0] == _rgba(CHOSEN_COLOR) and radii[0] > max(radii[1:])


def test_rrd_verify_passes_and_blueprint_is_stored(dwa_recording):
    path, _ = dwa_recording
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60,
                          env={"RERUN_ANALYTICS": "0", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert "verified without error" in proc.stdout + proc.stderr
    assert [b.application_id for b in RrdReader(path).blueprints()] == ["proxemo_sim"]


def test_demo_writes_the_recording_and_prints_metrics(tmp_path, capsys):
    out = tmp_path / "sub" / "demo.rrd"
    assert main(["demo", "--policy", "greedy", "--seed", "1", "--max-steps", "6", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "proxemo_sim/SocialNav-v6 seed 1 policy greedy: timeout after 6 steps" in text
    for metric in ("path_length", "min_clearance", "comfort_intrusion_rate", "jerk"):
        assert metric in text
    assert f"recording: {out}" in text
    temporal, _ = read_recording(out)
    assert steps_of(temporal["/world/robot"]) == list(range(7))
    assert "/world/plan" not in temporal  # the greedy controller plans nothing
    assert sorted(p.name for p in out.parent.iterdir()) == ["demo.rrd"]


def test_demo_default_path_is_under_runs_demo(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--policy", "greedy", "--env", "proxemo_sim/Plaza-v2", "--seed", "2",
                 "--max-steps", "2"]) == 0
    assert "recording: runs/demo/Plaza-v2-seed2.rrd" in capsys.readouterr().out
    assert (tmp_path / "runs/demo/Plaza-v2-seed2.rrd").stat().st_size > 0


def test_record_writes_one_file_per_episode(tmp_path, capsys):
    assert main(["record", "--policy", "greedy", "--episodes", "2", "--seed", "5", "--max-steps", "3",
                 "--out-dir", str(tmp_path), "--no-progress"]) == 0
    assert "2 episodes of greedy" in capsys.readouterr().out
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["SocialNav-v6-greedy-seed5.rrd", "SocialNav-v6-greedy-seed6.rrd", "metrics.json"]
    summary = json.loads((tmp_path / "metrics.json").read_text())
    assert [e["seed"] for e in summary["episodes"]] == [5, 6]
    assert all(e["steps"] == 3 and e["outcome"] == "timeout" for e in summary["episodes"])


def test_bad_input_is_one_clear_line_and_leaves_no_file(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "x.txt"), "--policy", "greedy"]) == 2
    assert "must end in .rrd" in capsys.readouterr().err
    assert main(["demo", "--out", str(tmp_path / "new" / "x.rrd"), "--policy", "nobody"]) == 2
    assert "unknown policy 'nobody'" in capsys.readouterr().err
    assert main(["record", "--env", "proxemo_sim/Nowhere-v9", "--out-dir", str(tmp_path)]) == 2
    assert "unknown environment" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="max_steps"):
        record_to_file(tmp_path / "y.rrd", ENV, "greedy", 0, max_steps=0)
    assert list(tmp_path.iterdir()) == []


def test_costmap_texture_keeps_lethal_cells():
    grid = np.zeros((5, 5), np.uint8)
    grid[4, 4] = 254
    grid[0, 1] = 120
    pooled = _max_pool(grid, 2)
    assert pooled.shape == (3, 3) and pooled[2, 2] == 254 and pooled[0, 0] == 120 and pooled[1, 1] == 0
    rgb = _costmap_colors(pooled)
    assert rgb.shape == (3, 3, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[2, 2]) != tuple(rgb[1, 1]) != tuple(rgb[0, 0])
    with pytest.raises(ValueError, match="max_candidates"):
        RecorderConfig(max_candidates=0)


def _static_transform(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if chunk.is_static and str(chunk.entity_path) == entity and "Transform3D:mat3x3" in batch.schema.names:
            flat = np.array(batch.column("Transform3D:mat3x3")[0].as_py()[0])
            return np.array(batch.column("Transform3D:translation")[0].as_py()[0]), flat.reshape(3, 3).T  # columns
    raise AssertionError(f"no static transform on {entity}")


def test_frames_put_the_scan_on_the_walls_and_people_and_the_camera_forward(dwa_recording):
    from scipy.spatial.transform import Rotation

    path, result = dwa_recording
    temporal, _ = read_recording(path)
    t_lidar, r_lidar = _static_transform(path, "/world/robot/lidar")
    t_cam, r_cam = _static_transform(path, "/world/robot/camera")

    def at_step(entity: str, name: str, step: int):
        for b in temporal[entity]:
            steps = b.column("step").to_pylist()
            if step in steps and name in b.schema.names:
                return b.column(name)[steps.index(step)].as_py()
        raise AssertionError(f"{entity} has no {name} at step {step}")

    half = np.array([6.0, 5.0])  # SocialNav's 12 x 10 m interior
    for step in (0, result["steps"]):
        t_robot = np.array(at_step("/world/robot", "Transform3D:translation", step)[0])
        r_robot = Rotation.from_quat(at_step("/world/robot", "Transform3D:quaternion", step)[0]).as_matrix()
        points = np.array(at_step("/world/robot/lidar", "Points3D:positions", step))
        colors = np.array(at_step("/world/robot/lidar", "Points3D:colors", step))
        world = (r_robot @ (r_lidar @ points.T + t_lidar[:, None])).T + t_robot
        walls = world[colors == _rgba(HIT_COLORS[HitKind.WALL])]
        assert len(walls) > 0
        # Every wall return lies on the interior's boundary rectangle (walls are 0.2 m thick).
        gap = np.minimum(np.abs(np.abs(walls[:, 0]) - half[0]), np.abs(np.abs(walls[:, 1]) - half[1]))
        assert gap.max() < 0.05
        people = world[colors == _rgba(HIT_COLORS[HitKind.PEDESTRIAN])]
        n_peds = sum(1 for e in temporal if e.count("/") == 3 and e.startswith("/world/pedestrians/"))
        roots = np.array([at_step(f"/world/pedestrians/{i}", "Points3D:positions", step)[0]
                          for i in range(n_peds)])
        if len(people):
            dist = np.hypot(*(people[:, None, :2] - roots[None, :, :2]).transpose(2, 0, 1)).min(axis=1)
            assert dist.max() < 0.5
        # The camera looks along -z of its frame: forward, along the robot's heading, nearly level.
        forward = r_robot @ r_cam @ np.array([0.0, 0.0, -1.0])
        heading = r_robot @ np.array([1.0, 0.0, 0.0])
        assert forward @ heading > 0.99


def test_recording_does_not_change_the_episode(tmp_path):
    """The logger only reads: the recorded episode has the same figures as an unrecorded one, camera frames on."""
    from proxemo_sim.eval.runner import run_episode

    recorded = record_to_file(tmp_path / "e.rrd", ENV, "dwa-proxemo", 4, RecorderConfig(camera_frames=True),
                              max_steps=8)
    plain = run_episode("dwa-proxemo", ENV, 4, env_kwargs={"max_episode_steps": 8})
    for key, value in plain.items():
        assert recorded[key] == value or (np.isnan(value) and np.isnan(recorded[key])), key


def test_pinhole_covers_the_cameras_field_of_view():
    pinhole = camera_pinhole(42.0, (320, 240))
    resolution = pinhole.resolution.as_arrow_array().to_pylist()[0]
    matrix = np.asarray(pinhole.image_from_camera.as_arrow_array().to_pylist()[0]).reshape(3, 3).T
    assert resolution == [320.0, 240.0]
    # Half the image height over the focal length is tan(fovy / 2).
    np.testing.assert_allclose(120.0 / matrix[1, 1], np.tan(np.radians(21.0)), rtol=1e-6)
    np.testing.assert_allclose(matrix[0, 0], matrix[1, 1])  # square pixels


def test_costmap_polygon_is_clipped_to_the_arena():
    square = np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]])
    clipped = clip_to_rect(square + (3.0, 0.0), (-6.0, -4.0, 6.0, 4.0))
    assert clipped[:, 0].max() <= 6.0 + 1e-9 and clipped[:, 1].min() >= -4.0 - 1e-9
    x, y = clipped[:, 0], clipped[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    np.testing.assert_allclose(area, 8.0 * 8.0)  # x from -2 to 6, y from -4 to 4
    assert len(clip_to_rect(square + (20.0, 0.0), (-6.0, -4.0, 6.0, 4.0))) == 0


def test_demo_writes_an_animation(tmp_path, capsys):
    from PIL import Image

    gif = tmp_path / "anim" / "episode.gif"
    assert main(["demo", "--policy", "greedy", "--seed", "1", "--max-steps", "3", "--out", str(tmp_path / "d.rrd"),
                 "--gif", str(gif)]) == 0
    assert f"animation: {gif}" in capsys.readouterr().out
    with Image.open(gif) as image:
        assert image.n_frames == 4 and image.size == (2 * 480, 360)  # reset + 3 steps; top-down | robot camera
    assert main(["demo", "--policy", "greedy", "--max-steps", "2", "--out", str(tmp_path / "e.rrd"),
                 "--gif", str(tmp_path / "e.mp4")]) == 2
    assert ".gif" in capsys.readouterr().err and not (tmp_path / "e.rrd").exists()
