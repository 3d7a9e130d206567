"""The torso's turn over the whole clip ("mtp+"): mirrored or not, by the way the subject walks.

A torso turned ``a`` degrees from the image plane about its spine and one turned ``-a``
project alike: the labels of the shoulders and hips fix where they are across the
image, not which of them is nearer. The per-frame solve follows the turn of the
previous frame, so a turn that passes through the image plane (both candidates meet
there) may come out mirrored, and stays mirrored: a walk towards the camera reads as
a walk with the body turned 50-110 degrees off its path (``benchmarks/video_to_bvh.py``,
the walking videos).

People walk forwards. Where the pelvis moves over the floor at walking speed along a
straight path (in a turn the travel leads the facing), the torso state whose facing (the
hips' forward, :func:`recon.mtp.branches.body_axes`) lies closer to the direction of
travel is cheaper (:func:`travel`, :func:`walking_cost`). Two states per frame, the solve's and the
other, chosen by a first-order :func:`recon.mtp.branches.viterbi`:

* a change of state between frames costs the jump of the shoulders and hips it makes,
  so the path changes where the two candidates meet;
* the other state costs a little per frame (:data:`W_KEEP`), so that only a walk that
  says so clearly turns the torso;
* the path may change state only within :data:`WALK_REACH_S` of a walking frame, and
  keeps the state it has through a stop: with nothing to tell the turn, the solve's own
  jumps would decide (a jog in place went wrong that way);
* frame 0 keeps its state when the operator gave it; auto-init's guessed turn may go;
* each state costs what its limbs cost at best (:func:`limbs_cost`): joint limits and
  the pose prior of the limbs' best branches around that torso.

The mirrored candidate is the whole body turned about the spine (pelvis to neck) through
the pelvis by ``-2a``, with every seen limb joint then put on its label's ray at the
same distance along it (the branch choice of :mod:`recon.mtp.branches` picks the limbs'
front/back branches afterwards).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation, gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..camera import Camera
from ..kinematics import unit_vectors
from ..skeleton import JOINT_INDEX as JI, Skeleton
from .branches import FIXED, LIMBS, body_axes, limb_rays, limb_states, viterbi

TORSO_SIDES = ((JI["l_shoulder"], JI["r_shoulder"]), (JI["l_hip"], JI["r_hip"]))
TORSO_JOINTS = tuple(j for pair in TORSO_SIDES for j in pair)
LIMB_JOINTS = tuple(JI[n] for n in ("l_elbow", "l_wrist", "r_elbow", "r_wrist",
                                    "l_knee", "l_ankle", "r_knee", "r_ankle"))
WALK_SPEED_M_S = (0.5, 1.0)  # the direction of travel counts from the first speed on, fully
                              # from the second
W_WALK = 4.0            # cost of facing against the direction of travel (half at 90 degrees)
TURN_M = 0.05           # jump of a shoulder or hip between frames that costs one unit
W_KEEP = 0.15           # cost per frame of leaving the per-frame solve's turn (where the two
                        # candidates lie TURN_M or more apart; less near the image plane)
VELOCITY_SMOOTHING_S = 0.15  # std of the Gaussian over the pelvis path before differencing
DEPTH_SMOOTHING_S = 0.5   # ... and its depth, whose error grows with the distance: 12 m away
                          # the zombie walk's solve jitters by 3.6 % (43 cm), in bursts of 2-7 m/s,
                          # and with 0.15 no frame of its walk back read as one (eval --azimuth -90,
                          # mtp+, true first frame: 44.2 to 37.3 mm; 0.5 and 1.0 alike)
STRAIGHT_S = 0.5        # the path's straightness is measured over this long either side
STRAIGHT = (0.8, 0.95)  # chord over length: no weight at the first, full at the second
WALK_REACH_S = 1.0      # the path may change state only this near (s) to a walking frame
W_LIMBS = 3.0           # weight of what each state's limbs cost (limbs_cost): eval --seeds 3,
                        # mtp+, true first frame 44.9 to 41.9 mm, auto-init 77.4 to 76.5; 1, 10
                        # and 30 alike (41.9-42.2, 76.3-77.2); changes allowed away from walks
                        # too: 42.1 and 75.4, but the kick's flips went 6.8 to 19.5 %


def turn_angles(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return each frame's spine axis (F, 3) and the torso's turn out of the image plane (F,) rad.

    The turn is the angle of the left-right line (shoulders plus hips) from the image's x
    axis, about the spine, positive towards the camera's forward (far).

    Parameters
    ----------
    x : ndarray (F, 17, 3), camera coordinates, metres
    """
    spine = unit_vectors(x[:, JI["neck"]] - x[:, JI["pelvis"]])
    return spine, angle_about(spine, sum(x[:, a] - x[:, b] for a, b in TORSO_SIDES))


