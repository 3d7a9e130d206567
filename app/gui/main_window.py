"""The main window: the video on the left, one tab per step of the work on the right."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (QApplication, QFileDialog, QMainWindow, QMessageBox, QSplitter,
                               QTabWidget)

from recon.skeleton import JOINTS
from recon.tracks import read_start_frame, read_tracks

from .pipeline import Pipeline
from .project import ProjectModel, open_or_create, remember_last_project
from .views.calibrate_panel import CalibratePanel
from .views.export_panel import ExportPanel
from .views.frame_view import FrameView
from .views.pose_panel import PosePanel
from .views.reconstruct_panel import ReconstructPanel
from .views.review_view import ReviewView
from .views.track_panel import TrackPanel
from .workspace import Workspace

AUTOSAVE_INTERVAL_MS = 20_000
TAB_NAMES = ("1 Calibrate", "2 Track", "3 Pose", "4 Reconstruct", "5 Review", "6 Export")


class MainWindow(QMainWindow):
    """Monocap's operator window on one :class:`ProjectModel`.

    Every error from any step reaches the operator through :meth:`show_error`.
    """

    def __init__(self, model: ProjectModel | None = None, pipeline: Pipeline | None = None,
                 config_dir: str | None = None, dialogs: bool = True):
        super().__init__()
        self.model = model or ProjectModel()
        self.workspace = Workspace(self.model, pipeline, self)
        self.config_dir = config_dir
        self.dialogs = dialogs
        self.last_error: str | None = None
        self._error_box: QMessageBox | None = None
        self.frame_view = FrameView()
        self.calibrate_panel = CalibratePanel(self.workspace)
        self.track_panel = TrackPanel(self.workspace)
        self.pose_panel = PosePanel(self.workspace)
        self.reconstruct_panel = ReconstructPanel(self.workspace)
        self.review_view = ReviewView(self.workspace)
        self.export_panel = ExportPanel(self.workspace)
        self.tabs = QTabWidget()
        for name, panel in zip(TAB_NAMES, (self.calibrate_panel, self.track_panel,
                                           self.pose_panel, self.reconstruct_panel,
                                           self.review_view, self.export_panel)):
            self.tabs.addTab(panel, name)
        splitter = QSplitter(Qt.Orientation.Horizontal)
        splitter.addWidget(self.frame_view)
        splitter.addWidget(self.tabs)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 2)
        self.setCentralWidget(splitter)
        self._build_menu()
        self._connect()
        self.autosave_timer = QTimer(self)
        self.autosave_timer.timeout.connect(self.model.save_if_dirty)
        self.autosave_timer.start(AUTOSAVE_INTERVAL_MS)
        self.tabs.setCurrentIndex(self._first_useful_tab())
        self._on_video_changed()
        self.resize(1400, 900)

    # --- construction ------------------------------------------------------------------------
    def _build_menu(self) -> None:
        menu = self.menuBar().addMenu("&File")
        for text, shortcut, slot in (("Open video...", QKeySequence.StandardKey.Open,
                                      self._ask_open_video),
                                     ("Open project...", None, self._ask_open_project),
                                     ("Import tracks...", None, self._ask_import_tracks),
                                     ("Save", QKeySequence.StandardKey.Save, self.model.save),
                                     ("Quit", QKeySequence.StandardKey.Quit, self.close)):
            action = QAction(text, self)
            if shortcut is not None:
                action.setShortcut(shortcut)
            action.triggered.connect(slot)
            menu.addAction(action)

    def _connect(self) -> None:
        ws = self.workspace
        ws.error.connect(self.show_error)
        ws.message.connect(lambda text: self.statusBar().showMessage(text, 8000))
        ws.video_changed.connect(self._on_video_changed)
        for event in (ws.tracks_changed, ws.review_changed, ws.colours_changed,
                      ws.frame_changed):
            event.connect(self.refresh_frame)
        self.model.changed.connect(self._on_model_changed)
        self.model.saved.connect(self._on_saved)
        self.model.save_failed.connect(self.show_error)
        self.frame_view.frame_requested.connect(ws.set_frame)
        self.frame_view.image_clicked.connect(self._on_image_clicked)
        self.frame_view.pose.signals.joint_dragged.connect(self.pose_panel.drag_to)
        self.frame_view.pose.signals.joint_selected.connect(self.pose_panel.select_joint)
        self.pose_panel.selection_changed.connect(lambda _: self.refresh_frame())
        self.calibrate_panel.joints.currentRowChanged.connect(lambda _: self.refresh_frame())
        self.tabs.currentChanged.connect(self._on_tab_changed)

    def _first_useful_tab(self) -> int:
        project = self.model.project
        if project.reconstruction_path:
            return TAB_NAMES.index("5 Review")
        if project.tracks_path:
            return TAB_NAMES.index("3 Pose")
        return TAB_NAMES.index("2 Track")

    # --- the one route for errors ------------------------------------------------------
    def show_error(self, message: str) -> None:
        """Tell the operator that something failed: status bar and a message box."""
        self.last_error = message
        self.statusBar().showMessage(message.splitlines()[0], 15000)
        if not self.dialogs:
            return
        if self._error_box is None:
            self._error_box = QMessageBox(QMessageBox.Icon.Warning, "Monocap", "", parent=self)
        self._error_box.setText(message)
        self._error_box.open()  # not exec(): the window keeps running

    # --- opening ---------------------------------------------------------------------------
    def open_path(self, path: str | Path) -> bool:
        """Open a video (its project, new or existing) or a project file."""
        try:
            project, project_path = open_or_create(path)
            self.model.replace_project(project, project_path)
        except (ValueError, OSError) as exc:
            self.show_error(str(exc))
            return False
        remember_last_project(project_path, self.config_dir)
        self.tabs.setCurrentIndex(self._first_useful_tab())
        self._on_tab_changed(self.tabs.currentIndex())  # even if the tab stayed the same
        return True

    def _ask_open_video(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open video", "", "Video (*.mp4 *.avi *.mov *.mkv)")
        if path:
            self.open_path(path)

    def _ask_open_project(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open project", "", "Monocap project (*.monocap.json)")
        if path:
            self.open_path(path)

    def import_tracks(self, path: str | Path) -> bool:
        """Use an existing tracks CSV (e.g. a sample video's true tracks) instead of tracking."""
        if self.model.path is None:
            self.show_error("open a video first: imported tracks belong to its project")
            return False
        try:
            read_tracks(path)
            start = read_start_frame(path)     # tracked from a later frame of the video
        except (ValueError, OSError) as exc:
            self.show_error(str(exc))
            return False
        self.model.update(track_start=start)
        self.workspace.take_output(tracks_path=str(Path(path).resolve()))
        return True

    def _ask_import_tracks(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Import tracks", "", "Tracks CSV (*.csv)")
        if path:
            self.import_tracks(path)

    # --- keeping the frame view current ------------------------------------------------
    @property
    def mode(self) -> str:
        """The step on screen: 'calibrate', 'track', 'pose', 'reconstruct', 'review', 'export'."""
        return TAB_NAMES[self.tabs.currentIndex()].split(" ", 1)[1].lower()

    def _on_video_changed(self) -> None:
        self.frame_view.set_frame_count(self.workspace.n_frames)
        if self.workspace.video is not None:
            self.frame_view.set_fps(self.workspace.video.fps)
        self.refresh_frame()
        path = self.model.path
        self.setWindowTitle(f"Monocap - {path.name}" if path else "Monocap - open a video")

    def _on_model_changed(self, names: set) -> None:
        if names & {"calibration_points", "pose", "focal_px"}:
            self.refresh_frame()
        if names & {"tracks_path"}:
            self.frame_view.set_frame_count(self.workspace.n_frames)

    def _on_saved(self, path) -> None:
        self.statusBar().showMessage(f"saved {Path(path).name}", 2000)

    def _on_tab_changed(self, _index: int) -> None:
        if self.mode == "pose":
            self.pose_panel.ensure_pose()
            start = self.workspace.track_start
            if self.workspace.frame_index != start:
                self.workspace.set_frame(start)  # the first frame is the one posed
        self.refresh_frame()

    def _on_image_clicked(self, x: float, y: float) -> None:
        if self.mode == "calibrate":
            self.calibrate_panel.add_click(x, y)

    def refresh_frame(self, *_):
        """Redraw the frame and the overlays that belong to the current step."""
        ws, view, mode = self.workspace, self.frame_view, self.mode
        index = ws.frame_index
        view.set_frame_index(index)
        key = (id(ws.video), index)
        if not view.is_showing(key):
            view.show_image(ws.frame_rgb(index), key)
        tracks, k = ws.tracks, ws.tracks_index(index)   # k: the tracks' frame on screen
        # While calibrating, the labels themselves must be visible to be clicked.
        if tracks is not None and 0 <= k < tracks.n_frames and mode != "calibrate":
            view.show_labels(tracks.points[k], tracks.confidence[k], ws.colours)
        else:
            view.show_labels(None, None, ws.colours)
        if mode == "calibrate":
            colours = {name: tuple(ws.colours[j]) for j, name in enumerate(JOINTS)}
            view.show_clicks(dict(self.model.project.calibration_points),
                             self.calibrate_panel.current_joint, colours)
        else:
            view.show_clicks({})
        if mode == "pose" and k == 0:
            view.show_pose(self.pose_panel.pose().projected(ws.camera), self.pose_panel.joint)
        else:
            view.show_pose(None)
        review = ws.review
        if mode in ("reconstruct", "review", "export") and review is not None \
                and 0 <= k < review.motion.n_frames:
            with np.errstate(all="ignore"):
                view.show_fit(ws.camera.project(review.positions_camera[k]))
        else:
            view.show_fit(None)

    def closeEvent(self, event):  # noqa: N802 (Qt override)
        """Save, stop a running step, and close."""
        self.workspace.runner.cancel()
        worker = self.workspace.runner.worker
        if worker is not None:
            worker.wait(5000)
        self.model.save()
        super().closeEvent(event)


def run_app(path: str | None = None, pipeline: Pipeline | None = None) -> int:
    """Start the GUI on ``path`` (video or project file) or the last project; return its exit code."""
    from .project import recall_last_project
    # Ctrl+C in the terminal closes the window: every change is already saved.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    app = QApplication.instance() or QApplication(["monocap"])
    window = MainWindow(pipeline=pipeline)
    target = path or recall_last_project()
    if target is not None:
        window.open_path(target)
    window.show()
    return app.exec()
