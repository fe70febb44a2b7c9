"""Tracking, ProxEmo in the loop and lidar association, on scenes of the real world."""

import math

import mujoco
import numpy as np
import pytest
import torch

from proxemo_sim.perception.pipeline import Perception, PerceptionConfig
from proxemo_sim.perception.tracking import TrackerConfig
from proxemo_sim.sensors.lidar import HitKind
from proxemo_sim.sim.scenario import load_scenario, with_pedestrian_count
from proxemo_sim.sim.world import World

RATE = 30.0


def _world(n):
    world = World(with_pedestrian_count(load_scenario("social_nav"), n))
    world.reset(np.random.default_rng(0))
    world.robot.set_pose2d(world.model, world.data, -4.0, 0.0, 0.0)
    mujoco.mj_forward(world.model, world.data)
    return world


def _stand(world, base, positions, headings):
    """The reset's bodies (``base`` joints) stood at ``positions`` (N, 2) facing ``headings``."""
    joints = np.empty((len(positions), 16, 3))
    for i, (xy, yaw) in enumerate(zip(positions, headings, strict=True)):
        hips = base[i, 10, :2] - base[i, 13, :2]
        turn = yaw - (math.atan2(hips[1], hips[0]) - math.pi / 2)
        c, s = math.cos(turn), math.sin(turn)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        joints[i] = (base[i] - [base[i, 0, 0], base[i, 0, 1], 0.0]) @ rot.T + [xy[0], xy[1], 0.0]
    world.pedestrian_bodies.pose(world.data, joints)
    mujoco.mj_forward(world.model, world.data)
    return joints


def _walk(world, perception, starts, velocity, seconds, rng=None, every=3, true_view=None):
    """Walkers from ``starts`` at constant ``velocity`` (N, 2); camera at 30 Hz, an update every
    ``every`` frames. Returns [(time, estimates)]."""
    base = world.pedestrians.joints.copy()
    starts, velocity = np.asarray(starts, float), np.asarray(velocity, float)
    headings = np.arctan2(velocity[:, 1], velocity[:, 0])
    out = []
    for k in range(1, int(round(seconds * RATE)) + 1):
        t = k / RATE
        joints = _stand(world, base, starts + velocity * t, headings)
        perception.camera_frame(world.data, joints, rng, t)
        if k % every == 0:
            out.append((t, perception.update(perception.lidar.scan(world.data, None), t, true_view=true_view)))
    return out


def test_a_steady_walker_keeps_one_track_id():
    world = _world(1)
    perception = Perception(world, PerceptionConfig(classifier="none"))
    log = _walk(world, perception, [(-0.5, -1.0)], [(0.0, 0.6)], 2.0, np.random.default_rng(1))
    ids = {e.track_id for _, est in log for e in est}
    assert ids == {0}
    assert all(len(est) == 1 and est[0].true_index == 0 and est[0].emotion_probs is None for _, est in log)
    # The ground velocity, in the robot frame (the robot faces +x, so the axes agree).
    np.testing.assert_allclose(log[-1][1][0].velocity, [0.0, 0.6], atol=0.15)
    assert log[-1][1][0].position[0] == pytest.approx(3.5, abs=0.2)


def test_drop_prob_one_gives_a_new_id_every_frame():
    world = _world(1)
    config = PerceptionConfig(classifier="none", tracker=TrackerConfig(drop_prob=1.0))
    perception = Perception(world, config)
    log = _walk(world, perception, [(-0.5, 0.0)], [(0.0, 0.3)], 1.0, np.random.default_rng(1))
    ids = [est[0].track_id for _, est in log]
    assert len(set(ids)) == len(ids) and all(b - a == 3 for a, b in zip(ids, ids[1:], strict=False))
    assert all(est[0].n_frames == 1 for _, est in log)


