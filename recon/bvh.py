"""Read BVH motion capture files from anywhere, with our own numpy code.

What the reader accepts (see ``../shared/BVH.md``, "Reading mocap from elsewhere"):

* any rotation channel order per joint; position and rotation channels in any
  interleaving (roots listed rotation-first included);
* position channels on any joint: they **replace** the matching OFFSET component
  (Blender, pybvh and bvhio read them so), they are not added to it;
* tabs, CRLF line endings, several spaces, scientific notation, ``{`` on the joint's
  own line;
* a ``Frames:`` count that disagrees with the data: the data lines win and the
  declared count is kept in :attr:`BvhData.declared_frames`.

Conventions: rotation channels are intrinsic rotations in the listed order, in
degrees, so ``Zrotation Xrotation Yrotation`` is ``R = Rz @ Rx @ Ry`` (scipy
``from_euler('ZXY', ...)``). A joint's world transform is its parent's world
transform times ``T(offset) @ R(channels)``. Positions come out in the file's own
units and axes (no up-axis change: that is :mod:`recon.retarget`'s job).

A malformed file raises :class:`BvhError` naming the line. The parser advances at
least one token per step and reads the motion lines once, so it cannot hang.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field

import numpy as np

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {name.lower(): name for name in POSITION_CHANNELS + ROTATION_CHANNELS}


class BvhError(ValueError):
    """A BVH file that cannot be read; the message names the file and the line."""


@dataclass(frozen=True)
class BvhData:
    """The hierarchy and motion of one BVH file, in the file's units and axes.

    Attributes
    ----------
    names : tuple of str, J joint names in file (depth-first) order; End Sites excluded
    parents : tuple of int, index of each joint's parent, -1 for the root
    offsets : ndarray, shape (J, 3), file units, OFFSET of each joint in its parent's frame
    channels : tuple of tuple of str, each joint's channel names in file order
    motion : ndarray, shape (F, C), every frame's channel values in file order
        (positions in file units, rotations in degrees)
    frame_time : float, seconds per frame
    end_sites : dict {joint index: ndarray (3,)}, End Site offsets, file units
    declared_frames : int, the ``Frames:`` count as written (may differ from F)
    source : str, the path it was read from ('' if read from text)
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray = field(repr=False)
    channels: tuple[tuple[str, ...], ...] = field(repr=False)
    motion: np.ndarray = field(repr=False)
    frame_time: float = 1.0 / 30.0
    end_sites: dict = field(default_factory=dict, repr=False)
    declared_frames: int = -1
    source: str = ""

    def __post_init__(self) -> None:
        offsets = np.array(self.offsets, dtype=float).reshape(-1, 3)
        motion = np.array(self.motion, dtype=float)
        n_channels = sum(len(c) for c in self.channels)
        if not (len(self.names) == len(self.parents) == len(self.channels) == len(offsets)):
            raise BvhError("BVH data: names, parents, channels and offsets differ in length")
        if motion.ndim != 2 or motion.shape[1] != n_channels:
            raise BvhError(f"BVH data: motion must have shape (F, {n_channels}), "
                           f"got {motion.shape}")
        if not (self.frame_time > 0 and math.isfinite(self.frame_time)):
            raise BvhError(f"BVH data: frame time must be positive, got {self.frame_time}")
        for arr in (offsets, motion):
            arr.setflags(write=False)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "motion", motion)

    @property
    def n_frames(self) -> int:
        """Number of frames (data lines)."""
        return self.motion.shape[0]

    @property
    def fps(self) -> float:
        """Frames per second, 1 / frame_time."""
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        """Return the index of joint ``name``."""
        return self.names.index(name)

    def channel_columns(self) -> list[np.ndarray]:
        """Return, per joint, the motion column indices of its channels."""
        starts = np.cumsum([0] + [len(c) for c in self.channels])
        return [np.arange(starts[j], starts[j + 1]) for j in range(len(self.names))]

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Return each joint's local rotation (F, J, 3, 3) and translation (F, J, 3).

        The translation is the OFFSET with any position channel replacing its
        component; the rotation composes the rotation channels in listed order.
        """
        n, j_count = self.n_frames, len(self.names)
        rot = np.broadcast_to(np.eye(3), (n, j_count, 3, 3)).copy()
        trans = np.broadcast_to(self.offsets, (n, j_count, 3)).copy()
        for j, cols in enumerate(self.channel_columns()):
            turns = []
            for name, col in zip(self.channels[j], cols):
                values = self.motion[:, col]
                if name in POSITION_CHANNELS:
                    trans[:, j, POSITION_CHANNELS.index(name)] = values
                else:
                    turns.append(_axis_matrices(name[0], values))
            if turns:
                rot[:, j] = functools.reduce(np.matmul, turns)
        return rot, trans

    def positions(self) -> np.ndarray:
        """Return world joint positions, shape (F, J, 3), in file units and axes."""
        rot, trans = self.local_transforms()
        return world_positions(self.parents, rot, trans)


def _axis_matrices(axis: str, degrees: np.ndarray) -> np.ndarray:
    """Return rotations (F, 3, 3) about the named axis ('X', 'Y' or 'Z') by ``degrees``."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., k, j] = s
    m[..., j, k] = -s
    return m


