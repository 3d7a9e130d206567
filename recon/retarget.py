"""Retarget mocap BVH onto our 17 joints: ground-truth positions in metres, Y up.

A *joint map* says, for each of our joints (:data:`recon.skeleton.JOINTS`), which
point of the source skeleton it is: a source joint name, or ``"A+B"`` for the
midpoint of joints A and B. It also says which file axis points up and how many
metres one file unit is. Maps come from, in this order:

1. a TOML file given by the user (``--joint-map``), format below;
2. a built-in map for the skeleton conventions in ``../shared/mocap``
   (:data:`BUILTIN_MAPS`: cgspeed MotionBuilder, cgspeed 3dsMax, cgspeed Daz, Meta fair1),
   chosen when the file has every joint of that convention's skeleton
   (:data:`BUILTIN_SIGNATURES`);
3. automatic matching for any other skeleton (:func:`guess_joint_map`): limb joints by
   name with common aliases and left/right markers (``LeftUpLeg``, ``L_Hip``, ``lThigh``,
   ``thigh_l``, ``Bip01_L_Thigh``, case-insensitive), the spine from the hierarchy.

Which source point stands for which of our joints (the rule the built-in maps follow):
pelvis = the midpoint of the two hip (thigh) joints; waist = the pivot of the lowest
spine joint (so pelvis, waist and hips sit on one rigid body, the source's pelvis, as
they do in our skeleton); chest = where the shoulders branch (the midpoint of the
collar pivots when the collars rotate the shoulders); neck = the first neck joint
above the chest that is not at the chest; head = the head joint; shoulder = the
upper-arm joint (not the collar); elbow; wrist; hip = thigh joint; knee; ankle.
These choices keep every bone rigid where the source skeleton allows it, and the
fit of our skeleton close (a waist higher up the spine would move against the hips
whenever the lower back bends: 4 cm of error on CMU 131_01 instead of 1 cm).

Units: cgspeed CMU files are in CMU units (1 unit = 0.0564 m, mocap.cs.cmu.edu FAQ),
Daz files in cm. Where units are unknown (Meta, unseen skeletons) the scale is
inferred: the first of m, cm, mm, inch, CMU units that puts ankle-to-head between
1.2 and 2.1 m, else a scale that makes it 1.75 m (:attr:`Retargeted.units_note` says
which).

TOML joint map format (``schema_version = 1``; a commented example ships as
``recon/data/joint_map_mixamo.toml``)::

    schema_version = 1
    up = "y"            # file axis that points up: "x", "y", "z", "-x", "-y" or "-z"
    units_m = 0.01      # metres per file unit; "auto" (or omitted) infers it
    [joints]            # every one of our 17 joints
    pelvis = "Hips"
    waist = "Spine"
    chest = "Spine2"
    neck = "Neck"
    head = "Head"
    l_shoulder = "LeftArm"
    l_elbow = "LeftForeArm"
    l_wrist = "LeftHand"
    # ... r_shoulder, r_elbow, r_wrist, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle
    # a point between two joints: chest = "LeftShoulder+RightShoulder"
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field

import numpy as np

from .bvh import BvhData
from .retarget_names import guess_joint_specs
from .skeleton import JOINT_INDEX, JOINTS, PARENTS

CMU_UNIT_M = 0.0564
"""Metres per length unit of the cgspeed CMU BVH conversions (mocap.cs.cmu.edu FAQ)."""

UNIT_CANDIDATES_M: tuple[tuple[str, float], ...] = (
    ("m", 1.0), ("cm", 0.01), ("mm", 0.001), ("inch", 0.0254), ("CMU units", CMU_UNIT_M))
PLAUSIBLE_HEIGHT_M = (1.2, 2.1)
FALLBACK_HEIGHT_M = 1.75


class RetargetError(ValueError):
    """A skeleton that cannot be mapped onto our joints; the message says what to do."""


@dataclass(frozen=True)
class JointMap:
    """Which source point each of our joints is, the up axis, and the unit.

    Attributes
    ----------
    joints : dict {our joint name: source spec}, a spec is a joint name or "A+B"
    up : str, the file axis pointing up: "x", "y", "z" with an optional "-"
    units_m : float or None, metres per file unit; None = infer from the height
    name : str, where the map came from (convention name or file path)
    """

    joints: dict
    up: str = "y"
    units_m: float | None = None
    name: str = "custom"

    def __post_init__(self) -> None:
        missing = [j for j in JOINTS if j not in self.joints]
        unknown = [j for j in self.joints if j not in JOINT_INDEX]
        if missing or unknown:
            raise RetargetError(f"joint map {self.name}: missing {missing}, unknown {unknown}; "
                                f"it must give exactly our 17 joints {', '.join(JOINTS)}")
        if self.up.lstrip("+-").lower() not in ("x", "y", "z"):
            raise RetargetError(f"joint map {self.name}: up must be x, y, z, -x, -y or -z, "
                                f"got {self.up!r}")
        if self.units_m is not None and not self.units_m > 0:
            raise RetargetError(f"joint map {self.name}: units_m must be positive, "
                                f"got {self.units_m}")

    def source_names(self) -> set[str]:
        """Return every source joint name the map uses."""
        return {n for spec in self.joints.values() for n in spec.split("+")}


def _map(pelvis, waist, chest, neck, head, arm, hip, side, up="y", units=None, name=""):
    """Build a :class:`JointMap` from per-side name patterns ('{L}' = side word)."""
    joints = {"pelvis": pelvis, "waist": waist, "chest": chest, "neck": neck, "head": head}
    for ours, words in (("l", side[0]), ("r", side[1])):
        for part, pattern in zip(("shoulder", "elbow", "wrist"), arm):
            joints[f"{ours}_{part}"] = pattern.format(S=words[0], s=words[1])
        for part, pattern in zip(("hip", "knee", "ankle"), hip):
            joints[f"{ours}_{part}"] = pattern.format(S=words[0], s=words[1])
    return JointMap(joints, up, units, name)


_LR = (("Left", "l"), ("Right", "r"))
BUILTIN_MAPS: dict[str, JointMap] = {
    "cgspeed MotionBuilder (CMU)": _map(
        "LeftUpLeg+RightUpLeg", "LowerBack", "Spine1", "Neck1", "Head",
        ("{S}Arm", "{S}ForeArm", "{S}Hand"), ("{S}UpLeg", "{S}Leg", "{S}Foot"), _LR,
        units=CMU_UNIT_M, name="cgspeed MotionBuilder (CMU)"),
    "cgspeed 3dsMax (CMU)": _map(
        "LeftHip+RightHip", "lowerback", "Chest2", "Neck", "Head",
        ("{S}Shoulder", "{S}Elbow", "{S}Wrist"), ("{S}Hip", "{S}Knee", "{S}Ankle"), _LR,
        units=CMU_UNIT_M, name="cgspeed 3dsMax (CMU)"),
    "cgspeed Daz (CMU)": _map(
        "lThigh+rThigh", "abdomen", "chest", "neck", "head",
        ("{s}Shldr", "{s}ForeArm", "{s}Hand"), ("{s}Thigh", "{s}Shin", "{s}Foot"), _LR,
        units=0.01, name="cgspeed Daz (CMU)"),
    # Meta's collars (LeftShoulder) rotate, moving the upper arm joints relative to
    # Spine3 by up to 19 %; the midpoint of the collar pivots keeps them within 1.4 %.
    "Meta fair1 (Z-up)": _map(
        "LeftUpLeg+RightUpLeg", "Spine", "LeftShoulder+RightShoulder", "Neck", "Head",
        ("{S}Arm", "{S}ForeArm", "{S}Hand"), ("{S}UpLeg", "{S}Leg", "{S}Foot"), _LR,
        up="z", name="Meta fair1 (Z-up)"),
}
"""Built-in joint maps, tried in this order; one is used when its convention's signature
joints (:data:`BUILTIN_SIGNATURES`) are all in the file."""


def _sided(*patterns: str) -> frozenset:
    return frozenset(p.format(S=S, s=s) for p in patterns for S, s in _LR)


BUILTIN_SIGNATURES: dict[str, frozenset] = {
    "cgspeed MotionBuilder (CMU)": frozenset({"Hips", "LHipJoint", "RHipJoint", "LowerBack",
                                              "Spine", "Spine1", "Neck", "Neck1", "Head"})
    | _sided("{S}Shoulder", "{S}Arm", "{S}ForeArm", "{S}Hand", "{S}UpLeg", "{S}Leg",
             "{S}Foot", "{S}ToeBase"),
    "cgspeed 3dsMax (CMU)": frozenset({"Hips", "LHipJoint", "RHipJoint", "lowerback", "Chest",
                                       "Chest2", "lowerneck", "Neck", "Head"})
    | _sided("{S}Collar", "{S}Shoulder", "{S}Elbow", "{S}Wrist", "{S}Hip", "{S}Knee",
             "{S}Ankle", "{S}Toe"),
    "cgspeed Daz (CMU)": frozenset({"hip", "abdomen", "chest", "neck", "head"})
    | _sided("{s}Collar", "{s}Shldr", "{s}ForeArm", "{s}Hand", "{s}Buttock", "{s}Thigh",
             "{s}Shin", "{s}Foot"),
    "Meta fair1 (Z-up)": frozenset({"Hips", "Spine", "Spine1", "Spine2", "Spine3", "Neck",
                                    "Head"})
    | _sided("{S}Shoulder", "{S}Arm", "{S}ForeArm", "{S}Hand", "{S}HandEnd",
             "{S}HandThumb1", "{S}UpLeg", "{S}Leg", "{S}Foot", "{S}ToeBase"),
}
"""The joints (from ../shared/mocap/PROVENANCE.md) whose presence identifies a convention;
a skeleton that merely shares the common names (Mixamo, LAFAN1, ...) is guessed instead."""


def read_joint_map(path: str | os.PathLike) -> JointMap:
    """Return the joint map in a TOML file (format in this module's docstring)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as stream:
            data = tomllib.load(stream)
    except FileNotFoundError:
        raise RetargetError(f"joint map {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise RetargetError(f"joint map {path} is not valid TOML: {exc}") from None
    if data.get("schema_version", 1) != 1:
        raise RetargetError(f"joint map {path}: schema_version {data['schema_version']} "
                            "is not supported; this version reads 1")
    joints = data.get("joints")
    if not isinstance(joints, dict) or not all(isinstance(v, str) for v in joints.values()):
        raise RetargetError(f"joint map {path}: needs a [joints] table of "
                            "our joint = \"source joint\" lines")
    units = data.get("units_m", "auto")
    if units == "auto":
        units = None
    elif not isinstance(units, (int, float)):
        raise RetargetError(f"joint map {path}: units_m must be a number or \"auto\"")
    return JointMap(dict(joints), str(data.get("up", "y")), units, path)


def select_joint_map(bvh: BvhData) -> JointMap:
    """Return the built-in map that fits ``bvh``'s joint names, else a guessed one."""
    names = set(bvh.names)
    for key, joint_map in BUILTIN_MAPS.items():
        if joint_map.source_names() <= names and BUILTIN_SIGNATURES[key] <= names:
            return _with_data_chest(bvh, joint_map)
    return guess_joint_map(bvh)


def _with_data_chest(bvh: BvhData, joint_map: JointMap) -> JointMap:
    """Return ``joint_map`` with the chest the data asks for.

    Where this clip's collars rotate the shoulders (or keep still, unlike the clip the
    map was made from), the chest is the point that keeps the shoulder bones rigid:
    the collar pivots' midpoint or the joint they branch from.
    """
    specs, missing = guess_joint_specs(bvh.names, bvh.parents, bvh.offsets, bvh.positions())
    chest = specs.get("chest")
    if missing or chest is None or chest == joint_map.joints["chest"]:
        return joint_map
    return JointMap({**joint_map.joints, "chest": chest}, joint_map.up, joint_map.units_m,
                    joint_map.name)


def guess_joint_map(bvh: BvhData) -> JointMap:
    """Return a joint map for an unseen skeleton from its names and hierarchy.

    Raises
    ------
    RetargetError
        Naming our joints it could not find, and pointing to the TOML joint map.
    """
    positions = bvh.positions()
    specs, missing = guess_joint_specs(bvh.names, bvh.parents, bvh.offsets, positions)
    if missing:
        where = bvh.source or "the BVH file"
        raise RetargetError(
            f"{where}: could not tell which joints are our {', '.join(missing)} "
            f"(the file has {', '.join(bvh.names)}); write a TOML joint map (format in "
            "the recon.retarget docstring) and pass it with --joint-map")
    joint_map = JointMap(specs, "y", None, f"guessed from the names in {bvh.source or 'the file'}")
    mapped = mapped_positions(positions, bvh.names, joint_map)
    joint_map = JointMap(specs, data_up_axis(mapped), None, joint_map.name)
    bones = np.linalg.norm(mapped[:, 1:] - mapped[:, list(PARENTS[1:])], axis=2)
    size = np.ptp(mapped.reshape(-1, 3), axis=0).max() or 1.0
    short = [JOINTS[j + 1] for j in np.flatnonzero(np.median(bones, axis=0) < 0.01 * size)]
    if short:
        raise RetargetError(
            f"{bvh.source or 'the BVH file'}: the guessed joint map gives bones of zero length "
            f"ending at {', '.join(short)} ({specs}); write a TOML joint map (format in the "
            "recon.retarget docstring) and pass it with --joint-map")
    return joint_map


def up_rotation(up: str) -> np.ndarray:
    """Return the rotation (3, 3) taking the file's ``up`` axis to +Y (a proper rotation)."""
    sign = -1.0 if up.startswith("-") else 1.0
    axis = "xyz".index(up.lstrip("+-").lower())
    src = np.zeros(3)
    src[axis] = sign
    target = np.array([0.0, 1.0, 0.0])
    if np.allclose(src, target):
        return np.eye(3)
    if np.allclose(src, -target):
        return np.diag([1.0, -1.0, -1.0])     # half turn about X
    k = np.cross(src, target)                  # quarter turn about k
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + kx + kx @ kx


def mapped_positions(positions: np.ndarray, names: tuple[str, ...],
                     joint_map: JointMap) -> np.ndarray:
    """Return our 17 joints (F, 17, 3) picked from source positions (F, J, 3), file units."""
    index = {n: i for i, n in enumerate(names)}
    missing = sorted(n for n in joint_map.source_names() if n not in index)
    if missing:
        raise RetargetError(f"joint map {joint_map.name} names joints the file lacks: "
                            f"{missing}; write a TOML joint map (see recon.retarget)")
    cols = []
    for joint in JOINTS:
        parts = [index[n] for n in joint_map.joints[joint].split("+")]
        cols.append(positions[:, parts].mean(axis=1))
    return np.stack(cols, axis=1)


def standing_height(positions: np.ndarray) -> float:
    """Return ankle-to-head height (any unit) from our 17 joints' median bone lengths.

    Sum of the median lengths of the leg (hip-knee-ankle, mean of both sides), the
    vertical drop from the pelvis to the hips, and the spine (pelvis-waist-chest-neck-
    head): the height of the subject standing straight, whatever the clip does.
    """
    bones = np.linalg.norm(positions[:, 1:] - positions[:, list(PARENTS[1:])], axis=2)
    length = dict(zip(JOINTS[1:], np.nanmedian(bones, axis=0)))
    leg = np.mean([length["l_knee"] + length["l_ankle"], length["r_knee"] + length["r_ankle"]])
    hip_drop = np.nanmedian(positions[:, 0, 1] - positions[:, [11, 14], 1].mean(axis=1))
    spine = length["waist"] + length["chest"] + length["neck"] + length["head"]
    return float(leg + max(hip_drop, 0.0) + spine)


def infer_units(height_units: float) -> tuple[float, str]:
    """Return (metres per unit, note) making ``height_units`` a plausible standing height."""
    low, high = PLAUSIBLE_HEIGHT_M
    for name, scale in UNIT_CANDIDATES_M:
        if low <= height_units * scale <= high:
            return scale, f"units inferred: {name} (standing height {height_units * scale:.2f} m)"
    scale = FALLBACK_HEIGHT_M / height_units
    return scale, (f"units unknown: no common unit gives a height in {low}-{high} m; "
                   f"scaled to {FALLBACK_HEIGHT_M} m ({scale:.5g} m per unit)")


@dataclass(frozen=True)
class Retargeted:
    """Our 17 joints from a mocap file.

    Attributes
    ----------
    positions : ndarray, shape (F, 17, 3), metres, Y-up world (right-handed)
    fps : float
    joint_map : JointMap, the map used
    units_m : float, metres per file unit used
    units_note : str, how the unit (and, for built-in maps, the up axis) was chosen, and
        whether the file was mirrored
    """

    positions: np.ndarray = field(repr=False)
    fps: float
    joint_map: JointMap
    units_m: float
    units_note: str


def data_up_axis(ours_file_axes: np.ndarray) -> str:
    """Return the file axis ('y', '-z', ...) nearest the median ankles-to-head direction.

    Parameters
    ----------
    ours_file_axes : ndarray, shape (F, 17, 3), our joints in the file's axes
    """
    p = ours_file_axes
    v = np.median(p[:, JOINT_INDEX["head"]] - p[:, [JOINT_INDEX["l_ankle"],
                                                    JOINT_INDEX["r_ankle"]]].mean(axis=1), axis=0)
    axis = int(np.argmax(np.abs(v)))
    return ("-" if v[axis] < 0 else "") + "xyz"[axis]


def knees_forward_fraction(positions: np.ndarray, min_votes: int = 50) -> float:
    """Return the share of bent-knee frames whose knee points forward (1.0 if too few).

    Forward is hip line x up, which holds in a right-handed Y-up world; a knee always
    bends so that it points forward, so a share near 0 means the file is left-handed
    (mirrored). Knees bent less than 10 degrees do not vote.

    Parameters
    ----------
    positions : ndarray, shape (F, 17, 3), Y up
    """
    p = positions
    forward = np.cross(p[:, JOINT_INDEX["l_hip"]] - p[:, JOINT_INDEX["r_hip"]], [0.0, 1.0, 0.0])
    votes = []
    for side in ("l", "r"):
        hip, knee, ankle = (p[:, JOINT_INDEX[f"{side}_{j}"]] for j in ("hip", "knee", "ankle"))
        axis = (ankle - hip) / np.maximum(np.linalg.norm(ankle - hip, axis=1, keepdims=True),
                                          1e-12)
        out = (knee - hip) - np.sum((knee - hip) * axis, axis=1, keepdims=True) * axis
        thigh = np.maximum(np.linalg.norm(knee - hip, axis=1), 1e-12)
        bent = np.linalg.norm(out, axis=1) / thigh > np.sin(np.radians(10.0))
        votes.append(np.sum(out * forward, axis=1)[bent] > 0)
    votes = np.concatenate(votes)
    return float(votes.mean()) if votes.size >= min_votes else 1.0


def retarget_positions(positions: np.ndarray, names: tuple[str, ...], fps: float,
                       joint_map: JointMap) -> Retargeted:
    """Return our joints in metres, Y up, from source world positions (F, J, 3) in file units.

    A built-in map's up axis and unit are checked against the data: a file of a known
    convention that was re-exported Z-up or rescaled is still read right (and the
    note says so). A TOML map is taken as written.
    """
    mapped = mapped_positions(positions, names, joint_map)
    builtin = joint_map.name in BUILTIN_MAPS
    up, notes = joint_map.up, []
    if builtin and data_up_axis(mapped) != up.lstrip("+"):
        up = data_up_axis(mapped)
        notes.append(f"up axis {up} from the data, not {joint_map.up} as {joint_map.name}")
    ours = mapped @ up_rotation(up).T
    if knees_forward_fraction(ours) < 0.2:
        ours = ours * [-1.0, 1.0, 1.0]
        notes.append("mirrored: the knees bent backwards, so the file's axes are left-handed")
    low, high = PLAUSIBLE_HEIGHT_M
    scale = joint_map.units_m
    if scale is not None and builtin and not low <= standing_height(ours) * scale <= high:
        scale = None
        notes.append(f"the {joint_map.name} unit gives an implausible height")
    if scale is not None:
        notes.append(f"units from the joint map {joint_map.name}: {scale:g} m per unit")
    else:
        scale, note = infer_units(standing_height(ours))
        notes.append(note)
    return Retargeted(ours * scale, fps, joint_map, scale, "; ".join(notes))


def retarget(bvh: BvhData, joint_map: JointMap | None = None) -> Retargeted:
    """Return the ground-truth positions of our 17 joints from a BVH file's motion."""
    joint_map = select_joint_map(bvh) if joint_map is None else joint_map
    return retarget_positions(bvh.positions(), bvh.names, bvh.fps, joint_map)


def tpose_frames(positions: np.ndarray, max_angle_deg: float = 25.0) -> np.ndarray:
    """Return a mask (F,) of frames in a T-pose: arms out sideways, legs straight down.

    Parameters
    ----------
    positions : ndarray, shape (F, 17, 3), Y-up world
    max_angle_deg : float, largest angle of an arm segment from the shoulder line and of
        a leg segment from straight down
    """
    p = np.asarray(positions, dtype=float)
    cos_max = np.cos(np.radians(max_angle_deg))

    def direction(child: str, parent: str) -> np.ndarray:
        v = p[:, JOINT_INDEX[child]] - p[:, JOINT_INDEX[parent]]
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)

    across = direction("l_shoulder", "r_shoulder")
    checks = [np.einsum("fi,fi->f", direction(c, par), sign * across) > cos_max
              for sign, chain in ((1, ("l_shoulder", "l_elbow", "l_wrist")),
                                  (-1, ("r_shoulder", "r_elbow", "r_wrist")))
              for par, c in zip(chain, chain[1:])]
    down = np.array([0.0, -1.0, 0.0])
    checks += [direction(c, par) @ down > cos_max
               for chain in (("l_hip", "l_knee", "l_ankle"), ("r_hip", "r_knee", "r_ankle"))
               for par, c in zip(chain, chain[1:])]
    level = np.abs(across[:, 1]) < np.sin(np.radians(max_angle_deg))
    return np.logical_and.reduce(checks + [level])


BLEND_SPEED_M_S = 10.0
"""After a leading T-pose, frames in which a joint moves faster than this are the
conversion's blend into the motion (10_01's wrist: 23, 21 and 15 m/s, then 6), not motion."""


def leading_tpose_count(positions: np.ndarray, max_angle_deg: float = 25.0,
                        fps: float | None = None) -> int:
    """Return how many frames at the start of the clip are a T-pose (0 if none).

    With ``fps``, the frames right after the T-pose in which a joint moves faster than
    :data:`BLEND_SPEED_M_S` (positions in metres) count too: some conversions blend from
    the T-pose into the motion within a few frames.
    """
    mask = tpose_frames(positions, max_angle_deg)
    not_t = np.flatnonzero(~mask)
    count = int(not_t[0]) if not_t.size else int(mask.size)
    if fps is not None and 0 < count < mask.size:
        p = np.asarray(positions, dtype=float)
        speed = np.linalg.norm(np.diff(p[count - 1:], axis=0), axis=2).max(axis=1) * fps
        # speed[i]: from frame count-1+i to count+i; keep from the first frame that
        # moves on slowly (the blend's last frame is where the motion starts)
        slow = np.flatnonzero(speed <= BLEND_SPEED_M_S)
        count += max(int(slow[0]) - 1, 0) if slow.size else 0
    return count
