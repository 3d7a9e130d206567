"""The numba detection kernels against independent references: OpenCV's HSV, numpy masks."""

import cv2
import numpy as np

from tracking import blob_kernels as kernels
from tracking.detect import LabelDetector
from tracking.markers import HsvRange, Label, MarkerSet, load_markers
from tracking.synthetic import draw_discs, textured_background

DETECTOR = LabelDetector(load_markers())


def test_hsv_matches_opencv_on_every_colour():
    levels = np.arange(256, dtype=np.uint8)
    b, g, r = np.meshgrid(levels, levels, levels, indexing="ij")
    every_colour = np.stack([b, g, r], axis=-1).reshape(4096, 4096, 3)
    assert np.array_equal(DETECTOR.hsv(every_colour),
                          cv2.cvtColor(every_colour, cv2.COLOR_BGR2HSV))


def test_label_pixels_match_the_label_image_of_opencv_hsv():
    rng = np.random.default_rng(4)
    frame = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    ids = kernels.label_pixels(frame, DETECTOR._lut, DETECTOR._bounds, DETECTOR._s_table,
                               DETECTOR._h_table)
    expected = DETECTOR.label_image(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV))
    assert np.array_equal(ids, expected) and 0 < np.count_nonzero(ids) < ids.size


def test_blob_area_and_centroid_match_a_numpy_reference():
    frame = draw_discs(textured_background(), np.array([[210.3, 140.8]]),
                       np.array([DETECTOR.markers.label("green").display_bgr]), radius=7)
    blobs = DETECTOR.detect_all(frame)
    assert len(blobs) == 1
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    mask = cv2.morphologyEx((DETECTOR.label_image(hsv) > 0).astype(np.uint8), cv2.MORPH_OPEN,
                            np.ones((3, 3), np.uint8))
    grown = cv2.dilate(mask, np.ones((3, 3), np.uint8)) > 0
    weights = np.maximum(hsv[..., 1].astype(float) - DETECTOR._rim_floor, 0) * grown
    ys, xs = np.indices(mask.shape)
    reference = [(weights * xs).sum() / weights.sum(), (weights * ys).sum() / weights.sum()]
    assert blobs.areas[0] == mask.sum()
    assert np.allclose(blobs.centroids[0], reference)


def test_each_label_keeps_its_own_saturation_bounds():
    # Two labels of one hue band, one of them demanding high saturation.
    loose = Label("loose", HsvRange(50, 70, s_low=60), (0, 200, 0))
    strict = Label("strict", HsvRange(100, 120, s_low=200), (200, 0, 0))
    joints = tuple(f"j{k}" for k in range(2))
    detector = LabelDetector(MarkerSet((loose, strict), joints, ("loose", "strict")))
    pale_blue = cv2.cvtColor(np.uint8([[[110, 120, 220]]]), cv2.COLOR_HSV2BGR)[0, 0]
    frame = draw_discs(textured_background(), np.array([[100.0, 100.0]]), pale_blue[None], 7)
    assert len(detector.detect_all(frame)) == 0


def test_a_frame_full_of_colour_grows_the_output():
    frame = np.zeros((480, 640, 3), np.uint8)
    colour = DETECTOR.markers.label("red").display_bgr
    for k in range(40 * 30):  # more blobs than the first output arrays hold
        y, x = divmod(k, 40)
        cv2.rectangle(frame, (16 * x, 16 * y), (16 * x + 7, 16 * y + 7), colour, -1)
    blobs = DETECTOR.detect_all(frame)
    assert len(blobs) == 1200 and np.all(blobs.areas == 64)


def test_mask_roundness_is_that_of_opencvs_moments():
    import cv2

    from tracking.blob_measure import mask_roundness

    rng = np.random.default_rng(21)
    for _ in range(300):
        h, w = rng.integers(1, 30, 2)
        mask = (rng.random((h, w)) < rng.random()).astype(np.uint8) * 255
        m = cv2.moments(mask, binaryImage=True)
        expected = 0.0
        if m["m00"] > 0:
            a, b, c = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
            spread = np.hypot(a - b, 2 * c)
            expected = (a + b - spread) / max(a + b + spread, 1e-12)
        assert mask_roundness(mask) == expected
