"""The marker set: the default file, its TOML round trip, and checks on bad input."""

import cv2
import numpy as np
import pytest

from recon.skeleton import JOINTS
from tracking.markers import (HsvRange, Label, MarkerSet, MarkerSetError, load_markers,
                              save_markers)


def test_default_set_lists_the_canonical_joints_in_order():
    assert load_markers().joints == JOINTS


def test_default_labels_do_not_overlap():
    assert load_markers().overlapping_labels() == []


@pytest.mark.parametrize("pair", [("l_wrist", "r_wrist"), ("l_elbow", "r_elbow"),
                                  ("l_knee", "r_knee"), ("l_ankle", "r_ankle")])
def test_left_and_right_limbs_differ(pair):
    markers = load_markers()
    assert markers.label_of(pair[0]).name != markers.label_of(pair[1]).name


def test_display_colour_lies_in_its_own_range_and_no_other():
    markers = load_markers()
    for label in markers.labels:
        hsv = cv2.cvtColor(np.uint8([[label.display_bgr]]), cv2.COLOR_BGR2HSV)[0, 0]
        inside = [other.name for other in markers.labels if other.hsv.contains(hsv)]
        assert inside == [label.name]


def test_red_hue_wraps_through_zero():
    red = HsvRange(h_low=172, h_high=6)
    assert red.wraps
    hsv = np.array([[0, 200, 200], [179, 200, 200], [6, 200, 200], [90, 200, 200],
                    [7, 200, 200]])
    assert red.contains(hsv).tolist() == [True, True, True, False, False]


def test_overlap_is_found_through_the_wrap():
    red = HsvRange(h_low=172, h_high=6)
    assert red.overlaps(HsvRange(h_low=3, h_high=12))
    assert not red.overlaps(HsvRange(h_low=7, h_high=171))
    assert not red.overlaps(HsvRange(h_low=0, h_high=10, s_low=10, s_high=50))


def test_save_and_load_round_trip(tmp_path):
    markers = load_markers()
    save_markers(tmp_path / "m.toml", markers)
    assert load_markers(tmp_path / "m.toml") == markers
    # the usual file mode for the user's umask, not mkstemp's private 0600
    import os
    import stat
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "m.toml").stat().st_mode) == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["m.toml"]


def test_shared_label_lists_its_joints():
    markers = load_markers()
    for label in markers.label_names:
        for j in markers.joints_of(label):
            assert markers.joint_labels[j] == label
    assert sum(len(markers.joints_of(n)) for n in markers.label_names) == len(JOINTS)


def test_undefined_label_is_rejected_by_name():
    red = Label("red", HsvRange(173, 6), (0, 0, 255))
    with pytest.raises(MarkerSetError, match="'blue'"):
        MarkerSet((red,), ("a", "b"), ("red", "blue"))


def test_out_of_range_hue_is_rejected():
    with pytest.raises(MarkerSetError, match="h_high"):
        HsvRange(10, 200)


def test_bad_file_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("schema_version = 1\n[[labels]]\nname = 'x'\n")
    with pytest.raises(MarkerSetError, match="bad.toml.*missing key"):
        load_markers(path)
    with pytest.raises(MarkerSetError, match="does not exist"):
        load_markers(tmp_path / "none.toml")


def test_shipped_swatch_is_the_swatch_of_the_default_set():
    from tracking.markers import DEFAULT_MARKERS_PATH
    from tracking.swatch import swatch_image

    shipped = cv2.imread(str(DEFAULT_MARKERS_PATH.with_name("swatch.png")))
    drawn = swatch_image(load_markers())
    assert shipped is not None and shipped.shape == drawn.shape
    assert np.abs(shipped.astype(int) - drawn).mean() < 1.0
