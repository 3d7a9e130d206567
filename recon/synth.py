"""Synthesized input (the paper's Section 3): mocap projected to 2D tracks, with truth.

:func:`synthesize` reads a mocap BVH, skips its leading T-pose, resamples it to the
target frame rate (slerp of every source joint's local rotation, so bones stay
rigid), retargets it to our 17 joints (:mod:`recon.retarget`), fits our skeleton to
it (:mod:`recon.fit`) and takes the fitted motion as the truth: its bone lengths are
exactly constant and it is exactly what ``--bvh-out`` writes. A camera placed by
:func:`camera_for_clip` looks at the subject; the truth is projected to pixels, given
Gaussian noise and randomly dropped labels.

Camera placement (:func:`camera_for_clip`, shared with the video renderer):

* it aims at the centre of the box that holds every joint over the whole clip;
* azimuth 0 puts it in front of the subject as it faces at the first frame
  (forward = hip line x up); positive azimuth moves it towards the subject's left;
  positive elevation raises it; the image is upright (no roll);
* default distance: the nearest distance (from 1.5 m out) at which every joint of
  every frame projects inside the image with a margin of :data:`MARGIN_FRACTION` of
  the image size on every side;
* default focal length: :func:`recon.camera.focal_from_fov` (60 degrees horizontal).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from .atomic import write_text_atomic
from .bvh import BvhData, read_bvh, world_positions
from .camera import DEFAULT_HEIGHT, DEFAULT_WIDTH, Camera, focal_from_fov, look_at
from .fit import fit_errors, motion_from_positions
from .kinematics import matrices_from_rotvecs, rotvecs_from_matrices
from .motion import Motion
from .retarget import (JointMap, Retargeted, leading_tpose_count, read_joint_map,
                       retarget_positions, select_joint_map)
from .skeleton import JOINT_INDEX, JOINTS, PARENTS
from .tracks import Tracks

MARGIN_FRACTION = 0.10
"""Default camera distance keeps every joint this fraction of the image size from the edges."""
MIN_DEPTH_M = 0.1
"""Joints nearer the camera than this (or behind it) make the clip unusable."""


class SynthError(ValueError):
    """Inputs that cannot be synthesized; the message says what to change."""


class CameraInPathError(SynthError):
    """The subject comes within :data:`MIN_DEPTH_M` of the camera, or behind it."""


@dataclass(frozen=True)
class SynthResult:
    """A synthesized clip: what the reconstructor sees, and the truth.

    Attributes
    ----------
    tracks : Tracks, noisy 2D labels (confidence 0 where dropped or outside the image)
    points_clean : ndarray, shape (F, 17, 2), pixels, noise-free projections of the truth
    camera : Camera, the true camera (pose: camera_from_world)
    positions_world : ndarray, shape (F, 17, 3), metres, Y-up world, the truth
    positions_camera : ndarray, shape (F, 17, 3), metres, camera coordinates, the truth
    motion : Motion, the truth as our skeleton's motion (world coordinates)
    info : dict, provenance and fit quality (source, joint map, skipped frames, errors)
    """

    tracks: Tracks
    points_clean: np.ndarray = field(repr=False)
    camera: Camera
    positions_world: np.ndarray = field(repr=False)
    positions_camera: np.ndarray = field(repr=False)
    motion: Motion
    info: dict = field(default_factory=dict)

    def truth_dict(self) -> dict:
        """Return the truth JSON content (keys described in :func:`write_truth`)."""
        return {
            "joints": list(JOINTS),
            "fps": self.tracks.fps,
            "camera": self.camera.to_dict(),
            "positions_camera": np.round(self.positions_camera, 6).tolist(),
            "bone_lengths": self.motion.skeleton.bone_length_dict(),
            "points_2d_clean": np.round(self.points_clean, 4).tolist(),
            "positions_world": np.round(self.positions_world, 6).tolist(),
            "skeleton_offsets": np.round(self.motion.skeleton.offsets, 6).tolist(),
            **self.info,
        }


def resample_transforms(rotations: np.ndarray, translations: np.ndarray, source_fps: float,
                        fps: float, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Return local rotations and translations resampled to ``fps`` from frame ``start``.

    Rotations are slerped, translations interpolated linearly.

    Parameters
    ----------
    rotations : ndarray, shape (F, J, 3, 3)
    translations : ndarray, shape (F, J, 3)
    source_fps, fps : float, frames per second of the input and of the output
    start : int, first source frame used (time 0 of the output)
    """
    n = rotations.shape[0]
    duration = (n - 1 - start) / source_fps
    times = np.arange(0.0, duration + 1e-9, 1.0 / fps)
    pos = start + times * source_fps
    i0 = np.minimum(np.floor(pos).astype(int), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    a = (pos - i0)[:, None]
    r0, r1 = rotations[i0], rotations[i1]
    rel = rotvecs_from_matrices(np.swapaxes(r0, -1, -2) @ r1)
    rot = r0 @ matrices_from_rotvecs(a[..., None] * rel)
    trans = translations[i0] * (1 - a[..., None]) + translations[i1] * a[..., None]
    return rot, trans


def _facing_azimuth_deg(positions_world: np.ndarray) -> float:
    """Return the world azimuth (deg, from +Z towards +X) the subject faces at frame 0."""
    hips = positions_world[0, JOINT_INDEX["l_hip"]] - positions_world[0, JOINT_INDEX["r_hip"]]
    forward = np.cross(hips, [0.0, 1.0, 0.0])
    if np.hypot(forward[0], forward[2]) < 1e-9:
        return 0.0
    return math.degrees(math.atan2(forward[0], forward[2]))


def _aim_point(positions_world: np.ndarray) -> np.ndarray:
    """Return the centre (3,) of the box holding every joint of every frame."""
    flat = positions_world.reshape(-1, 3)
    return (flat.min(axis=0) + flat.max(axis=0)) / 2.0


def _inside(camera: Camera, positions_world: np.ndarray, margin: float) -> bool:
    pts = camera.camera_points_from_world(positions_world.reshape(-1, 3))
    if np.any(pts[:, 2] < MIN_DEPTH_M):
        return False
    px = camera.project(pts)
    mx, my = margin * camera.width, margin * camera.height
    return bool(np.all((px[:, 0] >= mx) & (px[:, 0] <= camera.width - 1 - mx)
                       & (px[:, 1] >= my) & (px[:, 1] <= camera.height - 1 - my)))


def camera_for_clip(positions_world: np.ndarray, distance: float | None = None,
                    azimuth: float = 0.0, elevation: float = 5.0,
                    focal_px: float | None = None, width: int = DEFAULT_WIDTH,
                    height: int = DEFAULT_HEIGHT) -> Camera:
    """Return the camera that films a clip (placement rules in the module docstring).

    Parameters
    ----------
    positions_world : ndarray, shape (F, 17, 3), metres, Y-up world
    distance : float, optional, metres from the aim point; default: nearest that fits
    azimuth : float, degrees, 0 = in front of the subject at frame 0, + = its left
    elevation : float, degrees above the horizontal
    focal_px : float, optional, focal length in pixels; default 60 degrees horizontal FOV
    width, height : int, image size in pixels
    """
    p = np.asarray(positions_world, dtype=float)
    if p.ndim != 3 or p.shape[1:] != (len(JOINTS), 3) or not np.all(np.isfinite(p)):
        raise SynthError(f"positions must be finite with shape (F, 17, 3), got {p.shape}")
    focal = focal_from_fov(width) if focal_px is None else float(focal_px)
    target = _aim_point(p)
    world_azimuth = _facing_azimuth_deg(p) + azimuth

    def camera_at(d: float) -> Camera:
        return Camera(focal, width, height,
                      camera_from_world=look_at(target, d, world_azimuth, elevation))

    if distance is not None:
        if not distance > 0:
            raise SynthError(f"camera distance must be positive, got {distance}")
        return camera_at(float(distance))
    near, far = 1.5, 1.5
    while not _inside(camera_at(far), p, MARGIN_FRACTION):
        near, far = far, far * 1.25
        if far > 1000.0:
            raise SynthError("no camera distance up to 1 km keeps the clip in the image; "
                             "check the focal length and the clip's units")
    if far == 1.5:
        return camera_at(far)
    for _ in range(30):
        mid = (near + far) / 2.0
        near, far = (near, mid) if _inside(camera_at(mid), p, MARGIN_FRACTION) else (mid, far)
    return camera_at(far)


def _source_positions(bvh: BvhData, joint_map: JointMap, fps: float,
                      keep_tpose: bool) -> tuple[Retargeted, int, float]:
    """Return retargeted positions at ``fps``, skipped T-pose frames and bone spread."""
    rot, trans = bvh.local_transforms()
    full = retarget_positions(world_positions(bvh.parents, rot, trans), bvh.names,
                              bvh.fps, joint_map)
    skip = 0 if keep_tpose else leading_tpose_count(full.positions, fps=bvh.fps)
    if skip >= bvh.n_frames - 1:
        raise SynthError(f"{bvh.source}: every frame is a T-pose; nothing to synthesize "
                         "(use keep_tpose / --keep-tpose to use them anyway)")
    rot, trans = resample_transforms(rot, trans, bvh.fps, fps, start=skip)
    moved = retarget_positions(world_positions(bvh.parents, rot, trans), bvh.names, fps,
                               joint_map)
    # The unit is chosen once, from the whole clip, not again from the part kept.
    moved = Retargeted(moved.positions / moved.units_m * full.units_m, fps, joint_map,
                       full.units_m, full.units_note)
    return moved, skip, bone_length_spread(full.positions[skip:])


def bone_length_spread(positions: np.ndarray) -> dict:
    """Return {joint: largest relative deviation of its bone length from the median}."""
    bones = np.linalg.norm(positions[:, 1:] - positions[:, list(PARENTS[1:])], axis=2)
    med = np.median(bones, axis=0)
    spread = np.abs(bones - med).max(axis=0) / np.maximum(med, 1e-12)
    return {name: float(s) for name, s in zip(JOINTS[1:], spread)}


def _in_image(points: np.ndarray, camera: Camera) -> np.ndarray:
    """Return a mask (...) of pixel positions (..., 2) inside the image."""
    return ((points[..., 0] >= 0) & (points[..., 0] <= camera.width - 1)
            & (points[..., 1] >= 0) & (points[..., 1] <= camera.height - 1))


def _observe(clean: np.ndarray, camera: Camera, fps: float, noise_px: float,
             drop_rate: float, seed: int) -> Tracks:
    rng = np.random.default_rng(seed)
    noisy = clean + rng.normal(0.0, noise_px, size=clean.shape) if noise_px > 0 else clean.copy()
    seen = (rng.random(clean.shape[:2]) >= drop_rate) & _in_image(noisy, camera)
    noisy[~seen] = np.nan
    return Tracks(noisy, seen.astype(float), camera.width, camera.height, fps)


def _check_options(fps: float, noise_px: float, drop_rate: float) -> None:
    if not (fps > 0 and math.isfinite(fps)):
        raise SynthError(f"fps must be a positive number, got {fps}")
    if not noise_px >= 0:
        raise SynthError(f"label noise must be >= 0 px, got {noise_px}")
    if not 0 <= drop_rate < 1:
        raise SynthError(f"drop rate must be in [0, 1), got {drop_rate}")


def synthesize(bvh_path: str | os.PathLike, fps: float = 20.0, distance: float | None = None,
               azimuth: float = 0.0, elevation: float = 5.0, focal_px: float | None = None,
               noise_px: float = 0.0, drop_rate: float = 0.0, seed: int = 0,
               joint_map: JointMap | str | os.PathLike | None = None,
               keep_tpose: bool = False, width: int = DEFAULT_WIDTH,
               height: int = DEFAULT_HEIGHT) -> SynthResult:
    """Return the synthesized 2D tracks and truth of a mocap clip.

    Parameters
    ----------
    bvh_path : mocap BVH file (any convention :mod:`recon.retarget` knows)
    fps : output frame rate
    distance, azimuth, elevation, focal_px, width, height : camera, see :func:`camera_for_clip`
    noise_px : standard deviation of the Gaussian label noise, pixels
    drop_rate : probability that a label is missing in a frame
    seed : seed of the noise and drop generator
    joint_map : a JointMap, a TOML joint map path, or None to choose automatically
    keep_tpose : keep the leading T-pose frames (skipped by default)
    """
    _check_options(fps, noise_px, drop_rate)
    bvh = read_bvh(bvh_path)
    if isinstance(joint_map, (str, os.PathLike)):
        joint_map = read_joint_map(joint_map)
    joint_map = select_joint_map(bvh) if joint_map is None else joint_map
    source, skipped, spread = _source_positions(bvh, joint_map, fps, keep_tpose)
    motion = motion_from_positions(source.positions, fps)
    errors = fit_errors(motion, source.positions)
    world = motion.positions()
    camera = camera_for_clip(world, distance, azimuth, elevation, focal_px, width, height)
    cam_points = camera.camera_points_from_world(world)
    if np.any(cam_points[..., 2] < MIN_DEPTH_M):
        frame = int(np.flatnonzero((cam_points[..., 2] < MIN_DEPTH_M).any(axis=1))[0])
        raise CameraInPathError(f"{bvh_path}: at frame {frame} the subject is behind or "
                                f"within {MIN_DEPTH_M} m of the camera; increase --distance or "
                                "leave it out for the automatic distance")
    clean = camera.project(cam_points)
    tracks = _observe(clean, camera, fps, noise_px, drop_rate, seed)
    centre = camera.camera_from_world[:3, :3].T @ -camera.camera_from_world[:3, 3]
    info = {"source": os.fspath(bvh_path), "source_fps": bvh.fps,
            "source_frames": bvh.n_frames, "skipped_tpose_frames": skipped,
            "joint_map": joint_map.name, "units_m_per_unit": source.units_m,
            "units_note": source.units_note,
            "fit_max_error_m": float(errors.max()), "fit_mean_error_m": float(errors.mean()),
            "fit_p99_error_m": float(np.percentile(errors.max(axis=1), 99)),
            "source_bone_length_spread": spread,
            "labels_outside_image": int(np.sum(~_in_image(clean, camera))),
            "camera_position_world": centre.tolist(),
            "camera_distance_m": float(np.linalg.norm(centre - _aim_point(world))),
            "options": {"fps": fps, "distance": distance, "azimuth": azimuth,
                        "elevation": elevation, "focal_px": focal_px, "noise_px": noise_px,
                        "drop_rate": drop_rate, "seed": seed, "keep_tpose": keep_tpose}}
    return SynthResult(tracks, clean, camera, world, cam_points, motion, info)


def write_truth(path: str | os.PathLike, result: SynthResult) -> None:
    """Write the truth JSON of a synthesized clip, atomically.

    Keys: ``joints`` (our 17 names), ``fps``, ``camera`` (focal_px, width, height, cx,
    cy, camera_from_world 4x4), ``positions_camera`` (F x 17 x 3, metres, camera
    coordinates), ``bone_lengths`` (joint -> metres, bone from its parent),
    ``points_2d_clean`` (F x 17 x 2 px, noise-free projections), ``positions_world``
    (F x 17 x 3, metres, Y up), ``skeleton_offsets`` (17 x 3, metres, rest T-pose),
    ``source``, ``source_fps``, ``source_frames``, ``skipped_tpose_frames``,
    ``joint_map``, ``units_m_per_unit``, ``units_note``, ``labels_outside_image``,
    ``fit_max_error_m``, ``fit_mean_error_m``, ``fit_p99_error_m`` (truth vs the
    retargeted mocap; p99: the 99th percentile over frames of the worst joint),
    ``source_bone_length_spread``, ``camera_position_world``, ``camera_distance_m``
    and ``options``.
    """
    write_text_atomic(path, json.dumps(result.truth_dict()) + "\n")
