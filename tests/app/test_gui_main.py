"""The main window boots, quits, and a reopened project shows the work of the last session."""

import numpy as np
import pytest

from app.cli import build_parser
from app.gui.main_window import MainWindow
from app.gui.posing import default_pose
from app.gui.project import read_project
from recon.skeleton import JOINT_INDEX

from .gui_fakes import FakePipeline, write_video


@pytest.fixture
def config(tmp_path, monkeypatch):
    folder = tmp_path / "config"
    monkeypatch.setenv("MONOCAP_CONFIG_DIR", str(folder))
    return folder


def test_main_window_boots_on_a_video_and_quits(qtbot, tmp_path, config):
    video = write_video(tmp_path / "clip.mp4")
    window = MainWindow(pipeline=FakePipeline(), dialogs=False)
    qtbot.addWidget(window)
    assert window.open_path(video)
    window.show()
    qtbot.waitExposed(window)
    assert window.frame_view.image.image.shape == (480, 640, 3)
    assert window.frame_view.slider.maximum() == 11 and window.last_error is None
    assert window.tabs.tabText(window.tabs.currentIndex()) == "2 Track"
    window.close()
    assert (tmp_path / "clip.monocap.json").is_file()


def tracked_window(qtbot, video):
    """Return a main window on ``video`` whose (fake) tracking has run."""
    window = MainWindow(pipeline=FakePipeline(), dialogs=False)
    qtbot.addWidget(window)
    window.open_path(video)
    with qtbot.waitSignal(window.workspace.tracks_changed, timeout=5000):
        window.track_panel.start()
    return window


def test_work_survives_a_restart(qtbot, tmp_path, config):
    video = write_video(tmp_path / "clip.mp4")
    first = tracked_window(qtbot, video)
    first.tabs.setCurrentIndex(2)
    first.pose_panel.select_joint(JOINT_INDEX["r_knee"])
    first.pose_panel.sliders[0].setValue(70)
    first.workspace.set_frame(0)
    # no close(): a crash must not lose the pose, which was saved when it changed
    second = MainWindow(pipeline=FakePipeline(), dialogs=False)
    qtbot.addWidget(second)
    from app.gui.project import recall_last_project
    assert second.open_path(recall_last_project())
    pose = second.model.project.pose
    assert pose.euler_deg[JOINT_INDEX["r_knee"], 0] == pytest.approx(70)
    assert second.workspace.tracks is not None and second.mode == "pose"
    assert second.frame_view.pose.isVisible()
    first.close()
    second.close()


def test_an_auto_pose_cut_short_by_closing_runs_again_on_reopening(qtbot, tmp_path, config):
    """The Pose tab's first pose is the limbs fitted to the labels until the auto pose
    replaces it; a session closed before that keeps the fitted limbs only as a start."""
    video = write_video(tmp_path / "clip.mp4")
    first = tracked_window(qtbot, video)
    first.pose_panel.set_pose(default_pose(), auto_pending=True)   # the auto pose not yet in
    first.close()
    assert read_project(tmp_path / "clip.monocap.json").pose_auto_pending
    pipeline = FakePipeline()
    second = MainWindow(pipeline=pipeline, dialogs=False)
    qtbot.addWidget(second)
    second.open_path(video)
    second.tabs.setCurrentIndex(1)
    second.tabs.setCurrentIndex(2)
    qtbot.waitUntil(lambda: not second.model.project.pose_auto_pending, timeout=5000)
    assert "auto_pose" in pipeline.calls
    solved = second.model.project.pose.euler_deg[JOINT_INDEX["l_elbow"], 1]
    assert solved == pytest.approx(-45)                   # the fake auto pose's elbow
    second.pose_panel.sliders[0].setValue(20)             # the operator's own changes ...
    assert not second.model.project.pose_auto_pending     # ... are never replaced
    second.close()


