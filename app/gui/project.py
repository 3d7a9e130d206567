"""The project: what the operator has done on one video, as a Qt-free model and a JSON file.

A project file ``NAME.monocap.json`` sits beside the video and keeps its outputs in
the folder ``NAME.monocap/`` next to it (markers, tracks, pose file, reconstruction,
report). Paths inside the file are relative to the project file's folder, so a
project moved together with its video still opens. The file is rewritten
atomically on every change (:class:`ProjectModel` autosaves), so a crash loses
nothing that was on screen.

File format (JSON)::

    {"schema_version": 1, "video_path": "kick.mp4", "markers_path": null,
     "tracks_path": "kick.monocap/tracks.csv", "track_start": 0,  # the video frame the
                                                       # tracks (and BVH) start at
     "calibration_frame": 0,
     "calibration_points": {"pelvis": [321.0, 240.0], ...},
     "pose": {"offsets": [[...17 x 3...]], "root_position": [x, y, z],
              "euler_deg": [[...17 x 3...]]},
     "pose_frame": 0,                                  # the video frame the pose is set on
     "pose_solved": false,                             # true: the auto pose as solved, unedited
     "pose_auto_pending": false,                       # true: the pose is the limbs fitted
                                                       # to the labels, the auto pose unfinished
     "pose_path": ..., "height_measured": false,       # false: the body height is a guess,
                                                       # which mtp+ may shrink by the free fall
     "focal_px": null, "mode": "mtp+",
     "filter_passes": null, "cutoff_hz": null,         # null: the reconstructor's default
     "reconstruction_path": ..., "report_path": ..., "bvh_path": ...,
     "bvh_units": "cm", "bvh_names": "conventional", "current_frame": 0}
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from recon.atomic import write_text_atomic
from recon.skeleton import JOINTS

from .events import Emitter
from .posing import Pose

SCHEMA_VERSION = 1
PROJECT_SUFFIX = ".monocap.json"
_PATH_FIELDS = ("video_path", "markers_path", "tracks_path", "pose_path",
                "reconstruction_path", "report_path", "bvh_path")


class ProjectError(ValueError):
    """A project file that cannot be read; the message names the file and the problem."""


@dataclass(frozen=True)
class Project:
    """Everything the operator chose and produced for one video; paths are absolute."""

    video_path: str | None = None
    markers_path: str | None = None
    tracks_path: str | None = None
    track_start: int = 0
    calibration_frame: int = 0
    calibration_points: dict = field(default_factory=dict)
    pose: Pose | None = None
    pose_frame: int = 0
    pose_solved: bool = False
    pose_auto_pending: bool = False
    pose_path: str | None = None
    height_measured: bool = False
    focal_px: float | None = None
    mode: str | None = None
    filter_passes: int | None = None
    cutoff_hz: float | None = None
    reconstruction_path: str | None = None
    report_path: str | None = None
    bvh_path: str | None = None
    bvh_units: str = "cm"
    bvh_names: str = "conventional"
    current_frame: int = 0

    def __post_init__(self) -> None:
        unknown = set(self.calibration_points) - set(JOINTS)
        if unknown:
            raise ProjectError(f"calibration points for unknown joints {sorted(unknown)}")
        if not (isinstance(self.track_start, int) and self.track_start >= 0):
            raise ProjectError(f"track_start must be a frame number, 0 or more, got "
                               f"{self.track_start!r}")
        if self.bvh_units not in ("cm", "m"):
            raise ProjectError(f"BVH units must be 'cm' or 'm', got {self.bvh_units!r}")

    def to_json_dict(self, folder: Path) -> dict:
        """Return JSON-ready data, paths relative to ``folder``."""
        data = {"schema_version": SCHEMA_VERSION}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _PATH_FIELDS and value is not None:
                value = os.path.relpath(value, folder)
            elif f.name == "pose" and value is not None:
                value = value.to_dict()
            elif f.name == "calibration_points":
                value = {k: [float(v[0]), float(v[1])] for k, v in value.items()}
            data[f.name] = value
        return data

    @classmethod
    def from_json_dict(cls, data: dict, folder: Path, where: str = "project") -> "Project":
        """Return the project in :meth:`to_json_dict` data; relative paths are under ``folder``."""
        version = data.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ProjectError(f"{where}: schema_version {version!r} is not supported "
                               f"(this Monocap reads version {SCHEMA_VERSION})")
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in known}
        for name in _PATH_FIELDS:
            if values.get(name) is not None:
                values[name] = str((folder / values[name]).resolve())
        if values.get("pose") is not None:
            values["pose"] = Pose.from_dict(values["pose"])
        values["calibration_points"] = {k: tuple(v) for k, v in
                                        (values.get("calibration_points") or {}).items()}
        try:
            return cls(**values)
        except (TypeError, ValueError) as exc:
            raise ProjectError(f"{where}: {exc}") from None


def project_path_for_video(video_path: str | os.PathLike) -> Path:
    """Return the project file of ``video_path``: ``NAME.monocap.json`` beside it.

    If the video's folder cannot be written (a shared or read-only folder), the
    project goes to ``$MONOCAP_DATA_DIR`` (default ``~/.local/share/monocap``) instead.
    """
    video = Path(video_path).resolve()
    beside = video.with_name(video.stem + PROJECT_SUFFIX)
    if beside.is_file() or os.access(video.parent, os.W_OK):
        return beside
    base = os.environ.get("MONOCAP_DATA_DIR") or (
        Path(os.environ.get("XDG_DATA_HOME", Path.home() / ".local" / "share")) / "monocap")
    folder = Path(base) / "projects"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / beside.name


def output_folder(project_path: str | os.PathLike) -> Path:
    """Return the folder for a project's outputs (``NAME.monocap/``), created if missing."""
    path = Path(project_path)
    folder = path.with_name(path.name[: -len(PROJECT_SUFFIX)] + ".monocap"
                            if path.name.endswith(PROJECT_SUFFIX) else path.stem + ".monocap")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def read_project(path: str | os.PathLike) -> Project:
    """Return the project stored in ``path``; raise :class:`ProjectError` if it is not one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProjectError(f"project file {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise ProjectError(f"{path} is not a project file: line {exc.lineno}: {exc.msg}") from None
    if not isinstance(data, dict):
        raise ProjectError(f"{path} is not a project file (expected a JSON object)")
    return Project.from_json_dict(data, path.resolve().parent, where=str(path))


def write_project(path: str | os.PathLike, project: Project) -> None:
    """Write ``project`` to ``path`` atomically."""
    path = Path(path)
    data = project.to_json_dict(path.resolve().parent)
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")


class ProjectModel:
    """The open project: holds a :class:`Project`, announces and autosaves every change.

    ``changed`` is emitted with the set of field names that changed, ``saved``
    with the path after each write, ``save_failed`` with a message when a write
    fails (the change itself stands; the next save tries again). ``path`` is where
    the project is saved; None until a video is opened.
    """

    def __init__(self, project: Project | None = None, path: str | os.PathLike | None = None):
        self._project = project or Project()
        self.path: Path | None = Path(path) if path is not None else None
        self.changed = Emitter()
        self.saved = Emitter()
        self.save_failed = Emitter()
        self.dirty = False

    @property
    def project(self) -> Project:
        """The current project (immutable; change it with :meth:`update`)."""
        return self._project

    def update(self, save: bool = True, **changes) -> None:
        """Replace the given fields, save, and emit ``changed`` with the names that changed.

        ``save=False`` leaves the write to the autosave timer (:meth:`save_if_dirty`),
        for changes that come many times a second and cost nothing to lose (the frame
        on screen while playing).
        """
        new = replace(self._project, **changes)
        names = {k for k in changes if getattr(self._project, k) is not getattr(new, k)
                 and _differs(getattr(self._project, k), getattr(new, k))}
        if not names:
            return
        self._project = new
        self.dirty = True
        if save:
            self.save()
        self.changed.emit(names)

    def replace_project(self, project: Project, path: str | os.PathLike | None) -> None:
        """Switch to another project (opening a file); every field counts as changed."""
        self._project = project
        self.path = Path(path) if path is not None else None
        self.save()
        self.changed.emit({f.name for f in fields(Project)})

    def save(self) -> bool:
        """Write the project to :attr:`path` (no-op without a path); False if it failed."""
        if self.path is None:
            return True
        try:
            write_project(self.path, self._project)
        except (OSError, ValueError) as exc:
            self.save_failed.emit(f"could not save the project to {self.path}: {exc}; "
                                  "check that its folder exists and can be written")
            return False
        self.dirty = False
        self.saved.emit(self.path)
        return True

    def save_if_dirty(self) -> None:
        """Save if anything changed since the last save (the autosave timer calls this)."""
        if self.dirty:
            self.save()

    @property
    def outputs(self) -> Path:
        """The folder for this project's outputs; raise if the project has no file yet."""
        if self.path is None:
            raise ProjectError("open a video first: the project has no file to keep outputs beside")
        return output_folder(self.path)


