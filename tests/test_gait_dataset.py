"""Emotion-Gait layout (write, load, real-file variants), gaits make, the lazy augmentation, splits."""

import argparse
import json

import h5py
import numpy as np
import pytest
import torch

from proxemo_sim.gait.dataset import (
    STEP_LABEL_ORDER,
    AugmentedGaits,
    Gait,
    load_emotion_gait,
    load_params,
    split_by_gait,
    synthesize_gaits,
    write_emotion_gait,
)
from proxemo_sim.gait.skeleton import EMOTIONS, JOINT_INDEX, PARENTS
from proxemo_sim.gait.views import view_angle, view_group, zup_to_yup

ROOT = JOINT_INDEX["root"]


def straight_walk(n_frames=75, speed=1.3, heading=0.0, fps=30.0, seed=0):
    """A rigid 16-joint figure (z up) sliding along ``heading``, converted to the y-up file frame."""
    rng = np.random.default_rng(seed)
    pose = rng.normal(scale=0.15, size=(16, 3))
    pose[:, 2] += 1.0
    pose[ROOT] = (0.0, 0.0, 0.95)
    pose[JOINT_INDEX["head"], 2] = 1.65
    pose[JOINT_INDEX["l_hip"]] = (0, 0.1, 0.9)
    pose[JOINT_INDEX["r_hip"]] = (0, -0.1, 0.9)
    c, s = np.cos(heading), np.sin(heading)
    pose = pose @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    t = np.arange(n_frames) / fps
    joints = pose[None] + speed * t[:, None, None] * np.array([c, s, 0.0])
    joints -= joints[0, ROOT]
    return zup_to_yup(joints).astype(np.float32)


def some_gaits(n=6, lengths=None):
    lengths = lengths or [75] * n
    return [Gait(key=f"{i:03d}_{EMOTIONS[i % 4].capitalize()}",
                 joints=straight_walk(t, seed=i, heading=0.3 * i), label=i % 4)
            for i, t in enumerate(lengths)]


def test_write_and_load_round_trip(tmp_path):
    gaits = some_gaits(5, lengths=[75, 40, 75, 120, 3])
    params = {g.key: {"emotion": EMOTIONS[g.label], "speed": 1.3} for g in gaits}
    write_emotion_gait(tmp_path / "ds", gaits, params)
    assert sorted(p.name for p in (tmp_path / "ds").iterdir()) == ["features.h5", "labels.h5", "params.json"]
    with h5py.File(tmp_path / "ds" / "features.h5") as f:
        assert f[gaits[0].key].shape == (75, 48) and f[gaits[0].key].dtype == np.float32
    back = load_emotion_gait(tmp_path / "ds" / "features.h5")
    assert [g.key for g in back] == [g.key for g in gaits]
    for a, b in zip(back, gaits, strict=True):
        np.testing.assert_array_equal(a.joints, b.joints)
        assert a.label == b.label
    assert load_params(tmp_path / "ds") == params


def real_style_files(tmp_path, order=STEP_LABEL_ORDER, label_shape=()):
    """Files as the public Emotion-Gait release has them: varying T, (T, 48), its own label order."""
    rng = np.random.default_rng(3)
    names = {"001_Angry_positions.csv": "angry", "002_Happy_positions.csv": "happy", "07_01": "neutral",
             "003_Sad_positions.csv": "sad"}
    with (h5py.File(tmp_path / "features_ELMD.h5", "w") as f,
          h5py.File(tmp_path / "labels_ELMD.h5", "w") as lab):
        for key, emotion in names.items():
            f.create_dataset(key, data=rng.normal(size=(int(rng.integers(30, 240)), 48)))
            lab.create_dataset(key, data=np.full(label_shape, order.index(emotion)))
    return names


@pytest.mark.parametrize("label_shape", [(), (1,)])
def test_real_files_with_another_label_order(tmp_path, label_shape):
    names = real_style_files(tmp_path, label_shape=label_shape)
    gaits = load_emotion_gait(tmp_path / "features_ELMD.h5", label_order=STEP_LABEL_ORDER)
    assert {g.key: EMOTIONS[g.label] for g in gaits} == names
    assert len({len(g.joints) for g in gaits}) > 1 and all(g.joints.shape[1:] == (16, 3) for g in gaits)
    # Reading them with the wrong order gives wrong labels (the order really is used).
    wrong = load_emotion_gait(tmp_path / "features_ELMD.h5")
    assert {g.key: EMOTIONS[g.label] for g in wrong} != names


