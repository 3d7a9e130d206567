"""First-frame posing: pick a joint, turn it with sliders within its limits (or drag it)."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QKeySequence
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFileDialog, QFormLayout,
                               QGridLayout, QGroupBox, QHBoxLayout, QLabel, QPushButton, QSlider,
                               QVBoxLayout, QWidget)

from recon.camera import CAMERA_FROM_UPRIGHT
from recon.skeleton import JOINTS, height_from_legs

from ..posing import (Pose, angle_bounds, default_pose, drag_joint, fit_to_labels,
                      place_on_labels)
from ..workspace import Workspace
from .common import TaskControls
from .orbit import OrbitPlot

_AXES = ("x", "y", "z")
UNDO_BURST_S = 0.6
"""Changes closer together than this (a drag, a slider moving) undo as one step."""
UNDO_DEPTH = 50


class _Undone(NamedTuple):
    """What Undo puts back: a pose, the video frame it was set on, and whether it was the
    auto pose as solved (which Reconstruct releases to its labels, as auto-init's)."""

    pose: Pose
    frame: int
    solved: bool


_HELP = ("{frame} is posed. Drag a joint in the video to turn its parent, or pick a joint "
         "and use the sliders. Drag the pelvis to move the body.")


class PosePanel(QWidget):
    """Edits the project's first-frame pose; every change is saved in the project at once.

    ``selection_changed(joint)`` tells the frame view which node to highlight.
    """

    selection_changed = Signal(int)

    def __init__(self, workspace: Workspace, parent: QWidget | None = None):
        super().__init__(parent)
        self.workspace = workspace
        self._replacing: Pose | None = None   # the automatic pose an auto pose may replace
        self._note = ""                       # said with the auto pose's result
        self.joint_box = QComboBox()
        self.joint_box.addItems(JOINTS)
        self.sliders: list[QSlider] = []
        self.spins: list[QDoubleSpinBox] = []
        self.root_spins = [self._spin(-20, 20, 0.01, " m") for _ in range(3)]
        self.height_spin = self._spin(1.0, 2.3, 0.01, " m")
        # Unticked, the height is a guess that mtp+ may shrink by the clip's free fall (as
        # `monocap run` without --height); typing a height, or a 3D first frame, ticks it.
        self.height_measured_box = QCheckBox("measured")
        self.place_button = QPushButton("Place on labels")
        self.fit_button = QPushButton("Fit limbs to labels")
        # The auto pose measures the body over the whole track and solves frame 0 (up to a
        # second or so): it runs as a job, so the window keeps working meanwhile.
        self.auto_controls = TaskControls("Auto pose (3D solve)")
        self.auto_button = self.auto_controls.start_button
        self.reset_button = QPushButton("T-pose")
        self.from_3d_button = QPushButton("From 3D positions...")
        self.write_button = QPushButton("Write pose file")
        self.undo_button = QPushButton("Undo")
        self.undo_button.setShortcut(QKeySequence.StandardKey.Undo)
        self.undo_button.setEnabled(False)
        tips = {self.place_button: "Move the body (depth and position) onto the labels of frame 0",
                self.fit_button: "Turn every joint so that the skeleton covers the labels",
                self.auto_button: "Solve the first frame from the labels, as --auto-init does",
                self.from_3d_button: "Read 3D joint positions of frame 0 (camera coordinates) "
                                     "from a JSON file or a truth file",
                self.reset_button: "Back to a T-pose facing the camera",
                self.write_button: "Write pose.json for `monocap reconstruct --first-frame`",
                self.undo_button: "Take back the last change (Ctrl+Z)",
                self.height_measured_box: "Tick if you know the subject's height. Unticked, "
                                          "mode mtp+ shrinks the body where the clip's jumps "
                                          "fall faster than gravity"}
        for button, tip in tips.items():
            button.setToolTip(tip)
        self._undo: list[_Undone] = []
        self._last_change_s = float("-inf")
        self.status = QLabel()
        self.status.setWordWrap(True)
        # seen from the subject's left: front/back mistakes, invisible in the video, show here
        self.orbit = OrbitPlot(azimuth=90, elevation=10, distance=4.0)
        self._build_layout()
        self._connect()
        workspace.model.changed.connect(self._on_model_changed)
        workspace.tracks_changed.connect(self._refresh)
        self._refresh()

    # --- construction ------------------------------------------------------------------------
    @staticmethod
    def _spin(low: float, high: float, step: float, suffix: str) -> QDoubleSpinBox:
        spin = QDoubleSpinBox()
        spin.setRange(low, high)
        spin.setSingleStep(step)
        spin.setDecimals(2 if step < 0.1 else 1)
        spin.setSuffix(suffix)
        spin.setKeyboardTracking(False)
        return spin

    def _build_layout(self) -> None:
        angles = self.angles_box = QGroupBox()
        grid = QGridLayout(angles)
        for axis, name in enumerate(_AXES):
            slider = QSlider(Qt.Orientation.Horizontal)
            spin = self._spin(-180, 180, 1.0, " deg")
            self.sliders.append(slider)
            self.spins.append(spin)
            grid.addWidget(QLabel(name), axis, 0)
            grid.addWidget(slider, axis, 1)
            grid.addWidget(spin, axis, 2)
        root = QGroupBox("Pelvis position (camera coordinates: x right, y down, z depth)")
        row = QHBoxLayout(root)
        for name, spin in zip(_AXES, self.root_spins):
            row.addWidget(QLabel(name))
            row.addWidget(spin)
        form = QFormLayout()
        form.addRow("Joint", self.joint_box)
        height_row = QHBoxLayout()
        self.height_spin.setToolTip("The subject's height, floor to the top of the head: the "
                                    "skeleton's thighs and shins are sized to it (the head "
                                    "label's place varies, the knees' and ankles' do not)")
        height_row.addWidget(self.height_spin, 1)
        height_row.addWidget(self.height_measured_box)
        form.addRow("Body height", height_row)
        buttons = QGridLayout()
        for i, b in enumerate((self.place_button, self.fit_button, self.from_3d_button,
                               self.reset_button, self.write_button, self.undo_button)):
            buttons.addWidget(b, i // 2, i % 2)
        help_text = QLabel(self._help())
        help_text.setWordWrap(True)
        # the tracks may start later in the video (the Track tab's start frame)
        self.workspace.tracks_changed.connect(lambda: help_text.setText(self._help()))
        layout = QVBoxLayout(self)
        layout.addWidget(help_text)
        layout.addLayout(form)
        layout.addWidget(angles)
        layout.addWidget(root)
        layout.addLayout(buttons)
        layout.addWidget(self.auto_controls)
        layout.addWidget(self.status)
        layout.addWidget(self.orbit, 1)

    def _connect(self) -> None:
        self.joint_box.currentIndexChanged.connect(self._on_joint_picked)
        for axis in range(3):
            self.sliders[axis].valueChanged.connect(
                lambda v, a=axis: self._on_angle(a, float(v), from_slider=True))
            self.spins[axis].valueChanged.connect(
                lambda v, a=axis: self._on_angle(a, float(v), from_slider=False))
        for spin in self.root_spins:
            spin.valueChanged.connect(self._on_root)
        self.height_spin.valueChanged.connect(self._on_height)
        self.height_measured_box.toggled.connect(
            lambda ticked: self.workspace.model.update(height_measured=bool(ticked)))
        self.place_button.clicked.connect(self.place_on_labels)
        self.fit_button.clicked.connect(self.fit_to_labels)
        self.auto_controls.start_clicked.connect(self.auto_pose)
        self.workspace.runner.busy_changed.connect(
            lambda busy: self.auto_button.setEnabled(not busy))
        self.reset_button.clicked.connect(self.reset)
        self.from_3d_button.clicked.connect(self._ask_3d_file)
        self.write_button.clicked.connect(self.write_pose_file)
        self.undo_button.clicked.connect(self.undo)

    # --- the pose --------------------------------------------------------------------------
    @property
    def joint(self) -> int:
        """The selected joint's index."""
        return max(self.joint_box.currentIndex(), 0)

    def pose(self) -> Pose:
        """The project's pose, or a T-pose if there is none yet."""
        pose = self.workspace.model.project.pose
        return pose if pose is not None else default_pose()

    def _help(self) -> str:
        start = self.workspace.track_start
        return _HELP.format(frame=f"Video frame {start}, where the tracks start," if start
                            else "Frame 0")

    def ensure_pose(self) -> None:
        """Give the project a first pose if it has none: fitted to the labels at once if there
        are any, then solved from them as ``monocap run`` does (the auto pose, in the worker),
        unless the operator changes it meanwhile. A pose set on another video frame than
        the one the tracks now start at (tracked again from another start frame) is posed
        again the same way; Undo brings it back.

        The limbs fitted to a T-pose are only a start: reconstructed from them the sample
        videos come out at 127-144 mm against 43-51 from the auto pose (the CLI's
        ``--auto-init``), 2.1-4.0 px mean residual against 0.5-0.7
        (``benchmarks/first_pose.py``).
        """
        project = self.workspace.model.project
        moved = project.pose is not None and project.pose_frame != self.workspace.track_start
        if project.pose is not None and not moved:
            # an auto pose the last session did not finish (closed meanwhile) runs again
            if (project.pose_auto_pending and self.workspace.tracks is not None
                    and not self.workspace.runner.busy):
                self.auto_pose(replacing=project.pose)
            return
        pose = default_pose()
        tracks = self.workspace.tracks
        if tracks is not None:
            try:
                pose = fit_to_labels(pose, self.workspace.camera, tracks.points[0])
            except ValueError:
                pass  # labels too sparse: the operator poses by hand
        self.set_pose(pose, auto_pending=tracks is not None, burst=False)
        self._note = (f" The tracks now start at video frame {self.workspace.track_start}: "
                      f"the first frame was posed again (Undo brings back the pose set on "
                      f"frame {project.pose_frame})." if moved else "")
        self.status.setText(f"Limbs fitted to the labels.{self._note}")
        if tracks is None:
            return
        if self.workspace.runner.busy:    # not started behind the operator's back: no error
            self.status.setText("Limbs fitted to the labels; 'Auto pose' solves the first frame "
                                "from them once the running step ends.")
            return
        self.auto_pose(replacing=self.workspace.model.project.pose)

    def set_pose(self, pose: Pose, auto_pending: bool = False, burst: bool = True,
                 solved: bool = False) -> None:
        """Store ``pose`` in the project (autosaved) without echoing into this panel.

        The pose it replaces goes on the undo list, except within a burst of changes
        (a drag, a slider moving), which undoes as one step. ``auto_pending``: ``pose`` is
        a start that the auto pose is about to replace (the project remembers it, so that
        a session closed before the auto pose ended runs it again). ``burst=False``: an
        automatic change, always its own undo step. ``solved``: ``pose`` is the auto pose as
        solved, which Reconstruct treats as ``monocap run`` treats auto-init's first frame
        (any change makes it the operator's, held exactly as posed).
        """
        now = time.monotonic()
        if not burst or now - self._last_change_s > UNDO_BURST_S:
            project = self.workspace.model.project
            self._undo.append(_Undone(self.pose(), project.pose_frame, project.pose_solved))
            del self._undo[:-UNDO_DEPTH]
        self._last_change_s = now if burst else float("-inf")
        self._store(pose, auto_pending, solved)

    def undo(self) -> None:
        """Go back to the pose before the last change, as it was: set on the video frame it
        was set on (a pose of another frame than the tracks' first, which Reconstruct
        refuses, says so), and the auto pose as solved still the auto pose."""
        if not self._undo:
            return
        undone = self._undo.pop()
        self._store(undone.pose, solved=undone.solved, frame=undone.frame)
        self._last_change_s = float("-inf")
        start = self.workspace.track_start
        self.status.setText(
            "Undone." if undone.frame == start else
            f"Undone: this pose was set on video frame {undone.frame}, but the tracks start at "
            f"frame {start}, and Reconstruct needs a pose of frame {start}: any change to "
            "this one makes it that frame's.")

    def _store(self, pose: Pose, auto_pending: bool = False, solved: bool = False,
               frame: int | None = None) -> None:
        """Store ``pose`` in the project as set on video frame ``frame`` (None: the frame the
        tracks start at, the one on screen)."""
        frame = self.workspace.track_start if frame is None else frame
        with self.workspace.model.changed.blocked(self._on_model_changed):
            self.workspace.model.update(pose=pose, pose_auto_pending=auto_pending,
                                        pose_solved=solved, pose_frame=frame)
        self.undo_button.setEnabled(bool(self._undo))
        self._refresh_values()

    def select_joint(self, joint: int) -> None:
        """Pick ``joint`` for the sliders."""
        self.joint_box.setCurrentIndex(joint)

    def drag_to(self, joint: int, x: float, y: float) -> None:
        """Move ``joint`` towards pixel (x, y) of frame 0 (from a drag on the video)."""
        self.set_pose(drag_joint(self.pose(), self.workspace.camera, joint, np.array([x, y])))

    def place_on_labels(self) -> None:
        """Move the body so that it covers the labels of frame 0."""
        self._pose_from_labels("placing", lambda pose, camera, tracks:
                               place_on_labels(pose, camera, tracks.points[0]))

    def fit_to_labels(self) -> None:
        """Turn every limb so that the skeleton covers the labels of frame 0."""
        if self._pose_from_labels("fitting", lambda pose, camera, tracks:
                                  fit_to_labels(pose, camera, tracks.points[0])):
            self.status.setText("Limbs fitted to the labels. Depth is ambiguous in one view: "
                                "check in the side view below that each limb is on the "
                                "right side (in front or behind).")

    def auto_pose(self, replacing: Pose | None = None) -> bool:
        """Start solving the first posture from the labels (the reconstructor's auto-init).

        The pose is set when the job ends; False if it could not start (no tracks, or
        another step running). With ``replacing`` (a pose given automatically) the solved
        pose replaces only that one: a pose the operator set meanwhile is kept.
        """
        self._replacing = replacing
        tracks = self.workspace.tracks
        if tracks is None:
            self.workspace.error.emit("track the video first: the automatic pose needs the labels")
            return False
        job = self.workspace.pipeline.auto_pose_job(tracks, self.workspace.camera,
                                                    self.height_spin.value())
        return self.workspace.runner.run(job, self.auto_controls, self._on_auto_pose,
                                         "Auto pose")

    def _on_auto_pose(self, result) -> None:
        if result is None:
            return
        solved, uncertain = result
        replacing, self._replacing = self._replacing, None
        if replacing is not None and self.workspace.model.project.pose is not replacing:
            self.status.setText("Kept the pose you set; 'Auto pose' solves it from the labels.")
            return
        self.set_pose(solved, burst=False, solved=True)
        check = (f"uncertain front/back: {', '.join(uncertain)}; check them" if uncertain
                 else "check each limb's front/back")
        self.status.setText(f"Pose solved from the labels; {check} in the side view below."
                            + self._note)
        self._note = ""

    def pose_from_3d(self, path: str) -> bool:
        """Take the first frame from 3D joint positions in a JSON file (see the pipeline);
        its size is then measured, not guessed."""
        done = self._pose_from_labels("the 3D first frame", lambda pose, camera, tracks:
                                      self.workspace.pipeline.pose_from_3d(
                                          path, tracks.points[0], camera))
        if done:
            self.height_measured_box.setChecked(True)
        return done

    def _ask_3d_file(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "3D positions of frame 0", "",
                                              "JSON (*.json)")
        if path:
            self.pose_from_3d(path)

    def _pose_from_labels(self, what: str, solve) -> bool:
        """Set the pose to ``solve(pose, camera, tracks)``; report a failure; True on success."""
        tracks = self.workspace.tracks
        if tracks is None:
            self.workspace.error.emit(f"track the video first: {what} needs the labels")
            return False
        try:
            self.set_pose(solve(self.pose(), self.workspace.camera, tracks))
        except (ValueError, OSError, ImportError) as exc:
            self.workspace.error.emit(f"{what} failed: {exc}")
            return False
        return True

    def reset(self) -> None:
        """Return to a T-pose placed on the labels."""
        height = self.height_spin.value()
        pose = default_pose(height)
        if self.workspace.tracks is not None:
            try:
                pose = place_on_labels(pose, self.workspace.camera,
                                       self.workspace.tracks.points[0])
            except ValueError:
                pass
        self.set_pose(pose)

    def write_pose_file(self) -> str | None:
        """Write the pose file the reconstructor reads; return its path."""
        folder = self.workspace.outputs()
        if folder is None:
            return None
        try:
            path = self.workspace.pipeline.write_pose_file(folder / "pose.json", self.pose())
        except (ValueError, OSError, ImportError) as exc:
            self.workspace.error.emit(f"writing the pose file failed: {exc}")
            return None
        self.workspace.model.update(pose_path=str(path))
        self.status.setText(f"Pose file written: {path}")
        return path

    # --- widget callbacks ----------------------------------------------------------------
    def _on_joint_picked(self, _index: int) -> None:
        self._refresh_values()
        self.selection_changed.emit(self.joint)

    def _on_angle(self, axis: int, value: float, from_slider: bool) -> None:
        other = self.spins[axis] if from_slider else self.sliders[axis]
        other.blockSignals(True)
        other.setValue(value if from_slider else round(value))
        other.blockSignals(False)
        pose = self.pose()
        angles = pose.euler_deg[self.joint].copy()
        angles[axis] = value
        self.set_pose(pose.with_angles(self.joint, angles))

    def _on_root(self, _value: float) -> None:
        position = [spin.value() for spin in self.root_spins]
        if position[2] > 0:
            self.set_pose(self.pose().with_root(position))

    def _on_height(self, height: float) -> None:
        self.height_measured_box.setChecked(True)    # the operator typed it: taken as told
        pose = self.pose()
        scale = height / height_from_legs(pose.skeleton)   # sized by the legs, as auto-init
        if abs(scale - 1.0) > 1e-9:
            self.set_pose(Pose(pose.offsets * scale, pose.root_position, pose.euler_deg))

    def _on_model_changed(self, names: set) -> None:
        if names & {"pose", "pose_path", "focal_px", "height_measured"}:
            self._refresh()

    def _refresh(self) -> None:
        self._refresh_values()
        path = self.workspace.model.project.pose_path
        self.status.setText(f"Pose file: {path}" if path else "No pose file written yet.")

    def _refresh_values(self) -> None:
        pose = self.pose()
        self.angles_box.setTitle(
            "Body orientation: x leans forward, y turns, z leans sideways (0: upright, "
            "facing the camera)" if self.joint == 0 else
            "Joint rotation (local Euler angles, within the joint's limits)")
        self.orbit.show_skeleton(world_from_camera_points(pose.positions()))
        bounds = angle_bounds(self.joint)
        for axis in range(3):
            low, high = bounds[axis]
            value = float(pose.euler_deg[self.joint, axis])
            for widget, v in ((self.sliders[axis], round(value)), (self.spins[axis], value)):
                widget.blockSignals(True)
                widget.setRange(int(low) if widget is self.sliders[axis] else float(low),
                                int(high) if widget is self.sliders[axis] else float(high))
                widget.setValue(v)
                widget.setEnabled(bool(high > low))
                widget.blockSignals(False)
        for spin, value in zip(self.root_spins, pose.root_position):
            spin.blockSignals(True)
            spin.setValue(float(value))
            spin.blockSignals(False)
        self.height_spin.blockSignals(True)
        self.height_spin.setValue(_body_height(pose))
        self.height_spin.blockSignals(False)
        self.height_measured_box.blockSignals(True)
        self.height_measured_box.setChecked(self.workspace.model.project.height_measured)
        self.height_measured_box.blockSignals(False)


def world_from_camera_points(points_camera: np.ndarray) -> np.ndarray:
    """Return camera-coordinate points (..., 3) in a level Y-up world facing the camera."""
    return np.asarray(points_camera) @ CAMERA_FROM_UPRIGHT  # its own inverse and transpose


def _body_height(pose: Pose) -> float:
    """Return the body height (floor to crown) whose default skeleton has ``pose``'s legs."""
    return height_from_legs(pose.skeleton)
