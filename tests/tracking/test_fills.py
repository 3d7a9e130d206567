"""Gap fills by the skeleton: long gaps carried by a tracked parent or torso, confidence by drift."""

import numpy as np
import pytest

from tracking.fills import (FILL_CONFIDENCE, MIN_CONFIDENCE, fill_confidence, fill_tracks,
                            iter_fills)
from tracking.gaps import fill_gaps


def arm(n_frames=80, seed=0):
    """Return (F, 2, 2): a parent walking on a curve and a child turning slowly round it."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames, dtype=float)
    parent = np.stack([100 + 4 * t + 15 * np.sin(t / 6), 200 + 10 * np.cos(t / 5)], axis=1)
    child = parent + np.stack([40 * np.cos(t / 40), 40 * np.sin(t / 40)], axis=1)
    return np.stack([parent, child], axis=1) + rng.normal(0, 0.1, (n_frames, 2, 2))


def rigid_body(n_frames=80):
    """Return (F, 4, 2): four points of a body that shifts and turns."""
    t = np.arange(n_frames, dtype=float)
    angle = 0.02 * t + 0.1 * np.sin(t / 9)
    shift = np.stack([200 + 3 * t, 240 + 15 * np.sin(t / 7)], axis=1)
    body = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 60.0], [40.0, 60.0]])
    turn = np.stack([np.stack([np.cos(angle), -np.sin(angle)], -1),
                     np.stack([np.sin(angle), np.cos(angle)], -1)], axis=1)
    return np.einsum("fij,kj->fki", turn, body) + shift[:, None]


PARENTS = np.array([-1, 0])


def test_short_gaps_are_filled_as_fill_gaps_fills_them():
    points = arm()
    valid = np.ones((80, 2), bool)
    valid[20:24, 1] = valid[50:58, 1] = valid[40:43, 0] = False
    filled, confidence = fill_tracks(points, valid, 10, PARENTS)
    reference, _ = fill_gaps(points, valid, 10, PARENTS)
    kept = confidence > 0
    assert np.allclose(filled[kept], reference[kept])
    assert kept[20:24, 1].all() and kept[40:43, 0].all()


def test_a_long_gap_is_carried_by_the_tracked_parent_and_left_empty_without_one():
    points = arm()
    valid = np.ones((80, 2), bool)
    valid[20:45, 1] = False
    filled, confidence = fill_tracks(points, valid, 30, PARENTS)
    kept = confidence[20:45, 1] > 0
    assert kept[:3].all() and kept[-3:].all()
    error = np.linalg.norm(filled[20:45, 1] - points[20:45, 1], axis=1)
    assert error[kept].max() < 3
    valid[30, 0] = False  # a parent lost inside the gap cannot carry its child
    filled, confidence = fill_tracks(points, valid, 30, PARENTS)
    assert (confidence[20:45, 1] == 0).all() and np.isnan(filled[20:45, 1]).all()


def test_gaps_at_the_clip_ends_stay_empty():
    points = arm()
    valid = np.ones((80, 2), bool)
    valid[60:, 1] = valid[:5, 1] = False
    filled, confidence = fill_tracks(points, valid, 30, PARENTS)
    assert (confidence[60:, 1] == 0).all() and (confidence[:5, 1] == 0).all()
    assert np.isnan(filled[60:, 1]).all()


def test_a_torso_joint_hidden_long_moves_with_the_rest_of_the_torso():
    points = rigid_body()
    valid = np.ones((80, 4), bool)
    valid[20:40, 3] = False
    filled, confidence = fill_tracks(points, valid, 30, rigid=np.ones(4, bool))
    kept = confidence[20:40, 3] > 0
    assert kept.any()
    error = np.linalg.norm(filled[20:40, 3] - points[20:40, 3], axis=1)
    assert error[kept].max() < 1
    assert np.isnan(fill_tracks(points, valid, 30)[0][20:40, 3]).all()


@pytest.mark.parametrize("method", sorted(FILL_CONFIDENCE))
def test_confidence_falls_with_drift(method):
    scores = fill_confidence(method, np.arange(0, 30))
    assert (np.diff(scores) < 0).all() and 0 < scores[0] < 1


def offset_walker(speed_px, n_frames=80):
    """Return (F, 2, 2): a parent on a curve, a child whose offset grows ``speed_px`` a frame."""
    t = np.arange(n_frames, dtype=float)
    parent = np.stack([100 + 2 * t + 15 * np.sin(t / 6), 200 + 10 * np.cos(t / 5)], axis=1)
    child = parent + np.stack([40 + speed_px * t, 0 * t], axis=1)
    return np.stack([parent, child], axis=1)


def test_a_fill_gets_the_confidence_of_its_method_and_drift_and_low_ones_are_dropped():
    valid = np.ones((80, 2), bool)
    valid[20:45, 1] = False  # 25 frames: carried by the parent over a long gap
    filled, confidence = fill_tracks(offset_walker(0.5), valid, 30, PARENTS)
    distance = np.minimum(np.arange(20, 45) - 19, 45 - np.arange(20, 45))
    expected = fill_confidence("carried_long", 0.5 * distance)
    expected[expected < MIN_CONFIDENCE] = 0
    assert np.allclose(confidence[20:45, 1], expected)
    assert (confidence[20:45, 1] == 0).any()  # the middle of the gap is too far to trust
    kept = confidence[20:45, 1] > 0
    truth = offset_walker(0.5)[20:45, 1]
    assert np.abs(filled[20:45, 1][kept] - truth[kept]).max() < 1e-6  # a line, followed


def test_a_faster_carried_track_gets_lower_confidence():
    valid = np.ones((80, 2), bool)
    valid[30:36, 1] = False
    slow = fill_tracks(offset_walker(0.2), valid, 10, PARENTS)[1][30:36, 1]
    fast = fill_tracks(offset_walker(2.0), valid, 10, PARENTS)[1][30:36, 1]
    assert (slow > 0).all() and (fast < slow).all()


def test_every_fill_is_reported_with_its_frames_method_and_drift():
    valid = np.ones((80, 2), bool)
    valid[30:36, 1] = valid[50:70, 1] = False
    fills = list(iter_fills(offset_walker(1.0), valid, 30, PARENTS))
    assert [(f.joint, f.frames[0], f.frames[-1], f.method) for f in fills] == [
        (1, 30, 35, "carried"), (1, 50, 69, "carried_long")]
    assert np.allclose(fills[0].drift_px, [1, 2, 3, 3, 2, 1])


def test_no_gap_longer_than_max_gap_is_filled():
    points = arm()
    valid = np.ones((80, 2), bool)
    valid[20:45, 1] = valid[60:63, 1] = False
    _, confidence = fill_tracks(points, valid, 10, PARENTS)
    assert (confidence[20:45, 1] == 0).all() and (confidence[60:63, 1] > 0).all()
    assert (fill_tracks(points, valid, 0, PARENTS)[1][~valid] == 0).all()


def test_a_gap_longer_than_a_spline_bridges_is_left_to_the_carriers():
    points = arm()
    valid = np.ones((80, 2), bool)
    valid[20:34, 0] = False  # the root: nothing carries it
    valid[50:64, 1] = False  # the child: its parent does
    _, confidence = fill_tracks(points, valid, 30, PARENTS, spline_gap=10)
    assert (confidence[20:34, 0] == 0).all() and (confidence[50:64, 1] > 0).any()
    _, splined = fill_tracks(points, valid, 30, PARENTS, spline_gap=20)
    assert (splined[20:34, 0] > 0).any()


def test_fill_spline_is_scipys_not_a_knot_spline():
    from scipy.interpolate import CubicSpline
    from tracking.gaps import not_a_knot_spline
    rng = np.random.default_rng(11)
    for n in (4, 5, 9, 16):
        x = np.sort(rng.choice(60, n, replace=False)).astype(float)
        y = rng.normal(scale=40.0, size=(n, 2))
        t = np.linspace(x[0], x[-1], 23)
        np.testing.assert_allclose(not_a_knot_spline(x, y, t), CubicSpline(x, y, axis=0)(t),
                                   atol=1e-9)
    # a cubic is reproduced exactly, whatever the knots
    x = np.array([0.0, 1.0, 3.0, 4.0, 7.0, 8.0])
    cubic = np.stack([x ** 3 - 2 * x, 0.5 * x ** 2 + 1], axis=1)
    t = np.array([0.5, 2.0, 5.5, 7.9])
    np.testing.assert_allclose(not_a_knot_spline(x, cubic, t),
                               np.stack([t ** 3 - 2 * t, 0.5 * t ** 2 + 1], axis=1), atol=1e-9)
