"""Tracking: run the colour-label tracker over the video, with progress and Cancel."""

from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import (QFormLayout, QHBoxLayout, QHeaderView, QLabel, QPushButton,
                               QSpinBox, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget)

from recon.skeleton import JOINTS

from ..workspace import Workspace
from .common import TaskControls


class TrackPanel(QWidget):
    """Track button, start frame, gap setting and a summary of the tracks in the project.

    The start frame is where the tracks (and so the posed first frame, the reconstruction
    and the BVH) begin: a video that opens before the subject stands in view, every label
    showing, is tracked from a later frame.
    """

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self.max_gap = QSpinBox()
        self.max_gap.setRange(0, 60)
        self.max_gap.setValue(10)
        self.max_gap.setSuffix(" frames")
        self.start_frame, self.here_button, start_row = self._frame_row(
            "The first frame tracked: every label must show in it. The tracks, the posed "
            "first frame and the BVH start here.", "Start the tracking at the frame on screen")
        self.start_frame.setValue(workspace.track_start)
        self.end_frame, self.end_here_button, end_row = self._frame_row(
            "Track up to this frame, not including it (a subject who walks out of view at "
            "the end)", "Stop the tracking before the frame on screen")
        self.end_frame.setSpecialValueText("the video's end")      # 0: to the video's end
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
        form.addRow("Start at frame", start_row)
        form.addRow("End before frame", end_row)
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

    def _frame_row(self, tip: str, button_tip: str) -> tuple[QSpinBox, QPushButton, QHBoxLayout]:
        """Return a frame number box, its *Current frame* button and the row holding both."""
        spin = QSpinBox()
        spin.setRange(0, 10 ** 6)
        spin.setToolTip(tip)
        button = QPushButton("Current frame")
        button.setToolTip(button_tip)
        button.clicked.connect(lambda: spin.setValue(self.workspace.frame_index))
        row = QHBoxLayout()
        row.addWidget(spin, 1)
        row.addWidget(button)
        return spin, button, row

    def start(self) -> None:
        """Track the project's video into ``tracks.csv`` in its output folder."""
        project = self.workspace.model.project
        if project.video_path is None:
            self.workspace.error.emit("open a video before tracking")
            return
        folder = self.workspace.outputs()
        if folder is None:
            return
        start, end = self.start_frame.value(), self.end_frame.value() or None
        if end is not None and end <= start:
            self.workspace.error.emit(f"the tracking must end after it starts: end before "
                                      f"frame {end}, start at frame {start}")
            return
        job = self.workspace.pipeline.track_job(project.video_path, project.markers_path,
                                                folder / "tracks.csv", self.max_gap.value(),
                                                start, end)
        self.workspace.runner.run(job, self.controls,
                                  lambda path: self._on_result(path, start), "Tracking")

    def _on_result(self, tracks_path, start: int = 0) -> None:
        if tracks_path is not None:
            self.workspace.model.update(track_start=start)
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
        start = self.workspace.track_start
        self.start_frame.setValue(start)
        first = f"video frames {start} to {start + tracks.n_frames - 1}, " if start else ""
        self.summary.setText(f"{tracks.n_frames} frames ({first}{tracks.fps:g} fps): "
                             f"{detected:.1f} % of labels detected, {filled:.1f} % filled, "
                             f"{100 - detected - filled:.1f} % missing.")
