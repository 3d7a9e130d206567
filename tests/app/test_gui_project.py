"""The GUI's Qt-free model: project file round trip, autosave, reopening, the event emitter."""

import json

import numpy as np
import pytest

from app.gui.events import Emitter
from app.gui.posing import default_pose
from app.gui.project import (Project, ProjectError, ProjectModel, open_or_create, output_folder,
                             read_project, recall_last_project, remember_last_project,
                             write_project)


def test_project_round_trip_keeps_every_field_and_relative_paths(tmp_path):
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"x")
    pose = default_pose(1.6).with_angles(6, [0, -30, 0])
    project = Project(video_path=str(video), tracks_path=str(tmp_path / "clip.monocap" / "t.csv"),
                      calibration_points={"pelvis": (10.5, 20.25)}, pose=pose, focal_px=600.0,
                      mode="mtp", bvh_units="m", bvh_names="monocap", current_frame=7,
                      height_measured=True)
    path = tmp_path / "clip.monocap.json"
    write_project(path, project)
    data = json.loads(path.read_text())
    assert data["schema_version"] == 1
    assert data["video_path"] == "clip.mp4"
    again = read_project(path)
    assert again.video_path == str(video.resolve())
    assert again.calibration_points == {"pelvis": (10.5, 20.25)}
    assert np.allclose(again.pose.euler_deg, pose.euler_deg)
    assert (again.focal_px, again.mode, again.bvh_units, again.current_frame) == (600.0, "mtp", "m", 7)
    assert again.height_measured is True
    # A project written before the field existed reads as a guessed height.
    del data["height_measured"]
    path.write_text(json.dumps(data))
    assert read_project(path).height_measured is False


def test_moved_project_still_finds_its_video(tmp_path):
    (tmp_path / "a").mkdir()
    video = tmp_path / "a" / "clip.mp4"
    video.write_bytes(b"x")
    write_project(tmp_path / "a" / "clip.monocap.json", Project(video_path=str(video)))
    (tmp_path / "a").rename(tmp_path / "b")
    assert read_project(tmp_path / "b" / "clip.monocap.json").video_path == \
        str((tmp_path / "b" / "clip.mp4").resolve())


@pytest.mark.parametrize("text, message", [
    ("{not json", "line 1"),
    ('{"schema_version": 99}', "schema_version 99"),
    ('{"schema_version": 1, "bvh_units": "inch"}', "units"),
    ("[1, 2]", "JSON object"),
])
def test_bad_project_files_are_rejected_with_the_reason(tmp_path, text, message):
    path = tmp_path / "p.monocap.json"
    path.write_text(text)
    with pytest.raises(ProjectError, match=message):
        read_project(path)


def test_model_autosaves_every_change_and_reload_gives_it_back(tmp_path):
    path = tmp_path / "clip.monocap.json"
    model = ProjectModel(Project(video_path=str(tmp_path / "clip.mp4")), path)
    seen = []
    model.changed.connect(seen.append)
    pose = default_pose().with_angles(5, [10, -20, -30])
    model.update(pose=pose, current_frame=3)
    assert seen == [{"pose", "current_frame"}]
    reloaded = read_project(path)
    assert np.allclose(reloaded.pose.euler_deg, pose.euler_deg) and reloaded.current_frame == 3
    model.update(current_frame=3)  # no change: no event, no write needed
    assert len(seen) == 1


def test_autosave_is_atomic_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "clip.monocap.json"
    model = ProjectModel(Project(), path)
    model.update(current_frame=1)
    before = path.read_text()

    def broken_dumps(*args, **kwargs):
        raise OSError("disk full")
    failures = []
    model.save_failed.connect(failures.append)
    monkeypatch.setattr("app.gui.project.json.dumps", broken_dumps)
    model.update(current_frame=2)  # the change stands; the operator is told
    assert model.project.current_frame == 2 and model.dirty
    assert "disk full" in failures[0] and "could not save" in failures[0]
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["clip.monocap.json"]
    monkeypatch.undo()
    model.save_if_dirty()
    assert read_project(path).current_frame == 2


def test_a_video_in_a_read_only_folder_keeps_its_project_elsewhere(tmp_path, monkeypatch):
    from app.gui.project import project_path_for_video
    (tmp_path / "ro").mkdir()
    video = tmp_path / "ro" / "clip.mp4"
    video.write_bytes(b"x")
    monkeypatch.setenv("MONOCAP_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setattr("app.gui.project.os.access", lambda path, mode: False)
    assert project_path_for_video(video) == tmp_path / "data" / "projects" / "clip.monocap.json"


def test_open_or_create_reopens_the_project_beside_a_video(tmp_path):
    video = tmp_path / "walk.mp4"
    video.write_bytes(b"x")
    project, path = open_or_create(video)
    assert path == tmp_path / "walk.monocap.json" and project.video_path == str(video.resolve())
    write_project(path, Project(video_path=str(video), current_frame=5))
    assert open_or_create(video)[0].current_frame == 5
    assert open_or_create(path)[0].current_frame == 5
    assert output_folder(path) == tmp_path / "walk.monocap" and output_folder(path).is_dir()
    with pytest.raises(ProjectError, match="does not exist"):
        open_or_create(tmp_path / "missing.mp4")


def test_last_project_is_remembered(tmp_path):
    config = tmp_path / "config"
    assert recall_last_project(config) is None
    project = tmp_path / "x.monocap.json"
    write_project(project, Project())
    remember_last_project(project, config)
    assert recall_last_project(config) == project.resolve()
    project.unlink()
    assert recall_last_project(config) is None


def test_emitter_blocks_only_the_named_callback():
    emitter, calls = Emitter(), []
    first = lambda v: calls.append(("first", v))  # noqa: E731
    second = lambda v: calls.append(("second", v))  # noqa: E731
    emitter.connect(first)
    emitter.connect(second)
    with emitter.blocked(first):
        emitter.emit(1)
    emitter.emit(2)
    with emitter.blocked():
        emitter.emit(3)
    emitter.disconnect(second)
    emitter.emit(4)
    assert calls == [("second", 1), ("first", 2), ("second", 2), ("first", 4)]
