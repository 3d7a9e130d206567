"""The high-level reconstruct(): filter passes, report, Y-up motion, cancellation."""

import json
import threading

import numpy as np
import pytest

from recon.mtp.init import first_frame_from_3d
from recon.reconstruct import ReconstructionCancelled, reconstruct
from recon.skeleton import JOINT_INDEX
from recon.tracks import Tracks

from .mtp_synthetic import make_clip, mpjpe_mm


@pytest.fixture(scope="module")
def scene():
    clip = make_clip(40, seed=11, noise_px=1.0)
    tracks = Tracks(clip.points_2d, clip.confidence, 640, 480, clip.fps)
    first = first_frame_from_3d(clip.positions[0], clip.points_2d[0], clip.camera)
    return clip, tracks, first


def test_reconstruct_filters_and_reports(scene):
    clip, tracks, first = scene
    calls = []
    rec = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+",
                      filter_passes=1, progress=lambda k, n: calls.append((k, n)))
    raw = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp",
                      filter_passes=0)
    filtered = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp",
                           filter_passes=1)
    jerk = lambda p: np.abs(np.diff(p, 2, axis=0)).mean()
    assert jerk(filtered.positions_camera) < jerk(raw.positions_camera)
    assert jerk(rec.positions_camera) < jerk(raw.positions_camera)
    assert mpjpe_mm(rec.positions_camera, clip.positions) < 90
    # the solve, the filter pass and the whole-clip refinement: 40 steps each, in order
    assert calls[-1] == (119, 120)
    steps = [k for k, _ in calls]
    assert steps == sorted(steps) and max(steps) == 119 and min(steps[80:]) >= 79
    report = json.loads(json.dumps(rec.report))
    assert report["mode"] == "mtp+" and len(report["frames"]) == 40
    assert set(report["frames"][3]["df"]["l_shoulder"]) >= {"leaf", "position", "total"}
    assert report["summary"]["residual_mean_px"] < 3


def test_the_report_lists_the_frames_whose_torso_the_walk_turned(scene, monkeypatch):
    import recon.reconstruct as rc
    clip, tracks, first = scene
    seen = {}

    def turn_some(start, points, confidence, camera, fps, *, hold_first=True, skeleton=None):
        seen["hold_first"], seen["skeleton"] = hold_first, skeleton
        turned = np.zeros(len(start), dtype=bool)
        turned[[3, 4, 5, 20]] = True
        return start, turned

    monkeypatch.setattr(rc, "choose_facing", turn_some)
    rec = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+",
                      filter_passes=0)
    report = json.loads(json.dumps(rec.report))
    assert report["summary"]["torso_turned_frames"] == 4
    assert report["torso_turned"] == [{"first": 3, "last": 5}, {"first": 20, "last": 20}]
    assert seen["hold_first"] is True          # a first frame given: its turn is kept
    assert seen["skeleton"] is first.skeleton  # the limbs' costs are of the subject's bones
    plain = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp",
                        filter_passes=0)
    assert plain.report["summary"]["torso_turned_frames"] == 0
    assert plain.report["torso_turned"] == []


def test_motion_stands_upright_on_the_floor(scene):
    clip, tracks, first = scene
    rec = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, filter_passes=0)
    pos = rec.motion.positions()
    head, pelvis = pos[:, JOINT_INDEX["head"]], pos[:, 0]
    assert np.all(head[:, 1] > pelvis[:, 1] + 0.4)
    ankles = pos[:, [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]], 1].min(axis=1)
    assert 0.0 < np.median(ankles) < 0.2
    # Facing the camera: the subject's left (+X) is on the image's right, and the camera at +Z.
    assert np.all(pos[:, JOINT_INDEX["l_shoulder"], 0] > pos[:, JOINT_INDEX["r_shoulder"], 0])


def test_cancel_raises(scene):
    clip, tracks, first = scene
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(ReconstructionCancelled):
        reconstruct(tracks, first_frame=first, cancel=cancel)


def test_cancel_stops_the_whole_clip_refinement(scene):
    clip, tracks, first = scene
    cancel = threading.Event()
    seen = []

    def progress(k, n):
        seen.append(k)
        if k >= 80:          # the refinement has begun: the solve and filter pass are done
            cancel.set()

    with pytest.raises(ReconstructionCancelled):
        reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+",
                    filter_passes=1, cancel=cancel, progress=progress)
    assert max(seen) < 119


