"""`monocap track` and `monocap calibrate` from the command line."""

import numpy as np

from app.cli import main
from recon.skeleton import JOINTS
from recon.tracks import read_start_frame, read_tracks
from tracking.markers import load_markers
from tracking.synthetic import figure_positions, write_disc_video

MARKERS = load_markers()
COLOURS = np.array([MARKERS.display_bgr(j) for j in MARKERS.joints])


def figure_video(path, n_frames=20, seed=0, visible=None):
    truth = figure_positions(MARKERS.joints, n_frames, seed=seed)
    write_disc_video(path, truth, COLOURS, radius=5, visible=visible, seed=seed)
    return truth


def test_track_writes_the_tracks_file(tmp_path, capsys):
    truth = figure_video(tmp_path / "v.mp4")
    assert main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t.csv")]) == 0
    tracks = read_tracks(tmp_path / "t.csv")
    assert (tracks.width, tracks.height, tracks.fps) == (640, 480, 20)
    order = [MARKERS.joints.index(j) for j in JOINTS]
    assert np.linalg.norm(tracks.points - truth[:, order], axis=2).max() < 1.0
    assert "20 frames" in capsys.readouterr().err


def test_track_reports_a_missing_video(tmp_path, capsys):
    assert main(["track", str(tmp_path / "none.mp4"), "-o", str(tmp_path / "t.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "t.csv").exists()


def test_track_names_labels_missing_in_the_first_frame(tmp_path, capsys):
    visible = np.ones((20, 17), bool)
    visible[0, MARKERS.joints.index("head")] = False
    figure_video(tmp_path / "v.mp4", visible=visible)
    assert main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t.csv")]) == 2
    assert "head" in capsys.readouterr().err


def test_track_from_a_start_frame_where_the_subject_is_in_view(tmp_path, capsys):
    visible = np.ones((20, 17), bool)
    visible[:4] = False                       # nobody in view for the first 4 frames
    truth = figure_video(tmp_path / "v.mp4", visible=visible)
    assert main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t.csv")]) == 2
    assert "--start-frame N" in capsys.readouterr().err
    assert main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t.csv"),
                 "--start-frame", "4", "--end-frame", "15"]) == 0
    assert "video frames 4 to 14" in capsys.readouterr().err
    assert read_start_frame(tmp_path / "t.csv") == 4
    tracks = read_tracks(tmp_path / "t.csv")
    order = [MARKERS.joints.index(j) for j in JOINTS]
    assert tracks.n_frames == 11
    assert np.linalg.norm(tracks.points - truth[4:15, order], axis=2).max() < 1.0
    assert main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "u.csv"),
                 "--start-frame", "20"]) == 2
    assert "has 20 frames; it cannot start at frame 20" in capsys.readouterr().err
    assert not (tmp_path / "u.csv").exists()


def test_track_fills_a_short_gap_at_lower_confidence(tmp_path):
    visible = np.ones((20, 17), bool)
    visible[8:10, MARKERS.joints.index("chest")] = False
    figure_video(tmp_path / "v.mp4", visible=visible)
    main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t.csv"), "--max-gap", "3"])
    chest = JOINTS.index("chest")
    confidence = read_tracks(tmp_path / "t.csv").confidence[:, chest]
    assert (0 < confidence[8:10]).all() and (confidence[8:10] < 1).all()
    main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t0.csv"), "--max-gap", "0"])
    assert (read_tracks(tmp_path / "t0.csv").confidence[8:10, chest] == 0).all()


def test_calibrate_then_track_with_the_new_markers(tmp_path, capsys):
    truth = figure_video(tmp_path / "v.mp4", seed=2)
    rows = ["joint,x,y"] + [f"{j},{x:.1f},{y:.1f}" for j, (x, y) in zip(MARKERS.joints, truth[3])]
    (tmp_path / "points.csv").write_text("\n".join(rows) + "\n")
    assert main(["calibrate", str(tmp_path / "v.mp4"), "--frame", "3", "--points",
                 str(tmp_path / "points.csv"), "-o", str(tmp_path / "m.toml")]) == 0
    calibrated = load_markers(tmp_path / "m.toml")
    assert len(calibrated.labels) == len(MARKERS.labels)
    assert main(["track", str(tmp_path / "v.mp4"), "-o", str(tmp_path / "t.csv"),
                 "--markers", str(tmp_path / "m.toml")]) == 0
    assert (read_tracks(tmp_path / "t.csv").confidence == 1).all()


def test_calibrate_reports_a_frame_that_does_not_exist(tmp_path, capsys):
    figure_video(tmp_path / "v.mp4")
    (tmp_path / "points.csv").write_text("joint,x,y\nhead,1,1\n")
    assert main(["calibrate", str(tmp_path / "v.mp4"), "--frame", "500", "--points",
                 str(tmp_path / "points.csv"), "-o", str(tmp_path / "m.toml")]) == 2
    assert "no frame 500" in capsys.readouterr().err
