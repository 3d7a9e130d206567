"""The video frame with the tracked labels, calibration clicks and the posable skeleton on top."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (QHBoxLayout, QLabel, QPushButton, QSlider, QSpinBox, QVBoxLayout,
                               QWidget)

from recon.skeleton import JOINTS

from .common import segments
from .pose_graph import PoseGraph


class FrameView(QWidget):
    """Shows one video frame and its overlays; the slider picks the frame.

    Signals: ``frame_requested(index)`` when the operator moves the slider,
    ``image_clicked(x, y)`` with pixel coordinates of a left click on the image.
    The owner sets what is shown through the ``show_*`` methods.
    """

    frame_requested = Signal(int)
    image_clicked = Signal(float, float)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.graphics = pg.GraphicsLayoutWidget()
        self.view = self.graphics.addViewBox(lockAspect=True, invertY=True, enableMenu=False)
        self.image = pg.ImageItem(axisOrder="row-major")  # OpenCV frames are (row, col)
        self.image.setPos(-0.5, -0.5)  # pixel centres on whole numbers, as in recon.camera
        self.view.addItem(self.image)
        self.bones = pg.PlotDataItem(connect="pairs", pen=pg.mkPen(255, 255, 255, 140, width=1))
        self.fit = pg.PlotDataItem(connect="pairs", pen=pg.mkPen(90, 255, 120, 230, width=2))
        self.labels = pg.ScatterPlotItem(size=9, pxMode=True)
        self.clicks = pg.ScatterPlotItem(size=14, symbol="+", pxMode=True,
                                         pen=pg.mkPen(255, 255, 0, width=2))
        self.pose = PoseGraph()
        for item in (self.bones, self.fit, self.labels, self.clicks, self.pose):
            self.view.addItem(item)
        self._click_texts: list[pg.TextItem] = []
        self.hint = pg.TextItem("Open a video: File > Open video... (Ctrl+O)",
                                color=(220, 220, 220), anchor=(0.5, 0.5))
        self.hint.setPos(320, 240)
        self.view.addItem(self.hint)
        self.view.setRange(xRange=(0, 640), yRange=(0, 480), padding=0.02)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.spin = QSpinBox()
        self.info = QLabel("no video")
        self.fit_button = QPushButton("Fit")
        self.fit_button.setToolTip("Show the whole frame (the wheel zooms, dragging pans)")
        self.fit_button.clicked.connect(lambda: self.view.autoRange(padding=0.01))
        self.play_button = QPushButton("Play")
        self.play_button.setCheckable(True)
        self.play_timer = QTimer(self)
        self.play_timer.timeout.connect(self._next_frame)
        self.play_button.toggled.connect(self._on_play)
        self._shown_image_key = None
        self._build_layout()
        self._add_shortcuts()
        self.slider.valueChanged.connect(self._on_slider)
        self.spin.valueChanged.connect(self._on_slider)
        self.view.scene().sigMouseClicked.connect(self._on_scene_click)
        self.set_frame_count(0)
        self.pose.setVisible(False)

    def _build_layout(self) -> None:
        row = QHBoxLayout()
        row.addWidget(self.play_button)
        row.addWidget(QLabel("Frame"))
        row.addWidget(self.slider, 1)
        row.addWidget(self.spin)
        row.addWidget(self.info)
        row.addWidget(self.fit_button)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.graphics, 1)
        layout.addLayout(row)

    def _add_shortcuts(self) -> None:
        """Left/Right step a frame, Home/End jump, Space plays, while the video has focus."""
        self.graphics.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        keys = ((Qt.Key.Key_Left, lambda: self.step(-1)), (Qt.Key.Key_Right, lambda: self.step(1)),
                (Qt.Key.Key_Home, lambda: self.slider.setValue(0)),
                (Qt.Key.Key_End, lambda: self.slider.setValue(self.slider.maximum())),
                (Qt.Key.Key_Space, self.play_button.toggle))
        for key, action in keys:
            shortcut = QShortcut(QKeySequence(key), self.graphics)
            shortcut.setContext(Qt.ShortcutContext.WidgetShortcut)
            shortcut.activated.connect(action)

    def step(self, frames: int) -> None:
        """Move ``frames`` frames forward (or back), within the video."""
        self.slider.setValue(self.slider.value() + frames)

    # --- frame selection -----------------------------------------------------------------
    def set_frame_count(self, n_frames: int) -> None:
        """Let the slider cover ``n_frames`` frames."""
        top = max(n_frames - 1, 0)
        for widget in (self.slider, self.spin):
            widget.blockSignals(True)
            widget.setRange(0, top)
            widget.blockSignals(False)
        for widget in (self.slider, self.spin, self.play_button):
            widget.setEnabled(n_frames > 1)

    def set_frame_index(self, index: int) -> None:
        """Move the slider to ``index`` without asking for the frame again (no echo)."""
        for widget in (self.slider, self.spin):
            widget.blockSignals(True)
            widget.setValue(index)
            widget.blockSignals(False)
        self.info.setText(f"{index} / {self.slider.maximum()}")

    def set_fps(self, fps: float) -> None:
        """Play at ``fps`` frames per second."""
        self.play_timer.setInterval(int(1000 / max(fps, 1.0)))

    def _on_play(self, playing: bool) -> None:
        self.play_button.setText("Pause" if playing else "Play")
        if playing:
            self.play_timer.start()
        else:
            self.play_timer.stop()

    def _next_frame(self) -> None:
        top = self.slider.maximum()
        self.slider.setValue(0 if self.slider.value() >= top else self.slider.value() + 1)

    def _on_slider(self, value: int) -> None:
        self.set_frame_index(value)
        self.frame_requested.emit(value)

    # --- what is shown -----------------------------------------------------------------------
    def is_showing(self, key) -> bool:
        """True if the frame named ``key`` (see :meth:`show_image`) is on screen."""
        return key is not None and key == self._shown_image_key

    def show_image(self, rgb: np.ndarray | None, key=None) -> None:
        """Show an RGB frame (H, W, 3) uint8, or clear the image.

        ``key`` names the frame (e.g. video and index): the same key again is not redrawn.
        """
        if key is not None and key == self._shown_image_key:
            return
        self._shown_image_key = key
        self.hint.setVisible(rgb is None)
        if rgb is None:
            self.image.clear()
            return
        first = self.image.image is None or self.image.image.shape != rgb.shape
        self.image.setImage(rgb, autoLevels=False, levels=(0, 255))
        if first:
            self.view.autoRange(padding=0.01)

    def show_labels(self, points: np.ndarray | None, confidence: np.ndarray | None,
                    colours: np.ndarray) -> None:
        """Show tracked labels (17, 2) px; filled gaps hollow, missing ones not at all."""
        if points is None:
            self.labels.setData([], [])
            self.bones.setData([], [])
            return
        seen = confidence > 0
        brushes = [pg.mkBrush(*colours[j], 255 if confidence[j] >= 1 else 60)
                   for j in range(len(JOINTS))]
        pens = [pg.mkPen(0, 0, 0) if confidence[j] >= 1 else pg.mkPen(*colours[j], width=2)
                for j in range(len(JOINTS))]
        idx = np.flatnonzero(seen)
        self.labels.setData(pos=points[idx], brush=[brushes[j] for j in idx],
                            pen=[pens[j] for j in idx], data=idx)
        pairs = segments(points)
        self.bones.setData(pairs[:, 0], pairs[:, 1])

    def show_fit(self, points_px: np.ndarray | None) -> None:
        """Show the reconstructed skeleton projected into the frame (17, 2) px, or hide it."""
        if points_px is None:
            self.fit.setData([], [])
            return
        pairs = segments(points_px)
        self.fit.setData(pairs[:, 0], pairs[:, 1])

    def show_clicks(self, clicks: dict, current: str | None = None,
                    colours: dict | None = None) -> None:
        """Show calibration clicks {joint: (x, y)} as crosses; only ``current`` is named.

        ``colours`` ({joint: (r, g, b)}) draws each cross in its label's colour, so a
        click on the wrong label stands out.
        """
        for text in self._click_texts:
            self.view.removeItem(text)
        self._click_texts = []
        if not clicks:
            self.clicks.setData([], [])
            return
        names = list(clicks)
        pens = [pg.mkPen(*(colours or {}).get(name, (255, 255, 0)), width=2) for name in names]
        self.clicks.setData(pos=np.array([clicks[n] for n in names], dtype=float), pen=pens)
        if current in clicks:
            text = pg.TextItem(current, color=(255, 255, 0), anchor=(0, 1))
            text.setPos(clicks[current][0] + 5, clicks[current][1] - 5)
            self.view.addItem(text)
            self._click_texts.append(text)

    def show_pose(self, points_px: np.ndarray | None, selected: int = -1) -> None:
        """Show the posable skeleton at ``points_px`` (17, 2), or hide it (None)."""
        self.pose.setVisible(points_px is not None)
        if points_px is not None:
            self.pose.set_positions(points_px, selected)

    def _on_scene_click(self, event) -> None:
        if event.button() != Qt.MouseButton.LeftButton or self.image.image is None:
            return
        point = self.view.mapSceneToView(event.scenePos())
        h, w = self.image.image.shape[:2]
        if -0.5 <= point.x() < w - 0.5 and -0.5 <= point.y() < h - 0.5:
            self.image_clicked.emit(float(point.x()), float(point.y()))
