"""Reconstruction: solve the 3D motion from the tracks and the first-frame pose."""

from __future__ import annotations

import json
import os

from PySide6.QtWidgets import (QComboBox, QDoubleSpinBox, QFormLayout, QLabel, QSpinBox,
                               QVBoxLayout, QWidget)

from recon.mtp.gravity import TOLD_SIZE_WARNING

from ...commands.reconstruct import DEFAULT_MODE
from ..workspace import Workspace
from .common import TaskControls
from .plots import FramePlots

MODES = ("mtp+", "mtp", "independent")
_MODE_TEXT = {"": f"default ({DEFAULT_MODE})", "mtp+": "mtp+ (ours)", "mtp": "mtp (the paper)",
              "independent": "independent frames (baseline)"}

FOCAL_TIP = ("The focal length of the camera that shot the video, in pixels: half the image\n"
             "width over tan(half the horizontal field of view). Not sure? Guess it long (a\n"
             "narrower field of view): told 20 % too short it cost about five times what 20 %\n"
             "too long did (benchmarks/focal_sweep.py).")


class ReconstructPanel(QWidget):
    """Mode and focal length, the Reconstruct button, and the per-frame plots."""

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self._report_read: tuple = (None, {})   # ((report path, mtime), its first_frame)
        self.mode_box = QComboBox()
        for mode in ("",) + MODES:
            self.mode_box.addItem(_MODE_TEXT[mode], mode)
        self.focal_spin = QDoubleSpinBox()
        self.focal_spin.setRange(0, 20000)
        self.focal_spin.setDecimals(1)
        self.focal_spin.setSpecialValueText("default (60 deg field of view)")
        self.focal_spin.setSuffix(" px")
        self.focal_spin.setKeyboardTracking(False)
        self.focal_spin.setToolTip(FOCAL_TIP)
        self.passes_spin = QSpinBox()
        self.passes_spin.setRange(-1, 10)
        self.passes_spin.setSpecialValueText("default")
        self.cutoff_spin = QDoubleSpinBox()
        self.cutoff_spin.setRange(0, 20)
        self.cutoff_spin.setDecimals(1)
        self.cutoff_spin.setSuffix(" Hz")
        self.cutoff_spin.setSpecialValueText("default")
        for spin in (self.passes_spin, self.cutoff_spin):
            spin.setKeyboardTracking(False)
        self.controls = TaskControls("Reconstruct")
        self._pose_at_last_run: dict | None = None
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        self.plots = FramePlots()
        form = QFormLayout()
        form.addRow("Mode", self.mode_box)
        form.addRow("Focal length", self.focal_spin)
        form.addRow("Filter passes", self.passes_spin)
        form.addRow("Low-pass cut-off", self.cutoff_spin)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.controls)
        layout.addWidget(self.summary)
        layout.addWidget(self.plots, 1)
        self.controls.start_clicked.connect(self.start)
        self.mode_box.currentIndexChanged.connect(self._on_settings)
        for widget in (self.focal_spin, self.passes_spin, self.cutoff_spin):
            widget.valueChanged.connect(self._on_settings)
        self.plots.frame_requested.connect(
            lambda k: workspace.set_frame(k + workspace.track_start))
        workspace.review_changed.connect(self._show_review)
        workspace.frame_changed.connect(
            lambda index: self.plots.set_frame_index(workspace.tracks_index(index)))
        workspace.model.changed.connect(self._on_model_changed)
        workspace.runner.busy_changed.connect(
            lambda busy: self.controls.start_button.setEnabled(not busy))
        self._refresh_settings()
        self._show_review()

    def start(self) -> None:
        """Write the pose file and reconstruct the tracks in the worker."""
        project = self.workspace.model.project
        if project.tracks_path is None:
            self.workspace.error.emit("track the video first: reconstruction needs tracks")
            return
        if project.pose is None:
            self.workspace.error.emit("pose the first frame first (the Pose tab)")
            return
        if project.pose_frame != project.track_start:
            self.workspace.error.emit(
                f"the first-frame pose was set on video frame {project.pose_frame}, but the "
                f"tracks now start at frame {project.track_start}: pose that frame first "
                "(the Pose tab poses it again when it opens)")
            return
        folder = self.workspace.outputs()
        if folder is None:
            return
        try:
            pose_path = self.workspace.pipeline.write_pose_file(folder / "pose.json", project.pose)
        except (ValueError, OSError, ImportError) as exc:
            self.workspace.error.emit(f"writing the pose file failed: {exc}")
            return
        self.workspace.model.update(pose_path=str(pose_path))
        self._pose_at_last_run = project.pose.to_dict()
        job = self.workspace.pipeline.reconstruct_job(
            project.tracks_path, project.pose, project.focal_px, project.mode,
            folder / "reconstruction.npz", folder / "report.json",
            height_guessed=not project.height_measured, solved=project.pose_solved,
            filter_passes=project.filter_passes, cutoff_hz=project.cutoff_hz)
        self.workspace.runner.run(job, self.controls, self._on_result, "Reconstruction")

    def _on_result(self, review) -> None:
        if review is None:
            return
        folder = self.workspace.outputs()
        self.workspace.take_output(reconstruction_path=str(folder / "reconstruction.npz"),
                                   report_path=str(folder / "report.json"))

    def _on_settings(self, *_):
        passes = self.passes_spin.value()
        with self.workspace.model.changed.blocked(self._on_model_changed):
            self.workspace.model.update(mode=self.mode_box.currentData() or None,
                                        focal_px=self.focal_spin.value() or None,
                                        filter_passes=None if passes < 0 else passes,
                                        cutoff_hz=self.cutoff_spin.value() or None)

    def _on_model_changed(self, names: set) -> None:
        if names & {"mode", "focal_px", "filter_passes", "cutoff_hz"}:
            self._refresh_settings()
        if names & {"pose", "tracks_path"}:
            self._show_review()

    def _refresh_settings(self) -> None:
        project = self.workspace.model.project
        widgets = (self.mode_box, self.focal_spin, self.passes_spin, self.cutoff_spin)
        for widget in widgets:
            widget.blockSignals(True)
        self.mode_box.setCurrentIndex(max(self.mode_box.findData(project.mode or ""), 0))
        self.focal_spin.setValue(project.focal_px or 0.0)
        self.passes_spin.setValue(-1 if project.filter_passes is None else project.filter_passes)
        self.cutoff_spin.setValue(project.cutoff_hz or 0.0)
        for widget in widgets:
            widget.blockSignals(False)

    def _show_review(self) -> None:
        review = self.workspace.review
        self.plots.show_review(review)
        if review is None:
            self.summary.setText("No reconstruction yet.")
            return
        failed = int((~review.ok).sum())
        text = f"{review.motion.n_frames} frames reconstructed; {failed} could not be fitted."
        first = self._report_first_frame()
        scale, ratio = first.get("size_scale"), first.get("free_fall_ratio")
        if isinstance(scale, (int, float)) and scale != 1.0:
            text += (f" The clip's jumps fell faster than gravity for the posed body: it was "
                     f"scaled by {scale:.2f}; tick 'measured' by the body height on the Pose "
                     "tab to keep the height you gave.")
        elif isinstance(ratio, (int, float)) and ratio > TOLD_SIZE_WARNING:
            text += (f" In the clip's jumps the body falls at {ratio:.2f} g at the size you "
                     f"gave, and nothing falls faster than g: the subject is probably about "
                     f"{1 / ratio:.0%} of that height (the Pose tab's body height).")
        if self._is_stale():
            text += " The tracks or the first-frame pose changed since: reconstruct again."
        self.summary.setText(text)

    def _report_first_frame(self) -> dict:
        """The report's ``first_frame`` entry ({} without a report).

        A long clip's report is megabytes and the summary is shown on every change of
        the project, so it is read again only when the file changed.
        """
        path = self.workspace.model.project.report_path
        try:
            key = (path, os.path.getmtime(path))
        except (OSError, TypeError):
            return {}
        if self._report_read[0] != key:
            try:
                with open(path, encoding="utf-8") as f:
                    first = json.load(f).get("first_frame")
            except (OSError, ValueError, AttributeError):
                first = None
            self._report_read = (key, first if isinstance(first, dict) else {})
        return self._report_read[1]

    def _is_stale(self) -> bool:
        """True if the tracks or the pose are newer than the reconstruction on disk."""
        project = self.workspace.model.project
        try:
            made = os.path.getmtime(project.reconstruction_path)
            inputs = [os.path.getmtime(p) for p in (project.tracks_path,) if p]
        except (OSError, TypeError):
            return False
        pose_changed = self._pose_at_last_run is not None and project.pose is not None \
            and project.pose.to_dict() != self._pose_at_last_run
        return pose_changed or any(t > made for t in inputs)
