"""mtp+'s re-seed: the wide search also starts from the solve turned about its spine."""

import numpy as np
import pytest

from recon.camera import CAMERA_FROM_UPRIGHT
from recon.kinematics import (forward_kinematics, matrices_from_euler, matrices_from_rotvecs,
                              rotvecs_from_matrices)
from recon.mtp import sequence
from recon.mtp.facing import turn_angles
from recon.mtp.sequence import ENGINES, iter_reconstruct
from recon.skeleton import JOINT_INDEX

from .mtp_synthetic import make_clip
from .test_compiled import assert_fits_close


def _turning_clip(rate_deg: float, n: int = 24, start: int = 6):
    """A gentle motion whose whole body turns about the vertical by ``rate_deg`` per
    frame from frame ``start`` on (a subject turning away from the camera)."""
    clip = make_clip(n, seed=2, amplitude_deg=10)
    extra = np.clip(np.arange(n) - start, 0, None) * -rate_deg
    local = matrices_from_rotvecs(clip.rotations)
    turn = matrices_from_euler(np.stack([0 * extra, extra, 0 * extra], 1))
    local[:, 0] = CAMERA_FROM_UPRIGHT @ turn @ CAMERA_FROM_UPRIGHT.T @ local[:, 0]
    rotations = rotvecs_from_matrices(local)
    positions = forward_kinematics(clip.skeleton, clip.root, rotations)
    return clip, rotations, positions, clip.camera.project(positions)


def _solve(clip, rotations, points, engine="compiled"):
    return [fit for _, fit in iter_reconstruct(
        points, np.ones(points.shape[:2]), camera=clip.camera, skeleton=clip.skeleton,
        first_root=clip.root[0], first_rotations=rotations[0], mode="mtp+", engine=engine)]


def _turn_error_deg(fits, positions):
    estimate = np.array([f.positions for f in fits])
    error = np.degrees(turn_angles(estimate)[1] - turn_angles(positions)[1])
    return np.abs((error + 180.0) % 360.0 - 180.0)


def test_turned_root_turns_about_the_spine_in_both_engines():
    clip = make_clip(3, seed=5)
    pose = ENGINES["numpy"].first_pose(clip.root[1], clip.rotations[1], clip.skeleton.offsets)
    neck = JOINT_INDEX["neck"]
    turned = {name: engine.turned_root(pose, 90.0, clip.skeleton.offsets)
              for name, engine in ENGINES.items()}
    assert np.abs(turned["numpy"].positions - turned["compiled"].positions).max() < 1e-12
    out = turned["numpy"].positions
    assert np.allclose(out[[0, neck]], pose.positions[[0, neck]], atol=1e-12)  # the spine stays
    before = turn_angles(pose.positions[None])[1][0]
    after = turn_angles(out[None])[1][0]
    assert abs(abs(np.degrees(after - before)) - 90.0) < 1.0
    assert np.allclose(np.linalg.norm(out - out[0], axis=1),
                       np.linalg.norm(pose.positions - pose.positions[0], axis=1))
    # A spine of no length: the pose as it was.
    flat = pose.copy()
    flat.positions = pose.positions.copy()
    flat.positions[neck] = flat.positions[0]
    for engine in ENGINES.values():
        assert np.array_equal(engine.turned_root(flat, 45.0, clip.skeleton.offsets).local,
                              pose.local)


def test_fast_turn_is_found_again_by_a_turned_start(monkeypatch):
    clip, rotations, positions, points = _turning_clip(25.0)
    fits = _solve(clip, rotations, points)
    error = _turn_error_deg(fits, positions)
    assert np.sum(error > 30.0) <= 1 and np.median(error) < 5.0   # one frame late at most
    assert np.nanmean([f.residual_px for f in fits[7:]]) < 2.0
    assert_fits_close(fits, _solve(clip, rotations, points, "numpy"))
    # Without the turned starts the solve keeps facing the camera and loses the labels.
    monkeypatch.setattr(sequence, "RESEED_TURNS_DEG", ())
    lost = _solve(clip, rotations, points)
    assert np.sum(_turn_error_deg(lost, positions) > 60.0) >= 3


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_turned_start_must_fit_clearly_better(monkeypatch, share):
    clip, rotations, positions, points = _turning_clip(25.0)
    monkeypatch.setattr(sequence, "RESEED_TURN_SHARE", share)
    fits = _solve(clip, rotations, points)
    assert_fits_close(fits, _solve(clip, rotations, points, "numpy"))
    if share == 0.0:   # no turned start can fit better than 0 times the plain search's
        monkeypatch.setattr(sequence, "RESEED_TURNS_DEG", ())
        np.testing.assert_array_equal([f.positions for f in fits],
                                      [f.positions for f in _solve(clip, rotations, points)])
