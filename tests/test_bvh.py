"""BVH import (channel orders, retargeting, units, resampling, errors), export round trip, CMU files."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proxemo_sim.gait.bvh import BvhError, auto_mapping, load_bvh, save_bvh
from proxemo_sim.gait.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS

MOCAP = Path("/work/shared/data/mocap")

# A CMU-like skeleton, y up, facing +z, left = +x, in centimetres: name, parent, offset.
CMU_TREE = [
    ("Hips", None, (0, 0, 0)),
    ("Spine", "Hips", (0, 10, 0)), ("Spine1", "Spine", (0, 15, 0)), ("Neck1", "Spine1", (0, 25, 0)),
    ("Head", "Neck1", (0, 10, 2)),
    ("LeftShoulder", "Spine1", (3, 20, 0)), ("LeftArm", "LeftShoulder", (14, 0, 0)),
    ("LeftForeArm", "LeftArm", (0, -28, 0)), ("LeftHand", "LeftForeArm", (0, -24, 0)),
    ("RightShoulder", "Spine1", (-3, 20, 0)), ("RightArm", "RightShoulder", (-14, 0, 0)),
    ("RightForeArm", "RightArm", (0, -28, 0)), ("RightHand", "RightForeArm", (0, -24, 0)),
    ("LeftUpLeg", "Hips", (9, -6, 0)), ("LeftLeg", "LeftUpLeg", (0, -42, 0)),
    ("LeftFoot", "LeftLeg", (0, -41, 0)),
    ("RightUpLeg", "Hips", (-9, -6, 0)), ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -41, 0)),
]
LEAVES = {"Head", "LeftHand", "RightHand", "LeftFoot", "RightFoot"}


def bvh_text(tree, channels, motion, frame_time=1 / 120, newline="\n", leaves=LEAVES):
    """A BVH file for tree; channels: name -> channel list; motion (T, n_channels) in hierarchy order."""
    children = {name: [c for c, p, _ in tree if p == name] for name, _, _ in tree}
    offsets = {name: off for name, _, off in tree}
    lines = ["HIERARCHY"]

    def write(name, depth):
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {' '.join(str(float(v)) for v in offsets[name])}")
        lines.append(f"{pad}\tCHANNELS {len(channels[name])} {' '.join(channels[name])}")
        for c in children[name]:
            write(c, depth + 1)
        if name in leaves:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET 0 -5 3", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    write(tree[0][0], 0)
    lines += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {frame_time:.7f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    return newline.join(lines) + newline


def hierarchy_order(tree):
    children = {name: [c for c, p, _ in tree if p == name] for name, _, _ in tree}
    order = []

    def visit(n):
        order.append(n)
        for c in children[n]:
            visit(c)

    visit(tree[0][0])
    return order


def random_motion(rng, n_frames, n_joints):
    """Root path (T, 3) in cm walking along +z and per-joint rotations (T, J) as scipy Rotations."""
    t = np.arange(n_frames)
    root = np.stack([2 * np.sin(t / 9), 90 + np.sin(t / 5), 1.2 * t], axis=1)
    rots = [Rotation.from_rotvec(rng.normal(scale=0.4, size=(n_frames, 3))) for _ in range(n_joints)]
    return root, rots


def encode(tree, root, rots, orders):
    """Channels and motion rows for per-joint Euler orders (e.g. 'ZXY'); the root's positions are
    interleaved with its rotations to exercise arbitrary channel lists."""
    order_names = hierarchy_order(tree)
    channels, columns = {}, []
    for name in order_names:
        j = [n for n, _, _ in tree].index(name)
        seq = orders[j % len(orders)]
        angles = rots[j].as_euler(seq, degrees=True)
        rot_ch = [f"{a}rotation" for a in seq]
        if name == tree[0][0]:
            channels[name] = [rot_ch[0], "Xposition", rot_ch[1], "Zposition", "Yposition", rot_ch[2]]
            columns += [angles[:, 0], root[:, 0], angles[:, 1], root[:, 2], root[:, 1], angles[:, 2]]
        else:
            channels[name] = rot_ch
            columns += [angles[:, k] for k in range(3)]
    return channels, np.stack(columns, axis=1)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_rotation_channels_are_intrinsic_in_listed_order(tmp_path):
    # Root turned by "Zrotation 90 Xrotation 90": R = Rz(90) Rx(90), so the child offset (0, 10, 0) goes
    # to (0, 0, 10) (the other composition, Rx(90) Rz(90), would give (-10, 0, 0)).
    from proxemo_sim.gait.bvh import _forward_kinematics, _parse

    text = GOOD.replace("Zrotation Yrotation Xrotation", "Zrotation Xrotation Yrotation")
    text = text.replace("0 90 0 0 0 0 0 0 0", "1 2 3 90 90 0 0 0 0")
    fk = _forward_kinematics(_parse(write(tmp_path, "hand.bvh", text)))
    np.testing.assert_allclose(fk[0, 0], [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(fk[0, 1], [1, 2, 13], atol=1e-9)
    np.testing.assert_allclose(fk[0, 2], [1, 2, 18], atol=1e-9)  # End Site 5 further along the same bone
    # Frame 2: no rotation, root at z = 1 -> child straight up.
    np.testing.assert_allclose(fk[1, 1], [0, 100, 1], atol=1e-9)


def test_forward_kinematics_matches_explicit_rotations(tmp_path):
    rng = np.random.default_rng(0)
    names = [n for n, _, _ in CMU_TREE]
    root, rots = random_motion(rng, 6, len(CMU_TREE))
    channels, motion = encode(CMU_TREE, root, rots, ["ZXY"])
    motion_file = load_bvh(write(tmp_path, "a.bvh", bvh_text(CMU_TREE, channels, motion)), units="cm")
    # Explicit composition of the same rotations: p_child = p_parent + R_parent_global * offset.
    glob_r, glob_p = {}, {}
    for name in hierarchy_order(CMU_TREE):
        j = names.index(name)
        _, parent, off = CMU_TREE[j]
        if parent is None:
            glob_r[name], glob_p[name] = rots[j], root
        else:
            glob_r[name] = glob_r[parent] * rots[j]
            glob_p[name] = glob_p[parent] + glob_r[parent].apply(np.asarray(off, dtype=float))
    for ours, theirs in motion_file.names.items():
        expected = glob_p[theirs][:, [2, 0, 1]] * 0.01  # y-up cm -> z-up m
        np.testing.assert_allclose(motion_file.joints[:, JOINT_INDEX[ours]], expected, atol=1e-6)


@pytest.mark.parametrize("orders", [["XYZ"], ["ZYX", "YXZ"], ["YZX", "XZY", "ZXY"]])
def test_any_rotation_order_and_channel_list_gives_the_same_joints(tmp_path, orders):
    rng = np.random.default_rng(1)
    root, rots = random_motion(rng, 8, len(CMU_TREE))
    ref = load_bvh(write(tmp_path, "ref.bvh", bvh_text(CMU_TREE, *encode(CMU_TREE, root, rots, ["ZXY"]))))
    other = load_bvh(write(tmp_path, "o.bvh", bvh_text(CMU_TREE, *encode(CMU_TREE, root, rots, orders),
                                                       newline="\r\n")))
    np.testing.assert_allclose(other.joints, ref.joints, atol=1e-6)
    assert ref.units == "cm" and ref.fps == 120.0


def test_cmu_names_are_mapped_and_result_is_z_up(tmp_path):
    rng = np.random.default_rng(2)
    root, _ = random_motion(rng, 5, len(CMU_TREE))
    rots = [Rotation.identity(5)] * len(CMU_TREE)
    m = load_bvh(write(tmp_path, "c.bvh", bvh_text(CMU_TREE, *encode(CMU_TREE, root, rots, ["ZYX"]))))
    assert m.names["l_shoulder"] == "LeftArm" and m.names["l_knee"] == "LeftLeg"
    assert m.names["spine"] == "Spine1" and m.names["neck"] == "Neck1"
    j = m.joints
    assert np.all(j[:, JOINT_INDEX["head"], 2] > j[:, JOINT_INDEX["root"], 2])
    assert np.all(j[:, JOINT_INDEX["root"], 2] > j[:, JOINT_INDEX["l_foot"], 2])
    assert np.all(j[:, JOINT_INDEX["l_hip"], 1] > j[:, JOINT_INDEX["r_hip"], 1])  # left is +y
    assert j[-1, 0, 0] > j[0, 0, 0]  # walking along file +z is walking along +x


@pytest.mark.parametrize(
    "names, expected",
    [
        (["Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
          "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L",
          "UpperLeg_R", "LowerLeg_R", "Foot_R"],
         {"spine": "Chest", "l_shoulder": "UpperArm_L", "r_elbow": "LowerArm_R", "l_hip": "UpperLeg_L",
          "r_foot": "Foot_R", "root": "Hips"}),
        (["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Neck", "mixamorig:Head",
          "mixamorig:LeftShoulder", "mixamorig:LeftArm", "mixamorig:LeftForeArm", "mixamorig:LeftHand",
          "mixamorig:RightShoulder", "mixamorig:RightArm", "mixamorig:RightForeArm", "mixamorig:RightHand",
          "mixamorig:LeftUpLeg", "mixamorig:LeftLeg", "mixamorig:LeftFoot", "mixamorig:RightUpLeg",
          "mixamorig:RightLeg", "mixamorig:RightFoot"],
         {"l_shoulder": "mixamorig:LeftArm", "r_knee": "mixamorig:RightLeg", "neck": "mixamorig:Neck"}),
        (["pelvis", "spine", "neck", "head", "l_upperarm", "l_lowerarm", "l_hand", "r_upperarm", "r_lowerarm",
          "r_hand", "l_upperleg", "l_lowerleg", "l_foot", "r_upperleg", "r_lowerleg", "r_foot"],
         {"root": "pelvis", "l_elbow": "l_lowerarm", "r_hip": "r_upperleg"}),
        (["Hips", "Spine", "Neck", "Head", "LeftUpperArm", "LeftLowerArm", "LeftHand", "RightUpperArm",
          "RightLowerArm", "RightHand", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "RightUpperLeg",
          "RightLowerLeg", "RightFoot"],
         {"l_shoulder": "LeftUpperArm", "r_knee": "RightLowerLeg"}),
        (["hip", "abdomen", "chest", "neck", "head", "lCollar", "lShldr", "lForeArm", "lHand", "rCollar",
          "rShldr", "rForeArm", "rHand", "lButtock", "lThigh", "lShin", "lFoot", "rButtock", "rThigh",
          "rShin", "rFoot"],
         {"root": "hip", "spine": "chest", "l_shoulder": "lShldr", "l_hip": "lThigh", "r_knee": "rShin"}),
        (list(JOINT_NAMES), {n: n for n in JOINT_NAMES}),
    ],
)
def test_name_conventions(names, expected):
    mapping = auto_mapping(names)
    assert set(mapping) == set(JOINT_NAMES)
    for ours, theirs in expected.items():
        assert mapping[ours] == theirs


def odd_tree():
    rename = {n: f"Bone{i:02d}" for i, (n, _, _) in enumerate(CMU_TREE)}
    return [(rename[n], rename.get(p), o) for n, p, o in CMU_TREE], rename


def test_explicit_mapping_for_unknown_names(tmp_path):
    tree, rename = odd_tree()
    root, rots = random_motion(np.random.default_rng(3), 4, len(tree))
    odd = write(tmp_path, "odd.bvh", bvh_text(tree, *encode(tree, root, rots, ["ZXY"]),
                                              leaves={rename[n] for n in LEAVES}))
    ref = write(tmp_path, "ref.bvh", bvh_text(CMU_TREE, *encode(CMU_TREE, root, rots, ["ZXY"])))
    with pytest.raises(ValueError, match="mapping"):
        load_bvh(odd)
    ref_motion = load_bvh(ref)
    mapping = {ours: rename[theirs] for ours, theirs in ref_motion.names.items()}
    np.testing.assert_allclose(load_bvh(odd, mapping=mapping).joints, ref_motion.joints, atol=1e-9)
    with pytest.raises(ValueError, match="not joint names"):
        load_bvh(ref, mapping={"pelvis": "Hips"})
    with pytest.raises(ValueError, match="not in the file"):
        load_bvh(ref, mapping={"root": "Pelvis"})
    # End Sites can be mapped explicitly, e.g. the top of the head.
    top = load_bvh(ref, mapping={"head": "Head_end"})
    assert np.all(top.joints[:, JOINT_INDEX["head"], 2] != ref_motion.joints[:, JOINT_INDEX["head"], 2])
    # A list of names gives their mean: the head centre between the Head joint and the top of the head.
    centre = load_bvh(ref, mapping={"head": ["Head", "Head_end"]})
    head = JOINT_INDEX["head"]
    np.testing.assert_allclose(centre.joints[:, head], (top.joints[:, head] + ref_motion.joints[:, head]) / 2)
    assert centre.names["head"] == ("Head", "Head_end")


@pytest.mark.parametrize("unit, per_cm", [("m", 0.01), ("cm", 1.0), ("mb", 1 / 5.6444), ("mm", 10.0)])
def test_unit_detection(tmp_path, unit, per_cm):
    tree = [(n, p, tuple(v * per_cm for v in off)) for n, p, off in CMU_TREE]
    root, rots = random_motion(np.random.default_rng(4), 3, len(tree))
    m = load_bvh(write(tmp_path, "u.bvh", bvh_text(tree, *encode(tree, root * per_cm, rots, ["ZXY"]))))
    assert m.units == unit
    ref = load_bvh(write(tmp_path, "r.bvh", bvh_text(CMU_TREE, *encode(CMU_TREE, root, rots, ["ZXY"]))))
    np.testing.assert_allclose(m.joints, ref.joints, atol=1e-5)
    forced = load_bvh(tmp_path / "r.bvh", units="m")
    np.testing.assert_allclose(forced.joints, ref.joints * 100, atol=1e-6)


def test_resampling_and_start_frame(tmp_path):
    root, rots = random_motion(np.random.default_rng(5), 41, len(CMU_TREE))
    text = bvh_text(CMU_TREE, *encode(CMU_TREE, root, rots, ["ZXY"]), frame_time=0.0083333)
    path = write(tmp_path, "r.bvh", text)
    full = load_bvh(path)
    assert full.fps == 120.0 and len(full.joints) == 41
    down = load_bvh(path, fps=30)
    assert down.fps == 30.0 and len(down.joints) == 11
    np.testing.assert_allclose(down.joints, full.joints[::4], atol=1e-9)
    up = load_bvh(path, fps=240)
    assert len(up.joints) == 81
    np.testing.assert_allclose(up.joints[1], (full.joints[0] + full.joints[1]) / 2, atol=1e-9)
    late = load_bvh(path, start_frame=5)
    np.testing.assert_allclose(late.joints, full.joints[5:], atol=1e-12)
    with pytest.raises(ValueError, match="start_frame"):
        load_bvh(path, start_frame=41)


GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
0 90 1 0 0 0 0 0 0
"""


