"""A posable skeleton drawn over the video: a draggable node graph (pyqtgraph's CustomGraphItem)."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QObject, Qt, Signal

from recon.skeleton import JOINTS

from .common import EDGES

_NODE_PX = 11
_SELECTED_BRUSH = pg.mkBrush(255, 230, 0, 255)
_NODE_BRUSH = pg.mkBrush(255, 255, 255, 200)


class PoseGraphSignals(QObject):
    """Signals of :class:`PoseGraph` (graphics items cannot carry signals of their own)."""

    joint_dragged = Signal(int, float, float)  # joint index, target pixel x, y
    joint_selected = Signal(int)
    drag_finished = Signal()


class PoseGraph(pg.GraphItem):
    """Skeleton nodes at pixel positions; drag a node to ask for the joint to move there."""

    def __init__(self):
        super().__init__()
        self.signals = PoseGraphSignals()
        self._pos = np.zeros((len(JOINTS), 2))
        self._selected = -1
        self._dragging = -1
        self._drag_offset = np.zeros(2)
        self.scatter.sigClicked.connect(self._on_clicked)

    def set_positions(self, points_px: np.ndarray, selected: int = -1) -> None:
        """Show the joints at ``points_px`` (17, 2), the ``selected`` one highlighted."""
        self._pos = np.array(points_px, dtype=float)
        self._selected = selected
        brushes = [_SELECTED_BRUSH if j == selected else _NODE_BRUSH for j in range(len(JOINTS))]
        self.setData(pos=self._pos, adj=EDGES, size=_NODE_PX, pxMode=True, symbolBrush=brushes,
                     symbolPen=pg.mkPen(20, 20, 20), pen=pg.mkPen(255, 255, 255, 220, width=2),
                     data=np.arange(len(JOINTS)))

    def _on_clicked(self, _scatter, points, *_):
        if len(points):
            self.signals.joint_selected.emit(int(points[0].data()))

    def mouseDragEvent(self, ev):  # noqa: N802 (Qt override)
        if ev.button() != Qt.MouseButton.LeftButton:
            ev.ignore()
            return
        if ev.isStart():
            hits = self.scatter.pointsAt(ev.buttonDownPos())
            if len(hits) == 0:
                ev.ignore()
                return
            self._dragging = int(hits[0].data())
            self._drag_offset = self._pos[self._dragging] - np.array(
                [ev.buttonDownPos().x(), ev.buttonDownPos().y()])
            self.signals.joint_selected.emit(self._dragging)
        elif ev.isFinish():
            self._dragging = -1
            self.signals.drag_finished.emit()
            return
        elif self._dragging < 0:
            ev.ignore()
            return
        target = np.array([ev.pos().x(), ev.pos().y()]) + self._drag_offset
        self.signals.joint_dragged.emit(self._dragging, float(target[0]), float(target[1]))
        ev.accept()
