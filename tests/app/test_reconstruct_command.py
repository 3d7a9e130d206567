"""``monocap reconstruct`` end to end on a generated clip."""

import json
import sys
from pathlib import Path


from app import cli
from app.commands import reconstruct as command
from recon.tracks import Tracks, write_tracks

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recon"))
from mtp_synthetic import make_clip  # noqa: E402


def _scene(tmp_path):
    clip = make_clip(12, seed=21, noise_px=0.5)
    write_tracks(tmp_path / "t.csv", Tracks(clip.points_2d, clip.confidence, 640, 480, 20.0))
    from recon.skeleton import JOINTS
    (tmp_path / "f.json").write_text(json.dumps(
        {"joints": list(JOINTS), "positions": clip.positions[0].tolist()}))
    return clip


def test_reconstruct_writes_bvh_report_and_positions(tmp_path, monkeypatch):
    clip = _scene(tmp_path)
    written = {}
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda path, motion, **kw:
                        written.update(path=path, motion=motion, **kw))
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                     "--first-frame-3d", str(tmp_path / "f.json"), "--focal-px",
                     str(clip.camera.focal_px), "--report", str(tmp_path / "r.json"),
                     "--positions-out", str(tmp_path / "p.csv"), "--units", "m"])
    assert code == 0
    assert written["motion"].n_frames == 12 and written["units"] == "m"
    report = json.loads((tmp_path / "r.json").read_text())
    assert len(report["frames"]) == 12
    lines = (tmp_path / "p.csv").read_text().splitlines()
    assert lines[0].startswith("#") and "camera coordinates" in lines[0]
    assert lines[1] == "frame,joint,x,y,z" and len(lines) == 2 + 12 * 17
    z = float(lines[2].split(",")[4])
    assert abs(z - clip.root[0, 2]) < 0.1


def test_reconstruct_without_first_frame_is_a_clear_error(tmp_path, monkeypatch, capsys):
    _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh")])
    assert code == 2
    assert "--first-frame" in capsys.readouterr().err


def test_auto_init_report_says_which_proportions_were_used(tmp_path, monkeypatch, capsys):
    clip = _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                     "--auto-init", "--height", "1.75", "--focal-px", str(clip.camera.focal_px),
                     "--report", str(tmp_path / "r.json"), "--mode", "mtp"])
    assert code == 0
    err = capsys.readouterr().err
    assert "proportions from the labels" in err
    assert "default height" not in err          # told the height: no hint to give it
    first = json.loads((tmp_path / "r.json").read_text())["first_frame"]
    assert "proportions" in first["source"]
    used = first["proportions"]
    assert used["height_m"] == 1.75 and set(used["bone_lengths"]) == set(clip.skeleton.bone_length_dict())
    assert {b["source"].split(" ")[0] for b in used["bones"].values()} <= {"measured", "default:"}
    # The clip's subject has the default proportions at 1.75 m; 12 frames measure them
    # to a few centimetres (the shin worst: the legs swing towards the camera).
    truth = clip.skeleton.bone_length_dict()
    assert max(abs(used["bone_lengths"][k] - truth[k]) for k in truth) < 0.05


def test_min_confidence_out_of_range_is_a_clear_error(tmp_path, monkeypatch, capsys):
    _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                     "--first-frame-3d", str(tmp_path / "f.json"), "--min-confidence", "1.5"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--min-confidence" in err and "[0, 1]" in err
    assert not (tmp_path / "o.bvh").exists()


def test_a_probe_that_replaces_auto_inits_frame_is_told_even_at_turn_zero(tmp_path, monkeypatch,
                                                                          capsys):
    """The turn-0 probe's first frame has turned_deg 0; the message must still say so."""
    import dataclasses
    import recon.auto_probe as auto_probe
    from recon.auto_probe import Probe
    clip = _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    real = auto_probe.iter_probe_auto_init

    def probing(*args, residuals, **kwargs):
        first, sized, _ = yield from real(*args, **kwargs)
        probes = [Probe(None, residuals[0]), Probe(0.0, residuals[1])]
        note = "auto-init, turned +0 degrees (mtp+ over the first 12 frames ...)"
        chosen = residuals[1] < residuals[0]
        return (dataclasses.replace(first, source=note + "; rest") if chosen else first,
                sized, probes)

    for residuals, told in (((2.0, 1.0), True), ((1.0, 2.0), False)):
        monkeypatch.setattr(auto_probe, "iter_probe_auto_init",
                            lambda *a, r=residuals, **k: probing(*a, residuals=r, **k))
        code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                         "--auto-init", "--focal-px", str(clip.camera.focal_px), "--mode", "mtp"])
        err = capsys.readouterr().err
        assert code == 0
        assert ("turned +0 degrees (mtp+ over the first 12 frames" in err) == told