def test_an_id_switch_swaps_the_people_of_two_nearby_tracks():
    world = _world(2)
    tracker = TrackerConfig(id_switch_prob=1.0, switch_distance=1.0)
    config = PerceptionConfig(classifier="none", tracker=tracker)
    perception = Perception(world, config)
    log = _walk(world, perception, [(-1.0, -0.35), (-1.0, 0.35)], [(0.0, 0.2), (0.0, 0.2)], 0.2,
                np.random.default_rng(2), every=1)
    first = {e.track_id: e.true_index for e in log[0][1]}
    second = {e.track_id: e.true_index for e in log[1][1]}
    assert set(first) == set(second) == {0, 1}
    assert all(second[k] == 1 - first[k] for k in first)
    assert perception.tracker.n_switches >= 1


def test_windows_fill_to_75_frames_then_the_oracle_runs_at_the_period():
    world = _world(1)
    perception = Perception(world, PerceptionConfig(classifier="oracle", period=0.5))
    # Walking straight at the robot: view group 0 (front). The crowd model's velocities are not
    # these walkers', so the true view is given.
    log = _walk(world, perception, [(2.5, 0.0)], [(-0.5, 0.0)], 4.0, np.random.default_rng(3),
                true_view=np.array([0]))
    emotion = int(world.pedestrians.emotions[0])
    times = []
    for t, (estimate,) in log:
        if estimate.n_frames < 75:
            assert estimate.emotion_probs is None
        if t > 2.6 - 1e-9:  # the first run on the 0.5 s grid after the window is full
            assert estimate.emotion_probs is not None
            expected = np.zeros((4, 4))
            expected[emotion, 0] = 1.0
            np.testing.assert_array_equal(estimate.emotion_probs, expected)
        times.append(estimate.classified_at)
    runs = sorted({round(t, 6) for t in times if t is not None})
    # The first update (0.1 s) starts the 0.5 s grid; the window is full at 2.5 s.
    assert runs == pytest.approx([2.6, 3.1, 3.6])


class _CountingClassifier:
    """A real classifier that records the batch sizes it is asked for."""

    def __init__(self):
        from proxemo_sim.proxemo.classifier import EmotionClassifier, load_classifier
        from proxemo_sim.proxemo.network import build_model

        try:
            self.inner = load_classifier("fast")
        except (FileNotFoundError, ValueError, KeyError, RuntimeError):  # weights not shipped yet
            torch.manual_seed(0)
            config = {"model": "fast", "n_groups": 4, "window": 75}
            self.inner = EmotionClassifier(build_model("fast"), config, "fast")
        self.window = self.inner.window
        self.batches = []

    def predict_proba(self, joints):
        self.batches.append(joints.shape)
        self.last = joints
        return self.inner.predict_proba(joints)


def test_the_classifier_runs_once_per_period_on_all_ready_tracks():
    torch.set_num_threads(1)
    world = _world(3)
    spy = _CountingClassifier()
    perception = Perception(world, PerceptionConfig(classifier="fast"), classifier=spy)
    log = _walk(world, perception, [(1.0, -1.0), (1.5, 0.0), (1.0, 1.0)], [(-0.3, 0.0)] * 3, 3.2)
    assert spy.batches == [(3, 75, 16, 3)] * 2  # at 2.6 and 3.1 s
    # Centred windows: each person on the optical axis of a camera looking at them.
    roots = spy.last[:, :, 0]
    np.testing.assert_allclose(roots[..., 0].mean(axis=1), 0.0, atol=0.05)
    assert np.all(roots[..., 2].mean(axis=1) > 3.5)
    for estimate in log[-1][1]:
        assert estimate.emotion_probs.shape == (4, 4)
        assert estimate.emotion_probs.sum() == pytest.approx(1.0)


def test_windows_are_oldest_first_and_frames_fall_on_the_camera_grid():
    from proxemo_sim.perception.tracking import Track

    track = Track(0, 0, np.full((4, 16, 3), np.nan))
    for k in range(6):
        track.push(np.full((16, 3), float(k)) if k != 4 else None)
    window = track.window()
    assert track.ready and window[:, 0, 0].tolist()[:2] == [2.0, 3.0] and np.isnan(window[2]).all()
    assert window[3, 0, 0] == 5.0
    perception = Perception(_world(1), PerceptionConfig(classifier="none"))
    np.testing.assert_allclose(perception.frame_times(0.0, 0.1), [1 / 30, 2 / 30, 3 / 30])
    np.testing.assert_allclose(perception.frame_times(0.1, 0.1), [4 / 30, 5 / 30, 6 / 30])


