"""The tracks file: 2D joint positions per frame, the interface between tracking and recon.

Format (CSV, ASCII)::

    # width=640
    # height=480
    # fps=20
    frame,joint,x,y,confidence
    0,pelvis,321.250,240.500,1.000
    0,waist,,,0.000
    ...

* The three ``#`` lines come first, in this order; further ``#`` lines are comments.
  ``# start_frame=N`` (written by ``monocap track --start-frame N``) says that frame 0 of
  the tracks is frame N of the video (:func:`read_start_frame`).
* One row per frame and joint; frames numbered from 0; ``joint`` is a canonical name
  (:data:`recon.skeleton.JOINTS`).
* ``x``, ``y`` are pixels (origin top-left, x right, y down; see :mod:`recon.camera`).
* ``confidence`` is 1 for a detected label, between 0 and 1 for a filled gap, and 0
  for a missing label, whose ``x`` and ``y`` are empty.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .atomic import atomic_text
from .skeleton import JOINT_INDEX, JOINTS

HEADER = "frame,joint,x,y,confidence"


class TracksError(ValueError):
    """A tracks file or array that cannot be used; the message says where and why."""


@dataclass(frozen=True)
class Tracks:
    """2D joint tracks of one video.

    Attributes
    ----------
    points : ndarray, shape (F, 17, 2), pixels, x right, y down; NaN where not seen
    confidence : ndarray, shape (F, 17), in [0, 1]; 0 where not seen
    width, height : int, image size in pixels
    fps : float, frames per second
    """

    points: np.ndarray = field(repr=False)
    confidence: np.ndarray = field(repr=False)
    width: int = 640
    height: int = 480
    fps: float = 20.0

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=float)
        conf = np.array(self.confidence, dtype=float)
        if pts.ndim != 3 or pts.shape[1:] != (len(JOINTS), 2):
            raise TracksError(f"track points must have shape (F, 17, 2), got {pts.shape}")
        if conf.shape != pts.shape[:2]:
            raise TracksError(f"confidence must have shape {pts.shape[:2]}, got {conf.shape}")
        if np.any((conf < 0) | (conf > 1)) or np.any(np.isnan(conf)):
            raise TracksError("confidence must lie in [0, 1]")
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise TracksError(f"fps must be positive, got {self.fps}")
        pts[conf == 0] = np.nan
        conf[np.isnan(pts).any(axis=2)] = 0.0
        for arr in (pts, conf):
            arr.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "confidence", conf)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return self.points.shape[0]

    @property
    def visible(self) -> np.ndarray:
        """Boolean mask (F, 17): the joint has a position (detected or filled)."""
        return self.confidence > 0

    def without_below(self, min_confidence: float) -> "Tracks":
        """Return these tracks with every label of confidence below ``min_confidence`` removed."""
        if min_confidence <= 0:
            return self
        keep = self.confidence >= min_confidence
        return Tracks(np.where(keep[..., None], self.points, np.nan),
                      np.where(keep, self.confidence, 0.0), self.width, self.height, self.fps)


def _parse_meta(line: str, key: str, lineno: int, path: str) -> float:
    prefix = f"# {key}="
    if not line.startswith(prefix):
        raise TracksError(f"{path}, line {lineno}: expected '{prefix}...', got {line!r}; "
                          "a tracks file starts with '# width=', '# height=', '# fps=' lines")
    try:
        return float(line[len(prefix):])
    except ValueError:
        raise TracksError(f"{path}, line {lineno}: {key} is not a number: {line!r}") from None


def _parse_row(parts: list[str], lineno: int, path: str) -> tuple[int, int, float, float, float]:
    where = f"{path}, line {lineno}"
    if len(parts) != 5:
        raise TracksError(f"{where}: expected 5 comma-separated fields "
                          f"(frame,joint,x,y,confidence), got {len(parts)}")
    frame_s, joint, x_s, y_s, conf_s = (p.strip() for p in parts)
    try:
        frame = int(frame_s)
    except ValueError:
        raise TracksError(f"{where}: frame {frame_s!r} is not a whole number") from None
    if frame < 0:
        raise TracksError(f"{where}: frame number {frame} is negative")
    if joint not in JOINT_INDEX:
        raise TracksError(f"{where}: unknown joint {joint!r}; expected one of {', '.join(JOINTS)}")
    try:
        conf = float(conf_s)
        x = float(x_s) if x_s else math.nan
        y = float(y_s) if y_s else math.nan
    except ValueError:
        raise TracksError(f"{where}: x, y and confidence must be numbers") from None
    if not 0.0 <= conf <= 1.0:
        raise TracksError(f"{where}: confidence {conf} is outside [0, 1]")
    if conf > 0 and not (math.isfinite(x) and math.isfinite(y)):
        raise TracksError(f"{where}: confidence is {conf} but x or y is empty; "
                          "a missing label has empty x, y and confidence 0")
    return frame, JOINT_INDEX[joint], x, y, conf


def read_tracks(path: str | os.PathLike) -> Tracks:
    """Return the tracks in a tracks CSV; raise :class:`TracksError` naming the bad line."""
    path = os.fspath(path)
    try:
        with open(path, encoding="ascii", errors="replace") as stream:
            lines = stream.read().splitlines()
    except FileNotFoundError:
        raise TracksError(f"tracks file {path} does not exist") from None
    if len(lines) < 4:
        raise TracksError(f"{path}: too short to be a tracks file ({len(lines)} lines)")
    width = _parse_meta(lines[0], "width", 1, path)
    height = _parse_meta(lines[1], "height", 2, path)
    fps = _parse_meta(lines[2], "fps", 3, path)
    rows: dict[tuple[int, int], tuple[float, float, float]] = {}
    seen_header = False
    for lineno, line in enumerate(lines[3:], start=4):
        if not line.strip() or line.startswith("#"):
            continue
        if not seen_header:
            if line.strip().replace(" ", "") != HEADER:
                raise TracksError(f"{path}, line {lineno}: expected the header {HEADER!r}")
            seen_header = True
            continue
        frame, joint, x, y, conf = _parse_row(line.split(","), lineno, path)
        if (frame, joint) in rows:
            raise TracksError(f"{path}, line {lineno}: frame {frame} joint {JOINTS[joint]} "
                              "appears twice")
        rows[(frame, joint)] = (x, y, conf)
    if not rows:
        raise TracksError(f"{path}: no data rows after the header")
    n_frames = max(f for f, _ in rows) + 1
    points = np.full((n_frames, len(JOINTS), 2), np.nan)
    conf = np.zeros((n_frames, len(JOINTS)))
    for (f, j), (x, y, c) in rows.items():
        points[f, j] = (x, y)
        conf[f, j] = c
    return Tracks(points, conf, int(width), int(height), fps)


def read_start_frame(path: str | os.PathLike) -> int:
    """Return the video frame that is frame 0 of the tracks file ``path`` (its
    ``# start_frame=N`` comment; 0 without one)."""
    with open(path, encoding="ascii", errors="replace") as lines:
        for line in lines:
            if not line.startswith("#"):
                break
            key, _, value = line[1:].strip().partition("=")
            if key.strip() == "start_frame":
                try:
                    return max(int(value), 0)
                except ValueError:
                    raise TracksError(f"{path}: '# start_frame=' must be a frame number, "
                                      f"got {value.strip()!r}") from None
    return 0


def write_tracks(path: str | os.PathLike, tracks: Tracks, start_frame: int = 0) -> None:
    """Write ``tracks`` to ``path`` as a tracks CSV, atomically; a ``start_frame`` above 0
    (the video frame of the tracks' frame 0) is written as a ``# start_frame=`` comment."""
    with atomic_text(path) as out:
        out.write(f"# width={tracks.width}\n# height={tracks.height}\n# fps={tracks.fps:g}\n")
        if start_frame:
            out.write(f"# start_frame={int(start_frame)}\n")
        out.write(HEADER + "\n")
        for f in range(tracks.n_frames):
            for j, name in enumerate(JOINTS):
                c = tracks.confidence[f, j]
                if c > 0:
                    x, y = tracks.points[f, j]
                    out.write(f"{f},{name},{x:.3f},{y:.3f},{c:.3f}\n")
                else:
                    out.write(f"{f},{name},,,0.000\n")