def world_positions(parents: tuple[int, ...], local_rotations: np.ndarray,
                    local_translations: np.ndarray) -> np.ndarray:
    """Return world positions (F, J, 3) of a hierarchy from its local transforms.

    Parameters
    ----------
    parents : tuple of int, parent index per joint (parents before children), -1 root
    local_rotations : ndarray, shape (F, J, 3, 3)
    local_translations : ndarray, shape (F, J, 3), the joint's origin in its parent's frame
    """
    world_rot = np.empty_like(local_rotations)
    pos = np.empty_like(local_translations)
    for j, p in enumerate(parents):
        if p < 0:
            world_rot[:, j] = local_rotations[:, j]
            pos[:, j] = local_translations[:, j]
        else:
            world_rot[:, j] = world_rot[:, p] @ local_rotations[:, j]
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", world_rot[:, p],
                                              local_translations[:, j])
    return pos


class _Tokens:
    """Whitespace tokens of the header with their 1-based line numbers."""

    def __init__(self, lines: list[str], where: str) -> None:
        self.items: list[tuple[str, int]] = []
        self.where = where
        for lineno, line in enumerate(lines, start=1):
            for tok in line.split():
                self.items.append((tok, lineno))
        self.pos = 0

    def error(self, message: str, lineno: int | None = None) -> BvhError:
        if lineno is None:
            lineno = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 1
        return BvhError(f"{self.where}, line {lineno}: {message}")

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else 1
            raise BvhError(f"{self.where}, line {last}: file ends where {what} was expected; "
                           "the file is truncated")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, lineno = self.next(f"'{word}'")
        if tok.upper() != word.upper():
            raise self.error(f"expected '{word}', found '{tok}'", lineno)
        return lineno

    def number(self, what: str) -> float:
        tok, lineno = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"{what} must be a number, found '{tok}'", lineno) from None
        if not math.isfinite(value):
            raise self.error(f"{what} is not finite: '{tok}'", lineno)
        return value


def _parse_joint_name(tokens: _Tokens, keyword_line: int) -> str:
    """Return a joint name: the rest of its line (spaces become '_'), without a '{'."""
    parts = []
    while (tok := tokens.peek()) is not None and tokens.items[tokens.pos][1] == keyword_line:
        if tok == "{":
            break
        parts.append(tokens.next("a joint name")[0])
    if not parts:
        raise tokens.error("joint has no name", keyword_line)
    return "_".join(parts)


def _parse_channels(tokens: _Tokens) -> tuple[str, ...]:
    lineno = tokens.expect("CHANNELS")
    count_tok, _ = tokens.next("the channel count")
    if not count_tok.isdigit() or int(count_tok) > 6:
        raise tokens.error(f"channel count must be 0 to 6, found '{count_tok}'", lineno)
    names = []
    for _ in range(int(count_tok)):
        tok, tok_line = tokens.next("a channel name")
        if tok.lower() not in _CHANNEL_LOOKUP:
            raise tokens.error(f"unknown channel '{tok}'; expected one of "
                               f"{', '.join(POSITION_CHANNELS + ROTATION_CHANNELS)}", tok_line)
        names.append(_CHANNEL_LOOKUP[tok.lower()])
    if len(set(names)) != len(names):
        raise tokens.error(f"channel listed twice: {' '.join(names)}", lineno)
    return tuple(names)


def _parse_offset(tokens: _Tokens) -> np.ndarray:
    tokens.expect("OFFSET")
    return np.array([tokens.number("OFFSET x"), tokens.number("OFFSET y"),
                     tokens.number("OFFSET z")])


def _parse_hierarchy(tokens: _Tokens):
    """Parse HIERARCHY ... up to MOTION; return names, parents, offsets, channels, end sites."""
    tokens.expect("HIERARCHY")
    lineno = tokens.expect("ROOT")
    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack: list[int] = []          # open joints; -2 marks an open End Site
    pending = ("ROOT", lineno, -1)
    while True:
        if pending is not None:
            kind, kw_line, parent = pending
            pending = None
            if kind == "End":
                tok, _ = tokens.next("'Site'")
                if tok.lower() != "site":
                    raise tokens.error(f"expected 'End Site', found 'End {tok}'", kw_line)
                if parent < 0:
                    raise tokens.error("End Site outside a joint", kw_line)
                tokens.expect("{")
                end_sites[parent] = _parse_offset(tokens)
                tokens.expect("}")
                continue
            name = _parse_joint_name(tokens, kw_line)
            if name in names:
                raise tokens.error(f"joint name '{name}' is used twice; names must be unique",
                                   kw_line)
            tokens.expect("{")
            names.append(name)
            parents.append(parent)
            offsets.append(_parse_offset(tokens))
            channels.append(_parse_channels(tokens) if tokens.peek() == "CHANNELS" else ())
            stack.append(len(names) - 1)
            continue
        tok, tok_line = tokens.next("'JOINT', 'End Site' or '}'")
        if tok == "}":
            if not stack:
                raise tokens.error("'}' without a matching '{'", tok_line)
            stack.pop()
            if not stack:
                break
        elif tok.upper() == "JOINT":
            if not stack:
                raise tokens.error("JOINT after the root was closed", tok_line)
            pending = ("JOINT", tok_line, stack[-1])
        elif tok.lower() == "end":
            pending = ("End", tok_line, stack[-1] if stack else -1)
        else:
            raise tokens.error(f"expected 'JOINT', 'End Site' or '}}', found '{tok}'", tok_line)
    return names, parents, offsets, channels, end_sites