def test_autosave_timer_writes_the_project(qtbot, tmp_path, config):
    video = write_video(tmp_path / "clip.mp4")
    window = MainWindow(pipeline=FakePipeline(), dialogs=False)
    qtbot.addWidget(window)
    window.open_path(video)
    path = tmp_path / "clip.monocap.json"
    window.workspace.set_frame(4)  # moving through frames is left to the timer
    assert read_project(path).current_frame == 0 and window.model.dirty
    window.autosave_timer.setInterval(50)
    qtbot.waitUntil(lambda: read_project(path).current_frame == 4, timeout=3000)
    assert not window.model.dirty


def test_errors_reach_the_operator_through_one_route(qtbot, tmp_path, config):
    window = MainWindow(pipeline=FakePipeline(), dialogs=True)
    qtbot.addWidget(window)
    assert not window.open_path(tmp_path / "missing.mp4")
    assert "does not exist" in window.last_error
    assert window._error_box.isVisible() and "does not exist" in window._error_box.text()
    assert "does not exist" in window.statusBar().currentMessage()
    window.export_panel.export_to(tmp_path / "x.bvh")
    assert "reconstruct first" in window.last_error


def test_pose_tab_overlays_the_skeleton_on_frame_zero(qtbot, tmp_path, config):
    window = MainWindow(pipeline=FakePipeline(), dialogs=False)
    qtbot.addWidget(window)
    window.open_path(write_video(tmp_path / "clip.mp4"))
    window.workspace.set_frame(5)
    window.tabs.setCurrentIndex(2)
    assert window.workspace.frame_index == 0 and window.frame_view.pose.isVisible()
    nodes = window.frame_view.pose.pos
    assert np.allclose(nodes, default_pose().projected(window.workspace.camera))
    window.tabs.setCurrentIndex(1)
    assert not window.frame_view.pose.isVisible()


def test_tracking_from_a_later_frame_moves_the_first_frame_there(qtbot, tmp_path, config):
    """A video that opens before the subject is in view is tracked from the frame the
    operator picks: the labels, the posed first frame and the project follow it."""
    pipeline = FakePipeline()
    window = MainWindow(pipeline=pipeline, dialogs=False)
    qtbot.addWidget(window)
    window.open_path(write_video(tmp_path / "clip.mp4"))
    window.workspace.set_frame(4)
    window.track_panel.here_button.click()
    with qtbot.waitSignal(window.workspace.tracks_changed, timeout=5000):
        window.track_panel.start()
    assert pipeline.track_start == 4 and window.model.project.track_start == 4
    assert pipeline.track_stop is None                       # "the video's end"
    assert "video frames 4 to" in window.track_panel.summary.text()
    window.workspace.set_frame(3)
    assert len(window.frame_view.labels.data) == 0            # before the tracks start
    window.workspace.set_frame(5)
    assert len(window.frame_view.labels.data) == 17
    window.tabs.setCurrentIndex(2)                            # the posed frame: video frame 4
    assert window.workspace.frame_index == 4 and window.frame_view.pose.isVisible()
    window.model.save()
    assert read_project(tmp_path / "clip.monocap.json").track_start == 4


def test_tracking_again_from_another_frame_poses_that_frame(qtbot, tmp_path, config):
    pipeline = FakePipeline()
    window = MainWindow(pipeline=pipeline, dialogs=False)
    qtbot.addWidget(window)
    window.open_path(write_video(tmp_path / "clip.mp4"))
    with qtbot.waitSignal(window.workspace.tracks_changed, timeout=5000):
        window.track_panel.start()
    window.tabs.setCurrentIndex(2)
    qtbot.waitUntil(lambda: not window.model.project.pose_auto_pending, timeout=5000)
    window.pose_panel.sliders[0].setValue(30)                # the operator's pose of frame 0
    operators = window.model.project.pose
    window.tabs.setCurrentIndex(1)
    window.track_panel.start_frame.setValue(2)
    with qtbot.waitSignal(window.workspace.tracks_changed, timeout=5000):
        window.track_panel.start()
    window.reconstruct_panel.start()                         # not from frame 0's pose
    assert "set on video frame 0, but the tracks now start at frame 2" in window.last_error
    window.tabs.setCurrentIndex(2)
    qtbot.waitUntil(lambda: not window.model.project.pose_auto_pending, timeout=5000)
    assert window.model.project.pose_frame == 2 and pipeline.calls.count("auto_pose") == 2
    assert "Undo brings back the pose set on frame 0" in window.pose_panel.status.text()
    window.pose_panel.undo()
    window.pose_panel.undo()
    assert window.model.project.pose.to_dict() == operators.to_dict()
    # put back as it was: frame 0's pose, which Reconstruct still refuses
    assert window.model.project.pose_frame == 0
    assert "set on video frame 0, but the tracks start at frame 2" in \
        window.pose_panel.status.text()
    window.last_error = None
    window.reconstruct_panel.start()
    assert "set on video frame 0, but the tracks now start at frame 2" in window.last_error
    window.pose_panel.sliders[0].setValue(20)                # changed: now frame 2's pose
    assert window.model.project.pose_frame == 2


