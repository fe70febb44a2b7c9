"""Training, resumption, the gait-identity split and evaluation on a tiny synthetic dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from proxemo_sim.gait.dataset import synthesize_gaits, write_emotion_gait
from proxemo_sim.proxemo import load_classifier
from proxemo_sim.proxemo.config import TrainConfig
from proxemo_sim.proxemo.evaluate import evaluate, write_report
from proxemo_sim.proxemo.train import train

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("gaits")
    gaits, params = synthesize_gaits(3, seed=11, n_frames=90)
    write_emotion_gait(out, gaits, params)
    return out


def _cfg(data_dir, out, model="fast", epochs=2, **kw) -> TrainConfig:
    settings = dict(model=model, data=str(data_dir), out=str(out), epochs=epochs, samples_per_epoch=48,
                    batch_size=16, split=(0.5, 0.25, 0.25), train_angles=[0.0, 90.0, 180.0, 270.0],
                    test_angles=[45.0, 135.0], train_distances=[2.0], test_distances=[3.0],
                    val_samples=16, checkpoint_every=2, lr=0.002)
    return TrainConfig(**(settings | kw))


def test_train_writes_model_folder_and_split(data_dir, tmp_path):
    out = tmp_path / "fast"
    config = train(_cfg(data_dir, out), progress=False)
    for name in ("model.safetensors", "config.json", "checkpoint.safetensors", "split.json"):
        assert (out / name).is_file()
    # 6 training gaits x 4 angles x 1 distance = 24 views per epoch (fewer than samples_per_epoch).
    assert config["n_train_views"] == 24 and config["steps_per_epoch"] == 2
    assert config["stopped"] == "done" and config["global_step"] == 4 and config["samples_seen"] == 48
    assert config["versions"]["torch"] == torch.__version__
    assert "git_revision" in config and config["seeds"]["split"] == 0
    assert config["train"]["lr"] == 0.002 and config["train"]["beta1"] == 0.9
    split = json.loads((out / "split.json").read_text())
    assert not set(split["train"]) & set(split["test"]) and not set(split["train"]) & set(split["val"])
    assert len(split["train"]) + len(split["val"]) + len(split["test"]) == 12

    clf = load_classifier(out)
    assert clf.name == "fast"
    probs = clf.predict_proba(np.random.default_rng(0).normal(size=(3, 75, 16, 3)))
    assert probs.shape == (3, 4, 4)
    np.testing.assert_allclose(probs.reshape(3, -1).sum(axis=1), 1.0)


def test_resume_is_bit_identical_to_an_uninterrupted_run(data_dir, tmp_path):
    train(_cfg(data_dir, tmp_path / "straight"), progress=False)
    train(_cfg(data_dir, tmp_path / "split", epochs=1), progress=False)
    with pytest.raises(ValueError, match="--resume"):
        train(_cfg(data_dir, tmp_path / "split", epochs=2), progress=False)
    train(_cfg(data_dir, tmp_path / "split", epochs=2), resume=True, progress=False)
    a = load_file(str(tmp_path / "straight" / "model.safetensors"))
    b = load_file(str(tmp_path / "split" / "model.safetensors"))
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    with pytest.raises(ValueError, match="differ"):
        train(_cfg(data_dir, tmp_path / "split", epochs=3, seed=5), resume=True, progress=False)


def test_lstm_trains_and_evaluation_reports(data_dir, tmp_path):
    out = tmp_path / "lstm"
    train(_cfg(data_dir, out, model="lstm", epochs=1), progress=False)
    figures, pred = evaluate(out, data_dir, progress=False)
    assert figures["n_samples"] == len(pred["probs"]) == 3 * 2 * 1  # 3 test gaits x 2 angles x 1 distance
    assert set(figures["angles"]) == {45.0, 135.0}
    for key in ("mean_accuracy", "mean_f1", "emotion_accuracy", "view_group_accuracy", "single_view_accuracy"):
        assert key in figures
    assert list(figures["per_distance"]) == ["3"]
    write_report(figures, tmp_path / "eval.json")
    assert (tmp_path / "eval.png").stat().st_size > 1000
    assert json.loads((tmp_path / "eval.json").read_text())["model"] == "lstm"


def test_config_rejects_shared_views_and_bad_values(data_dir, tmp_path):
    with pytest.raises(ValueError, match="absent from training"):
        train(_cfg(data_dir, tmp_path / "x", train_angles=[0.0, 45.0]), progress=False)
    with pytest.raises(ValueError, match="model"):
        train(_cfg(data_dir, tmp_path / "x", model="cnn"), progress=False)
    with pytest.raises(FileNotFoundError):
        train(_cfg(tmp_path / "nowhere", tmp_path / "x"), progress=False)


def test_fast_model_on_root_relative_input_round_trips(data_dir, tmp_path):
    out = tmp_path / "fast_rr"
    train(_cfg(data_dir, out, epochs=1, input="root_relative"), progress=False)
    config = json.loads((out / "config.json").read_text())
    assert config["input"] == "root_relative"
    clf = load_classifier(out)
    assert clf.input == "root_relative"
    joints = np.random.default_rng(0).normal(size=(2, 75, 16, 3))
    probs = clf.predict_proba(joints)
    assert probs.shape == (2, 4, 4) and np.allclose(probs.reshape(2, -1).sum(axis=1), 1.0)
    # The input is part of what the weights mean: the same weights read as min-max give other answers.
    config["input"] = "minmax"
    (out / "config.json").write_text(json.dumps(config))
    assert not np.allclose(load_classifier(out).predict_proba(joints), probs)
    config["input"] = "sideways"
    (out / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="input"):
        load_classifier(out)
    with pytest.raises(ValueError, match="input"):
        _cfg(data_dir, tmp_path / "x", model="full", input="root_relative").validate()


def test_precision_is_detected_recorded_and_bf16_trains(data_dir, tmp_path):
    from proxemo_sim.proxemo.train import bf16_native

    auto = train(_cfg(data_dir, tmp_path / "auto", epochs=1), progress=False)
    assert auto["precision"] == ("bf16" if bf16_native() else "fp32")
    # bf16 autocast runs anywhere (emulated without native support): the loss stays finite and it learns.
    forced = train(_cfg(data_dir, tmp_path / "bf16", epochs=1, precision="bf16"), progress=False)
    assert forced["precision"] == "bf16" and np.isfinite(forced["history"][-1]["train_loss"])
    with pytest.raises(ValueError, match="precision"):
        _cfg(data_dir, tmp_path / "x", precision="fp16").validate()


def test_a_run_starts_from_another_models_weights(data_dir, tmp_path):
    first = tmp_path / "first"
    train(_cfg(data_dir, first, epochs=1), progress=False)
    second = tmp_path / "second"
    config = train(_cfg(data_dir, second, epochs=1, lr=1e-12, init_from=str(first)), progress=False)
    assert config["device"] == "cpu" and config["train"]["init_from"] == str(first)
    # With a vanishing learning rate the weights stay the first run's (only BatchNorm statistics move).
    a, b = load_classifier(first).model.state_dict(), load_classifier(second).model.state_dict()
    for key in a:
        if "running" not in key and "num_batches" not in key:
            torch.testing.assert_close(a[key], b[key], rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="differ"):
        train(_cfg(data_dir, tmp_path / "third", epochs=1, model="lstm", init_from=str(first)), progress=False)
    with pytest.raises(ValueError, match="not a model folder"):
        _cfg(data_dir, tmp_path / "x", init_from=str(tmp_path / "nowhere")).validate()


def test_evaluation_and_training_validation_agree_on_the_same_views(data_dir, tmp_path):
    """eval-proxemo on the val split gives the figures that training's validation logged (all val views)."""
    out = tmp_path / "agree"
    config = train(_cfg(data_dir, out, val_samples=10_000), progress=False)
    logged = config["history"][-1]
    figures, _ = evaluate(out, data_dir, split="val", progress=False)
    assert figures["n_samples"] == 3 * 2  # 3 val gaits x 2 test angles x 1 test distance
    assert logged["val_emotion_accuracy"] == round(figures["emotion_accuracy"], 4)
    assert logged["val_view_group_accuracy"] == round(figures["view_group_accuracy"], 4)
    assert logged["val_mean_accuracy"] == round(figures["mean_accuracy"], 4)
    assert figures["data_sha256"] == figures["trained_on_sha256"] == config["data_sha256"]


