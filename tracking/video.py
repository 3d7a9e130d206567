"""Streaming video frames with OpenCV, one at a time, with errors that say what to do.

Frames are 8-bit BGR arrays of shape (height, width, 3), as ``cv2.VideoCapture`` gives
them; frame indices count from 0. A whole video is never held in memory.
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

EXPECTED_SIZE = (640, 480)
"""(width, height) in pixels that the tracker and the reconstructor are built for."""

DECODE_THREADS = 1
"""Decoding threads per capture (FFmpeg's). One decodes a 640x480 frame of the sample videos
in 0.37 ms of CPU against 0.44 ms with OpenCV's default of two (the same frames); the tracker
decodes ahead in a thread of its own (:func:`iter_frames` ``prefetch``), and a second decoding
thread would only take the other core from tracking."""

_REENCODE_HINT = ("re-encode it, e.g. `ffmpeg -i {name} -c:v libx264 -pix_fmt yuv420p "
                  "fixed.mp4`, and track the new file")


class VideoError(ValueError):
    """A video that cannot be read or used; the message names the file and what to do."""


@dataclass(frozen=True)
class VideoInfo:
    """What the container says about a video.

    Attributes
    ----------
    path : str
    width, height : int, pixels
    fps : float, frames per second (20.0 when the container does not say)
    frame_count : int, frames the container announces (0 when unknown)
    """

    path: str
    width: int
    height: int
    fps: float
    frame_count: int


def _open_capture(path: str) -> cv2.VideoCapture:
    if not os.path.isfile(path):
        raise VideoError(f"video {path} does not exist; check the path")
    capture = cv2.VideoCapture(path, cv2.CAP_ANY, [cv2.CAP_PROP_N_THREADS, DECODE_THREADS])
    if not capture.isOpened():  # a backend that takes no thread count
        capture = cv2.VideoCapture(path)
    if not capture.isOpened():
        capture.release()
        name = Path(path).name
        raise VideoError(f"video {path} could not be opened (unknown format, or the file is "
                         f"truncated or damaged); " + _REENCODE_HINT.format(name=name))
    return capture


def _info_from_capture(path: str, capture: cv2.VideoCapture) -> VideoInfo:
    fps = capture.get(cv2.CAP_PROP_FPS)
    count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
    return VideoInfo(
        path=path,
        width=int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
        height=int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        fps=float(fps) if fps and np.isfinite(fps) and fps > 0 else 20.0,
        frame_count=int(count) if count and np.isfinite(count) and count > 0 else 0,
    )


def check_size(info: VideoInfo, expected_size: tuple[int, int] | None = EXPECTED_SIZE) -> None:
    """Raise :class:`VideoError` unless the video is ``expected_size`` (width, height)."""
    if expected_size is None or (info.width, info.height) == tuple(expected_size):
        return
    w, h = expected_size
    name = Path(info.path).name
    raise VideoError(f"video {info.path} is {info.width}x{info.height} pixels; Monocap "
                     f"tracks {w}x{h} video. {resize_hint(name, info.width, info.height, w, h)}")


def resize_hint(name: str, width: int, height: int, w: int, h: int) -> str:
    """Return how to bring a ``width`` x ``height`` video called ``name`` to ``w`` x ``h``.

    A picture of the same shape is scaled. Any other (16:9, portrait) is scaled to fit
    and padded with black bars: stretched, its pixels would no longer be square, and the
    reconstruction's camera (square pixels, centred) would see every body distorted.
    """
    out = f"{Path(name).stem}_{w}x{h}.mp4"
    if width > 0 and height > 0 and abs(width * h - height * w) <= 0.01 * width * h:
        return f"Scale it first, e.g. `ffmpeg -i {name} -vf scale={w}:{h} -c:v libx264 {out}`"
    hint = (f"Its shape is not {w}:{h}: scale it to fit and pad it with black bars, e.g. "
            f"`ffmpeg -i {name} -vf \"scale={w}:{h}:force_original_aspect_ratio=decrease,"
            f"pad={w}:{h}:(ow-iw)/2:(oh-ih)/2,setsar=1\" -c:v libx264 {out}` (stretching it "
            f"to {w}x{h} would distort the body)")
    shown = round(width * min(w / width, h / height)) if width > 0 and height > 0 else w
    if shown < w - 1:   # portrait: the picture no longer spans the width
        hint += (f". The picture is then {shown} px wide, so give the reconstruction its focal "
                 f"length in those pixels (`--focal-px`, or the Reconstruct tab's focal "
                 f"length): the default assumes 60 degrees across {w} px")
    return hint


def frames_to_track(info: VideoInfo, start: int = 0, stop: int | None = None) -> int | None:
    """Return how many frames ``start`` to ``stop`` (None: the end) of the video are, or None
    when neither the container nor ``stop`` says how many it has."""
    known = [n for n in (info.frame_count, stop) if n]
    return max(min(known) - start, 0) if known else None


def read_video_info(path: str | os.PathLike,
                    expected_size: tuple[int, int] | None = EXPECTED_SIZE) -> VideoInfo:
    """Return the size, frame rate and frame count of a video; check its size."""
    path = os.fspath(path)
    capture = _open_capture(path)
    try:
        info = _info_from_capture(path, capture)
    finally:
        capture.release()
    check_size(info, expected_size)
    return info


def read_frame(path: str | os.PathLike, index: int,
               expected_size: tuple[int, int] | None = EXPECTED_SIZE) -> np.ndarray:
    """Return frame ``index`` (uint8 BGR, (H, W, 3)) of a video, decoding up to it."""
    count = 0
    for count, frame in enumerate(frame for _, frame in iter_frames(path, expected_size,
                                                                    stop=index + 1)):
        if count == index:
            return frame
    raise VideoError(f"video {os.fspath(path)} has no frame {index} (it has {count + 1} "
                     "frames); choose a frame number that exists")


def iter_frames(path: str | os.PathLike,
                expected_size: tuple[int, int] | None = EXPECTED_SIZE,
                cancel: threading.Event | None = None,
                stop: int | None = None,
                prefetch: int = 0, start: int = 0) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame_index, frame)`` for every frame, decoding one at a time.

    Parameters
    ----------
    path : video file
    expected_size : (width, height) the frames must have; None accepts any size
    cancel : set it to stop after the current frame
    stop : stop before this frame index (None: the whole video)
    start : the first frame index yielded; the frames before it are skipped (grabbed, not
        decoded to images: seeking is not frame-exact in every container)
    prefetch : when > 0, a background thread decodes up to this many frames ahead, so
        that decoding (which releases the GIL) overlaps the caller's work on two cores

    Raises
    ------
    VideoError
        When the file is missing or cannot be opened, has another size, holds no
        frame, or ends before the frame count its container announces (truncated).
    """
    path = os.fspath(path)
    capture = _open_capture(path)
    try:
        info = _info_from_capture(path, capture)
        check_size(info, expected_size)
        frames = _decoded(capture, info, stop, start)
        if prefetch > 0:
            frames = _prefetched(frames, prefetch)
        try:
            for index, frame in frames:
                if cancel is not None and cancel.is_set():
                    return
                yield index, frame
        finally:
            frames.close()
    finally:
        capture.release()


def _decoded(capture: cv2.VideoCapture, info: VideoInfo, stop: int | None,
             start: int = 0) -> Iterator[tuple[int, np.ndarray]]:
    """Yield the frames of an open capture from ``start`` on, checking each one's size and
    the end."""
    index = 0
    while index < start and capture.grab():
        index += 1
    while stop is None or index < stop:
        ok, frame = capture.read()
        if not ok:
            _check_end(info, index)
            if index <= start and start > 0:
                raise VideoError(f"video {info.path} has {index} frames; it cannot start at "
                                 f"frame {start}: give a start frame below {index}")
            return
        if frame.shape[1] != info.width or frame.shape[0] != info.height:
            raise VideoError(f"frame {index} of {info.path} is {frame.shape[1]}x"
                             f"{frame.shape[0]}, not {info.width}x{info.height}; "
                             + _REENCODE_HINT.format(name=Path(info.path).name))
        yield index, frame
        index += 1


def _prefetched(frames: Iterator, depth: int) -> Iterator:
    """Yield the items of ``frames``, produced by a background thread up to ``depth`` ahead."""
    items: queue.Queue = queue.Queue(maxsize=depth)
    halt = threading.Event()

    def produce() -> None:
        try:
            for item in frames:
                while not halt.is_set():
                    try:
                        items.put(("item", item), timeout=0.05)
                        break
                    except queue.Full:
                        continue
                if halt.is_set():
                    return
            items.put(("end", None))
        except BaseException as exc:  # handed to the consumer, raised there
            items.put(("error", exc))

    worker = threading.Thread(target=produce, name="monocap-decode", daemon=True)
    worker.start()
    try:
        while True:
            kind, value = items.get()
            if kind == "end":
                return
            if kind == "error":
                raise value
            yield value
    finally:
        halt.set()
        while worker.is_alive():
            with contextlib.suppress(queue.Empty):
                items.get(timeout=0.05)
        frames.close()


def _check_end(info: VideoInfo, index: int) -> None:
    name = Path(info.path).name
    if index == 0:
        raise VideoError(f"video {info.path}: frame 0 could not be decoded (empty, truncated or "
                         "damaged file); " + _REENCODE_HINT.format(name=name))
    if info.frame_count and index < info.frame_count:
        raise VideoError(f"video {info.path}: frame {index} could not be decoded, but the file "
                         f"announces {info.frame_count} frames (truncated or damaged); "
                         + _REENCODE_HINT.format(name=name))
