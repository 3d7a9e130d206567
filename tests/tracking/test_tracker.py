"""The tracker on synthetic videos with known answers, and its identity and gap pieces."""

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from recon.skeleton import JOINTS, PARENTS, default_skeleton
from tracking.flags import TrackFlag
from tracking.gaps import fill_gaps, gap_confidence, reject_spikes
from tracking.identity import BONE_SHARE, PARENT_OF, assign, initial_assignment, predict, update_velocity
from tracking.markers import HsvRange, Label, MarkerSet, load_markers
from tracking.synthetic import figure_positions, write_disc_video
from tracking.tracker import TrackingError, track_video

MARKERS = load_markers()
COLOURS = np.array([MARKERS.display_bgr(j) for j in MARKERS.joints])


def pair_markers():
    """Two joints wearing one red label, plus a lone green one."""
    red = Label("red", HsvRange(173, 6), (30, 30, 230))
    green = Label("green", HsvRange(53, 67), (30, 230, 30))
    return MarkerSet((red, green), ("a", "b", "c"), ("red", "red", "green"))


def test_parent_table_matches_recon():
    assert {JOINTS[j]: JOINTS[p] for j, p in enumerate(PARENTS) if p >= 0} == PARENT_OF


def test_bone_shares_match_recons_default_skeleton():
    lengths = np.linalg.norm(np.asarray(default_skeleton(1.0).offsets), axis=1)
    for j, name in enumerate(JOINTS):
        if name in BONE_SHARE:
            assert BONE_SHARE[name] == pytest.approx(lengths[j], abs=1e-3)


def test_figure_is_tracked_to_a_fraction_of_a_pixel(tmp_path):
    truth = figure_positions(MARKERS.joints, 40, seed=1)
    write_disc_video(tmp_path / "fig.mp4", truth, COLOURS, radius=5, seed=1)
    result = track_video(tmp_path / "fig.mp4")
    assert result.points.shape == (40, 17, 2) and result.joints == JOINTS
    assert (result.confidence == 1).all()
    error = np.linalg.norm(result.points - truth, axis=2)
    assert error.mean() < 0.3 and error.max() < 1.0


def test_same_colour_labels_keep_their_identity_through_a_crossing(tmp_path):
    n = 50
    t = np.arange(n)
    a = np.stack([150 + 7 * t, 240 + 0 * t], axis=1).astype(float)
    b = np.stack([500 - 7 * t, 246 + 0 * t], axis=1).astype(float)
    c = np.stack([320 + 0 * t, 100 + 0 * t], axis=1).astype(float)
    truth = np.stack([a, b, c], axis=1)
    colours = np.array([(30, 30, 230), (30, 30, 230), (30, 230, 30)])
    write_disc_video(tmp_path / "cross.mp4", truth, colours, radius=6, seed=2)
    result = track_video(tmp_path / "cross.mp4", pair_markers())
    if np.linalg.norm(result.points[0, 0] - b[0]) < 1:  # a, b look alike: either may be "a"
        truth = truth[:, [1, 0, 2]]
    error = np.linalg.norm(result.points - truth, axis=2)
    settled = np.abs(a[:, 0] - b[:, 0]) > 20  # frames where the discs are apart
    assert error[settled].max() < 1.0  # a swap would put each one far from its truth
    merged = result.flags[:, :2] & TrackFlag.MERGED
    assert merged[~settled].any() and not merged[settled].any()


def test_hidden_label_is_filled_and_marked(tmp_path):
    truth = figure_positions(MARKERS.joints, 40, seed=4)
    visible = np.ones((40, 17), bool)
    wrist = MARKERS.joints.index("l_wrist")
    visible[15:18, wrist] = False
    write_disc_video(tmp_path / "gap.mp4", truth, COLOURS, radius=5, visible=visible, seed=4)
    result = track_video(tmp_path / "gap.mp4", max_gap=10)
    gap = result.confidence[15:18, wrist]
    assert ((gap > 0) & (gap < 1)).all()
    assert (result.flags[15:18, wrist] & TrackFlag.FILLED).all()
    assert np.linalg.norm(result.points[15:18, wrist] - truth[15:18, wrist], axis=1).max() < 2


