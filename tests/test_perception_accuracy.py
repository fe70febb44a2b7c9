"""In-the-loop accuracy of the classifier (proxemo-sim eval-perception) and the windows it harvests."""

from __future__ import annotations

import json

import numpy as np
import pytest

from proxemo_sim.eval.perception_accuracy import camera_variants, collect, format_table, summarise

ENV = "proxemo_sim/SocialNav-v2"


@pytest.fixture(scope="module")
def records():
    return collect(ENV, 1, seed=100, classifiers=("fast",), variants=("perfect", "camera", "camera_raw_frame"),
                   max_steps=80, env_kwargs={"num_pedestrians": 6})


def test_every_variant_sees_the_same_walkers_and_reports_intervals(records):
    summary = summarise(records)
    rows = summary["fast"]
    assert set(rows) == {"perfect", "camera", "camera_raw_frame"}
    perfect, camera = rows["perfect"], rows["camera"]
    # The perfect camera has no field of view, range or misses: it classifies at least as many windows.
    assert perfect["emotion"]["n"] >= camera["emotion"]["n"] > 0
    assert perfect["mean_missing"] <= camera["mean_missing"]
    for r in rows.values():
        for rate in (r["emotion"], r["view_group"]):
            low, high = rate["ci95"]
            assert 0 <= low <= rate["accuracy"] <= high <= 1
        assert sum(b["emotion"]["n"] for b in r["by_distance"].values()) == r["emotion"]["n"]
        assert sum(b["emotion"]["n"] for b in r["by_view_group"].values()) == r["emotion"]["n"]
        assert np.asarray(r["emotion_confusion"]).sum() == r["emotion"]["n"]
    assert "perfect" in format_table(summary)


def test_truth_is_the_tracked_person(records):
    a = records.arrays()
    assert set(np.unique(a["true_emotion"])) <= {0, 1, 2, 3}
    assert set(np.unique(a["true_view"])) <= {0, 1, 2, 3}
    assert (a["distance"] > 0).all() and (a["distance"] < 20).all()


def test_collection_is_deterministic():
    kwargs = dict(classifiers=("fast",), variants=("camera",), max_steps=30, env_kwargs={"num_pedestrians": 3})
    a, b = collect(ENV, 1, seed=7, **kwargs).arrays(), collect(ENV, 1, seed=7, **kwargs).arrays()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_a_variant_sees_the_same_noise_whichever_others_run(records):
    alone = collect(ENV, 1, seed=100, classifiers=("fast",), variants=("camera",), max_steps=80,
                    env_kwargs={"num_pedestrians": 6}).arrays()
    together = records.arrays()
    m = together["variant"] == "camera"
    for key in ("true_emotion", "pred_emotion", "pred_view", "motion_view", "track_emotion", "missing"):
        np.testing.assert_array_equal(alone[key], together[key][m])


def test_intervals_over_episodes_are_wider_than_over_windows():
    from proxemo_sim.eval.perception_accuracy import _rate

    # Two episodes, one all right and one all wrong: the windows look precise, the episodes do not.
    hits = np.array([True] * 50 + [False] * 50)
    rate = _rate(hits, np.repeat([0, 1], 50))
    (wl, wh), (el, eh) = rate["ci95"], rate["ci95_episodes"]
    assert wl > 0.35 and wh < 0.65 and el == 0.0 and eh == 1.0
    assert np.isnan(_rate(hits, np.zeros(100, int))["ci95_episodes"]).all()  # one episode: no interval


def test_variants_add_one_imperfection_each():
    table = camera_variants()
    perfect = table["perfect"][0]
    assert perfect.pixel_noise == perfect.subpixel_rms == perfect.joint_dropout == 0
    assert not perfect.occlusion and not perfect.view_limits
    assert table["occlusion"][0].occlusion and table["depth_noise"][0].subpixel_rms > 0
    assert table["camera"][0] == type(perfect)()  # the environment's camera


def test_cli_writes_figures_and_refuses_bad_input(tmp_path, capsys):
    from proxemo_sim.cli import main
    from proxemo_sim.gait.dataset import synthesize_gaits, write_emotion_gait

    gaits, params = synthesize_gaits(2, seed=3, n_frames=80)
    write_emotion_gait(tmp_path / "gaits", gaits, params)
    out = tmp_path / "loop.json"
    assert main(["eval-perception", "--env", ENV, "--episodes", "1", "--max-steps", "20", "--num-pedestrians", "3",
                 "--classifier", "fast", "--variants", "camera", "--offline-data", str(tmp_path / "gaits"),
                 "--json", str(out), "--no-progress"]) == 0
    result = json.loads(out.read_text())
    assert result["env"] == ENV and "camera" in result["classifiers"]["fast"]
    assert 0 <= result["offline"]["fast"]["emotion_accuracy"] <= 1
    text = capsys.readouterr().out
    assert "emotion % [95% CI]" in text and "offline, on" in text
    assert main(["eval-perception", "--variants", "blurry", "--episodes", "1", "--no-progress"]) == 2
    assert "unknown camera variant" in capsys.readouterr().err


def test_harvest_writes_training_windows(tmp_path, monkeypatch):
    from proxemo_sim.cli import main
    from proxemo_sim.eval import perception_accuracy
    from proxemo_sim.proxemo.train import read_loop_windows

    asked = []

    def small(episodes, seed, progress=False, version=None):
        asked.append(version)
        data = perception_accuracy.harvest_many([ENV], episodes, seed, policies=("stand",), num_pedestrians=3)
        return {k: v for k, v in data.items()}

    monkeypatch.setattr(perception_accuracy, "harvest_training_mix", small)
    out = tmp_path / "w.npz"
    assert main(["harvest-windows", "--episodes", "1", "--seed", "3", "--out", str(out), "--no-progress"]) == 0
    loop = read_loop_windows(out)
    assert loop["windows"].shape[1:] == (75, 16, 3) and len(loop["emotion"]) == len(loop["windows"]) > 0
    assert main(["harvest-windows", "--episodes", "1", "--out", str(tmp_path / "w.txt")]) == 2
    assert main(["harvest-windows", "--episodes", "1", "--version", "v2", "--out", str(out), "--no-progress"]) == 0
    assert asked == [None, "v2"]
    assert main(["harvest-windows", "--episodes", "1", "--version", "v9", "--out", str(out)]) == 2  # named