def _loop_file(path, n=40, seed=0):
    rng = np.random.default_rng(seed)
    gaits, _ = synthesize_gaits(1, seed=seed + 3, n_frames=75)
    joints = np.stack([g.joints for g in gaits])[rng.integers(len(gaits), size=n)].astype(np.float32)
    joints[:, :, 5] = np.nan  # a joint the camera never saw in these windows
    np.savez(path, windows=joints.astype(np.float16), emotion=rng.integers(4, size=n),
             view_group=rng.integers(4, size=n))
    return path


def test_training_mixes_loop_windows_and_camera_augmentation(data_dir, tmp_path):
    loop = _loop_file(tmp_path / "loop.npz")
    augment = {**TrainConfig().augment_config, "camera_noise": True, "dropout_max": 0.1, "occlusion_prob": 0.5}
    config = train(_cfg(data_dir, tmp_path / "mixed", loop_data=str(loop), loop_val_data=str(loop), loop_share=0.5,
                        augment_config=augment, input="window_relative"), progress=False)
    # 24 views an epoch, half of each batch from the loop windows: the batches keep their size.
    assert config["samples_seen"] == 2 * 24 and config["input"] == "window_relative"
    entry = config["history"][-1]
    assert 0 <= entry["val_loop_emotion_accuracy"] <= 1 and 0 <= entry["val_loop_view_group_accuracy"] <= 1
    assert load_classifier(tmp_path / "mixed").input == "window_relative"