@pytest.mark.parametrize(
    "old, new, line, message",
    [
        ("ROOT Hips\n{", "ROOT Hips\nOFFSET", 3, "expected '{'"),
        ("OFFSET 0 10 0", "OFFSET 0 ten 0", 8, "number"),
        ("CHANNELS 3 Zrotation Xrotation", "CHANNELS 3 Zrotation Wrotation", 9, "unknown channel"),
        ("CHANNELS 3", "CHANNELS 7", 9, "0..6"),
        ("0 90 1 0 0 0 0 0 0", "0 90 1 0 0 0 0 0", 20, "8 numbers"),
        ("0 90 1 0 0 0 0 0 0", "0 90 1 0 x 0 0 0 0", 20, "'x' is not a number"),
        ("Frames: 2", "Frames: 3", 17, "2 frame lines"),
        ("0 90 1 0 0 0 0 0 0", "0 90 1 0 nan 0 0 0 0", 20, "NaN"),
        ("Frames: 2", "Frames: 1", 20, "more frame lines"),
        ("Frame Time: 0.0333333", "Frame Time: 0", 18, "positive"),
        ("      OFFSET 0 5 0\n    }\n  }\n}", "      OFFSET 0 5 0\n    }\n  }\n", 16,
         "End Site or '}' in joint 'Hips', got 'MOTION'"),
        ("HIERARCHY", "HIERARCHIE", 1, "'HIERARCHY'"),
    ],
)
def test_malformed_files_name_the_line(tmp_path, old, new, line, message):
    assert old in GOOD
    path = write(tmp_path, "bad.bvh", GOOD.replace(old, new))
    with pytest.raises(BvhError, match=f"line {line}: .*{message}"):
        _parse_only(path)


