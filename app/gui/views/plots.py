"""Per-frame plots of a reconstruction: the 2D residual and the deviation function (DF)."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Signal
from PySide6.QtWidgets import QVBoxLayout, QWidget

from ..results import ReviewData


class FramePlots(QWidget):
    """Residual (mean and max over joints, px) and summed DF per frame, with a frame cursor.

    ``frame_requested(index)`` when the operator drags the cursor or clicks a plot.
    """

    frame_requested = Signal(int)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.graphics = pg.GraphicsLayoutWidget()
        self.residual_plot = self.graphics.addPlot(row=0, col=0)
        self.residual_plot.setLabel("left", "residual", units="px")
        self.residual_plot.addLegend(offset=(-10, 10))
        self.deviation_plot = self.graphics.addPlot(row=1, col=0)
        self.deviation_plot.setLabel("left", "DF (sum)", units="px")
        self.deviation_plot.setLabel("bottom", "frame")
        self.deviation_plot.setXLink(self.residual_plot)
        for plot in (self.residual_plot, self.deviation_plot):
            # frames are whole numbers: "frame (x0.001)" on an empty plot helps nobody
            plot.getAxis("bottom").enableAutoSIPrefix(False)
        self.mean_curve = self.residual_plot.plot(pen=pg.mkPen(80, 170, 255, width=2), name="mean")
        self.max_curve = self.residual_plot.plot(pen=pg.mkPen(255, 140, 60), name="max")
        self.deviation_curve = self.deviation_plot.plot(pen=pg.mkPen(120, 220, 120, width=2))
        self.failed = self.deviation_plot.plot(pen=None, symbol="x", symbolSize=9,
                                               symbolBrush=(255, 60, 60), symbolPen=(255, 60, 60))
        # bands under the curves: frames whose torso mtp+ turned back (its walk and limbs,
        # or its labels after a swing), and those whose upper body took the other twist
        self.turned = self._band((190, 120, 255, 70), "torso turned back", -10)
        self.twisted = self._band((255, 190, 60, 60), "trunk twisted the other way", -11)
        self.flagged = self.residual_plot.plot(pen=None, symbol="t", symbolSize=10,
                                               symbolBrush=(255, 200, 0), symbolPen=None,
                                               name="residual jump")
        self.cursors = []
        for plot in (self.residual_plot, self.deviation_plot):
            cursor = pg.InfiniteLine(angle=90, movable=True, pen=pg.mkPen(255, 255, 0))
            cursor.sigPositionChanged.connect(self._on_cursor)
            plot.addItem(cursor)
            self.cursors.append(cursor)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.graphics)

    def _band(self, brush, name: str, z: float):
        """Return a filled step curve on the residual plot, drawn at depth ``z`` (behind the
        curves): one frame's band spans frame +- 0.5."""
        band = self.residual_plot.plot(stepMode="center", fillLevel=0, pen=None, brush=brush,
                                       name=name)
        band.setZValue(z)
        return band

    def show_review(self, review: ReviewData | None) -> None:
        """Plot ``review``'s per-frame numbers (or clear the plots)."""
        if review is None:
            for curve in (self.mean_curve, self.max_curve, self.deviation_curve, self.failed,
                          self.flagged):
                curve.setData([], [])
            for band in (self.turned, self.twisted):
                band.setData([0, 1], [0])
            for plot in (self.residual_plot, self.deviation_plot):
                plot.setRange(xRange=(0, 100), yRange=(0, 10), padding=0)
            return
        frames = np.arange(review.motion.n_frames)
        with np.errstate(all="ignore"):
            residual = np.asarray(review.residual_px, dtype=float)
            seen = np.isfinite(residual).any(axis=1)
            mean = np.full(len(frames), np.nan)
            peak = np.full(len(frames), np.nan)
            mean[seen] = np.nanmean(residual[seen], axis=1)
            peak[seen] = np.nanmax(residual[seen], axis=1)
        self.mean_curve.setData(frames, mean, connect="finite")
        self.max_curve.setData(frames, peak, connect="finite")
        self.deviation_curve.setData(frames, review.deviation, connect="finite")
        bad = np.flatnonzero(~np.asarray(review.ok, dtype=bool))
        self.failed.setData(bad, np.zeros(len(bad)))
        jumps = np.flatnonzero(review.flagged)
        self.flagged.setData(jumps, np.nan_to_num(peak[jumps]))
        top = float(np.nanmax(peak)) if np.isfinite(peak).any() else 1.0
        # each frame's band spans frame +- 0.5
        for band, marked in ((self.turned, review.turned), (self.twisted, review.twisted)):
            band.setData(np.arange(len(frames) + 1) - 0.5,
                         np.where(np.asarray(marked, bool), top, 0.0))
        for plot in (self.residual_plot, self.deviation_plot):
            plot.enableAutoRange()

    def set_frame_index(self, index: int) -> None:
        """Move the cursors to ``index`` (no echo)."""
        for cursor in self.cursors:
            cursor.blockSignals(True)
            cursor.setValue(index)
            cursor.blockSignals(False)

    def _on_cursor(self, cursor) -> None:
        index = int(round(cursor.value()))
        self.set_frame_index(index)
        self.frame_requested.emit(index)