def test_loader_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="features"):
        load_emotion_gait(tmp_path / "features.h5")
    real_style_files(tmp_path)
    with pytest.raises(FileNotFoundError, match="labels"):
        load_emotion_gait(tmp_path / "features_ELMD.h5", labels_path=tmp_path / "nope.h5")
    with pytest.raises(ValueError, match="label_order"):
        load_emotion_gait(tmp_path / "features_ELMD.h5", label_order=("angry", "calm", "happy", "sad"))
    with pytest.raises(ValueError, match="outside label_order"):
        load_emotion_gait(tmp_path / "features_ELMD.h5", label_order=("angry", "neutral"))
    with h5py.File(tmp_path / "features_ELMD.h5", "a") as f:
        f.create_dataset("unlabelled", data=np.zeros((10, 48)))
    with pytest.raises(ValueError, match="no label for gaits \\['unlabelled'\\]"):
        load_emotion_gait(tmp_path / "features_ELMD.h5", label_order=STEP_LABEL_ORDER)
    for bad, message in ((np.zeros((10, 47)), "shape"), (np.full((10, 48), np.nan), "NaN")):
        with h5py.File(tmp_path / "features.h5", "w") as f, h5py.File(tmp_path / "labels.h5", "w") as lab:
            f.create_dataset("g", data=bad)
            lab.create_dataset("g", data=0)
        with pytest.raises(ValueError, match=message):
            load_emotion_gait(tmp_path / "features.h5")


