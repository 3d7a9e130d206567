"""Fit our skeleton's motion (root path and local rotations) to 3D joint positions.

The fit is closed-form and vectorised over frames (no iterations):

* the **skeleton** comes from the data (:func:`skeleton_for_positions`): median bone
  lengths; arms along +-X and legs along -Y in the rest pose (so elbows and knees
  bend about their Table 1 axes); for the branching joints (pelvis -> waist and hips,
  chest -> neck and shoulders) and the spine and neck, rest directions are the median
  directions seen in the parent's frame, so the fitted rotations stay small;
* **pelvis and chest** rotations: a Wahba (Kabsch) fit of their three children;
* **waist and neck** (one child each, 3 DOF): the rotation that points the bone at
  the child with the least turn from the joint above (their twist follows the chest);
* **shoulders and hips**: the upper arm or thigh points at the elbow or knee and its
  twist puts the forearm or shin in the hinge plane of the 1-DOF elbow (local Y) or
  knee (local X); when the limb is nearly straight the hinge plane is undefined, so
  the twist carries on from the previous frame (relative to the least turn from the
  parent); a limb bent up to 15 degrees the wrong way may be hyperextended (negative
  hinge angle) rather than twisted a half turn, whichever keeps the twist continuous;
* each joint aims from its *fitted* position at the *observed* child, so errors do
  not accumulate down the chains;
* ``on_rays`` (positions in camera coordinates, as mtp+ refines them): each child that a
  joint aims at, or that the pelvis's and chest's Wahba fits turn to, is first moved along
  its ray from the camera so that it lies a bone's length from its fitted parent, so that it
  projects where the positions do (a bone a few millimetres longer or shorter than the
  skeleton's otherwise moves its child's image by as much, and the joints below with it);
  those moves, smoothed over :data:`RAY_SMOOTH_S`, are the ones taken (eval --all-shared
  --modes mtp+, seed 0, true first frame, the aimed children only: 2D 0.84 / 7.03 to 0.81 /
  5.9 px, MPJPE 35.3 to 34.7 mm, flips 13.4 to 12.6 %; unsmoothed the same, but jitter 4.77
  to 5.75 m/s2, truth 4.89; the Wahba fits' children too: seeds 0-2 / 3-5, 36.6 / 36.2 to 36.4
  / 36.0 mm, auto-init 50.9 / 52.5 to 50.6 / 52.3). A standing ankle's move is held at its
  median through the stance (``still``): smoothed only, it slid the standing feet by 1-3 cm/s
  more than the positions do (the arm stretches 3.0 to 4.4 cm/s, the squats 5.9 to 7.5; held,
  4.0 and 6.9), at the same MPJPE.

The fit is exact when the positions come from a rigid skeleton with our DOF; the
error left is the data's own bone-length and shape variation (:func:`fit_errors`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.ndimage import gaussian_filter1d

from .kinematics import rotvecs_from_matrices, unit_vectors
from .motion import Motion
from .skeleton import JOINT_INDEX, JOINTS, PARENTS, Skeleton, SkeletonError, rest_positions

_J = JOINT_INDEX
_ARMS = (("l", 1.0), ("r", -1.0))
_STRAIGHT_SIN = np.sin(np.radians(3.0))
"""Below this bend (sine of the elbow or knee angle) the twist blends to the carried one."""
_HYPER_COS = np.cos(np.radians(15.0))
"""Bends the wrong way up to this angle are read as hyperextension, not as a twist."""
_HYPER_DOT = -0.5
"""... when they point this far from the parent's bend direction (cosine; -0.5 = 120 deg)."""
RAY_SMOOTH_S = 0.1
"""With ``on_rays``: the std of the Gaussian that smooths each joint's move along its ray over
time, seconds (eval --seeds 3, true / auto-init: 1.5 frames at 20 fps 36.5 / 50.9 mm, jitter
4.87 / 5.01 m/s2; 3 frames 36.6 / 50.9, 4.82 / 4.96)."""
RAY_MOVE_M = 0.05
"""With ``on_rays``: the largest move of a joint along its ray, metres."""


