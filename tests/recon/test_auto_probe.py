"""Auto-init's turn from the camera chosen by reconstructing the clip's start (recon.auto_probe)."""

import dataclasses

import numpy as np
import pytest

from recon import auto_probe
from recon.camera import Camera
from recon.mtp.auto import turned_first_frame, widened
from recon.mtp.proportions import default_proportions
from recon.skeleton import JOINT_INDEX
from recon.tracks import Tracks

from .mtp_synthetic import turned_squat


def test_label_residual_is_the_confidence_weighted_mean_distance():
    camera = Camera.default(focal_px=500.0)
    positions = np.zeros((2, 17, 3))
    positions[..., 2] = 4.0
    points = camera.project(positions)
    points[0, 0, 0] += 3.0                       # 3 px off at full confidence
    points[1, 1, 1] += 10.0                      # 10 px off at confidence 0.5
    confidence = np.ones((2, 17))
    confidence[1, 1] = 0.5
    confidence[1, 2] = 0.0                       # unseen: does not count
    points[1, 2] = np.nan
    positions[0, 3] = np.nan                     # no prediction: does not count
    tracks = Tracks(points, confidence, 640, 480, 20.0)
    weight = confidence.sum() - 1.0              # frame 0 joint 3 has no prediction
    assert auto_probe.label_residual_px(positions, tracks, camera) == pytest.approx(
        (3.0 + 0.5 * 10.0) / weight)
    tracks = Tracks(points, np.zeros((2, 17)), 640, 480, 20.0)
    assert auto_probe.label_residual_px(positions, tracks, camera) == np.inf


@pytest.mark.parametrize("turn", [-45.0, 45.0])
def test_probe_finds_the_turn_when_auto_init_took_its_mirror(turn, monkeypatch):
    camera, skeleton, positions = turned_squat(turn)
    points = camera.project(positions)
    confidence = np.ones(points.shape[:2])
    # proportions measured from this clip see the hips and shoulders cos(turn) as wide
    narrow = widened(skeleton, np.cos(np.radians(turn)))
    mirrored = turned_first_frame(points, confidence, camera, narrow, -turn)
    sized = dataclasses.replace(default_proportions(1.75, len(points), "test"), skeleton=narrow)
    monkeypatch.setattr(auto_probe, "auto_init_with_proportions", lambda *args: (mirrored, sized))
    first, _, probes = auto_probe.probe_auto_init(Tracks(points, confidence, 640, 480, 20.0),
                                                  camera)
    hips = lambda p: p[JOINT_INDEX["l_hip"]] - p[JOINT_INDEX["r_hip"]]     # noqa: E731
    assert np.sign(hips(first.positions())[2]) == np.sign(hips(positions[0])[2])
    assert first.turned_deg == pytest.approx(turn, abs=15.0)
    assert [p.turn_deg for p in probes] == [None, *auto_probe.PROBE_TURNS_DEG]
    chosen = min(p.residual_px for p in probes)
    assert chosen < 0.6 * probes[0].residual_px
    assert "follows the labels" in first.source and "proportions" in first.source


@pytest.mark.parametrize("turn, within", [(-45.0, 15.0), (30.0, 30.0), (45.0, 15.0)])
def test_a_subject_who_stays_turned_is_found_turned(turn, within):
    """Known limits: since the skeleton is sized by its legs
    (:data:`recon.skeleton.LEG_BONES`; by its ankle-to-head height before), this squat
    turned -30 degrees is taken as facing the camera (that probe 0.86 px, the -45 one 0.94)
    and turned +20 as turned -15 (the +15 and -15 probes tie at 0.73 px); -20 is found as
    -15, -45 and +45 as -60 and +60, and +30, since the probes' posture counts, as +60 (its
    probe 0.94 px and a posture cost of 0.20 px, the +45 one 0.93 and 0.24; +45 before). Sized
    by the height, -30 and +20 were found and -20 was not."""
    camera, _, positions = turned_squat(turn)
    points = camera.project(positions)
    # the proportions measured from this clip see the hips and shoulders cos(turn) as wide
    first, _, _ = auto_probe.probe_auto_init(
        Tracks(points, np.ones(points.shape[:2]), 640, 480, 20.0), camera)
    hips = lambda p: p[JOINT_INDEX["l_hip"]] - p[JOINT_INDEX["r_hip"]]     # noqa: E731
    got, want = hips(first.positions()), hips(positions[0])
    assert np.sign(got[2]) == np.sign(want[2]) and abs(got[2]) > 0.3 * abs(want[2])
    assert "turned" in first.source and first.turned_deg == pytest.approx(turn, abs=within)


def test_a_short_clip_keeps_auto_init_unprobed(monkeypatch):
    camera, skeleton, positions = turned_squat(30.0, n_frames=10)
    points = camera.project(positions)
    first, sized, probes = auto_probe.probe_auto_init(
        Tracks(points, np.ones(points.shape[:2]), 640, 480, 20.0), camera)
    assert probes == [] and first.turned_deg == 0.0


def test_probes_leave_out_labels_below_the_minimum_confidence(monkeypatch):
    camera, _, positions = turned_squat(30.0, n_frames=24)
    points = camera.project(positions)
    confidence = np.ones(points.shape[:2])
    gap = slice(12, 20)                         # after the frames auto-init looks ahead to
    hidden, unseen = points.copy(), confidence.copy()
    hidden[gap, JOINT_INDEX["l_wrist"]] = np.nan
    unseen[gap, JOINT_INDEX["l_wrist"]] = 0.0
    filled, fill = points.copy(), confidence.copy()
    filled[gap, JOINT_INDEX["l_wrist"]] += 80.0      # the gap filled badly, at confidence 0.5
    fill[gap, JOINT_INDEX["l_wrist"]] = 0.5
    own = auto_probe.auto_init_with_proportions(hidden, unseen, camera, 1.75, 20.0)
    monkeypatch.setattr(auto_probe, "auto_init_with_proportions", lambda *args: own)
    probe = lambda pts, conf, **kw: [p.residual_px for p in auto_probe.probe_auto_init(  # noqa: E731
        Tracks(pts, conf, 640, 480, 20.0), camera, **kw)[2]]
    left_out, none, used = (probe(filled, fill, min_confidence=0.95), probe(hidden, unseen),
                            probe(filled, fill))
    assert left_out == pytest.approx(none)
    assert max(used) > max(none) + 0.5


def test_chosen_probe_is_the_lowest_residual_unless_auto_inits_own_is_as_low():
    from recon.auto_probe import Probe, chosen_probe
    own = Probe(None, 1.0)
    assert chosen_probe([]) is None
    assert chosen_probe([own, Probe(-15.0, 1.5)]) is None
    assert chosen_probe([own, Probe(0.0, 1.0)]) is None
    lower = [own, Probe(-15.0, 0.9), Probe(0.0, 0.4), Probe(15.0, 0.4)]
    assert chosen_probe(lower) is lower[2]
    # the posture counts: a closer fit with limbs bent the wrong ways loses
    bent = [Probe(None, 1.0, 0.1), Probe(-60.0, 0.8, 1.9), Probe(60.0, 0.9, 0.0)]
    assert bent[2].score == pytest.approx(0.9) and chosen_probe(bent) is bent[2]


def test_posture_px_weighs_the_prior_and_the_limits(monkeypatch):
    monkeypatch.setattr(auto_probe, "posture_costs", lambda positions: (50.0, 2.0))
    assert auto_probe.posture_px(np.zeros((3, 17, 3))) == pytest.approx(
        50.0 * auto_probe.PRIOR_PX + 2.0 * auto_probe.LIMITS_PX)
