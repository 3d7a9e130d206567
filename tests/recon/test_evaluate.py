"""Evaluation plumbing: which camera the reconstructor gets, what is scored, the tables.

The synthesizer and the reconstructor are replaced by small stand-ins defined here,
so that every number the evaluation prints can be predicted exactly.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from recon import evaluate
from recon.camera import Camera, look_at
from recon.evaluate import (EvalConditions, EvaluationError, Scene, format_table, iter_evaluate,
                            mean_rows, results_to_json, run_once, target_misses)
from recon.kinematics import forward_kinematics
from recon.metrics import mpjpe
from recon.skeleton import JOINT_INDEX, default_skeleton
from recon.tracks import Tracks

FRAMES = 24


def _generated_scene_parts(seed: int = 0):
    """A walking-like generated motion seen by a camera 4 m away, 30 degrees to the side."""
    rng = np.random.default_rng(seed)
    t = np.arange(FRAMES) / 20.0
    rot = np.zeros((FRAMES, 17, 3))
    for name, phase in (("l_hip", 0.0), ("r_hip", np.pi), ("l_shoulder", np.pi), ("r_shoulder", 0.0)):
        rot[:, JOINT_INDEX[name], 0] = 0.5 * np.sin(2 * np.pi * t + phase)
    rot[:, JOINT_INDEX["l_knee"], 0] = 0.4 + 0.3 * np.sin(2 * np.pi * t)
    root = np.stack([0.3 * t, 0.98 + 0.01 * np.sin(4 * np.pi * t), 0.5 * t], axis=1)
    world = forward_kinematics(default_skeleton(1.75), root, rot)
    camera = Camera(focal_px=554.3, camera_from_world=look_at([0, 1, 0], 4.0, 30.0, 5.0))
    truth = camera.camera_points_from_world(world)
    clean = camera.project(truth)
    noisy = clean + rng.normal(scale=1.0, size=clean.shape)
    tracks = Tracks(noisy, np.ones((FRAMES, 17)), 640, 480, 20.0)
    return SimpleNamespace(tracks=tracks, points_clean=clean, positions_camera=truth, camera=camera)


class StandIns:
    """Records what the evaluation hands the reconstructor; answers with a known error."""

    def __init__(self, monkeypatch, error_m: float = 0.0):
        self.calls = []
        self.synth_kwargs = None
        self.parts = _generated_scene_parts()
        self.error_m = error_m
        monkeypatch.setattr(evaluate, "_synthesize", self.synthesize)
        monkeypatch.setattr(evaluate, "first_frame_for", self.first_frame)
        monkeypatch.setattr(evaluate, "_reconstruct", self.reconstruct)

    def synthesize(self, path, **kwargs):
        self.synth_kwargs = kwargs
        return self.parts

    def first_frame(self, init, scene, camera, height, prior="held-out"):
        return (init, camera, height)

    def reconstruct(self, tracks, *, first_frame, focal_px, mode, cancel=None, **kwargs):
        self.calls.append(dict(first_frame=first_frame, focal_px=focal_px, mode=mode, **kwargs))
        # A reconstructor that gets the truth but for a depth scale from the focal
        # it was told (what a wrong focal does) and a constant offset of one wrist.
        scale = focal_px / self.parts.camera.focal_px
        pred = self.parts.positions_camera * [1.0, 1.0, scale]
        pred[:, JOINT_INDEX["l_wrist"], 0] += self.error_m
        fits = [True] * (FRAMES - 1) + [False]
        return SimpleNamespace(positions_camera=pred, fits=fits)


def test_the_reconstructor_gets_the_wrong_focal_and_never_the_true_pose(monkeypatch):
    stand = StandIns(monkeypatch)
    conditions = EvalConditions(modes=("mtp",), inits=("true", "auto"), focal_error=0.2)
    results = list(iter_evaluate(["walk.bvh"], conditions))
    assert [(r.mode, r.init) for r in results] == [("mtp", "true"), ("mtp", "auto")]
    for call in stand.calls:
        assert call["focal_px"] == pytest.approx(1.2 * 554.3)
        init, camera, height = call["first_frame"]
        assert np.array_equal(camera.camera_from_world, np.eye(4))
        assert camera.focal_px == pytest.approx(1.2 * 554.3) and height is None
    assert [c["first_frame"][0] for c in stand.calls] == ["true", "auto"]
    assert stand.synth_kwargs == {"fps": 20.0, "noise_px": 1.0, "drop_rate": 0.0, "seed": 0}


def test_residual_is_against_the_noise_free_projection(monkeypatch):
    StandIns(monkeypatch)
    # The stand-in's depth scaling is exactly undone by projecting with the told focal.
    result = list(iter_evaluate(["walk.bvh"], EvalConditions(modes=("mtp",), inits=("true",))))[0]
    assert result.metrics["residual_2d_max_px"] == pytest.approx(0.0, abs=1e-9)
    assert result.failed_frames == 1 and result.clip == "walk"


def test_metrics_measure_the_reconstruction_error(monkeypatch):
    stand = StandIns(monkeypatch, error_m=0.1)
    cond = EvalConditions(modes=("independent",), inits=("true",), recon_focal_px=554.3)
    result = list(iter_evaluate(["walk.bvh"], cond))[0]
    pred = stand.parts.positions_camera.copy()
    pred[:, JOINT_INDEX["l_wrist"], 0] += 0.1
    assert result.metrics["mpjpe_mm"] == pytest.approx(mpjpe(pred, stand.parts.positions_camera))
    # Kabsch minimises squares: the RMS error cannot exceed the unaligned one.
    assert 0.0 < result.metrics["mpjpe_mm"] <= 100.0 / np.sqrt(17)
    # The offset shows in the image: 0.1 m at the wrist's depth, through the focal.
    z = stand.parts.positions_camera[:, JOINT_INDEX["l_wrist"], 2]
    assert result.metrics["residual_2d_max_px"] == pytest.approx((554.3 * 0.1 / z).max())


def test_weights_and_filter_settings_reach_the_reconstructor(monkeypatch):
    stand = StandIns(monkeypatch)
    cond = EvalConditions(modes=("mtp+",), inits=("auto",), filter_passes=3, cutoff_hz=4.0)
    scene = evaluate.scene_from_bvh("x.bvh", cond)
    run_once(scene, "mtp+", "auto", cond, weights="W")
    assert stand.calls[0] | {"first_frame": None} == {
        "first_frame": None, "focal_px": pytest.approx(1.2 * 554.3), "mode": "mtp+",
        "weights": "W", "filter_passes": 3, "cutoff_hz": 4.0}


def test_cancel_stops_before_the_next_run(monkeypatch):
    stand = StandIns(monkeypatch)
    cancel = __import__("threading").Event()
    runs = iter_evaluate(["a.bvh", "b.bvh"], EvalConditions(), cancel=cancel)
    next(runs)
    cancel.set()
    assert list(runs) == [] and len(stand.calls) == 1


def test_scene_window_slices_every_array():
    parts = _generated_scene_parts()
    scene = Scene("walk", parts.tracks, parts.points_clean, parts.positions_camera, parts.camera)
    part = scene.window(5, 15)
    assert part.tracks.n_frames == 10 and part.positions_truth.shape == (10, 17, 3)
    assert np.array_equal(part.points_clean, parts.points_clean[5:15])
    assert part.name == "walk[5:15]"


def test_mean_rows_tables_and_json(monkeypatch):
    StandIns(monkeypatch, error_m=0.05)
    cond = EvalConditions(modes=("independent", "mtp"), inits=("true",))
    results = list(iter_evaluate(["a.bvh", "b.bvh"], cond))
    means = mean_rows(results)
    assert [(r.mode, r.init) for r in means] == [("independent", "true"), ("mtp", "true")]
    assert means[0].metrics["mpjpe_mm"] == pytest.approx(
        np.mean([r.metrics["mpjpe_mm"] for r in results if r.mode == "independent"]))
    assert means[0].metrics["residual_2d_max_px"] == max(
        r.metrics["residual_2d_max_px"] for r in results if r.mode == "independent")
    assert means[0].metrics["frames"] == 2 * FRAMES
    table = format_table("mean", means, show_targets=True)
    assert "MPJPE mm" in table and table.count("\n") == 3
    data = results_to_json(results, cond, ["a.bvh", "b.bvh"], "monocap eval a.bvh b.bvh")
    assert len(data["runs"]) == 4 and len(data["mean"]) == 2
    assert data["conditions"]["modes"] == ["independent", "mtp"]


def test_targets_are_judged_per_init():
    ok = {"residual_2d_mean_px": 0.3, "residual_2d_max_px": 2.0, "mpjpe_mm": 40.0,
          "pa_mpjpe_mm": 15.0, "flip_rate": 0.0, "jitter_ratio": 1.1}
    row = evaluate.RunResult("c", "mtp", "true", ok, 1.0)
    assert target_misses(row) == ["mpjpe_mm"]
    assert target_misses(evaluate.RunResult("c", "mtp", "auto", ok, 1.0)) == []
    assert target_misses(evaluate.RunResult("c", "mtp", "true", ok | {"jitter_ratio": 0.7},
                                            1.0)) == ["mpjpe_mm", "jitter_ratio"]


def test_unknown_modes_are_rejected_with_the_choices():
    with pytest.raises(EvaluationError, match="independent, mtp, mtp\\+"):
        EvalConditions(modes=("paper",))


SHARED = __import__("pathlib").Path(__file__).resolve().parents[3] / "shared" / "mocap"
WALK = SHARED / "cmu_cgspeed_mb" / "02_01_walk.bvh"


def test_real_synth_and_reconstructor_plug_in():
    from recon.reconstruct import reconstruct
    from recon.synth import synthesize
    cond = EvalConditions(modes=("mtp",), inits=("true",), noise_px=1.0, seed=2)
    scene = evaluate.scene_from_bvh(WALK, cond).window(0, 10)
    result = run_once(scene, "mtp", "true", cond)
    # The same run by hand: the truth is synth's, the focal is 20 % off, no camera pose.
    truth = synthesize(WALK, fps=20.0, noise_px=1.0, seed=2)
    assert np.array_equal(scene.positions_truth, truth.positions_camera[:10])
    camera = Camera.default(640, 480, focal_px=1.2 * truth.camera.focal_px)
    first = evaluate.first_frame_for("true", scene, camera, 1.75)
    rec = reconstruct(scene.tracks, first_frame=first, focal_px=camera.focal_px, mode="mtp")
    assert rec.report["focal_px"] == pytest.approx(1.2 * truth.camera.focal_px)
    assert result.metrics["mpjpe_mm"] == pytest.approx(
        mpjpe(rec.positions_camera, truth.positions_camera[:10]))
    assert result.failed_frames == sum(not f for f in rec.fits)


def test_auto_init_is_sized_from_the_track_at_the_given_or_the_true_height(monkeypatch):
    from recon import auto_probe
    asked = []
    monkeypatch.setattr(auto_probe, "probe_auto_init",
                        lambda tracks, camera, height: asked.append(height) or ("ff", None, []))
    parts = _generated_scene_parts()
    truth = default_skeleton(1.62)
    scene = Scene("s", parts.tracks, parts.points_clean, parts.positions_camera, parts.camera,
                  truth)
    camera = Camera.default(640, 480)
    assert evaluate.first_frame_for("auto", scene, camera, 1.75) == "ff"
    assert evaluate.first_frame_for("auto", scene.window(0, 5), camera, 0.0) == "ff"
    assert asked == [1.75, pytest.approx(1.62)]
    no_truth = Scene("s", parts.tracks, parts.points_clean, parts.positions_camera, parts.camera)
    with pytest.raises(EvaluationError, match="truth's height"):
        evaluate.first_frame_for("auto", no_truth, camera, 0.0)
    with pytest.raises(EvaluationError, match="0 for the truth's"):
        EvalConditions(height=0.3)


def test_a_clip_the_conditions_cannot_evaluate_is_skipped_when_asked(monkeypatch):
    from recon.mtp.init import FirstFrameError
    from recon.synth import CameraInPathError
    stand = StandIns(monkeypatch)

    def synthesize(path, **kwargs):
        if path == "behind.bvh":
            raise CameraInPathError("behind.bvh: at frame 7 the subject is behind the camera")
        return stand.parts

    def first_frame(init, scene, camera, height, prior="held-out"):
        if init == "auto" and scene.name == "hidden":
            raise FirstFrameError("auto-init needs the pelvis and at least 8 labels")
        return (init, camera, height)

    monkeypatch.setattr(evaluate, "_synthesize", synthesize)
    monkeypatch.setattr(evaluate, "first_frame_for", first_frame)
    cond = EvalConditions(modes=("independent", "mtp"), inits=("true", "auto"))
    skipped = []
    runs = list(iter_evaluate(["a.bvh", "behind.bvh", "hidden.bvh"], cond, skipped=skipped))
    assert [(r.clip, r.init) for r in runs] == (
        [("a", i) for i in ("true", "auto")] * 2 + [("hidden", "true")] * 2)
    assert [(k.clip, k.init, k.runs) for k in skipped] == [("behind", "all", 4),
                                                          ("hidden", "auto", 2)]
    assert "behind the camera" in skipped[0].reason and "pelvis" in skipped[1].reason
    # without the list the evaluation stops there, as before
    with pytest.raises(CameraInPathError):
        list(iter_evaluate(["a.bvh", "behind.bvh"], cond))
