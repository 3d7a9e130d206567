"""Weight search on stand-in reconstructors whose error is a known function of the weights."""

import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from recon import evaluate, tune
from recon.mtp.weights import Weights, load_weights
from recon.skeleton import JOINT_INDEX
from recon.tune import (TuneError, best_trial, iter_tune, make_cases, parameters_for,
                        tuned_weights_text, write_tuned_weights)
from tests.recon.test_evaluate import _generated_scene_parts

OPTIMUM = {"w_3d": 0.6, "w_z": 0.05, "velocity_gain": 0.9}


def _error_m(weights) -> float:
    """The stand-in's wrist error: zero at OPTIMUM, growing with the log distance from it."""
    d = sum((math.log(getattr(weights, k) / v)) ** 2 for k, v in OPTIMUM.items()
            if k != "velocity_gain")
    return 0.02 * math.sqrt(d + (weights.velocity_gain - OPTIMUM["velocity_gain"]) ** 2)


@pytest.fixture
def stand_in(monkeypatch):
    parts = _generated_scene_parts()
    seen = {"synth": [], "recon": 0}

    def synthesize(path, **kwargs):
        seen["synth"].append(kwargs)
        return parts

    def reconstruct(tracks, *, first_frame, focal_px, mode, weights, cancel=None, **kw):
        seen["recon"] += 1
        scale = focal_px / parts.camera.focal_px
        start = int(np.argmin(np.abs(parts.tracks.points[:, 0, 0] - tracks.points[0, 0, 0])))
        pred = parts.positions_camera[start:start + tracks.n_frames] * [1.0, 1.0, scale]
        pred[:, JOINT_INDEX["l_wrist"], 0] += _error_m(weights)
        return SimpleNamespace(positions_camera=pred, fits=[True] * tracks.n_frames)

    monkeypatch.setattr(evaluate, "_synthesize", synthesize)
    monkeypatch.setattr(evaluate, "first_frame_for", lambda init, scene, camera, height, prior="held-out": None)
    monkeypatch.setattr(evaluate, "_reconstruct", reconstruct)
    return seen


def test_cases_are_random_windows_under_random_cameras(stand_in):
    cases = make_cases(["a.bvh", "b.bvh"], cases_per_clip=2, window=10, seed=3)
    assert len(cases) == 4 and all(c.scene.tracks.n_frames == 10 for c in cases)
    azimuths = {kw["azimuth"] for kw in stand_in["synth"]}
    assert len(azimuths) == 4 and all(-60 <= a <= 60 for a in azimuths)
    assert all(c.conditions.recon_focal(500.0) != 500.0 for c in cases)
    again = make_cases(["a.bvh", "b.bvh"], cases_per_clip=2, window=10, seed=3)
    assert [c.scene.name for c in again] == [c.scene.name for c in cases]


def test_search_lowers_the_score_towards_the_known_optimum(stand_in):
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=12, seed=0)
    start = Weights().replace(w_3d=0.1, w_z=0.5, velocity_gain=0.3)
    trials = list(iter_tune(cases, start, mode="mtp+", trials=30, seed=1))
    assert len(trials) == 31 and trials[0].phase == "start" and trials[0].weights == start
    best = best_trial(trials)
    # The wrong focal leaves an error no weight removes: the score at the optimum.
    floor = tune.score_weights(cases, Weights().replace(**OPTIMUM), "mtp+")[0]
    assert best.score - floor < 0.5 * (trials[0].score - floor)
    assert _error_m(best.weights) < 0.5 * _error_m(start)
    assert [t.best_score for t in trials] == sorted([t.best_score for t in trials], reverse=True)
    assert {t.phase for t in trials[1:]} == {"random", "coordinate"}
    # Parameters outside the mode's list are never touched.
    assert best.weights.w_position == start.w_position


def test_score_charges_jitter_beyond_twenty_percent_of_the_truths(stand_in, monkeypatch):
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=12, seed=0)
    calm = Weights().replace(**OPTIMUM)
    score, mpjpe, flip, ratio = tune.score_weights(cases, calm, "mtp+")
    assert abs(ratio - 1.0) < tune.JITTER_TOLERANCE
    assert score == pytest.approx(mpjpe + tune.FLIP_PENALTY_MM * flip)
    real = evaluate._reconstruct

    def shaking(tracks, **kwargs):
        rec = real(tracks, **kwargs)
        wobble = 0.02 * (-1.0) ** np.arange(tracks.n_frames)[:, None, None]
        return SimpleNamespace(positions_camera=rec.positions_camera + wobble, fits=rec.fits)

    monkeypatch.setattr(evaluate, "_reconstruct", shaking)
    score, mpjpe, flip, ratio = tune.score_weights(cases, calm, "mtp+")
    expected = mpjpe + tune.FLIP_PENALTY_MM * flip + tune.JITTER_PENALTY_MM * (ratio - 1.2)
    assert ratio > 2.0 and score == pytest.approx(expected)


