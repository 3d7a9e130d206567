"""Front/back branch choice of every limb over the whole clip ("mtp+"), by Viterbi.

A limb joint (knee, ankle, elbow, wrist) lies on the ray through its label and on
the sphere of its bone length around its parent: two points, in front of and
behind the parent (READING.md, "Depth ambiguity, measured"). The labels fit both;
the frame-by-frame solve keeps the branch closest to the previous frame, so one
wrong choice near the image plane persists. Here each limb (upper + lower bone)
has four states per frame (two branches of each bone), and the path through the
clip minimises

* joint limits as soft penalties: the knee bends only backwards, the hip extends
  at most ~25 degrees, the elbow bends only to the front side of the upper arm;
* second-order smoothness: squared acceleration (second difference) of the two
  joints over three frames (:func:`viterbi2`, states taken in pairs).

Near the image plane the branches meet and switching is cheap; away from it the
limits decide. Why second order: ``benchmarks/flip_diagnosis.py`` found the truth's
branches costing *more* than the flipped ones under a first-order (displacement)
cost. In discrete frames a bone that crosses the image plane jumps from one side
to the other, while one that bounces back stays close; the acceleration charges the
bounce (the depth velocity reverses) instead. The labels are smoothed over frames
for this choice only (:data:`LABEL_SMOOTHING`), since near the image plane 1 px of
noise moves the ray-sphere points by centimetres and the acceleration amplifies it.
The result is a starting point for :mod:`recon.mtp.positions`. The second choice, on a
refined clip's own rays, prices the accelerations with each pair of branches drawn
together by :data:`GAP_SHRINK_AGAIN_M` (:func:`gap_shrunk`): a refined clip rounds a limb's
crossing of the image plane into a bounce whose two points stay apart, and the jump
across that gap should not cost the crossing more than the bounce.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..camera import Camera
from ..kinematics import unit_vectors
from ..skeleton import JOINT_INDEX as JI, Skeleton, rest_positions
from . import compiled_paths as cp
from . import pose_prior

# (root of the limb, middle joint, end joint, kind)
LIMBS = (("l_hip", "l_knee", "l_ankle", "leg"), ("r_hip", "r_knee", "r_ankle", "leg"),
         ("l_shoulder", "l_elbow", "l_wrist", "arm"),
         ("r_shoulder", "r_elbow", "r_wrist", "arm"))
STEP_M = 0.1            # displacement per frame that costs as much as one unit of limit penalty
W_STEP = 0.0            # weight of that first-order cost: off, it prefers a limb that bounces
                        # back at the image plane to one that crosses it (flip_diagnosis.py)
ACCEL_M = 0.1           # second difference per frame that costs one unit ...
W_ACCEL = 1.0           # ... times this
LIMIT_SCALE = 0.1       # a limit exceeded by this (sine of the angle) costs one unit
HIP_EXTENSION_SIN = np.sin(np.radians(30.0))
SHOULDER_EXTENSION_SIN = np.sin(np.radians(45.0))  # upper arm behind the frontal plane
HINGE_TOLERANCE_SIN = np.sin(np.radians(0.0))   # a knee or elbow bent the wrong way costs from
                        # 0 degrees on (10: seeds 0-2 53.9 mm, 39.4 % flips, auto 106.7 mm and
                        # 56.4 %; 0: 51.9, 37.0 %, 103.9 and 48.1 %; seed 0: 10 / 5 / 2.5 / 0 /
                        # -5 degrees 49.2 / 48.5 / 48.0 / 47.4 / 47.8 mm)
PULL_M = 0.6            # distance from the per-frame solve that costs one unit
PULL = {"leg": 0.0, "arm": 0.3}
FIXED = 1e6             # the cost of leaving the given first frame's branch
ARM_WEIGHT = 0.5        # the elbow's cue is weaker: the upper arm twists +-90 degrees



def ray_sphere(rays: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Return the two points (..., 2, 3) where unit rays (..., 3) from the origin cut a sphere.

    The near point first. Where the ray misses the sphere both are the point of the
    ray closest to the centre, pulled onto the sphere.
    """
    along = np.sum(rays * centre, axis=-1)
    disc = along ** 2 - np.sum(centre ** 2, axis=-1) + radius ** 2
    root = np.sqrt(np.maximum(disc, 0.0))
    t = np.stack([along - root, along + root], axis=-1)
    pts = t[..., None] * rays[..., None, :]
    off = pts - centre[..., None, :]
    return centre[..., None, :] + radius * unit_vectors(off)


