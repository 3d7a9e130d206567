"""Review: the reconstructed motion, frame by frame, seen from any viewpoint (see :mod:`.orbit`)."""

from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import QCheckBox, QLabel, QVBoxLayout, QWidget

from recon.skeleton import JOINTS

from ..workspace import Workspace
from .orbit import OrbitPlot


class ReviewView(QWidget):
    """An orbit plot of the current frame of the reconstruction, with the pelvis path."""

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self.orbit = OrbitPlot(azimuth=30, elevation=15, distance=4.5)
        self.follow = QCheckBox("Follow the subject")
        self.follow.setChecked(True)
        self.info = QLabel()
        layout = QVBoxLayout(self)
        layout.addWidget(self.follow)
        layout.addWidget(self.orbit, 1)
        layout.addWidget(self.info)
        self.follow.toggled.connect(self.redraw)
        workspace.review_changed.connect(self._on_review)
        workspace.frame_changed.connect(self.redraw)
        self._positions: np.ndarray | None = None
        self._on_review()

    def _on_review(self) -> None:
        review = self.workspace.review
        self._positions = None if review is None else review.positions_world()
        self.redraw()

    def showEvent(self, event):  # noqa: N802 (Qt override)
        """Draw what changed while the tab was hidden."""
        super().showEvent(event)
        self.redraw()

    def redraw(self, *_):
        """Draw the current frame (only while shown: hidden tabs cost nothing per frame)."""
        if not self.isVisible():
            return
        pos = self._positions
        if pos is None:
            self.orbit.show_skeleton(None)
            self.info.setText("No reconstruction yet: run Reconstruct.")
            return
        frame = int(np.clip(self.workspace.tracks_index(), 0, len(pos) - 1))
        path = pos[:, 0]
        target = path[frame] if self.follow.isChecked() else np.nanmean(path, axis=0)
        floor_y = float(np.nanmin(pos[:, [13, 16], 1]))
        self.orbit.show_skeleton(pos[frame], target, path, floor_y)
        self.info.setText(frame_summary(self.workspace.review, frame, self.workspace.track_start))


def frame_summary(review, frame: int, start: int = 0) -> str:
    """Return one line on how well ``frame`` of a reconstruction fits its labels; ``start``:
    the video frame of the reconstruction's frame 0."""
    text = f"frame {frame}" + (f" (video frame {frame + start})" if start else "")
    residual = review.residual_px[frame]
    if np.isfinite(residual).any():
        worst = int(np.nanargmax(residual))
        text += (f": residual mean {np.nanmean(residual):.1f} px, worst {JOINTS[worst]} "
                 f"{residual[worst]:.1f} px")
    if not review.ok[frame]:
        text += "; could not be fitted"
    if review.flagged[frame]:
        text += "; the residual jumps here (a limb may have flipped in depth)"
    if review.turned[frame]:
        text += ("; torso turned back (by the way the subject walks and its limbs, or by its"
                 " labels after a swing)")
    if review.twisted[frame]:
        text += "; trunk twisted the other way against the hips (its labels fit better)"
    return text
