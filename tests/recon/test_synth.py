"""Synthesized input: a shared clip end to end, the camera placement, the CLI, bad inputs."""

import json
import re
from pathlib import Path

import numpy as np
import pybvh
import pytest

from app.cli import main
from recon.bvh import read_bvh
from recon.bvh_write import NAME_PRESETS
from recon.camera import focal_from_fov
from recon.retarget import RetargetError
from recon.skeleton import JOINT_INDEX, JOINTS, PARENTS
from recon.synth import MARGIN_FRACTION, SynthError, camera_for_clip, synthesize
from recon.tracks import read_tracks

MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"
WALK = MOCAP / "cmu_cgspeed_mb" / "02_01_walk.bvh"
KICK = MOCAP / "cmu_cgspeed_daz" / "10_01_soccer_kick.bvh"


@pytest.fixture(scope="module")
def walk():
    return synthesize(WALK, fps=20.0, noise_px=1.0, drop_rate=0.1, seed=3)


def _bones(positions):
    return np.linalg.norm(positions[:, 1:] - positions[:, list(PARENTS[1:])], axis=2)


def test_walk_end_to_end(walk):
    source = read_bvh(WALK)
    expected_frames = int((source.n_frames - 2) / source.fps * 20) + 1   # T-pose skipped
    assert walk.tracks.n_frames == expected_frames and walk.tracks.fps == 20.0
    assert walk.info["skipped_tpose_frames"] == 1
    assert walk.info["fit_max_error_m"] < 0.02
    assert np.allclose(_bones(walk.positions_world), _bones(walk.positions_world)[0], atol=1e-9)
    assert np.allclose(walk.camera.project(walk.positions_camera), walk.points_clean)
    assert np.allclose(walk.camera.camera_points_from_world(walk.positions_world),
                       walk.positions_camera)
    assert walk.camera.focal_px == pytest.approx(focal_from_fov(640))


def test_noise_and_drops(walk):
    seen = walk.tracks.confidence > 0
    assert abs(1 - seen.mean() - 0.1) < 0.03
    residual = (walk.tracks.points - walk.points_clean)[seen]
    assert np.std(residual) == pytest.approx(1.0, rel=0.1)
    assert np.all(np.isnan(walk.tracks.points[~seen]))


def test_camera_in_front_and_clip_inside_the_margin(walk):
    cam = walk.camera
    p = walk.positions_world
    forward = np.cross(p[0, JOINT_INDEX["l_hip"]] - p[0, JOINT_INDEX["r_hip"]], [0, 1, 0])
    forward_cam = cam.camera_from_world[:3, :3] @ (forward / np.linalg.norm(forward))
    assert forward_cam[2] < -0.9                    # the subject faces the camera
    px = walk.points_clean
    # Facing the camera, the subject's left appears on the right of the image.
    assert px[0, JOINT_INDEX["l_shoulder"], 0] > px[0, JOINT_INDEX["r_shoulder"], 0]
    assert px[0, JOINT_INDEX["head"], 1] < px[0, JOINT_INDEX["l_ankle"], 1]   # upright
    mx, my = MARGIN_FRACTION * 640, MARGIN_FRACTION * 480
    assert np.all((px[..., 0] >= mx - 1e-6) & (px[..., 0] <= 639 - mx + 1e-6))
    assert np.all((px[..., 1] >= my - 1e-6) & (px[..., 1] <= 479 - my + 1e-6))


def test_default_distance_is_the_nearest_that_fits(walk):
    p = walk.positions_world
    cam = camera_for_clip(p)
    assert np.allclose(cam.camera_from_world, walk.camera.camera_from_world)   # pure
    distance = walk.info["camera_distance_m"]
    closer = camera_for_clip(p, distance=0.97 * distance)
    px = closer.project(closer.camera_points_from_world(p))
    margin = MARGIN_FRACTION * np.array([640, 480])
    outside = (px < margin - 1e-6) | (px > np.array([639, 479]) - margin + 1e-6)
    assert outside.any()


