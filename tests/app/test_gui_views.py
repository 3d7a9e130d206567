"""Each view built alone on a plain project model, driven as an operator would."""

import json
import os

import numpy as np
import pytest

from app.gui.posing import default_pose
from app.gui.project import Project, ProjectModel, read_project
from app.gui.views.calibrate_panel import CalibratePanel
from app.gui.views.export_panel import ExportPanel
from app.gui.views.frame_view import FrameView
from app.gui.views.plots import FramePlots
from app.gui.views.pose_panel import PosePanel
from app.gui.views.reconstruct_panel import ReconstructPanel
from app.gui.views.orbit import orbit_camera, project_world
from app.gui.views.review_view import ReviewView
from app.gui.views.track_panel import TrackPanel
from app.gui.workspace import Workspace
from recon.camera import Camera
from recon.skeleton import JOINT_INDEX, JOINTS
from recon.tracks import write_tracks

from .gui_fakes import FakePipeline, generated_motion, review_of, tracks_of_pose, write_video


@pytest.fixture
def model(tmp_path):
    video = write_video(tmp_path / "clip.mp4")
    return ProjectModel(Project(video_path=str(video)), tmp_path / "clip.monocap.json")


@pytest.fixture
def workspace(model, qtbot):
    errors = []
    ws = Workspace(model, FakePipeline())
    ws.error.connect(errors.append)
    ws.errors = errors
    return ws


def test_frame_view_shows_frames_and_labels_at_their_pixels(qtbot, workspace):
    view = FrameView()
    qtbot.addWidget(view)
    view.set_frame_count(workspace.n_frames)
    rgb = workspace.frame_rgb(4)
    view.show_image(rgb)
    assert view.image.image.shape == (480, 640, 3)
    red = np.flatnonzero(rgb[240, :, 0].astype(int) - rgb[240, :, 2] > 100)
    assert abs(red.mean() - 140) <= 1.5  # RGB order: OpenCV's BGR was converted  # the disc of frame 4 is at x = 100 + 10 * 4
    points = np.tile([[50.0, 60.0]], (17, 1))
    conf = np.ones(17)
    conf[3] = 0
    view.show_labels(points, conf, np.full((17, 3), 200.0))
    assert len(view.labels.data) == 16  # the missing label is not drawn
    requested = []
    view.frame_requested.connect(requested.append)
    view.slider.setValue(7)
    assert requested == [7] and view.spin.value() == 7


def test_frame_view_click_gives_image_pixels(qtbot, workspace):
    view = FrameView()
    qtbot.addWidget(view)
    view.show_image(workspace.frame_rgb(0))
    clicks = []
    view.image_clicked.connect(lambda x, y: clicks.append((x, y)))

    class Click:
        def __init__(self, scene_pos):
            self._pos = scene_pos

        def button(self):
            from PySide6.QtCore import Qt
            return Qt.MouseButton.LeftButton

        def scenePos(self):  # noqa: N802 (pyqtgraph event API)
            return self._pos
    view.resize(800, 600)
    view.view.setRange(xRange=(0, 640), yRange=(0, 480), padding=0)
    from PySide6.QtCore import QPointF
    view._on_scene_click(Click(view.view.mapViewToScene(QPointF(321.0, 100.0))))
    assert np.allclose(clicks, [(321.0, 100.0)], atol=1e-6)


def test_calibration_clicks_are_kept_in_the_project_and_derive_a_marker_set(qtbot, workspace, model):
    panel = CalibratePanel(workspace)
    qtbot.addWidget(panel)
    workspace.set_frame(2)
    for j, name in enumerate(JOINTS):
        assert panel.current_joint == name  # each click picks the next joint
        panel.add_click(10.0 + j, 20.0)
    saved = read_project(model.path)
    assert saved.calibration_frame == 2 and saved.calibration_points["head"] == (14.0, 20.0)
    assert panel.derive_button.isEnabled()
    panel.derive()
    assert model.project.markers_path.endswith("markers.toml") and workspace.errors == []
    assert "narrowed" in panel.warnings_label.text()


def test_calibration_refuses_to_derive_with_joints_missing(qtbot, workspace):
    panel = CalibratePanel(workspace)
    qtbot.addWidget(panel)
    panel.add_click(5.0, 5.0)
    panel.derive()
    assert "missing" in workspace.errors[-1] and "waist" in workspace.errors[-1]