def _parse_only(path):
    from proxemo_sim.gait.bvh import _parse

    return _parse(path)


def test_lenient_but_valid_layouts(tmp_path):
    # CHANNELS before OFFSET, a joint without CHANNELS, braces on the name line, a byte-order mark.
    root_channels = "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
    text = GOOD.replace(f"  OFFSET 0 0 0\n{root_channels}", f"{root_channels}\n  OFFSET 0 0 0")
    text = text.replace("JOINT Spine\n  {", "JOINT Spine {")
    text = text.replace("    CHANNELS 3 Zrotation Xrotation Yrotation\n", "")
    text = text.replace("0 90 0 0 0 0 0 0 0", "0 90 0 0 0 0").replace("0 90 1 0 0 0 0 0 0", "0 90 1 0 0 0")
    path = tmp_path / "lenient.bvh"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    bvh = _parse_only(path)
    assert [n.channels for n in bvh.nodes][1:] == [(), ()] and bvh.motion.shape == (2, 6)
    with pytest.raises(BvhError, match="line 5: .*OFFSET given twice"):
        _parse_only(write(tmp_path, "twice.bvh", GOOD.replace("  OFFSET 0 0 0\n", "  OFFSET 0 0 0\n" * 2)))
    with pytest.raises(BvhError, match="binary"):
        (tmp_path / "bin.bvh").write_bytes(b"HIERARCHY\0\0")
        _parse_only(tmp_path / "bin.bvh")