def test_writer_is_atomic_and_checks_input(tmp_path):
    gaits = some_gaits(3)
    write_emotion_gait(tmp_path, gaits, None)
    before = (tmp_path / "features.h5").read_bytes()
    broken = some_gaits(3)
    broken[2].joints[5, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        write_emotion_gait(tmp_path, broken, None)
    with pytest.raises(ValueError, match="duplicate"):
        write_emotion_gait(tmp_path, gaits + gaits[:1], None)
    with pytest.raises(ValueError, match="params keys"):
        write_emotion_gait(tmp_path, gaits, {"x": {}})
    with pytest.raises(ValueError, match="label"):
        write_emotion_gait(tmp_path, [Gait("k", gaits[0].joints, 4)], None)
    # Nothing was replaced or left behind by the failed writes.
    assert (tmp_path / "features.h5").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["features.h5", "labels.h5", "params.json"]


def test_writer_failing_midway_leaves_nothing(tmp_path, monkeypatch):
    import pathlib

    def disk_full(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pathlib.Path, "write_text", disk_full)  # after both HDF5 files are written
    for out in (tmp_path / "new" / "ds", tmp_path):
        with pytest.raises(OSError, match="disk full"):
            write_emotion_gait(out, some_gaits(2), None)
    assert [p.name for p in tmp_path.rglob("*")] == ["new"]


def test_synthesized_gaits_follow_the_layout_and_are_reproducible():
    gaits, params = synthesize_gaits(1, seed=11, max_turn_rate_deg=10.0)
    again, params_again = synthesize_gaits(2, seed=11, max_turn_rate_deg=10.0)
    assert [g.label for g in gaits] == [0, 1, 2, 3] and len(again) == 8
    for a, b in zip(gaits, again[:4], strict=True):  # a gait does not depend on how many are made
        assert a.key == b.key and np.array_equal(a.joints, b.joints)
    assert params == {k: params_again[k] for k in params}
    for g in gaits:
        p = params[g.key]
        assert g.joints.shape == (75, 16, 3) and g.joints.dtype == np.float32
        np.testing.assert_array_equal(g.joints[0, ROOT], 0.0)  # root at the origin in the first frame
        assert p["emotion"] == EMOTIONS[g.label] and 0.4 < p["speed"] < 2.5
        assert np.all(g.joints[:, JOINT_INDEX["head"], 1] > g.joints[:, ROOT, 1] + 0.3)  # y up
        # The translation is kept: about speed x 2.5 s, mostly along the file's +z (heading within 15 deg).
        travel = g.joints[-1, ROOT] - g.joints[0, ROOT]
        assert 0.6 * p["speed"] * 2.5 < np.linalg.norm(travel[[0, 2]]) < 1.3 * p["speed"] * 2.5
        assert abs(p["heading_deg"]) <= 15 and abs(p["turn_rate_deg_s"]) <= 10
    with pytest.raises(ValueError, match="per_emotion"):
        synthesize_gaits(0, seed=1)


def run_make(argv):
    from proxemo_sim.cli import gait as commands

    parser = argparse.ArgumentParser()
    commands.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_gaits_make_command(tmp_path, capsys):
    out = tmp_path / "ds"
    assert run_make(["gaits", "make", "--per-emotion", "1", "--seed", "5", "--out", str(out),
                     "--frames", "20"]) == 0
    gaits = load_emotion_gait(out / "features.h5")
    params = json.loads((out / "params.json").read_text())
    assert len(gaits) == 4 and set(params) == {g.key for g in gaits} and gaits[0].joints.shape == (20, 16, 3)
    assert "gaits" in capsys.readouterr().err  # the tqdm bar
    with pytest.raises(ValueError, match="--overwrite"):
        run_make(["gaits", "make", "--per-emotion", "1", "--seed", "5", "--out", str(out)])
    # Same seed, same bytes.
    run_make(["gaits", "make", "--per-emotion", "1", "--seed", "5", "--out", str(tmp_path / "again"),
              "--frames", "20"])
    for name in ("features.h5", "labels.h5", "params.json"):
        assert (out / name).read_bytes() == (tmp_path / "again" / name).read_bytes()
    assert run_make(["gaits", "to-bvh", str(out / "features.h5"), gaits[0].key,
                     "--out", str(tmp_path / "g.bvh")]) == 0
    from proxemo_sim.gait.bvh import load_bvh
    from proxemo_sim.gait.views import yup_to_zup

    np.testing.assert_allclose(load_bvh(tmp_path / "g.bvh").joints, yup_to_zup(gaits[0].joints), atol=1e-3)


def test_augmented_items_are_the_walker_seen_at_that_angle_and_distance():
    gaits = some_gaits(3)
    ds = AugmentedGaits(gaits)
    assert len(ds) == 3 * 72 * 4
    bones = [(p, c) for c, p in enumerate(PARENTS) if p >= 0]
    for index in (0, 5, 300, 577, len(ds) - 1, -1):
        item = ds[index]
        g, a, d = np.unravel_index(index % len(ds), (3, 72, 4))
        assert (item["gait_index"], item["angle"], item["distance"]) == (g, 5.0 * a, 1.0 + d)
        assert item["emotion"] == gaits[g].label and item["view_group"] == view_group(5.0 * a)
        assert item["target"] == 4 * item["emotion"] + item["view_group"]
        j = item["joints"].numpy()
        assert j.shape == (75, 16, 3) and j.dtype == np.float32
        root = j[:, ROOT]
        # Mean root on the optical axis at that distance; camera at the first frame's root height.
        np.testing.assert_allclose(root[:, [0, 2]].mean(axis=0), [0.0, item["distance"]], atol=1e-5)
        assert abs(root[0, 1]) < 1e-5 and np.all(j[:, JOINT_INDEX["head"], 1] > root[:, 1])
        # Camera frame (x right, y up, z forward) back to the world with the camera looking along +x.
        walk = root[-1] - root[0]
        seen = view_angle((walk[2], -walk[0]), (item["distance"], 0.0), (0.0, 0.0))
        assert min(abs(seen - item["angle"]), 360 - abs(seen - item["angle"])) < 1e-3
        # A rigid transform of the gait: bone lengths are kept.
        src = gaits[g].joints
        for p, c in bones:
            np.testing.assert_allclose(np.linalg.norm(j[:, c] - j[:, p], axis=-1),
                                       np.linalg.norm(src[:, c] - src[:, p], axis=-1), atol=1e-5)
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_augmented_batches_and_dataloader_match_items():
    ds = AugmentedGaits(some_gaits(2), angles_deg=(2.5, 92.5, 182.5), distances=(1.5, 3.5))
    idx = np.array([0, 7, 11, 3])
    batch = ds.batch(idx)
    for k, i in enumerate(idx):
        item = ds[int(i)]
        torch.testing.assert_close(batch["joints"][k], item["joints"])
        for key in ("emotion", "view_group", "target", "angle", "distance", "gait_index"):
            assert batch[key][k].item() == item[key]
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False)
    first = next(iter(loader))
    assert first["joints"].shape == (4, 75, 16, 3) and first["joints"].dtype == torch.float32
    torch.testing.assert_close(first["joints"], ds.batch(np.arange(4))["joints"])
    assert first["view_group"].tolist() == [0, 0, 1, 1]
    eight = AugmentedGaits(some_gaits(1), angles_deg=(0.0, 45.0, 100.0), n_view_groups=8)
    assert [eight[i]["view_group"] for i in (0, 4, 8)] == [0, 1, 2] and eight[11]["target"] == 2
    # Batches straight from a batch sampler (no per-item collation).
    sampler = torch.utils.data.BatchSampler(torch.utils.data.SequentialSampler(ds), 5, drop_last=False)
    batches = list(torch.utils.data.DataLoader(ds, sampler=sampler, batch_size=None))
    assert [len(b["joints"]) for b in batches] == [5, 5, 2]
    torch.testing.assert_close(batches[1]["joints"], ds.batch(np.arange(5, 10))["joints"])


