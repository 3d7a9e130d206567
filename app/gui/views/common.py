"""Pieces shared by the views: the job runner, task controls, the skeleton's edges."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import (QHBoxLayout, QLabel, QProgressBar, QPushButton, QVBoxLayout,
                               QWidget)

from recon.skeleton import JOINTS, PARENTS

from ..pipeline import Job
from ..workers import Worker

EDGES = np.array([(PARENTS[j], j) for j in range(1, len(JOINTS))])
"""Bones as (parent, child) joint index pairs, shape (16, 2)."""


def segments(points: np.ndarray) -> np.ndarray:
    """Return the bone end points of ``points`` (17, 2) as (32, 2) pairs for connect='pairs'."""
    return np.asarray(points, dtype=float)[EDGES.reshape(-1)]


class TaskControls(QWidget):
    """A start button, a progress bar and a Cancel button for one long step."""

    start_clicked = Signal()
    cancel_clicked = Signal()

    def __init__(self, start_text: str, parent: QWidget | None = None):
        super().__init__(parent)
        self.start_button = QPushButton(start_text)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        row = QHBoxLayout()
        row.addWidget(self.start_button)
        row.addWidget(self.progress, 1)
        row.addWidget(self.cancel_button)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(row)
        layout.addWidget(self.status)
        self.start_button.clicked.connect(self.start_clicked)
        self.cancel_button.clicked.connect(self.cancel_clicked)

    def set_running(self, running: bool) -> None:
        """Show the controls of a running (or idle) step."""
        self.start_button.setEnabled(not running)
        self.cancel_button.setEnabled(running)
        if running:
            self.progress.setRange(0, 0)  # busy until the first progress report

    def show_progress(self, done: int, total: int, message: str = "") -> None:
        """Show ``done`` of ``total``."""
        if total > 0:
            self.progress.setRange(0, total)
            self.progress.setValue(min(done, total))
        self.status.setText(message or (f"{done} / {total}" if total else f"{done}"))


class JobRunner(QObject):
    """Runs one job at a time for the whole window, and routes its failures to ``error``.

    ``busy_changed(bool)`` lets every start button follow, so that two long steps
    never run at once.
    """

    error = Signal(str)
    busy_changed = Signal(bool)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.worker: Worker | None = None

    @property
    def busy(self) -> bool:
        """True while a job runs."""
        return self.worker is not None

    def run(self, job: Job, controls: TaskControls, on_result, what: str) -> bool:
        """Start ``job``; call ``on_result(result)`` on success; False if another job runs."""
        if self.worker is not None:
            self.error.emit("another step is still running; wait for it or cancel it")
            return False
        worker = Worker(job, self)
        self.worker = worker
        controls.set_running(True)
        controls.status.setText(f"{what}...")
        worker.progress.connect(controls.show_progress)
        controls.cancel_clicked.connect(worker.cancel)
        worker.finished.connect(on_result)
        worker.finished.connect(lambda _: controls.status.setText(f"{what}: done"))
        worker.failed.connect(lambda msg: controls.status.setText(f"{what}: failed"))
        worker.failed.connect(lambda msg: self.error.emit(f"{what} failed: {msg}"))
        worker.cancelled.connect(lambda: controls.status.setText(f"{what}: cancelled"))
        worker.done.connect(lambda: self._finish(controls, worker))
        self.busy_changed.emit(True)
        worker.start()
        return True

    def cancel(self) -> None:
        """Ask the running job, if any, to stop."""
        if self.worker is not None:
            self.worker.cancel()

    def _finish(self, controls: TaskControls, worker: Worker) -> None:
        controls.cancel_clicked.disconnect(worker.cancel)
        controls.set_running(False)
        if controls.progress.maximum() == 0:
            controls.progress.setRange(0, 1)
        self.worker = None
        worker.deleteLater()
        self.busy_changed.emit(False)
