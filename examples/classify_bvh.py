"""Classify the emotion of a walk in a BVH file with the shipped ProxEmo model.

    .venv/bin/python examples/classify_bvh.py --path /work/shared/data/mocap/cmu_02_01.bvh
    .venv/bin/python examples/classify_bvh.py --smoke     # writes a generated sad walk as BVH, classifies it

The walk is seen by a virtual camera at ``camera_yaw`` degrees from the walker's heading and
``camera_distance`` metres, in sliding windows; the result has each window's emotion and the
mean over windows, as ``proxemo-sim classify`` prints it.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from _args import parse


@dataclass
class Args:
    """Classify the emotion of a walk in a BVH file."""

    path: Path | None = None
    """BVH file to classify (required unless --smoke)"""
    model: str = "lstm_v1"
    """shipped model name (lstm_v1, lstm, fast, full) or a train-proxemo folder; lstm_v1 reads real walks best"""
    camera_yaw: float = 0.0
    """degrees from the walker's heading, counter-clockwise (0: seen from the front)"""
    camera_distance: float = 3.0
    """metres from camera to walker"""
    stride: int = 10
    """frames between window starts"""
    emotion: str = "sad"
    """emotion of the generated walk in --smoke mode"""
    seed: int = 0
    """seed of the generated walk in --smoke mode"""
    json: bool = False
    """print the full result as JSON"""
    smoke: bool = False
    """generate a 5 s walk, save it with save_bvh into a temporary folder and classify that file"""


def generated_walk(path: Path, emotion: str, seed: int) -> Path:
    """A 5 s walk of ``emotion`` from the gait generator, written as BVH."""
    import numpy as np

    from proxemo_sim.gait.bvh import save_bvh
    from proxemo_sim.gait.generator import sample_gait_params, walk
    from proxemo_sim.gait.skeleton import sample_body

    rng = np.random.default_rng(seed)
    body = sample_body(rng)
    params = sample_gait_params(emotion, rng, body)
    save_bvh(path, walk(body, params, n_frames=150, fps=30.0, rng=rng), fps=30.0)
    return path


def main(args: Args) -> dict:
    from proxemo_sim.proxemo.classifier import load_classifier
    from proxemo_sim.proxemo.classify import classify_walk, load_walk

    with tempfile.TemporaryDirectory() as tmp:
        if args.smoke:
            path = generated_walk(Path(tmp) / f"generated_{args.emotion}.bvh", args.emotion, args.seed)
        elif args.path is None:
            raise SystemExit("--path: give a BVH file (or use --smoke)")
        else:
            path = args.path
        walk = load_walk(path)
        classifier = load_classifier(args.model)
        result = classify_walk(classifier, walk, args.camera_yaw, args.camera_distance, args.stride)
    if args.json:
        print(json.dumps(result))
    else:
        probs = ", ".join(f"{k} {v:.2f}" for k, v in result["emotion_probs"].items())
        print(f"{path.name}: {result['emotion']} ({probs}); view group {result['view_group']}; "
              f"{len(result['windows'])} windows of {classifier.window} frames, model {classifier.name}")
    return result


if __name__ == "__main__":
    main(parse(Args))