def test_gap_longer_than_max_gap_stays_empty(tmp_path):
    truth = figure_positions(MARKERS.joints, 40, seed=5)
    visible = np.ones((40, 17), bool)
    knee = MARKERS.joints.index("r_knee")
    visible[10:25, knee] = False
    write_disc_video(tmp_path / "long.mp4", truth, COLOURS, radius=5, visible=visible, seed=5)
    result = track_video(tmp_path / "long.mp4", max_gap=10)
    assert (result.confidence[10:25, knee] == 0).all()
    assert np.isnan(result.points[10:25, knee]).all()
    assert (result.confidence[26:, knee] == 1).all()  # found again when it shows


def test_a_distractor_for_one_frame_is_rejected_as_a_spike(tmp_path):
    n = 40
    t = np.arange(n)
    a = np.stack([200 + 4 * t, 240 + 10 * np.sin(t / 4)], axis=1)
    c = np.stack([320 + 0 * t, 100 + 0 * t], axis=1).astype(float)
    far = np.stack([a[:, 0] + 20, a[:, 1] + 15], axis=1)  # near enough to be taken
    truth = np.stack([a, far, c], axis=1)  # joint "b" plays the distractor's role here
    visible = np.zeros((n, 3), bool)
    visible[:, [0, 2]] = True
    visible[20, 0] = False   # the label hides for one frame ...
    visible[20, 1] = True    # ... while a same-coloured blob shows nearby
    colours = np.array([(30, 30, 230), (30, 30, 230), (30, 230, 30)])
    markers = MarkerSet(pair_markers().labels, ("a", "c"), ("red", "green"))
    write_disc_video(tmp_path / "spike.mp4", truth, colours, radius=6, visible=visible, seed=6)
    result = track_video(tmp_path / "spike.mp4", markers)
    assert result.flags[20, 0] & TrackFlag.SPIKE
    assert np.linalg.norm(result.points[20, 0] - a[20]) < 2


def test_labels_missing_in_the_first_frame_are_named(tmp_path):
    truth = figure_positions(MARKERS.joints, 10, seed=7)
    visible = np.ones((10, 17), bool)
    visible[0, MARKERS.joints.index("r_wrist")] = False
    write_disc_video(tmp_path / "miss.mp4", truth, COLOURS, radius=5, visible=visible)
    with pytest.raises(TrackingError, match="'yellow' \\(r_wrist, l_knee\\): 1 of 2"):
        track_video(tmp_path / "miss.mp4")


def test_cancelled_tracking_returns_none(tmp_path):
    truth = figure_positions(MARKERS.joints, 10, seed=8)
    write_disc_video(tmp_path / "c.mp4", truth, COLOURS, radius=5)
    cancel = threading.Event()
    cancel.set()
    assert track_video(tmp_path / "c.mp4", cancel=cancel) is None


def test_prediction_extrapolates_with_damped_velocity():
    last = np.array([[10.0, 0.0], [5.0, 5.0]])
    velocity = np.array([[2.0, 0.0], [np.nan, np.nan]])
    p = predict(last, velocity, np.array([0, 0]))
    assert np.allclose(p, [[12, 0], [5, 5]])
    far = predict(last, velocity, np.array([3, 0]), damping=0.5)
    assert np.allclose(far[0], [10 + 2 * (1 + 0.5 + 0.25 + 0.125), 0])


def test_a_sudden_jump_changes_the_velocity_only_when_confirmed():
    velocity, suspect = np.array([[2.0, 0.0]]), np.array([False])
    last = np.array([[10.0, 0.0]])
    jumped = np.array([[50.0, 0.0]])
    v1, s1 = update_velocity(velocity, suspect, last, jumped, np.array([0]))
    assert np.allclose(v1, velocity) and s1[0]
    v2, s2 = update_velocity(v1, s1, jumped, jumped + [40.0, 0.0], np.array([0]))
    assert np.allclose(v2, [[40.0, 0.0]]) and not s2[0]
    v3, _ = update_velocity(velocity, suspect, last, np.array([[19.0, 0.0]]), np.array([2]))
    assert np.allclose(v3, [[3.0, 0.0]])  # mean velocity over a gap of two frames


