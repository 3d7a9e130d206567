"""One generic worker: runs a Qt-free job (a generator) in a thread, reports through signals.

A job is ``job(cancel) -> Generator[Progress, None, result]`` (see
:mod:`app.gui.pipeline`). The worker emits ``progress(done, total, message)`` at most
every 40 ms, then exactly one of ``finished(result)``, ``failed(message)`` or
``cancelled()``. The GUI thread never waits for it.
"""

from __future__ import annotations

import threading
import time
import traceback

from PySide6.QtCore import QObject, QThread, Signal, Slot

from .pipeline import Job, Progress

_PROGRESS_INTERVAL_S = 0.04


class _Runner(QObject):
    progress = Signal(int, int, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(self, job: Job, cancel: threading.Event):
        super().__init__()
        self._job = job
        self._cancel = cancel

    @Slot()
    def run(self) -> None:
        try:
            result = self._drive(self._job(self._cancel))
        except Exception as exc:
            if self._cancel.is_set():  # a job may stop by raising once cancelled
                self.cancelled.emit()
            else:
                self._report(exc)
        else:
            if self._cancel.is_set():
                self.cancelled.emit()
            else:
                self.finished.emit(result)
        finally:
            # End the thread's event loop from inside, so that a GUI thread waiting
            # for it (closing the window) is not waiting for itself.
            QThread.currentThread().quit()

    def _report(self, exc: Exception) -> None:
        if isinstance(exc, (ValueError, OSError)):
            self.failed.emit(str(exc))
        else:  # a bug, not the operator's doing: show where it happened
            trace = "".join(traceback.format_exception(exc, limit=-6))
            self.failed.emit(f"internal error: {exc!r}\n\n{trace}")

    def _drive(self, generator):
        last = 0.0
        try:
            while True:
                if self._cancel.is_set():
                    generator.close()
                    return None
                item = next(generator)
                now = time.monotonic()
                if isinstance(item, Progress) and (now - last >= _PROGRESS_INTERVAL_S
                                                   or item.done >= item.total):
                    last = now
                    self.progress.emit(item.done, item.total, item.message)
        except StopIteration as stop:
            return stop.value


class Worker(QObject):
    """Runs one job in its own thread; create one per run.

    Signals: ``progress(done, total, message)``, ``finished(result)``,
    ``failed(message)``, ``cancelled()``, and ``done()`` after any of the last three.
    """

    progress = Signal(int, int, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()
    done = Signal()

    def __init__(self, job: Job, parent: QObject | None = None):
        super().__init__(parent)
        self._cancel = threading.Event()
        self._thread = QThread()
        self._runner = _Runner(job, self._cancel)
        self._runner.moveToThread(self._thread)
        self._thread.started.connect(self._runner.run)
        self._runner.progress.connect(self.progress)
        self._runner.finished.connect(self._relay_finished)
        self._runner.failed.connect(self._relay_failed)
        self._runner.cancelled.connect(self._relay_cancelled)

    def start(self) -> None:
        """Start the job in its thread."""
        self._thread.start()

    def cancel(self) -> None:
        """Ask the job to stop; ``cancelled`` follows once it has."""
        self._cancel.set()

    @property
    def running(self) -> bool:
        """True while the job's thread runs."""
        return self._thread.isRunning()

    def wait(self, timeout_ms: int = 10_000) -> bool:
        """Block until the thread has ended (for shutdown and tests); True if it did."""
        return self._thread.wait(timeout_ms)

    def _end_thread(self) -> None:
        self._thread.quit()
        self._thread.wait()

    def _relay_finished(self, result) -> None:
        self._end_thread()
        self.finished.emit(result)
        self.done.emit()

    def _relay_failed(self, message: str) -> None:
        self._end_thread()
        self.failed.emit(message)
        self.done.emit()

    def _relay_cancelled(self) -> None:
        self._end_thread()
        self.cancelled.emit()
        self.done.emit()
