"""The BVH writer: round trip, pybvh cross-check, and the rules of ../shared/BVH.md."""

import re

import numpy as np
import pybvh
import pytest
from scipy.spatial.transform import Rotation

from recon.bvh import read_bvh
from recon.bvh_write import (NAME_PRESETS, BvhWriteError, bvh_text, continuous_euler,
                             euler_from_matrices, write_bvh)
from recon.kinematics import matrices_from_euler, matrices_from_rotvecs
from recon.motion import Motion
from recon.skeleton import JOINTS, LEAVES, default_skeleton


def generated_motion(n_frames=60, seed=0) -> Motion:
    """A motion with a spinning root, big random rotations and a pass near gimbal lock."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_frames)
    drift = np.outer(t, rng.normal(size=51)).reshape(-1, 17, 3)
    rv = rng.normal(scale=0.5, size=(1, 17, 3)) + drift
    yaw = Rotation.from_euler("y", 3 * 360 * t[:, None], degrees=True)      # three full turns
    rv[:, 0] = (yaw * Rotation.from_rotvec(rv[:, 0])).as_rotvec()
    # Chest through x = 90 degrees, the gimbal lock of 'ZXY'.
    rv[:, 2] = Rotation.from_euler("ZXY", np.stack([20 * t, 60 + 60 * t, 30 * t], 1),
                                   degrees=True).as_rotvec()
    root = np.stack([np.sin(4 * t), 1.0 + 0.1 * t, 2 * t], axis=1)
    return Motion(default_skeleton(1.8), root, rv, fps=30.0)


def _positions_by_name(data_names, positions, names):
    return positions[:, [data_names.index(n) for n in names]]


@pytest.mark.parametrize("units, scale", [("cm", 100.0), ("m", 1.0)])
@pytest.mark.parametrize("preset", list(NAME_PRESETS))
def test_round_trip_and_pybvh_agree_with_our_fk(tmp_path, units, scale, preset):
    motion = generated_motion()
    path = tmp_path / "out.bvh"
    write_bvh(path, motion, units=units, names=preset)
    names = NAME_PRESETS[preset]
    ours = read_bvh(path)
    truth = motion.positions()
    assert ours.n_frames == motion.n_frames
    assert np.abs(_positions_by_name(ours.names, ours.positions(), names) / scale
                  - truth).max() < 1e-5
    ref = pybvh.read_bvh_file(path)
    assert np.abs(_positions_by_name(ref.joint_names, ref.joint_positions(), names) / scale
                  - truth).max() < 1e-5


def test_file_follows_the_bvh_rules():
    motion = generated_motion(n_frames=12)
    text = bvh_text(motion)
    lines = text.split("\n")
    assert "\r" not in text and "\t" not in text and text.isascii()
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT Hips"
    assert "e" not in "".join(lines[lines.index("MOTION") + 3:]).replace(" ", "")
    assert lines[lines.index("MOTION") + 1] == "Frames: 12"
    frame_time = lines[lines.index("MOTION") + 2].split()[2]
    assert len(frame_time.lstrip("0.").rstrip()) >= 7 and float(frame_time) == pytest.approx(1 / 30)
    channels = [ln.strip() for ln in lines if ln.strip().startswith("CHANNELS")]
    assert channels[0] == "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    assert channels[1:] == ["CHANNELS 3 Zrotation Xrotation Yrotation"] * 16
    joints = re.findall(r"^\s*(?:ROOT|JOINT) (\S+)$", text, flags=re.M)
    assert joints and sorted(joints) == sorted(NAME_PRESETS["conventional"])
    assert text.count("End Site") == len(LEAVES)
    for i, line in enumerate(lines):
        if line.strip() == "End Site":
            assert np.linalg.norm([float(v) for v in lines[i + 2].split()[1:]]) > 1.0
        if line.strip().startswith(("ROOT", "JOINT", "End")):
            assert lines[i + 1].strip() == "{"
    data_lines = lines[lines.index("MOTION") + 3:-1]
    assert len(data_lines) == 12 and all(len(ln.split()) == 6 + 3 * 16 for ln in data_lines)
    assert all(re.fullmatch(r"-?\d+\.\d{6}", v) for v in data_lines[3].split())


def test_euler_angles_are_continuous_and_mean_the_same_rotation():
    motion = generated_motion(n_frames=200)
    data = read_bvh_text(bvh_text(motion))
    angles = data.motion[:, 3:]
    assert np.abs(np.diff(angles, axis=0)).max() < 60.0   # three full turns, no 360 jumps
    zxy = data.motion[:, 3:6]
    root = Rotation.from_euler("ZXY", zxy, degrees=True).as_matrix()
    assert np.allclose(root, matrices_from_rotvecs(motion.local_rotations[:, 0]), atol=1e-6)


def read_bvh_text(text):
    from recon.bvh import parse_bvh
    return parse_bvh(text)


def test_continuous_euler_keeps_the_rotation():
    rng = np.random.default_rng(5)
    mats = Rotation.random(50, random_state=rng).as_matrix().reshape(50, 1, 3, 3)
    raw = euler_from_matrices(mats)
    smooth = continuous_euler(raw)
    back = Rotation.from_euler("ZXY", smooth[:, 0][:, [2, 0, 1]], degrees=True).as_matrix()
    assert np.allclose(back, mats[:, 0], atol=1e-9)


def test_euler_extraction_by_hand_and_at_gimbal_lock():
    rng = np.random.default_rng(2)
    angles = rng.uniform([-89, -179, -179], [89, 179, 179], size=(100, 3))
    assert np.allclose(euler_from_matrices(matrices_from_euler(angles)), angles, atol=1e-8)
    locked = matrices_from_euler(np.array([[90.0, 30.0, 40.0], [-90.0, -20.0, 10.0]]))
    assert np.allclose(matrices_from_euler(euler_from_matrices(locked)), locked, atol=1e-9)


def test_leaves_have_zero_rotation_channels():
    data = read_bvh_text(bvh_text(generated_motion(n_frames=5), names="monocap"))
    cols = data.channel_columns()
    for leaf in LEAVES:
        assert np.all(data.motion[:, cols[data.index(leaf)]] == 0.0)
    assert set(data.names) == set(JOINTS)


def test_unknown_options_list_the_choices(tmp_path):
    with pytest.raises(BvhWriteError, match="cm, m"):
        write_bvh(tmp_path / "x.bvh", generated_motion(5), units="inch")
    with pytest.raises(BvhWriteError, match="conventional"):
        write_bvh(tmp_path / "x.bvh", generated_motion(5), names="mixamo")
    broken = generated_motion(5)
    rotations = broken.local_rotations.copy()
    rotations[2, 3] = np.nan
    with pytest.raises(BvhWriteError, match="frame 2"):
        write_bvh(tmp_path / "x.bvh", Motion(broken.skeleton, broken.root_positions,
                                             rotations, broken.fps))
    assert not list(tmp_path.iterdir())