def test_gui_command_is_registered_and_takes_a_path():
    args = build_parser().parse_args(["gui", "clip.mp4"])
    assert args.path == "clip.mp4" and callable(args.run)


def test_the_command_line_does_not_load_qt_until_the_gui_runs():
    import subprocess
    import sys
    code = ("import sys; from app.cli import build_parser; build_parser().parse_args(['gui']); "
            "import app.gui.project, app.gui.pipeline, app.gui.posing, app.gui.results, "
            "app.gui.events, app.gui.video; "
            "print(any(m in sys.modules for m in ('PySide6', 'pyqtgraph')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_imported_tracks_replace_tracking(qtbot, tmp_path, config):
    from recon.camera import Camera
    from recon.tracks import write_tracks

    from .gui_fakes import tracks_of_pose
    window = MainWindow(pipeline=FakePipeline(), dialogs=False)
    qtbot.addWidget(window)
    assert not window.import_tracks(tmp_path / "t.csv")  # no video open yet
    window.open_path(write_video(tmp_path / "clip.mp4"))
    (tmp_path / "bad.csv").write_text("# width=640\n")
    assert not window.import_tracks(tmp_path / "bad.csv") and "bad.csv" in window.last_error
    write_tracks(tmp_path / "true.csv", tracks_of_pose(default_pose(), Camera.default()))
    assert window.import_tracks(tmp_path / "true.csv")
    assert window.workspace.tracks.n_frames == 12
    assert read_project(tmp_path / "clip.monocap.json").tracks_path == str(tmp_path / "true.csv")
    assert window.workspace.track_start == 0
    # tracks made from a later frame (monocap track --start-frame 3) keep their place
    write_tracks(tmp_path / "late.csv", tracks_of_pose(default_pose(), Camera.default()), 3)
    assert window.import_tracks(tmp_path / "late.csv") and window.workspace.track_start == 3


def test_closing_during_tracking_stops_it_and_saves(qtbot, tmp_path, config):
    import time
    window = MainWindow(pipeline=FakePipeline(step_delay=0.2), dialogs=False)
    qtbot.addWidget(window)
    window.open_path(write_video(tmp_path / "clip.mp4"))
    window.track_panel.start()
    qtbot.waitUntil(lambda: window.workspace.runner.busy, timeout=2000)
    start = time.monotonic()
    window.close()
    assert time.monotonic() - start < 2.0
    assert read_project(tmp_path / "clip.monocap.json").tracks_path is None


def test_monocap_gui_opens_the_video_and_returns_when_the_app_quits(tmp_path, config):
    # In its own process: quitting the application would end the event loops of this one.
    import os
    import subprocess
    import sys
    video = write_video(tmp_path / "clip.mp4")
    code = ("import sys; from PySide6.QtCore import QTimer; from PySide6.QtWidgets import "
            "QApplication; from app.cli import main; app = QApplication(['monocap']); "
            "QTimer.singleShot(500, app.quit); sys.exit(main(['gui', sys.argv[1]]))")
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    done = subprocess.run([sys.executable, "-c", code, str(video)], env=env, timeout=60,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert read_project(tmp_path / "clip.monocap.json").video_path == str(video.resolve())