def test_a_body_shrunk_by_its_free_fall_is_told_and_reported(tmp_path, monkeypatch, capsys):
    import dataclasses
    import recon.reconstruct as module
    clip = _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    real = module.reconstruct
    seen = []

    def shrinking(tracks, **kwargs):
        seen.append(kwargs["first_frame"].height_guessed)
        return dataclasses.replace(real(tracks, **kwargs), size_scale=0.9)

    monkeypatch.setattr(module, "reconstruct", shrinking)
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                     "--auto-init", "--focal-px", str(clip.camera.focal_px), "--mode", "mtp",
                     "--report", str(tmp_path / "r.json")])
    assert code == 0 and seen == [True]
    assert "scaled by 0.900, to about 1.57 m (give --height" in capsys.readouterr().err
    first = json.loads((tmp_path / "r.json").read_text())["first_frame"]
    assert "proportions" in first and first["size_scale"] == 1.0   # mode mtp: never scaled
    # A told height is not a guess.
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                     "--auto-init", "--height", "1.6", "--focal-px", str(clip.camera.focal_px),
                     "--mode", "mtp"])
    assert code == 0 and seen == [True, False]


def test_a_told_size_that_the_jumps_contradict_is_warned_about(tmp_path, monkeypatch, capsys):
    import dataclasses
    import recon.reconstruct as module
    clip = _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    real = module.reconstruct
    for ratio, warned in ((1.3, True), (1.1, False)):
        monkeypatch.setattr(module, "reconstruct", lambda tracks, r=ratio, **kw: dataclasses.replace(
            real(tracks, **kw), free_fall_ratio=r))
        code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                         "--first-frame-3d", str(tmp_path / "f.json"), "--focal-px",
                         str(clip.camera.focal_px)])
        err = capsys.readouterr().err
        assert code == 0
        assert ("falls at 1.30 g at the size it was given" in err
                and "about 77% of that size" in err) == warned


def test_the_pose_prior_options_choose_the_prior_the_solve_uses(tmp_path, monkeypatch, capsys):
    from recon.mtp import pose_prior
    _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    seen = []
    real = command._run
    monkeypatch.setattr(command, "_run", lambda args: seen.append(pose_prior.active_prior())
                        or real(args))
    base = ["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
            "--first-frame-3d", str(tmp_path / "f.json")]
    _, clips = pose_prior.read_prior(pose_prior.PRIOR_PATH)
    assert cli.main(base) == 0
    assert cli.main(base + ["--no-pose-prior"]) == 0
    assert cli.main(base + ["--pose-prior-without", clips[0]]) == 0
    assert seen == [pose_prior.shipped_prior(), None, pose_prior.held_out_prior(clips[0])]
    assert cli.main(base + ["--pose-prior-without", "no_such_clip"]) == 2
    err = capsys.readouterr().err
    assert "no_such_clip" in err and clips[0] in err


def test_the_summary_line_names_the_frames_whose_torso_the_walk_turned():
    report = {"summary": {"torso_turned_frames": 4},
              "torso_turned": [{"first": 3, "last": 5}, {"first": 20, "last": 20}]}
    assert command._turned_note(report) == (", the torso turned the other way in "
                                            "4 frames (3-5, 20)")
    assert command._turned_note({"summary": {"torso_turned_frames": 0}, "torso_turned": []}) == ""
    # and the frames whose trunk took the other twist (recon.mtp.twist)
    report["summary"]["trunk_twisted_frames"] = 19
    report["trunk_twisted"] = [{"first": 52, "last": 70}]
    assert command._turned_note(report) == (", the torso turned the other way in "
                                            "4 frames (3-5, 20), the trunk twisted the other "
                                            "way in 19 frames (52-70)")


def test_auto_init_without_a_height_says_the_size_is_the_default(tmp_path, monkeypatch, capsys):
    clip = _scene(tmp_path)
    monkeypatch.setattr(command, "bvh_writer", lambda: lambda *a, **k: None)
    code = cli.main(["reconstruct", str(tmp_path / "t.csv"), "-o", str(tmp_path / "o.bvh"),
                     "--auto-init", "--focal-px", str(clip.camera.focal_px), "--mode", "mtp"])
    assert code == 0
    err = capsys.readouterr().err
    assert "1.75 m is the default height" in err and "give --height" in err
