"""`monocap run`: a video to BVH in one go, and clear failures that leave nothing behind."""

from pathlib import Path

import cv2
import numpy as np

from app.cli import main
from recon.bvh import read_bvh
from recon.tracks import read_tracks

SAMPLE = Path(__file__).resolve().parents[2] / "sample_videos" / "kick.mp4"


def _first_frames(src: Path, dst: Path, n: int) -> None:
    cap = cv2.VideoCapture(str(src))
    out = cv2.VideoWriter(str(dst), cv2.VideoWriter_fourcc(*"mp4v"), 20.0, (640, 480))
    for _ in range(n):
        ok, frame = cap.read()
        assert ok
        out.write(frame)
    out.release()
    cap.release()


def test_run_turns_a_video_into_bvh_tracks_and_report(tmp_path):
    video = tmp_path / "kick20.mp4"
    _first_frames(SAMPLE, video, 20)
    out = tmp_path / "kick.bvh"
    assert main(["run", str(video), "-o", str(out)]) == 0
    bvh = read_bvh(out)
    assert bvh.motion.shape[0] == 20 and len(bvh.names) == 17
    tracks = read_tracks(tmp_path / "kick.tracks.csv")
    assert tracks.n_frames == 20 and tracks.visible[0].all()
    assert (tmp_path / "kick.report.json").stat().st_size > 0
    positions = bvh.positions()
    head, hips = bvh.names.index("Head"), bvh.names.index("Hips")
    assert np.all(positions[:, head, 1] > positions[:, hips, 1])   # stands up, Y up


def test_run_starts_where_the_subject_is_in_view(tmp_path):
    video = tmp_path / "late.mp4"
    out = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 20.0, (640, 480))
    for _ in range(3):                                    # an empty room first
        out.write(np.full((480, 640, 3), 90, np.uint8))
    cap = cv2.VideoCapture(str(SAMPLE))
    for _ in range(20):
        out.write(cap.read()[1])
    out.release()
    cap.release()
    assert main(["run", str(video), "-o", str(tmp_path / "late.bvh")]) == 2
    assert main(["run", str(video), "-o", str(tmp_path / "late.bvh"), "--start-frame", "3"]) == 0
    assert read_bvh(tmp_path / "late.bvh").motion.shape[0] == 20


def test_run_on_a_missing_video_fails_clearly_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x.bvh"
    assert main(["run", str(tmp_path / "nope.mp4"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "nope.mp4" in err
    assert list(tmp_path.iterdir()) == []
