"""A whole label's centre by coverage: unbiased on a lit background, left alone where unsure."""

import numpy as np

from tracking.detect import LabelDetector
from tracking.markers import load_markers
from tracking.unmix import unmixed_centres

MARKERS = load_markers()
DETECTOR = LabelDetector(MARKERS)
SUPERSAMPLE = 8


def disc_frame(centre, radius, colour, background):
    """Return a uint8 frame (480, 640, 3) with an anti-aliased disc over ``background``
    (480, 640, 3) float 0-255."""
    offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    gx = np.arange(640)[None, :, None, None] + offsets[None, None, None, :]
    gy = np.arange(480)[:, None, None, None] + offsets[None, None, :, None]
    cover = (((gx - centre[0]) ** 2 + (gy - centre[1]) ** 2) <= radius ** 2).mean(axis=(2, 3))
    image = background * (1 - cover[..., None]) + cover[..., None] * np.asarray(colour, float)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def lit_background(dark, bright):
    """Return a greyish background (480, 640, 3), ``dark`` left of x = 320 and ``bright``
    right of it (a label on the edge of a lit body part)."""
    level = np.where(np.arange(640) < 320, dark, bright).astype(float)
    return level[None, :, None] * np.ones((480, 1, 1)) * np.array([0.85, 0.95, 1.0])


def detect_one(frame, label):
    blobs = DETECTOR.detect(frame)[label]
    assert len(blobs) == 1
    return blobs.centroids[0], blobs.areas[0]


def test_a_lit_background_does_not_pull_the_centre():
    rng = np.random.default_rng(1)
    label = MARKERS.label_names.index("red")
    colour = MARKERS.labels[label].display_bgr
    background = lit_background(30.0, 230.0)
    detector_errors, unmixed_errors = [], []
    for _ in range(12):
        centre = np.array([320.0, 240.0]) + rng.uniform(-0.5, 0.5, 2)
        frame = disc_frame(centre, rng.uniform(4.0, 8.0), colour, background)
        point, area = detect_one(frame, label)
        unmixed = unmixed_centres(frame, point[None], np.array([area]), np.array([True]))[0]
        detector_errors.append(point - centre)
        unmixed_errors.append(unmixed - centre)
    detector_errors, unmixed_errors = np.array(detector_errors), np.array(unmixed_errors)
    # the steep ramp biases the saturation-weighted centroid towards the dark side
    assert abs(detector_errors[:, 0].mean()) > 0.1
    assert abs(unmixed_errors[:, 0].mean()) < 0.03
    assert np.abs(unmixed_errors).max() < 0.1


def test_unsure_labels_keep_their_point():
    label = MARKERS.label_names.index("red")
    colour = np.asarray(MARKERS.labels[label].display_bgr, float)
    background = np.full((480, 640, 3), 110.0)
    frame = disc_frame((300.3, 200.6), 6.0, colour, background)
    point, area = detect_one(frame, label)
    points = np.array([point, point, [np.nan, np.nan], [2.0, 3.0]])
    areas = np.array([area, area, area, area])
    out = unmixed_centres(frame, points, areas, np.array([False, True, True, True]))
    assert np.array_equal(out[0], point)                   # not asked for
    assert np.linalg.norm(out[1] - (300.3, 200.6)) < 0.05  # asked for, measured
    assert np.isnan(out[2]).all()                          # none detected
    assert np.array_equal(out[3], [2.0, 3.0])              # too near the frame's edge
    # a label of the same colour touching it: its blend cannot be told
    crowded = disc_frame((300.3, 200.6), 6.0, colour,
                         disc_frame((311.0, 200.6), 6.0, colour, background).astype(float))
    point, area = DETECTOR.detect(crowded)[label].centroids[0], 113.0
    out = unmixed_centres(crowded, point[None], np.array([area]), np.array([True]))
    assert np.array_equal(out[0], point)


def test_a_label_that_may_be_cut_moves_only_if_its_coverage_is_round():
    label = MARKERS.label_names.index("red")
    colour = np.asarray(MARKERS.labels[label].display_bgr, float)
    background = np.full((480, 640, 3), 110.0)
    centre = np.array([300.3, 200.6])
    whole = disc_frame(centre, 6.0, colour, background)
    cut = whole.copy()
    cut[:, 302:] = (60, 140, 200)          # an arm in front hides the disc's right third
    for frame, moves in ((whole, True), (cut, False)):
        point, area = detect_one(frame, label)
        start = point + (0.4, -0.3)       # a centre that is off (as a disc fit may leave it)
        out = unmixed_centres(frame, start[None], np.array([area]), np.array([True]),
                              np.array([True]))[0]
        if moves:
            assert np.linalg.norm(out - centre) < 0.05
        else:
            assert np.array_equal(out, start)
