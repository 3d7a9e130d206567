"""The GUI's adapter against the real recon: pose file, reconstruction job, BVH export."""

import json
import threading

import numpy as np
import pytest

from app.gui.pipeline import Pipeline, pose_from_first_frame
from app.gui.results import ReviewData
from app.gui.posing import Pose, default_pose
from recon.bvh import read_bvh
from recon.camera import Camera
from recon.mtp.init import first_frame_from_pose_file
from recon.skeleton import JOINT_INDEX, JOINTS
from recon.tracks import Tracks, read_tracks, write_tracks

CAMERA = Camera.default()


def walking_poses(n_frames: int, seed: int = 0):
    """Return poses of a subject 4.5 m away swinging the arms and a knee, frame by frame."""
    rng = np.random.default_rng(seed)
    base = default_pose().with_root([0.1, 0.05, 4.5])
    base = base.with_angles(JOINT_INDEX["l_shoulder"], [0, 0, -60])
    base = base.with_angles(JOINT_INDEX["r_shoulder"], [0, 0, 60])
    phase = rng.uniform(0, 1)
    poses = []
    for k in range(n_frames):
        s = np.sin(0.3 * k + phase)
        pose = base.with_angles(JOINT_INDEX["l_elbow"], [0, -30 - 20 * s, 0])
        pose = pose.with_angles(JOINT_INDEX["r_knee"], [25 + 15 * s, 0, 0])
        poses.append(pose.with_root(base.root_position + [0.01 * k, 0, 0]))
    return poses


def run_job(job):
    generator, steps = job(threading.Event()), []
    try:
        while True:
            steps.append(next(generator))
    except StopIteration as stop:
        return stop.value, steps


def cancel_after_first_step(job):
    """Run ``job`` one step, set its cancel event, and return what it returns."""
    cancel = threading.Event()
    generator = job(cancel)
    next(generator)
    cancel.set()
    with pytest.raises(StopIteration) as stop:
        while True:
            next(generator)
    return stop.value.value


def test_pose_file_written_by_the_gui_is_the_pose_the_reconstructor_reads(tmp_path):
    pose = walking_poses(1)[0]
    Pipeline().write_pose_file(tmp_path / "pose.json", pose)
    first = first_frame_from_pose_file(tmp_path / "pose.json")
    assert np.allclose(first.positions(), pose.positions(), atol=1e-9)
    assert np.allclose(pose_from_first_frame(first).positions(), pose.positions(), atol=1e-9)


def test_reconstruction_job_recovers_a_known_motion_and_exports_it(tmp_path):
    poses = walking_poses(16)
    truth = np.array([p.positions() for p in poses])
    tracks = Tracks(CAMERA.project(truth), np.ones((16, len(JOINTS))), 640, 480, 20.0)
    write_tracks(tmp_path / "tracks.csv", tracks)
    pipeline = Pipeline()
    pipeline.write_pose_file(tmp_path / "pose.json", poses[0])
    # The paper's mode keeps frame 0 as posed; mtp+ refines it with the rest of the clip.
    job = pipeline.reconstruct_job(str(tmp_path / "tracks.csv"), poses[0], None, "mtp",
                                   tmp_path / "rec.npz", tmp_path / "report.json",
                                   filter_passes=1, cutoff_hz=None)
    review, steps = run_job(job)
    assert steps and steps[-1].done == steps[-1].total
    error_mm = 1000 * np.linalg.norm(review.positions_camera - truth, axis=2)
    # Frame 0 is the operator's pose, so it must come back exactly; the later frames
    # test the reconstructor itself, here only that nothing is mirrored or misplaced.
    assert error_mm[0].max() < 5 and np.nanmean(error_mm) < 100
    assert np.nanmean(review.residual_px) < 2 and np.all(np.isfinite(review.deviation))
    again = ReviewData.load(tmp_path / "rec.npz")
    assert np.allclose(again.positions_world(), review.positions_world())
    assert (tmp_path / "report.json").stat().st_size > 0
    pipeline.export_bvh(tmp_path / "out.bvh", review.motion, "cm", "monocap")
    data = read_bvh(tmp_path / "out.bvh")
    assert set(data.names) == set(JOINTS) and data.motion.shape[0] == 16


def test_cancelled_reconstruction_returns_nothing(tmp_path):
    poses = walking_poses(40)
    truth = np.array([p.positions() for p in poses])
    write_tracks(tmp_path / "tracks.csv",
                 Tracks(CAMERA.project(truth), np.ones((40, 17)), 640, 480, 20.0))
    Pipeline().write_pose_file(tmp_path / "pose.json", poses[0])
    job = Pipeline().reconstruct_job(str(tmp_path / "tracks.csv"), poses[0], None, None,
                                     tmp_path / "rec.npz", tmp_path / "report.json")
    assert cancel_after_first_step(job) is None and not (tmp_path / "rec.npz").exists()


