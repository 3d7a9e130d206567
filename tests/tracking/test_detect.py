"""Label detection: sub-pixel centroids, the red wrap, touching labels, partly hidden labels."""

import cv2
import numpy as np
import pytest

from tracking import blob_kernels as kernels
from tracking.detect import LabelDetector, fit_disc_centre, window_around
from tracking.markers import load_markers
from tracking.synthetic import draw_discs, textured_background, write_disc_video
from tracking.video import iter_frames

MARKERS = load_markers()
DETECTOR = LabelDetector(MARKERS)


def label_index(name):
    return MARKERS.label_names.index(name)


def nearest_error(blobs, point):
    return np.linalg.norm(blobs.centroids - point, axis=1).min()


def test_centroids_are_sub_pixel_after_compression(tmp_path):
    rng = np.random.default_rng(0)
    n_labels = len(MARKERS.labels)
    centres = np.stack([np.linspace(60, 580, n_labels), np.full(n_labels, 240.0)], axis=1)
    track = centres[None] + rng.uniform(-15, 15, (20, n_labels, 2))
    colours = np.array([label.display_bgr for label in MARKERS.labels])
    write_disc_video(tmp_path / "d.mp4", track, colours, radius=5, seed=0)
    errors = []
    for f, frame in iter_frames(tmp_path / "d.mp4"):
        blobs = DETECTOR.detect(frame)
        for k in range(n_labels):
            assert len(blobs[k]) == 1  # no false blobs from the textured background
            errors.append(nearest_error(blobs[k], track[f, k]))
    assert np.mean(errors) < 0.25 and np.max(errors) < 0.7


def test_window_finds_the_same_centroid_as_the_whole_frame():
    frame = draw_discs(textured_background(), np.array([[200.3, 150.6]]),
                       np.array([MARKERS.label("blue").display_bgr]), radius=6)
    whole = DETECTOR.detect(frame)
    window = DETECTOR.detect(frame, window_around(np.array([203.0, 148.0]), 20, (640, 480)))
    k = label_index("blue")
    assert len(window[k]) == 1 and np.allclose(whole[k].centroids, window[k].centroids)


def test_a_blob_cut_by_the_window_is_measured_whole():
    frame = draw_discs(textured_background(), np.array([[200.0, 150.0]]),
                       np.array([MARKERS.label("blue").display_bgr]), radius=6)
    whole = DETECTOR.detect(frame)[label_index("blue")]
    cut = DETECTOR.detect(frame, (203, 130, 260, 170))[label_index("blue")]
    assert np.allclose(cut.centroids, whole.centroids) and np.allclose(cut.areas, whole.areas)


def test_windows_far_from_a_blob_do_not_find_it():
    frame = draw_discs(textured_background(), np.array([[200.0, 150.0]]),
                       np.array([MARKERS.label("blue").display_bgr]), radius=6)
    rects = np.array([[300, 300, 360, 360], [10, 10, 150, 150]])
    assert len(DETECTOR.detect_all(frame, rects)) == 0


def test_red_is_found_on_both_sides_of_hue_zero():
    hues = (176, 3)
    colours = [cv2.cvtColor(np.uint8([[[h, 220, 220]]]), cv2.COLOR_HSV2BGR)[0, 0] for h in hues]
    centres = np.array([[100.0, 100.0], [300.0, 300.0]])
    frame = draw_discs(textured_background(), centres, np.array(colours), radius=6)
    red = DETECTOR.detect(frame)[label_index("red")]
    assert len(red) == 2
    assert max(nearest_error(red, c) for c in centres) < 0.3


def test_touching_labels_of_two_colours_are_measured_apart():
    centres = np.array([[300.0, 200.0], [311.0, 200.0]])  # radius 6: they overlap by 1 px
    colours = np.array([MARKERS.label("green").display_bgr, MARKERS.label("magenta").display_bgr])
    frame = draw_discs(textured_background(), centres, colours, radius=6)
    blobs = DETECTOR.detect(frame)
    assert nearest_error(blobs[label_index("green")], centres[0]) < 0.8
    assert nearest_error(blobs[label_index("magenta")], centres[1]) < 0.8


def test_a_half_hidden_label_is_placed_by_its_visible_edge():
    centre = np.array([300.4, 200.7])
    frame = draw_discs(textured_background(), centre[None],
                       np.array([MARKERS.label("cyan").display_bgr]), radius=7)
    full = DETECTOR.detect(frame)[label_index("cyan")]
    frame[:, 302:] = 90  # something grey in front hides the right part of the label
    part = DETECTOR.detect(frame)[label_index("cyan")]
    assert nearest_error(part, centre) > 1.5  # the visible part's centroid is off ...
    radius = np.sqrt(full.areas[0] / np.pi) - 0.5
    fitted = fit_disc_centre(part.outline(0), radius, prior=centre + [1.5, -1.0])
    assert np.linalg.norm(fitted - centre) < 0.7  # ... the circle through its edge is not


def test_label_image_marks_each_label_and_nothing_else():
    colours = np.array([label.display_bgr for label in MARKERS.labels])
    centres = np.stack([np.linspace(50, 590, len(colours)), np.full(len(colours), 100.0)], axis=1)
    frame = draw_discs(textured_background(), centres, colours, radius=8)
    ids = DETECTOR.label_image(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV))
    for k, (x, y) in enumerate(centres):
        assert ids[int(y), int(x)] == k + 1
    assert (ids[300:] == 0).all()  # the textured background holds no label colour


