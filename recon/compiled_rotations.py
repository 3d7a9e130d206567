"""Compiled (numba) rotation conversions for the per-frame solve, one 3x3 matrix at a time.

Each kernel follows the formula of its reference so that the two agree to rounding:

* :func:`matrix_from_rotvec` -- :func:`recon.kinematics.matrices_from_rotvecs` (Rodrigues);
* :func:`quat_from_matrix`, :func:`rotvec_from_matrix`, :func:`euler_from_matrix` --
  scipy's ``Rotation.from_matrix`` (Shepperd's choice of the largest diagonal term),
  ``as_rotvec`` and ``as_euler('ZXY')`` (the quaternion method of Bernardes & Viollet
  2022), returned as our ``(x, y, z)`` degrees;
* :func:`euler_within_limits_into` -- :func:`recon.mtp.angles.euler_within_limits`
  without a reference (the triple nearer the limits box; single-axis joints direct).

scipy first orthogonalises a matrix that is not a rotation to 1e-12 (by SVD);
:func:`is_orthogonal` lets the caller fall back to scipy for such a matrix.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

GIMBAL_EPS = 1e-7      # scipy's threshold on the middle angle (radians)
SINGLE_X, SINGLE_Y, SINGLE_Z, GENERAL = 1, 2, 3, 0
"""Codes of :func:`euler_within_limits_into`'s ``axis_code``: elbows and knees take their
one angle directly; GENERAL joints pick one of the two Euler triples."""


@njit(cache=True, nogil=True, error_model="numpy")
def matrix_from_rotvec(rv: np.ndarray, out: np.ndarray) -> None:
    """Write the rotation matrix (3, 3) of a rotation vector (3,), radians, into ``out``."""
    theta = math.sqrt((rv[0] * rv[0] + rv[1] * rv[1]) + rv[2] * rv[2])
    if theta < 1e-12:
        for a in range(3):
            for b in range(3):
                out[a, b] = 1.0 if a == b else 0.0
        return
    kx, ky, kz = rv[0] / theta, rv[1] / theta, rv[2] / theta
    s, c1 = math.sin(theta), 1.0 - math.cos(theta)
    # R = I + sin K + (1 - cos) K @ K, K the cross-product matrix of the unit axis.
    out[0, 0] = (1.0 + s * 0.0) + c1 * ((0.0 * 0.0 + -kz * kz) + ky * -ky)
    out[0, 1] = (0.0 + s * -kz) + c1 * ((0.0 * -kz + -kz * 0.0) + ky * kx)
    out[0, 2] = (0.0 + s * ky) + c1 * ((0.0 * ky + -kz * -kx) + ky * 0.0)
    out[1, 0] = (0.0 + s * kz) + c1 * ((kz * 0.0 + 0.0 * kz) + -kx * -ky)
    out[1, 1] = (1.0 + s * 0.0) + c1 * ((kz * -kz + 0.0 * 0.0) + -kx * kx)
    out[1, 2] = (0.0 + s * -kx) + c1 * ((kz * ky + 0.0 * -kx) + -kx * 0.0)
    out[2, 0] = (0.0 + s * -ky) + c1 * ((-ky * 0.0 + kx * kz) + 0.0 * -ky)
    out[2, 1] = (0.0 + s * kx) + c1 * ((-ky * -kz + kx * 0.0) + 0.0 * kx)
    out[2, 2] = (1.0 + s * 0.0) + c1 * ((-ky * ky + kx * -kx) + 0.0 * 0.0)


@njit(cache=True, nogil=True, error_model="numpy")
def is_orthogonal(m: np.ndarray) -> bool:
    """Return whether ``m @ m.T`` is the identity to 1e-12 (scipy's test before its SVD)."""
    for a in range(3):
        for b in range(3):
            g = (m[a, 0] * m[b, 0] + m[a, 1] * m[b, 1]) + m[a, 2] * m[b, 2]
            if not abs(g - (1.0 if a == b else 0.0)) <= 1e-12:
                return False
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def quat_from_matrix(m: np.ndarray, q: np.ndarray) -> None:
    """Write the unit quaternion (x, y, z, w) of a rotation matrix (3, 3) into ``q`` (4,)."""
    trace = (m[0, 0] + m[1, 1]) + m[2, 2]
    choice, best = 0, m[0, 0]
    for i in (1, 2):
        if m[i, i] > best:
            choice, best = i, m[i, i]
    if trace > best:
        choice = 3
    if choice == 3:
        q[0] = m[2, 1] - m[1, 2]
        q[1] = m[0, 2] - m[2, 0]
        q[2] = m[1, 0] - m[0, 1]
        q[3] = 1.0 + trace
    else:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q[i] = (1.0 - trace) + 2.0 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    norm = math.sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3])
    for a in range(4):
        q[a] = q[a] / norm


@njit(cache=True, nogil=True, error_model="numpy")
def rotvec_from_matrix(m: np.ndarray, out: np.ndarray) -> None:
    """Write the rotation vector (3,), radians, of a rotation matrix (3, 3) into ``out``."""
    q = np.empty(4)
    quat_from_matrix(m, q)
    if q[3] < 0 or (q[3] == 0 and (q[0] < 0 or (q[0] == 0 and (q[1] < 0 or (
            q[1] == 0 and q[2] < 0))))):
        for a in range(4):
            q[a] = -q[a]
    ax = math.sqrt((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2])
    angle = 2.0 * math.atan2(ax, q[3])
    if angle <= 1e-3:
        a2 = angle * angle
        scale = 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
    else:
        scale = angle / math.sin(angle / 2.0)
    for a in range(3):
        out[a] = scale * q[a]


