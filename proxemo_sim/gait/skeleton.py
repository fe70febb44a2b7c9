"""The 16-joint skeleton shared by the gait generator, the datasets, the camera and ProxEmo.

Joint order and parents are fixed (REFERENCE section 3, the Emotion-Gait layout). Inside the
simulator joints are in metres with z up; the Emotion-Gait files use y up (see ``gait.dataset``).
"""

from __future__ import annotations

EMOTIONS: tuple[str, ...] = ("happy", "sad", "angry", "neutral")
"""Canonical emotion order: the order of the paper's comfort constants. Label i means EMOTIONS[i]."""

JOINT_NAMES: tuple[str, ...] = (
    "root", "spine", "neck", "head",
    "l_shoulder", "l_elbow", "l_hand",
    "r_shoulder", "r_elbow", "r_hand",
    "l_hip", "l_knee", "l_foot",
    "r_hip", "r_knee", "r_foot",
)
PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 2, 4, 5, 2, 7, 8, 0, 10, 11, 0, 13, 14)
N_JOINTS = len(JOINT_NAMES)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

BONES: tuple[tuple[int, int], ...] = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)
"""(parent, child) joint index pairs, 15 bones, in child order."""