def test_track_panel_runs_the_job_and_the_project_gets_the_tracks(qtbot, workspace, model):
    panel = TrackPanel(workspace)
    qtbot.addWidget(panel)
    with qtbot.waitSignal(workspace.tracks_changed, timeout=5000):
        panel.controls.start_button.click()
        assert not panel.controls.start_button.isEnabled()  # the GUI keeps running meanwhile
    assert model.project.tracks_path.endswith("tracks.csv")
    assert workspace.tracks.n_frames == 12 and "100.0 % of labels detected" in panel.summary.text()
    assert panel.table.item(JOINT_INDEX["r_knee"], 0).text() == "100.0"
    qtbot.waitUntil(lambda: panel.controls.start_button.isEnabled(), timeout=2000)


def test_track_panel_cancel_leaves_no_tracks(qtbot, model):
    ws = Workspace(model, FakePipeline(step_delay=0.05))
    panel = TrackPanel(ws)
    qtbot.addWidget(panel)
    panel.controls.start_button.click()
    qtbot.waitUntil(lambda: panel.controls.progress.value() >= 1, timeout=5000)
    panel.controls.cancel_button.click()
    qtbot.waitUntil(lambda: ws.runner.worker is None, timeout=5000)
    assert model.project.tracks_path is None and "cancelled" in panel.controls.status.text()


def test_pose_sliders_turn_the_joint_within_its_limits_and_autosave(qtbot, workspace, model):
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    elbow = JOINT_INDEX["l_elbow"]
    panel.select_joint(elbow)
    assert not panel.sliders[0].isEnabled() and panel.sliders[1].isEnabled()
    assert (panel.sliders[1].minimum(), panel.sliders[1].maximum()) == (-135, 0)
    panel.sliders[1].setValue(-60)
    assert model.project.pose.euler_deg[elbow, 1] == pytest.approx(-60)
    assert panel.spins[1].value() == pytest.approx(-60)
    assert read_project(model.path).pose.euler_deg[elbow, 1] == pytest.approx(-60)
    panel.spins[1].setValue(-500)  # the spin box stops at the limit
    assert model.project.pose.euler_deg[elbow, 1] == pytest.approx(-135)


def test_pose_drag_moves_the_joint_and_the_pose_file_is_written(qtbot, workspace, model):
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    camera = workspace.camera
    goal = default_pose().with_angles(JOINT_INDEX["r_shoulder"], [0, 40, 50])
    target = goal.projected(camera)[JOINT_INDEX["r_elbow"]]
    panel.drag_to(JOINT_INDEX["r_elbow"], *target)
    moved = model.project.pose.projected(camera)[JOINT_INDEX["r_elbow"]]
    assert np.linalg.norm(moved - target) < 0.5
    path = panel.write_pose_file()
    assert model.project.pose_path == path and "write_pose_file" in workspace.pipeline.calls


def test_pose_place_and_auto_pose_use_the_tracks(qtbot, workspace, model, tmp_path):
    truth = default_pose().with_root([0.3, 0.1, 5.0])
    write_tracks(tmp_path / "t.csv", tracks_of_pose(truth, workspace.camera))
    model.update(tracks_path=str(tmp_path / "t.csv"))
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    panel.place_on_labels()
    assert np.allclose(model.project.pose.root_position, truth.root_position, rtol=0.01)
    assert panel.auto_pose()
    assert not panel.auto_button.isEnabled()  # a job: the window is not blocked meanwhile
    qtbot.waitUntil(lambda: "uncertain" in panel.status.text(), timeout=5000)
    assert model.project.pose.euler_deg[JOINT_INDEX["l_elbow"], 1] == pytest.approx(-45)
    assert "uncertain front/back: l_arm" in panel.status.text()
    assert panel.spins[0].value() == pytest.approx(model.project.pose.euler_deg[0, 0])
    assert model.project.pose_solved            # reconstructed as `monocap run` would
    panel.sliders[0].setValue(12)
    assert not model.project.pose_solved        # the operator's now: held as posed
    panel.undo()                                # the auto pose again, as solved
    assert model.project.pose_solved and model.project.pose.euler_deg[0, 0] != 12
    assert panel.status.text() == "Undone."


