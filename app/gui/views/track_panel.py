"""Tracking: run the colour-label tracker over the video, with progress and Cancel."""

from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import (QFormLayout, QHeaderView, QLabel, QSpinBox, QTableWidget,
                               QTableWidgetItem, QVBoxLayout, QWidget)

from recon.skeleton import JOINTS

from ..workspace import Workspace
from .common import TaskControls


class TrackPanel(QWidget):
    """Track button, gap setting and a summary of the tracks in the project."""

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self.max_gap = QSpinBox()
        self.max_gap.setRange(0, 60)
        self.max_gap.setValue(10)
        self.max_gap.setSuffix(" frames")
        self.controls = TaskControls("Track")
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        # per joint: which label is hard to see, so the operator knows what to fix
        self.table = QTableWidget(len(JOINTS), 3)
        self.table.setHorizontalHeaderLabels(["detected %", "filled %", "missing %"])
        self.table.setVerticalHeaderLabels(list(JOINTS))
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        form = QFormLayout()
        form.addRow("Fill gaps up to", self.max_gap)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.controls)
        layout.addWidget(self.summary)
        layout.addWidget(self.table, 1)
        self.controls.start_clicked.connect(self.start)
        workspace.tracks_changed.connect(self._refresh)
        workspace.runner.busy_changed.connect(
            lambda busy: self.controls.start_button.setEnabled(not busy))
        self._refresh()

    def start(self) -> None:
        """Track the project's video into ``tracks.csv`` in its output folder."""
        project = self.workspace.model.project
        if project.video_path is None:
            self.workspace.error.emit("open a video before tracking")
            return
        folder = self.workspace.outputs()
        if folder is None:
            return
        job = self.workspace.pipeline.track_job(project.video_path, project.markers_path,
                                                folder / "tracks.csv", self.max_gap.value())
        self.workspace.runner.run(job, self.controls, self._on_result, "Tracking")

    def _on_result(self, tracks_path) -> None:
        if tracks_path is not None:
            self.workspace.take_output(tracks_path=str(tracks_path))

    def _refresh(self) -> None:
        tracks = self.workspace.tracks
        if tracks is None:
            # the empty table keeps the layout in place and shows what will be reported
            self.table.clearContents()
            self.summary.setText("No tracks yet.")
            return
        per_joint = np.stack([tracks.confidence >= 1,
                              (tracks.confidence > 0) & (tracks.confidence < 1),
                              tracks.confidence == 0]).mean(axis=1).T * 100  # (17, 3)
        for row, shares in enumerate(per_joint):
            for col, share in enumerate(shares):
                self.table.setItem(row, col, QTableWidgetItem(f"{share:.1f}"))
        detected = float(np.mean(tracks.confidence >= 1)) * 100
        filled = float(np.mean((tracks.confidence > 0) & (tracks.confidence < 1))) * 100
        self.summary.setText(f"{tracks.n_frames} frames at {tracks.fps:g} fps: "
                             f"{detected:.1f} % of labels detected, {filled:.1f} % filled, "
                             f"{100 - detected - filled:.1f} % missing.")