def test_assignment_is_one_to_one_and_gated():
    costs = np.array([[1.0, 2.0], [1.5, 50.0], [90.0, 80.0]])
    assert sorted(assign(costs, gate=60)) == [(0, 1), (1, 0)]
    assert assign(costs, gate=np.array([60, 1, 60])) == [(0, 0)]


def test_initial_assignment_prefers_the_compact_skeleton():
    truth = figure_positions(MARKERS.joints, 1, seed=9)[0]
    labels = MARKERS.joint_label_index
    rng = np.random.default_rng(9)
    shuffled = []
    for k in range(len(MARKERS.labels)):
        blobs = truth[labels == k]
        shuffled.append(blobs[rng.permutation(len(blobs))])
    assert np.allclose(initial_assignment(MARKERS.joints, labels, shuffled), truth)


def test_spikes_are_found_and_smooth_fast_motion_is_not():
    rng = np.random.default_rng(10)
    t = np.arange(80)
    smooth = np.stack([100 + 3 * t + 20 * np.sin(t / 5), 200 + 30 * np.cos(t / 7)], axis=1)
    kick = np.stack([300 + 150 * np.exp(-((t - 40) / 3.0) ** 2), 200 + 0 * t], axis=1)
    points = np.stack([smooth, kick], axis=1) + rng.normal(0, 0.2, (80, 2, 2))
    valid = np.ones((80, 2), bool)
    assert not reject_spikes(points, valid).any()
    points[10, 0] += 30
    points[50:52, 0] += [25, -20]
    assert np.flatnonzero(reject_spikes(points, valid)[:, 0]).tolist() == [10, 50, 51]


def test_gap_fill_follows_the_curve_and_confidence_falls_with_length():
    t = np.arange(60.0)
    track = np.stack([100 + 3 * t + 20 * np.sin(t / 5), 200 + 30 * np.cos(t / 7)], axis=1)
    valid = np.ones((60, 1), bool)
    valid[10:13] = valid[30:40] = False
    valid[55:] = False
    filled, confidence = fill_gaps(track[:, None], valid, max_gap=10)
    assert np.abs(filled[10:13, 0] - track[10:13]).max() < 0.3
    assert np.abs(filled[30:40, 0] - track[30:40]).max() < 3
    assert np.isnan(filled[55:]).all() and (confidence[55:] == 0).all()
    assert 1 > confidence[11, 0] > confidence[35, 0] > 0
    assert confidence[11, 0] == gap_confidence(3)


def test_a_hidden_joint_is_carried_by_its_tracked_parent():
    # The parent walks on a curve; the child swings round it. A spline of the child's own
    # track misses the parent's turn, the parent's position plus its offset does not.
    t = np.arange(60.0)
    parent = np.stack([100 + 4 * t + 15 * np.sin(t / 2), 200 + 10 * np.cos(t / 3)], axis=1)
    child = parent + np.stack([30 * np.cos(t / 10), 30 * np.sin(t / 10)], axis=1)
    points = np.stack([parent, child], axis=1)
    valid = np.ones((60, 2), bool)
    valid[20:28, 1] = False
    own, _ = fill_gaps(points, valid, max_gap=10)
    carried, confidence = fill_gaps(points, valid, max_gap=10, parents=np.array([-1, 0]))
    carried_error = np.linalg.norm(carried[20:28, 1] - child[20:28], axis=1).max()
    own_error = np.linalg.norm(own[20:28, 1] - child[20:28], axis=1).max()
    assert carried_error < 1.0 < own_error
    assert np.array_equal(confidence, fill_gaps(points, valid, max_gap=10)[1])
    valid[24, 0] = False  # a parent missing inside the gap cannot carry its child
    fallback, _ = fill_gaps(points, valid, max_gap=10, parents=np.array([-1, 0]))
    assert np.allclose(fallback[20:28, 1], own[20:28, 1])