def angle_about(spine: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Return the angle (F,) rad of ``line`` (F, 3) about the unit ``spine`` (F, 3) from the
    image's x axis, positive towards the camera's forward (far)."""
    e1 = unit_vectors(np.array([1.0, 0.0, 0.0]) - spine[:, :1] * spine)
    e2 = np.cross(spine, e1)
    return np.arctan2(np.sum(line * e2, axis=-1), np.sum(line * e1, axis=-1))


def mirrored_about(x: np.ndarray, spine: np.ndarray, angle: np.ndarray, centre: int,
                   joints: tuple[int, ...], on_rays: tuple[int, ...], rays: np.ndarray,
                   seen: np.ndarray) -> np.ndarray:
    """Return positions x (F, 17, 3) with ``joints`` turned about ``spine`` (F, 3) through
    joint ``centre`` by ``-2 angle`` (F,) rad, so that they point the other way out of the
    image plane; each seen joint of ``on_rays`` is then put on its label's ray (``rays``
    (F, 17, 3), ``seen`` (F, 17)) at the same distance along it."""
    turn = Rotation.from_rotvec(spine * (-2.0 * angle)[:, None]).as_matrix()   # (F, 3, 3)
    out = np.array(x, dtype=float)
    middle = x[:, centre][:, None]
    picked = list(joints)
    out[:, picked] = middle + np.einsum("fij,fkj->fki", turn, x[:, picked] - middle)
    limbs = list(on_rays)
    on_ray = rays[:, limbs] * np.sum(rays[:, limbs] * out[:, limbs], axis=-1, keepdims=True)
    out[:, limbs] = np.where(seen[:, limbs, None], on_ray, out[:, limbs])
    return out


def mirrored(x: np.ndarray, rays: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Return the other candidate (F, 17, 3) of every frame: the body turned by ``-2a``.

    Parameters
    ----------
    x : ndarray (F, 17, 3), camera coordinates, metres
    rays : ndarray (F, 17, 3), unit rays through the labels
    seen : ndarray (F, 17), bool
    """
    spine, angle = turn_angles(x)
    return mirrored_about(x, spine, angle, JI["pelvis"], tuple(range(x.shape[1])),
                          LIMB_JOINTS, rays, seen)