def test_min_confidence_leaves_a_wrong_gap_fill_to_the_trend(scene):
    clip, tracks, first = scene
    wrist = JOINT_INDEX["l_wrist"]
    points, conf = tracks.points.copy(), tracks.confidence.copy()
    # a fill 40 px off for frames 15-22, at a fill's confidence
    points[15:23, wrist] += [40.0, -10.0]
    conf[15:23, wrist] = 0.6
    filled = Tracks(points, conf, 640, 480, clip.fps)
    dropped = filled.without_below(0.95)
    assert np.isnan(dropped.points[15:23, wrist]).all() and not dropped.confidence[15:23, wrist].any()
    assert np.array_equal(dropped.confidence[:15], filled.confidence[:15])
    assert filled.without_below(0.0) is filled
    err = {}
    for mc in (0.0, 0.95):
        rec = reconstruct(filled, first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+",
                          min_confidence=mc)
        assert rec.report["min_confidence"] == mc
        err[mc] = np.linalg.norm(rec.positions_camera[15:23, wrist]
                                 - clip.positions[15:23, wrist], axis=-1).mean()
    assert err[0.95] < 0.6 * err[0.0]


@pytest.mark.parametrize("mode", ["independent", "mtp", "mtp+"])
def test_an_operators_first_frame_is_frame_0_of_the_output(scene, mode):
    import dataclasses
    clip, tracks, first = scene
    rec = reconstruct(tracks, first_frame=first, focal_px=clip.camera.focal_px, mode=mode)
    assert np.allclose(rec.positions_camera[0], first.positions(), atol=1e-9)
    assert np.allclose(rec.fits[0].rotations, first.rotations, atol=1e-12)
    assert np.isfinite(rec.fits[0].residual_px).any()       # still scored against its labels
    # auto-init's frame 0 is a guess from the labels: the passes may move it
    guessed = dataclasses.replace(first, solved_from_labels=True)
    moved = reconstruct(tracks, first_frame=guessed, focal_px=clip.camera.focal_px, mode=mode)
    assert np.abs(moved.positions_camera[0] - first.positions()).max() > 1e-4


def test_a_clip_that_misses_its_labels_is_refined_again_from_nearer(monkeypatch):
    from types import SimpleNamespace
    import recon.reconstruct as rc
    calls = []
    residual = {1.0: 3.0, 0.95: 2.0, 0.9: 1.8, 0.85: 0.5}

    def refine_clip(fits, tracks, camera, first, weights, still, cancel, progress, done,
                    total, passes, nearer=1.0):
        calls.append((nearer, progress))
        fit = SimpleNamespace(residual_px=np.full(17, residual[nearer]))
        return [fit], f"turned {nearer}", f"twisted {nearer}"

    monkeypatch.setattr(rc, "_refine_clip", refine_clip)
    args = ([], None, None, None, None, None, None, "progress", 0, 0, 2)
    fits, turned, twisted, nearer = rc._refine_clip_nearer(*args)
    # 2.0 is under 0.8 x 3.0, 1.8 not under 0.8 x 2.0: the steps stop there, at 0.95
    assert nearer == 0.95 and turned == "turned 0.95" and fits[0].residual_px[0] == 2.0
    assert calls == [(1.0, "progress"), (0.95, None), (0.9, None)]   # the retries silent
    calls.clear()
    residual[1.0] = rc.NEARER_RESIDUAL_PX              # on its labels: no retry at all
    assert rc._refine_clip_nearer(*args)[3] == 1.0 and calls == [(1.0, "progress")]
    calls.clear()
    residual.update({1.0: 1.6, 0.95: 1.55})             # nearer hardly better: kept as it was
    assert rc._refine_clip_nearer(*args)[3] == 1.0 and len(calls) == 2


def test_a_body_started_too_far_is_brought_back_to_its_labels(scene, monkeypatch):
    import recon.reconstruct as rc
    clip, tracks, first = scene
    scales = rc.moved_in_depth
    # depth scales that put the body 30 % too far (seen from above and the side: 2-10 %)
    monkeypatch.setattr(rc, "moved_in_depth", lambda *a, **k: 1.3 * scales(*a, **k))
    kw = dict(first_frame=first, focal_px=clip.camera.focal_px, mode="mtp+", filter_passes=1)
    far = reconstruct(tracks, retry_nearer=False, **kw)
    rec = reconstruct(tracks, **kw)
    assert far.report["summary"]["residual_mean_px"] > rc.NEARER_RESIDUAL_PX
    assert rec.report["refined_nearer"] < 1.0 and far.report["refined_nearer"] == 1.0
    residual = lambda r: r.report["summary"]["residual_mean_px"]
    assert residual(rec) < rc.NEARER_GAIN * residual(far)
    assert mpjpe_mm(rec.positions_camera, clip.positions) < mpjpe_mm(far.positions_camera,
                                                                     clip.positions)
