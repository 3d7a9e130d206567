"""The reconstructor's high-level API: tracks in, a Motion (Y-up world) and a report out.

``reconstruct`` runs the per-frame MTP solve (:mod:`recon.mtp.sequence`), then
``filter_passes`` times: a zero-phase low-pass (:mod:`recon.mtp.filter`), the joint
limits re-enforced and a short re-solve of every frame against its labels. Mode
"mtp+" then refines the whole clip at once (:mod:`recon.mtp.positions`: labels,
bone lengths and smoothness as soft constraints over all frames) and fits the
skeleton's rotations to the result (:func:`recon.fit.motion_from_positions`). The
reconstructor works in camera coordinates (it never sees the camera pose); the
Motion is turned into a Y-up world by :func:`world_from_camera`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .camera import CAMERA_FROM_UPRIGHT, Camera
from .kinematics import matrices_from_rotvecs, rotvecs_from_matrices
from .motion import Motion
from .fit import motion_from_positions
from .mtp.branches import (LABEL_SMOOTHING, choose_branches, choose_branches_again,
                           limb_rays, seen_labels, smoothed_labels)
from .mtp.balance import balance_up
from .mtp.depth import moved_in_depth
from .mtp.floor import floor_plane, kept_standing, standing
from .mtp.gravity import MIN_SHRINK, free_fall_scale
from .mtp.filter import default_cutoff, filter_motion
from .mtp.better_fit import choose_better_fit
from .mtp.facing import TORSO_JOINTS, choose_facing, mirrored, swings
from .mtp.positions import ACCEL_HUBER, FIRST_PULL, GAUSS_NEWTON_STEPS, refine_positions
from .mtp.init import FirstFrame
from .mtp.report import build_report
from .mtp.sequence import REFINE_STEPS, iter_reconstruct, refine_frames
from .mtp.solve import FrameFit, check_mode, mean_residual
from .mtp.twist import choose_twist, mirrored_upper, twists
from .mtp.weights import DEFAULT_WEIGHTS, Weights
from .skeleton import JOINT_INDEX, rest_positions
from .tracks import Tracks

__all__ = ["Reconstruction", "ReconstructionCancelled", "reconstruct", "iter_reconstruct",
           "world_from_camera", "motion_in_world"]

MAX_TILT_DEG = 35.0
FLOOR_SPAN_M = 1.0  # standing ankles this far apart in depth level the world by the floor
W_LEAN = 3.0    # "mtp+": the trunk's depth lean against its reference (lean_reference)
LEAN_FIRST_SHARE = 0.5  # "mtp+": the share of an operator's frame 0 in the trunk lean's reference
W_FLOOR = 1.0   # "mtp+": a standing ankle's height above the floor
W_STILL = 1.0   # "mtp+": a standing ankle's displacement between frames
REFINE_SHARE = 0.9  # of the whole-clip refinement's progress steps, its Gauss-Newton steps
RELEASED_FIRST_PULL = 1.0  # auto-init's frame 0's pull in the refinements after the first
                           # (eval seed 0, one pass: 1 / 10 / 300 gave 71.8 / 71.8 / 71.9 mm,
                           # its worst label 15.7 / 15.7 / 28.9 px)
REBRANCH_PASSES = 2  # branch choices on the refined clip's own rays, each refined again ...
REBRANCH_STEPS = 4   # ... by this many Gauss-Newton steps (eval --seeds 3 true / auto: passes x
                     # steps 1 x 4 48.1 / 78.4 mm, 2 x 4 47.5 / 77.8, 3 x 4 47.4 / 77.8, 2 x 3
                     # 48.0 / 78.0; 2 x 4 costs a quarter of mtp+'s speed)
W_TWIST = 1.0   # "mtp+": the shoulder line's twist in depth from the hip line's
SMOOTH_FPS = 20.0  # "mtp+": the frame rate w_smooth was tuned at. The refinement's accelerations
                   # are second differences per frame, which fall with the square of the frame
                   # rate while the labels' noise in them does not; w_smooth grows as fps /
                   # SMOOTH_FPS (eval --all-shared seed 0, true first frame: at 30 fps jitter
                   # 6.79 against the truth's 5.37 m/s2 unscaled, 5.61 scaled so, 4.82 by the
                   # square, MPJPE 36.6 / 36.8 / 37.3 mm; at 60 fps 18.59 against 8.06 unscaled,
                   # 7.78 scaled, MPJPE 42.3 / 42.1)
TRIAL_STEPS = 4  # Gauss-Newton steps of the mirrored body tried after a swing (eval --seeds 3
                 # true, seeds 0-2 / 3-5, and arm stretches from azimuth -30: 4 41.1 / 41.8 /
                 # 33.8 mm, 3 41.1 / 41.9 / 38.2, 2 41.3 / 42.1 / 103.5; the trial costs mtp+
                 # about a tenth of its speed where it runs, as on recon_speed.py's clip. Tried
                 # only away from walks: 41.5 / 41.6 / 37.8, and that clip still tries it)
CHUNK_FRAMES = 100  # frames re-solved per compiled call between cancel checks and progress
NEARER_RESIDUAL_PX = 1.5  # "mtp+": a refined clip that misses its labels by this much on average
NEARER_FACTORS = (0.95, 0.9, 0.85)  # (px) is refined again from these shares of its start's
NEARER_GAIN = 0.8   # depth in turn, while each cuts the mean residual below this share of the last.
# The depth scales put a body too far from some views (recon.mtp.depth: 2-10 % from 20 degrees
# up and the side), and a body too far cannot reach its labels, while one too near reaches them
# by tilting its bones: below the right depth the residual stops falling, and the gain stops
# the steps there; it also keeps noisier labels (2 px: every clip tried again) from a nearer
# start that fits their noise. Keeping instead the farthest start within 5 % of the lowest
# residual of the tries (seven steps of the camera from 20 degrees up, seed 0): 38.3 mm against
# 36.8 (41.7 shipped before). In front (eval's view) the refined clips miss their labels by
# 1.0-1.25 px, and it never runs.


class ReconstructionCancelled(Exception):
    """The cancel event was set; no result was produced."""


@dataclass(frozen=True)
class Reconstruction:
    """The result of :func:`reconstruct`.

    Attributes
    ----------
    motion : Motion, Y-up world (ready for the BVH writer)
    positions_camera : ndarray (F, 17, 3), camera coordinates, metres
    fits : list of FrameFit, the final per-frame fits
    report : dict, JSON-ready (see :mod:`recon.mtp.report`)
    world_from_camera : ndarray (3, 3), rotation applied to go to the Y-up world
    size_scale : float, the factor the free fall applied to a guessed body size
        (:mod:`recon.mtp.gravity`; 1.0 when it did not)
    free_fall_ratio : float, mtp+ only: how much faster than g the centre of mass fell in
        the clip's jumps at the size it was given (:func:`recon.mtp.gravity.free_fall_scale`;
        well below 1 without jumps, NaN in the other modes)
    """

    motion: Motion
    positions_camera: np.ndarray = field(repr=False)
    fits: list = field(repr=False)
    report: dict = field(repr=False)
    world_from_camera: np.ndarray = field(repr=False, default_factory=lambda: CAMERA_FROM_UPRIGHT)
    size_scale: float = 1.0
    free_fall_ratio: float = float("nan")


def _pitch_about_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def estimate_tilt(positions_camera: np.ndarray, still: np.ndarray | None = None) -> float:
    """Return the camera's downward pitch (radians): from the floor, else from balance.

    The camera is assumed to have no roll. Where the ankles stand still (``still``
    (F, 2), :func:`recon.mtp.floor.standing`) at places at least :data:`FLOOR_SPAN_M`
    apart in depth, "up" is the normal of the floor they keep to
    (:func:`recon.mtp.floor.floor_plane`): people lean forward as they walk, and a world
    levelled on the spine has them climb or sink as they come nearer (02_01 walk from
    15 degrees above: 0.3 m over 3 m). Otherwise (feet standing in one place do not tell
    the floor's tilt: levelling them tilted arm stretches by 8 degrees) "up" puts the
    centre of mass over the feet (:func:`recon.mtp.balance.balance_up`); the median
    direction from pelvis to neck, which a squat or jumping jacks tilt by 5-14 degrees,
    only when that cannot be told. Clipped to +-35 degrees.

    Parameters
    ----------
    positions_camera : ndarray (F, 17, 3), metres, camera coordinates
    still : ndarray (F, 2), bool, or None: the standing ankles (left, right)
    """
    floor = None
    if still is not None and _standing_span(positions_camera, still) >= FLOOR_SPAN_M:
        floor = floor_plane(positions_camera, still)
    up = floor[0] if floor is not None else balance_up(positions_camera, still)
    if up is None:
        spine = positions_camera[:, JOINT_INDEX["neck"]] - positions_camera[:, 0]
        up = np.median(spine / np.linalg.norm(spine, axis=1, keepdims=True), axis=0)
    pitch = np.arctan2(-up[2], -up[1])
    return float(np.clip(pitch, -np.radians(MAX_TILT_DEG), np.radians(MAX_TILT_DEG)))


def _standing_span(positions_camera: np.ndarray, still: np.ndarray) -> float:
    """Return how far apart in depth (m, 5th to 95th percentile) the standing ankles stand."""
    depth = positions_camera[:, [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]], 2][still]
    depth = depth[np.isfinite(depth)]
    return float(np.subtract(*np.percentile(depth, [95, 5]))) if depth.size >= 10 else 0.0


def world_from_camera(positions_camera: np.ndarray, estimate: bool = True,
                      still: np.ndarray | None = None) -> np.ndarray:
    """Return the rotation (3, 3) from camera coordinates to a Y-up world facing the camera
    (the tilt from :func:`estimate_tilt`, or none when not ``estimate``)."""
    tilt = estimate_tilt(positions_camera, still) if estimate else 0.0
    return CAMERA_FROM_UPRIGHT @ _pitch_about_x(-tilt)


def standing_ankles(tracks: Tracks) -> np.ndarray:
    """Return (F, 2) bool: which ankles' labels stand still (:func:`recon.mtp.floor.standing`)."""
    seen = seen_labels(tracks.points, tracks.confidence)
    return standing(smoothed_labels(tracks.points, seen, LABEL_SMOOTHING), seen)


def motion_in_world(skeleton, root_camera: np.ndarray, rotations_camera: np.ndarray,
                    fps: float, rotation: np.ndarray) -> Motion:
    """Return the Motion in a Y-up world: ``rotation`` applied, floor at y = 0.

    The pelvis of frame 0 is put above the origin; the floor is placed under the
    lowest ankles (their 2nd percentile over the clip).
    """
    rot = matrices_from_rotvecs(rotations_camera)
    rot[:, 0] = rotation @ rot[:, 0]
    root = root_camera @ rotation.T
    world = Motion(skeleton, root, rotvecs_from_matrices(rot), fps)
    pos = world.positions()
    ankles = pos[:, [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]], 1].min(axis=1)
    ankle_height = rest_positions(skeleton)[JOINT_INDEX["l_ankle"], 1]
    shift = np.array([-root[0, 0], ankle_height - np.percentile(ankles, 2), -root[0, 2]])
    return Motion(skeleton, root + shift, world.local_rotations, fps)