def test_name_presets_come_from_the_bvh_writer():
    presets = Pipeline().bvh_name_presets()
    assert presets[0] == "conventional" and "monocap" in presets


def disc_video(path, n_frames=20):
    """Write a video of the default labels on a 2D stick figure; return the true centres."""
    from tracking.markers import load_markers
    from tracking.synthetic import figure_positions, write_disc_video
    markers = load_markers()
    centres = figure_positions(markers.joints, n_frames, seed=3)
    colours = np.array([markers.display_bgr(name) for name in markers.joints])
    write_disc_video(path, centres, colours, radius=7.0, seed=3)
    return centres


def test_tracking_job_writes_the_tracks_of_a_label_video(tmp_path):
    centres = disc_video(tmp_path / "clip.mp4")
    job = Pipeline().track_job(str(tmp_path / "clip.mp4"), None, tmp_path / "tracks.csv")
    written, steps = run_job(job)
    assert written == str(tmp_path / "tracks.csv")
    assert steps[0].total == 20 and steps[-1].done == 20
    tracks = read_tracks(tmp_path / "tracks.csv")
    error = np.linalg.norm(tracks.points - centres, axis=2)
    assert tracks.n_frames == 20 and np.nanmedian(error) < 1.0


def test_tracking_job_tracks_the_frames_asked_for(tmp_path):
    from recon.tracks import read_start_frame
    centres = disc_video(tmp_path / "clip.mp4")
    job = Pipeline().track_job(str(tmp_path / "clip.mp4"), None, tmp_path / "tracks.csv",
                               start=5, stop=15)
    _, steps = run_job(job)
    assert steps[0].total == 10 and steps[-1].done == 10
    tracks = read_tracks(tmp_path / "tracks.csv")
    assert tracks.n_frames == 10 and read_start_frame(tmp_path / "tracks.csv") == 5
    assert np.nanmedian(np.linalg.norm(tracks.points - centres[5:15], axis=2)) < 1.0


def test_tracking_job_stops_when_cancelled(tmp_path):
    disc_video(tmp_path / "clip.mp4")
    job = Pipeline().track_job(str(tmp_path / "clip.mp4"), None, tmp_path / "tracks.csv")
    assert cancel_after_first_step(job) is None and not (tmp_path / "tracks.csv").exists()


def test_calibration_from_clicks_gives_a_marker_set_that_tracks(tmp_path):
    from tracking.markers import load_markers
    centres = disc_video(tmp_path / "clip.mp4")
    clicks = {name: tuple(centres[2, j] + 0.7) for j, name in enumerate(JOINTS)}  # near the centre
    pipeline = Pipeline()
    path, warnings = pipeline.calibrate(str(tmp_path / "clip.mp4"), 2, clicks,
                                        tmp_path / "markers.toml")
    markers = load_markers(path)
    assert markers.joints == JOINTS and isinstance(warnings, list)
    colours = pipeline.label_colours(path)
    assert colours.shape == (17, 3)
    written, _ = run_job(pipeline.track_job(str(tmp_path / "clip.mp4"), path,
                                            tmp_path / "tracks.csv"))
    tracks = read_tracks(written)
    assert np.nanmedian(np.linalg.norm(tracks.points - centres, axis=2)) < 1.0


def test_first_frame_from_a_truth_file_lands_on_the_labels(tmp_path):
    import json
    pose = walking_poses(1)[0]
    truth = {"joints": list(JOINTS), "positions_camera": [pose.positions().tolist()] * 2}
    (tmp_path / "truth.json").write_text(json.dumps(truth))
    labels = CAMERA.project(pose.positions())
    got = Pipeline().pose_from_3d(tmp_path / "truth.json", labels, CAMERA)
    assert np.linalg.norm(got.projected(CAMERA) - labels, axis=1).mean() < 0.5
    assert np.linalg.norm(got.positions() - pose.positions(), axis=1).mean() < 0.005


def test_reconstruction_starts_from_the_exact_pose_even_with_measured_bone_directions(tmp_path):
    rng = np.random.default_rng(5)
    poses = walking_poses(6)
    bent = poses[0].offsets + rng.normal(0, 0.02, (17, 3))  # not the default directions
    poses = [Pose(bent, p.root_position, p.euler_deg) for p in poses]
    truth = np.array([p.positions() for p in poses])
    write_tracks(tmp_path / "tracks.csv",
                 Tracks(CAMERA.project(truth), np.ones((6, 17)), 640, 480, 20.0))
    review, _ = run_job(Pipeline().reconstruct_job(
        str(tmp_path / "tracks.csv"), poses[0], None, "mtp", tmp_path / "rec.npz",
        tmp_path / "report.json"))
    assert np.linalg.norm(review.positions_camera[0] - truth[0], axis=1).max() < 0.005