def _crowd_run(config, seed=0, steps=45, classifier=None):
    world = World(with_pedestrian_count(load_scenario("social_nav"), 10))
    rng = np.random.default_rng(seed)
    world.reset(rng)
    perception = Perception(world, config, classifier=classifier)
    log, t = [], 0.0
    for _ in range(steps):
        world.step(np.array([0.3, 0.0]), 0.1)
        for k in range(3):  # the step's end pose stands in for the camera's three frames
            perception.camera_frame(world.data, world.pedestrians.joints, rng, t + (k + 1) / RATE)
        t += 0.1
        scan = perception.lidar.scan(world.data, rng)
        log.append((scan, perception.update(scan, t)))
    return log


def test_lidar_association_agrees_with_the_lidar_hit_ids():
    log = _crowd_run(PerceptionConfig(classifier="none"))
    scores = []
    for scan, estimates in log:
        for e in estimates:
            truth = np.flatnonzero((scan.hit_kind == HitKind.PEDESTRIAN) & (scan.hit_id == e.true_index))
            union = np.union1d(truth, e.beams)
            if union.size:
                scores.append(np.intersect1d(truth, e.beams).size / union.size)
            np.testing.assert_array_equal(e.dh, scan.ranges[e.beams])
    assert len(scores) > 50
    assert np.mean(scores) > 0.8
    # The oracle takes exactly the beams whose hit ids name the person.
    for scan, estimates in _crowd_run(PerceptionConfig(classifier="none", association="oracle"), steps=30):
        for e in estimates:
            truth = np.flatnonzero((scan.hit_kind == HitKind.PEDESTRIAN) & (scan.hit_id == e.true_index))
            np.testing.assert_array_equal(e.beams, truth)


def test_the_whole_pipeline_is_deterministic_for_a_seed():
    torch.set_num_threads(1)
    config = PerceptionConfig(tracker=TrackerConfig(drop_prob=0.01, id_switch_prob=0.05))
    runs = [_crowd_run(config, seed=4, steps=40, classifier=_CountingClassifier()) for _ in range(2)]
    n_probs = 0
    for (scan_a, est_a), (scan_b, est_b) in zip(*runs, strict=True):
        np.testing.assert_array_equal(scan_a.ranges, scan_b.ranges)
        assert len(est_a) == len(est_b)
        for a, b in zip(est_a, est_b, strict=True):
            assert (a.track_id, a.true_index) == (b.track_id, b.true_index)
            np.testing.assert_array_equal(a.position, b.position)
            np.testing.assert_array_equal(a.velocity, b.velocity)
            np.testing.assert_array_equal(a.beams, b.beams)
            assert (a.emotion_probs is None) == (b.emotion_probs is None)
            if a.emotion_probs is not None:
                n_probs += 1
                np.testing.assert_array_equal(a.emotion_probs, b.emotion_probs)
    assert n_probs > 0


