"""Streaming frames into a video file atomically, and checking that it decodes.

The codec is MPEG-4 Part 2 (fourcc ``mp4v``) in an .mp4 container, which every
OpenCV build can both write and read. Frames go to a hidden temporary file beside
the target, which replaces the target only once the last frame is written and the
file has been read back; an error or a cancel leaves no half-written video.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterable, Iterator

import cv2
import numpy as np

FOURCC = "mp4v"


class RenderCancelled(Exception):
    """Rendering was stopped through its cancel token; nothing was written."""


class VideoWriteError(OSError):
    """A video could not be written or read back; the message says which and why."""


def _temporary_path(target: Path) -> Path:
    # The container is chosen from the extension, so the temporary name keeps it.
    return target.with_name(f".{target.stem}.partial{os.getpid()}{target.suffix}")


def check_video(path: str | os.PathLike, n_frames: int, width: int, height: int) -> None:
    """Raise :class:`VideoWriteError` unless ``path`` decodes to ``n_frames`` of that size."""
    capture = cv2.VideoCapture(os.fspath(path))
    try:
        count = 0
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            if frame.shape[:2] != (height, width):
                raise VideoWriteError(f"{path}: frame {count} is {frame.shape[1]}x"
                                      f"{frame.shape[0]}, expected {width}x{height}")
            count += 1
    finally:
        capture.release()
    if count != n_frames:
        raise VideoWriteError(f"{path}: {count} of {n_frames} frames decode; the OpenCV "
                              f"build may lack the {FOURCC} codec")


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float,
                width: int = 640, height: int = 480) -> Iterator[int]:
    """Write BGR uint8 frames (height, width, 3) to ``path``; yield each frame's index.

    A generator, so the caller can show progress; the video appears at ``path`` only
    after the last frame, once it has been read back. Raises :class:`VideoWriteError`
    when the folder is missing or the codec is unavailable.
    """
    target = Path(path)
    if target.suffix.lower() not in (".mp4", ".m4v", ".mov"):
        raise VideoWriteError(f"{target}: write the video as .mp4 (codec {FOURCC})")
    if not target.parent.resolve().is_dir():
        raise VideoWriteError(f"cannot write {target}: folder {target.parent} does not exist")
    tmp = _temporary_path(target)
    writer = cv2.VideoWriter(os.fspath(tmp), cv2.VideoWriter_fourcc(*FOURCC), float(fps),
                             (width, height))
    try:
        if not writer.isOpened():
            raise VideoWriteError(f"cannot open a {FOURCC} video writer for {target}")
        n = 0
        for frame in frames:
            if frame.shape != (height, width, 3) or frame.dtype != np.uint8:
                raise VideoWriteError(f"frame {n} is {frame.shape} {frame.dtype}, expected "
                                      f"({height}, {width}, 3) uint8")
            writer.write(frame)
            yield n
            n += 1
        writer.release()
        check_video(tmp, n, width, height)
        os.replace(tmp, target)
    finally:
        writer.release()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