def _solve_all(tracks: Tracks, camera: Camera, first_frame: FirstFrame, weights: Weights,
               mode: str, cancel, progress, total_steps: int,
               reseed_turns: tuple[float, ...] | None = None) -> list[FrameFit]:
    fits = []
    for k, fit in iter_reconstruct(tracks.points, tracks.confidence, camera=camera,
                                   skeleton=first_frame.skeleton, first_root=first_frame.root,
                                   first_rotations=first_frame.rotations, weights=weights,
                                   mode=mode, cancel=cancel, reseed_turns=reseed_turns):
        fits.append(fit)
        if progress is not None:
            progress(k, total_steps)
    if len(fits) < tracks.n_frames:
        raise ReconstructionCancelled("reconstruction cancelled")
    return fits


def refine_clip_positions(start: np.ndarray, tracks: Tracks, camera: Camera, skeleton,
                          weights: Weights, still: np.ndarray | None = None,
                          on_step=None, iterations: int = GAUSS_NEWTON_STEPS,
                          huber: float = 0.0, first_pull: float = FIRST_PULL,
                          lean: float | np.ndarray | None = None) -> np.ndarray:
    """Return positions (F, 17, 3) refined over the clip (:mod:`recon.mtp.positions`).

    The floor is found from ``start`` and the standing ankles ``still`` (F, 2)
    (:func:`standing_ankles` of ``tracks`` if None; :mod:`recon.mtp.floor`).
    ``on_step(step, steps)`` is called after each Gauss-Newton step (it may raise);
    ``iterations`` Gauss-Newton steps; the accelerations weigh ``weights.w_smooth`` times
    ``tracks.fps`` / :data:`SMOOTH_FPS`; ``huber`` (px) makes large accelerations of seen
    joints cost linearly, ``first_pull`` is frame 0's pull to its start relative to the
    other frames' and ``lean`` (m) the trunk lean's reference, one or (F,) one per frame,
    None for ``start``'s median
    (:func:`recon.mtp.positions.refine_positions`).
    """
    still = standing_ankles(tracks) if still is None else still
    floor = floor_plane(start, still)
    w_smooth = weights.w_smooth * tracks.fps / SMOOTH_FPS
    return refine_positions(start, tracks.points, tracks.confidence, camera, skeleton,
                            w_smooth=w_smooth, w_bone=weights.w_bone, w_lean=W_LEAN,
                            floor=floor, still=still, w_floor=W_FLOOR, w_still=W_STILL,
                            w_twist=W_TWIST, on_step=on_step, iterations=iterations,
                            huber=huber, first_pull=first_pull, lean=lean)


