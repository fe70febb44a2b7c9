"""The classifier interface, missing joints, shipped weights and ``classify`` on files."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import torch

from proxemo_sim.cli import proxemo as proxemo_commands
from proxemo_sim.gait.bvh import save_bvh
from proxemo_sim.gait.dataset import synthesize_gaits, write_emotion_gait
from proxemo_sim.gait.skeleton import EMOTIONS
from proxemo_sim.gait.views import yup_to_zup
from proxemo_sim.paths import policy_dir
from proxemo_sim.proxemo import EmotionClassifier, build_model, fill_missing, load_classifier
from proxemo_sim.proxemo.checkpoint import load_model, save_model
from proxemo_sim.proxemo.classify import camera_windows, classify_walk, load_walk

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def gaits():
    return synthesize_gaits(1, seed=3, n_frames=110)[0]  # one walk per emotion, y up


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    proxemo_commands.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_commands_are_registered():
    from proxemo_sim import cli

    assert "proxemo_sim.cli.proxemo" in cli.COMMAND_MODULES


def test_fill_missing_interpolates_in_time():
    x = np.arange(5 * 16 * 3, dtype=float).reshape(1, 5, 16, 3)
    y = x.copy()
    y[0, 2, 4] = np.nan           # one joint, one frame
    y[0, :, 7] = np.nan           # one joint in every frame
    y[0, 0, 1, 2] = np.inf
    filled, empty = fill_missing(y)
    assert np.isfinite(filled).all() and not empty.any()
    np.testing.assert_allclose(filled[0, 2, 4], x[0, 2, 4])  # linear in time, so interpolation is exact
    np.testing.assert_allclose(filled[0, 0, 1], x[0, 1, 1])  # held from the next valid frame
    others = [j for j in range(16) if j != 7]
    np.testing.assert_allclose(filled[0, 3, 7], x[0, 3, others].mean(axis=0))


def test_fill_missing_is_np_interp_bit_for_bit():
    """The compiled gap filling gives what np.interp over each joint coordinate's valid frames gives."""
    rng = np.random.default_rng(2)
    for _ in range(40):
        x = rng.normal(size=(2, 75, 16, 3))
        x[rng.random((2, 75, 16)) < rng.uniform(0.05, 0.9)] = np.nan
        filled, _ = fill_missing(x)
        t = np.arange(75)
        for b in range(2):
            for j in range(16):
                ok = np.isfinite(x[b, :, j]).all(axis=1)
                if 0 < ok.sum() < 75:
                    for c in range(3):
                        np.testing.assert_array_equal(filled[b, :, j, c], np.interp(t, t[ok], x[b, ok, j, c]))
    x = rng.normal(size=(1, 75, 16, 3))
    x[0, :, 5] = np.nan  # never seen: each frame's mean of the joints there, as numpy's mean gives it
    x[0, 10:20, 2] = np.nan
    filled, _ = fill_missing(x)
    for f in range(75):
        np.testing.assert_array_equal(filled[0, f, 5], filled[0, f, np.arange(16) != 5].mean(axis=0))


def test_predict_proba_handles_nan_and_empty_windows(tmp_path):
    torch.manual_seed(0)
    save_model(tmp_path, build_model("fast"), {"model": "fast", "n_groups": 4, "window": 75})
    clf = load_classifier(tmp_path)
    x = np.random.default_rng(0).normal(size=(3, 75, 16, 3))
    x[1, 10:20, 5] = np.nan
    x[2] = np.nan
    probs = clf.predict_proba(x)
    assert probs.shape == (3, 4, 4) and np.isfinite(probs).all()
    np.testing.assert_allclose(probs[2], 1 / 16)
    np.testing.assert_allclose(probs.reshape(3, -1).sum(axis=1), 1.0)
    with pytest.raises(ValueError, match="batch"):
        clf.predict_proba(x[0])
    with pytest.raises(ValueError, match="75"):
        clf.predict_proba(x[:, :50])


