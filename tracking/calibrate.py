"""Calibration: a marker set measured from one frame and a clicked point on each label.

Around each clicked point the label's pixels are found (connected, saturated, of the
clicked hue); robust percentiles of their hue, saturation and value are widened so that
the range tolerates shading and a change of light (:data:`HUE_MARGIN`,
:data:`SATURATION_FACTOR`, :data:`VALUE_FACTOR`). Joints whose colours coincide share one
label; labels whose ranges would overlap are narrowed to meet halfway, with a warning,
or refused when they cannot be told apart. HSV units and the red wrap are those of
:mod:`tracking.markers`.

The points file is a CSV with the header ``joint,x,y`` and one row per joint, in pixels
of the chosen frame (x right, y down, origin top-left).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import cv2
import numpy as np

from .markers import HsvRange, Label, MarkerSet

WINDOW_HALF = 20
"""Half-size (px) of the patch examined around each click."""

SEED_MIN_SATURATION = 70
"""A click whose surroundings are less saturated than this did not land on a label."""

HUE_MARGIN = 4
"""Hue units added on both sides of the 2nd-98th percentile hue range."""

MIN_HUE_HALF_WIDTH = 6
"""The hue range is at least this many units either side of its centre."""

SATURATION_FACTOR = 0.6
"""The lowest saturation accepted is this share of the label's 5th-percentile saturation."""

VALUE_FACTOR = 0.4
"""The lowest value accepted is this share of the 5th-percentile value (shade, dimmer light)."""

SAME_COLOUR_HUE = 6
"""Labels whose hue centres lie this close (hue units) are one colour, shared."""

_HUE_NAMES = ((0, "red"), (12, "orange"), (28, "yellow"), (45, "lime"), (60, "green"),
              (75, "spring"), (90, "cyan"), (110, "blue"), (135, "violet"), (158, "magenta"),
              (180, "red"))


class CalibrationError(ValueError):
    """Calibration input that cannot give a marker set; the message says what to fix."""


@dataclass(frozen=True)
class LabelSample:
    """The measured colour of one joint's label.

    Attributes
    ----------
    joint : str
    hue_centre : float, OpenCV hue units (0-180, circular)
    hue_low, hue_high : float, robust hue extent as offsets from the centre (<= 0, >= 0)
    s_low, v_low, v_high : float, robust saturation and value limits
    display_bgr : tuple of int, the label's typical colour
    pixels : int, how many pixels were measured
    """

    joint: str
    hue_centre: float
    hue_low: float
    hue_high: float
    s_low: float
    v_low: float
    v_high: float
    display_bgr: tuple[int, int, int]
    pixels: int


def read_points(path: str | os.PathLike) -> dict[str, tuple[float, float]]:
    """Return {joint: (x, y)} from a points CSV (header ``joint,x,y``); bad rows name their line."""
    path = os.fspath(path)
    try:
        with open(path, newline="", encoding="utf-8") as stream:
            rows = list(csv.reader(stream))
    except FileNotFoundError:
        raise CalibrationError(f"points file {path} does not exist") from None
    if not rows or [c.strip() for c in rows[0]] != ["joint", "x", "y"]:
        raise CalibrationError(f"{path}, line 1: expected the header 'joint,x,y'")
    points: dict[str, tuple[float, float]] = {}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or not "".join(row).strip():
            continue
        if len(row) != 3:
            raise CalibrationError(f"{path}, line {lineno}: expected 3 fields joint,x,y")
        joint = row[0].strip()
        try:
            x, y = float(row[1]), float(row[2])
        except ValueError:
            raise CalibrationError(f"{path}, line {lineno}: x and y must be numbers") from None
        if joint in points:
            raise CalibrationError(f"{path}, line {lineno}: joint {joint!r} appears twice")
        points[joint] = (x, y)
    return points


def _hue_offset(hue: np.ndarray, centre: float) -> np.ndarray:
    """Return signed circular hue differences ``hue - centre`` in (-90, 90]."""
    return (hue.astype(float) - centre + 90.0) % 180.0 - 90.0


def _circular_median_hue(hue: np.ndarray) -> float:
    angles = hue.astype(float) * (2 * np.pi / 180)
    mean = np.arctan2(np.sin(angles).mean(), np.cos(angles).mean()) * 180 / (2 * np.pi)
    return float((mean + np.median(_hue_offset(hue, mean % 180))) % 180)


def sample_label(frame: np.ndarray, joint: str, point: tuple[float, float]) -> LabelSample:
    """Return the measured colour of the label clicked at ``point`` (x, y px) in ``frame``.

    Parameters
    ----------
    frame : ndarray, shape (H, W, 3), uint8 BGR
    joint : the joint's name, for messages
    point : (x, y) pixels, the click
    """
    height, width = frame.shape[:2]
    x, y = int(round(point[0])), int(round(point[1]))
    if not (0 <= x < width and 0 <= y < height):
        raise CalibrationError(f"joint {joint}: point ({point[0]:g}, {point[1]:g}) lies outside "
                               f"the {width}x{height} frame")
    x0, y0 = max(0, x - WINDOW_HALF), max(0, y - WINDOW_HALF)
    patch = frame[y0:y + WINDOW_HALF + 1, x0:x + WINDOW_HALF + 1]
    hsv = cv2.cvtColor(patch, cv2.COLOR_BGR2HSV)
    cx, cy = x - x0, y - y0
    seed = hsv[max(0, cy - 1):cy + 2, max(0, cx - 1):cx + 2].reshape(-1, 3)
    seed_s = float(np.median(seed[:, 1]))
    if seed_s < SEED_MIN_SATURATION:
        raise CalibrationError(
            f"joint {joint}: no colour label at ({point[0]:g}, {point[1]:g}) (saturation "
            f"{seed_s:.0f} < {SEED_MIN_SATURATION}); click the centre of the label")
    hue0 = _circular_median_hue(seed[:, 0])
    similar = ((np.abs(_hue_offset(hsv[..., 0], hue0)) <= 12)
               & (hsv[..., 1] >= 0.5 * seed_s)).astype(np.uint8)
    _, components = cv2.connectedComponents(similar, connectivity=8)
    region = components == components[cy, cx] if similar[cy, cx] else similar.astype(bool)
    pixels = hsv[region]
    offsets = _hue_offset(pixels[:, 0], hue0)
    centre = (hue0 + np.median(offsets)) % 180
    offsets = _hue_offset(pixels[:, 0], centre)
    bgr = np.median(patch[region], axis=0)
    return LabelSample(joint, float(centre), float(np.percentile(offsets, 2)),
                       float(np.percentile(offsets, 98)), float(np.percentile(pixels[:, 1], 5)),
                       float(np.percentile(pixels[:, 2], 5)),
                       float(np.percentile(pixels[:, 2], 99)),
                       tuple(int(c) for c in bgr), int(region.sum()))


def _group_same_colours(samples: list[LabelSample]) -> list[list[LabelSample]]:
    """Return the samples grouped by colour: hue centres within SAME_COLOUR_HUE share a label."""
    groups: list[list[LabelSample]] = []
    for sample in sorted(samples, key=lambda s: s.hue_centre):
        for group in groups:
            centre = _circular_median_hue(np.array([g.hue_centre for g in group]))
            if abs(_hue_offset(np.array([sample.hue_centre]), centre)[0]) <= SAME_COLOUR_HUE:
                group.append(sample)
                break
        else:
            groups.append([sample])
    return groups


@dataclass(frozen=True)
class _HueBand:
    centre: float
    low: float   # offset below the centre, <= 0
    high: float  # offset above the centre, >= 0


def _band_of(group: list[LabelSample]) -> _HueBand:
    centre = _circular_median_hue(np.array([s.hue_centre for s in group]))
    lows = [_hue_offset(np.array([s.hue_centre]), centre)[0] + s.hue_low for s in group]
    highs = [_hue_offset(np.array([s.hue_centre]), centre)[0] + s.hue_high for s in group]
    return _HueBand(centre, min(min(lows) - HUE_MARGIN, -MIN_HUE_HALF_WIDTH),
                    max(max(highs) + HUE_MARGIN, MIN_HUE_HALF_WIDTH))


def _separate(bands: list[_HueBand], names: list[str]) -> tuple[list[_HueBand], list[str]]:
    """Return the hue bands narrowed to meet halfway where neighbours overlap, and warnings."""
    bands = list(bands)
    warnings = []
    order = sorted(range(len(bands)), key=lambda i: bands[i].centre)
    for a, b in zip(order, order[1:] + order[:1]):
        if a == b:
            continue
        gap = (bands[b].centre - bands[a].centre) % 180  # going up in hue from a to b
        if bands[a].high - bands[b].low >= gap:  # upper edge of a reaches lower edge of b
            if gap < 2 * 3:
                raise CalibrationError(
                    f"labels {names[a]!r} and {names[b]!r} differ by {gap:.1f} hue units; "
                    "they cannot be told apart. Use labels of clearly different colours")
            half = gap / 2 - 1.0  # whole hue units on each side stay apart after rounding
            bands[a] = _HueBand(bands[a].centre, bands[a].low, min(bands[a].high, half))
            bands[b] = _HueBand(bands[b].centre, max(bands[b].low, -half), bands[b].high)
            warnings.append(f"hue ranges of labels {names[a]!r} and {names[b]!r} overlapped; "
                            f"both were narrowed to meet halfway (they are {gap:.1f} hue "
                            "units apart: labels of more distinct colours track more reliably)")
    return bands, warnings


def _hue_name(hue: float) -> str:
    return min(_HUE_NAMES, key=lambda item: abs(item[0] - hue))[1]


def _label_names(bands: list[_HueBand]) -> list[str]:
    names = [_hue_name(b.centre) for b in bands]
    return [f"{n}{names[:i].count(n) + 1}" if names.count(n) > 1 else n
            for i, n in enumerate(names)]


def _hsv_range(band: _HueBand, group: list[LabelSample]) -> HsvRange:
    low = int(np.floor(band.centre + band.low)) % 180
    high = int(np.ceil(band.centre + band.high)) % 180
    s_low = int(np.clip(SATURATION_FACTOR * min(s.s_low for s in group), 40, 200))
    v_low = int(np.clip(VALUE_FACTOR * min(s.v_low for s in group), 15, 200))
    return HsvRange(low, high, s_low, 255, v_low, 255)


def calibrate_markers(frame: np.ndarray, points: dict[str, tuple[float, float]],
                      joints: tuple[str, ...]) -> tuple[MarkerSet, list[str]]:
    """Return a marker set measured in ``frame`` from a click per joint, and any warnings.

    Parameters
    ----------
    frame : ndarray, shape (H, W, 3), uint8 BGR, a frame where every label shows
    points : {joint: (x, y)} pixels, one click on each label
    joints : the joints of the marker set, in track order (every one needs a point)
    """
    missing = [j for j in joints if j not in points]
    if missing:
        raise CalibrationError(f"no point for joint(s) {', '.join(missing)}; the points file "
                               "needs a row joint,x,y for every joint")
    unknown = [j for j in points if j not in joints]
    if unknown:
        raise CalibrationError(f"unknown joint(s) {', '.join(unknown)} in the points file; "
                               f"expected names: {', '.join(joints)}")
    samples = [sample_label(frame, joint, points[joint]) for joint in joints]
    groups = _group_same_colours(samples)
    bands = [_band_of(g) for g in groups]
    names = _label_names(bands)
    bands, warnings = _separate(bands, names)
    labels = []
    joint_labels = {}
    for band, group, name in zip(bands, groups, names):
        bgr = tuple(int(c) for c in np.median([s.display_bgr for s in group], axis=0))
        labels.append(Label(name, _hsv_range(band, group), bgr))
        joint_labels.update({s.joint: name for s in group})
    markers = MarkerSet(tuple(labels), tuple(joints), tuple(joint_labels[j] for j in joints))
    overlapping = markers.overlapping_labels()
    if overlapping:
        raise CalibrationError("labels " + ", ".join(f"{a!r}/{b!r}" for a, b in overlapping)
                               + " still overlap in colour; use more distinct labels")
    return markers, warnings