def travel(x: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the pelvis's direction of travel over the floor (F, 3), unit, how much it
    counts (F,) in [0, 1], and the floor's up (3,), from positions x (F, 17, 3), metres.

    The weight is a ramp of the speed from ``WALK_SPEED_M_S[0]`` to ``[1]`` m/s times the
    path's straightness (:func:`_straightness`): 0 for a subject standing or turning. The
    path is smoothed over :data:`VELOCITY_SMOOTHING_S` across the image and over
    :data:`DEPTH_SMOOTHING_S` in depth, which a far subject's solve gets far less well. The
    floor is the plane across the clip's median spine. Both candidates of
    :func:`mirrored` share it: the turn is about the pelvis and the spine.
    """
    up = unit_vectors(np.median(x[:, JI["neck"]] - x[:, JI["pelvis"]], axis=0))
    root = gaussian_filter1d(x[:, 0], VELOCITY_SMOOTHING_S * fps, axis=0, mode="nearest")
    root[:, 2] = gaussian_filter1d(x[:, 0, 2], DEPTH_SMOOTHING_S * fps, mode="nearest")
    velocity = np.gradient(root, axis=0) * fps if len(x) > 1 else np.zeros_like(root)
    velocity -= np.sum(velocity * up, axis=-1, keepdims=True) * up
    speed = np.linalg.norm(velocity, axis=-1)
    lo, hi = WALK_SPEED_M_S
    weight = np.clip((speed - lo) / (hi - lo), 0.0, 1.0) * _straightness(root, up, fps)
    return velocity / np.maximum(speed, 1e-9)[:, None], weight, up


def walking_cost(x: np.ndarray, direction: np.ndarray, weight: np.ndarray,
                 up: np.ndarray) -> np.ndarray:
    """Return each frame's cost (F,) of the facing of positions x against the direction of
    travel (:func:`travel`): ``W_WALK * weight * (1 - cos) / 2`` of the angle between the
    hips' forward over the floor and the travel.

    Parameters
    ----------
    x : ndarray (F, 17, 3), camera coordinates, metres
    direction, weight, up : as :func:`travel` returns them
    """
    forward = body_axes(x, "leg")[2]
    forward = unit_vectors(forward - np.sum(forward * up, axis=-1, keepdims=True) * up)
    return W_WALK * weight * (1.0 - np.sum(forward * direction, axis=-1)) / 2.0


def _straightness(root: np.ndarray, up: np.ndarray, fps: float) -> np.ndarray:
    """Return a weight (F,) in [0, 1]: 1 where the pelvis path (F, 3) over the floor runs
    straight over +-``STRAIGHT_S`` (its chord over its length at least ``STRAIGHT[1]``), 0
    where it bends (``STRAIGHT[0]`` or less: a turn, where the travel leads the facing)."""
    flat = root - (root @ up)[:, None] * up
    half = max(1, round(STRAIGHT_S * fps))
    steps = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(flat, axis=0), axis=-1))]
    k = np.arange(len(root))
    a, b = np.maximum(k - half, 0), np.minimum(k + half, len(root) - 1)
    chord = np.linalg.norm(flat[b] - flat[a], axis=-1)
    ratio = chord / np.maximum(steps[b] - steps[a], 1e-9)
    lo, hi = STRAIGHT
    return np.clip((ratio - lo) / (hi - lo), 0.0, 1.0)


def limbs_cost(x: np.ndarray, rays: np.ndarray, seen: np.ndarray,
               skeleton: Skeleton) -> np.ndarray:
    """Return per frame (F,) what the limbs of a torso state x (F, 17, 3) cost at best.

    Each limb's four branch states around the state's shoulders and hips
    (:func:`recon.mtp.branches.limb_states`: the joints on their labels' rays), the
    cheapest one's joint-limit and pose-prior cost, summed over the four limbs. A torso
    turned the wrong way puts the arms or legs behind it: a knee bent forwards, an arm
    raised backwards, a posture people seldom take.
    """
    return sum(limb_states(x, rays, seen, skeleton, limb)[2].min(axis=1) for limb in LIMBS)


def choose_facing(start: np.ndarray, points: np.ndarray, confidence: np.ndarray,
                  camera: Camera, fps: float, *,
                  hold_first: bool = True,
                  skeleton: Skeleton | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return positions (F, 17, 3) with each frame's torso turn chosen, and which were mirrored (F,).

    Parameters
    ----------
    start : ndarray (F, 17, 3), camera coordinates, metres
    points : ndarray (F, 17, 2), labels, px; NaN where missing
    confidence : ndarray (F, 17), 0 where missing
    camera : Camera, the reconstructor's camera (identity pose)
    fps : float, frames per second
    hold_first : keep frame 0's turn (a first frame given by the operator); False lets the
        walk turn it too (auto-init's, whose turn the labels could not tell)
    skeleton : Skeleton or None, the subject's bone lengths: with it each state also costs
        :data:`W_LIMBS` times :func:`limbs_cost`
    """
    x = np.array(start, dtype=float)
    if len(x) < 2 or W_WALK <= 0:
        return x, np.zeros(len(x), dtype=bool)
    direction, weight, up = travel(x, fps)
    # Without a walk the torso stays as solved: the path's jumps alone do not tell a
    # turn (a jog in place took the mirrored torso where the solve's jumped).
    near_walk = binary_dilation(weight > 0, iterations=max(1, round(WALK_REACH_S * fps)))
    if not near_walk.any():
        return x, np.zeros(len(x), dtype=bool)
    rays, seen = limb_rays(points, confidence, camera)
    states = np.stack([x, mirrored(x, rays, seen)], axis=1)           # (F, 2, 17, 3)
    unary = np.stack([walking_cost(states[:, k], direction, weight, up) for k in (0, 1)], axis=1)
    if W_LIMBS > 0 and skeleton is not None:
        unary += W_LIMBS * np.stack([limbs_cost(states[:, k], rays, seen, skeleton)
                                     for k in (0, 1)], axis=1)
    sides = [j for pair in TORSO_SIDES for j in pair]
    rel = states[:, :, sides] - states[:, :, :1]                       # (F, 2, 4, 3)
    apart = np.sum((rel[:, 1] - rel[:, 0]) ** 2, axis=(-1, -2)) / TURN_M ** 2
    unary[:, 1] += W_KEEP * np.minimum(apart, 1.0)
    if hold_first:
        unary[0, 1] += FIXED
    jump = np.sum((rel[1:, None] - rel[:-1, :, None]) ** 2, axis=(-1, -2)) / TURN_M ** 2
    # A change only near a walk; the state taken there may last through a stop.
    still = ~(near_walk[1:] | near_walk[:-1])
    jump[still, 0, 1] += FIXED
    jump[still, 1, 0] += FIXED
    path = viterbi(unary, jump)
    # Where the two candidates lie within TURN_M the solve's positions stay (the other is
    # only as good, and its limbs were moved onto their rays).
    flipped = (path == 1) & (apart > 1.0)
    x[flipped] = states[flipped, 1]
    return x, flipped


SWING_DEG_S = 50.0      # a torso turn through the image plane this fast (deg/s) has mtp+ try
                        # the mirrored body (recon.reconstruct; eval --all-shared --seeds 3, true
                        # first frame, seeds 0-2 / 3-5: 42.2 / 43.0 mm without, 200 42.1 / 42.7,
                        # 100 41.5 / 41.7, 50 41.1 / 41.8, 25 and 0 alike; arm stretches from
                        # azimuth -30 105.4 to 33.8 mm)


def swings(x: np.ndarray, fps: float) -> bool:
    """Return whether the torso of positions x (F, 17, 3) turns through the image plane
    faster than :data:`SWING_DEG_S` anywhere: the mark of a per-frame solve that took the
    mirrored turn (arm stretches from azimuth -30: +26 to -25 degrees in four frames while
    the arms' labels were lost, the truth's turn steady)."""
    angle = np.degrees(turn_angles(x)[1])
    crossing = np.sign(angle[1:]) != np.sign(angle[:-1])
    return bool(np.any(crossing & (np.abs(np.diff(angle)) * fps > SWING_DEG_S)))
