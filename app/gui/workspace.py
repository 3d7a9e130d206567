"""The open project together with what its files hold: video, tracks, reconstruction.

The :class:`Workspace` listens to the project model and reloads whatever a
changed path points to, so the views' state is computed from what exists on disk,
not from flags. It is the one place errors go on their way to the operator
(``error`` signal).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal

from recon.camera import Camera
from recon.tracks import Tracks, read_tracks

from .pipeline import Pipeline, camera_for
from .results import ReviewData
from .project import ProjectModel
from .video import VideoFrames
from .views.common import JobRunner


class Workspace(QObject):
    """Model, pipeline, job runner and the data loaded from the project's files.

    Signals: ``video_changed``, ``tracks_changed``, ``review_changed``,
    ``colours_changed``, ``frame_changed(index)``, ``error(message)``,
    ``message(text)`` for the status bar.
    """

    video_changed = Signal()
    tracks_changed = Signal()
    review_changed = Signal()
    colours_changed = Signal()
    frame_changed = Signal(int)
    error = Signal(str)
    message = Signal(str)

    def __init__(self, model: ProjectModel, pipeline: Pipeline | None = None,
                 parent: QObject | None = None):
        super().__init__(parent)
        self.model = model
        self.pipeline = pipeline or Pipeline()
        self.runner = JobRunner(self)
        self.runner.error.connect(self.error)
        self.video: VideoFrames | None = None
        self.tracks: Tracks | None = None
        self.review: ReviewData | None = None
        self.colours = np.full((17, 3), 255.0)
        model.changed.connect(self._on_model_changed)
        self._on_model_changed({"video_path", "tracks_path", "reconstruction_path",
                                "markers_path", "current_frame"})

    # --- derived facts -------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Frames of the video (or of the tracks if the video is missing)."""
        if self.video is not None and self.video.n_frames > 0:
            return self.video.n_frames
        return self.tracks.n_frames if self.tracks is not None else 0

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels of the video, the tracks, or the 640x480 default."""
        if self.video is not None:
            return self.video.width, self.video.height
        if self.tracks is not None:
            return self.tracks.width, self.tracks.height
        return 640, 480

    @property
    def camera(self) -> Camera:
        """The camera the reconstructor assumes (image centre, the project's focal length)."""
        return camera_for(*self.image_size, self.model.project.focal_px)

    @property
    def frame_index(self) -> int:
        """The frame on screen."""
        return self.model.project.current_frame

    @property
    def track_start(self) -> int:
        """The video frame that is the tracks' (and the reconstruction's) frame 0."""
        return self.model.project.track_start

    def tracks_index(self, frame: int | None = None) -> int:
        """Return the tracks' frame of video frame ``frame`` (default: the one on screen);
        negative before the tracks start."""
        return (self.frame_index if frame is None else int(frame)) - self.track_start

    def frame_rgb(self, index: int) -> np.ndarray | None:
        """Return frame ``index`` as RGB, or None without a video; errors go to ``error``."""
        if self.video is None:
            return None
        try:
            return self.video.frame(index)
        except ValueError as exc:
            self.error.emit(str(exc))
            return None

    def outputs(self) -> Path | None:
        """The project's output folder, or None (with an error) when there is no project."""
        try:
            return self.model.outputs
        except ValueError as exc:
            self.error.emit(str(exc))
            return None

    def set_frame(self, index: int) -> None:
        """Show frame ``index`` (kept in the project so that it reopens there)."""
        index = int(np.clip(index, 0, max(self.n_frames - 1, 0)))
        self.model.update(save=False, current_frame=index)

    def take_output(self, **paths: str) -> None:
        """Record files a step wrote (e.g. ``tracks_path=...``) and reload them.

        A step that rewrites the same file leaves the project unchanged, so the
        reload is forced rather than left to the change event.
        """
        unchanged = {k for k, v in paths.items() if getattr(self.model.project, k) == v}
        self.model.update(**paths)
        if unchanged:
            self._on_model_changed(unchanged)

    # --- reloading -----------------------------------------------------------------------
    def _on_model_changed(self, names: set) -> None:
        project = self.model.project
        if "video_path" in names:
            self._load("video", self._open_video, project.video_path, self.video_changed)
        if "tracks_path" in names:
            self._load("tracks", read_tracks, project.tracks_path, self.tracks_changed)
        if "reconstruction_path" in names:
            self._load("review", ReviewData.load, project.reconstruction_path,
                       self.review_changed)
        if "markers_path" in names:
            try:
                self.colours = self.pipeline.label_colours(project.markers_path)
            except ValueError as exc:
                self.error.emit(f"marker set: {exc}")
            self.colours_changed.emit()
        if "current_frame" in names:
            self.frame_changed.emit(project.current_frame)

    def _open_video(self, path: str) -> VideoFrames:
        if self.video is not None:
            self.video.close()
        return VideoFrames(path)

    def _load(self, attribute: str, reader, path: str | None, signal) -> None:
        value = None
        if path is not None:
            try:
                value = reader(path)
            except (ValueError, OSError) as exc:
                self.error.emit(str(exc))
        setattr(self, attribute, value)
        signal.emit()