def test_good_minimal_file_parses_and_truncation_is_reported(tmp_path):
    bvh = _parse_only(write(tmp_path, "good.bvh", GOOD))
    assert [n.name for n in bvh.nodes] == ["Hips", "Spine", "Spine_end"] and bvh.motion.shape == (2, 9)
    with pytest.raises(BvhError, match="unexpected end of file"):
        _parse_only(write(tmp_path, "cut.bvh", GOOD[:120]))
    with pytest.raises(ValueError, match="could not match joints"):
        load_bvh(tmp_path / "good.bvh")
    with pytest.raises(FileNotFoundError):
        load_bvh(tmp_path / "missing.bvh")


def handmade_walk(n_frames=40, jitter=0.0, seed=0):
    """A (T, 16, 3) z-up walk-like motion built from a standing pose; jitter varies bone lengths."""
    rng = np.random.default_rng(seed)
    pose = np.array([
        [0, 0, 0.95], [0, 0, 1.2], [0, 0, 1.45], [0.02, 0, 1.62],
        [0, 0.18, 1.42], [0, 0.2, 1.12], [0.03, 0.2, 0.87],
        [0, -0.18, 1.42], [0, -0.2, 1.12], [0.03, -0.2, 0.87],
        [0, 0.09, 0.9], [0.02, 0.1, 0.48], [0, 0.1, 0.08],
        [0, -0.09, 0.9], [0.02, -0.1, 0.48], [0, -0.1, 0.08],
    ])
    t = np.arange(n_frames) / 30
    joints = np.repeat(pose[None], n_frames, axis=0)
    swing = 0.25 * np.sin(2 * np.pi * 0.9 * t)
    for side, (hip, knee, foot, sh, el, ha) in ((1, (10, 11, 12, 4, 5, 6)), (-1, (13, 14, 15, 7, 8, 9))):
        for j in (knee, foot):
            joints[:, j, 0] += side * swing * (joints[0, hip, 2] - pose[j, 2])
        for j in (el, ha):
            joints[:, j, 0] -= side * swing * (joints[0, sh, 2] - pose[j, 2])
    yaw = 0.3 + 0.2 * t
    c, s = np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(c), np.ones_like(c)
    rot = np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)],
                   axis=1)
    joints = np.einsum("tij,tkj->tki", rot, joints)
    joints[:, :, :2] += 1.3 * t[:, None, None] * np.array([c, s]).T[:, None, :]
    joints += rng.normal(scale=jitter, size=joints.shape)
    return joints