def test_azimuth_moves_the_camera_to_the_subjects_left(walk):
    p = walk.positions_world
    left = p[0, JOINT_INDEX["l_hip"]] - p[0, JOINT_INDEX["r_hip"]]
    cam = camera_for_clip(p, distance=6.0, azimuth=90.0, elevation=0.0)
    centre = -cam.camera_from_world[:3, :3].T @ cam.camera_from_world[:3, 3]
    aim = (p.reshape(-1, 3).min(0) + p.reshape(-1, 3).max(0)) / 2
    direction = (centre - aim) / np.linalg.norm(centre - aim)
    assert direction @ (left / np.linalg.norm(left)) > 0.95


def test_resampling_keeps_bones_rigid():
    result = synthesize(KICK, fps=30.0)
    assert result.tracks.fps == 30.0
    bones = _bones(result.positions_world)
    assert np.allclose(bones, bones[0], atol=1e-9)
    assert result.info["joint_map"].startswith("cgspeed Daz")


def test_cli_writes_tracks_truth_and_bvh(tmp_path):
    out = tmp_path / "walk.csv"
    truth_path = tmp_path / "walk.json"
    bvh_path = tmp_path / "fit.bvh"
    code = main(["synth", str(WALK), "-o", str(out), "--truth-out", str(truth_path),
                 "--fps", "10", "--bvh-out", str(bvh_path), "--units", "m",
                 "--bvh-names", "monocap", "--noise-px", "0.5", "--seed", "1"])
    assert code == 0
    tracks = read_tracks(out)
    truth = json.loads(truth_path.read_text())
    assert {"joints", "fps", "camera", "positions_camera", "bone_lengths",
            "points_2d_clean"} <= set(truth)
    assert truth["joints"] == list(JOINTS) and truth["fps"] == 10.0
    assert set(truth["camera"]) >= {"focal_px", "width", "height", "cx", "cy",
                                    "camera_from_world"}
    cam_points = np.array(truth["positions_camera"])
    assert cam_points.shape == (tracks.n_frames, 17, 3) and np.all(cam_points[..., 2] > 0)
    data = read_bvh(bvh_path)
    ours = data.positions()[:, [data.names.index(n) for n in NAME_PRESETS["monocap"]]]
    world = np.array(truth["positions_world"])
    assert np.abs(ours - world).max() < 1e-5
    m = np.array(truth["camera"]["camera_from_world"])
    assert np.abs(ours @ m[:3, :3].T + m[:3, 3] - cam_points).max() < 1e-5
    reference = pybvh.read_bvh_file(bvh_path)
    theirs = reference.joint_positions()[:, [reference.joint_names.index(n) for n in JOINTS]]
    assert np.abs(theirs - world).max() < 1e-5
    assert truth["bone_lengths"]["l_elbow"] == pytest.approx(
        np.linalg.norm(world[0, 6] - world[0, 5]), abs=1e-5)


@pytest.mark.parametrize("clip", sorted(MOCAP.rglob("*.bvh")), ids=lambda p: p.name)
def test_every_shared_clip_synthesizes(clip):
    result = synthesize(clip, fps=20.0, noise_px=1.0)
    assert result.tracks.n_frames >= 50
    assert result.info["fit_max_error_m"] < 0.07 and result.info["fit_mean_error_m"] < 0.006
    assert result.info["labels_outside_image"] == 0 and result.tracks.visible.all()
    bones = _bones(result.positions_world)
    assert np.allclose(bones, bones[0], atol=1e-9)
    assert np.all(result.positions_camera[..., 2] > 1.0)


def test_bad_inputs(tmp_path, capsys):
    with pytest.raises(SynthError, match="fps"):
        synthesize(WALK, fps=0.0)
    with pytest.raises(SynthError, match="behind"):
        synthesize(MOCAP / "cmu_cgspeed_mb" / "01_01_forward_jumps_turn_around.bvh",
                   distance=0.5)
    code = main(["synth", str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "t.csv"),
                 "--truth-out", str(tmp_path / "t.json")])
    assert code == 2 and "does not exist" in capsys.readouterr().err
    names = iter(range(1000))
    odd = re.sub(r"(ROOT|JOINT) (\S+)", lambda m: f"{m.group(1)} bone{next(names)}",
                 WALK.read_text())
    (tmp_path / "odd.bvh").write_text(odd)
    with pytest.raises(RetargetError, match="--joint-map"):
        synthesize(tmp_path / "odd.bvh")
    assert not (tmp_path / "t.csv").exists()