def test_a_malformed_loop_file_is_refused(data_dir, tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, windows=np.zeros((3, 75, 16, 2)), emotion=np.zeros(3, int), view_group=np.zeros(3, int))
    with pytest.raises(ValueError, match="expected windows"):
        train(_cfg(data_dir, tmp_path / "x", loop_data=str(bad)), progress=False)
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="not a loop-window file"):
        train(_cfg(data_dir, tmp_path / "y", loop_data=str(tmp_path / "text.npz")), progress=False)


def test_camera_imperfections_follow_the_camera_model():
    from proxemo_sim.proxemo.augment import camera_imperfections
    from proxemo_sim.proxemo.config import AugmentConfig

    gaits, _ = synthesize_gaits(2, seed=5, n_frames=75)
    clean = torch.as_tensor(np.stack([g.joints for g in gaits]), dtype=torch.float32)
    gen = torch.Generator().manual_seed(0)
    noisy = camera_imperfections(clean, gen, AugmentConfig(camera_noise=True))
    assert torch.isfinite(noisy).all()
    err = (noisy - clean).abs()
    assert err[..., 2].mean() > err[..., 0].mean()  # stereo depth error dominates the keypoint error
    assert 0.002 < float(err.mean()) < 0.2
    missing = camera_imperfections(clean, gen, AugmentConfig(dropout_max=0.2, occlusion_prob=1.0))
    share = float(torch.isnan(missing[..., 0]).float().mean())
    assert 0.02 < share < 0.7
    assert torch.equal(camera_imperfections(clean, gen, AugmentConfig()), clean)  # all off: unchanged


