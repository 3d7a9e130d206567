"""Zero-phase low-pass filtering of a reconstructed motion, with gaps handled.

The root trajectory is filtered per axis; rotations as unit quaternions made
sign-continuous first (q and -q are the same rotation, and a sign flip would be a
step for the filter), filtered per component and re-normalised. Frames that could
not be fitted are gaps: filled by interpolation before filtering. A Butterworth
filter run forwards and backwards (``scipy.signal.sosfiltfilt``) has no phase lag,
so the motion is not delayed. After filtering, :func:`enforce_limits` clips every
joint's Euler angles back into its limits.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation

from ..kinematics import matrices_from_euler, matrices_from_rotvecs, rotvecs_from_matrices
from .angles import clip_to_limits, euler_within_limits

DEFAULT_CUTOFF_HZ = 5.0
FILTER_ORDER = 2


class FilterError(ValueError):
    """Filter settings that cannot be used."""


def default_cutoff(fps: float) -> float:
    """Return the default cut-off: 5 Hz, but below 40 % of the Nyquist frequency."""
    return min(DEFAULT_CUTOFF_HZ, 0.4 * fps / 2.0)


def _fill_gaps(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Return ``values`` (F, ...) with invalid frames linearly interpolated (ends held)."""
    if valid.all() or not valid.any():
        return values.copy()
    frames = np.arange(values.shape[0])
    flat = values.reshape(values.shape[0], -1)
    out = np.empty_like(flat)
    for c in range(flat.shape[1]):
        out[:, c] = np.interp(frames, frames[valid], flat[valid, c])
    return out.reshape(values.shape)


def lowpass(values: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Return ``values`` (F, ...) low-passed along axis 0 with zero phase."""
    if not 0 < cutoff_hz < fps / 2:
        raise FilterError(f"cut-off {cutoff_hz} Hz must lie between 0 and half the frame "
                          f"rate ({fps / 2:g} Hz); choose a lower --cutoff-hz")
    n = values.shape[0]
    sos = butter(FILTER_ORDER, cutoff_hz, fs=fps, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), n - 1)
    if n < 4:
        return values.copy()
    return sosfiltfilt(sos, values, axis=0, padlen=padlen)


def continuous_quaternions(rotvecs: np.ndarray) -> np.ndarray:
    """Return quaternions (F, J, 4) (x, y, z, w) of rotvecs (F, J, 3), sign-continuous in F.

    Frame k is negated when its dot product with frame k - 1, as that one came out, is
    negative: the dot products of the quaternions as given (negating one negates its dot
    product, exactly), each frame's sign that of the previous times the dot's, and +1
    again after a dot of 0 (or NaN), which negates nothing.
    """
    f, j = rotvecs.shape[:2]
    q = Rotation.from_rotvec(rotvecs.reshape(-1, 3)).as_quat().reshape(f, j, 4)
    dot = (q[1:] * q[:-1]).sum(-1)                               # (F - 1, J)
    negatives = np.cumsum(dot < 0, axis=0)
    restart = np.maximum.accumulate(np.where((dot < 0) | (dot > 0), 0, negatives), axis=0)
    q[1:] *= np.where((negatives - restart) % 2 == 1, -1.0, 1.0)[..., None]
    return q


def enforce_limits(rotvecs: np.ndarray) -> np.ndarray:
    """Return rotvecs (F, 17, 3) with every non-root joint's Euler angles clipped to its limits."""
    rotvecs = np.array(rotvecs, dtype=float)
    mats = matrices_from_rotvecs(rotvecs)
    clipped = clip_to_limits(euler_within_limits(mats))
    out = rotvecs.copy()
    out[:, 1:] = rotvecs_from_matrices(matrices_from_euler(clipped[:, 1:]))
    return out


def filter_motion(root: np.ndarray, rotations: np.ndarray, fps: float, cutoff_hz: float,
                  valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the root (F, 3) and rotations (F, 17, 3) low-passed, gaps filled, limits kept.

    Parameters
    ----------
    root : ndarray (F, 3), metres
    rotations : ndarray (F, 17, 3), local rotation vectors, radians
    fps : float
    cutoff_hz : float
    valid : ndarray (F,) bool, frames that were fitted; the others are interpolated
    """
    valid = np.ones(root.shape[0], bool) if valid is None else np.asarray(valid, bool)
    root_f = lowpass(_fill_gaps(np.asarray(root, float), valid), fps, cutoff_hz)
    quat = continuous_quaternions(np.asarray(rotations, float))
    quat = lowpass(_fill_gaps(quat, valid), fps, cutoff_hz)
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    rot_f = Rotation.from_quat(quat.reshape(-1, 4)).as_rotvec().reshape(rotations.shape)
    return root_f, enforce_limits(rot_f)
