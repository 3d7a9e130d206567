"""Retargeting: every shared clip, unseen naming conventions, TOML maps, T-pose detection."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recon.bvh import BvhData, parse_bvh, read_bvh
from recon.retarget import (BUILTIN_MAPS, CMU_UNIT_M, RetargetError, data_up_axis,
                            infer_units, leading_tpose_count, mapped_positions, read_joint_map,
                            retarget, retarget_positions, select_joint_map, standing_height,
                            up_rotation)
from recon.retarget_names import guess_joint_specs, side_and_base
from recon.skeleton import JOINT_INDEX, JOINTS, PARENTS, default_skeleton, rest_positions

MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"
CLIPS = sorted(MOCAP.rglob("*.bvh"))
# Meta's four-joint spine and rotating collars cannot map rigidly onto our waist, chest
# and shoulders: these bones vary by up to 2.5 % there (0.9 % standard deviation).
META_NONRIGID = {"chest", "l_shoulder", "r_shoulder"}


def bone_lengths(positions):
    return np.linalg.norm(positions[:, 1:] - positions[:, list(PARENTS[1:])], axis=2)


@pytest.fixture(scope="module", params=CLIPS, ids=lambda p: p.name)
def clip(request):
    data = read_bvh(request.param)
    return request.param, data, retarget(data)


def test_every_clip_retargets_with_constant_bone_lengths(clip):
    path, data, result = clip
    lengths = bone_lengths(result.positions)
    median = np.median(lengths, axis=0)
    spread = np.abs(lengths - median).max(axis=0) / median
    for name, s, sd in zip(JOINTS[1:], spread, lengths.std(axis=0) / median):
        if "meta" in path.parent.name and name in META_NONRIGID:
            assert s < 0.03 and sd < 0.01, name
        else:
            assert s < 0.01, f"{name}: bone length varies by {100 * s:.2f} %"


def test_every_clip_stands_up_with_a_plausible_height(clip):
    _, _, result = clip
    p = result.positions
    assert np.median(p[:, JOINT_INDEX["head"], 1] - p[:, JOINT_INDEX["pelvis"], 1]) > 0.3
    assert 1.2 <= standing_height(p) <= 2.1


def test_builtin_maps_are_chosen_and_agree_with_the_name_guesser(clip):
    _, data, result = clip
    assert result.joint_map.name in BUILTIN_MAPS
    specs, missing = guess_joint_specs(data.names, data.parents, data.offsets, data.positions())
    assert not missing and specs == result.joint_map.joints
    assert data_up_axis(mapped_positions(data.positions(), data.names, result.joint_map)) \
        == result.joint_map.up


@pytest.mark.parametrize("name", ["02_01_walk.bvh", "fair1_zombie_walk.bvh"])
def test_walks_go_forward_and_left_is_left(name):
    path = next(p for p in CLIPS if p.name == name)
    p = retarget(read_bvh(path)).positions
    start = leading_tpose_count(p)
    hips = p[:, JOINT_INDEX["l_hip"]] - p[:, JOINT_INDEX["r_hip"]]
    forward = np.cross(hips, [0.0, 1.0, 0.0])[start:]
    step = np.gradient(p[start:, 0], axis=0)
    moving = np.linalg.norm(step[:, [0, 2]], axis=1) > 1e-4
    assert np.mean(np.sum(forward * step, axis=1)[moving] > 0) > 0.8


def test_a_left_handed_file_is_mirrored_back():
    path = next(p for p in CLIPS if p.name == "02_01_walk.bvh")
    data = read_bvh(path)
    right = retarget(data)
    left = retarget_positions(data.positions() * [-1, 1, 1], data.names, data.fps,
                              right.joint_map)
    assert "mirrored" in left.units_note and "mirrored" not in right.units_note
    assert np.allclose(left.positions, right.positions)


def test_builtin_chest_follows_the_collars():
    path = next(p for p in CLIPS if p.name == "fair1_zombie_walk.bvh")
    data = read_bvh(path)
    assert select_joint_map(data).joints["chest"] == "LeftShoulder+RightShoulder"
    motion = data.motion.copy()
    cols = data.channel_columns()
    for collar in ("LeftShoulder", "RightShoulder"):
        motion[:, cols[data.index(collar)]] = 0.0
    still = BvhData(data.names, data.parents, data.offsets, data.channels, motion,
                    data.frame_time, data.end_sites, data.declared_frames, data.source)
    joint_map = select_joint_map(still)
    assert joint_map.name == "Meta fair1 (Z-up)" and joint_map.joints["chest"] == "Spine3"


def test_units_per_convention():
    by_name = {p.name: retarget(read_bvh(p)) for p in CLIPS if p.name in
               ("02_01_walk.bvh", "10_01_soccer_kick.bvh", "fair1_zombie_walk.bvh")}
    assert by_name["02_01_walk.bvh"].units_m == CMU_UNIT_M
    assert by_name["10_01_soccer_kick.bvh"].units_m == 0.01
    assert "scaled to 1.75 m" in by_name["fair1_zombie_walk.bvh"].units_note
    assert standing_height(by_name["fair1_zombie_walk.bvh"].positions) == pytest.approx(1.75)


@pytest.mark.parametrize("height, unit", [(1.7, 1.0), (170.0, 0.01), (1650.0, 0.001),
                                          (66.0, 0.0254), (29.0, CMU_UNIT_M)])
def test_infer_units_picks_the_plausible_unit(height, unit):
    assert infer_units(height)[0] == unit


def test_leading_tpose_frames():
    counts = {p.name: leading_tpose_count(retarget(read_bvh(p)).positions) for p in CLIPS}
    assert counts["02_01_walk.bvh"] == 1 and counts["10_01_soccer_kick.bvh"] == 1
    assert counts["01_01_forward_jumps_turn_around.bvh"] == 1
    assert 20 <= counts["fair1_zombie_walk.bvh"] <= 45            # about a second at 30 fps
    assert counts["131_01_start_walk_stop.bvh"] == 0 and counts["14_14_arm_stretches.bvh"] == 0
    # with the frame rate, the blend out of the T-pose counts too (10_01 only)
    bvh = {p.name: read_bvh(p) for p in CLIPS}
    blended = {n: leading_tpose_count(retarget(b).positions, fps=b.fps) for n, b in bvh.items()}
    assert blended["10_01_soccer_kick.bvh"] == 4
    assert all(blended[n] == counts[n] for n in counts if n != "10_01_soccer_kick.bvh")


@pytest.mark.parametrize("name, side, base", [
    ("LeftUpLeg", "l", "upleg"), ("RightForeArm", "r", "forearm"), ("lShldr", "l", "shldr"),
    ("rThigh", "r", "thigh"), ("L_Hip", "l", "hip"), ("thigh_l", "l", "thigh"),
    ("upperarm_r", "r", "upperarm"), ("mixamorig:LeftHand", "l", "hand"),
    ("Bip01_L_Thigh", "l", "thigh"), ("hand.R", "r", "hand"), ("lfemur", "l", "femur"),
    ("LHipJoint", "l", "hipjoint"), ("lowerback", "", "lowerback"), ("Spine1", "", "spine1"),
    ("left_knee", "l", "knee"), ("Hips", "", "hips"),
])
def test_side_and_base(name, side, base):
    assert side_and_base(name) == (side, base)


# --- unseen skeletons, generated --------------------------------------------------------

CONVENTIONS = {
    "mixamo": dict(root="mixamorig:Hips", spine=("mixamorig:Spine", "mixamorig:Spine1",
                   "mixamorig:Spine2"), neck="mixamorig:Neck", head="mixamorig:Head",
                   end="mixamorig:HeadTop_End", side="mixamorig:{Side}{part}",
                   parts=("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot",
                          "ToeBase")),
    "smpl": dict(root="Pelvis", spine=("Spine1", "Spine2", "Spine3"), neck="Neck", head="Head",
                 end="Head_end", side="{S}_{part}",
                 parts=("Collar", "Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle", "Foot")),
    "unreal": dict(root="pelvis", spine=("spine_01", "spine_02", "spine_03"), neck="neck_01",
                   head="head", end="head_end", side="{part}_{s}",
                   parts=("clavicle", "upperarm", "lowerarm", "hand", "thigh", "calf", "foot",
                          "ball")),
    "bandai": dict(root="Hips", spine=("Spine", "Chest", "UpperChest"), neck="Neck",
                   head="Head", end="Head_End", side="{part}_{S}",
                   parts=("Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg",
                          "Foot", "Toe")),
    # LAFAN1 style: every joint has 6 channels, its position channels holding the offset.
    "lafan": dict(root="Hips", spine=("Spine", "Spine1", "Spine2"), neck="Neck", head="Head",
                  end="HeadEnd", side="{Side}{part}", positions_everywhere=True,
                  parts=("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "Toe")),
    "biped": dict(root="Bip01 Pelvis", spine=("Bip01 Spine", "Bip01 Spine1", "Bip01 Spine2"),
                  neck="Bip01 Neck", head="Bip01 Head", end="Bip01 HeadNub",
                  side="Bip01 {S} {part}",
                  parts=("Clavicle", "UpperArm", "Forearm", "Hand", "Thigh", "Calf", "Foot",
                         "Toe0")),
}


def _side_names(conv, side):
    """Return the names of one side's collar, arm, forearm, hand, thigh, shin, foot, toe."""
    words = {"{Side}": side, "{S}": side[0], "{s}": side[0].lower()}
    key = next(k for k in words if k in conv["side"])
    return [conv["side"].replace(key, words[key]).replace("{part}", part)
            for part in conv["parts"]]