def test_auto_pose_solves_the_first_frame_from_the_labels():
    pose = walking_poses(1)[0]
    labels = np.repeat(CAMERA.project(pose.positions())[None], 5, axis=0)
    tracks = Tracks(labels, np.ones((5, 17)), 640, 480, 20.0)
    (solved, ambiguous), steps = run_job(Pipeline().auto_pose_job(tracks, CAMERA, 1.75))
    assert np.linalg.norm(solved.projected(CAMERA) - labels[0], axis=1).mean() < 3.0
    assert set(ambiguous) <= {"l_arm", "r_arm", "l_leg", "r_leg"}
    assert steps and steps[-1].done <= steps[-1].total


def test_auto_pose_probes_the_turns_and_can_be_cancelled():
    poses = walking_poses(30)
    labels = np.array([CAMERA.project(p.positions()) for p in poses])
    tracks = Tracks(labels, np.ones((30, 17)), 640, 480, 20.0)
    (solved, _), steps = run_job(Pipeline().auto_pose_job(tracks, CAMERA, 1.75))
    from recon.auto_probe import PROBE_TURNS_DEG
    assert [s.done for s in steps[1:]] == list(range(1, len(PROBE_TURNS_DEG) + 2))
    assert np.linalg.norm(solved.projected(CAMERA) - labels[0], axis=1).mean() < 3.0
    assert cancel_after_first_step(Pipeline().auto_pose_job(tracks, CAMERA, 1.75)) is None


def test_the_auto_pose_unedited_gives_the_command_lines_motion(tmp_path):
    """The Pose tab's auto pose, reconstructed as solved (``solved``), is `monocap run`'s
    auto-init; the same pose held as an operator's is another reconstruction."""
    from app.commands.reconstruct import DEFAULT_MIN_CONFIDENCE
    from recon.auto_probe import probe_auto_init
    from recon.reconstruct import reconstruct
    poses = walking_poses(24, seed=2)
    truth = np.array([p.positions() for p in poses])
    noise = np.random.default_rng(4).normal(0.0, 1.0, (24, 17, 2))
    tracks = Tracks(CAMERA.project(truth) + noise, np.ones((24, 17)), 640, 480, 20.0)
    write_tracks(tmp_path / "tracks.csv", tracks)
    tracks = read_tracks(tmp_path / "tracks.csv")
    first = probe_auto_init(tracks, CAMERA, None, min_confidence=DEFAULT_MIN_CONFIDENCE)[0]
    cli = reconstruct(tracks, first_frame=first, mode="mtp+",
                      min_confidence=DEFAULT_MIN_CONFIDENCE).positions_camera
    pose = pose_from_first_frame(first)
    out = {}
    for solved in (True, False):
        review, _ = run_job(Pipeline().reconstruct_job(
            str(tmp_path / "tracks.csv"), pose, None, None, tmp_path / f"rec{solved}.npz",
            tmp_path / f"report{solved}.json", height_guessed=True, solved=solved))
        out[solved] = review.positions_camera
    # the same to float32 and the pose's Euler round trip (1e-7 m; 1e-6 in the joints that
    # the skeleton's fit along the rays moves, near a ray's tangent), the held one not
    assert np.abs(out[True] - np.asarray(cli)).max() < 1e-5
    assert np.abs(out[False] - np.asarray(cli)).max() > 1e-3


def test_default_mode_is_the_command_lines(tmp_path):
    from app.commands.reconstruct import DEFAULT_MODE
    poses = walking_poses(6)
    truth = np.array([p.positions() for p in poses])
    write_tracks(tmp_path / "tracks.csv",
                 Tracks(CAMERA.project(truth), np.ones((6, 17)), 640, 480, 20.0))
    review, _ = run_job(Pipeline().reconstruct_job(
        str(tmp_path / "tracks.csv"), poses[0], None, None, tmp_path / "rec.npz",
        tmp_path / "report.json"))
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["mode"] == DEFAULT_MODE == "mtp+"
    assert np.nanmean(np.linalg.norm(review.positions_camera - truth, axis=2)) < 0.03


def test_reconstruction_of_a_guessed_height_may_be_resized_by_the_free_fall(tmp_path,
                                                                            monkeypatch):
    import recon.reconstruct as module
    poses = walking_poses(6)
    truth = np.array([p.positions() for p in poses])
    write_tracks(tmp_path / "tracks.csv",
                 Tracks(CAMERA.project(truth), np.ones((6, 17)), 640, 480, 20.0))
    real, seen = module.reconstruct, []

    def recording(tracks, **kwargs):
        seen.append(kwargs["first_frame"].height_guessed)
        return real(tracks, **kwargs)

    monkeypatch.setattr(module, "reconstruct", recording)
    for guessed in (True, False):
        run_job(Pipeline().reconstruct_job(str(tmp_path / "tracks.csv"), poses[0], None, None,
                                           tmp_path / "rec.npz", tmp_path / "report.json",
                                           height_guessed=guessed))
    assert seen == [True, False]
