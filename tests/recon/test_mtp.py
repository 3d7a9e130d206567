"""The MTP solver: DF terms, per-frame solve, modes, missing labels, cancellation."""

import threading

import numpy as np
import pytest

from recon.camera import Camera
from recon.mtp.deviation import FrameData, deviation_terms
from recon.mtp.sequence import InputError, iter_reconstruct
from recon.mtp.solve import ModeError
from recon.mtp.topology import LEVELS, ROOT_LEVEL
from recon.mtp.translate import TREND_GAIN, depth_trend, translate_pelvis
from recon.mtp.weights import (DEFAULT_WEIGHTS, Weights, WeightsError, load_weights,
                               save_weights)
from recon.skeleton import JOINT_INDEX

from .mtp_synthetic import make_clip, mpjpe_mm


def _run(clip, mode="mtp", points=None, confidence=None, **kw):
    pts = clip.points_2d if points is None else points
    conf = clip.confidence if confidence is None else confidence
    return [fit for _, fit in iter_reconstruct(
        pts, conf, camera=clip.camera, skeleton=clip.skeleton, first_root=clip.root[0],
        first_rotations=clip.rotations[0], mode=mode, **kw)]


def test_weights_round_trip_and_errors(tmp_path):
    w = Weights(w_3d=0.7, velocity_gain=0.25)
    save_weights(tmp_path / "w.toml", w, {"command": 'monocap tune "x"'})
    assert load_weights(tmp_path / "w.toml") == w
    (tmp_path / "bad.toml").write_text("schema_version = 1\n[weights]\nw_foo = 1.0\n")
    with pytest.raises(WeightsError, match="w_foo"):
        load_weights(tmp_path / "bad.toml")
    (tmp_path / "old.toml").write_text("schema_version = 99\n[weights]\n")
    with pytest.raises(WeightsError, match="schema_version"):
        load_weights(tmp_path / "old.toml")
    with pytest.raises(WeightsError, match="w_z"):
        Weights(w_z=-1.0)
    assert isinstance(DEFAULT_WEIGHTS, Weights)


def test_levels_cover_every_movable_joint_once_root_first():
    joints = [int(j) for level in (ROOT_LEVEL,) + LEVELS for j in level.joints]
    assert joints[0] == 0 and len(joints) == len(set(joints)) == 12
    shoulder = LEVELS[2]
    row = list(shoulder.joints).index(JOINT_INDEX["l_shoulder"])
    assert JOINT_INDEX["l_wrist"] in shoulder.point_joint[row][shoulder.is_paper_leaf[row]]


def test_deviation_terms_by_hand():
    cam = Camera.default()
    labels = np.full((17, 2), np.nan)
    visible = np.zeros(17, bool)
    labels[[0, 1]] = [[cam.cx, cam.cy], [cam.cx, cam.cy - 100.0]]
    visible[[0, 1]] = True
    data = FrameData(labels, visible, cam.focal_px, cam.cx, cam.cy, np.array([0, 0, 2.0]), None)
    # The waist point projected 100 px to the right instead of 100 px up: a right angle.
    waist = np.array([100.0 * 2.0 / cam.focal_px, 0.0, 2.0])
    points = np.zeros((1, 1, 6, 3))
    points[0, 0, :] = waist
    terms = deviation_terms(points, np.array([[0.0, 0.0, 2.0]]), ROOT_LEVEL, data)
    assert terms["orientation"][0, 0, 0] == pytest.approx(np.pi / 2 * 100.0)
    assert terms["position"][0, 0, 0] == pytest.approx(np.hypot(100, 100))
    assert terms["length"][0, 0, 0] == pytest.approx(0.0, abs=1e-9)


def test_translation_finds_depth_and_trend():
    clip = make_clip(3, seed=2)
    cam = clip.camera
    data = FrameData(clip.points_2d[1], np.ones(17, bool), cam.focal_px, cam.cx, cam.cy,
                     clip.root[0], None)
    posture = clip.positions[1] - clip.root[1]
    root, df = translate_pelvis(data, posture, clip.root[0] * [1, 1, 1.04], [], 0.0, False)
    assert np.allclose(root, clip.root[1], atol=2e-3) and df < 1.0
    assert depth_trend([1.0, 1.1, 1.2]) is None
    assert depth_trend([1.0, 1.1, 1.2, 1.3]) == pytest.approx(1.3 + 0.1 * TREND_GAIN)


@pytest.mark.parametrize("mode", ["independent", "mtp", "mtp+"])
def test_noise_free_reconstruction_stays_close(mode):
    clip = make_clip(30, seed=3, amplitude_deg=15)
    fits = _run(clip, mode)
    pos = np.array([f.positions for f in fits])
    assert len(fits) == 30 and all(fits)
    assert np.nanmean([f.residual_px for f in fits]) < 1.5
    assert mpjpe_mm(pos, clip.positions) < 60
    assert set(fits[5].terms) >= {"orientation", "position", "length", "predictor_3d",
                                  "predictor_z", "leaf", "translation", "total"}


def test_predictors_steady_the_motion_on_noise():
    clip = make_clip(40, seed=4, noise_px=1.0)
    acc = {m: np.abs(np.diff(np.array([f.positions for f in _run(clip, m)]), 2, axis=0)).mean()
           for m in ("independent", "mtp")}
    assert acc["mtp"] < 0.7 * acc["independent"]


def test_missing_labels_drop_terms_and_follow_trend():
    clip = make_clip(20, seed=5, amplitude_deg=10)
    pts, conf = clip.points_2d.copy(), clip.confidence.copy()
    wrist = JOINT_INDEX["l_wrist"]
    pts[8:12, wrist], conf[8:12, wrist] = np.nan, 0.0
    fits = _run(clip, "mtp+", pts, conf)
    assert all(fits)
    assert np.isnan(fits[9].residual_px[wrist]) and fits[9].terms["position"][JOINT_INDEX["l_elbow"]] == 0
    err = np.linalg.norm(fits[9].positions[wrist] - clip.positions[9, wrist])
    assert err < 0.25   # four frames without the label, following the trend


def test_frame_without_labels_is_falsy_not_an_exception():
    clip = make_clip(6, seed=6)
    pts, conf = clip.points_2d.copy(), clip.confidence.copy()
    pts[3], conf[3] = np.nan, 0.0
    fits = _run(clip, "mtp", pts, conf)
    assert not fits[3] and "labels" in fits[3].message
    assert fits[4] and np.all(np.isfinite(fits[3].positions))


def test_cancel_stops_the_generator():
    clip = make_clip(10, seed=7)
    cancel = threading.Event()
    seen = []
    for k, _ in iter_reconstruct(clip.points_2d, clip.confidence, camera=clip.camera,
                                 skeleton=clip.skeleton, first_root=clip.root[0],
                                 first_rotations=clip.rotations[0], cancel=cancel):
        seen.append(k)
        if k == 2:
            cancel.set()
    assert seen == [0, 1, 2]


def test_bad_inputs_are_named():
    clip = make_clip(3, seed=8)
    with pytest.raises(InputError, match="points_2d"):
        _run(clip, points=clip.points_2d[:, :16])
    with pytest.raises(ModeError, match="mtp"):
        _run(clip, mode="paper")