AXES = "legs: hip line, pelvis to chest; arms: shoulder line, chest to neck"
"""The body axes of :func:`body_axes`, which the pose prior's file names (it was fitted in them)."""


def body_axes(x: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the subject's left, up and forward unit vectors (F, 3) from positions (F, 17, 3).

    The legs' axes: the hip line, and up from the pelvis to the chest (the waist leans
    with the lumbar curve). The arms': the shoulder line, and up from the chest to the
    neck (:data:`AXES`).
    """
    if kind == "leg":
        left = x[:, JI["l_hip"]] - x[:, JI["r_hip"]]
        up = x[:, JI["chest"]] - x[:, JI["pelvis"]]
    else:
        left = x[:, JI["l_shoulder"]] - x[:, JI["r_shoulder"]]
        up = x[:, JI["neck"]] - x[:, JI["chest"]]
    left = unit_vectors(left)
    up = unit_vectors(up - np.sum(up * left, axis=-1, keepdims=True) * left)
    return left, up, np.cross(left, up)


def limit_penalty(root: np.ndarray, mid: np.ndarray, end: np.ndarray, axes, kind: str,
                  side: float) -> np.ndarray:
    """Return the joint-limit penalty (...,) of limb positions, 0 inside the limits.

    ``axes`` are (left, up, forward), each broadcastable to the positions;
    ``side`` is +1 for the left limb, -1 for the right one.
    """
    left, up, forward = axes
    u = unit_vectors(mid - root)
    v = unit_vectors(end - mid)
    if kind == "leg":
        # the knee's front: perpendicular to the thigh, turned with it in the sagittal plane
        front = np.cross(u, left)
        hinge = np.maximum(np.sum(v * front, axis=-1) - HINGE_TOLERANCE_SIN, 0.0)
        extension = np.maximum(-np.sum(u * forward, axis=-1) - HIP_EXTENSION_SIN, 0.0)
        return (hinge ** 2 + extension ** 2) / LIMIT_SCALE ** 2
    bend = v - np.sum(v * u, axis=-1, keepdims=True) * u
    front = forward - np.sum(forward * u, axis=-1, keepdims=True) * u
    wrong = np.maximum(-np.sum(bend * front, axis=-1) - HINGE_TOLERANCE_SIN, 0.0)
    backwards = np.maximum(-np.sum(u * forward, axis=-1) - SHOULDER_EXTENSION_SIN, 0.0)
    return (ARM_WEIGHT * wrong ** 2 + backwards ** 2) / LIMIT_SCALE ** 2


W_PRIOR = 0.1          # cost per unit of log density below the limb's best state
PRIOR_CAP = 20.0        # log-density difference beyond which the prior says no more (50: seeds
                        # 0-2 true 50.1, auto 88.9 mm; 20: 49.8, 87.9)


def prior_penalty(root: np.ndarray, mid: np.ndarray, end: np.ndarray, axes, kind: str,
                  side: float, weight: float | None = None) -> np.ndarray:
    """Return the pose prior's cost (F, S) of each state (:mod:`recon.mtp.pose_prior`).

    ``weight`` (default ``W_PRIOR``) times the state's log density below the frame's most
    likely state, capped at ``PRIOR_CAP``; zeros when no prior is in use.
    """
    weight = W_PRIOR if weight is None else weight
    mixtures = pose_prior.active_prior()
    if mixtures is None or weight <= 0:
        return np.zeros(np.broadcast_shapes(root.shape, mid.shape)[:-1])
    logp = mixtures[kind].logpdf(pose_prior.limb_features(root, mid, end, axes, side))
    below = logp.max(axis=-1, keepdims=True) - logp
    return weight * np.minimum(below, PRIOR_CAP)


def frame_posture_costs(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return how unnatural each frame's posture of positions x (F, 17, 3) is: (the pose
    prior's negative log density (F,), the joint-limit penalty (F,)), each of the four limbs'
    (:data:`LIMBS`) in the body's own axes (:func:`body_axes`), summed over the limbs; NaN
    in a frame with a NaN joint.

    The prior is the active one (:func:`recon.mtp.pose_prior.active_prior`); without one
    its part is 0. The limits are :func:`limit_penalty`'s. Both are uncapped: they compare
    refined clips (:mod:`recon.auto_probe`, :mod:`recon.mtp.better_fit`), not a frame's
    candidate branches, whose prior :func:`prior_penalty` caps.
    """
    x = np.asarray(x, dtype=float)
    mixtures = pose_prior.active_prior()
    prior, limits = np.zeros(len(x)), np.zeros(len(x))
    with np.errstate(invalid="ignore"):
        for root, mid, end, kind in LIMBS:
            side = 1.0 if root.startswith("l_") else -1.0
            axes = body_axes(x, kind)
            joints = x[:, JI[root]], x[:, JI[mid]], x[:, JI[end]]
            limits += limit_penalty(*joints, axes, kind, side)
            if mixtures is not None:
                prior -= mixtures[kind].logpdf(pose_prior.limb_features(*joints, axes, side))
    bad = ~np.isfinite(x).all(axis=(1, 2))
    prior[bad] = limits[bad] = np.nan
    return prior, limits


