"""First frame: pose file, 3D positions with a depth re-fit, auto-init."""

import json

import numpy as np
import pytest

from recon.camera import Camera
from recon.mtp.init import (FirstFrameError, auto_init, first_frame_from_3d,
                            first_frame_from_pose_file, write_pose_file)
from recon.skeleton import JOINTS

from .mtp_synthetic import make_clip, turned_squat


def test_pose_file_round_trip(tmp_path):
    clip = make_clip(2, seed=1)
    write_pose_file(tmp_path / "p.json", clip.skeleton, clip.root[0], clip.rotations[0])
    ff = first_frame_from_pose_file(tmp_path / "p.json")
    assert np.allclose(ff.positions(), clip.positions[0], atol=1e-9)
    data = json.loads((tmp_path / "p.json").read_text())
    data["rotation_format"] = "euler_zxy_deg"
    data["local_rotations"] = {n: [0.0, 0.0, 0.0] for n in JOINTS}
    (tmp_path / "e.json").write_text(json.dumps(data))
    assert np.allclose(first_frame_from_pose_file(tmp_path / "e.json").rotations, 0)


def test_pose_file_errors(tmp_path):
    with pytest.raises(FirstFrameError, match="does not exist"):
        first_frame_from_pose_file(tmp_path / "none.json")
    (tmp_path / "v.json").write_text(json.dumps({"schema_version": 7}))
    with pytest.raises(FirstFrameError, match="schema_version"):
        first_frame_from_pose_file(tmp_path / "v.json")


def test_first_frame_from_3d_fits_posture_and_refits_depth(tmp_path):
    clip = make_clip(2, seed=2, focal_px=600.0)
    # The reconstructor assumes a focal 20 % longer: the subject must move away.
    cam = Camera.default(focal_px=720.0)
    path = tmp_path / "f.json"
    order = list(reversed(JOINTS))
    path.write_text(json.dumps({"joints": order, "positions":
                                clip.positions[0][[JOINTS.index(n) for n in order]].tolist()}))
    ff = first_frame_from_3d(path, clip.points_2d[0], cam)
    rel = ff.positions() - ff.root
    truth = clip.positions[0] - clip.root[0]
    assert np.abs(rel - truth).max() < 0.03
    assert ff.root[2] == pytest.approx(clip.root[0, 2] * 1.2, rel=0.03)
    res = np.linalg.norm(cam.project(ff.positions()) - clip.points_2d[0], axis=1)
    assert res.mean() < 2.0


def test_first_frame_from_3d_rejects_wrong_names(tmp_path):
    path = tmp_path / "f.json"
    path.write_text(json.dumps({"joints": ["hips"] + list(JOINTS[1:]),
                                "positions": np.ones((17, 3)).tolist()}))
    with pytest.raises(FirstFrameError, match="hips"):
        first_frame_from_3d(path, np.zeros((17, 2)), Camera.default())


def test_auto_init_lands_near_the_truth_and_names_ambiguities():
    clip = make_clip(8, seed=3, amplitude_deg=10)
    ff = auto_init(clip.points_2d, clip.confidence, clip.camera, 1.75)
    rel = ff.positions() - ff.root
    truth = clip.positions[0] - clip.root[0]
    torso = [0, 1, 2, 3, 4]
    assert np.linalg.norm(rel[torso] - truth[torso], axis=1).mean() < 0.05
    assert abs(ff.root[2] - clip.root[0, 2]) < 0.3
    assert set(ff.ambiguous_limbs) <= {"l_arm", "r_arm", "l_leg", "r_leg"}


def test_auto_init_needs_labels():
    clip = make_clip(6, seed=4)
    conf = clip.confidence.copy()
    conf[:4, :10] = 0               # missing in frame 0 and in the 3 frames it may borrow from
    with pytest.raises(FirstFrameError, match=r"missing: \['pelvis', 'waist'"):
        auto_init(clip.points_2d, conf, clip.camera)


def test_auto_init_borrows_a_label_missing_in_frame_0_from_the_next_frames():
    from recon.mtp.auto import BORROWED_CONFIDENCE, borrowed_frame0
    clip = make_clip(8, seed=3, amplitude_deg=10)
    points, conf = clip.points_2d.copy(), clip.confidence.copy()
    conf[0, 0] = 0                       # the pelvis hidden in frame 0 ...
    points[0, 0] = np.nan
    conf[:3, 6] = 0                      # ... and the left elbow in frames 0-2
    filled, filled_conf, borrowed = borrowed_frame0(points, conf)
    assert borrowed == {"pelvis": 1, "l_elbow": 3}
    np.testing.assert_array_equal(filled[0, [0, 6]], [points[1, 0], points[3, 6]])
    assert filled_conf[0, 0] == BORROWED_CONFIDENCE and np.isnan(points[0, 0]).all()  # a copy
    np.testing.assert_array_equal(filled[1:], points[1:])
    ff = auto_init(points, conf, clip.camera, 1.75)
    assert "frame 0's pelvis from frame 1, l_elbow from frame 3" in ff.source
    # the borrowed labels are 2 and 9 px from where frame 0 has them: the torso lands
    # within 10 cm of the truth (5 cm with every label, above)
    rel, truth = ff.positions() - ff.root, clip.positions[0] - clip.root[0]
    assert np.linalg.norm(rel[:5] - truth[:5], axis=1).mean() < 0.1
    assert abs(ff.root[2] - clip.root[0, 2]) < 0.3


@pytest.mark.parametrize("turn", [-30.0, 30.0])
def test_auto_init_finds_which_way_a_subject_who_stays_turned_faces(turn):
    from recon.mtp.auto import widened
    from recon.skeleton import JOINT_INDEX
    camera, skeleton, positions = turned_squat(turn)
    points = camera.project(positions)
    # proportions measured from this clip see the hips and shoulders cos(turn) as wide
    narrow = widened(skeleton, np.cos(np.radians(turn)))
    ff = auto_init(points, np.ones(points.shape[:2]), camera, 1.75, skeleton=narrow)
    hips = lambda p: p[JOINT_INDEX["l_hip"]] - p[JOINT_INDEX["r_hip"]]
    got, want = hips(ff.positions()), hips(positions[0])
    assert np.sign(got[2]) == np.sign(want[2]) and abs(got[2]) > 0.3 * abs(want[2])
    assert "turned" in ff.source and ff.turned_deg == pytest.approx(30.0 * np.sign(turn))
