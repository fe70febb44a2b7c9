"""Model cards are written from measured figures: every table comes from the evaluation JSON files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from proxemo_sim.gait.dataset import synthesize_gaits, write_emotion_gait
from proxemo_sim.proxemo.config import TrainConfig
from proxemo_sim.proxemo.evaluate import evaluate, write_report
from proxemo_sim.proxemo.model_card import write_card
from proxemo_sim.proxemo.train import train


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    root = tmp_path_factory.mktemp("card")
    gaits, params = synthesize_gaits(3, seed=11, n_frames=90)
    write_emotion_gait(root / "gaits", gaits, params)
    cfg = TrainConfig(model="fast", data=str(root / "gaits"), out=str(root / "fast"), epochs=1, samples_per_epoch=32,
                      split=(0.5, 0.25, 0.25), train_angles=[0.0, 90.0], test_angles=[45.0], train_distances=[2.0],
                      test_distances=[3.0], val_samples=8, lr=0.002)
    train(cfg, progress=False)
    figures, _ = evaluate(root / "fast", root / "gaits", progress=False)
    write_report(figures, root / "offline.json")
    return root


def test_the_card_holds_the_measured_figures(model):
    rate = {"accuracy": 0.625, "ci95": [0.5, 0.74], "n": 40}
    row = {"emotion": rate, "emotion_track": rate, "view_group": rate, "by_distance": {"2-4 m": {
        "emotion": rate, "emotion_track": rate, "view_group": rate}}, "by_view_group": {}}
    loop = {"env": "proxemo_sim/SocialNav-v2", "episodes": 2, "seed": 100, "policy": "stand", "num_pedestrians": 10,
            "classifiers": {"mine": {"camera": row}}}
    (model / "loop.json").write_text(json.dumps(loop))
    card = write_card(model / "fast", "fast", [("Held-out", str(model / "offline.json"))], str(model / "loop.json"),
                      "bash scripts/reproduce_proxemo.sh", classifier="mine",
                      walks={"views": 4, "emotions": {"neutral": 3, "sad": 1}, "view_group_right": 4})
    text = card.read_text()
    offline = json.loads((model / "offline.json").read_text())
    assert f"| emotion accuracy | {100 * offline['emotion_accuracy']:.1f} |" in text
    assert offline["data_sha256"] in text
    assert "| camera | 40 | 62.5 [50.0, 74.0] | 62.5 [50.0, 74.0] | 62.5 [50.0, 74.0] |" in text
    assert "read neutral in 3 of 4" in text and "bash scripts/reproduce_proxemo.sh" in text
    assert np.isfinite(offline["emotion_accuracy"])
    with pytest.raises(ValueError, match="hold no classifier 'other'"):
        write_card(model / "fast", "fast", [], str(model / "loop.json"), "x", classifier="other")