def _source_skeleton(conv):
    """Return names, parents, offsets (m, Y up) of a 22-joint skeleton in ``conv``'s names."""
    rest = rest_positions(default_skeleton(1.75))
    at = {j: rest[JOINT_INDEX[j]] for j in JOINTS}
    joints = [(conv["root"], -1, at["pelvis"])]

    def add(name, parent_name, position):
        parent = [n for n, _, _ in joints].index(parent_name)
        joints.append((name, parent, position))

    s0, s1, s2 = conv["spine"]
    add(s0, conv["root"], at["waist"])
    add(s1, s0, (at["waist"] + at["chest"]) / 2)
    add(s2, s1, at["chest"])
    add(conv["neck"], s2, at["neck"])
    add(conv["head"], conv["neck"], at["head"])
    add(conv["end"], conv["head"], at["head"] + [0, 0.1, 0])
    for side, s, sign in (("Left", "l", 1), ("Right", "r", -1)):
        names = _side_names(conv, side)
        add(names[0], s2, at["chest"] + [sign * 0.03, 0.05, 0])
        for name, parent, joint in zip(names[1:4], names[:3],
                                       (f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist")):
            add(name, parent, at[joint])
        add(names[4], conv["root"], at[f"{s}_hip"])
        add(names[5], names[4], at[f"{s}_knee"])
        add(names[6], names[5], at[f"{s}_ankle"])
        add(names[7], names[6], at[f"{s}_ankle"] + [0, -0.05, 0.12])
    names = [n for n, _, _ in joints]
    parents = [p for _, p, _ in joints]
    pos = np.array([p for _, _, p in joints])
    offsets = np.array([pos[j] - (pos[p] if p >= 0 else 0) for j, p in enumerate(parents)])
    return names, parents, offsets


def _bvh_text(names, parents, offsets, root, rotations, order="XYZ", fps=30,
              positions_everywhere=False):
    """Return BVH text for a hierarchy (children after parents) with Euler channels."""
    children = {j: [c for c, p in enumerate(parents) if p == j] for j in range(len(names))}
    lines = ["HIERARCHY"]

    def joint(j, depth):
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET " + " ".join(f"{v:.6f}" for v in offsets[j]))
        rot = " ".join(f"{a}rotation" for a in order)
        six = parents[j] < 0 or positions_everywhere
        lines.append(f"{pad}\tCHANNELS " + (f"6 Xposition Yposition Zposition {rot}"
                                            if six else f"3 {rot}"))
        for c in children[j]:
            joint(c, depth + 1)
        if not children[j]:
            lines.extend([f"{pad}\tEnd Site", pad + "\t{", f"{pad}\t\tOFFSET 0 1 0", pad + "\t}"])
        lines.append(pad + "}")

    joint(0, 0)
    order_index = [j for j in _depth_first(children)]
    lines += ["MOTION", f"Frames: {len(root)}", f"Frame Time: {1 / fps:.7f}"]
    euler = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_euler(order, degrees=True)
    euler = euler.reshape(len(root), len(names), 3)
    for f in range(len(root)):
        values = list(root[f]) + list(euler[f, 0])
        for j in order_index[1:]:
            values += (list(offsets[j]) if positions_everywhere else []) + list(euler[f, j])
        lines.append(" ".join(f"{v:.6f}" for v in values))
    return "\n".join(lines) + "\n"


def _depth_first(children):
    out, stack = [], [0]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(children[j]))
    return out


def _generated_clip(conv, up="z", unit_m=0.001, n_frames=20, seed=0):
    """Return (BVH text, expected positions (F, 17, 3) m Y-up, expected specs)."""
    rng = np.random.default_rng(seed)
    names, parents, offsets = _source_skeleton(conv)
    # Depth-first order is what the BVH file holds; renumber so parents come first.
    children = {j: [c for c, p in enumerate(parents) if p == j] for j in range(len(names))}
    order = _depth_first(children)
    new = {old: i for i, old in enumerate(order)}
    names = [names[j] for j in order]
    parents = [new[parents[j]] if parents[j] >= 0 else -1 for j in order]
    offsets = offsets[order]
    rot = Rotation.from_rotvec(rng.normal(scale=0.25, size=(n_frames * len(names), 3)))
    rot = rot.as_matrix().reshape(n_frames, len(names), 3, 3)
    # Collars and the middle spine joint stay still, so our bones are rigid in the source.
    still = [conv["spine"][1]] + [_side_names(conv, side)[0] for side in ("Left", "Right")]
    rot[:, [names.index(n) for n in still]] = np.eye(3)
    root = np.stack([np.linspace(0, 1, n_frames), np.full(n_frames, 1.0),
                     np.zeros(n_frames)], axis=1)
    to_file = up_rotation(up).T                  # our Y-up world -> the file's axes
    file_offsets = offsets @ to_file.T / unit_m
    file_rot = to_file @ rot @ to_file.T
    file_root = root @ to_file.T / unit_m
    text = _bvh_text(names, parents, file_offsets, file_root, file_rot,
                     positions_everywhere=conv.get("positions_everywhere", False))
    return text, names


@pytest.mark.parametrize("convention", list(CONVENTIONS))
def test_unseen_naming_conventions_are_guessed(convention, tmp_path):
    conv = CONVENTIONS[convention]
    text, names = _generated_clip(conv)
    path = tmp_path / "clip.bvh"
    path.write_text(text)
    data = read_bvh(path)
    result = retarget(data)
    joints = result.joint_map.joints
    file_name = {n: n.replace(" ", "_") for n in names}
    assert joints["head"] == file_name[conv["head"]] and joints["neck"] == file_name[conv["neck"]]
    assert joints["chest"] == file_name[conv["spine"][2]]
    assert joints["waist"] == file_name[conv["spine"][0]]
    for ours, side in (("l", "Left"), ("r", "Right")):
        parts = [file_name[n] for n in _side_names(conv, side)]
        # The upper arm, not the collar; the ankle, not the toe.
        assert [joints[f"{ours}_{j}"] for j in ("shoulder", "elbow", "wrist", "hip", "knee",
                                                 "ankle")] == parts[1:7]
    assert joints["pelvis"] == f"{joints['l_hip']}+{joints['r_hip']}"
    assert result.joint_map.up == "z" and result.units_m == 0.001
    lengths = bone_lengths(result.positions)
    assert np.allclose(lengths, lengths[0], rtol=1e-5)       # rigid source, rigid mapping
    assert 1.2 <= standing_height(result.positions) <= 2.1


def test_toml_joint_map(tmp_path):
    conv = CONVENTIONS["unreal"]
    text, _ = _generated_clip(conv, up="y", unit_m=0.01)
    (tmp_path / "clip.bvh").write_text(text)
    data = read_bvh(tmp_path / "clip.bvh")
    guessed = select_joint_map(data)
    lines = ["schema_version = 1", 'up = "y"', "units_m = 0.01", "[joints]"]
    lines += [f'{k} = "{v}"' for k, v in guessed.joints.items()]
    (tmp_path / "map.toml").write_text("\n".join(lines) + "\n")
    from_file = retarget(data, read_joint_map(tmp_path / "map.toml"))
    assert np.allclose(from_file.positions, retarget(data, guessed).positions)
    assert from_file.units_m == 0.01
    (tmp_path / "bad.toml").write_text("[joints]\npelvis = \"pelvis\"\n")
    with pytest.raises(RetargetError, match="missing"):
        read_joint_map(tmp_path / "bad.toml")


def test_a_few_unknown_names_are_filled_in_from_the_hierarchy():
    walk = next(p for p in CLIPS if p.name == "02_01_walk.bvh")
    text = walk.read_text()
    for old, new in (("Hips", "Root"), ("LeftUpLeg", "Bone1"), ("RightUpLeg", "Bone2"),
                     ("LeftArm", "Bone3")):
        text = text.replace(f" {old}\n", f" {new}\n")
    joints = select_joint_map(parse_bvh(text)).joints
    # LeftShoulder is CMU's collar: the upper arm is the joint above the elbow.
    assert joints["l_shoulder"] == "Bone3" and joints["l_hip"] == "Bone1"
    assert joints["pelvis"] == "Bone1+Bone2" and joints["waist"] == "LowerBack"


def test_shipped_example_map_matches_the_guess(tmp_path):
    example = Path(__file__).resolve().parents[2] / "recon" / "data" / "joint_map_mixamo.toml"
    text, _ = _generated_clip(CONVENTIONS["mixamo"], up="y", unit_m=0.01)
    (tmp_path / "clip.bvh").write_text(text)
    data = read_bvh(tmp_path / "clip.bvh")
    from_file = retarget(data, read_joint_map(example))
    guessed = retarget(data)
    assert from_file.joint_map.joints == guessed.joint_map.joints
    assert np.allclose(from_file.positions, guessed.positions)


def test_unknown_skeleton_error_names_the_joints_and_the_toml_map():
    text, names = _generated_clip(CONVENTIONS["smpl"])
    for i, name in enumerate(sorted(names, key=len, reverse=True)):
        text = text.replace(f" {name}\n", f" bone{i:03d}\n")
    with pytest.raises(RetargetError, match="joint map") as info:
        retarget(parse_bvh(text))
    assert "l_elbow" in str(info.value) and "--joint-map" in str(info.value)