def posture_costs(x: np.ndarray) -> tuple[float, float]:
    """Return :func:`frame_posture_costs` of positions x (F, 17, 3) averaged over the frames
    without a NaN joint; (0, 0) if there is none."""
    prior, limits = frame_posture_costs(x)
    ok = np.isfinite(prior) & np.isfinite(limits)
    if not ok.any():
        return 0.0, 0.0
    return float(np.mean(prior[ok])), float(np.mean(limits[ok]))


def viterbi(unary: np.ndarray, transition: np.ndarray) -> np.ndarray:
    """Return the state path (F,) minimising unary (F, S) plus transition (F-1, S, S) costs.

    Compiled (:func:`recon.mtp.compiled_paths.viterbi_path`); :func:`viterbi_reference`
    is the same recursion in numpy.
    """
    unary = np.asarray(unary, float)
    path = np.empty(unary.shape[0], np.int64)
    cp.viterbi_path(unary, np.asarray(transition, float), path)
    return path


def viterbi2(unary: np.ndarray, step: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Return the state path (F,) minimising unary, pairwise and triple-wise costs.

    Parameters
    ----------
    unary : ndarray (F, S)
    step : ndarray (F-1, S, S), cost of (state k, state k+1)
    accel : ndarray (F-2, S, S, S), cost of (state k, k+1, k+2)

    Compiled (:func:`recon.mtp.compiled_paths.viterbi2_path`); :func:`viterbi2_reference`
    is the same recursion in numpy.
    """
    unary = np.asarray(unary, float)
    if unary.shape[0] < 3:
        return viterbi(unary, step)
    path = np.empty(unary.shape[0], np.int64)
    cp.viterbi2_path(unary, np.asarray(step, float), np.asarray(accel, float), path)
    return path


def viterbi_reference(unary: np.ndarray, transition: np.ndarray) -> np.ndarray:
    """Return :func:`viterbi`'s path by numpy (the reference)."""
    n, s = unary.shape
    cost = unary[0].copy()
    back = np.zeros((n, s), dtype=int)
    for k in range(1, n):
        total = cost[:, None] + transition[k - 1]
        back[k] = np.argmin(total, axis=0)
        cost = total[back[k], np.arange(s)] + unary[k]
    path = np.empty(n, dtype=int)
    path[-1] = int(np.argmin(cost))
    for k in range(n - 1, 0, -1):
        path[k - 1] = back[k, path[k]]
    return path


def viterbi2_reference(unary: np.ndarray, step: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Return :func:`viterbi2`'s path by numpy (the reference): the chain is run over pairs
    of consecutive states, S**2 of them."""
    n, s = unary.shape
    if n < 3:
        return viterbi_reference(unary, step)
    cost = unary[0][:, None] + step[0] + unary[1][None, :]            # (i=s0, j=s1)
    back = np.zeros((n, s, s), dtype=int)
    for k in range(2, n):
        total = cost[:, :, None] + accel[k - 2]                          # (h, i, j)
        back[k] = np.argmin(total, axis=0)
        best = np.take_along_axis(total, back[k][None], axis=0)[0]
        cost = best + step[k - 1] + unary[k][None, :]
    path = np.empty(n, dtype=int)
    path[-2], path[-1] = np.unravel_index(int(np.argmin(cost)), cost.shape)
    for k in range(n - 1, 1, -1):
        path[k - 2] = back[k, path[k - 1], path[k]]
    return path


def _rays(points: np.ndarray, camera: Camera) -> np.ndarray:
    d = np.concatenate([(points - [camera.cx, camera.cy]) / camera.focal_px,
                        np.ones(points.shape[:-1] + (1,))], axis=-1)
    return unit_vectors(d)


@dataclass(frozen=True)
class LimbProblem:
    """One limb's branch problem over the clip: four candidate states per frame and their costs.

    State ``2 * i + j``: the middle joint on ray-sphere point ``i`` (0 near the
    camera, 1 far) and the end joint on its point ``j`` around that middle.

    Attributes
    ----------
    joints : (root, middle, end) joint indices
    mids, ends : ndarray (F, 4, 3), the middle and end joint of each state, metres
    limits : ndarray (F, 4), joint-limit penalty of each state
    pull : ndarray (F, 4), cost of the distance to the starting positions
    step : ndarray (F-1, 4, 4), first-order smoothness cost of each transition
    accel : ndarray (F-2, 4, 4, 4), second-order smoothness cost of each three states
    near : ndarray (F,), the state closest to the starting positions
    """

    joints: tuple[int, int, int]
    mids: np.ndarray = field(repr=False)
    ends: np.ndarray = field(repr=False)
    limits: np.ndarray = field(repr=False)
    pull: np.ndarray = field(repr=False)
    step: np.ndarray = field(repr=False)
    accel: np.ndarray = field(repr=False)
    near: np.ndarray = field(repr=False)

    def unary(self) -> np.ndarray:
        """Return the per-frame cost (F, 4), frame 0 held to the given first frame's state."""
        unary = self.limits + self.pull
        unary[0] += np.where(np.arange(4) == self.near[0], 0.0, FIXED)
        return unary


def _ray_or_start(rays: np.ndarray, seen: np.ndarray, x: np.ndarray, joint: int) -> np.ndarray:
    """Return the rays (F, 3) of one joint: through its label where seen, else through x."""
    return np.where(seen[:, joint, None], rays[:, joint], unit_vectors(x[:, joint]))


def limb_states(x: np.ndarray, rays: np.ndarray, seen: np.ndarray, skeleton: Skeleton,
                limb: tuple[str, str, str, str], w_prior: float | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return one limb's four states around positions x (F, 17, 3): middle and end joints
    (F, 4, 3) each, and their joint-limit plus pose-prior cost (F, 4) (:class:`LimbProblem`)."""
    root_name, mid_name, end_name, kind = limb
    rest = rest_positions(skeleton)
    r, m, e = JI[root_name], JI[mid_name], JI[end_name]
    len_upper = float(np.linalg.norm(rest[m] - rest[r]))
    len_lower = float(np.linalg.norm(rest[e] - rest[m]))
    # A hidden label keeps its two branches: its ray is taken through the starting
    # position instead, so that the path can still cross to the other side (with the
    # start's position as the only candidate, a limb that was mirrored when its label
    # went missing stayed mirrored after it came back).
    mids = ray_sphere(_ray_or_start(rays, seen, x, m), x[:, r], len_upper)   # (F, 2, 3)
    ends = ray_sphere(_ray_or_start(rays, seen, x, e)[:, None], mids, len_lower)  # (F, 2, 2, 3)
    mid_s = np.repeat(mids, 2, axis=1)                                 # (F, 4, 3)
    end_s = ends.reshape(len(x), 4, 3)
    axes = tuple(a[:, None] for a in body_axes(x, kind))
    side = 1.0 if root_name.startswith("l_") else -1.0
    limits = limit_penalty(x[:, None, r], mid_s, end_s, axes, kind, side)
    return mid_s, end_s, limits + prior_penalty(x[:, None, r], mid_s, end_s, axes, kind, side,
                                                w_prior)


GAP_SHRINK_AGAIN_M = 0.15  # m: the second choice's accelerations see each pair of branches
                        # this much closer (eval --all-shared --seeds 3, seeds 0-2 / 3-5,
                        # true: none 41.1 / 41.7 mm, 21.2 / 21.9 % flips; 0.15 40.0 / 40.6,
                        # 18.6 / 20.0 %; auto 76.0 / 77.0 to 75.6 / 77.5)
REAL_SHARE = 0.1        # ... plus this share of the accelerations of the real points (none:
                        # 39.2 / 40.5 mm, but a true bounce 6 cm from the image plane, high
                        # knees, had its turning frame mirrored)


def _closed(pairs: np.ndarray, shrink: float) -> np.ndarray:
    """Return point pairs (..., 2, 3) drawn together about their centres: each pair's gap
    shortened by ``shrink`` (m), to nothing below it."""
    centre = pairs.mean(axis=-2, keepdims=True)
    gap = np.linalg.norm(pairs[..., 0, :] - pairs[..., 1, :], axis=-1)
    keep = np.maximum(1.0 - shrink / np.maximum(gap, 1e-12), 0.0)
    return centre + (pairs - centre) * keep[..., None, None]


def gap_shrunk(mid_s: np.ndarray, end_s: np.ndarray, shrink: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return the states' middle and end joints (F, 4, 3) (:class:`LimbProblem`) with each
    pair of ray-sphere points drawn together by ``shrink`` (m, :func:`_closed`): first the
    middle joint's, then each end pair, moved with its middle joint, about its own centre.

    Near the image plane 1 px of noise keeps a bone's two points centimetres apart, and a
    refined clip rounds a limb's crossing of the plane into a bounce that keeps them
    apart: in the candidates a crossing then jumps that gap, and the accelerations charge
    it as they would a real jump (arm stretches: an elbow bounced for 11 frames).
    """
    if shrink <= 0:
        return mid_s, end_s
    mids = _closed(mid_s[:, ::2], shrink)                               # (F, 2, 3)
    ends = end_s.reshape(len(end_s), 2, 2, 3) + (mids - mid_s[:, ::2])[:, :, None]
    return np.repeat(mids, 2, axis=1), _closed(ends, shrink).reshape(len(end_s), 4, 3)


def limb_problem(x: np.ndarray, rays: np.ndarray, seen: np.ndarray, skeleton: Skeleton,
                 limb: tuple[str, str, str, str], w_prior: float | None = None,
                 shrink: float = 0.0) -> LimbProblem:
    """Return the branch problem of one limb of :data:`LIMBS` around positions x (F, 17, 3),
    the pose prior weighed by ``w_prior`` (default :data:`W_PRIOR`), the accelerations those
    of the points drawn together by ``shrink`` (m, :func:`gap_shrunk`; with it
    :data:`REAL_SHARE` of the real points' added)."""
    kind = limb[3]
    r, m, e = JI[limb[0]], JI[limb[1]], JI[limb[2]]
    mid_s, end_s, limits = limb_states(x, rays, seen, skeleton, limb, w_prior)
    dist = (np.sum((mid_s - x[:, None, m]) ** 2, axis=-1)
            + np.sum((end_s - x[:, None, e]) ** 2, axis=-1))
    # where the limits say nothing, the per-frame solve's branch is kept
    pull = PULL[kind] * dist / PULL_M ** 2
    step = (np.sum((mid_s[1:, None] - mid_s[:-1, :, None]) ** 2, axis=-1)
            + np.sum((end_s[1:, None] - end_s[:-1, :, None]) ** 2, axis=-1)) / STEP_M ** 2
    accel = np.empty((max(len(x) - 2, 0), 4, 4, 4))
    cp.limb_accelerations(mid_s, end_s, float(W_ACCEL), float(ACCEL_M ** 2), accel)
    if shrink > 0:
        real = accel
        accel = np.empty_like(real)
        cp.limb_accelerations(*gap_shrunk(mid_s, end_s, shrink), float(W_ACCEL),
                              float(ACCEL_M ** 2), accel)
        accel += REAL_SHARE * real
    return LimbProblem((r, m, e), mid_s, end_s, limits, pull, W_STEP * step, accel,
                       np.argmin(dist, axis=1))


def accelerations_reference(x: np.ndarray) -> np.ndarray:
    """Return squared second differences (F-2, S, S, S) of candidate positions x (F, S, 3).

    The readable reference of :func:`recon.mtp.compiled_paths.limb_accelerations`, which
    :func:`limb_problem` calls: ``W_ACCEL * (A(mids) + A(ends)) / ACCEL_M ** 2`` in one
    pass, bit for bit, without the arrays of 64 triples per frame between.
    """
    a = x[:-2, :, None, None] - 2.0 * x[1:-1, None, :, None] + x[2:, None, None, :]
    return np.sum(a ** 2, axis=-1)


def limb_rays(points: np.ndarray, confidence: np.ndarray,
              camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Return unit rays (F, 17, 3) through the labels and which labels are seen (F, 17)."""
    seen = (np.asarray(confidence) > 0) & np.isfinite(points).all(axis=-1)
    return _rays(np.nan_to_num(np.asarray(points, float)), camera), seen


LABEL_SMOOTHING = 1.0   # std (frames) of the Gaussian over frames applied to the labels: near
                        # the image plane 1 px of noise moves the ray-sphere points by cm


def seen_labels(points: np.ndarray, confidence: np.ndarray) -> np.ndarray:
    """Return which labels (F, 17) are seen: confidence above 0 and finite."""
    return (np.asarray(confidence) > 0) & np.isfinite(points).all(axis=-1)


def smoothed_labels(points: np.ndarray, seen: np.ndarray, sigma: float) -> np.ndarray:
    """Return labels (F, 17, 2) averaged over neighbouring frames where seen (NaN elsewhere).

    A Gaussian of std ``sigma`` frames, normalised over the seen frames only.
    """
    if sigma <= 0:
        return points
    weight = seen.astype(float)[..., None]
    values = np.where(weight > 0, np.nan_to_num(np.asarray(points, float)), 0.0)
    num = gaussian_filter1d(values, sigma, axis=0, mode="nearest")
    den = gaussian_filter1d(weight, sigma, axis=0, mode="nearest")
    return np.where(seen[..., None], num / np.maximum(den, 1e-9), np.nan)


def choose_branches(start: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                    camera: Camera, skeleton: Skeleton, *,
                    label_smoothing: float | None = None) -> np.ndarray:
    """Return positions (F, 17, 3): ``start`` with each limb put on its best branch path.

    Parameters
    ----------
    start : ndarray (F, 17, 3), camera coordinates, metres (the torso is kept)
    points : ndarray (F, 17, 2), labels, px; NaN where missing
    confidence : ndarray (F, 17), 0 where missing
    camera : Camera, the reconstructor's camera (identity pose)
    skeleton : Skeleton, the bone lengths
    label_smoothing : std of the labels' smoothing over frames (frames), default
        :data:`LABEL_SMOOTHING`; 0 for none
    """
    x = np.array(start, dtype=float)
    if x.shape[0] < 2:
        return x
    sigma = LABEL_SMOOTHING if label_smoothing is None else float(label_smoothing)
    smooth = smoothed_labels(points, seen_labels(points, confidence), sigma)
    rays, seen = limb_rays(smooth, confidence, camera)
    return _on_best_paths(x, rays, seen, skeleton)


W_PRIOR_AGAIN = 0.1     # the prior's weight in the second choice (eval --all-shared --seeds 3,
                        # true / auto-init: 0.2 gave 38.0 / 74.5 mm, 0.1 37.5 / 73.4; with the
                        # focal told 20 % short 43.6 against 42.4, where 0.2 mirrored the jog in
                        # place's elbow for 50 frames; docs/recon_measured.md, "The focal length
                        # told wrong")


def choose_branches_again(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Return positions (F, 17, 3) with each limb put on its best branch path, the candidates
    taken on the rays through ``positions`` themselves (a refined clip, :mod:`.positions`).

    The first choice's candidates lie on the noisy labels' rays around the per-frame
    solve's trunk: near the image plane they jitter by centimetres, and the truth's path
    often costs more under the accelerations than a mirrored one (``flip_diagnosis.py``).
    A refined clip is smooth and fits the labels, so its own rays give candidates whose
    accelerations mean what they say; the limits weigh the same, the prior
    :data:`W_PRIOR_AGAIN`.

    Parameters
    ----------
    positions : ndarray (F, 17, 3), camera coordinates, metres (the torso is kept)
    skeleton : Skeleton, the bone lengths
    """
    x = np.array(positions, dtype=float)
    if x.shape[0] < 2:
        return x
    return _on_best_paths(x, unit_vectors(x), np.ones(x.shape[:2], bool), skeleton,
                          W_PRIOR_AGAIN, GAP_SHRINK_AGAIN_M)


def _on_best_paths(x: np.ndarray, rays: np.ndarray, seen: np.ndarray, skeleton: Skeleton,
                   w_prior: float | None = None, shrink: float = 0.0) -> np.ndarray:
    """Return x (F, 17, 3), changed in place: every limb on its cheapest branch path."""
    for limb in LIMBS:
        problem = limb_problem(x, rays, seen, skeleton, limb, w_prior, shrink)
        path = (viterbi2(problem.unary(), problem.step, problem.accel) if W_ACCEL > 0
                else viterbi(problem.unary(), problem.step))
        _, m, e = problem.joints
        # Only a change of branch moves a joint: where the path agrees with the
        # starting positions (better than a noisy ray-sphere point), they stay.
        moved = np.nonzero(path != problem.near)[0]
        x[moved, m] = problem.mids[moved, path[moved]]
        x[moved, e] = problem.ends[moved, path[moved]]
    return x