def test_the_gpu_training_script_runs_on_the_cpu_on_a_tiny_budget(tmp_path):
    """scripts/train_full_gpu.sh end to end (data, training from the shipped weights, evaluation, card), on
    whatever device is here, for about a second of training."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "NAME": "full", "OUT": str(tmp_path / "out"), "DATA": str(tmp_path / "data"),
           "PER_EMOTION": "3", "BATCH": "2", "EVAL_SAMPLES": "4", "LOOP": str(tmp_path / "none.npz"),
           "PROXEMO_SIM": str(bin_dir / "proxemo-sim"), "PYTHON": sys.executable}
    run = subprocess.run(["bash", str(root / "scripts" / "train_full_gpu.sh"), "0.01"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    config = json.loads((tmp_path / "out" / "config.json").read_text())
    assert config["model"] == "full" and config["global_step"] >= 1 and config["stopped"] == "time_limit"
    assert config["train"]["init_from"].endswith("policies/proxemo/full")
    card = (tmp_path / "out" / "MODEL_CARD.md").read_text()
    assert "scripts/train_full_gpu.sh" in card and "emotion accuracy" in card
    load_classifier(tmp_path / "out")


def test_convention_shift_moves_only_its_joints_and_keeps_the_motion():
    from proxemo_sim.gait.skeleton import JOINT_INDEX as J
    from proxemo_sim.proxemo.augment import CONVENTION_RANGES, shift_conventions

    gaits, _ = synthesize_gaits(2, seed=5, n_frames=75)
    clean = torch.as_tensor(np.stack([g.joints for g in gaits]), dtype=torch.float64)
    assert torch.equal(shift_conventions(clean, torch.Generator().manual_seed(0), 0.0), clean)  # amount 0: as is
    shifted = shift_conventions(clean, torch.Generator().manual_seed(0), 1.0)
    moved = {"spine", "neck", "head", "l_hip", "r_hip", "l_shoulder", "r_shoulder"}
    for name, j in J.items():
        assert torch.equal(shifted[:, :, j], clean[:, :, j]) == (name not in moved), name
    # Each placement is one constant per window: the hips stay on the root's line to the old hip joint, at a
    # ratio inside the range, the same in every frame.
    root, hip = clean[:, :, J["root"]], clean[:, :, J["l_hip"]]
    ratio = (shifted[:, :, J["l_hip"]] - root).norm(dim=-1) / (hip - root).norm(dim=-1)
    lo, hi = CONVENTION_RANGES["hip_width"]
    assert torch.allclose(ratio, ratio[:, :1].expand_as(ratio)) and ((ratio >= lo) & (ratio <= hi)).all()
    # The head's bone is scaled and turned about the shoulder axis: its length ratio is constant too.
    bone_ratio = (shifted[:, :, J["head"]] - shifted[:, :, J["neck"]]).norm(dim=-1) / \
        (clean[:, :, J["head"]] - clean[:, :, J["neck"]]).norm(dim=-1)
    assert torch.allclose(bone_ratio, bone_ratio[:, :1].expand_as(bone_ratio))
    with pytest.raises(ValueError, match="from 0 to 2"):
        shift_conventions(clean, torch.Generator(), 3.0)


def test_training_with_convention_augmentation_and_resuming_an_older_run(data_dir, tmp_path):
    augment = {**TrainConfig().augment_config, "convention": 1.0}
    config = train(_cfg(data_dir, tmp_path / "conv", model="lstm", augment_config=augment), progress=False)
    assert config["train"]["augment_config"]["convention"] == 1.0
    train(_cfg(data_dir, tmp_path / "plain", model="lstm"), progress=False)
    a = load_file(str(tmp_path / "conv" / "model.safetensors"))
    b = load_file(str(tmp_path / "plain" / "model.safetensors"))
    assert any(not torch.equal(a[k], b[k]) for k in a)  # the augmentation changed what was learnt
    # A run written before the setting existed (no "convention" in its augment_config) still resumes.
    state_path = tmp_path / "plain" / "checkpoint.json"
    state = json.loads(state_path.read_text())
    del state["config"]["augment_config"]["convention"]
    state_path.write_text(json.dumps(state))
    train(_cfg(data_dir, tmp_path / "plain", model="lstm", epochs=3), resume=True, progress=False)