def test_model_folder_round_trip_and_bad_weights(tmp_path):
    torch.manual_seed(1)
    net = build_model("full")
    save_model(tmp_path, net, {"model": "full", "n_groups": 4, "window": 75})
    loaded, config = load_model(tmp_path)
    for (ka, a), (kb, b) in zip(net.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(a, b)
    (tmp_path / "config.json").write_text(json.dumps({"model": "lstm", "n_groups": 4, "window": 75,
                                                      "input": "root_relative"}))
    with pytest.raises(ValueError, match="does not fit"):
        load_model(tmp_path)
    # An LSTM trained on the old min-max sequence input is refused, not fed the wrong numbers.
    (tmp_path / "config.json").write_text(json.dumps({"model": "lstm", "n_groups": 4, "window": 75}))
    with pytest.raises(ValueError, match="retrain"):
        load_model(tmp_path)
    with pytest.raises(FileNotFoundError, match="neither a shipped model"):
        load_classifier(tmp_path / "nowhere")


@pytest.mark.parametrize("name", ["fast", "full", "lstm", "fast_v0", "fast_v1", "lstm_v1", "lstm_v2", "full_relative"])
def test_shipped_weights_load_by_default(name):
    folder = policy_dir() / "proxemo" / name
    assert (folder / "model.safetensors").is_file() and (folder / "MODEL_CARD.md").is_file()
    clf = load_classifier(name)
    assert isinstance(clf, EmotionClassifier) and clf.name == name and clf.window == 75
    probs = clf.predict_proba(np.random.default_rng(2).normal(size=(2, 75, 16, 3)))
    assert probs.shape == (2, 4, 4)


def test_shipped_fast_model_finds_the_view_group(gaits):
    # Synthetic walks of each emotion seen from the front, left side, back and right side.
    clf = load_classifier("fast")
    hits, total = 0, 0
    for g in gaits:
        for yaw, group in ((0.0, 1), (90.0, 4), (180.0, 3), (270.0, 2)):
            windows, _ = camera_windows(yup_to_zup(g.joints.astype(float)), 75, 35, yaw, 3.0)
            _, view = clf.predict(windows)
            hits += int(np.sum(view + 1 == group))
            total += len(view)
    assert hits / total >= 0.8


def test_classify_json_on_npy_h5_and_bvh(gaits, tmp_path, capsys):
    g = gaits[EMOTIONS.index("sad")]
    np.save(tmp_path / "walk.npy", g.joints)
    write_emotion_gait(tmp_path, gaits)
    save_bvh(tmp_path / "walk.bvh", yup_to_zup(g.joints.astype(float)), 30.0)
    for path, extra in ((tmp_path / "walk.npy", []), (tmp_path / "features.h5", ["--key", g.key]),
                        (tmp_path / "walk.bvh", [])):
        assert _run(["classify", str(path), "--json", "--camera-yaw", "180", "--camera-distance", "2"] + extra) == 0
        doc = json.loads(capsys.readouterr().out)
        assert set(doc) == {"windows", "emotion", "emotion_probs", "view_group"}
        assert [w["start_frame"] for w in doc["windows"]] == [0, 10, 20, 30]
        w = doc["windows"][0]
        assert set(w) == {"start_frame", "emotion", "emotion_probs", "view_group", "probs"}
        assert np.asarray(w["probs"]).shape == (4, 4) and w["view_group"] in (1, 2, 3, 4)
        assert list(doc["emotion_probs"]) == list(EMOTIONS)
        assert doc["emotion"] in EMOTIONS and sum(doc["emotion_probs"].values()) == pytest.approx(1.0)


def test_classify_rejects_short_and_unrecognisable_gaits(gaits, tmp_path):
    np.save(tmp_path / "short.npy", gaits[0].joints[:40])
    with pytest.raises(ValueError, match="40 frames"):
        _run(["classify", str(tmp_path / "short.npy")])
    np.save(tmp_path / "noise.npy", np.random.default_rng(0).normal(size=(90, 16, 3)))
    with pytest.raises(ValueError, match="no recognisable"):
        _run(["classify", str(tmp_path / "noise.npy")])
    np.save(tmp_path / "flat.npy", np.zeros((90, 48)))
    with pytest.raises(ValueError, match="no recognisable"):
        _run(["classify", str(tmp_path / "flat.npy")])
    np.save(tmp_path / "joints15.npy", np.zeros((90, 15, 3)))
    with pytest.raises(ValueError, match=r"\(T, 16, 3\)"):
        _run(["classify", str(tmp_path / "joints15.npy")])
    (tmp_path / "walk.txt").write_text("hello")
    with pytest.raises(ValueError, match="unknown file type"):
        load_walk(tmp_path / "walk.txt")
    with pytest.raises(FileNotFoundError):
        load_walk(tmp_path / "missing.bvh")


def test_classify_walk_averages_windows(gaits):
    torch.manual_seed(0)
    clf = EmotionClassifier(build_model("fast"), {"model": "fast", "n_groups": 4, "window": 75}, "fast")
    walk = load_walk_from(gaits[0].joints)
    doc = classify_walk(clf, walk, stride=5)
    mean = np.mean([np.asarray(w["probs"]) for w in doc["windows"]], axis=0)
    assert doc["emotion_probs"]["happy"] == pytest.approx(mean[0].sum())
    assert doc["view_group"] == int(mean.sum(axis=0).argmax()) + 1


def load_walk_from(joints_yup: np.ndarray):
    from proxemo_sim.proxemo.classify import Walk

    return Walk(yup_to_zup(joints_yup.astype(float)), 30.0, "test")


def test_leading_reference_pose_is_trimmed(gaits):
    from proxemo_sim.proxemo.classify import trim_start_transient

    walk = yup_to_zup(gaits[0].joints.astype(float))
    tpose = walk[:1].copy()
    tpose[0, 4:10, 2] += 0.4  # arms raised: a jump no walking frame makes
    joints = np.concatenate([tpose, walk])
    assert len(trim_start_transient(joints)) == len(walk)
    assert len(trim_start_transient(walk)) == len(walk)


def test_a_small_file_with_a_long_frame_time_is_refused_before_resampling(tmp_path):
    from proxemo_sim.proxemo.classify import load_walk

    rng = np.random.default_rng(0)
    walk = rng.normal(size=(4000, 16, 3))
    walk[:, 3, 1] += 2.0  # the head above the feet
    np.save(tmp_path / "slow.npy", walk)
    with pytest.raises(ValueError, match="at most 100000 are made"):
        load_walk(tmp_path / "slow.npy", fps=1.0)  # 4000 s: 120,000 frames at 30 fps