def test_the_grandparent_carries_a_joint_whose_parent_is_hidden_too():
    t = np.arange(60.0)
    root = np.stack([100 + 4 * t + 15 * np.sin(t / 2), 200 + 10 * np.cos(t / 3)], axis=1)
    middle = root + np.stack([20 + 0 * t, 5 * np.sin(t / 9)], axis=1)
    tip = middle + np.stack([30 * np.cos(t / 10), 30 * np.sin(t / 10)], axis=1)
    points = np.stack([root, middle, tip], axis=1)
    valid = np.ones((60, 3), bool)
    valid[20:28, 1:] = False
    filled, _ = fill_gaps(points, valid, max_gap=10, parents=np.array([-1, 0, 1]))
    own, _ = fill_gaps(points, valid, max_gap=10)
    carried_error = np.linalg.norm(filled[20:28, 2] - tip[20:28], axis=1).max()
    own_error = np.linalg.norm(own[20:28, 2] - tip[20:28], axis=1).max()
    assert carried_error < 1.0 < own_error


def test_a_hidden_torso_joint_moves_with_the_rest_of_the_torso():
    # Four points of a rigid body that turns and shifts quickly; one is hidden for 8 frames.
    t = np.arange(60.0)
    angle = 0.15 * t + 0.4 * np.sin(t / 3)
    shift = np.stack([200 + 5 * t + 20 * np.sin(t / 2), 240 + 15 * np.cos(t / 3)], axis=1)
    body = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 60.0], [40.0, 60.0]])
    turn = np.stack([np.stack([np.cos(angle), -np.sin(angle)], -1),
                     np.stack([np.sin(angle), np.cos(angle)], -1)], axis=1)  # (F, 2, 2)
    points = np.einsum("fij,kj->fki", turn, body) + shift[:, None]
    valid = np.ones((60, 4), bool)
    valid[20:28, 3] = False
    rigid = np.ones(4, bool)
    moved, confidence = fill_gaps(points, valid, max_gap=10, rigid=rigid)
    own, own_confidence = fill_gaps(points, valid, max_gap=10)
    moved_error = np.linalg.norm(moved[20:28, 3] - points[20:28, 3], axis=1).max()
    own_error = np.linalg.norm(own[20:28, 3] - points[20:28, 3], axis=1).max()
    assert moved_error < 0.5 < 3 < own_error
    assert np.array_equal(confidence, own_confidence)
    valid[24, :2] = False  # one donor left: not enough to carry it
    alone, _ = fill_gaps(points, valid, max_gap=10, rigid=rigid)
    assert np.allclose(alone[20:28, 3], own[20:28, 3])


def test_torso_donors_on_one_spot_do_not_carry_a_hidden_joint():
    t = np.arange(40.0)
    centre = np.stack([100 + 3 * t, 200 + 10 * np.sin(t / 4)], axis=1)
    points = np.stack([centre, centre + [2.0, 0.0], centre + [0.0, 50.0]], axis=1)
    valid = np.ones((40, 3), bool)
    valid[15:20, 2] = False
    moved, _ = fill_gaps(points, valid, max_gap=10, rigid=np.ones(3, bool))
    own, _ = fill_gaps(points, valid, max_gap=10)
    assert np.allclose(moved, own, equal_nan=True)


def test_a_blob_beyond_a_bones_reach_costs_too_much():
    from tracking.identity import assignment_costs, directed_bones

    joints = ("l_shoulder", "l_elbow")
    pairs = directed_bones(joints)
    predicted = np.array([[100.0, 100.0], [100.0, 130.0]])
    lengths = np.full((2, 2), np.nan)
    lengths[0, 1] = lengths[1, 0] = 30.0
    reach = np.full((2, 2), np.nan)
    reach[0, 1] = reach[1, 0] = 40.0
    blobs = np.array([[100.0, 128.0], [100.0, 150.0]])  # the second is 50 px from the shoulder
    costs = assignment_costs(blobs, np.array([0, 0]), np.array([1, 0]), predicted, lengths,
                             pairs, reach, anchored=np.array([True, False]))
    assert costs[1, 0] < 5 and costs[1, 1] == 1e6
    free = assignment_costs(blobs, np.array([0, 0]), np.array([1, 0]), predicted, lengths, pairs)
    assert free[1, 1] < 1e6  # without the limit the far blob is merely dearer


