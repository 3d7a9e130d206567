"""`monocap render` on a short mocap clip: video, true tracks and truth agree; no half files."""

import json
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from app.commands import render as render_command
from recon.camera import Camera
from recon.synth import camera_for_clip, synthesize
from recon.tracks import read_tracks
from tracking.markers import load_markers
from tracking.render_video import RenderCancelled

MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"
CLIP = MOCAP / "cmu_cgspeed_mb" / "02_01_walk.bvh"


def _decoded_frames(path: Path) -> list:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("render")
    code = main(["render", str(CLIP), "-o", str(out / "walk.mp4"), "--tracks-out",
                 str(out / "walk.csv"), "--truth-out", str(out / "walk.json"), "--start", "0.5",
                 "--duration", "0.4", "--azimuth", "30", "--seed", "5"])
    assert code == 0
    return out


def test_video_tracks_and_truth_agree(rendered):
    frames = _decoded_frames(rendered / "walk.mp4")
    tracks = read_tracks(rendered / "walk.csv")
    truth = json.loads((rendered / "walk.json").read_text())
    assert len(frames) == tracks.n_frames == len(truth["positions_camera"]) == 8
    assert frames[0].shape == (480, 640, 3) and tracks.fps == truth["fps"] == 20
    camera = Camera.from_dict(truth["camera"])
    projected = camera.project(np.array(truth["positions_camera"]))
    visible = np.array(truth["label_visible"], dtype=bool)
    assert np.array_equal(tracks.confidence == 1, visible) and visible.mean() > 0.7
    np.testing.assert_allclose(tracks.points[visible], projected[visible], atol=2e-3)
    np.testing.assert_allclose(truth["points_2d_clean"], projected, atol=1e-3)


def test_labels_show_their_colour_where_the_tracks_say(rendered):
    frames = _decoded_frames(rendered / "walk.mp4")
    tracks = read_tracks(rendered / "walk.csv")
    markers = load_markers()
    for f in (0, len(frames) - 1):
        hsv = cv2.cvtColor(frames[f], cv2.COLOR_BGR2HSV)
        for j in np.flatnonzero(tracks.confidence[f] == 1):
            u, v = np.round(tracks.points[f, j]).astype(int)
            label = markers.label_of(markers.joints[j])
            assert label.hsv.contains(hsv[v, u]), (f, markers.joints[j], hsv[v, u])


def test_same_options_same_camera_as_synth():
    plan = render_command.plan_render(CLIP, azimuth=30.0, elevation=10.0)
    synth = synthesize(CLIP, azimuth=30.0, elevation=10.0)
    np.testing.assert_allclose(plan.camera.camera_from_world, synth.camera.camera_from_world)
    np.testing.assert_allclose(plan.positions_camera, synth.positions_camera)


def test_a_cut_is_framed_by_synths_placement_rule(rendered):
    truth = json.loads((rendered / "walk.json").read_text())
    synth = synthesize(CLIP)
    first = truth["start_frame"]
    assert first == 10
    kept = synth.positions_world[first:first + 8]
    camera = camera_for_clip(kept, azimuth=30.0)
    np.testing.assert_allclose(truth["camera"]["camera_from_world"], camera.camera_from_world,
                               atol=1e-9)
    np.testing.assert_allclose(truth["positions_world"], kept, atol=1e-5)


def test_interrupted_render_leaves_no_file(tmp_path, monkeypatch):
    original = render_command.iter_rendered_frames

    def interrupted(*args, **kwargs):
        for index, rendered in enumerate(original(*args, **kwargs)):
            if index == 2:
                raise KeyboardInterrupt
            yield rendered

    monkeypatch.setattr(render_command, "iter_rendered_frames", interrupted)
    code = main(["render", str(CLIP), "-o", str(tmp_path / "v.mp4"), "--tracks-out",
                 str(tmp_path / "t.csv"), "--truth-out", str(tmp_path / "t.json"),
                 "--duration", "0.5"])
    assert code == 130
    assert list(tmp_path.iterdir()) == []


def test_cancelled_job_leaves_no_file(tmp_path):
    plan = render_command.plan_render(CLIP, duration=0.5)
    cancel = threading.Event()
    colours = render_command.label_colours(None)
    with pytest.raises(RenderCancelled):
        for index, _ in render_command.iter_render_job(plan, tmp_path / "v.mp4", colours,
                                                       cancel=cancel):
            if index == 1:
                cancel.set()
    assert list(tmp_path.iterdir()) == []


def test_a_start_past_the_end_is_an_error(tmp_path, capsys):
    code = main(["render", str(CLIP), "-o", str(tmp_path / "v.mp4"), "--start", "100"])
    assert code == 2
    assert "choose a start inside the clip" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