def test_the_first_pose_is_solved_from_the_labels_unless_the_operator_poses_first(
        qtbot, workspace, model, tmp_path):
    write_tracks(tmp_path / "t.csv", tracks_of_pose(default_pose(), workspace.camera))
    model.update(tracks_path=str(tmp_path / "t.csv"))
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    panel.ensure_pose()
    fitted = model.project.pose
    assert fitted is not None                    # the limbs fitted to the labels at once ...
    assert workspace.pipeline.calls.count("auto_pose") == 1   # ... and the auto pose started
    qtbot.waitUntil(lambda: "uncertain" in panel.status.text(), timeout=5000)
    assert model.project.pose is not fitted      # it replaced the fitted limbs
    assert model.project.pose.euler_deg[JOINT_INDEX["l_elbow"], 1] == pytest.approx(-45)
    panel.ensure_pose()                          # a pose there: nothing more
    assert workspace.pipeline.calls.count("auto_pose") == 1
    # the operator turns a knee before the solve ends: the knee is kept
    model.update(pose=None)
    panel.ensure_pose()
    assert workspace.pipeline.calls.count("auto_pose") == 2
    panel.select_joint(JOINT_INDEX["r_knee"])
    panel.sliders[0].setValue(70)
    qtbot.waitUntil(lambda: "Kept the pose you set" in panel.status.text(), timeout=5000)
    assert model.project.pose.euler_deg[JOINT_INDEX["r_knee"], 0] == pytest.approx(70)
    assert model.project.pose.euler_deg[JOINT_INDEX["l_elbow"], 1] != pytest.approx(-45)
    # pressed by the operator, the auto pose replaces whatever is there
    assert panel.auto_pose()
    qtbot.waitUntil(lambda: "uncertain" in panel.status.text(), timeout=5000)
    assert model.project.pose.euler_deg[JOINT_INDEX["l_elbow"], 1] == pytest.approx(-45)
    # with another step running it is not started (nor an error shown): the operator asks
    workspace.pipeline.step_delay = 0.05
    track = TrackPanel(workspace)
    qtbot.addWidget(track)
    model.update(pose=None)
    track.start()
    assert workspace.runner.busy
    panel.ensure_pose()
    assert workspace.pipeline.calls.count("auto_pose") == 3      # none more
    assert workspace.errors == [] and "once the running step ends" in panel.status.text()
    workspace.runner.cancel()
    qtbot.waitUntil(lambda: not workspace.runner.busy, timeout=5000)


def test_reconstruct_panel_runs_and_plots_the_residual(qtbot, workspace, model, tmp_path):
    write_tracks(tmp_path / "t.csv", tracks_of_pose(default_pose(), workspace.camera))
    model.update(tracks_path=str(tmp_path / "t.csv"), pose=default_pose())
    panel = ReconstructPanel(workspace)
    qtbot.addWidget(panel)
    panel.mode_box.setCurrentIndex(panel.mode_box.findData("mtp"))
    panel.passes_spin.setValue(2)
    assert read_project(model.path).mode == "mtp" and model.project.filter_passes == 2
    with qtbot.waitSignal(workspace.review_changed, timeout=5000):
        panel.controls.start_button.click()
    assert model.project.reconstruction_path.endswith("reconstruction.npz")
    assert workspace.pipeline.options == {"mode": "mtp", "focal_px": None, "filter_passes": 2,
                                          "cutoff_hz": None, "height_guessed": True,
                                          "solved": False}
    x, y = panel.plots.mean_curve.getData()
    assert len(x) == 12 and np.allclose(y, np.abs(np.sin(np.arange(12))))
    assert list(panel.plots.failed.getData()[0]) == [3]
    assert list(panel.plots.flagged.getData()[0]) == [7]
    edges, band = panel.plots.turned.getData()
    assert len(edges) == 13 and list(np.flatnonzero(band)) == [5, 6, 7, 8]
    edges, band = panel.plots.twisted.getData()
    assert len(edges) == 13 and list(np.flatnonzero(band)) == [9, 10]
    assert "1 could not be fitted" in panel.summary.text()
    assert "reconstruct again" not in panel.summary.text()
    model.update(pose=default_pose().with_angles(JOINT_INDEX["l_knee"], [30, 0, 0]))
    assert "reconstruct again" in panel.summary.text()