SAMPLES = Path(__file__).resolve().parents[2] / "sample_videos"


@pytest.mark.slow
@pytest.mark.parametrize("clip", ["kick", "walk", "squat", "stretch"])
def test_sample_videos_track_to_half_a_pixel_without_swaps(clip):
    from recon.camera import Camera, project_points
    from tracking.render_accuracy import track_accuracy

    truth = json.loads((SAMPLES / f"{clip}_truth.json").read_text())
    camera = Camera.from_dict(truth["camera"])
    true_points = project_points(np.array(truth["positions_camera"]), camera.focal_px,
                                 camera.cx, camera.cy)
    result = track_video(SAMPLES / f"{clip}.mp4")
    order = [result.joints.index(name) for name in JOINTS]
    accuracy = track_accuracy(result.points[:, order], result.confidence[:, order],
                              true_points, np.array(truth["label_visible_fraction"]))
    assert accuracy.mean_error_px <= 0.5
    assert accuracy.swap_events == 0


def test_a_joint_lost_a_while_is_searched_within_its_bones_reach():
    from tracking.synthetic import draw_discs, textured_background
    from tracking.tracker import FrameTracker

    truth = figure_positions(MARKERS.joints, 1, seed=12)[0]
    wrist, elbow = MARKERS.joints.index("l_wrist"), MARKERS.joints.index("l_elbow")
    tracker = FrameTracker(MARKERS, max_gap=10)
    tracker.step(draw_discs(textured_background(), truth, COLOURS, radius=5))
    motion = tracker.motion
    predicted = motion.predict()
    half, _ = motion.windows_and_gates()
    reach = motion.bone_reach()
    # The wrist shows again beyond every joint's window, but within reach of its elbow.
    outward = truth[elbow] - truth.mean(axis=0)
    far = truth[elbow] + 0.9 * reach[wrist, elbow] * outward / np.linalg.norm(outward)
    assert (np.abs(far - predicted).max(axis=1) > half + 6).all()
    frame = draw_discs(textured_background(), np.vstack([np.delete(truth, wrist, 0), far]),
                       np.vstack([np.delete(COLOURS, wrist, 0), COLOURS[wrist]]), radius=5)
    label = MARKERS.joint_label_index[wrist]

    def found_far(missing):
        motion.missing[wrist] = missing
        blobs = tracker._window_blobs(frame, predicted, half, reach).of_label(label)
        return bool((np.linalg.norm(blobs.centroids - far, axis=1) < 1).any())

    assert motion.reach_after == 1
    assert not found_far(1) and found_far(2)


def test_a_lost_label_with_no_tracked_neighbour_is_found_again_far_away(tmp_path):
    from tracking.tracker import FALLBACK_AFTER, FALLBACK_EVERY

    n = 40
    t = np.arange(n, dtype=float)
    a = np.stack([200 + 3 * t, 240 + 0 * t], axis=1)
    c = np.stack([150 + 0 * t, 100 + 0 * t], axis=1)
    c[15:] = (450.0, 380.0)  # shows again beyond any window round where it hid
    visible = np.ones((n, 2), bool)
    visible[10:15, 1] = False
    colours = np.array([(30, 30, 230), (30, 230, 30)])
    markers = MarkerSet(pair_markers().labels, ("a", "c"), ("red", "green"))  # no bones
    write_disc_video(tmp_path / "far.mp4", np.stack([a, c], axis=1), colours, radius=6,
                     visible=visible, seed=13)
    result = track_video(tmp_path / "far.mp4", markers)
    found = np.flatnonzero(result.flags[15:, 1] & TrackFlag.DETECTED)
    assert found.size and found[0] <= FALLBACK_EVERY  # by the next full-frame search
    assert result.flags[15 + found[0], 1] & TrackFlag.REACQUIRED
    assert np.linalg.norm(result.points[15 + found[0]:, 1] - c[15 + found[0]:], axis=1).max() < 1
    assert FALLBACK_AFTER <= FALLBACK_EVERY


