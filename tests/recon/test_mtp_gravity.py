"""The body's size from free fall: generated hops, a bobbing walk, and a whole mtp+ run."""

import dataclasses

import numpy as np
import pytest

from recon.camera import CAMERA_FROM_UPRIGHT, Camera
from recon.kinematics import forward_kinematics, matrices_from_euler, rotvecs_from_matrices
from recon.mtp import gravity
from recon.mtp.gravity import GRAVITY, MASS_WEIGHTS, centre_of_mass, free_fall_scale
from recon.mtp.init import first_frame_from_3d
from recon.reconstruct import reconstruct
from recon.skeleton import JOINT_INDEX, JOINTS, default_skeleton
from recon.tracks import Tracks
from tests.recon.mtp_synthetic import BASE_EULER

FPS = 20.0
UP = CAMERA_FROM_UPRIGHT @ np.array([0.0, 1.0, 0.0])     # the world's up, camera coordinates


def _hops(n_hops: int, fall: float, contact: int = 4, flight: int = 10, fps: float = FPS):
    """Return (height (F,), standing (F, 2)): hops whose flights fall at ``fall`` m/s^2.

    Each landing dips the body (a half sine) and sends it up again at the speed it
    came down with, so the speed has no jump.
    """
    t = np.arange(flight + 1) / fps
    duration = flight / fps
    arc = 0.5 * fall * t * (duration - t)            # 0 at take-off and landing
    speed = 0.5 * fall * duration
    tc = np.arange(1, contact + 1) / (contact + 1)
    dip = -speed * (contact + 1) / fps / np.pi * np.sin(np.pi * tc)
    heights, standing = [], []
    for _ in range(n_hops):
        heights += list(arc) + list(dip)          # take-off ... landing, the dip
        standing += [True] + [False] * (flight - 1) + [True] * (contact + 1)
    return np.array(heights), np.repeat(np.array(standing)[:, None], 2, axis=1)


def _standing_body(height_up: np.ndarray, depth: float = 4.0) -> np.ndarray:
    """Return positions (F, 17, 3): the relaxed posture moved up by ``height_up`` metres."""
    euler = np.zeros((len(JOINTS), 3))
    for name, value in BASE_EULER.items():
        euler[JOINT_INDEX[name]] = value
    local = matrices_from_euler(euler[None].repeat(len(height_up), 0))
    local[:, 0] = CAMERA_FROM_UPRIGHT
    root = np.array([0.0, 0.0, depth]) + height_up[:, None] * UP
    return forward_kinematics(default_skeleton(1.75), root, rotvecs_from_matrices(local))


def test_the_centre_of_mass_weights_sum_to_one_and_weigh_the_trunk_most():
    assert MASS_WEIGHTS.sum() == pytest.approx(1.0)
    trunk = MASS_WEIGHTS[[JOINT_INDEX[j] for j in ("pelvis", "waist", "chest", "neck")]].sum()
    assert trunk > 0.4 and (MASS_WEIGHTS > 0).sum() >= 15
    still = np.repeat(np.eye(3)[None], 17, axis=0).transpose(1, 0, 2)   # joint = (1,0,0)...
    assert np.allclose(centre_of_mass(still), np.eye(3))


@pytest.mark.parametrize("ratio", [1.0, 1.25])
def test_hops_measure_how_much_faster_than_gravity_the_body_falls(ratio):
    height, standing = _hops(6, ratio * GRAVITY)
    positions = _standing_body(height)
    assert free_fall_scale(positions, UP, standing, FPS) == pytest.approx(ratio, rel=0.02)
    # The same hops 20 % bigger (and so 20 % farther) fall 20 % faster.
    assert free_fall_scale(1.2 * positions, UP, standing, FPS) == pytest.approx(1.2 * ratio,
                                                                               rel=0.02)


@pytest.mark.parametrize("fps", [20.0, 60.0])
def test_noisy_hops_measure_the_same_at_any_frame_rate(fps):
    """Averaging second differences over a fixed count of frames, the noise grows with the
    square of the frame rate; parabolas over a fixed time keep it down."""
    per_s = fps / FPS
    height, standing = _hops(6, GRAVITY, contact=int(4 * per_s), flight=int(10 * per_s),
                             fps=fps)
    positions = _standing_body(height)
    noisy = positions + np.random.default_rng(2).normal(scale=0.002, size=positions.shape)
    assert free_fall_scale(noisy, UP, standing, fps) == pytest.approx(1.0, abs=0.08)


def test_a_bobbing_walk_and_a_short_clip_measure_nothing():
    t = np.arange(120) / FPS
    bob = 0.03 * np.sin(2 * np.pi * 2.0 * t)                       # 4.7 m/s^2 at most
    standing = np.zeros((120, 2), dtype=bool)
    standing[::2, 0] = True                                         # one foot down at a time
    standing[1::2, 1] = True
    standing[40:60] = False                                         # and a stretch unseen
    walk = _standing_body(bob)
    assert free_fall_scale(walk, UP, standing, FPS) < 0.5
    height, hops_standing = _hops(1, 1.2 * GRAVITY, flight=8)
    assert (~hops_standing[:, 0]).sum() < gravity.MIN_FLIGHT_FRAMES + 4
    assert free_fall_scale(_standing_body(height), UP, hops_standing, FPS) == 0.0


def _jumping_clip():
    height, _ = _hops(5, GRAVITY)
    positions = _standing_body(height)
    camera = Camera.default(focal_px=554.3)
    points = camera.project(positions)
    rng = np.random.default_rng(4)
    noisy = points + rng.normal(scale=0.5, size=points.shape)
    return camera, positions, Tracks(noisy, np.ones(points.shape[:2]), 640, 480, FPS)


def test_mtp_plus_shrinks_a_guessed_body_that_jumps_too_fast_and_leaves_a_told_one():
    camera, truth, tracks = _jumping_clip()
    big = first_frame_from_3d(truth[0] * 1.2, tracks.points[0], camera)   # 20 % too tall
    told = reconstruct(tracks, first_frame=big, focal_px=camera.focal_px, mode="mtp+")
    guessed = reconstruct(tracks, first_frame=dataclasses.replace(big, height_guessed=True),
                          focal_px=camera.focal_px, mode="mtp+")
    assert told.size_scale == 1.0
    assert guessed.size_scale == pytest.approx(1 / 1.2, rel=0.04)
    # A told size is kept, but its fall is measured and reported.
    assert told.free_fall_ratio == pytest.approx(1.2, rel=0.04)
    assert told.report["first_frame"]["free_fall_ratio"] == told.free_fall_ratio
    error = [float(np.linalg.norm(r.positions_camera - truth, axis=-1).mean())
             for r in (told, guessed)]
    assert error[1] < 0.3 * error[0]
    # Scaled about the camera: the labels are followed as closely as before.
    assert np.allclose(camera.project(guessed.positions_camera),
                       camera.project(told.positions_camera), atol=1e-6)
    assert guessed.motion.skeleton.height == pytest.approx(
        told.motion.skeleton.height * guessed.size_scale)
    assert "free fall" in guessed.report["first_frame"]["source"]
    assert guessed.report["first_frame"]["size_scale"] == guessed.size_scale
    assert told.report["first_frame"]["size_scale"] == 1.0
    # The paper's mode keeps the size it was given.
    paper = reconstruct(tracks, first_frame=dataclasses.replace(big, height_guessed=True),
                        focal_px=camera.focal_px, mode="mtp")
    assert paper.size_scale == 1.0 and np.isnan(paper.free_fall_ratio)
    assert paper.report["first_frame"]["free_fall_ratio"] is None
