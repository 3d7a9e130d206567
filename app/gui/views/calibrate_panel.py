"""Colour calibration: click each joint's label on one frame, then derive the marker set."""

from __future__ import annotations

from PySide6.QtGui import QColor, QIcon, QPixmap
from PySide6.QtWidgets import (QHBoxLayout, QLabel, QListWidget, QListWidgetItem, QPushButton,
                               QVBoxLayout, QWidget)

from recon.skeleton import JOINTS

from ..workspace import Workspace


class CalibratePanel(QWidget):
    """Joint list with the clicked points; clicks on the frame view land via :meth:`add_click`."""

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self.joints = QListWidget()
        for name in JOINTS:
            self.joints.addItem(QListWidgetItem(name))
        self.joints.setCurrentRow(0)
        self.markers_label = QLabel()
        self.markers_label.setWordWrap(True)
        self.warnings_label = QLabel()
        self.warnings_label.setWordWrap(True)
        self.warnings_label.setStyleSheet("color: #b06000")
        self.clear_button = QPushButton("Clear point")
        self.clear_all_button = QPushButton("Clear all")
        self.derive_button = QPushButton("Derive marker set")
        self.default_button = QPushButton("Use default markers")
        help_text = QLabel("Pick a joint, then click the centre of its label in the video. "
                           "The next joint is picked for you. All clicks use the frame shown "
                           "when the first one was made.")
        help_text.setWordWrap(True)
        buttons = QHBoxLayout()
        for b in (self.clear_button, self.clear_all_button):
            buttons.addWidget(b)
        layout = QVBoxLayout(self)
        layout.addWidget(help_text)
        layout.addWidget(self.joints, 1)
        layout.addLayout(buttons)
        layout.addWidget(self.derive_button)
        layout.addWidget(self.default_button)
        layout.addWidget(self.markers_label)
        layout.addWidget(self.warnings_label)
        self.clear_button.clicked.connect(self._clear_current)
        self.clear_all_button.clicked.connect(self._clear_all)
        self.derive_button.clicked.connect(self.derive)
        self.default_button.clicked.connect(lambda: workspace.model.update(markers_path=None))
        workspace.model.changed.connect(self._on_model_changed)
        workspace.colours_changed.connect(self._show_colours)
        self._show_colours()
        self._refresh()

    @property
    def current_joint(self) -> str:
        """The joint the next click belongs to."""
        return JOINTS[max(self.joints.currentRow(), 0)]

    def add_click(self, x: float, y: float) -> None:
        """Record a click at pixel (x, y) for the current joint and pick the next joint."""
        project = self.workspace.model.project
        points = dict(project.calibration_points)
        frame = project.calibration_frame if points else self.workspace.frame_index
        if points and frame != self.workspace.frame_index:
            self.workspace.set_frame(frame)
            self.workspace.message.emit(f"calibration clicks belong to frame {frame}; "
                                        "'Clear all' to start on another frame")
            return
        points[self.current_joint] = (round(x, 2), round(y, 2))
        self.workspace.model.update(calibration_points=points, calibration_frame=frame)
        missing = [j for j, name in enumerate(JOINTS) if name not in points]
        if missing:
            later = [j for j in missing if j > self.joints.currentRow()]
            self.joints.setCurrentRow((later or missing)[0])

    def derive(self) -> None:
        """Derive the marker set from the clicks and make it the project's."""
        project = self.workspace.model.project
        missing = [name for name in JOINTS if name not in project.calibration_points]
        if project.video_path is None:
            self.workspace.error.emit("open a video before calibrating")
            return
        if missing:
            self.workspace.error.emit(f"click the label of every joint first; missing: "
                                      f"{', '.join(missing)}")
            return
        folder = self.workspace.outputs()
        if folder is None:
            return
        try:
            path, warnings = self.workspace.pipeline.calibrate(
                project.video_path, project.calibration_frame, dict(project.calibration_points),
                folder / "markers.toml")
        except (ValueError, OSError, ImportError) as exc:
            self.workspace.error.emit(f"calibration failed: {exc}")
            return
        self.workspace.take_output(markers_path=str(path))
        self.workspace.message.emit(f"marker set written to {path}")
        self.warnings_label.setText("\n".join(warnings))

    def _clear_current(self) -> None:
        points = dict(self.workspace.model.project.calibration_points)
        points.pop(self.current_joint, None)
        self.workspace.model.update(calibration_points=points)

    def _clear_all(self) -> None:
        self.workspace.model.update(calibration_points={})

    def _on_model_changed(self, names: set) -> None:
        if names & {"calibration_points", "markers_path", "calibration_frame"}:
            self._refresh()

    def _show_colours(self) -> None:
        """Put each joint's label colour (the marker set's display colour) beside its name."""
        for row in range(len(JOINTS)):
            swatch = QPixmap(14, 14)
            swatch.fill(QColor(*[int(c) for c in self.workspace.colours[row]]))
            self.joints.item(row).setIcon(QIcon(swatch))

    def _refresh(self) -> None:
        project = self.workspace.model.project
        for row, name in enumerate(JOINTS):
            point = project.calibration_points.get(name)
            text = f"{name}   ({point[0]:.0f}, {point[1]:.0f})" if point else f"{name}   -"
            self.joints.item(row).setText(text)
        done = len(project.calibration_points)
        markers = project.markers_path or "the default marker set"
        where = (f" on frame {project.calibration_frame}" if done else
                 "; the clicks go on the frame shown when the first one is made")
        self.markers_label.setText(f"{done} of {len(JOINTS)} joints clicked{where}. "
                                   f"Tracking uses {markers}.")
        self.derive_button.setEnabled(done == len(JOINTS))