class FitError(ValueError):
    """Positions that cannot be fitted; the message says what is wrong."""



def _frames_from_axes(x: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """Return rotations (F, 3, 3) whose columns are x, the part of y_hint normal to x, z."""
    xu = unit_vectors(x)
    yu = unit_vectors(y_hint - np.sum(y_hint * xu, axis=-1, keepdims=True) * xu)
    return np.stack([xu, yu, np.cross(xu, yu)], axis=-1)


def _kabsch(rest: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Return rotations (F, 3, 3) best taking rest vectors (K, 3) to observed (F, K, 3)."""
    m = np.einsum("fki,kj->fij", observed, rest)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, 2] *= d[:, None]
    return u @ vt


def _least_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the smallest rotations (F, 3, 3) taking unit vectors a (F, 3) to b (F, 3)."""
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    k = np.zeros(a.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k -= np.swapaxes(k, -1, -2)
    scale = 1.0 / np.maximum(1.0 + c, 1e-9)
    return np.eye(3) + k + (k @ k) * scale[..., None, None]


def _check_positions(positions: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[1:] != (len(JOINTS), 3):
        raise FitError(f"joint positions must have shape (F, 17, 3), got {np.shape(positions)}")
    if not np.all(np.isfinite(p)):
        frame = int(np.flatnonzero(~np.isfinite(p).all(axis=(1, 2)))[0])
        raise FitError(f"joint positions contain NaN or infinity (first at frame {frame}); "
                       "fill the gaps before fitting")
    return p


def _pelvis_frames(p: np.ndarray) -> np.ndarray:
    return _frames_from_axes(p[:, _J["l_hip"]] - p[:, _J["r_hip"]],
                             p[:, _J["waist"]] - p[:, _J["pelvis"]])


def _chest_frames(p: np.ndarray) -> np.ndarray:
    return _frames_from_axes(p[:, _J["l_shoulder"]] - p[:, _J["r_shoulder"]],
                             p[:, _J["neck"]] - p[:, _J["chest"]])


def _median_direction(frames: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    local = np.einsum("fji,fj->fi", frames, unit_vectors(vectors))
    return unit_vectors(np.median(local, axis=0))


def skeleton_for_positions(positions: np.ndarray) -> Skeleton:
    """Return a skeleton that the positions (F, 17, 3), metres, Y up, fit closely.

    Bone lengths are medians over frames. Arms lie along +-X and legs along -Y; the
    other rest directions are the median directions seen in the parent's frame.
    The root offset puts the lower ankle on the floor (y = 0) in the rest pose.
    """
    p = _check_positions(positions)
    lengths = np.median(np.linalg.norm(p[:, 1:] - p[:, list(PARENTS[1:])], axis=2), axis=0)
    if np.any(lengths <= 1e-6):
        short = [JOINTS[j + 1] for j in np.flatnonzero(lengths <= 1e-6)]
        raise FitError(f"bones ending at {short} have zero length; every joint needs its own "
                       "position")
    offsets = np.zeros((len(JOINTS), 3))
    for side, sign in _ARMS:
        offsets[_J[f"{side}_elbow"], 0] = offsets[_J[f"{side}_wrist"], 0] = sign
        offsets[_J[f"{side}_knee"], 1] = offsets[_J[f"{side}_ankle"], 1] = -1.0
    pelvis, chest = _pelvis_frames(p), _chest_frames(p)
    for child, parent, frames in (("waist", "pelvis", pelvis), ("l_hip", "pelvis", pelvis),
                                  ("r_hip", "pelvis", pelvis), ("chest", "waist", pelvis),
                                  ("neck", "chest", chest), ("l_shoulder", "chest", chest),
                                  ("r_shoulder", "chest", chest), ("head", "neck", chest)):
        offsets[_J[child]] = _median_direction(frames, p[:, _J[child]] - p[:, _J[parent]])
    offsets[1:] *= lengths[:, None]
    offsets[0] = [0.0, -rest_positions(Skeleton(offsets))[[13, 16], 1].min(), 0.0]
    return Skeleton(offsets)


def _check_limb_axes(skeleton: Skeleton) -> None:
    o = skeleton.offsets
    for side, sign in _ARMS:
        for joint, axis, want in ((f"{side}_elbow", 0, sign), (f"{side}_wrist", 0, sign),
                                  (f"{side}_knee", 1, -1.0), (f"{side}_ankle", 1, -1.0)):
            if not np.allclose(unit_vectors(o[_J[joint]])[axis], want, atol=1e-6):
                raise SkeletonError(f"skeleton bone to {joint} must lie along "
                                    f"{'+-X' if axis == 0 else '-Y'} in the rest pose to fit "
                                    "its hinge; build it with skeleton_for_positions")


class _Fitter:
    """World rotations and fitted positions, filled root to leaves."""

    def __init__(self, skeleton: Skeleton, p: np.ndarray, on_rays: bool = False,
                 along: dict[int, np.ndarray] | None = None) -> None:
        self.o = skeleton.offsets
        self.p = p
        self.on_rays = on_rays
        # with on_rays: each target's move along its ray (F,), m, by joint; given, or found
        self.along = {} if along is None else along
        self.given_along = along is not None
        n = p.shape[0]
        self.world = np.broadcast_to(np.eye(3), (n, len(JOINTS), 3, 3)).copy()
        self.q = np.zeros_like(p)
        self.q[:, 0] = p[:, 0]

    def place(self, joint: str) -> None:
        """Set the fitted position of ``joint`` from its parent's fitted pose."""
        j = _J[joint]
        par = PARENTS[j]
        self.q[:, j] = self.q[:, par] + self.world[:, par] @ self.o[j]

    def kabsch(self, joint: str, children: tuple[str, ...]) -> np.ndarray:
        j = _J[joint]
        rest = self.o[[_J[c] for c in children]]
        seen = np.stack([self.target(_J[c], self.q[:, j]) - self.q[:, j] for c in children],
                        axis=1)
        return _kabsch(rest, seen)

    def target(self, joint: int, origin: np.ndarray) -> np.ndarray:
        """Return the point (F, 3) that the bone from ``origin`` (F, 3) to ``joint`` aims at:
        the observed joint; with :attr:`on_rays` that point moved along its ray from the
        camera's centre (the origin) by :attr:`along`, given, or found (:func:`_ray_move`)
        and kept there."""
        seen = self.p[:, joint]
        if not self.on_rays:
            return seen
        if not self.given_along:
            self.along[joint] = _ray_move(seen, origin, float(np.linalg.norm(self.o[joint])))
        dist = np.maximum(np.linalg.norm(seen, axis=-1, keepdims=True), 1e-12)
        return seen * (1.0 + self.along[joint][:, None] / dist)

    def aim(self, joint: str, child: str, start: np.ndarray) -> None:
        """Set ``joint``'s rotation: ``start`` turned least to point at the child's
        :meth:`target`."""
        j, c = _J[joint], _J[child]
        now = start @ unit_vectors(self.o[c])
        self.world[:, j] = _least_turn(now, unit_vectors(self.target(c, self.q[:, j])
                                                         - self.q[:, j])) @ start

    def hinge(self, upper: str, middle: str, lower: str, arm: bool, sign: float) -> None:
        """Fit a 3-DOF joint and its 1-DOF child so the lower bone lies in the hinge plane."""
        u_i, m_i, l_i = _J[upper], _J[middle], _J[lower]
        parent_rot = self.world[:, PARENTS[u_i]]
        rest_dir = np.array([sign, 0.0, 0.0]) if arm else np.array([0.0, -1.0, 0.0])
        u = unit_vectors(self.target(m_i, self.q[:, u_i]) - self.q[:, u_i])
        elbow = self.q[:, u_i] + np.linalg.norm(self.o[m_i]) * u
        f = unit_vectors(self.target(l_i, elbow) - elbow)
        bend_sign = 1.0 if arm else -1.0        # forearms bend to local +Z, shins to -Z
        fallback = _least_turn(parent_rot @ rest_dir, u) @ parent_rot
        b_fb = bend_sign * fallback[..., 2]
        b_fb = unit_vectors(b_fb - np.sum(b_fb * u, axis=-1, keepdims=True) * u)
        along = np.sum(f * u, axis=-1)
        b = _bend_directions(u, f - along[:, None] * u, b_fb, along)
        z = bend_sign * b
        if arm:
            x = sign * u
            y = np.cross(z, x)
        else:
            y = -u
            x = np.cross(y, z)
        rot = np.stack([x, y, z], axis=-1)
        local_f = np.einsum("fji,fj->fi", rot, f)
        if arm:
            angle = np.arctan2(-sign * local_f[:, 2], sign * local_f[:, 0])
            hinge = _axis_rotations(1, angle)
        else:
            angle = np.arctan2(-local_f[:, 2], -local_f[:, 1])
            hinge = _axis_rotations(0, angle)
        self.world[:, u_i] = rot
        self.place(middle)
        self.world[:, m_i] = rot @ hinge
        self.place(lower)


def _ray_move(seen: np.ndarray, origin: np.ndarray, length: float) -> np.ndarray:
    """Return how far (F,), m, each point ``seen`` (F, 3) moves along its ray from (0, 0, 0)
    to lie ``length`` from ``origin`` (F, 3): to the nearer of the two such points (where the
    ray passes farther, to its point nearest to ``origin``), at most :data:`RAY_MOVE_M`."""
    dist = np.linalg.norm(seen, axis=-1)
    ray = seen / np.maximum(dist, 1e-12)[:, None]
    middle = np.sum(ray * origin, axis=-1)
    half = np.sqrt(np.maximum(middle ** 2 - np.sum(origin * origin, axis=-1) + length ** 2, 0.0))
    near, far = middle - half, middle + half
    s = np.where(np.abs(near - dist) <= np.abs(far - dist), near, far)
    return np.clip(s - dist, -RAY_MOVE_M, RAY_MOVE_M)


def _bend_directions(u: np.ndarray, w: np.ndarray, b_fb: np.ndarray,
                     along: np.ndarray) -> np.ndarray:
    """Return the unit direction (F, 3) each forearm or shin bends towards, normal to u.

    Parameters
    ----------
    u : ndarray (F, 3), unit direction of the upper arm or thigh
    w : ndarray (F, 3), the lower bone's unit direction minus its part along ``u``
    b_fb : ndarray (F, 3), the bend direction of the least turn from the parent
    along : ndarray (F,), cosine of the bend angle

    The twist is carried from frame to frame as an angle about ``u`` from ``b_fb``: a
    nearly straight limb, whose bend direction is noise, keeps the previous frame's
    twist (the first frame: ``b_fb``'s). A limb bent less than 15 degrees may be read as
    hyperextended (bend reversed, a small negative hinge angle) instead of twisted by
    up to a half turn: whichever lies nearer the carried twist (the first frame: the
    hyperextension when the bend points more than 120 degrees away from ``b_fb``).
    """
    s = np.linalg.norm(w, axis=-1)
    blend = _STRAIGHT_SIN * np.clip(1.0 - s / _STRAIGHT_SIN, 0.0, 1.0) ** 2
    side = np.cross(u, b_fb)
    out = np.empty_like(w)
    # A sequential pass (each frame needs the previous twist), compiled: numpy's per-call
    # cost on 3-vectors would make it 20 times slower, and Python's floats 10 times.
    _carry_twist(np.ascontiguousarray(w, float), np.ascontiguousarray(b_fb, float),
                 np.ascontiguousarray(side, float), blend, s, along > _HYPER_COS, _HYPER_DOT, out)
    return unit_vectors(out)


@njit(cache=True, nogil=True, error_model="numpy")
def _carry_twist(w, b_fb, side, blend, size, may_flip, hyper_dot, out):
    # The frames of _bend_directions in turn: out (F, 3) the unnormalised bend directions.
    twist = 0.0
    for f in range(w.shape[0]):
        wf, bf, sf, k = w[f], b_fb[f], side[f], blend[f]
        c, d = math.cos(twist), math.sin(twist)
        r0, r1, r2 = c * bf[0] + d * sf[0], c * bf[1] + d * sf[1], c * bf[2] + d * sf[2]
        n0, n1, n2 = wf[0] + k * r0, wf[1] + k * r1, wf[2] + k * r2
        h0, h1, h2 = k * r0 - wf[0], k * r1 - wf[1], k * r2 - wf[2]
        if f == 0:
            flip = wf[0] * r0 + wf[1] * r1 + wf[2] * r2 < hyper_dot * size[f]
        else:
            norm_h = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
            norm_n = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            norm_h = norm_h if norm_h != 0.0 else 1e-12     # Python's "or 1e-12"
            norm_n = norm_n if norm_n != 0.0 else 1e-12
            cos_h = (h0 * r0 + h1 * r1 + h2 * r2) / norm_h
            cos_n = (n0 * r0 + n1 * r1 + n2 * r2) / norm_n
            flip = cos_h > cos_n
        if flip and may_flip[f]:
            x0, x1, x2 = h0, h1, h2
        else:
            x0, x1, x2 = n0, n1, n2
        out[f, 0], out[f, 1], out[f, 2] = x0, x1, x2
        twist = math.atan2(x0 * sf[0] + x1 * sf[1] + x2 * sf[2],
                           x0 * bf[0] + x1 * bf[1] + x2 * bf[2])


def _axis_rotations(axis: int, angle: np.ndarray) -> np.ndarray:
    """Return rotations (F, 3, 3) about local X (0) or Y (1) by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    m = np.broadcast_to(np.eye(3), angle.shape + (3, 3)).copy()
    i, k = ((1, 2) if axis == 0 else (2, 0))
    m[:, i, i] = m[:, k, k] = c
    m[:, k, i] = s
    m[:, i, k] = -s
    return m


def continuous_rotvecs(rotvecs: np.ndarray) -> np.ndarray:
    """Return rotation vectors (F, J, 3) with no 2-pi jumps between frames.

    A rotation vector r and r - 2 pi r/|r| are the same rotation. The quaternions are
    made sign-continuous over frames (each one in the hemisphere of the previous) and
    turned back into rotation vectors with angles in [0, 2 pi], so the vectors can be
    filtered and interpolated.
    """
    rv = np.asarray(rotvecs, dtype=float)
    theta = np.linalg.norm(rv, axis=-1, keepdims=True)
    axis = rv / np.maximum(theta, 1e-12)
    quat = np.concatenate([np.cos(theta / 2), np.sin(theta / 2) * axis], axis=-1)
    flips = np.sum(quat[1:] * quat[:-1], axis=-1) < 0
    sign = np.concatenate([np.ones((1,) + quat.shape[1:-1]),
                           np.cumprod(np.where(flips, -1.0, 1.0), axis=0)], axis=0)
    quat = quat * sign[..., None]
    vec = quat[..., 1:]
    half = np.arctan2(np.linalg.norm(vec, axis=-1, keepdims=True), quat[..., :1])
    return 2.0 * half * unit_vectors(vec)


def motion_from_positions(positions: np.ndarray, fps: float,
                          skeleton: Skeleton | None = None, on_rays: bool = False,
                          still: np.ndarray | None = None) -> Motion:
    """Return the motion of our skeleton that best reproduces joint positions.

    Parameters
    ----------
    positions : ndarray, shape (F, 17, 3) or (17, 3), metres, Y-up world (or any
        right-handed frame), joints in :data:`recon.skeleton.JOINTS` order, no NaN
    fps : float, frames per second of the positions
    skeleton : Skeleton, optional
        Rest offsets to fit; default :func:`skeleton_for_positions` (close to exact).
        Its arms must lie along +-X and legs along -Y.
    on_rays : bool
        The positions are in camera coordinates (the camera's centre at the origin), and
        each bone aims where its child, moved along its ray, lies a bone's length from the
        fitted parent (module docstring): the fitted joints project closer to the positions'.
    still : ndarray (F, 2), bool, or None
        With ``on_rays``: the standing ankles (left, right), whose moves along their rays are
        held through each stance, so that the fit slides no standing foot in depth.

    Returns
    -------
    Motion
        Root at the observed pelvis; rotation vectors continuous over frames.
    """
    p = _check_positions(positions)
    if not fps > 0:
        raise FitError(f"fps must be positive, got {fps}")
    skeleton = skeleton_for_positions(p) if skeleton is None else skeleton
    _check_limb_axes(skeleton)
    fit = _fit(_Fitter(skeleton, p, on_rays))
    if on_rays:
        # The moves along the rays, found frame by frame, jitter: near the image plane a
        # bone a millimetre short of its length needs centimetres of depth. Smoothed over
        # time they keep most of what they gain (module docstring).
        sigma = RAY_SMOOTH_S * fps
        along = {j: gaussian_filter1d(a, sigma, mode="nearest") for j, a in fit.along.items()}
        if still is not None:
            _held_in_stance(along, fit.along, np.asarray(still, dtype=bool))
        fit = _fit(_Fitter(skeleton, p, on_rays, along))
    return Motion(skeleton, p[:, 0].copy(), _local_rotvecs(fit.world), float(fps))


def _held_in_stance(along: dict[int, np.ndarray], found: dict[int, np.ndarray],
                    still: np.ndarray) -> None:
    """Set each ankle's move along its ray (``along``, F) to its median over each run of frames
    in which it stands (``still`` (F, 2), left and right), of the moves ``found``."""
    for side, joint in enumerate((_J["l_ankle"], _J["r_ankle"])):
        frames = np.flatnonzero(still[:, side])
        for run in np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1):
            if len(run):
                along[joint][run] = np.median(found[joint][run])


def _fit(fit: _Fitter) -> _Fitter:
    """Return ``fit`` with every joint's world rotation and position filled, root to leaves."""
    fit.world[:, 0] = fit.kabsch("pelvis", ("waist", "l_hip", "r_hip"))
    for joint in ("waist", "l_hip", "r_hip"):
        fit.place(joint)
    chest_guess = _kabsch(fit.o[[_J["neck"], _J["l_shoulder"], _J["r_shoulder"]]],
                          np.stack([fit.p[:, _J[c]] - fit.p[:, _J["chest"]]
                                    for c in ("neck", "l_shoulder", "r_shoulder")], axis=1))
    fit.aim("waist", "chest", chest_guess)
    fit.place("chest")
    fit.world[:, _J["chest"]] = fit.kabsch("chest", ("neck", "l_shoulder", "r_shoulder"))
    for joint in ("neck", "l_shoulder", "r_shoulder"):
        fit.place(joint)
    fit.aim("neck", "head", fit.world[:, _J["chest"]])
    fit.place("head")
    for side, sign in _ARMS:
        fit.hinge(f"{side}_shoulder", f"{side}_elbow", f"{side}_wrist", True, sign)
        fit.hinge(f"{side}_hip", f"{side}_knee", f"{side}_ankle", False, sign)
    return fit


def _local_rotvecs(world: np.ndarray) -> np.ndarray:
    local = world.copy()
    for j in range(1, len(JOINTS)):
        local[:, j] = np.swapaxes(world[:, PARENTS[j]], -1, -2) @ world[:, j]
    for leaf in ("head", "l_wrist", "r_wrist", "l_ankle", "r_ankle"):
        local[:, _J[leaf]] = np.eye(3)
    return continuous_rotvecs(rotvecs_from_matrices(local))


def fit_errors(motion: Motion, positions: np.ndarray) -> np.ndarray:
    """Return the distance (F, 17), metres, between the motion's joints and ``positions``."""
    return np.linalg.norm(motion.positions() - _check_positions(positions), axis=-1)


def fit_max_error(motion: Motion, positions: np.ndarray) -> float:
    """Return the largest joint distance, metres, between the motion and ``positions``."""
    return float(fit_errors(motion, positions).max())