def test_the_blend_between_two_labels_is_not_a_third_label():
    # Blue and magenta labels side by side, their meeting edge blended to violet (as a
    # codec's shared chroma leaves it); a real violet label touches the magenta one.
    frame = textured_background()
    colours = {name: MARKERS.label(name).display_bgr for name in ("blue", "violet", "magenta")}
    cv2.circle(frame, (300, 200), 8, colours["blue"], -1, cv2.LINE_AA)
    cv2.circle(frame, (317, 200), 8, colours["magenta"], -1, cv2.LINE_AA)
    cv2.rectangle(frame, (306, 195), (310, 205), colours["violet"], -1)
    cv2.circle(frame, (334, 200), 8, colours["violet"], -1, cv2.LINE_AA)
    violet = DETECTOR.detect(frame)[label_index("violet")]
    assert len(violet) == 1 and nearest_error(violet, np.array([334.0, 200.0])) < 1.0


def test_the_rest_of_the_frame_completes_a_window_search():
    rng = np.random.default_rng(6)
    colours = np.array([label.display_bgr for label in MARKERS.labels])
    centres = rng.uniform(40, 440, (len(colours), 2))
    frame = draw_discs(textured_background(), centres, colours, radius=6)
    detector = LabelDetector(MARKERS)
    near_two = detector.detect_all(frame, np.array([window_around(c, 15, (640, 480))
                                                    for c in centres[:2]]))
    rest = detector.detect_rest(frame, near_two)
    whole = detector.detect_all(frame)
    assert len(near_two) == 2 and len(rest) == len(whole) == len(colours)
    order = np.lexsort(rest.centroids.T), np.lexsort(whole.centroids.T)
    assert np.allclose(rest.centroids[order[0]], whole.centroids[order[1]])
    assert np.array_equal(rest.labels[order[0]], whole.labels[order[1]])


def test_a_frame_that_is_not_8_bit_bgr_is_refused():
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8 BGR.*float64"):
        DETECTOR.detect_all(np.zeros((48, 64, 3)))
    with pytest.raises(ValueError, match=r"shape \(48, 64\)"):
        DETECTOR.detect_all(np.zeros((48, 64), np.uint8))


def test_the_search_state_is_cleared_only_between_frames():
    detector = LabelDetector(MARKERS)
    frame = draw_discs(textured_background(), np.array([[100.0, 100.0], [400.0, 300.0]]),
                       np.array([MARKERS.label("blue").display_bgr] * 2), radius=6)
    detector.detect_all(frame)  # makes the state arrays
    detector._stamp = kernels.MAX_STAMP - 1  # the next search takes the last stamp
    near = detector.detect_all(frame, window_around(np.array([100.0, 100.0]), 15, (640, 480)))
    rest = detector.detect_rest(frame, near)
    assert len(near) == 1 and len(rest) == 2
    assert len(detector.detect_all(frame)) == 2 and detector._stamp == 1  # cleared, anew


def test_roundness_tells_a_whole_label_from_a_cut_one():
    frame = draw_discs(textured_background(), np.array([[300.4, 200.7]]),
                       np.array([MARKERS.label("cyan").display_bgr]), radius=6)
    from tracking.tracker import ROUND_RATIO

    assert DETECTOR.detect(frame)[label_index("cyan")].roundness(0) > ROUND_RATIO
    frame[:, 301:] = 90  # the right part hidden: 60 % of the disc shows
    assert DETECTOR.detect(frame)[label_index("cyan")].roundness(0) < 0.6


def _placed(frame, usual_area):
    """Place l_elbow's label (green) found in ``frame`` with ``usual_area`` learnt for it."""
    from tracking.detect import Blobs
    from tracking.tracker import FrameDetections, FrameTracker

    tracker = FrameTracker(MARKERS)
    j = MARKERS.joints.index("l_elbow")
    blobs = Blobs.concatenate(DETECTOR.detect(frame))
    col = int(np.flatnonzero(blobs.labels == label_index("green"))[0])
    tracker.motion.area[j] = usual_area
    n = len(MARKERS.joints)
    found = FrameDetections(np.full((n, 2), np.nan), np.zeros(n, np.uint8), np.zeros(n),
                            np.full((n, 2), np.nan))
    free = np.ones(len(blobs), bool)
    free[col] = False
    tracker._place(j, col, blobs, blobs.labels, free, np.full((n, 2), 300.0), found)
    return found.points[j], found.flags[j], blobs.centroids[col]


def test_a_whole_label_smaller_than_it_was_is_placed_by_its_centroid():
    """Motion blur inflates a label's usual size; still again, it shows whole but smaller:
    its centroid is right, a circle of the usual radius through its edge is not."""
    from tracking.flags import TrackFlag

    centre = np.array([300.4, 200.7])
    frame = draw_discs(textured_background(), centre[None],
                       np.array([MARKERS.label("green").display_bgr]), radius=5)
    whole = DETECTOR.detect(frame)[label_index("green")].areas[0]
    point, flags, centroid = _placed(frame, usual_area=2.5 * whole)
    assert not flags & TrackFlag.PARTIAL
    np.testing.assert_allclose(point, centroid)
    assert np.linalg.norm(point - centre) < 0.3
    frame[:, 301:] = 90  # cut: the partial fit still places it by its edge
    point, flags, centroid = _placed(frame, usual_area=whole)
    assert flags & TrackFlag.PARTIAL and np.linalg.norm(point - centre) < 1.0
    assert np.linalg.norm(centroid - centre) > 1.0
