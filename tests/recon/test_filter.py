"""Zero-phase filtering of root and rotations, gaps, joint limits."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recon.kinematics import matrices_from_rotvecs
from recon.mtp.angles import euler_within_limits
from recon.mtp.filter import (FilterError, continuous_quaternions, default_cutoff,
                              enforce_limits, filter_motion, lowpass)
from recon.skeleton import JOINT_INDEX, limits_array


def test_lowpass_has_no_lag_and_removes_noise():
    rng = np.random.default_rng(0)
    t = np.arange(200) / 20.0
    clean = np.sin(2 * np.pi * 0.5 * t)
    noisy = clean + rng.normal(scale=0.1, size=t.size)
    out = lowpass(noisy, 20.0, 2.0)
    assert np.abs(out - clean).mean() < 0.5 * np.abs(noisy - clean).mean()
    lag = np.argmax(np.correlate(out - out.mean(), clean - clean.mean(), "full")) - (t.size - 1)
    assert lag == 0
    with pytest.raises(FilterError, match="cut-off"):
        lowpass(clean, 20.0, 15.0)
    assert default_cutoff(8.0) < 2.0 and default_cutoff(30.0) == 5.0


def test_quaternions_are_sign_continuous():
    angles = np.linspace(0, 3 * np.pi, 50)
    rv = np.zeros((50, 17, 3))
    rv[:, 0, 2] = np.where(angles > np.pi, angles - 2 * np.pi, angles)
    q = continuous_quaternions(rv)
    assert np.all((q[1:, 0] * q[:-1, 0]).sum(-1) > 0.9)


def _continuous_one_by_one(rotvecs):
    # The reference: each frame against the previous one as it came out.
    q = Rotation.from_rotvec(rotvecs.reshape(-1, 3)).as_quat().reshape(rotvecs.shape[:2] + (4,))
    for k in range(1, len(q)):
        q[k, (q[k] * q[k - 1]).sum(-1) < 0] *= -1
    return q


def test_quaternions_are_those_of_the_frame_by_frame_flips_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(5):
        rv = rng.normal(scale=2.0, size=(300, 17, 3))      # a flip in half the frames
        rv[rng.integers(0, 300, 10), rng.integers(0, 17, 10)] = np.nan   # NaN dots: no flip
        np.testing.assert_array_equal(continuous_quaternions(rv), _continuous_one_by_one(rv))


def test_filter_fills_gaps_and_keeps_limits():
    rng = np.random.default_rng(1)
    n = 60
    root = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0) + [0, 0, 3]
    rot = np.zeros((n, 17, 3))
    knee = JOINT_INDEX["l_knee"]
    rot[:, knee, 0] = np.radians(np.linspace(5, 100, n))
    rot[:, knee, 1] = np.radians(20.0)    # outside the knee's single DOF
    valid = np.ones(n, bool)
    valid[20:25] = False
    root_bad = root.copy()
    root_bad[20:25] = 99.0
    root_f, rot_f = filter_motion(root_bad, rot, 20.0, 5.0, valid)
    assert np.abs(root_f - root).max() < 0.05
    euler = euler_within_limits(matrices_from_rotvecs(rot_f))[:, knee]
    lim = limits_array()[knee]
    assert np.all(euler >= lim[:, 0] - 1e-6) and np.all(euler <= lim[:, 1] + 1e-6)


def test_enforce_limits_leaves_valid_rotations():
    rv = np.zeros((3, 17, 3))
    rv[:, JOINT_INDEX["l_elbow"]] = Rotation.from_euler("y", -40, degrees=True).as_rotvec()
    assert np.allclose(enforce_limits(rv), rv, atol=1e-9)