def _differs(old, new) -> bool:
    if isinstance(old, Pose) and isinstance(new, Pose):
        return old.to_dict() != new.to_dict()
    return old != new


def open_or_create(path: str | os.PathLike) -> tuple[Project, Path]:
    """Return the project for a video or project file, and its file path.

    A ``.monocap.json`` path is read. A video path opens the project beside it if
    there is one, else starts a new project on that video.
    """
    path = Path(path)
    if path.name.endswith(PROJECT_SUFFIX):
        return read_project(path), path
    if not path.is_file():
        raise ProjectError(f"video {path} does not exist")
    project_path = project_path_for_video(path)
    if project_path.is_file():
        return read_project(project_path), project_path
    return Project(video_path=str(path.resolve())), project_path


def last_project_file(config_dir: str | os.PathLike | None = None) -> Path:
    """Return the file that remembers the last open project (``$MONOCAP_CONFIG_DIR``)."""
    base = config_dir or os.environ.get("MONOCAP_CONFIG_DIR") or (
        Path(os.environ.get("XDG_CONFIG_HOME", Path.home() / ".config")) / "monocap")
    return Path(base) / "last_project.txt"


def remember_last_project(project_path: Path, config_dir=None) -> None:
    """Record ``project_path`` so that the next start reopens it; failures are ignored."""
    target = last_project_file(config_dir)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(target, str(Path(project_path).resolve()) + "\n")
    except (OSError, UnicodeEncodeError):
        pass  # remembering is a convenience; the project itself is saved


def recall_last_project(config_dir=None) -> Path | None:
    """Return the last open project file if it still exists."""
    try:
        path = Path(last_project_file(config_dir).read_text(encoding="utf-8").strip())
    except OSError:
        return None
    return path if path.is_file() else None
