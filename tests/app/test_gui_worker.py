"""The generic worker runs a Qt-free generator in a thread: progress, result, failure, cancel."""

import threading

import numpy as np
import pytest

from app.gui.pipeline import Progress, progress_from_callback
from app.gui.results import ReviewData
from app.gui.workers import Worker

from .gui_fakes import generated_motion, review_of
from recon.camera import Camera


def counting_job(n):
    def job(cancel):
        total = 0
        for k in range(n):
            total += k
            yield Progress(k + 1, n, f"step {k}")
        return total
    return job


def test_worker_reports_progress_and_the_result(qtbot):
    worker = Worker(counting_job(50))
    progress = []
    worker.progress.connect(lambda done, total, msg: progress.append((done, total)))
    with qtbot.waitSignal(worker.finished, timeout=5000) as result:
        worker.start()
    assert result.args == [sum(range(50))]
    assert progress and progress[-1] == (50, 50)  # the last step is always reported
    assert all(t == 50 for _, t in progress)
    assert worker.wait(2000) and not worker.running


def test_worker_honours_cancel_and_the_generator_is_closed(qtbot):
    started, closed = threading.Event(), threading.Event()

    def endless(cancel):
        try:
            k = 0
            while True:
                started.set()
                k += 1
                threading.Event().wait(0.002)
                yield Progress(k, 0)
        finally:
            closed.set()

    worker = Worker(endless)
    finished = []
    worker.finished.connect(finished.append)
    with qtbot.waitSignal(worker.cancelled, timeout=5000):
        worker.start()
        assert started.wait(5)
        worker.cancel()
    assert closed.is_set() and finished == []


def test_worker_turns_an_error_into_a_failure_message(qtbot):
    def broken(cancel):
        yield Progress(1, 2)
        raise ValueError("frame 3 of clip.mp4 could not be decoded")

    worker = Worker(broken)
    with qtbot.waitSignal(worker.failed, timeout=5000) as failure:
        worker.start()
    assert failure.args == ["frame 3 of clip.mp4 could not be decoded"]


def test_worker_names_a_bug_as_an_internal_error(qtbot):
    def buggy(cancel):
        yield Progress(0, 1)
        return 1 / 0

    worker = Worker(buggy)
    with qtbot.waitSignal(worker.failed, timeout=5000) as failure:
        worker.start()
    assert failure.args[0].startswith("internal error: ZeroDivisionError")


def test_progress_from_callback_relays_progress_result_and_errors():
    def solve(n, progress, cancel):
        for k in range(n):
            progress(k + 1, n)
        return "solved"

    gen = progress_from_callback(solve, threading.Event(), n=5)
    steps = []
    with pytest.raises(StopIteration) as stop:
        while True:
            steps.append(next(gen))
    assert [s.done for s in steps] == [1, 2, 3, 4, 5] and stop.value.value == "solved"

    def fails(progress, cancel):
        raise ValueError("no first frame")
    with pytest.raises(ValueError, match="no first frame"):
        list(progress_from_callback(fails, threading.Event()))


def test_closing_a_callback_job_cancels_the_function():
    stopped = threading.Event()

    def slow(progress, cancel):
        k = 0
        while not cancel.is_set():
            k += 1
            progress(k, 0)
            threading.Event().wait(0.001)
        stopped.set()

    cancel = threading.Event()
    gen = progress_from_callback(slow, cancel)
    next(gen)
    gen.close()
    assert cancel.is_set() and stopped.is_set()


def test_review_data_round_trip(tmp_path):
    review = review_of(generated_motion(), Camera.default())
    review.save(tmp_path / "r.npz")
    again = ReviewData.load(tmp_path / "r.npz")
    assert np.allclose(again.positions_world(), review.positions_world())
    assert np.array_equal(again.ok, review.ok) and np.array_equal(again.flagged, review.flagged)
    assert np.array_equal(again.turned, review.turned) and again.turned.any()
    assert np.array_equal(again.twisted, review.twisted) and again.twisted.any()
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"]


def test_a_reconstruction_saved_before_the_torso_turn_was_kept_loads(tmp_path):
    review = review_of(generated_motion(), Camera.default())
    review.save(tmp_path / "r.npz")
    with np.load(tmp_path / "r.npz") as data:
        old = {k: data[k] for k in data.files if k not in ("turned", "twisted")}
    np.savez_compressed(tmp_path / "old.npz", **old)
    again = ReviewData.load(tmp_path / "old.npz")
    assert not again.turned.any() and again.turned.shape == (review.motion.n_frames,)
    assert not again.twisted.any() and again.twisted.shape == (review.motion.n_frames,)


def test_the_report_s_turned_torso_runs_reach_the_review():
    from types import SimpleNamespace

    from app.gui.results import review_from_reconstruction
    review = review_of(generated_motion(), Camera.default())
    n = review.motion.n_frames
    fits = [SimpleNamespace(residual_px=np.zeros(17), terms={})
            for _ in range(n)]
    rec = SimpleNamespace(fits=fits, motion=review.motion,
                          positions_camera=review.positions_camera,
                          report={"flagged_frames": [{"frame": 2}],
                                  "torso_turned": [{"first": 3, "last": 5},
                                                   {"first": n - 1, "last": n - 1}],
                                  "trunk_twisted": [{"first": 6, "last": 7}]})
    out = review_from_reconstruction(rec)
    assert list(np.flatnonzero(out.turned)) == [3, 4, 5, n - 1]
    assert list(np.flatnonzero(out.twisted)) == [6, 7]
    assert list(np.flatnonzero(out.flagged)) == [2]


def test_waiting_for_a_cancelled_worker_returns_at_once(qtbot):
    import time

    def endless(cancel):
        k = 0
        while True:
            k += 1
            threading.Event().wait(0.002)
            yield Progress(k, 0)

    worker = Worker(endless)
    worker.start()
    qtbot.waitUntil(lambda: worker.running, timeout=2000)
    worker.cancel()
    start = time.monotonic()
    assert worker.wait(3000)  # the GUI thread blocks here, as when the window closes
    assert time.monotonic() - start < 1.0
    with qtbot.waitSignal(worker.done, timeout=2000):
        pass