def lean_reference(start: np.ndarray, given_first: bool) -> float:
    """Return the trunk lean (m) that mtp+'s refinements hold the clip to: the depth of the
    neck from the pelvis in ``start`` (F, 17, 3), its median over the clip, and with a
    ``given_first`` frame (an operator's pose) :data:`LEAN_FIRST_SHARE` of frame 0's."""
    lean = start[:, JOINT_INDEX["neck"], 2] - start[:, 0, 2]
    median = float(np.median(lean))
    if not given_first:
        return median
    return (1.0 - LEAN_FIRST_SHARE) * median + LEAN_FIRST_SHARE * float(lean[0])


def _refine_clip_nearer(fits: list[FrameFit], tracks: Tracks, camera: Camera,
                        first_frame: FirstFrame, weights: Weights, still: np.ndarray,
                        cancel=None, progress=None, done: int = 0, total_steps: int = 0,
                        passes: int = REBRANCH_PASSES, retry: bool = True
                        ) -> tuple[list[FrameFit], np.ndarray, np.ndarray, float]:
    """Return :func:`_refine_clip`'s result and the factor of its start's depth: 1, or where
    the refined clip misses its labels by :data:`NEARER_RESIDUAL_PX` on average (and
    ``retry``), the last of :data:`NEARER_FACTORS` (each refined again from that much
    nearer, without progress) that cut the mean residual below :data:`NEARER_GAIN` of the
    one before."""
    best = _refine_clip(fits, tracks, camera, first_frame, weights, still, cancel, progress,
                        done, total_steps, passes)
    residual, nearer = mean_residual(best[0]), 1.0
    if not retry or residual <= NEARER_RESIDUAL_PX:
        return (*best, nearer)
    for factor in NEARER_FACTORS:
        trial = _refine_clip(fits, tracks, camera, first_frame, weights, still, cancel,
                             None, done, total_steps, passes, nearer=factor)
        trial_residual = mean_residual(trial[0])
        if trial_residual >= NEARER_GAIN * residual:
            break
        best, residual, nearer = trial, trial_residual, factor
    return (*best, nearer)