def test_a_typed_body_height_is_taken_as_measured_and_not_shrunk(qtbot, workspace, model,
                                                                  tmp_path):
    write_tracks(tmp_path / "t.csv", tracks_of_pose(default_pose(), workspace.camera))
    model.update(tracks_path=str(tmp_path / "t.csv"), pose=default_pose())
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    assert not panel.height_measured_box.isChecked() and not model.project.height_measured
    panel.height_spin.setValue(1.62)                   # as the operator types it
    assert panel.height_measured_box.isChecked()
    assert read_project(model.path).height_measured
    assert model.project.pose.skeleton.height == pytest.approx(
        default_pose(1.62).skeleton.height)
    rec = ReconstructPanel(workspace)
    qtbot.addWidget(rec)
    with qtbot.waitSignal(workspace.review_changed, timeout=5000):
        rec.controls.start_button.click()
    assert workspace.pipeline.options["height_guessed"] is False
    panel.height_measured_box.setChecked(False)        # "I only guessed it"
    assert not model.project.height_measured
    assert panel.auto_pose()                           # a solved pose keeps the guess
    qtbot.waitUntil(lambda: "uncertain" in panel.status.text(), timeout=5000)
    assert not model.project.height_measured
    assert panel.pose_from_3d("frame0.json")           # a 3D first frame has its own size
    assert model.project.height_measured and panel.height_measured_box.isChecked()


def test_reconstruct_panel_says_what_the_free_fall_did_from_the_report(qtbot, workspace, model,
                                                                        tmp_path):
    write_tracks(tmp_path / "t.csv", tracks_of_pose(default_pose(), workspace.camera))
    model.update(tracks_path=str(tmp_path / "t.csv"), pose=default_pose(2.0))
    panel = ReconstructPanel(workspace)
    qtbot.addWidget(panel)
    with qtbot.waitSignal(workspace.review_changed, timeout=5000):
        panel.controls.start_button.click()
    # The stand-in's report is {}: a posed 2.0 m body against its 1.75 m motion says nothing.
    assert "scaled by" not in panel.summary.text() and "falls at" not in panel.summary.text()
    report = model.project.report_path
    cases = (({"size_scale": 0.875, "free_fall_ratio": 1.14}, "scaled by 0.88; tick 'measured'"),
             ({"size_scale": 1.0, "free_fall_ratio": 1.3},
              "falls at 1.30 g at the size you gave, and nothing falls faster than g: the "
              "subject is probably about 77% of that height"),
             ({"size_scale": 1.0, "free_fall_ratio": 1.1}, None),
             ({"size_scale": 1.0, "free_fall_ratio": None}, None))
    for k, (first, said) in enumerate(cases):
        with open(report, "w") as f:
            json.dump({"first_frame": first}, f)
        os.utime(report, (1000.0 + k, 1000.0 + k))     # a new file, as after a new run
        panel._show_review()
        text = panel.summary.text()
        assert (said in text) if said else ("scaled by" not in text and "falls at" not in text)


def test_reconstruct_panel_asks_for_the_missing_step(qtbot, workspace):
    panel = ReconstructPanel(workspace)
    qtbot.addWidget(panel)
    panel.start()
    assert "track the video first" in workspace.errors[-1]


def test_plot_cursor_moves_the_frame(qtbot):
    plots = FramePlots()
    qtbot.addWidget(plots)
    plots.show_review(review_of(generated_motion(), Camera.default()))
    asked = []
    plots.frame_requested.connect(asked.append)
    plots.cursors[0].setValue(5.2)
    assert asked[-1] == 5 and plots.cursors[1].value() == 5


def test_orbit_camera_sees_the_subject_from_the_chosen_side():
    skeleton_front = np.array([[0.0, 1.0, 0.0], [0.3, 1.0, 0.0]])  # pelvis, a point to its left (+X)
    front = project_world(orbit_camera(skeleton_front[0], 4.0, 0, 0), skeleton_front)
    back = project_world(orbit_camera(skeleton_front[0], 4.0, 180, 0), skeleton_front)
    assert front[1, 0] > front[0, 0]  # seen from the front, the subject's left is on the right
    assert back[1, 0] < back[0, 0]
    above = project_world(orbit_camera(skeleton_front[0], 4.0, 0, 60), np.array([[0, 1, 0.5]]))
    assert above[0, 1] > 300  # seen from above, a point in front of the subject is lower