@pytest.mark.parametrize("jitter", [0.0, 0.01])
def test_export_import_round_trip_within_a_millimetre(tmp_path, jitter):
    joints = handmade_walk(jitter=jitter, seed=6)
    path = tmp_path / "walk.bvh"
    save_bvh(path, joints, fps=30.0)
    back = load_bvh(path)
    assert back.fps == 30.0 and back.units == "cm"
    assert back.names == {n: n for n in JOINT_NAMES}
    assert np.max(np.abs(back.joints - joints)) < 1e-3


def test_export_rotations_alone_show_the_pose(tmp_path):
    # Viewers that ignore non-root position channels pose the rest offsets with the rotations: the bone
    # directions must still be right (lengths are the median ones).
    joints = handmade_walk(seed=7)
    path = tmp_path / "walk.bvh"
    save_bvh(path, joints, fps=30.0)
    # Drop the position channels (and their columns) of every joint but the root.
    lines = path.read_text().split("\n")
    motion_at = lines.index("MOTION")
    channel_lines = [i for i, line in enumerate(lines[:motion_at]) if "CHANNELS 6" in line]
    for i in channel_lines[1:]:
        lines[i] = lines[i].replace("CHANNELS 6 Xposition Yposition Zposition", "CHANNELS 3")
    rows = [np.array(r.split(), dtype=float).reshape(16, 6) for r in lines[motion_at + 3:] if r.strip()]
    kept = [" ".join(f"{v:.6f}" for v in np.concatenate([r[0], r[1:, 3:].ravel()])) for r in rows]
    rot_only = write(tmp_path, "rot_only.bvh", "\n".join(lines[:motion_at + 3] + kept) + "\n")
    posed = load_bvh(rot_only).joints
    for parent, child in ((p, c) for c, p in enumerate(PARENTS) if p >= 0):
        a = joints[:, child] - joints[:, parent]
        b = posed[:, child] - posed[:, parent]
        cos = np.sum(a * b, -1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        assert np.all(cos > 0.999), (JOINT_NAMES[child], cos.min())


def test_export_checks_its_input(tmp_path):
    with pytest.raises(ValueError, match="shape"):
        save_bvh(tmp_path / "x.bvh", np.zeros((5, 15, 3)), 30.0)
    bad = handmade_walk(5)
    bad[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        save_bvh(tmp_path / "x.bvh", bad, 30.0)
    with pytest.raises(ValueError, match="fps"):
        save_bvh(tmp_path / "x.bvh", handmade_walk(5), 0.0)
    assert not (tmp_path / "x.bvh").exists()


def test_export_of_a_generated_gait(tmp_path):
    from proxemo_sim.gait.generator import sample_gait_params, walk
    from proxemo_sim.gait.skeleton import sample_body

    rng = np.random.default_rng(8)
    body = sample_body(rng)
    joints = walk(body, sample_gait_params("sad", rng, body), 30, 30.0, rng, heading=0.4)
    save_bvh(tmp_path / "sad.bvh", joints, 30.0)
    back = load_bvh(tmp_path / "sad.bvh")
    assert np.max(np.abs(back.joints - joints)) < 1e-3


# The CMU clips (README in the folder): MB files start with a reference pose (frame 1, dropped with
# start_frame=1); Daz files blend in from a T-pose over the first ~5 frames (dropped with start_frame=6).
# Speeds from the README: 02_01 ~1.2, 12_01 ~0.9, 07_03 ~1.0, 08_08 ~1.75, 16_15 ~1.1 m/s.
CLIPS = [("cmu_02_01.bvh", 1, "mb", 1.2), ("cmu_12_01.bvh", 1, "mb", 0.9),
         ("cmu_07_03_daz.bvh", 6, "cm", 1.0), ("cmu_08_08_daz.bvh", 6, "cm", 1.75),
         ("cmu_16_15_daz.bvh", 6, "cm", 1.1)]


@pytest.mark.skipif(not MOCAP.is_dir(), reason="mocap folder /work/shared/data/mocap absent")
def test_cmu_clips():
    speeds = []
    for name, start, unit, speed in CLIPS:
        m = load_bvh(MOCAP / name, start_frame=start, fps=30.0)
        j = m.joints
        assert m.units == unit and m.fps == 30.0, name
        root = j[:, JOINT_INDEX["root"]]
        feet = np.minimum(j[:, JOINT_INDEX["l_foot"], 2], j[:, JOINT_INDEX["r_foot"], 2])
        hip_height = np.median(root[:, 2] - feet)
        assert 0.65 < hip_height < 1.05, (name, hip_height)
        assert np.all(j[:, JOINT_INDEX["head"], 2] > root[:, 2] + 0.3), name  # z is up
        travel = root[-1, :2] - root[0, :2]
        v = np.linalg.norm(travel) / ((len(j) - 1) / m.fps)
        assert abs(v - speed) < 0.15 * speed, (name, v)
        assert travel[0] > 0.95 * np.linalg.norm(travel), name  # file +z is our +x
        assert np.all(j[:, JOINT_INDEX["l_hip"], 1] > j[:, JOINT_INDEX["r_hip"], 1]), name  # left is +y
        # Rigid bones: the first frames dropped were the ones that would break this for no file.
        for parent, child in ((p, c) for c, p in enumerate(PARENTS) if p >= 0):
            length = np.linalg.norm(j[:, child] - j[:, parent], axis=-1)
            assert length.std() < 0.005, (name, JOINT_NAMES[child])
        speeds.append(v)
    assert 1.0 < np.mean(speeds) < 1.4


@pytest.mark.skipif(not MOCAP.is_dir(), reason="mocap folder /work/shared/data/mocap absent")
def test_cmu_first_frames_are_not_walking():
    # What start_frame drops: the MB reference pose jumps to frame 2; the Daz arms come down over frames 1-5.
    mb = load_bvh(MOCAP / "cmu_02_01.bvh")
    step = np.abs(np.diff(mb.joints[:3], axis=0)).max(axis=(1, 2))
    assert step[0] > 5 * step[1]
    daz = load_bvh(MOCAP / "cmu_07_03_daz.bvh")
    hand_drop = daz.joints[0, JOINT_INDEX["l_hand"], 2] - daz.joints[6, JOINT_INDEX["l_hand"], 2]
    assert hand_drop > 0.3
    # "auto" finds the same lead-in: the one reference frame, or the ~5 frames of the T-pose blend.
    assert load_bvh(MOCAP / "cmu_02_01.bvh", start_frame="auto").start_frame == 1
    assert load_bvh(MOCAP / "cmu_12_01.bvh", start_frame="auto").start_frame == 1
    for name in ("cmu_07_03_daz.bvh", "cmu_08_08_daz.bvh", "cmu_16_15_daz.bvh"):
        assert load_bvh(MOCAP / name, start_frame="auto").start_frame in (5, 6), name


def test_lead_in_detection_leaves_a_steady_motion_alone(tmp_path):
    from proxemo_sim.gait.bvh import detect_lead_in

    joints = handmade_walk(60)
    assert detect_lead_in(joints) == 0
    jumped = joints.copy()
    jumped[0] += 0.5  # a reference pose far from the walk
    assert detect_lead_in(jumped) == 1


def test_swing_rotations_including_opposite_vectors():
    from proxemo_sim.gait.bvh import _swing

    rng = np.random.default_rng(9)
    a = rng.normal(size=(20, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = rng.normal(size=(20, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b[:3] = -a[:3]  # opposite
    b[3:5] = a[3:5]  # identical
    rot = _swing(a, b)
    np.testing.assert_allclose(np.einsum("tij,tj->ti", rot, a), b, atol=1e-9)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, 1, 2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