def test_augmentation_is_lazy():
    gaits = some_gaits(8)
    ds = AugmentedGaits(gaits)
    stored = sum(v.nbytes for v in vars(ds).values() if isinstance(v, np.ndarray))
    one_copy = sum(g.joints.nbytes for g in gaits)
    assert len(ds) == 8 * 288 and stored < 3 * one_copy  # far from the 288 copies per gait


def test_windows_crop_resample_and_in_place_walking():
    short, long = straight_walk(30), straight_walk(200)
    ds = AugmentedGaits([Gait("s", short, 0), Gait("l", long, 1)], angles_deg=(0.0,), distances=(2.0,))
    assert ds[0]["joints"].shape == (75, 16, 3) and ds[1]["joints"].shape == (75, 16, 3)
    # Walking in place (no travel): the hips give the facing direction; at angle 0 the walker faces the
    # camera, so its left hip is on the image's right (+x).
    still = np.repeat(straight_walk(1, heading=1.0), 75, axis=0)
    item = AugmentedGaits([Gait("still", still, 3)], angles_deg=(0.0,), distances=(2.0,))[0]
    j = item["joints"].numpy()
    assert np.all(j[:, JOINT_INDEX["l_hip"], 0] > j[:, JOINT_INDEX["r_hip"], 0])
    with pytest.raises(ValueError, match="crop"):
        AugmentedGaits([Gait("s", short, 0)], crop="end")
    with pytest.raises(ValueError, match="distances"):
        AugmentedGaits([Gait("s", short, 0)], distances=(0.0,))


def test_split_by_gait():
    parts = split_by_gait(100, (0.8, 0.1, 0.1), rng=np.random.default_rng(0))
    assert [len(p) for p in parts] == [80, 10, 10]
    assert np.array_equal(np.sort(np.concatenate(parts)), np.arange(100))
    again = split_by_gait(100, (0.8, 0.1, 0.1), rng=np.random.default_rng(0))
    assert all(np.array_equal(a, b) for a, b in zip(parts, again, strict=True))
    groups = np.repeat(np.arange(20), 5)  # e.g. one walker in five gaits
    grouped = split_by_gait(100, (0.9, 0.1), rng=np.random.default_rng(1), groups=groups)
    assert [len(p) for p in grouped] == [90, 10]
    assert not set(groups[grouped[0]]) & set(groups[grouped[1]])
    with pytest.raises(ValueError, match="Generator"):
        split_by_gait(10)
    with pytest.raises(ValueError, match="sum to 1"):
        split_by_gait(10, (0.5, 0.2), rng=np.random.default_rng(0))