def _refine_clip(fits: list[FrameFit], tracks: Tracks, camera: Camera, first_frame: FirstFrame,
                 weights: Weights, still: np.ndarray, cancel=None, progress=None, done: int = 0,
                 total_steps: int = 0, passes: int = REBRANCH_PASSES, nearer: float = 1.0
                 ) -> tuple[list[FrameFit], np.ndarray, np.ndarray]:
    """Return the fits after the whole-clip refinement of "mtp+" (:mod:`recon.mtp.positions`),
    which frames (F,) had their torso turned back by the walk (:mod:`recon.mtp.facing`) or
    taken from the mirrored body tried after a swing (:func:`recon.mtp.facing.swings`), and
    which (F,) took the upper body's other twist (:mod:`recon.mtp.twist`);
    ``still`` (F, 2) are the standing ankles (:func:`standing_ankles`).

    It counts as ``len(fits)`` steps of ``progress`` from ``done`` on: its Gauss-Newton
    steps the first :data:`REFINE_SHARE` of them, the skeleton's re-solve the rest.
    ``passes`` branch choices on the refined clip follow the first refinement; ``nearer``
    times the depth scales' depth is the refinement's start (:func:`_refine_clip_nearer`).
    """
    n = len(fits)
    solve_steps = int(REFINE_SHARE * n)

    all_steps = GAUSS_NEWTON_STEPS + passes * REBRANCH_STEPS

    def stepper(round_: int):
        before = 0 if round_ == 0 else GAUSS_NEWTON_STEPS + (round_ - 1) * REBRANCH_STEPS

        def on_step(step: int, steps: int) -> None:
            _check_cancel(cancel)
            if progress is not None:
                progress(done + solve_steps * (before + step) // all_steps - 1, total_steps)
        return on_step

    start = np.array([f.positions for f in fits])
    # The per-frame solve loses depth towards the camera (recon.mtp.depth).
    start = nearer * moved_in_depth(start, tracks.points, tracks.confidence, camera,
                                    first_frame.skeleton)
    given = not first_frame.solved_from_labels  # an operator's pose, not auto-init's guess
    if given:                                   # it is frame 0 (_held_first)
        start[0] = first_frame.positions()
    # A torso turn that came out mirrored is turned back where the walk (and the limbs) say so.
    start, turned = choose_facing(start, tracks.points, tracks.confidence, camera, tracks.fps,
                                  hold_first=given, skeleton=first_frame.skeleton)
    # The per-frame solve keeps a wrong front/back branch once taken; choose every
    # limb's branches over the whole clip first (joint limits + smoothness).
    start = choose_branches(start, tracks.points, tracks.confidence, camera, first_frame.skeleton)
    lean = lean_reference(start, given)
    refined = refine_clip_positions(start, tracks, camera, first_frame.skeleton, weights, still,
                                    stepper(0), lean=lean)
    # Auto-init's frame 0 is a guess from its labels: held while the first branches are
    # chosen, released to its labels after (an operator's pose stays held).
    again_pull = FIRST_PULL if given else RELEASED_FIRST_PULL
    # The first choice's candidates jitter with the labels' noise; the refined clip's own
    # rays give smooth ones, and a limb that is still mirrored is put back and refined again.
    twisted = np.zeros(n, dtype=bool)
    # A label still in the image may move along its ray: the refined clip's floor says which.
    still = kept_standing(refined, still)
    for round_ in range(1, 1 + passes):
        start = choose_branches_again(refined, first_frame.skeleton)
        before = refined
        refined = refine_clip_positions(start, tracks, camera, first_frame.skeleton, weights,
                                        still, stepper(round_), REBRANCH_STEPS, ACCEL_HUBER,
                                        again_pull, lean)
        if round_ != 1:
            continue
        swing = swings(before, tracks.fps)
        twist = twists(before, tracks.fps)
        if not (swing or twist):
            continue
        rays, seen = limb_rays(tracks.points, tracks.confidence, camera)

        def tried(candidate: np.ndarray, steps: int) -> np.ndarray:
            # the other state, its branches chosen again and refined as the kept clip was
            other = choose_branches_again(candidate, first_frame.skeleton)
            return refine_clip_positions(other, tracks, camera, first_frame.skeleton, weights,
                                         still, lambda *_: _check_cancel(cancel), steps,
                                         ACCEL_HUBER, again_pull, lean)

        if swing:
            # A torso that swung through the image plane may have come out mirrored: the
            # whole body mirrored and refined alike, each frame takes the better fit (an
            # operator's frame 0 held). From auto-init's frame 0 too since the better fit
            # counts the posture (eval --inits auto, seeds 0-2 / 3-5: 52.3 / 53.9 to 51.2 /
            # 52.7 mm; 12 azimuths 60.6 to 59.8; before it, over 12 azimuths auto-init lost
            # 1.1 mm with the trial, the true first frame gained 0.4).
            refined, swung = choose_better_fit(refined, tried(mirrored(before, rays, seen),
                                                              TRIAL_STEPS),
                                               tracks.points, seen, camera, TORSO_JOINTS,
                                               JOINT_INDEX["pelvis"], given)
            turned = turned | swung
        if twist:
            # A trunk that twists may have come out twisted the other way: the upper body
            # mirrored and refined alike, each frame takes the clip whose labels fit better.
            refined, twisted = choose_twist(refined, tried(mirrored_upper(before, rays, seen),
                                                           REBRANCH_STEPS),
                                            tracks.points, seen, camera, hold_first=given)
    # No clipping to the joint limits here: the per-frame solve kept them, and real
    # motion that the labels demand sometimes goes past them (clipping measured worse).
    # The skeleton fitted along the labels' rays (recon.fit): the joints project where the
    # refined ones do (eval --seeds 3, seeds 0-2 / 3-5, true first frame: 37.1 / 36.8 to 36.4
    # / 36.1 mm, 2D max 7.60 / 7.87 to 6.64 / 6.76 px). Not in auto-init's probes (no branch
    # choice again, passes 0): their scores were set with the plain fit, and with this one
    # chose other turns (before the Wahba fits' children moved too, auto-init on seeds 3-5
    # 52.7 to 53.0 mm with it in the probes, 52.5 without).
    motion = motion_from_positions(refined, tracks.fps, first_frame.skeleton,
                                   on_rays=passes > 0, still=still)

    def on_frame(k: int) -> None:
        if progress is not None:
            progress(done + solve_steps + (k + 1) * (n - solve_steps) // n - 1, total_steps)

    return _refine_frames(camera, first_frame.skeleton, weights, motion.root_positions,
                          motion.local_rotations, tracks, (), cancel, on_frame), turned, twisted


def _refine_frames(camera: Camera, skeleton, weights: Weights, roots: np.ndarray,
                   rotations: np.ndarray, tracks: Tracks, steps: tuple[float, ...], cancel,
                   on_frame: Callable[[int], None]) -> list[FrameFit]:
    """Return :func:`recon.mtp.sequence.refine_frames` of every frame, :data:`CHUNK_FRAMES`
    at a time: ``cancel`` is checked before each chunk, ``on_frame(k)`` called after it for
    each of its frames."""
    out: list[FrameFit] = []
    for k in range(0, len(roots), CHUNK_FRAMES):
        _check_cancel(cancel)
        end = min(k + CHUNK_FRAMES, len(roots))
        out += refine_frames(camera, skeleton, weights, roots[k:end], rotations[k:end],
                             tracks.points[k:end], tracks.confidence[k:end], steps)
        for frame in range(k, end):
            on_frame(frame)
    return out


def _held_first(fits: list[FrameFit], tracks: Tracks, camera: Camera, first_frame: FirstFrame,
                weights: Weights) -> list[FrameFit]:
    """Return ``fits`` with frame 0 the operator's pose as given, where it was given.

    The filter passes low-pass frame 0 with the next frames and re-solve it, and mtp+
    fits the skeleton to its refined positions: that moved an operator's frame 0 by 6-13
    mm on average (up to 34 mm) on the shared clips. An operator's pose (``--first-frame``,
    ``--first-frame-3d``, the GUI's posing) is frame 0 of the output, scored against frame
    0's labels; auto-init's, a guess from those labels, is left as the passes made it.
    """
    if first_frame.solved_from_labels or not fits:
        return fits
    held = refine_frames(camera, first_frame.skeleton, weights, first_frame.root[None],
                         first_frame.rotations[None], tracks.points[:1],
                         tracks.confidence[:1], ())
    return held + list(fits[1:])


def _check_cancel(cancel) -> None:
    if cancel is not None and cancel.is_set():
        raise ReconstructionCancelled("reconstruction cancelled")


def _filter_pass(fits: list[FrameFit], tracks: Tracks, camera: Camera, first_frame: FirstFrame,
                 weights: Weights, cutoff_hz: float, cancel, progress, done: int,
                 total_steps: int) -> list[FrameFit]:
    root = np.array([f.root for f in fits])
    rot = np.array([f.rotations for f in fits])
    valid = np.array([bool(f) for f in fits])
    root_f, rot_f = filter_motion(root, rot, tracks.fps, cutoff_hz, valid)

    def on_frame(k: int) -> None:
        if progress is not None:
            progress(done + k, total_steps)

    return _refine_frames(camera, first_frame.skeleton, weights, root_f, rot_f, tracks,
                          REFINE_STEPS, cancel, on_frame)


def reconstruct_steps(n_frames: int, mode: str, filter_passes: int = 1,
                      weights: Weights | None = None) -> int:
    """Return how many steps :func:`reconstruct` reports to its ``progress``: a frame's worth
    per frame for the solve, each filter pass and mtp+'s whole-clip refinement."""
    return n_frames * (1 + filter_passes + int(_refines(mode, weights or DEFAULT_WEIGHTS)))


def _refines(mode: str, weights: Weights) -> bool:
    """Return whether this mode and weights run mtp+'s whole-clip refinement."""
    return mode == "mtp+" and weights.w_smooth > 0


def reconstruct(tracks: Tracks, *, first_frame: FirstFrame, focal_px: float | None = None,
                weights: Weights | None = None, mode: str = "mtp", filter_passes: int = 1,
                cutoff_hz: float | None = None, min_confidence: float = 0.0,
                cancel: threading.Event | None = None,
                progress: Callable[[int, int], None] | None = None,
                choose_again: bool = True,
                reseed_turns: tuple[float, ...] | None = None,
                retry_nearer: bool = True) -> Reconstruction:
    """Return the 3D motion reconstructed from 2D tracks.

    Parameters
    ----------
    tracks : Tracks, the 2D labels (px) of every frame
    first_frame : FirstFrame, skeleton and posture of frame 0, camera coordinates
    focal_px : float, the camera's focal length; default from a 60 degree field of view
    weights : Weights, default the shipped ones
    mode : "independent", "mtp" (the paper) or "mtp+"
    filter_passes : int >= 0, low-pass + limits + re-solve rounds
    cutoff_hz : float, the low-pass cut-off; default :func:`recon.mtp.filter.default_cutoff`
    cancel : threading.Event; when set, raises ReconstructionCancelled
    min_confidence : labels below this confidence are left out (the tracker's gap
        fills are in (0, 1)): the joints follow the trend there instead
    progress : callable(step, total) or None, called after each frame of each stage
    choose_again : mtp+ chooses the limbs' branches again on the refined clip
        (:func:`recon.mtp.branches.choose_branches_again`) and refines again,
        :data:`REBRANCH_PASSES` times; auto-init's
        probes (:mod:`recon.auto_probe`) leave that out
    reseed_turns : degrees, the turns about the spine that mtp+'s per-frame re-seed also
        starts from (:data:`recon.mtp.sequence.RESEED_TURNS_DEG` if None); auto-init's
        probes leave them out
    retry_nearer : mtp+ refines the clip again from nearer where it misses its labels
        (:func:`_refine_clip_nearer`); auto-init's probes leave that out
    """
    check_mode(mode)
    tracks = tracks.without_below(min_confidence)
    if filter_passes < 0:
        raise ValueError(f"filter_passes must be 0 or more, got {filter_passes}")
    weights = weights or DEFAULT_WEIGHTS
    camera = Camera.default(tracks.width, tracks.height, focal_px=focal_px)
    cutoff = default_cutoff(tracks.fps) if cutoff_hz is None else float(cutoff_hz)
    n = tracks.n_frames
    total_steps = reconstruct_steps(n, mode, filter_passes, weights)
    raw = _solve_all(tracks, camera, first_frame, weights, mode, cancel, progress, total_steps,
                     reseed_turns)
    fits = raw
    for p in range(filter_passes):
        fits = _filter_pass(fits, tracks, camera, first_frame, weights, cutoff, cancel,
                            progress, n * (p + 1), total_steps)
        fits = _held_first(fits, tracks, camera, first_frame, weights)
    still = standing_ankles(tracks)
    turned = twisted = np.zeros(n, dtype=bool)
    nearer = 1.0
    if _refines(mode, weights):
        fits, turned, twisted, nearer = _refine_clip_nearer(
            fits, tracks, camera, first_frame, weights, still, cancel, progress,
            n * (1 + filter_passes), total_steps, REBRANCH_PASSES if choose_again else 0,
            retry=retry_nearer)
        fits = _held_first(fits, tracks, camera, first_frame, weights)
    positions = np.array([f.positions for f in fits])
    rotation = world_from_camera(positions, still=still)
    scale, ratio = 1.0, float("nan")
    if mode == "mtp+":
        ratio = free_fall_scale(positions, rotation.T @ np.array([0.0, 1.0, 0.0]), still,
                                tracks.fps)
        if first_frame.height_guessed and ratio > MIN_SHRINK:
            fits, first_frame, scale = _shrunk(fits, first_frame, ratio)
            positions = positions * scale
    motion = motion_in_world(first_frame.skeleton, np.array([f.root for f in fits]),
                             np.array([f.rotations for f in fits]), tracks.fps, rotation)
    report = build_report(fits, raw, mode=mode, weights=weights, first_frame=first_frame,
                          fps=tracks.fps, filter_passes=filter_passes, cutoff_hz=cutoff,
                          focal_px=camera.focal_px, min_confidence=min_confidence,
                          turned=turned, twisted=twisted)
    report["first_frame"].update(size_scale=scale,
                                 free_fall_ratio=None if np.isnan(ratio) else ratio)
    if _refines(mode, weights):
        report["refined_nearer"] = nearer
    return Reconstruction(motion, positions, fits, report, rotation, scale, ratio)


def _shrunk(fits: list[FrameFit], first_frame: FirstFrame, ratio: float):
    """Return (fits, first_frame, scale): shrunk about the camera by 1 / ``ratio``.

    Scaling about the camera's centre leaves every projection, and so every label
    residual, as it was (:mod:`recon.mtp.gravity`).
    """
    scale = 1.0 / ratio
    fits = [replace(f, root=f.root * scale, positions=f.positions * scale) for f in fits]
    height = first_frame.skeleton.height
    note = (f"; free fall: the centre of mass fell at {ratio:.2f} g in the jumps, so the "
            f"body was scaled by {scale:.3f} (ankle to head {height:.2f} to "
            f"{height * scale:.2f} m)")
    first_frame = replace(first_frame, skeleton=first_frame.skeleton.scaled(scale),
                          root=first_frame.root * scale, source=first_frame.source + note)
    return fits, first_frame, scale
