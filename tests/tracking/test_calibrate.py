"""Calibration recovers the label colours from one frame and a click per label."""

import cv2
import numpy as np
import pytest

from tracking.calibrate import CalibrationError, calibrate_markers, read_points
from tracking.markers import load_markers
from tracking.synthetic import draw_discs, figure_positions, textured_background, write_disc_video
from tracking.tracker import track_video

DEFAULT = load_markers()


def figure_frame(seed=0, light=1.0):
    positions = figure_positions(DEFAULT.joints, 1, seed=seed)[0]
    colours = np.array([DEFAULT.display_bgr(j) for j in DEFAULT.joints])
    frame = draw_discs(textured_background(seed=seed), positions, colours, radius=7)
    return np.clip(frame * light, 0, 255).astype(np.uint8), positions


def clicks(positions, seed=0):
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-2, 2, positions.shape)  # a click lands near, not at, the centre
    return {j: tuple(p) for j, p in zip(DEFAULT.joints, positions + jitter)}


def test_recovers_the_shared_colours_of_the_default_set():
    frame, positions = figure_frame()
    markers, warnings = calibrate_markers(frame, clicks(positions), DEFAULT.joints)
    assert warnings == []
    groups = {frozenset(DEFAULT.joints_of(n)) for n in DEFAULT.label_names}
    assert {frozenset(markers.joints_of(n)) for n in markers.label_names} == groups
    assert markers.overlapping_labels() == []


def test_ranges_hold_the_labels_in_shade_and_exclude_the_others():
    frame, positions = figure_frame()
    markers, _ = calibrate_markers(frame, clicks(positions), DEFAULT.joints)
    for label in DEFAULT.labels:
        joint = DEFAULT.joints[DEFAULT.joints_of(label.name)[0]]
        mine = markers.label_of(joint)
        for shade in (1.0, 0.6):
            bgr = np.uint8([[np.array(label.display_bgr) * shade]])
            hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[0, 0]
            holders = [other.name for other in markers.labels if other.hsv.contains(hsv)]
            assert holders == [mine.name]


def test_red_range_wraps_through_zero():
    frame, positions = figure_frame()
    markers, _ = calibrate_markers(frame, clicks(positions), DEFAULT.joints)
    red = markers.label_of("l_wrist").hsv
    assert red.wraps and red.contains(np.array([0, 200, 200])) and red.contains(np.array([178, 200, 200]))


def test_calibrated_set_tracks_a_video_whose_light_changes(tmp_path):
    frame, positions = figure_frame(seed=3)
    markers, _ = calibrate_markers(frame, clicks(positions), DEFAULT.joints)
    truth = figure_positions(DEFAULT.joints, 30, seed=3)
    colours = np.array([DEFAULT.display_bgr(j) for j in DEFAULT.joints])
    write_disc_video(tmp_path / "v.mp4", truth, colours, radius=7, seed=3)
    result = track_video(tmp_path / "v.mp4", markers)
    assert (result.confidence == 1).all()
    error = np.linalg.norm(result.points - truth, axis=2)
    assert error.mean() < 0.3 and error.max() < 2.0  # discs this big touch at the hips


def test_a_click_off_any_label_is_refused_by_joint():
    frame, positions = figure_frame()
    points = clicks(positions)
    points["head"] = (20.0, 460.0)
    with pytest.raises(CalibrationError, match="joint head: no colour label"):
        calibrate_markers(frame, points, DEFAULT.joints)


def test_missing_points_are_listed():
    frame, positions = figure_frame()
    points = clicks(positions)
    del points["l_knee"], points["neck"]
    with pytest.raises(CalibrationError, match="neck, l_knee"):
        calibrate_markers(frame, points, DEFAULT.joints)


def test_close_colours_are_narrowed_with_a_warning():
    background = textured_background()
    hues = [0, 10, 60]  # red, orange (overlapping once widened), green
    colours = [cv2.cvtColor(np.uint8([[[h, 230, 230]]]), cv2.COLOR_HSV2BGR)[0, 0] for h in hues]
    centres = np.array([[100.0, 100.0], [200.0, 100.0], [300.0, 100.0]])
    frame = draw_discs(background, centres, np.array(colours), radius=8)
    points = {"a": (100, 100), "b": (200, 100), "c": (300, 100)}
    markers, warnings = calibrate_markers(frame, points, ("a", "b", "c"))
    assert len(markers.labels) == 3 and markers.overlapping_labels() == []
    assert warnings and "narrowed" in warnings[0]


def test_points_file_errors_name_the_line(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("joint,x,y\nhead,10,20\nneck,ten,20\n")
    with pytest.raises(CalibrationError, match="line 3"):
        read_points(path)
    path.write_text("joint,x,y\nhead,10,20\n")
    assert read_points(path) == {"head": (10.0, 20.0)}