@pytest.mark.parametrize("kwargs, name", [
    ({"association": "geoms"}, "association"), ({"period": 0.0}, "period"), ({"max_tracks": 0}, "max_tracks"),
    ({"depth_gate": -1.0}, "depth_gate"), ({"classifier": ""}, "classifier"),
    ({"window_frame": "x"}, "window_frame"),
])
def test_config_rejects_bad_values(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PerceptionConfig(**kwargs)


@pytest.mark.parametrize("kwargs, name", [
    ({"drop_prob": 2.0}, "drop_prob"), ({"max_missed": -1}, "max_missed"),
    ({"velocity_frames": 1}, "velocity_frames"),
])
def test_tracker_config_rejects_bad_values(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TrackerConfig(**kwargs)


def test_a_classifier_object_needs_a_model_mode_and_a_matching_window():
    world = _world(1)
    with pytest.raises(ValueError, match="classifier object"):
        Perception(world, PerceptionConfig(classifier="oracle"), classifier=_CountingClassifier())
    with pytest.raises(ValueError, match="window"):
        Perception(world, PerceptionConfig(window=50), classifier=_CountingClassifier())


def test_update_rejects_a_foreign_scan_and_a_wrong_true_view():
    world = _world(1)
    perception = Perception(world, PerceptionConfig(classifier="oracle", period=0.1))
    _walk(world, perception, [(0.0, 0.0)], [(0.0, 0.2)], 0.1)
    scan = perception.lidar.scan(world.data, None)
    short = type(scan)(scan.ranges[:100], scan.hit_kind[:100], scan.hit_id[:100], scan.origin, scan.rotation)
    with pytest.raises(ValueError, match="beams"):
        perception.update(short, 0.2)
    _walk(world, perception, [(0.0, 0.0)], [(0.0, 0.2)], 2.6)
    with pytest.raises(ValueError, match="true_view"):
        perception.update(scan, 3.0, true_view=np.zeros(3, dtype=int))


def _frame(time, people):
    """A CameraFrame (camera at the origin looking along x) with one detection per (index, camera-frame
    centre) in ``people``."""
    from proxemo_sim.sensors.camera import CameraFrame

    index = np.array([i for i, _ in people], dtype=np.int64)
    joints = np.array([np.tile(np.asarray(c, float), (16, 1)) for _, c in people]).reshape(-1, 16, 3)
    return CameraFrame(time, index, joints, np.ones(joints.shape[:2], bool), np.zeros(3), 0.0, np.eye(3),
                       np.zeros(3))


def test_re_identification_gives_a_returning_person_their_track_back():
    from proxemo_sim.perception.tracking import Tracker

    def run(reid_seconds, gap_frames, rng=None, miss=0.1):
        tracker = Tracker(TrackerConfig(max_missed=2, reid_seconds=reid_seconds, reid_miss_prob=miss), window=5)
        t = 0.0
        for _ in range(4):
            t += 1 / 30
            tracker.update(_frame(t, [(7, (0.0, 1.0, 3.0))]), rng)
        first = tracker.tracks[0]
        first.emotion_log_sum, first.n_runs = np.log(np.full(4, 0.25)), 3
        for _ in range(gap_frames):  # out of view
            t += 1 / 30
            tracker.update(_frame(t, []), rng)
        assert not tracker.tracks
        t += 1 / 30
        return first, tracker.update(_frame(t, [(7, (0.0, 1.0, 3.0))]), rng)[0], tracker

    first, back, tracker = run(reid_seconds=2.0, gap_frames=30)  # 1 s away: re-identified
    assert back.track_id == first.track_id and back.n_runs == 3 and tracker.n_reids == 1
    assert back.n_frames == 1  # a fresh window: the frames in between are gone
    first, back, _ = run(reid_seconds=0.5, gap_frames=30)  # remembered for less than the gap
    assert back.track_id != first.track_id and back.n_runs == 0
    first, back, _ = run(reid_seconds=0.0, gap_frames=30)  # off (v0-v3)
    assert back.track_id != first.track_id
    first, back, _ = run(reid_seconds=2.0, gap_frames=30, rng=np.random.default_rng(0), miss=1.0)  # always misses
    assert back.track_id != first.track_id


def test_the_tracked_walking_direction_says_the_view_group():
    from proxemo_sim.perception.pipeline import motion_view_likelihood, with_view_prior
    from proxemo_sim.perception.tracking import Track

    camera = np.array([0.0, 0.0])
    track = Track(0, 0, np.zeros((1, 16, 3)), world_position=np.array([4.0, 0.0]))
    from proxemo_sim.gait.views import view_angle, view_group

    seen = set()
    for velocity, group in (((-1.2, 0.0), 0), ((1.2, 0.0), 2), ((0.0, 1.2), None), ((0.0, -1.2), None)):
        track.world_velocity = np.array(velocity)
        like = motion_view_likelihood(track, camera)
        truth = view_group(view_angle(velocity, track.world_position, camera))  # the definition of a view group
        assert like.argmax() == truth and like.sum() == pytest.approx(1.0)
        assert group is None or truth == group  # toward the camera: front; away: back
        seen.add(truth)
    assert seen == {0, 1, 2, 3}
    track.world_velocity = np.array([0.1, 0.0])  # standing: no evidence
    assert np.allclose(motion_view_likelihood(track, camera), 0.25)
    table = np.full((4, 4), 1 / 16)
    fused = with_view_prior(table, np.array([0.7, 0.1, 0.1, 0.1]))
    assert fused.sum() == pytest.approx(1.0) and np.allclose(fused.sum(axis=1), 0.25)  # emotion untouched
    assert fused.sum(axis=0).argmax() == 0


def test_view_fusion_reaches_the_tracks_only_when_asked():
    world = _world(1)

    class Flat:
        window = 75

        def predict_proba(self, joints):  # no view preference at all
            return np.full((len(joints), 4, 4), 1 / 16)

    tables = {}
    for fusion in ("classifier", "motion"):
        perception = Perception(world, PerceptionConfig(classifier="fast", view_fusion=fusion), classifier=Flat())
        _walk(world, perception, [[2.0, 0.5]], [[-1.0, 0.0]], 3.0)  # toward the camera: view group 0
        tables[fusion] = perception.tracker.tracks[0].emotion_probs
    assert np.allclose(tables["classifier"].sum(axis=0), 0.25)
    assert tables["motion"].sum(axis=0).argmax() == 0 and tables["motion"].sum(axis=0).max() > 0.5
    with pytest.raises(ValueError, match="view_fusion"):
        PerceptionConfig(view_fusion="guess")


def test_perception_works_from_explicit_handles_as_from_a_world():
    from proxemo_sim.perception.pipeline import PerceptionInputs

    world = _world(2)
    inputs = PerceptionInputs.of(world)
    assert inputs.model is world.model and inputs.bodies is world.pedestrian_bodies and inputs.truth is world
    a = Perception(inputs, PerceptionConfig(classifier="oracle", period=0.5))
    b = Perception(world, PerceptionConfig(classifier="oracle", period=0.5))
    ea = _walk(world, a, [[2.0, 0.5], [3.0, -0.5]], [[-1.0, 0.0], [-0.8, 0.2]], 3.0)
    eb = _walk(world, b, [[2.0, 0.5], [3.0, -0.5]], [[-1.0, 0.0], [-0.8, 0.2]], 3.0)
    for (ta, xa), (tb, xb) in zip(ea, eb, strict=True):
        assert ta == tb and len(xa) == len(xb)
        for p, q in zip(xa, xb, strict=True):
            assert np.array_equal(p.position, q.position) and (p.emotion_probs is None) == (q.emotion_probs is None)


def test_a_steps_frames_at_once_are_the_frames_one_by_one():
    """camera_frames (one visibility pass for the step's frames) tracks exactly as camera_frame does frame by
    frame, with the same draws."""
    import gymnasium as gym

    import proxemo_sim  # noqa: F401

    runs = []
    for together in (True, False):
        env = gym.make("proxemo_sim/SocialNav-v6", num_pedestrians=8, observations=("lidar", "pedestrians")).unwrapped
        env.reset(seed=7)
        if not together:  # the frame-by-frame path, as before camera_frames existed
            perception = env.perception

            def one_by_one(data, frames, rng, times, perception=perception):
                for joints, t in zip(frames, times, strict=True):
                    perception.camera_frame(data, joints, rng, float(t))

            perception.camera_frames = one_by_one
        out = []
        for _ in range(40):
            obs, *_ = env.step(np.array([0.2, 0.1], np.float32))
            out.append(obs["pedestrians"].copy())
        runs.append((np.array(out), env.np_random.random()))
        env.close()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]  # the generator drew the same numbers
    assert np.abs(runs[0][0]).sum() > 0