def test_the_paper_mode_leaves_the_mtp_plus_knobs_alone(stand_in):
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=8, seed=0)
    trials = list(iter_tune(cases, Weights(), mode="mtp", trials=6, seed=0))
    assert all(t.weights.velocity_gain == Weights().velocity_gain for t in trials)
    assert "velocity_gain" not in parameters_for("mtp")


def test_only_the_named_weights_are_searched(stand_in):
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=12, seed=0)
    start = Weights().replace(w_3d=0.1, w_z=0.5, velocity_gain=0.3)
    trials = list(iter_tune(cases, start, mode="mtp+", trials=12, seed=1, names=["w_3d"]))
    assert {t.weights.w_z for t in trials} == {0.5}
    assert {t.weights.velocity_gain for t in trials} == {0.3}
    assert len({t.weights.w_3d for t in trials}) > 3
    with pytest.raises(TuneError, match="velocity_gain.*mode mtp"):
        list(iter_tune(cases, start, mode="mtp", names=["w_3d", "velocity_gain"]))


def test_a_camera_the_walker_runs_into_is_drawn_again(stand_in, monkeypatch):
    from recon.synth import CameraInPathError, SynthError
    real = evaluate._synthesize
    calls = []

    def sometimes_too_near(path, **kwargs):
        calls.append(kwargs)
        if len(calls) == 1:
            raise CameraInPathError(f"{path}: at frame 7 the subject is behind or within 0.1 m "
                                    "of the camera; increase --distance")
        return real(path, **kwargs)

    monkeypatch.setattr(evaluate, "_synthesize", sometimes_too_near)
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=10, seed=3)
    assert len(cases) == 1 and len(calls) == 2 and calls[0] != calls[1]
    # Another error is not retried; a clip no camera can film gives up after CAMERA_DRAWS.
    for error, draws in ((SynthError("bad clip"), 1),
                         (CameraInPathError("behind or within 0.1 m"), tune.CAMERA_DRAWS)):
        calls.clear()
        message = str(error)

        def failing(path, error=error, **kwargs):
            calls.append(kwargs)
            raise error

        monkeypatch.setattr(evaluate, "_synthesize", failing)
        with pytest.raises(SynthError, match=message):
            make_cases(["a.bvh"], cases_per_clip=1, window=10, seed=3)
        assert len(calls) == draws


def test_a_camera_the_subject_walks_out_of_is_drawn_again(stand_in, monkeypatch):
    real = evaluate._synthesize
    calls = []

    def out_of_view_first(path, **kwargs):
        calls.append(kwargs)
        parts = real(path, **kwargs)
        if len(calls) > 1:
            return parts
        clean = parts.points_clean.copy()
        clean[:, :, 0] += np.linspace(0.0, 900.0, len(clean))[:, None]   # walks off the right
        return SimpleNamespace(**{**vars(parts), "points_clean": clean})

    monkeypatch.setattr(evaluate, "_synthesize", out_of_view_first)
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=20, seed=3)
    assert len(calls) == 2 and cases[0].scene.out_of_view() <= tune.MAX_OUT_OF_VIEW
    assert calls[0]["azimuth"] != calls[1]["azimuth"]


def test_cancel_stops_the_search(stand_in):
    cases = make_cases(["a.bvh"], cases_per_clip=1, window=8, seed=0)
    cancel = __import__("threading").Event()
    search = iter_tune(cases, Weights(), trials=10, cancel=cancel)
    next(search)
    cancel.set()
    assert list(search) == []


def test_no_cases_is_an_error():
    with pytest.raises(TuneError, match="clip"):
        list(iter_tune([], Weights()))
    with pytest.raises(TuneError, match="5 frames"):
        make_cases(["a.bvh"], window=2)


def test_tuned_file_reads_back_with_its_comment_block(tmp_path):
    weights = Weights().replace(w_3d=0.4321)
    path = tmp_path / "w.toml"
    write_tuned_weights(path, weights, {"command": 'monocap tune "x y"'},
                        ["command: monocap tune", "scores: start 40 mm; best 30 mm"])
    text = path.read_text()
    assert text.startswith("# command: monocap tune\n# scores: start 40 mm")
    assert load_weights(path) == weights
    assert tomllib.loads(text)["provenance"]["command"] == 'monocap tune "x y"'
    assert tuned_weights_text(weights, {}, []).startswith("schema_version = 1")


def test_cli_tune_writes_weights(stand_in, tmp_path, capsys):
    from app import cli
    clip = tmp_path / "a.bvh"
    clip.write_text("HIERARCHY\n")
    out = tmp_path / "tuned.toml"
    code = cli.main(["tune", str(clip), "-o", str(out), "--trials", "4", "--window", "10",
                     "--cases-per-clip", "1"])
    assert code == 0 and "best" in capsys.readouterr().out
    text = out.read_text()
    assert "# clips: a" in text and "[provenance]" in text
    assert isinstance(load_weights(out), Weights)