def _parse_motion_header(tokens: _Tokens) -> tuple[int, float, int]:
    """Parse MOTION / Frames: / Frame Time:; return declared frames, frame time, last line."""
    tokens.expect("MOTION")
    tokens.expect("Frames:")
    count_tok, count_line = tokens.next("the frame count")
    if not count_tok.isdigit():
        raise tokens.error(f"frame count must be a whole number, found '{count_tok}'",
                           count_line)
    tokens.expect("Frame")
    tokens.expect("Time:")
    frame_time = tokens.number("Frame Time")
    last_line = tokens.items[tokens.pos - 1][1]
    if frame_time <= 0:
        raise tokens.error(f"Frame Time must be positive, found {frame_time}", last_line)
    return int(count_tok), frame_time, last_line


def _parse_frames(lines: list[str], first_lineno: int, n_channels: int,
                  where: str) -> np.ndarray:
    """Return the motion (F, C) from the data lines; the first one is ``first_lineno``."""
    rows = []
    for lineno, line in enumerate(lines, start=first_lineno):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != n_channels:
            raise BvhError(f"{where}, line {lineno}: expected {n_channels} channel values, "
                           f"found {len(parts)}; the line is truncated or the hierarchy "
                           "declares other channels")
        rows.append((lineno, parts))
    if not rows:
        raise BvhError(f"{where}: no motion data after 'Frame Time:'; the file has no frames")
    try:
        motion = np.array([p for _, p in rows], dtype=float)
    except ValueError:
        for lineno, parts in rows:
            try:
                [float(p) for p in parts]
            except ValueError:
                raise BvhError(f"{where}, line {lineno}: motion values must be numbers") from None
        raise
    bad = ~np.isfinite(motion).all(axis=1)
    if bad.any():
        lineno = rows[int(np.flatnonzero(bad)[0])][0]
        raise BvhError(f"{where}, line {lineno}: motion values must be finite numbers")
    return motion


def parse_bvh(text: str, where: str = "<bvh>") -> BvhData:
    """Return the :class:`BvhData` in BVH ``text``; ``where`` names it in error messages."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    motion_line = next((i for i, line in enumerate(lines)
                        if line.strip().upper().startswith("MOTION")), None)
    if motion_line is None:
        raise BvhError(f"{where}, line {len(lines)}: no MOTION section; the file is "
                       "truncated or not a BVH file")
    # Tokenize only up to the 'Frame Time:' line: the motion lines are parsed as rows.
    time_line = next((i for i in range(motion_line, len(lines))
                      if "time" in lines[i].lower()), len(lines) - 1)
    head = _Tokens(lines[:time_line + 1], where)
    names, parents, offsets, channels, end_sites = _parse_hierarchy(head)
    declared, frame_time, last_header_line = _parse_motion_header(head)
    if head.pos < len(head.items) and head.items[head.pos][1] == last_header_line:
        raise head.error("unexpected text after the Frame Time value", last_header_line)
    n_channels = sum(len(c) for c in channels)
    motion = _parse_frames(lines[last_header_line:], last_header_line + 1, n_channels, where)
    return BvhData(tuple(names), tuple(parents), np.array(offsets), tuple(channels), motion,
                   frame_time, end_sites, declared, "")


def read_bvh(path: str | os.PathLike) -> BvhData:
    """Return the hierarchy and motion of the BVH file at ``path``.

    Raises
    ------
    BvhError
        If the file is missing or malformed; the message gives the line number.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as stream:
            raw = stream.read()
    except FileNotFoundError:
        raise BvhError(f"BVH file {path} does not exist") from None
    except IsADirectoryError:
        raise BvhError(f"{path} is a folder, not a BVH file") from None
    # Joint names are ASCII in practice; latin-1 never fails, and a UTF-8 BOM is dropped.
    text = raw[3:].decode("latin-1") if raw.startswith(b"\xef\xbb\xbf") else raw.decode("latin-1")
    data = parse_bvh(text, where=path)
    return BvhData(data.names, data.parents, data.offsets, data.channels, data.motion,
                   data.frame_time, data.end_sites, data.declared_frames, path)