def test_cli_entry_point(tmp_path, monkeypatch, capsys):
    # Through proxemo_sim.cli.main (with only this module's commands registered): errors are one line.
    from proxemo_sim import cli

    monkeypatch.setattr(cli, "COMMAND_MODULES", ("proxemo_sim.cli.gait",))
    out = tmp_path / "ds"
    make = ["gaits", "make", "--per-emotion", "1", "--seed", "1"]
    assert cli.main([*make, "--out", str(out), "--frames", "5"]) == 0
    assert cli.main([*make, "--out", str(out)]) == 2
    assert "error:" in capsys.readouterr().err.splitlines()[-1]
    assert cli.main(["gaits", "make", "--per-emotion", "0", "--seed", "1", "--out", str(tmp_path / "x")]) == 2
    assert "per_emotion must be a positive integer" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_gaits_from_bvh_command(tmp_path):
    from proxemo_sim.gait.bvh import save_bvh
    from proxemo_sim.gait.views import yup_to_zup

    walk = yup_to_zup(straight_walk(100, speed=1.2, heading=0.5)).astype(np.float64)
    walk[:, :, 2] += 1.0
    save_bvh(tmp_path / "w.bvh", walk, 30.0)
    out = tmp_path / "real"
    assert run_make(["gaits", "from-bvh", str(tmp_path / "w.bvh"), "--emotion", "neutral", "--out", str(out),
                     "--window", "40", "--stride", "30", "--start-frame", "0"]) == 0
    gaits = load_emotion_gait(out / "features.h5")
    params = load_params(out)
    assert [g.key for g in gaits] == ["w_000", "w_001", "w_002"]
    for g in gaits:
        assert g.label == EMOTIONS.index("neutral") and g.joints.shape == (40, 16, 3)
        np.testing.assert_allclose(g.joints[0, ROOT], 0.0, atol=1e-6)
        assert params[g.key]["speed"] == pytest.approx(1.2, abs=0.01)
    np.testing.assert_allclose(gaits[1].joints[0] + (walk[30, ROOT] - walk[0, ROOT])[[1, 2, 0]],
                               gaits[0].joints[30], atol=1e-4)
    with pytest.raises(ValueError, match="--emotion"):
        run_make(["gaits", "from-bvh", str(tmp_path / "w.bvh"), "--emotion", "calm", "--out", str(out)])


def test_speed_matched_gaits_carry_no_speed_cue_and_ablated_cues_turn_neutral():
    from proxemo_sim.gait.dataset import synthesize_gaits

    def speeds(params, emotion):
        return np.array([p["speed"] for p in params.values() if p["emotion"] == emotion])

    _, ordinary = synthesize_gaits(60, seed=3, n_frames=10)
    _, matched = synthesize_gaits(60, seed=3, n_frames=10, speed_matched=True)
    assert speeds(ordinary, "angry").mean() - speeds(ordinary, "sad").mean() > 0.3
    means = [speeds(matched, e).mean() for e in ("happy", "sad", "angry", "neutral")]
    assert max(means) - min(means) < 0.12  # 60 walkers each: a standard error of about 0.03 m/s
    assert all(p["speed_matched"] for p in matched.values())
    # Ablating the trunk's lean: sad walkers lean as neutral ones do, and every other cue is the same draw.
    _, ablated = synthesize_gaits(60, seed=3, n_frames=10, neutral_cues=("trunk_pitch",))
    sad = [k for k, p in ordinary.items() if p["emotion"] == "sad"]
    lean = np.array([ablated[k]["trunk_pitch"] - ordinary[k]["trunk_pitch"] for k in sad])
    assert lean.mean() < -2.0  # the sad lean (+4 degrees) is gone
    assert all(ablated[k]["head_pitch"] == ordinary[k]["head_pitch"] for k in ordinary)
    # A share speed-matches that share of each emotion's gaits, the last ones; the others are the ordinary ones.
    gaits, partial = synthesize_gaits(10, seed=3, n_frames=10, speed_matched=0.7)
    assert sum(p["speed_matched"] for p in partial.values()) == 28
    plain, _ = synthesize_gaits(3, seed=3, n_frames=10)
    assert all(np.array_equal(a.joints, b.joints) for a, b in zip(plain, gaits[:12], strict=True))
    with pytest.raises(ValueError, match="unknown cues"):
        synthesize_gaits(1, seed=3, n_frames=10, neutral_cues=("swagger",))
