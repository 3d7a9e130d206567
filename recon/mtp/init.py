"""The first frame (the paper's manual adjustment, Section 3), three ways.

* :func:`first_frame_from_pose_file`: a pose file as the GUI writes it
  (:func:`write_pose_file`);
* :func:`first_frame_from_3d`: 3D joint positions (camera coordinates, metres), e.g.
  from another camera; bone lengths and posture come from them, the depth is re-fitted
  to the labels because that camera's focal length may differ;
* :func:`auto_init`: a skeleton of a given height solved with the DFs, each limb's
  front/back ambiguity resolved by plausibility (:mod:`.auto`).

Pose file (JSON, ``schema_version`` 1)::

    {
      "schema_version": 1,
      "coordinates": "camera: metres, x right, y down, z forward; ...",
      "bone_lengths": {"waist": 0.105, ...},      # the 16 non-root joints: bone from
                                                 # the parent to that joint, metres
      "root_position": [x, y, z],                # pelvis, camera coordinates, metres
      "rotation_format": "rotvec",               # or "euler_zxy_deg"
      "local_rotations": {"pelvis": [..], ...}   # all 17 joints (or a list of 17):
    }                                            # rotvec: radians; euler_zxy_deg:
                                                 # our (x, y, z) degrees (recon.skeleton)

Local rotations are relative to the parent's LCS; the pelvis's is relative to the
camera axes (a subject upright and facing the camera has the pelvis rotation
``recon.camera.CAMERA_FROM_UPRIGHT``, 180 degrees about x).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..atomic import write_text_atomic
from ..camera import Camera
from ..fit import motion_from_positions, skeleton_for_positions
from ..kinematics import (forward_kinematics, matrices_from_euler,
                          matrices_from_rotvecs, rotvecs_from_matrices)
from .angles import euler_within_limits
from ..skeleton import DOF_AXES, JOINT_INDEX, JOINTS, Skeleton, default_skeleton, limits_array

POSE_SCHEMA_VERSION = 1
COORDINATES_NOTE = ("camera: metres, x right, y down, z forward; local rotations relative "
                    "to the parent's LCS, the pelvis's relative to the camera axes")
ROTATION_FORMATS = ("rotvec", "euler_zxy_deg")


class FirstFrameError(ValueError):
    """A first-frame file or array that cannot be used; the message says what to fix."""


@dataclass(frozen=True)
class FirstFrame:
    """The subject's skeleton and posture at frame 0, in camera coordinates.

    Attributes
    ----------
    skeleton : Skeleton
    root : ndarray (3,), pelvis position, metres
    rotations : ndarray (17, 3), local rotation vectors, radians (root: camera axes)
    ambiguous_limbs : tuple of str, limbs whose front/back choice was uncertain
        (auto-init only): "l_arm", "r_arm", "l_leg", "r_leg"
    source : str, how it was made
    turned_deg : float, auto-init only: how far it took the subject as turned from the
        camera for the whole clip (0: facing it; see :mod:`recon.mtp.auto`)
    height_guessed : bool, auto-init only: the skeleton's size is a default, not told, so
        "mtp+" may shrink it where the clip's jumps fall faster than gravity
        (:mod:`recon.mtp.gravity`)
    solved_from_labels : bool, auto-init only: the posture was solved from frame 0's labels,
        so its turn is a guess that "mtp+"'s walk check may overrule
        (:mod:`recon.mtp.facing`)
    """

    skeleton: Skeleton
    root: np.ndarray = field(repr=False)
    rotations: np.ndarray = field(repr=False)
    ambiguous_limbs: tuple[str, ...] = ()
    source: str = ""
    turned_deg: float = 0.0
    height_guessed: bool = False
    solved_from_labels: bool = False

    def __post_init__(self) -> None:
        root = np.array(self.root, dtype=float)
        rot = np.array(self.rotations, dtype=float)
        if root.shape != (3,) or not np.all(np.isfinite(root)) or root[2] <= 0:
            raise FirstFrameError(f"first-frame root must be (3,) with z > 0 (in front of "
                                  f"the camera), got {root}")
        if rot.shape != (len(JOINTS), 3) or not np.all(np.isfinite(rot)):
            raise FirstFrameError(f"first-frame rotations must be (17, 3) finite rotation "
                                  f"vectors, got shape {rot.shape}")
        object.__setattr__(self, "root", root)
        object.__setattr__(self, "rotations", rot)

    def positions(self) -> np.ndarray:
        """Return joint positions (17, 3) in camera coordinates, metres."""
        return forward_kinematics(self.skeleton, self.root[None], self.rotations[None])[0]


# ---------------------------------------------------------------------------- skeleton

def skeleton_from_bone_lengths(lengths: np.ndarray) -> Skeleton:
    """Return a skeleton with the default bone directions and the given lengths (17,)."""
    lengths = np.asarray(lengths, dtype=float)
    template = default_skeleton().offsets
    directions = template / np.maximum(np.linalg.norm(template, axis=1, keepdims=True), 1e-12)
    offsets = directions * lengths[:, None]
    offsets[0] = 0.0
    legs = offsets.copy()
    height = -min(legs[11, 1] + legs[12, 1] + legs[13, 1], legs[14, 1] + legs[15, 1] + legs[16, 1])
    offsets[0] = [0.0, height, 0.0]
    return Skeleton(offsets)


# --------------------------------------------------------------------------- pose file

def write_pose_file(path: str | os.PathLike, skeleton: Skeleton, root: np.ndarray,
                    rotations: np.ndarray) -> None:
    """Write a pose file (schema in the module docstring), rotations as rotation vectors."""
    data = {
        "schema_version": POSE_SCHEMA_VERSION,
        "coordinates": COORDINATES_NOTE,
        "bone_lengths": skeleton.bone_length_dict(),
        "root_position": [float(v) for v in np.asarray(root, float)],
        "rotation_format": "rotvec",
        "local_rotations": {name: [float(v) for v in r]
                            for name, r in zip(JOINTS, np.asarray(rotations, float))},
    }
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")


def _read_json(path: str | os.PathLike, what: str) -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FirstFrameError(f"{what} {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise FirstFrameError(f"{what} {path} is not valid JSON (line {exc.lineno}: "
                              f"{exc.msg})") from None


def _per_joint(value, names: tuple[str, ...], width: int, where: str) -> np.ndarray:
    """Return an (n, width) array from a {name: row} mapping or a list of rows."""
    if isinstance(value, dict):
        missing = [n for n in names if n not in value]
        unknown = sorted(set(value) - set(JOINTS))
        if missing or unknown:
            raise FirstFrameError(f"{where}: missing joints {missing}, unknown joints "
                                  f"{unknown}; use the canonical names {', '.join(JOINTS)}")
        value = [value[n] for n in names]
    try:
        arr = np.array(value, dtype=float).reshape(len(names), width)
    except (TypeError, ValueError):
        raise FirstFrameError(f"{where}: expected {len(names)} entries of {width} numbers") from None
    if not np.all(np.isfinite(arr)):
        raise FirstFrameError(f"{where}: contains NaN or infinity")
    return arr


def first_frame_from_pose_file(path: str | os.PathLike) -> FirstFrame:
    """Return the FirstFrame stored in a pose file (schema in the module docstring)."""
    data = _read_json(path, "pose file")
    where = f"pose file {path}"
    if data.get("schema_version") != POSE_SCHEMA_VERSION:
        raise FirstFrameError(f"{where}: schema_version {data.get('schema_version')!r} is not "
                              f"supported; expected {POSE_SCHEMA_VERSION}")
    for key in ("bone_lengths", "root_position", "local_rotations"):
        if key not in data:
            raise FirstFrameError(f"{where}: the key {key!r} is missing")
    lengths = _per_joint(data["bone_lengths"], JOINTS[1:], 1, f"{where}, bone_lengths")[:, 0]
    if np.any(lengths <= 0):
        raise FirstFrameError(f"{where}: bone lengths must be positive")
    fmt = data.get("rotation_format", "rotvec")
    if fmt not in ROTATION_FORMATS:
        raise FirstFrameError(f"{where}: rotation_format {fmt!r}; use one of {ROTATION_FORMATS}")
    rot = _per_joint(data["local_rotations"], JOINTS, 3, f"{where}, local_rotations")
    if fmt == "euler_zxy_deg":
        rot = rotvecs_from_matrices(matrices_from_euler(rot))
    root = _per_joint([data["root_position"]], ("root",), 3, f"{where}, root_position")[0]
    skeleton = skeleton_from_bone_lengths(np.concatenate([[0.0], lengths]))
    return FirstFrame(skeleton, root, rot, source=f"pose file {path}")


# ----------------------------------------------------------------------- 3D positions

def read_positions_3d(source) -> np.ndarray:
    """Return (17, 3) positions in canonical joint order from a JSON path, dict or array."""
    if isinstance(source, (str, os.PathLike)):
        where = f"3D file {source}"
        data = _read_json(source, "3D file")
    elif isinstance(source, dict):
        where, data = "3D positions", source
    else:
        arr = np.asarray(source, dtype=float)
        if arr.shape != (len(JOINTS), 3) or not np.all(np.isfinite(arr)):
            raise FirstFrameError(f"3D positions must be a finite (17, 3) array, got {arr.shape}")
        return arr
    if not isinstance(data, dict) or "joints" not in data or "positions" not in data:
        raise FirstFrameError(f'{where}: expected {{"joints": [...17 names...], '
                              f'"positions": [[x, y, z], ...]}}')
    names = list(data["joints"])
    unknown = [n for n in names if n not in JOINT_INDEX]
    missing = [n for n in JOINTS if n not in names]
    if unknown or missing or len(names) != len(JOINTS):
        raise FirstFrameError(f"{where}: wrong joint names (unknown {unknown}, missing "
                              f"{missing}); use the 17 canonical names {', '.join(JOINTS)}")
    rows = _per_joint(data["positions"], tuple(names), 3, f"{where}, positions")
    return rows[[names.index(n) for n in JOINTS]]


_LIMITS = limits_array()
_FREE_JOINTS = [j for j, n in enumerate(JOINTS) if DOF_AXES[n] and j > 0]
_AXIS_SLOTS = [(j, "xyz".index(a)) for j in _FREE_JOINTS for a in DOF_AXES[JOINTS[j]]]


def _unpack(params: np.ndarray) -> np.ndarray:
    """Return local rotation matrices (17, 3, 3) from packed parameters."""
    euler = np.zeros((len(JOINTS), 3))
    for k, (j, a) in enumerate(_AXIS_SLOTS):
        euler[j, a] = params[3 + k]
    local = matrices_from_euler(euler)
    local[0] = matrices_from_rotvecs(params[:3])
    return local


def _pack(local: np.ndarray) -> np.ndarray:
    euler = euler_within_limits(local)
    inner = [np.clip(euler[j, a], _LIMITS[j, a, 0], _LIMITS[j, a, 1]) for j, a in _AXIS_SLOTS]
    return np.concatenate([rotvecs_from_matrices(local[0]), inner])


def _bounds() -> tuple[np.ndarray, np.ndarray]:
    lo = [-np.inf] * 3 + [_LIMITS[j, a, 0] for j, a in _AXIS_SLOTS]
    hi = [np.inf] * 3 + [_LIMITS[j, a, 1] for j, a in _AXIS_SLOTS]
    return np.array(lo) - 1e-9, np.array(hi) + 1e-9


def _root_rotation_guess(skeleton: Skeleton, positions: np.ndarray) -> np.ndarray:
    """Return the pelvis rotation (3, 3) aligning rest hips and chest with ``positions``."""
    rest = np.array([skeleton.offsets[11], skeleton.offsets[14],
                     skeleton.offsets[1] + skeleton.offsets[2]])
    seen = positions[[11, 14, 2]] - positions[0]
    u, _, vt = np.linalg.svd(seen.T @ rest)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def fit_posture(skeleton: Skeleton, positions: np.ndarray,
                guess: np.ndarray | None = None) -> np.ndarray:
    """Return local rotation vectors (17, 3) whose FK best matches ``positions`` (17, 3).

    A bounded least-squares fit within the joint limits, root at ``positions[0]``,
    started from ``guess`` (rotation vectors) and from limbs straight and half bent
    (a straight limb hides its twist); the best fit wins.
    """
    target = np.asarray(positions, float)
    lo, hi = _bounds()

    def residual(params: np.ndarray) -> np.ndarray:
        pos = forward_kinematics(skeleton, target[:1], _unpack(params)[None])[0]
        return (pos - target).ravel()

    starts = [] if guess is None else [_pack(matrices_from_rotvecs(guess))]
    for bend in (0.0, 50.0):
        local = matrices_from_euler(np.zeros((len(JOINTS), 3)))
        local[0] = _root_rotation_guess(skeleton, target)
        start = _pack(local)
        for k, (j, a) in enumerate(_AXIS_SLOTS):
            if JOINTS[j] in ("l_elbow", "r_elbow", "l_knee", "r_knee"):
                start[3 + k] = np.sign(_LIMITS[j, a].sum()) * bend
        starts.append(start)
    best = None
    for start in starts:
        fit = least_squares(residual, np.clip(start, lo, hi), bounds=(lo, hi), x_scale="jac")
        if best is None or fit.cost < best.cost:
            best = fit
    return rotvecs_from_matrices(_unpack(best.x))


def refit_root_to_labels(skeleton: Skeleton, root: np.ndarray, rotations: np.ndarray,
                         points_2d: np.ndarray, camera: Camera) -> np.ndarray:
    """Return the pelvis position (3,) whose projection of the posture fits the labels."""
    pts = np.asarray(points_2d, float)
    seen = np.isfinite(pts).all(axis=1)
    if seen.sum() < 3:
        return np.asarray(root, float)
    rel = forward_kinematics(skeleton, np.zeros((1, 3)), rotations[None])[0]

    def residual(r: np.ndarray) -> np.ndarray:
        return (camera.project(rel[seen] + r) - pts[seen]).ravel()

    return least_squares(residual, np.asarray(root, float), x_scale=[0.1, 0.1, 1.0]).x


def first_frame_from_3d(source, points_2d_frame0: np.ndarray, camera: Camera) -> FirstFrame:
    """Return the FirstFrame fitted to 3D joint positions and re-placed in depth.

    Parameters
    ----------
    source : path of a JSON file ``{"joints": [...], "positions": [...]}``, such a dict,
        or an array (17, 3) in canonical order; camera coordinates, metres
    points_2d_frame0 : ndarray (17, 2), labels of frame 0, px, NaN where missing
    camera : Camera, the reconstructor's camera
    """
    positions = read_positions_3d(source)
    if positions[0, 2] <= 0:
        raise FirstFrameError("3D positions put the pelvis behind the camera (z <= 0); "
                              "they must be camera coordinates (z forward, metres)")
    skeleton = skeleton_for_positions(positions)
    guess = motion_from_positions(positions, 20.0, skeleton).local_rotations[0]
    rotations = fit_posture(skeleton, positions, guess)
    root = refit_root_to_labels(skeleton, positions[0], rotations, points_2d_frame0, camera)
    name = source if isinstance(source, (str, os.PathLike)) else "array"
    return FirstFrame(skeleton, root, rotations, source=f"3D positions ({name})")


def auto_init(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera,
              height: float = 1.75, skeleton: Skeleton | None = None) -> FirstFrame:
    """Return a FirstFrame solved from the labels alone (see :mod:`recon.mtp.auto`).

    ``skeleton`` gives the subject's bone lengths when they are known; without it the
    default proportions at ``height`` are used (measured: the main error of auto-init).
    """
    from .auto import solve_first_frame
    return solve_first_frame(points_2d, confidence, camera, height, skeleton=skeleton)
