"""Export: write the reconstructed motion as BVH, in the chosen units and joint names."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import (QComboBox, QFileDialog, QFormLayout, QLabel, QPushButton,
                               QVBoxLayout, QWidget)

from ..workspace import Workspace


class ExportPanel(QWidget):
    """Units and name preset (kept in the project) and an Export button."""

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self.units_box = QComboBox()
        self.units_box.addItem("centimetres (most tools)", "cm")
        self.units_box.addItem("metres", "m")
        self.names_box = QComboBox()
        for preset in workspace.pipeline.bvh_name_presets():
            self.names_box.addItem(preset, preset)
        self.export_button = QPushButton("Export BVH...")
        self.about = QLabel("Y up, root position and rotations in the BVH convention that "
                            "Blender, Maya and Unity import upright. Joint names "
                            "'conventional': Hips, Spine, Chest, Neck, Head, LeftArm, "
                            "LeftForeArm, LeftHand, ..., LeftUpLeg, LeftLeg, LeftFoot, ... "
                            "(recognised by humanoid retargeting tools); 'monocap': our "
                            "joint names (pelvis, waist, chest, ...).")
        self.about.setWordWrap(True)
        self.status = QLabel()
        self.status.setWordWrap(True)
        form = QFormLayout()
        form.addRow("Units", self.units_box)
        form.addRow("Joint names", self.names_box)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.about)
        layout.addWidget(self.export_button)
        layout.addWidget(self.status)
        layout.addStretch(1)
        self.units_box.currentIndexChanged.connect(self._on_settings)
        self.names_box.currentIndexChanged.connect(self._on_settings)
        self.export_button.clicked.connect(self._ask_and_export)
        workspace.model.changed.connect(self._on_model_changed)
        workspace.review_changed.connect(self._refresh)
        self._refresh()

    def export_to(self, path: str | Path) -> str | None:
        """Write the reconstruction to ``path`` as BVH; return the path, None on failure."""
        review = self.workspace.review
        if review is None:
            self.workspace.error.emit("reconstruct first: there is no motion to export")
            return None
        project = self.workspace.model.project
        try:
            written = self.workspace.pipeline.export_bvh(path, review.motion, project.bvh_units,
                                                         project.bvh_names)
        except (ValueError, OSError, ImportError) as exc:
            self.workspace.error.emit(f"BVH export failed: {exc}")
            return None
        self.workspace.model.update(bvh_path=str(written))
        self.workspace.message.emit(f"BVH written to {written}")
        return written

    def _ask_and_export(self) -> None:
        project = self.workspace.model.project
        folder = self.workspace.outputs()
        suggestion = project.bvh_path or (str(folder / "motion.bvh") if folder else "motion.bvh")
        path, _ = QFileDialog.getSaveFileName(self, "Export BVH", suggestion, "BVH (*.bvh)")
        if path:
            self.export_to(path)

    def _on_settings(self, *_):
        with self.workspace.model.changed.blocked(self._on_model_changed):
            self.workspace.model.update(bvh_units=self.units_box.currentData(),
                                        bvh_names=self.names_box.currentData())

    def _on_model_changed(self, names: set) -> None:
        if names & {"bvh_units", "bvh_names", "bvh_path"}:
            self._refresh()

    def _refresh(self) -> None:
        project = self.workspace.model.project
        for box, value in ((self.units_box, project.bvh_units), (self.names_box, project.bvh_names)):
            box.blockSignals(True)
            box.setCurrentIndex(max(box.findData(value), 0))
            box.blockSignals(False)
        review = self.workspace.review
        self.export_button.setEnabled(review is not None)
        if review is None:
            motion = "Nothing to export yet: reconstruct first."
        else:
            m = review.motion
            motion = f"{m.n_frames} frames at {m.fps:g} fps ({m.n_frames / m.fps:.1f} s)."
        last = f"Last export: {project.bvh_path}" if project.bvh_path else "Not exported yet."
        self.status.setText(f"{motion}\n{last}")
