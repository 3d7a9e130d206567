"""The GUI's one door to tracking and recon: Qt-free jobs the worker can run.

Every long step is a *job*: a callable ``job(cancel) -> Generator[Progress, None,
result]`` (cancel is a ``threading.Event``). :class:`app.gui.workers.Worker` runs a
job in a thread and turns its progress, result and failure into Qt signals. The
short steps (calibration, pose file, BVH export) are plain methods.

Tests hand the GUI a stand-in :class:`Pipeline` (a subclass) so that the windows
can be exercised without tracking a video or solving a motion.
"""

from __future__ import annotations

import json
import os
import queue
import threading
from pathlib import Path
from typing import Callable, Generator, NamedTuple

import numpy as np

from recon.atomic import write_text_atomic
from recon.camera import Camera
from recon.motion import Motion
from recon.skeleton import JOINTS
from recon.tracks import Tracks, read_tracks, write_tracks

from ..commands.reconstruct import DEFAULT_MIN_CONFIDENCE, DEFAULT_MODE
from .posing import Pose, pose_from_rotvecs
from .results import review_from_reconstruction


class Progress(NamedTuple):
    """One step of a job: ``done`` of ``total`` units, and what is being done."""

    done: int
    total: int
    message: str = ""


Job = Callable[[threading.Event], Generator[Progress, None, object]]


class PipelineError(ValueError):
    """A step of the pipeline that cannot run; the message says what to do."""


def camera_for(width: int, height: int, focal_px: float | None) -> Camera:
    """Return the camera the reconstructor assumes for a video (no pose, default focal)."""
    return Camera.default(width, height, focal_px=focal_px)


def progress_from_callback(func: Callable, cancel: threading.Event, total_hint: int = 0,
                           **kwargs) -> Generator[Progress, None, object]:
    """Run ``func(progress=callback, cancel=cancel, **kwargs)`` and yield its progress.

    The function runs in a helper thread so that its callback can feed this
    generator; the generator returns the function's result or raises its error.
    """
    updates: queue.Queue = queue.Queue()
    outcome: dict = {}
    finished = object()

    def report(done, total=total_hint, *_):
        updates.put(Progress(int(done), int(total or total_hint)))

    def target():
        try:
            outcome["result"] = func(progress=report, cancel=cancel, **kwargs)
        except BaseException as exc:  # handed to the caller's thread below
            outcome["error"] = exc
        finally:
            updates.put(finished)

    helper = threading.Thread(target=target, name="monocap-job", daemon=True)
    helper.start()
    last = Progress(0, total_hint)
    try:
        while (item := updates.get()) is not finished:
            last = item
            yield item
    finally:
        cancel_on_exit = "result" not in outcome and "error" not in outcome
        if cancel_on_exit:
            cancel.set()  # the consumer stopped early: stop the function too
        helper.join()
    if "error" in outcome:
        raise outcome["error"]
    if last.done < last.total:  # some functions count steps from 0: show them complete
        yield Progress(last.total, last.total)
    return outcome["result"]


