"""Skeleton, forward kinematics, camera and tracks file against hand-computed cases."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recon.camera import Camera, look_at, project_points
from recon.kinematics import (euler_from_matrices, forward_kinematics, matrices_from_euler,
                              matrices_from_rotvecs, rotvecs_from_matrices)
from recon.skeleton import (JOINT_INDEX, JOINTS, PARENTS, default_skeleton, rest_positions,
                            skeleton_from_positions)
from recon.tracks import Tracks, TracksError, read_tracks, write_tracks


def test_tree_shape():
    assert len(JOINTS) == 17 and PARENTS[0] == -1
    assert JOINTS[PARENTS[JOINT_INDEX["l_shoulder"]]] == "chest"
    assert JOINTS[PARENTS[JOINT_INDEX["r_hip"]]] == "pelvis"


def test_rest_pose_is_upright_t_pose_facing_z():
    rest = rest_positions(default_skeleton(1.75))
    assert rest[JOINT_INDEX["head"], 1] > rest[JOINT_INDEX["pelvis"], 1] > rest[JOINT_INDEX["l_knee"], 1]
    assert rest[JOINT_INDEX["l_wrist"], 0] > 0.5 and rest[JOINT_INDEX["r_wrist"], 0] < -0.5
    assert np.allclose(rest[:, 2], 0)
    assert rest[JOINT_INDEX["l_ankle"], 1] == pytest.approx(0.039 * 1.75, abs=1e-9)


def test_elbow_bend_by_hand():
    sk = default_skeleton(1.75)
    rot = np.zeros((1, 17, 3))
    rot[0, JOINT_INDEX["l_elbow"]] = [0, np.radians(-90), 0]   # left elbow: forearm forward
    rot[0, JOINT_INDEX["r_knee"]] = [np.radians(90), 0, 0]     # right knee: shin backward
    pos = forward_kinematics(sk, np.zeros((1, 3)), rot)[0]
    fore = pos[JOINT_INDEX["l_wrist"]] - pos[JOINT_INDEX["l_elbow"]]
    shin = pos[JOINT_INDEX["r_ankle"]] - pos[JOINT_INDEX["r_knee"]]
    assert np.allclose(fore, [0, 0, 0.146 * 1.75], atol=1e-12)
    assert np.allclose(shin, [0, 0, -0.246 * 1.75], atol=1e-12)


def test_fk_matches_scipy_composition():
    rng = np.random.default_rng(1)
    sk = default_skeleton(1.6)
    rv = rng.normal(scale=0.6, size=(5, 17, 3))
    root = rng.normal(size=(5, 3))
    pos = forward_kinematics(sk, root, rv)
    for f in range(5):
        world = [None] * 17
        ref = np.zeros((17, 3))
        for j in range(17):
            r = Rotation.from_rotvec(rv[f, j])
            if PARENTS[j] < 0:
                world[j], ref[j] = r, root[f]
            else:
                p = PARENTS[j]
                world[j] = world[p] * r
                ref[j] = ref[p] + world[p].apply(np.array(sk.offsets[j]))
        assert np.allclose(pos[f], ref, atol=1e-12)


def test_euler_convention_is_scipy_intrinsic_zxy():
    angles = np.array([[10.0, -20.0, 30.0], [80.0, 5.0, -120.0]])
    ref = Rotation.from_euler("ZXY", angles[:, [2, 0, 1]], degrees=True).as_matrix()
    assert np.allclose(matrices_from_euler(angles), ref)
    assert np.allclose(euler_from_matrices(ref), angles)
    assert np.allclose(matrices_from_rotvecs(np.zeros(3)), np.eye(3))


def test_rotvecs_from_matrices_is_scipy_bit_for_bit():
    rng = np.random.default_rng(5)
    rv = Rotation.random(3000, random_state=6).as_rotvec()
    unit = rv / np.linalg.norm(rv, axis=1, keepdims=True)
    rv[:500] *= 10.0 ** rng.uniform(-12, -2, (500, 1))                   # small angles
    rv[500:1000] = unit[500:1000] * (np.pi - 10.0 ** rng.uniform(-12, -1, (500, 1)))
    mats = np.concatenate([matrices_from_rotvecs(rv), matrices_from_euler(np.column_stack(
        [rng.choice([-90.0, 90.0], 42), rng.uniform(-180, 180, (42, 2))])), np.eye(3)[None]])
    ref = Rotation.from_matrix(mats).as_rotvec()
    np.testing.assert_array_equal(rotvecs_from_matrices(mats), ref)
    np.testing.assert_array_equal(rotvecs_from_matrices(mats.reshape(-1, 17, 3, 3)),
                                  ref.reshape(-1, 17, 3))
    # Not quite rotations: scipy orthogonalises them.
    off = mats[:17] * (1 + 1e-9)
    np.testing.assert_array_equal(rotvecs_from_matrices(off), Rotation.from_matrix(off).as_rotvec())


def test_projection_by_hand():
    assert np.allclose(project_points([0.5, -0.25, 2.0], 500.0, 320.0, 240.0), [445.0, 177.5])
    cam = Camera.default()
    assert cam.focal_px == pytest.approx(320 / np.tan(np.radians(30)))
    assert (cam.cx, cam.cy) == (319.5, 239.5)


def test_look_at_puts_target_on_axis_and_keeps_up_up():
    target = np.array([0.3, 1.0, -0.2])
    m = look_at(target, 4.0, azimuth_deg=30.0, elevation_deg=10.0)
    cam_pt = m[:3, :3] @ target + m[:3, 3]
    assert np.allclose(cam_pt, [0, 0, 4.0])
    above = m[:3, :3] @ (target + [0, 1, 0]) + m[:3, 3]
    assert above[1] < 0  # world up is image up (camera y is down)
    front = look_at(np.zeros(3), 3.0)
    # facing the camera, the subject's left (+X) shows on the image's right
    assert np.allclose(front[:3, :3] @ [1, 0, 0], [1, 0, 0])


def test_skeleton_from_positions_measures_bones():
    sk = default_skeleton(1.8)
    pos = forward_kinematics(sk, np.zeros((3, 3)), np.random.default_rng(2).normal(scale=.4, size=(3, 17, 3)))
    fit = skeleton_from_positions(pos)
    assert np.allclose(fit.bone_lengths, sk.bone_lengths)


def test_tracks_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 640, size=(4, 17, 2))
    conf = np.ones((4, 17))
    conf[1, 3] = 0
    conf[2, 5] = 0.5
    path = tmp_path / "t.csv"
    write_tracks(path, Tracks(pts, conf, fps=25))
    back = read_tracks(path)
    assert back.fps == 25 and back.n_frames == 4
    assert np.isnan(back.points[1, 3]).all() and back.confidence[2, 5] == 0.5
    ok = conf > 0
    assert np.allclose(back.points[ok], pts[ok], atol=5e-4)


@pytest.mark.parametrize("row, message", [
    ("0,pelvis,1,2", "line 5: expected 5"),
    ("0,nose,1,2,1", "line 5: unknown joint 'nose'"),
    ("x,pelvis,1,2,1", "line 5: frame 'x'"),
    ("0,pelvis,,,1", "line 5: confidence is 1.0 but x or y is empty"),
    ("0,pelvis,1,2,7", "line 5: confidence 7.0"),
])
def test_bad_tracks_rows_name_their_line(tmp_path, row, message):
    path = tmp_path / "bad.csv"
    path.write_text(f"# width=640\n# height=480\n# fps=20\nframe,joint,x,y,confidence\n{row}\n")
    with pytest.raises(TracksError, match=message):
        read_tracks(path)


def test_atomic_write_leaves_no_part_file_and_normal_mode(tmp_path):
    import os
    import stat
    from recon.atomic import atomic_text
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_text(target) as out:
            out.write("half")
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    with atomic_text(target) as out:
        out.write("whole\n")
    assert target.read_text() == "whole\n"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask
