"""Marker sets: which colour label each of the 17 joints wears, read from and written to TOML.

Conventions, written once here:

* **HSV in OpenCV units**: hue ``H`` 0-179 (half degrees, what ``cv2.cvtColor(...,
  cv2.COLOR_BGR2HSV)`` gives for 8-bit images), saturation ``S`` and value ``V`` 0-255.
* **Red wraps around**: a hue range with ``h_low > h_high`` is the union
  ``[h_low, 179] | [0, h_high]``. All bounds are inclusive.
* ``display_bgr`` is the colour to draw the label with (OpenCV BGR order, 0-255); the
  renderer paints labels with it and the GUI draws tracks with it.
* Several joints may share one label (colour); the tracker then tells them apart by
  prediction, bone lengths and one-to-one assignment (see :mod:`tracking.identity`).

File format (``schema_version = 1``)::

    schema_version = 1

    [[labels]]
    name = "red"
    h_low = 173          # > h_high: wraps through 0
    h_high = 6
    s_low = 100
    s_high = 255
    v_low = 40
    v_high = 255
    display_bgr = [30, 30, 230]

    [[joints]]           # the 17 canonical joints, in the canonical order
    name = "pelvis"
    label = "magenta"

The default set ships as ``tracking/data/markers.toml`` (its swatch is
``tracking/data/swatch.png``, made by :mod:`tracking.swatch`).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
DEFAULT_MARKERS_PATH = Path(__file__).resolve().parent / "data" / "markers.toml"


class MarkerSetError(ValueError):
    """A marker set that cannot be used; the message says which entry and what to change."""


@dataclass(frozen=True)
class HsvRange:
    """An inclusive box in OpenCV HSV; the hue interval wraps through 0 when h_low > h_high."""

    h_low: int
    h_high: int
    s_low: int = 100
    s_high: int = 255
    v_low: int = 40
    v_high: int = 255

    def __post_init__(self) -> None:
        for name, top in (("h_low", 179), ("h_high", 179), ("s_low", 255), ("s_high", 255),
                          ("v_low", 255), ("v_high", 255)):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and 0 <= value <= top):
                raise MarkerSetError(f"{name} must be a whole number in 0..{top}, got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.s_low > self.s_high or self.v_low > self.v_high:
            raise MarkerSetError(f"S and V ranges must have low <= high, got S {self.s_low}.."
                                 f"{self.s_high}, V {self.v_low}..{self.v_high}")

    @property
    def wraps(self) -> bool:
        """True when the hue range passes through 0 (red)."""
        return self.h_low > self.h_high

    def hue_mask(self) -> np.ndarray:
        """Return a boolean array (180,): which OpenCV hues the range accepts."""
        hues = np.arange(180)
        if self.wraps:
            return (hues >= self.h_low) | (hues <= self.h_high)
        return (hues >= self.h_low) & (hues <= self.h_high)

    def contains(self, hsv: np.ndarray) -> np.ndarray:
        """Return a boolean array (...,): which HSV triples (..., 3), OpenCV units, lie inside."""
        hsv = np.asarray(hsv)
        h, s, v = hsv[..., 0].astype(int), hsv[..., 1], hsv[..., 2]
        return (self.hue_mask()[np.clip(h, 0, 179)]
                & (s >= self.s_low) & (s <= self.s_high)
                & (v >= self.v_low) & (v <= self.v_high))

    def overlaps(self, other: HsvRange) -> bool:
        """True when some HSV triple lies in both ranges."""
        hue = bool(np.any(self.hue_mask() & other.hue_mask()))
        sat = self.s_low <= other.s_high and other.s_low <= self.s_high
        val = self.v_low <= other.v_high and other.v_low <= self.v_high
        return hue and sat and val


@dataclass(frozen=True)
class Label:
    """One colour label: a name, its HSV range and the BGR colour to draw it with."""

    name: str
    hsv: HsvRange
    display_bgr: tuple[int, int, int]

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.strip()):
            raise MarkerSetError(f"a label needs a non-empty name, got {self.name!r}")
        bgr = tuple(self.display_bgr)
        if len(bgr) != 3 or not all(isinstance(c, (int, np.integer)) and 0 <= c <= 255
                                    for c in bgr):
            raise MarkerSetError(f"label {self.name!r}: display_bgr must be three whole "
                                 f"numbers in 0..255, got {self.display_bgr!r}")
        object.__setattr__(self, "display_bgr", tuple(int(c) for c in bgr))


@dataclass(frozen=True)
class MarkerSet:
    """The labels and, for each joint in order, the name of the label it wears.

    Attributes
    ----------
    labels : tuple of Label, distinct names
    joints : tuple of str, the joint names in track order (17 canonical names by default)
    joint_labels : tuple of str, same length as ``joints``: the label name of each joint
    schema_version : int
    """

    labels: tuple[Label, ...]
    joints: tuple[str, ...]
    joint_labels: tuple[str, ...]
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        object.__setattr__(self, "labels", tuple(self.labels))
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "joint_labels", tuple(self.joint_labels))
        names = [label.name for label in self.labels]
        _check_unique(names, "label")
        _check_unique(self.joints, "joint")
        if not self.joints:
            raise MarkerSetError("a marker set needs at least one joint")
        if len(self.joint_labels) != len(self.joints):
            raise MarkerSetError(f"{len(self.joints)} joints but {len(self.joint_labels)} "
                                 "joint labels; give every joint one label")
        for joint, label in zip(self.joints, self.joint_labels):
            if label not in names:
                raise MarkerSetError(f"joint {joint!r} wears label {label!r}, which is not "
                                     f"defined; defined labels: {', '.join(names)}")

    def label(self, name: str) -> Label:
        """Return the label called ``name``."""
        for label in self.labels:
            if label.name == name:
                return label
        raise MarkerSetError(f"no label {name!r}; labels: {', '.join(self.label_names)}")

    @property
    def label_names(self) -> tuple[str, ...]:
        """The label names, in file order."""
        return tuple(label.name for label in self.labels)

    def label_of(self, joint: str) -> Label:
        """Return the label that ``joint`` wears."""
        if joint not in self.joints:
            raise MarkerSetError(f"no joint {joint!r} in the marker set")
        return self.label(self.joint_labels[self.joints.index(joint)])

    def joints_of(self, label_name: str) -> tuple[int, ...]:
        """Return the indices of the joints wearing label ``label_name``."""
        return tuple(j for j, name in enumerate(self.joint_labels) if name == label_name)

    @property
    def joint_label_index(self) -> np.ndarray:
        """Return an int array (J,): each joint's index into ``labels``."""
        names = self.label_names
        return np.array([names.index(name) for name in self.joint_labels], dtype=int)

    def display_bgr(self, joint: str) -> tuple[int, int, int]:
        """Return the BGR colour that ``joint``'s label is drawn with."""
        return self.label_of(joint).display_bgr

    def overlapping_labels(self) -> list[tuple[str, str]]:
        """Return the pairs of label names whose HSV ranges overlap (they would be confused)."""
        return [(a.name, b.name) for a, b in itertools.combinations(self.labels, 2)
                if a.hsv.overlaps(b.hsv)]


def _check_unique(names, what: str) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise MarkerSetError(f"{what} {name!r} appears twice in the marker set; "
                                 f"each {what} may appear once")
        seen.add(name)


def _label_from_table(table: dict, where: str) -> Label:
    try:
        hsv = HsvRange(**{key: table[key] for key in
                          ("h_low", "h_high", "s_low", "s_high", "v_low", "v_high")})
        return Label(table["name"], hsv, tuple(table["display_bgr"]))
    except KeyError as exc:
        raise MarkerSetError(f"{where}: missing key {exc.args[0]!r}; a label needs name, "
                             "h_low, h_high, s_low, s_high, v_low, v_high, display_bgr") from None
    except MarkerSetError as exc:
        raise MarkerSetError(f"{where}: {exc}") from None


def marker_set_from_dict(data: dict, where: str = "marker set") -> MarkerSet:
    """Return the MarkerSet described by a parsed TOML document (see the module docstring)."""
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise MarkerSetError(f"{where}: schema_version is {version!r}; this Monocap reads "
                             f"version {SCHEMA_VERSION}")
    labels = [_label_from_table(t, f"{where}, labels[{i}]")
              for i, t in enumerate(data.get("labels", []))]
    joints = data.get("joints", [])
    try:
        names = [j["name"] for j in joints]
        joint_labels = [j["label"] for j in joints]
    except (KeyError, TypeError):
        raise MarkerSetError(f"{where}: every [[joints]] entry needs a name and a label") from None
    try:
        return MarkerSet(tuple(labels), tuple(names), tuple(joint_labels), version)
    except MarkerSetError as exc:
        raise MarkerSetError(f"{where}: {exc}") from None


def load_markers(path: str | os.PathLike | None = None) -> MarkerSet:
    """Return the marker set in the TOML file ``path``; None gives the shipped default set."""
    path = Path(path) if path is not None else DEFAULT_MARKERS_PATH
    try:
        with open(path, "rb") as stream:
            data = tomllib.load(stream)
    except FileNotFoundError:
        raise MarkerSetError(f"marker file {path} does not exist; omit --markers to use the "
                             "default set or run `monocap calibrate` to make one") from None
    except tomllib.TOMLDecodeError as exc:
        raise MarkerSetError(f"marker file {path} is not valid TOML: {exc}") from None
    return marker_set_from_dict(data, str(path))


def markers_to_toml(markers: MarkerSet) -> str:
    """Return the TOML text of ``markers`` (the format of the module docstring)."""
    lines = [f"schema_version = {markers.schema_version}", ""]
    for label in markers.labels:
        r = label.hsv
        b, g, red = label.display_bgr
        lines += ["[[labels]]", f"name = {_toml_string(label.name)}",
                  f"h_low = {r.h_low}", f"h_high = {r.h_high}",
                  f"s_low = {r.s_low}", f"s_high = {r.s_high}",
                  f"v_low = {r.v_low}", f"v_high = {r.v_high}",
                  f"display_bgr = [{b}, {g}, {red}]", ""]
    for joint, label in zip(markers.joints, markers.joint_labels):
        lines += ["[[joints]]", f"name = {_toml_string(joint)}",
                  f"label = {_toml_string(label)}", ""]
    return "\n".join(lines)


def _toml_string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


def save_markers(path: str | os.PathLike, markers: MarkerSet) -> None:
    """Write ``markers`` to ``path`` as TOML, atomically (a reader never sees half a file)."""
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise FileNotFoundError(f"cannot write {target}: folder {directory} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(markers_to_toml(markers))
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
