"""Frames of a video on demand, for display: one frame decoded at a time, never the whole video."""

from __future__ import annotations

import os

import cv2
import numpy as np


class VideoError(ValueError):
    """A video that cannot be shown; the message names it and says what to do."""


class VideoFrames:
    """Random access to the frames of a video file as RGB arrays.

    Sequential reads (the slider moving forward one frame) decode the next frame;
    anything else seeks. The last frame read is cached.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self._capture = cv2.VideoCapture(self.path)
        if not self._capture.isOpened():
            raise VideoError(f"cannot open video {self.path}; check that the file exists and "
                             "is a video OpenCV can read (H.264 or MPEG-4 in .mp4 or .avi)")
        self.n_frames = int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT))
        self.fps = float(self._capture.get(cv2.CAP_PROP_FPS)) or 20.0
        self.width = int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self._next_index = 0
        self._cached: tuple[int, np.ndarray] | None = None

    def frame(self, index: int) -> np.ndarray:
        """Return frame ``index`` as RGB, shape (height, width, 3), uint8."""
        if self._cached is not None and self._cached[0] == index:
            return self._cached[1]
        if not 0 <= index < max(self.n_frames, 1):
            raise VideoError(f"frame {index} is outside {self.path} (0..{self.n_frames - 1})")
        if index != self._next_index:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, bgr = self._capture.read()
        if not ok:
            self._next_index = -1
            raise VideoError(f"frame {index} of {self.path} could not be decoded; "
                             "re-encode the video (for example to H.264)")
        self._next_index = index + 1
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        self._cached = (index, rgb)
        return rgb

    def close(self) -> None:
        """Release the file."""
        self._capture.release()
