"""How much of a classifier's reading of the real CMU walks is the skeleton's convention (docs/gaits.md).

    .venv/bin/python scripts/skeleton_conventions.py [MODEL ...]      (default: lstm lstm_v2 lstm_v1 fast)

Prints, for the five walks of shared/data/mocap/:

1. each bone's mean length over the leg length, theirs against 300 of our bodies (mean +- sd): where the two
   BVH conventions (the CMU "MB" files and the daz conversions) put the spine, neck, head, hip and shoulder
   joints differs from our skeleton by more than people differ;
2. per model, the walks' readings from camera yaws 0, 90, 180 and 270 deg (as ``classify`` and the model cards
   read them), as recorded and with each walk's neck -> head bone turned about the walker's left-right axis so
   that its mean head inclination is our neutral walkers' mean (``HEAD_TARGET_DEG``).

About a minute on one core.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from proxemo_sim.gait.compare import MOCAP_DIR, bone_proportions, gait_metrics, walking_direction
from proxemo_sim.gait.skeleton import BONES, JOINT_INDEX, JOINT_NAMES, sample_body, standing_pose
from proxemo_sim.proxemo.classifier import load_classifier
from proxemo_sim.proxemo.classify import Walk, classify_walk, load_walk

HEAD_TARGET_DEG = 3.8  # our 30 neutral walkers' mean head inclination (docs/gaits.md, "Our neutral gait")
YAWS = (0.0, 90.0, 180.0, 270.0)


def turn_head(joints: np.ndarray, degrees: float) -> np.ndarray:
    """The walk with its neck -> head bone turned forward (down) by ``degrees`` about the left-right axis."""
    direction = walking_direction(joints)
    axis = np.array([-direction[1], direction[0], 0.0])  # the walker's left
    rotation = Rotation.from_rotvec(math.radians(degrees) * axis / np.linalg.norm(axis)).as_matrix()
    out = joints.copy()
    neck, head = JOINT_INDEX["neck"], JOINT_INDEX["head"]
    out[:, head] = joints[:, neck] + (joints[:, head] - joints[:, neck]) @ rotation.T
    return out


def readings(classifier, walk: Walk) -> list[str] | None:
    try:
        return [classify_walk(classifier, walk, camera_yaw_deg=yaw)["emotion"] for yaw in YAWS]
    except ValueError:  # shorter than one window
        return None


def main(models: list[str]) -> None:
    files = sorted(Path(MOCAP_DIR).glob("*.bvh"))
    if not files:
        raise SystemExit(f"no BVH walks in {MOCAP_DIR}")
    walks = {f.stem: load_walk(f) for f in files}
    rng = np.random.default_rng(0)
    ours = np.array([bone_proportions(standing_pose(sample_body(rng))[None]) for _ in range(300)])
    theirs = {name: bone_proportions(w.joints) for name, w in walks.items()}
    print("bone / leg length       " + " ".join(f"{n[:13]:>13}" for n in walks) + "   ours (300 bodies)")
    for i, (p, c) in enumerate(BONES):
        print(f"{JOINT_NAMES[p] + ' -> ' + JOINT_NAMES[c]:<24}" + " ".join(f"{theirs[n][i]:13.3f}" for n in walks)
              + f"   {ours[:, i].mean():.3f} +- {ours[:, i].std():.3f}")
    heads = {n: gait_metrics(w.joints, w.fps)["head_inclination"] for n, w in walks.items()}
    print("head inclination (deg)  " + " ".join(f"{heads[n]:13.1f}" for n in walks) + f"   {HEAD_TARGET_DEG}")
    for model in models:
        classifier = load_classifier(model)
        for label, turn in (("as recorded", False), ("head turned to ours", True)):
            counts: dict[str, int] = {}
            per_walk = []
            for name, walk in walks.items():
                if turn:
                    walk = Walk(turn_head(walk.joints, HEAD_TARGET_DEG - heads[name]), walk.fps, walk.source)
                read = readings(classifier, walk)
                if read is None:
                    continue
                for emotion in read:
                    counts[emotion] = counts.get(emotion, 0) + 1
                per_walk.append(f"{name}: {' '.join(e[:3] for e in read)}")
            views = sum(counts.values())
            neutral = counts.get("neutral", 0)
            print(f"{model:>12} {label:<20} neutral {neutral:2d} of {views}  |  " + "; ".join(per_walk))


if __name__ == "__main__":
    main(sys.argv[1:] or ["lstm", "lstm_v2", "lstm_v1", "fast"])