@njit(cache=True, nogil=True, error_model="numpy")
def _wrap_pi(angle: float) -> float:
    # scipy's cython kernel wraps by adding or subtracting 2 pi, exact inside (-pi, pi].
    if angle < -math.pi:
        return angle + 2.0 * math.pi
    if angle > math.pi:
        return angle - 2.0 * math.pi
    return angle


@njit(cache=True, nogil=True, error_model="numpy")
def euler_from_matrix(m: np.ndarray, out: np.ndarray) -> None:
    """Write our Euler angles (x, y, z), degrees, of a rotation matrix (3, 3) into ``out``.

    Intrinsic 'ZXY' as in scipy: a gimbal lock (x = +-90) sets the last angle (y) to 0.
    """
    q = np.empty(4)
    quat_from_matrix(m, q)
    # scipy's permutation for intrinsic ZXY: axes reversed to (y, x, z), sign -1.
    a = q[3] - q[0]
    b = q[1] - q[2]
    c = q[0] + q[3]
    d = -q[2] - q[1]
    half_sum = math.atan2(b, a)
    half_diff = math.atan2(d, c)
    middle = 2.0 * math.atan2(math.hypot(c, d), math.hypot(a, b))
    first = 0.0                                  # scipy's angle index 2 (intrinsic: first)
    if abs(middle) <= GIMBAL_EPS:
        third = 2.0 * half_sum
    elif abs(middle - math.pi) <= GIMBAL_EPS:
        third = 2.0 * half_diff
    else:
        first = half_sum - half_diff
        third = half_sum + half_diff
    third = -third
    middle = middle - math.pi / 2.0
    z, x, y = _wrap_pi(third), _wrap_pi(middle), _wrap_pi(first)
    out[0] = math.degrees(x)
    out[1] = math.degrees(y)
    out[2] = math.degrees(z)


@njit(cache=True, nogil=True, error_model="numpy")
def _wrap_180(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


@njit(cache=True, nogil=True, error_model="numpy")
def _violation(e: np.ndarray, limits: np.ndarray) -> float:
    total = 0.0
    for a in range(3):
        total += max(e[a] - limits[a, 1], 0.0) + max(limits[a, 0] - e[a], 0.0)
    return total


@njit(cache=True, nogil=True, error_model="numpy")
def euler_within_limits_into(local: np.ndarray, limits: np.ndarray, axis_code: np.ndarray,
                             out: np.ndarray) -> None:
    """Write Euler angles (17, 3), degrees, of local matrices (17, 3, 3), nearer the limits.

    Parameters
    ----------
    limits : ndarray (17, 3, 2), degrees
    axis_code : ndarray (17,) int, GENERAL or SINGLE_X / SINGLE_Y / SINGLE_Z per joint
    """
    first = np.empty(3)
    second = np.empty(3)
    for j in range(local.shape[0]):
        m = local[j]
        code = axis_code[j]
        if code != GENERAL:
            out[j, 0] = out[j, 1] = out[j, 2] = 0.0
            if code == SINGLE_X:
                out[j, 0] = math.degrees(math.atan2(m[2, 1], m[1, 1]))
            elif code == SINGLE_Y:
                out[j, 1] = math.degrees(math.atan2(m[0, 2], m[0, 0]))
            continue
        euler_from_matrix(m, first)
        second[0] = _wrap_180(_wrap_180(180.0 - first[0]))
        second[1] = _wrap_180(first[1] + 180.0)
        second[2] = _wrap_180(first[2] + 180.0)
        use = second if _violation(second, limits[j]) < _violation(first, limits[j]) - 1e-6 else first
        for a in range(3):
            out[j, a] = use[a]


@njit(cache=True, nogil=True, error_model="numpy")
def rotvecs_into(local: np.ndarray, out: np.ndarray) -> bool:
    """Write rotation vectors (J, 3) of matrices (J, 3, 3); return False if one is not a rotation.

    scipy orthogonalises a matrix off by more than 1e-12 and rejects a reflection; the
    caller hands such a case to scipy.
    """
    for j in range(local.shape[0]):
        m = local[j]
        det = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
               - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
               + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
        if not (det > 0 and is_orthogonal(m)):
            return False
        rotvec_from_matrix(m, out[j])
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def pose_from_rotvecs(rotvecs: np.ndarray, limits: np.ndarray, axis_code: np.ndarray,
                      local: np.ndarray, euler: np.ndarray) -> None:
    """Write local matrices (17, 3, 3) and their Euler angles within limits (17, 3) of rotvecs (17, 3)."""
    for j in range(rotvecs.shape[0]):
        matrix_from_rotvec(rotvecs[j], local[j])
    euler_within_limits_into(local, limits, axis_code, euler)


@njit(cache=True, nogil=True, error_model="numpy")
def poses_from_rotvecs(rotvecs: np.ndarray, limits: np.ndarray, axis_code: np.ndarray,
                       local: np.ndarray, euler: np.ndarray) -> None:
    """Write :func:`pose_from_rotvecs` of every frame: rotvecs (F, 17, 3) to local (F, 17, 3, 3)
    and euler (F, 17, 3)."""
    for k in range(rotvecs.shape[0]):
        pose_from_rotvecs(rotvecs[k], limits, axis_code, local[k], euler[k])


@njit(cache=True, nogil=True, error_model="numpy")
def frames_rotvecs_into(local: np.ndarray, out: np.ndarray, ok: np.ndarray) -> None:
    """Write :func:`rotvecs_into` of every frame, local (F, J, 3, 3) to out (F, J, 3); ok (F,)
    says which frames' matrices were all rotations (the others are for scipy)."""
    for k in range(local.shape[0]):
        ok[k] = rotvecs_into(local[k], out[k])