def test_a_lost_joint_with_a_tracked_neighbour_costs_no_full_frame_search(tmp_path,
                                                                          monkeypatch):
    from tracking.detect import LabelDetector

    truth = figure_positions(MARKERS.joints, 40, seed=14)
    visible = np.ones((40, 17), bool)
    wrist = MARKERS.joints.index("l_wrist")
    visible[10:30, wrist] = False  # its elbow stays in view
    write_disc_video(tmp_path / "lost.mp4", truth, COLOURS, radius=5, visible=visible, seed=14)
    searches = []
    whole_frame = LabelDetector.detect_rest
    monkeypatch.setattr(LabelDetector, "detect_rest",
                        lambda self, *args: searches.append(1) or whole_frame(self, *args))
    result = track_video(tmp_path / "lost.mp4")
    assert not searches
    assert (result.flags[30:, wrist] & TrackFlag.DETECTED).all()  # found when it shows
    assert np.linalg.norm(result.points[30:, wrist] - truth[30:, wrist], axis=1).max() < 1


def test_a_joint_is_bound_by_a_neighbour_seen_in_the_last_frame():
    from tracking.motion_kernels import bound_by_bones

    pairs = np.array([[0, 1], [1, 0], [1, 2], [2, 1]])
    predicted = np.array([[10.0, 10.0], [20.0, 10.0], [30.0, 10.0]])
    reach = np.full((3, 3), np.nan)
    reach[0, 1] = reach[1, 0] = reach[1, 2] = reach[2, 1] = 15.0
    missing = np.array([3, 0, 5])
    assert bound_by_bones(predicted, missing, pairs, reach).tolist() == [True, False, True]
    missing[1] = 1  # the middle joint hid too: nothing bounds the ends
    assert bound_by_bones(predicted, missing, pairs, reach).tolist() == [False, False, False]
    reach[0, 1] = np.nan  # a bone of unknown length bounds nothing
    missing[1] = 0
    assert bound_by_bones(predicted, missing, pairs, reach).tolist() == [False, False, True]


def test_fragments_of_a_label_are_gathered_with_it():
    from tracking.identity_kernels import gather_fragments

    centroids = np.array([[10.0, 10.0], [14.0, 10.0], [40.0, 10.0], [12.0, 12.0]])
    areas = np.array([30.0, 10.0, 20.0, 5.0])
    labels = np.array([0, 0, 0, 1])
    free = np.array([False, True, True, True])
    parts, area, x, y = gather_fragments(0, free, labels, centroids, areas, 8.0)
    assert parts.tolist() == [0, 1] and area == 40.0  # not the far one, nor another colour
    assert (x, y) == pytest.approx((11.0, 10.0))
    assert free.tolist() == [False, False, True, True]
    free[2] = False  # the blob given to a joint is taken
    alone = gather_fragments(2, free, labels, centroids, areas, 8.0)
    assert alone[0].tolist() == [2] and alone[1:] == (20.0, 40.0, 10.0)


def test_the_whole_frame_is_searched_for_a_lost_joint_nothing_bounds_when_it_is_due():
    from tracking.motion_kernels import whole_frame_due

    pairs = np.array([[0, 1], [1, 0]])
    predicted = np.array([[10.0, 10.0], [20.0, 10.0]])
    reach = np.full((2, 2), np.nan)
    reach[0, 1] = reach[1, 0] = 15.0
    points = np.array([[np.nan, np.nan], [21.0, 10.0]])  # joint 0 not found this frame

    def due(missing):
        return whole_frame_due(points, np.array(missing), 3, 6, predicted, pairs, reach)

    assert due([2, 1]) and due([8, 1])  # missing 2, 8, 14 ... frames, its neighbour too
    assert not due([3, 1]) and not due([7, 1])  # not on those frames
    assert not due([2, 0])  # its neighbour was seen in the last frame: bound
