"""An orbit view without OpenGL: 3D joints projected through a virtual camera into a 2D plot.

The virtual camera is :func:`recon.camera.look_at` around a target in a Y-up world
(azimuth 0 looks at the front of a subject facing +Z; positive azimuth moves
towards the subject's left; positive elevation looks down), so the view works
offscreen and on machines without GL.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QGridLayout, QLabel, QPushButton, QSlider, QVBoxLayout, QWidget

from recon.camera import Camera, look_at

from .common import segments

VIEW_WIDTH, VIEW_HEIGHT, VIEW_FOCAL_PX = 800, 600, 900.0
_LEFT = [5, 6, 7, 11, 12, 13]
_RIGHT = [8, 9, 10, 14, 15, 16]
PRESETS = {"Front": (0, 5), "Left side": (90, 5), "Back": (180, 5), "Top": (0, 85)}


def orbit_camera(target: np.ndarray, distance: float, azimuth_deg: float,
                 elevation_deg: float) -> Camera:
    """Return the virtual camera of the orbit view."""
    return Camera(VIEW_FOCAL_PX, VIEW_WIDTH, VIEW_HEIGHT,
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


class OrbitPlot(QWidget):
    """Sliders for azimuth, elevation and distance over a plot of one skeleton.

    The owner calls :meth:`show_skeleton`; moving a slider redraws the last one shown.
    """

    def __init__(self, azimuth: int = 30, elevation: int = 15, distance: float = 4.0,
                 parent: QWidget | None = None):
        super().__init__(parent)
        self.plot = pg.PlotWidget()
        self.plot.setAspectLocked(True)
        self.plot.invertY(True)
        for side in ("left", "bottom"):
            self.plot.hideAxis(side)
        self.plot.setMenuEnabled(False)
        self.plot.setMouseEnabled(False, False)
        self.grid = self.plot.plot(pen=pg.mkPen(110, 110, 110, 150), connect="pairs")
        self.trail = self.plot.plot(pen=pg.mkPen(80, 170, 255, 120, width=1))
        self.bones = self.plot.plot(pen=pg.mkPen(240, 240, 240, width=3), connect="pairs")
        self.left = self.plot.plot(pen=None, symbol="o", symbolSize=8, symbolBrush=(255, 90, 90))
        self.right = self.plot.plot(pen=None, symbol="o", symbolSize=8, symbolBrush=(90, 160, 255))
        self.middle = self.plot.plot(pen=None, symbol="o", symbolSize=8, symbolBrush=(230, 230, 230))
        self.azimuth = self._slider(-180, 180, azimuth)
        self.elevation = self._slider(-10, 85, elevation)
        self.distance = self._slider(15, 150, int(distance * 10))  # decimetres
        self.readout = QLabel()
        self._shown: tuple | None = None
        self._build_layout()
        for slider in (self.azimuth, self.elevation, self.distance):
            slider.valueChanged.connect(self._redraw)
        self.plot.setRange(xRange=(0, VIEW_WIDTH), yRange=(0, VIEW_HEIGHT), padding=0)

    @staticmethod
    def _slider(low: int, high: int, value: int) -> QSlider:
        slider = QSlider(Qt.Orientation.Horizontal)
        slider.setRange(low, high)
        slider.setValue(value)
        return slider

    def _build_layout(self) -> None:
        grid = QGridLayout()
        for row, (name, slider) in enumerate((("Azimuth", self.azimuth),
                                              ("Elevation", self.elevation),
                                              ("Distance", self.distance))):
            grid.addWidget(QLabel(name), row, 0)
            grid.addWidget(slider, row, 1, 1, len(PRESETS) - 1)
        for col, (name, (az, el)) in enumerate(PRESETS.items()):
            button = QPushButton(name)
            button.clicked.connect(lambda _=False, a=az, e=el: self.set_view(a, e))
            grid.addWidget(button, 3, col)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(grid)
        layout.addWidget(self.plot, 1)
        layout.addWidget(self.readout)

    def set_view(self, azimuth: int, elevation: int) -> None:
        """Look from ``azimuth`` and ``elevation`` degrees (one redraw)."""
        for slider, value in ((self.azimuth, azimuth), (self.elevation, elevation)):
            slider.blockSignals(True)
            slider.setValue(value)
            slider.blockSignals(False)
        self._redraw()

    def show_skeleton(self, joints_world: np.ndarray | None, target: np.ndarray | None = None,
                      trail_world: np.ndarray | None = None, floor_y: float | None = None) -> None:
        """Draw joints (17, 3), metres, Y-up world, looking at ``target`` (default: the pelvis).

        ``trail_world`` (F, 3) is drawn as a path (the pelvis over the clip); the floor
        grid lies at height ``floor_y`` (default: the lower ankle).
        """
        self._shown = None if joints_world is None else (joints_world, target, trail_world,
                                                          floor_y)
        self._redraw()

    def _redraw(self, *_):
        items = (self.grid, self.trail, self.bones, self.left, self.right, self.middle)
        if self._shown is None:
            for item in items:
                item.setData([], [])
            self.readout.setText("")
            return
        joints, target, trail, floor_y = self._shown
        target = joints[0] if target is None else target
        floor_y = float(np.nanmin(joints[[13, 16], 1])) if floor_y is None else floor_y
        camera = orbit_camera(target, self.distance.value() / 10, self.azimuth.value(),
                              self.elevation.value())
        grid = floor_grid(target, floor_y, 1.5)
        _set_pairs(self.grid, project_world(camera, grid.reshape(-1, 3)))
        if trail is not None:
            path = project_world(camera, trail)
            self.trail.setData(path[:, 0], path[:, 1], connect="finite")
        else:
            self.trail.setData([], [])
        px = project_world(camera, joints)
        _set_pairs(self.bones, segments(px))
        for item, rows in ((self.left, _LEFT), (self.right, _RIGHT), (self.middle, slice(0, 5))):
            item.setData(px[rows, 0], px[rows, 1])
        self.readout.setText(f"left side red, right side blue; azimuth {self.azimuth.value()}, "
                             f"elevation {self.elevation.value()} deg, "
                             f"{self.distance.value() / 10:.1f} m")


def _set_pairs(item, points: np.ndarray) -> None:
    item.setData(points[:, 0], points[:, 1], connect="pairs")