class Pipeline:
    """The real pipeline: tracking, calibration, first frame, reconstruction, BVH."""

    # --- markers and calibration ---------------------------------------------------
    def label_colours(self, markers_path: str | None) -> np.ndarray:
        """Return the display colour of each joint's label, shape (17, 3), RGB 0-255."""
        try:
            from tracking.markers import load_markers
        except ImportError:
            return _fallback_colours()
        markers = load_markers(markers_path)
        return np.array([markers.display_bgr(name)[::-1] for name in JOINTS], dtype=float)

    def calibrate(self, video_path: str, frame_index: int, points: dict,
                  out_path: str | os.PathLike) -> tuple[str, list[str]]:
        """Derive a marker set from one clicked point per joint and write it as TOML.

        Returns the path written and the calibration's warnings (labels narrowed
        to keep them apart), which the operator should read.
        """
        from tracking.calibrate import calibrate_markers
        from tracking.markers import save_markers
        from tracking.video import read_frame
        frame = read_frame(video_path, frame_index)
        clicks = {name: (float(x), float(y)) for name, (x, y) in points.items()}
        markers, warnings = calibrate_markers(frame, clicks, JOINTS)
        save_markers(out_path, markers)
        return os.fspath(out_path), list(warnings)

    # --- tracking --------------------------------------------------------------------
    def track_job(self, video_path: str, markers_path: str | None,
                  out_path: str | os.PathLike, max_gap: int = 10, start: int = 0,
                  stop: int | None = None) -> Job:
        """Return a job that tracks the video's labels from frame ``start`` on (to ``stop``,
        not included; None: the end) and writes the tracks CSV (whose frame 0 is then
        video frame ``start``)."""
        def job(cancel: threading.Event):
            from tracking.markers import load_markers
            from tracking.tracker import finish_tracks, iter_track
            from tracking.video import frames_to_track, read_video_info
            markers = load_markers(markers_path)
            info = read_video_info(video_path)
            count = frames_to_track(info, start, stop) or 0
            detections = []
            for index, found in iter_track(video_path, markers, max_gap, cancel, start=start,
                                           stop=stop):
                detections.append(found)
                done = index + 1 - start
                yield Progress(done, max(count, done), f"frame {index + 1} of {start + count}")
            if cancel.is_set():
                return None
            yield Progress(len(detections), len(detections), "filling gaps")
            result = finish_tracks(detections, info, markers.joints, max_gap)
            write_tracks(out_path, tracks_in_canonical_order(result), start_frame=start)
            return os.fspath(out_path)
        return job

    # --- first frame -----------------------------------------------------------------
    def auto_pose_job(self, tracks: Tracks, camera: Camera, height: float) -> Job:
        """Return a job that solves the first-frame posture from the labels (``--auto-init``).

        Its result is (Pose, the limbs whose front/back choice was uncertain: "l_arm",
        "r_leg", ...) for the operator to check, or None if cancelled. Sized from the whole
        track, not the default proportions (those left chest and shoulders off their labels,
        a squat: 4.6 px mean, 23 px max residual); the turn from the camera is chosen by
        reconstructing the clip's start from each (:mod:`recon.auto_probe`).
        """
        def job(cancel: threading.Event):
            from recon.auto_probe import iter_probe_auto_init
            from recon.reconstruct import ReconstructionCancelled
            yield Progress(0, 1, "measuring the body over the track and solving frame 0")
            steps = iter_probe_auto_init(tracks, camera, height, cancel=cancel,
                                         min_confidence=DEFAULT_MIN_CONFIDENCE)
            try:
                while True:
                    done, total = next(steps)
                    yield Progress(done, total, f"which way the subject turns: {done - 1} of "
                                                f"{total - 1} starts tried")
            except StopIteration as finished:
                first = finished.value[0]
            except ReconstructionCancelled:
                return None
            return pose_from_first_frame(first), tuple(first.ambiguous_limbs)
        return job

    def pose_from_3d(self, path: str | os.PathLike, points_2d_frame0: np.ndarray,
                     camera: Camera) -> Pose:
        """Return the first-frame pose fitted to 3D joint positions in a JSON file.

        The file is ``{"joints": [...], "positions": [[x, y, z], ...]}`` in camera
        coordinates, metres (``--first-frame-3d``), or a truth file as ``monocap
        synth`` and ``monocap render`` write it (its frame 0 is used). The depth is
        re-fitted to the labels of frame 0.
        """
        from recon.mtp.init import first_frame_from_3d
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise PipelineError(f"cannot read 3D positions from {path}: {exc}") from None
        if isinstance(data, dict) and "positions_camera" in data:
            data = {"joints": data.get("joints", list(JOINTS)),
                    "positions": data["positions_camera"][0]}
        first = first_frame_from_3d(data, points_2d_frame0, camera)
        return pose_from_first_frame(first)

    def write_pose_file(self, path: str | os.PathLike, pose: Pose) -> str:
        """Write the pose file the reconstructor reads (``--first-frame``); return its path.

        The file keeps bone lengths, not bone directions: a skeleton measured from 3D
        positions comes back from it with the default directions.
        """
        from recon.mtp.init import write_pose_file
        write_pose_file(path, pose.skeleton, pose.root_position, pose.rotvecs())
        return os.fspath(path)

    # --- reconstruction --------------------------------------------------------------
    def reconstruct_job(self, tracks_path: str, pose: Pose, focal_px: float | None,
                        mode: str | None, out_path: str | os.PathLike,
                        report_path: str | os.PathLike, height_guessed: bool = False,
                        solved: bool = False, **options) -> Job:
        """Return a job that reconstructs the motion and saves it (and the report).

        The first frame is ``pose`` itself, skeleton offsets included, so the
        reconstruction starts from exactly what the operator sees (a pose file keeps
        only bone lengths). With ``height_guessed`` (the operator did not give the body
        height) mode mtp+ may shrink the body where the clip's jumps fall faster than
        gravity, as ``monocap run`` without ``--height`` (:mod:`recon.mtp.gravity`). With
        ``solved`` (the auto pose as solved, unedited) mtp+ lets frame 0 follow its labels
        after the first branch choice, as it does auto-init's: the GUI and ``monocap run``
        then make the same motion; an operator's pose is held exactly as posed.
        ``options`` go to :func:`recon.reconstruct.reconstruct` (``filter_passes``,
        ``cutoff_hz``); None values keep its defaults.
        """
        def job(cancel: threading.Event):
            from recon.mtp.init import FirstFrame
            from recon.reconstruct import reconstruct
            tracks = read_tracks(tracks_path)
            first = FirstFrame(pose.skeleton, pose.root_position, pose.rotvecs(),
                               source="auto pose in the GUI" if solved else "pose set in the GUI",
                               height_guessed=height_guessed, solved_from_labels=solved)
            # "default" is the CLI's default, so that both give the same motion
            kwargs = {"first_frame": first, "focal_px": focal_px, "mode": mode or DEFAULT_MODE,
                      "min_confidence": DEFAULT_MIN_CONFIDENCE}
            kwargs.update({k: v for k, v in options.items() if v is not None})
            try:
                rec = yield from progress_from_callback(reconstruct, cancel, tracks.n_frames,
                                                        tracks=tracks, **kwargs)
            except Exception:
                if cancel.is_set():  # ReconstructionCancelled: the operator asked for it
                    return None
                raise
            review = review_from_reconstruction(rec)
            review.save(out_path)
            write_text_atomic(report_path, json.dumps(rec.report, default=_json_default) + "\n")
            return review
        return job

    # --- export ------------------------------------------------------------------------
    def bvh_name_presets(self) -> tuple[str, ...]:
        """Return the joint-name presets the BVH writer knows, the default first."""
        try:
            from recon import bvh_write
        except ImportError:
            return ("conventional", "monocap")
        presets = getattr(bvh_write, "NAME_PRESETS", None) or {"conventional": 0, "monocap": 0}
        return tuple(sorted(presets, key=lambda name: name != "conventional"))

    def export_bvh(self, path: str | os.PathLike, motion: Motion, units: str, names: str) -> str:
        """Write ``motion`` as BVH; return the path written."""
        from recon.bvh_write import write_bvh
        write_bvh(path, motion, units=units, names=names)
        return os.fspath(path)


def tracks_in_canonical_order(result) -> Tracks:
    """Return a :class:`tracking.tracker.TrackResult` as recon's Tracks, joints in JOINTS order."""
    missing = [name for name in JOINTS if name not in result.joints]
    if missing:
        raise PipelineError(f"the marker set has no label for {', '.join(missing)}; "
                            "calibrate every joint or use the default marker set")
    order = [list(result.joints).index(name) for name in JOINTS]
    return Tracks(result.points[:, order], result.confidence[:, order], result.width,
                  result.height, result.fps)


def pose_from_first_frame(first) -> Pose:
    """Return the GUI pose of a :class:`recon.mtp.init.FirstFrame` (its skeleton as it is)."""
    return pose_from_rotvecs(first.skeleton.offsets, first.root, first.rotations)


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to the report")


def _fallback_colours() -> np.ndarray:
    hues = np.linspace(0, 1, len(JOINTS), endpoint=False)
    import colorsys
    return np.array([colorsys.hsv_to_rgb(h, 0.9, 1.0) for h in hues]) * 255

