"""A split of two merged same-coloured labels is judged by the bones from before the merge."""

import numpy as np

from tracking.identity import clean_bone_lengths, directed_bones, resolve_splits
from tracking.markers import load_markers


def _pose_and_lengths(seed: int):
    markers = load_markers()
    rng = np.random.default_rng(seed)
    # A plausible 2D pose: every joint 15-30 px from its parent, drawn down the tree.
    pairs = directed_bones(markers.joints)
    points = np.zeros((len(markers.joints), 2))
    for child, parent in pairs[:len(pairs) // 2]:
        points[child] = points[parent] + rng.uniform(15, 30) * np.array(
            [np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
    points += 320.0
    lengths = np.full((len(points), len(points)), np.nan)
    for a, b in pairs:
        lengths[a, b] = np.hypot(*(points[a] - points[b]))
    return markers, points, pairs, lengths


def _same_coloured_neighbours(markers):
    chest, shoulder = markers.joints.index("chest"), markers.joints.index("l_shoulder")
    assert markers.joint_label_index[chest] == markers.joint_label_index[shoulder]
    return chest, shoulder


def test_a_split_taken_the_wrong_way_round_is_exchanged_back():
    for seed in range(5):
        markers, truth, pairs, lengths = _pose_and_lengths(seed)
        chest, shoulder = _same_coloured_neighbours(markers)
        points = truth.copy()
        points[[chest, shoulder]] = truth[[shoulder, chest]]
        areas = np.arange(len(points), dtype=float)
        flags = np.arange(len(points), dtype=np.uint8)
        merged = np.zeros(len(points), bool)
        merged[chest] = True
        exchanged = resolve_splits(points, areas, flags, markers.joint_label_index, merged,
                                   truth, pairs, lengths)
        assert exchanged == [(min(chest, shoulder), max(chest, shoulder))]
        np.testing.assert_allclose(points, truth)
        assert areas[chest] == shoulder and flags[shoulder] == chest  # they go with the blobs


def test_labels_that_did_not_merge_are_left_alone():
    markers, truth, pairs, lengths = _pose_and_lengths(0)
    chest, shoulder = _same_coloured_neighbours(markers)
    points = truth.copy()
    points[[chest, shoulder]] = truth[[shoulder, chest]]
    before = points.copy()
    exchanged = resolve_splits(points, np.ones(len(points)), np.ones(len(points), np.uint8),
                               markers.joint_label_index, np.zeros(len(points), bool), truth,
                               pairs, lengths)
    assert exchanged == []
    np.testing.assert_array_equal(points, before)


def test_clean_lengths_keep_the_bones_of_merged_joints_from_before():
    clean = np.full((3, 3), np.nan)
    first = np.array([[np.nan, 10.0, 5.0], [10.0, np.nan, 7.0], [5.0, 7.0, np.nan]])
    clean_bone_lengths(clean, first, np.zeros(3, bool))
    later = first + 4.0
    clean_bone_lengths(clean, later, np.array([False, True, False]))
    assert clean[0, 1] == 10.0 and clean[1, 2] == 7.0  # a merged joint's bones: as before
    assert clean[0, 2] == 9.0  # bones of joints that did not merge follow the tracks


def _merge_case(blob_area: float, knee_speed: float):
    """A wrist's blob swallows the same-coloured knee of the other leg, lost this frame
    with its prediction 40 px off (a walker's knee swings faster than predicted)."""
    from tracking.identity_kernels import flag_merges

    markers = load_markers()
    wrist, knee = markers.joints.index("l_wrist"), markers.joints.index("r_knee")
    assert markers.joint_label_index[wrist] == markers.joint_label_index[knee]
    n = len(markers.joints)
    points = np.full((n, 2), 300.0)
    points[knee] = np.nan
    predicted = points.copy()
    predicted[knee] = (340.0, 300.0)
    areas = np.full(n, 100.0)
    areas[wrist] = blob_area
    usual = np.full(n, 100.0)
    usual[wrist], usual[knee] = 130.0, 260.0
    speed = np.zeros(n)
    speed[knee] = knee_speed
    flags = np.ones(n, np.uint8)
    merged_points = np.full((n, 2), np.nan)
    flag_merges(markers.joint_label_index, predicted, points, areas, flags, merged_points,
                np.zeros(n, np.int64), usual, speed, np.uint8(4), np.zeros(n, bool))
    return points[[wrist, knee]], flags[[wrist, knee]]


def test_a_blob_holding_both_labels_is_a_merge_though_the_lost_one_was_mispredicted():
    points, flags = _merge_case(blob_area=450.0, knee_speed=30.0)
    assert np.isnan(points).all() and (flags == 4).all()


def test_a_blob_of_one_label_or_a_slow_joint_far_off_is_no_merge():
    for area, speed in ((180.0, 30.0), (450.0, 2.0)):
        points, flags = _merge_case(blob_area=area, knee_speed=speed)
        assert np.isfinite(points[0]).all() and flags[0] == 1