def test_review_view_draws_the_frame_from_the_sliders(qtbot, workspace):
    view = ReviewView(workspace)
    qtbot.addWidget(view)
    view.show()
    assert "No reconstruction" in view.info.text()
    workspace.review = review_of(generated_motion(), workspace.camera)
    workspace.review_changed.emit()
    x0, _ = view.orbit.bones.getData()
    view.orbit.azimuth.setValue(120)
    x1, _ = view.orbit.bones.getData()
    assert len(x0) == 32 and not np.allclose(x0, x1)
    workspace.set_frame(11)
    assert "frame 11: residual mean 1.0 px" in view.info.text()
    assert "torso turned" not in view.info.text()
    workspace.set_frame(7)
    assert "jumps" in view.info.text() and "torso turned back" in view.info.text()
    assert "trunk twisted" not in view.info.text()
    workspace.set_frame(10)
    assert "trunk twisted the other way" in view.info.text()


def test_export_panel_writes_bvh_with_the_chosen_units(qtbot, workspace, model, tmp_path):
    panel = ExportPanel(workspace)
    qtbot.addWidget(panel)
    assert not panel.export_button.isEnabled()
    workspace.review = review_of(generated_motion(), workspace.camera)
    workspace.review_changed.emit()
    panel.units_box.setCurrentIndex(panel.units_box.findData("m"))
    panel.names_box.setCurrentIndex(panel.names_box.findData("monocap"))
    written = panel.export_to(tmp_path / "out.bvh")
    assert (tmp_path / "out.bvh").read_text() == "HIERARCHY 12 m monocap\n"
    assert read_project(model.path).bvh_path == written and read_project(model.path).bvh_units == "m"


def test_pose_panel_side_view_shows_a_forward_bend_in_front(qtbot, workspace):
    from app.gui.views.pose_panel import world_from_camera_points
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    panel.select_joint(JOINT_INDEX["l_elbow"])
    panel.sliders[1].setValue(-90)  # forearm forward
    world = world_from_camera_points(model_pose(workspace).positions())
    wrist, elbow = world[JOINT_INDEX["l_wrist"]], world[JOINT_INDEX["l_elbow"]]
    assert world[JOINT_INDEX["head"], 1] > world[0, 1]  # Y up
    assert wrist[2] - elbow[2] > 0.2  # the subject faces +Z: forward is +Z
    side = panel.orbit  # seen from the subject's left, forward is to the left of the image
    x, _ = side.left.getData()
    assert side.azimuth.value() == 90 and np.argmin(x) == 2  # the left wrist is frontmost
    side.set_view(*(0, 85))
    assert side.elevation.value() == 85


def model_pose(workspace):
    return workspace.model.project.pose


def test_play_steps_through_the_frames_and_wraps(qtbot):
    view = FrameView()
    qtbot.addWidget(view)
    view.set_frame_count(3)
    view.set_fps(200)
    frames = []
    view.frame_requested.connect(frames.append)
    view.play_button.setChecked(True)
    qtbot.waitUntil(lambda: len(frames) >= 4, timeout=3000)
    view.play_button.setChecked(False)
    assert frames[:4] == [1, 2, 0, 1] and view.play_button.text() == "Play"


def test_tracking_again_reloads_the_rewritten_tracks(qtbot, workspace, model):
    panel = TrackPanel(workspace)
    qtbot.addWidget(panel)
    for _ in range(2):
        with qtbot.waitSignal(workspace.tracks_changed, timeout=5000):
            panel.start()
        qtbot.waitUntil(lambda: workspace.runner.worker is None, timeout=3000)
    assert workspace.pipeline.calls.count("track") == 2


