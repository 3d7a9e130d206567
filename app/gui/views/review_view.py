"""Review: the reconstructed skeleton seen from any viewpoint through a virtual camera.

No OpenGL: the 3D joints are projected by :func:`recon.camera.look_at` and
:class:`recon.camera.Camera` and drawn as a 2D pyqtgraph plot, so the view works
offscreen and on machines without GL.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QCheckBox, QFormLayout, QLabel, QSlider, QVBoxLayout, QWidget

from recon.camera import Camera, look_at

from ..workspace import Workspace
from .common import segments

_VIEW_W, _VIEW_H, _VIEW_FOCAL = 800, 600, 900.0


def orbit_camera(target: np.ndarray, distance: float, azimuth_deg: float,
                 elevation_deg: float) -> Camera:
    """Return the virtual camera of the orbit view (world Y up, see :func:`look_at`)."""
    return Camera(_VIEW_FOCAL, _VIEW_W, _VIEW_H,
                  camera_from_world=look_at(target, distance, azimuth_deg, elevation_deg))


def project_world(camera: Camera, points_world: np.ndarray) -> np.ndarray:
    """Return pixels (..., 2) of world points (..., 3); NaN behind the camera."""
    cam = camera.camera_points_from_world(points_world)
    with np.errstate(divide="ignore", invalid="ignore"):
        px = camera.project(cam)
    px[cam[..., 2] <= 0.05] = np.nan
    return px


def floor_grid(centre: np.ndarray, floor_y: float, half_size: float, step: float = 0.5):
    """Return floor grid lines as (N, 2, 3) world segments around ``centre`` (x, z)."""
    ticks = np.arange(-half_size, half_size + 1e-9, step)
    lines = []
    for t in ticks:
        lines.append([[centre[0] + t, floor_y, centre[2] - half_size],
                      [centre[0] + t, floor_y, centre[2] + half_size]])
        lines.append([[centre[0] - half_size, floor_y, centre[2] + t],
                      [centre[0] + half_size, floor_y, centre[2] + t]])
    return np.array(lines)


class ReviewView(QWidget):
    """Azimuth and elevation sliders over an orbit plot of the current frame."""

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self.plot = pg.PlotWidget()
        self.plot.setAspectLocked(True)
        self.plot.invertY(True)
        self.plot.hideAxis("left")
        self.plot.hideAxis("bottom")
        self.plot.setMenuEnabled(False)
        self.grid = self.plot.plot(pen=pg.mkPen(110, 110, 110, 150), connect="pairs")
        self.path = self.plot.plot(pen=pg.mkPen(80, 170, 255, 120, width=1))
        self.bones = self.plot.plot(pen=pg.mkPen(240, 240, 240, width=3), connect="pairs")
        self.left = self.plot.plot(pen=None, symbol="o", symbolSize=8, symbolBrush=(255, 90, 90))
        self.right = self.plot.plot(pen=None, symbol="o", symbolSize=8, symbolBrush=(90, 160, 255))
        self.centre = self.plot.plot(pen=None, symbol="o", symbolSize=8, symbolBrush=(230, 230, 230))
        self.azimuth = self._slider(-180, 180, 30)
        self.elevation = self._slider(-10, 85, 15)
        self.follow = QCheckBox("Follow the subject")
        self.follow.setChecked(True)
        self.info = QLabel()
        form = QFormLayout()
        form.addRow("Azimuth", self.azimuth)
        form.addRow("Elevation", self.elevation)
        form.addRow("", self.follow)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.plot, 1)
        layout.addWidget(self.info)
        for widget in (self.azimuth, self.elevation):
            widget.valueChanged.connect(self.redraw)
        self.follow.toggled.connect(self.redraw)
        workspace.review_changed.connect(self._on_review)
        workspace.frame_changed.connect(self.redraw)
        self._positions: np.ndarray | None = None
        self._on_review()

    @staticmethod
    def _slider(low: int, high: int, value: int) -> QSlider:
        slider = QSlider(Qt.Orientation.Horizontal)
        slider.setRange(low, high)
        slider.setValue(value)
        return slider

    def _on_review(self) -> None:
        review = self.workspace.review
        self._positions = None if review is None else review.positions_world()
        self.redraw()
        if self._positions is not None:
            self.plot.setRange(xRange=(0, _VIEW_W), yRange=(0, _VIEW_H), padding=0)

    def redraw(self, *_):
        """Draw the current frame from the sliders' viewpoint."""
        pos = self._positions
        if pos is None:
            for item in (self.grid, self.path, self.bones, self.left, self.right, self.centre):
                item.setData([], [])
            self.info.setText("No reconstruction yet: run Reconstruct.")
            return
        frame = int(np.clip(self.workspace.frame_index, 0, len(pos) - 1))
        root_path = pos[:, 0]
        target = root_path[frame] if self.follow.isChecked() else np.nanmean(root_path, axis=0)
        spread = float(np.nanmax(np.ptp(root_path[:, [0, 2]], axis=0)))
        camera = orbit_camera(target, 4.0 + spread, self.azimuth.value(), self.elevation.value())
        floor_y = float(np.nanmin(pos[:, [13, 16], 1]))
        grid = floor_grid(np.nanmean(root_path, axis=0), floor_y, 1.5 + spread / 2)
        self._set_pairs(self.grid, project_world(camera, grid.reshape(-1, 3)))
        trail = project_world(camera, root_path)
        self.path.setData(trail[:, 0], trail[:, 1], connect="finite")
        px = project_world(camera, pos[frame])
        self._set_pairs(self.bones, segments(px))
        self.left.setData(px[[5, 6, 7, 11, 12, 13], 0], px[[5, 6, 7, 11, 12, 13], 1])
        self.right.setData(px[[8, 9, 10, 14, 15, 16], 0], px[[8, 9, 10, 14, 15, 16], 1])
        self.centre.setData(px[:5, 0], px[:5, 1])
        self.info.setText(f"frame {frame}: left side red, right side blue; "
                          f"azimuth {self.azimuth.value()} deg, elevation "
                          f"{self.elevation.value()} deg")

    @staticmethod
    def _set_pairs(item, points: np.ndarray) -> None:
        item.setData(points[:, 0], points[:, 1], connect="pairs")
