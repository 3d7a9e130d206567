"""``monocap eval`` and ``monocap tune`` through the command line (stand-in reconstructor)."""

import json

import pytest

from app import cli
from tests.recon.test_evaluate import StandIns


def test_eval_prints_a_table_per_clip_and_the_mean(monkeypatch, tmp_path, capsys):
    StandIns(monkeypatch, error_m=0.05)
    clips = [tmp_path / "a.bvh", tmp_path / "b.bvh"]
    for c in clips:
        c.write_text("HIERARCHY\n")
    out = tmp_path / "eval.json"
    code = cli.main(["eval", *map(str, clips), "--modes", "independent,mtp", "--inits", "true",
                     "--recon-focal-px", "600", "--json", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert text.count("PA-MPJPE mm") == 3 and "mean over 2 clip(s)" in text
    data = json.loads(out.read_text())
    assert len(data["runs"]) == 4 and data["conditions"]["recon_focal_px"] == 600.0
    assert data["runs"][0]["focal_px_recon"] == 600.0 and data["runs"][0]["focal_px_true"] == 554.3
    assert data["code"] == {} or len(data["code"]["commit"]) == 40  # {} outside a git checkout
    assert all(r["metrics"]["mpjpe_mm"] > 0 for r in data["runs"])


def test_eval_says_when_the_camera_loses_the_subject(monkeypatch, tmp_path, capsys):
    stand = StandIns(monkeypatch)
    clean = stand.parts.points_clean
    clean[-6:, :, 0] += 1000.0                  # the last 6 of 24 frames: out on the right
    clip = tmp_path / "a.bvh"
    clip.write_text("HIERARCHY\n")
    out = tmp_path / "eval.json"
    assert cli.main(["eval", str(clip), "--modes", "mtp", "--inits", "true",
                     "--json", str(out)]) == 0
    assert "a (24 frames): 25.0 % of its labels outside the picture" in capsys.readouterr().out
    assert json.loads(out.read_text())["runs"][0]["out_of_view"] == pytest.approx(0.25)


def test_eval_needs_clips_and_says_so(capsys):
    assert cli.main(["eval"]) == 2
    assert "--all-shared" in capsys.readouterr().err


def test_eval_rejects_a_missing_clip(tmp_path, capsys):
    assert cli.main(["eval", str(tmp_path / "nope.bvh")]) == 2
    assert "nope.bvh" in capsys.readouterr().err


def test_eval_rejects_an_unknown_mode(tmp_path):
    with pytest.raises(SystemExit):
        cli.main(["eval", "x.bvh", "--modes", "paper"])


def test_eval_seeds_runs_every_clip_under_each_seed_and_averages_them(monkeypatch, tmp_path,
                                                                      capsys):
    from recon import evaluate
    stand = StandIns(monkeypatch, error_m=0.05)
    seeds = []
    monkeypatch.setattr(evaluate, "_synthesize",
                        lambda path, **kw: seeds.append(kw["seed"]) or stand.parts)
    clip = tmp_path / "a.bvh"
    clip.write_text("HIERARCHY\n")
    out = tmp_path / "eval.json"
    assert cli.main(["eval", str(clip), "--modes", "mtp", "--inits", "true", "--seed", "3",
                     "--seeds", "2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert seeds == [3, 4]
    assert "a seed 3" in text and "a seed 4" in text and "mean over 1 clip(s) x 2 seeds" in text
    data = json.loads(out.read_text())
    assert data["seeds"] == [3, 4] and len(data["runs"]) == 2


def test_eval_rejects_zero_seeds(tmp_path):
    with pytest.raises(SystemExit):
        cli.main(["eval", "x.bvh", "--seeds", "0"])


def test_eval_goes_on_past_a_clip_it_cannot_evaluate_and_exits_1(monkeypatch, tmp_path,
                                                                  capsys):
    from recon import evaluate
    from recon.synth import CameraInPathError
    stand = StandIns(monkeypatch, error_m=0.05)

    def synthesize(path, **kwargs):
        if path.name == "b.bvh":
            raise CameraInPathError(f"{path}: at frame 7 the subject is behind or within 0.1 m "
                                    "of the camera; increase --distance")
        return stand.parts

    monkeypatch.setattr(evaluate, "_synthesize", synthesize)
    clips = [tmp_path / f"{n}.bvh" for n in "abc"]
    for c in clips:
        c.write_text("HIERARCHY\n")
    out = tmp_path / "eval.json"
    code = cli.main(["eval", *map(str, clips), "--modes", "mtp", "--inits", "true",
                     "--json", str(out)])
    captured = capsys.readouterr()
    assert code == 1
    assert "a (24 frames)" in captured.out and "c (24 frames)" in captured.out
    assert "1 skipped run(s) left out" in captured.out
    assert "skipped every run of b: " in captured.err and "increase --distance" in captured.err
    data = json.loads(out.read_text())
    assert [r["clip"] for r in data["runs"]] == ["a", "c"]
    assert data["skipped"][0]["clip"] == "b" and data["skipped"][0]["runs"] == 1
    # nothing left to evaluate: an error
    assert cli.main(["eval", str(clips[1]), "--modes", "mtp", "--inits", "true"]) == 2
    assert "no run could be made" in capsys.readouterr().err