def test_dragging_a_skeleton_node_with_the_mouse_asks_for_that_joint(qtbot):
    from PySide6.QtCore import QEvent, QPointF, Qt
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication
    view = FrameView()
    qtbot.addWidget(view)
    view.resize(900, 700)
    view.show()
    view.show_image(np.zeros((480, 640, 3), np.uint8))
    nodes = np.tile([[100.0, 100.0]], (17, 1))
    nodes[JOINT_INDEX["l_wrist"]] = [300.0, 200.0]
    view.show_pose(nodes)
    qtbot.waitExposed(view)
    asked, chosen = [], []
    view.pose.signals.joint_dragged.connect(lambda j, x, y: asked.append((j, x, y)))
    view.pose.signals.joint_selected.connect(chosen.append)
    viewport = view.graphics.viewport()

    def at(x, y):
        return QPointF(view.graphics.mapFromScene(view.view.mapViewToScene(QPointF(x, y))))

    def send(kind, pos, buttons):
        QApplication.sendEvent(viewport, QMouseEvent(
            kind, pos, viewport.mapToGlobal(pos), Qt.MouseButton.LeftButton, buttons,
            Qt.KeyboardModifier.NoModifier))
    start, end = at(300, 200), at(350, 260)
    send(QEvent.Type.MouseButtonPress, start, Qt.MouseButton.LeftButton)
    for t in np.linspace(0.2, 1, 5):
        qtbot.wait(40)  # pyqtgraph drops mouse moves that come faster than its frame rate
        send(QEvent.Type.MouseMove, start + (end - start) * t, Qt.MouseButton.LeftButton)
    send(QEvent.Type.MouseButtonRelease, end, Qt.MouseButton.NoButton)
    assert chosen[0] == JOINT_INDEX["l_wrist"]
    joint, x, y = asked[-1]
    assert joint == JOINT_INDEX["l_wrist"] and abs(x - 350) < 1.5 and abs(y - 260) < 1.5


def test_arrow_keys_on_the_video_step_frames(qtbot):
    from PySide6.QtCore import Qt
    view = FrameView()
    qtbot.addWidget(view)
    view.set_frame_count(10)
    view.show()
    qtbot.waitExposed(view)
    view.graphics.setFocus()
    qtbot.waitUntil(view.graphics.hasFocus, timeout=2000)
    asked = []
    view.frame_requested.connect(asked.append)
    qtbot.keyClick(view.graphics, Qt.Key.Key_Right)
    qtbot.keyClick(view.graphics, Qt.Key.Key_Right)
    qtbot.keyClick(view.graphics, Qt.Key.Key_Left)
    qtbot.keyClick(view.graphics, Qt.Key.Key_End)
    assert asked == [1, 2, 1, 9]


def test_pose_undo_takes_back_a_burst_of_changes_as_one_step(qtbot, workspace, model, monkeypatch):
    clock = iter([0.0, 0.1, 0.2, 5.0, 5.1, 20.0])
    monkeypatch.setattr("app.gui.views.pose_panel.time.monotonic", lambda: next(clock))
    panel = PosePanel(workspace)
    qtbot.addWidget(panel)
    knee = JOINT_INDEX["l_knee"]
    panel.select_joint(knee)
    for value in (10, 20, 30):  # one slider movement: 0.0 .. 0.2 s
        panel.sliders[0].setValue(value)
    panel.sliders[0].setValue(90)  # a later, separate change
    panel.undo()
    assert model.project.pose.euler_deg[knee, 0] == pytest.approx(30)
    panel.undo()
    assert model.project.pose.euler_deg[knee, 0] == pytest.approx(0)
    assert not panel.undo_button.isEnabled()


def test_track_panel_shows_each_joints_share_of_detected_filled_and_missing(qtbot, workspace,
                                                                            model, tmp_path):
    from recon.tracks import Tracks
    base = tracks_of_pose(default_pose(), workspace.camera)
    conf = np.ones((12, 17))
    conf[:6, JOINT_INDEX["l_wrist"]] = 0.0     # half the frames missing
    conf[6:9, JOINT_INDEX["l_wrist"]] = 0.5    # a quarter filled
    write_tracks(tmp_path / "t.csv", Tracks(base.points, conf, 640, 480, 20.0))
    panel = TrackPanel(workspace)
    qtbot.addWidget(panel)
    model.update(tracks_path=str(tmp_path / "t.csv"))
    row = JOINT_INDEX["l_wrist"]
    assert [panel.table.item(row, c).text() for c in range(3)] == ["25.0", "25.0", "50.0"]
