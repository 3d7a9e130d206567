"""Automatic first frame: size, solve and disambiguate the posture from the labels alone.

1. The skeleton is the default one of the given height; the pelvis depth comes from
   the summed segment lengths (Eqs. 8-9) and the facing from the left/right labels.
2. The torso (pelvis, waist, chest, neck) is solved with the DFs from several yaw
   angles; the best fit is kept.
3. Each limb is solved from many random starts inside its joint limits. A limb seen
   in 2D has up to four 3D branches (each of its two bones towards or away from the
   camera); the starts find them. Each is scored by its DF plus a prior of natural
   postures (distance of its Euler angles from a relaxed standing posture).
4. When the two best distinct branches of a limb score alike, the limb is
   *ambiguous*: both are tracked over the next few frames with the MTP and the one
   with the lower summed DF wins. The FirstFrame lists the ambiguous limbs.
5. A subject who stays turned from the camera shows hips and shoulders narrower the
   whole clip, and measured proportions take that width for the real one: frame 0 is
   then solved facing the camera, and it cannot be told from frame 0 alone which way
   the subject turns. So the whole pose is solved again turned by -+ :data:`TURN_DEG`
   (hips and shoulders widened to match), each of the three is tracked with the MTP
   over the first :data:`TURN_LOOKAHEAD_FRAMES` frames, and a turned one replaces the
   facing one only if it follows the labels clearly better (a squat's knees come
   forward along the facing, which the wrong turn cannot follow). This test is weak
   (the per-frame tracker loses fast limbs whichever way the subject turns);
   :mod:`recon.auto_probe` checks the turn again by reconstructing the clip's start
   from this pose and from :func:`turned_first_frame` at other turns.
"""

from __future__ import annotations

import numpy as np

from ..camera import CAMERA_FROM_UPRIGHT, Camera
from ..kinematics import matrices_from_euler, rotvecs_from_matrices
from ..skeleton import JOINT_INDEX, JOINTS, Skeleton, default_skeleton, limits_array
from .deviation import TERM_NAMES
from .init import FirstFrame, FirstFrameError
from .sequence import ENGINES, FrameSolver, frame_data
from .solve import Pose, mean_residual
from .weights import DEFAULT_WEIGHTS

# The compiled engine: the same results as the numpy functions (recon.mtp.compiled), faster.
_ENGINE = ENGINES["compiled"]
fk_pose, solve_posture, translate_pelvis = (_ENGINE.fk_pose, _ENGINE.solve_posture,
                                            _ENGINE.translate_pelvis)

WIDE_STEPS = (32.0, 16.0, 8.0, 4.0, 2.0, 1.0, 0.5, 0.25)
LIMBS: dict[str, tuple[str, ...]] = {
    "l_arm": ("l_shoulder", "l_elbow"), "r_arm": ("r_shoulder", "r_elbow"),
    "l_leg": ("l_hip", "l_knee"), "r_leg": ("r_hip", "r_knee"),
}
LIMB_ENDS = {"l_arm": ("l_elbow", "l_wrist"), "r_arm": ("r_elbow", "r_wrist"),
             "l_leg": ("l_knee", "l_ankle"), "r_leg": ("r_knee", "r_ankle")}
NATURAL_EULER = {
    "l_shoulder": (0.0, -10.0, -70.0), "r_shoulder": (0.0, 10.0, 70.0),
    "l_elbow": (0.0, -20.0, 0.0), "r_elbow": (0.0, 20.0, 0.0),
    "l_hip": (-10.0, 0.0, 0.0), "r_hip": (-10.0, 0.0, 0.0),
    "l_knee": (10.0, 0.0, 0.0), "r_knee": (10.0, 0.0, 0.0),
}
PRIOR_SIGMA_DEG = 60.0
PRIOR_PX = 1.0          # px of DF per squared sigma of departure from the natural posture
AMBIGUITY_PX = 3.0      # branches closer than this in score are ambiguous
DISTINCT_M = 0.08       # branches whose limb joints differ by more than this are distinct
N_STARTS = 24
LOOKAHEAD_FRAMES = 6
TURN_DEG = 30.0
TURN_LOOKAHEAD_FRAMES = 200
TURN_MIN_FRAMES = 20          # shorter clips keep the facing pose
TURN_GAIN = 0.8               # a turned pose must track with at most this of the mean residual
TURN_MARGIN_PX = 0.5          # ... and at least this much lower
MAX_WIDEN_DEG = 45.0          # a turned pose's hips and shoulders widened as for this turn at most
_LIMITS = limits_array()


def _natural_euler() -> np.ndarray:
    euler = np.zeros((len(JOINTS), 3))
    for name, angles in NATURAL_EULER.items():
        euler[JOINT_INDEX[name]] = angles
    return euler


def _prior(euler: np.ndarray, joints: list[int]) -> float:
    dev = (euler[joints] - _natural_euler()[joints]) / PRIOR_SIGMA_DEG
    return PRIOR_PX * float((dev ** 2).sum())


def _facing_yaw(labels: np.ndarray) -> float:
    """Return 0 (facing the camera) or 180 degrees from which side the left labels are on."""
    left = [JOINT_INDEX[n] for n in ("l_shoulder", "l_hip")]
    right = [JOINT_INDEX[n] for n in ("r_shoulder", "r_hip")]
    diff = np.nanmean(labels[left, 0] - labels[right, 0])
    return 180.0 if np.isfinite(diff) and diff < 0 else 0.0


def _depth_guess(labels: np.ndarray, camera: Camera, height: float) -> float:
    ys = labels[:, 1][np.isfinite(labels[:, 1])]
    span = float(ys.max() - ys.min()) if ys.size >= 2 else 0.0
    return camera.focal_px * 0.85 * height / span if span > 10 else 4.0


def _base_pose(labels, camera, skeleton, yaw: float, depth: float) -> Pose:
    euler = _natural_euler()
    local = matrices_from_euler(euler)
    local[0] = CAMERA_FROM_UPRIGHT @ matrices_from_euler(np.array([0.0, yaw, 0.0]))
    ray = np.append((np.nan_to_num(labels[0], nan=camera.cx) - [camera.cx, camera.cy])
                    / camera.focal_px, 1.0)
    return fk_pose(Pose(ray * depth, euler, local), skeleton.offsets)


def _joint_score(terms: dict, joints: list[int]) -> float:
    return float(sum(terms[name][joints].sum() for name in TERM_NAMES))


def _solve(pose: Pose, data_args, skeleton, weights, steps=WIDE_STEPS, rounds: int = 2):
    """Solve ``pose`` against frame-0 labels, re-placing the pelvis between rounds."""
    camera, pts, conf = data_args
    terms = None
    for _ in range(rounds):
        data = frame_data(camera, pts, conf, pose.root.copy(), None)
        root, _ = translate_pelvis(data, pose.positions - pose.root, pose.root, [], 0.0, False,
                                   max_step=0.4)
        pose.root = root
        data = frame_data(camera, pts, conf, root, None)
        terms = solve_posture(pose, data, weights, skeleton.offsets, steps, True)
    return terms


def _solve_torso(base: Pose, data_args, skeleton, weights,
                 yaws=(-60.0, -30.0, 0.0, 30.0, 60.0)) -> Pose:
    torso = [JOINT_INDEX[n] for n in ("pelvis", "waist", "chest", "neck")]
    best, best_score = None, np.inf
    for yaw in yaws:
        pose = base.copy()
        pose.local[0] = pose.local[0] @ matrices_from_euler(np.array([0.0, yaw, 0.0]))
        fk_pose(pose, skeleton.offsets)
        score = _joint_score(_solve(pose, data_args, skeleton, weights), torso)
        if score < best_score:
            best, best_score = pose, score
    return best


def _limb_branches(torso: Pose, data_args, skeleton, weights, rng) -> dict[str, list]:
    """Return per limb a list of (score, euler rows, limb positions) of distinct branches."""
    found: dict[str, list] = {limb: [] for limb in LIMBS}
    for start in range(N_STARTS):
        pose = torso.copy()
        for joints in LIMBS.values():
            for name in joints:
                j = JOINT_INDEX[name]
                if start > 0:
                    pose.euler[j] = rng.uniform(_LIMITS[j, :, 0], _LIMITS[j, :, 1])
        pose.local[1:] = matrices_from_euler(pose.euler[1:])
        fk_pose(pose, skeleton.offsets)
        terms = _solve(pose, data_args, skeleton, weights, rounds=1)
        for limb, names in LIMBS.items():
            joints = [JOINT_INDEX[n] for n in names]
            ends = [JOINT_INDEX[n] for n in LIMB_ENDS[limb]]
            score = _joint_score(terms, joints) + _prior(pose.euler, joints)
            rel = pose.positions[ends] - pose.positions[0]
            _add_branch(found[limb], (score, pose.euler[joints].copy(), rel))
    for branches in found.values():
        branches.sort(key=lambda b: b[0])
    return found


def _add_branch(branches: list, branch) -> None:
    for i, other in enumerate(branches):
        if np.linalg.norm(other[2] - branch[2], axis=1).max() < DISTINCT_M:
            if branch[0] < other[0]:
                branches[i] = branch
            return
    branches.append(branch)


def _with_branch(pose: Pose, limb: str, euler_rows: np.ndarray, skeleton) -> Pose:
    out = pose.copy()
    joints = [JOINT_INDEX[n] for n in LIMBS[limb]]
    out.euler[joints] = euler_rows
    out.local[joints] = matrices_from_euler(euler_rows)
    return fk_pose(out, skeleton.offsets)


def _track(pose: Pose, frames: int, points, confidence, camera, skeleton, weights) -> list:
    """Return the FrameFits of the MTP tracking the clip's first ``frames`` frames from ``pose``."""
    solver = FrameSolver(camera, skeleton, weights, "mtp")
    fits = [solver.start(pose.copy(), points[0], confidence[0])]
    for k in range(1, min(frames, points.shape[0])):
        fits.append(solver.step(points[k], confidence[k]))
    return fits


def _lookahead_score(pose: Pose, limb: str, points, confidence, camera, skeleton, weights) -> float:
    """Return the limb's summed DF over the next few frames tracked from ``pose``."""
    joints = [JOINT_INDEX[n] for n in LIMBS[limb]]
    fits = _track(pose, LOOKAHEAD_FRAMES + 1, points, confidence, camera, skeleton, weights)
    return float(sum(fit.terms["total"][joints].sum() for fit in fits[1:]))


def _complete_pose(torso: Pose, data_args, points, conf, camera, skeleton, weights,
                   rng) -> tuple[Pose, list[str]]:
    """Return the whole frame-0 pose on ``torso`` (limb branches chosen) and its ambiguous limbs."""
    branches = _limb_branches(torso, data_args, skeleton, weights, rng)
    pose, ambiguous = torso.copy(), []
    for limb, options in branches.items():
        pose = _with_branch(pose, limb, options[0][1], skeleton)
    for limb, options in branches.items():
        if len(options) > 1 and options[1][0] - options[0][0] < AMBIGUITY_PX:
            ambiguous.append(limb)
            scores = [_lookahead_score(_with_branch(pose, limb, o[1], skeleton), limb,
                                       points, conf, camera, skeleton, weights) + o[0]
                      for o in options[:2]]
            pose = _with_branch(pose, limb, options[int(np.argmin(scores))][1], skeleton)
    _solve(pose, data_args, skeleton, weights, steps=(1.0, 0.5, 0.25), rounds=2)
    return pose, ambiguous


def widened(skeleton: Skeleton, factor: float) -> Skeleton:
    """Return ``skeleton`` with its hips and shoulders ``factor`` times as far from the spine."""
    offsets = skeleton.offsets.copy()
    for name in ("l_hip", "r_hip", "l_shoulder", "r_shoulder"):
        offsets[JOINT_INDEX[name], 0] *= factor
    return Skeleton(offsets)


def _track_residual(pose: Pose, points, confidence, camera, skeleton, weights) -> float:
    """Return the mean 2D residual (px) of the MTP tracking the clip's start from ``pose``."""
    fits = _track(pose, TURN_LOOKAHEAD_FRAMES, points, confidence, camera, skeleton, weights)
    return mean_residual(fits, empty=np.inf)


BORROW_FRAMES = 3       # a label missing in frame 0 is taken from the first of the next this
                        # many frames that has it (0.15 s at 20 fps) ...
BORROWED_CONFIDENCE = 0.5  # ... at most at this confidence


def borrowed_frame0(points: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   dict[str, int]]:
    """Return copies of points (F, 17, 2) and confidence (F, 17) whose frame 0 has each label
    it misses from the first of the next :data:`BORROW_FRAMES` frames that has it (at most
    at :data:`BORROWED_CONFIDENCE`), and {joint name: the frame it came from}.

    A label hidden for a moment at the start (or dropped at random, ``eval --drop-rate``)
    would otherwise stop auto-init; in 0.15 s a joint moves a few pixels, which the solve
    of frame 0 weighs down and the tracking of the next frames corrects.
    """
    points, conf = points.copy(), conf.copy()
    seen = (conf > 0) & np.isfinite(points).all(axis=-1)
    borrowed = {}
    for j in np.flatnonzero(~seen[0]):
        later = np.flatnonzero(seen[1:BORROW_FRAMES + 1, j])
        if later.size:
            k = int(later[0]) + 1
            points[0, j], conf[0, j] = points[k, j], min(conf[k, j], BORROWED_CONFIDENCE)
            borrowed[JOINTS[j]] = k
    return points, conf, borrowed


def borrowed_note(borrowed: dict[str, int]) -> str:
    """Return the first frame's note on labels taken from later frames ("" for none)."""
    if not borrowed:
        return ""
    return "; frame 0's " + ", ".join(f"{name} from frame {k}"
                                      for name, k in borrowed.items())


def _frame0(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera):
    """Return (points, confidence, frame 0's labels (17, 2) NaN where unseen, the solve's
    data arguments, the labels borrowed by :func:`borrowed_frame0`) after checking that
    frame 0 has enough labels."""
    points = np.asarray(points_2d, float)
    conf = np.asarray(confidence, float)
    if points.ndim != 3 or points.shape[1:] != (17, 2) or conf.shape != points.shape[:2]:
        raise FirstFrameError(f"auto-init needs points (F, 17, 2) and confidence (F, 17), "
                              f"got {points.shape} and {conf.shape}")
    points, conf, borrowed = borrowed_frame0(points, conf)
    seen = (conf[0] > 0) & np.isfinite(points[0]).all(axis=1)
    if seen.sum() < 8 or not seen[0]:
        missing = [n for n, s in zip(JOINTS, seen) if not s]
        raise FirstFrameError(f"auto-init needs the pelvis and at least 8 labels in frame 0 "
                              f"(or in one of the next {BORROW_FRAMES} frames); missing: "
                              f"{missing}. Give --first-frame or --first-frame-3d")
    labels = np.where(seen[:, None], points[0], np.nan)
    return points, conf, labels, (camera, points[0], conf[0]), borrowed


def _turned_pose(labels, data_args, points, conf, camera, skeleton, yaw: float, depth: float,
                 seed: int) -> tuple[Pose, list[str]]:
    """Return frame 0's pose (and its ambiguous limbs) with the torso solved from ``yaw``."""
    torso = _base_pose(labels, camera, skeleton, yaw, depth)
    torso = _solve_torso(torso, data_args, skeleton, DEFAULT_WEIGHTS, yaws=(0.0,))
    return _complete_pose(torso, data_args, points, conf, camera, skeleton, DEFAULT_WEIGHTS,
                          np.random.default_rng(seed))


def turned_first_frame(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera,
                       skeleton: Skeleton, turn_deg: float, height: float = 1.75,
                       seed: int = 0) -> FirstFrame:
    """Return frame 0 solved with the torso turned ``turn_deg`` from facing the camera.

    Facing the camera or away is told by the left and right labels; the turn is from
    there, about the vertical (facing the camera, a positive turn takes the subject's left
    farther from it). The hips and shoulders are
    widened by ``1 / cos(turn)`` (at most as for :data:`MAX_WIDEN_DEG`): a subject who stays
    turned shows them narrower the whole clip, and proportions measured from the labels
    take that width for the real one. Arguments as for :func:`solve_first_frame`, with
    ``skeleton`` the subject's (unwidened) bone lengths.
    """
    points, conf, labels, data_args, borrowed = _frame0(points_2d, confidence, camera)
    sized = widened(skeleton, 1.0 / np.cos(np.radians(min(abs(turn_deg), MAX_WIDEN_DEG))))
    pose, ambiguous = _turned_pose(labels, data_args, points, conf, camera, sized,
                                   _facing_yaw(labels) + turn_deg,
                                   _depth_guess(labels, camera, height), seed)
    return FirstFrame(sized, pose.root, rotvecs_from_matrices(pose.local), tuple(ambiguous),
                      source=f"auto-init, height {height} m, turned {turn_deg:+.0f} degrees "
                             f"from the camera{borrowed_note(borrowed)}",
                      turned_deg=float(turn_deg),
                      solved_from_labels=True)


def solve_first_frame(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera,
                      height: float = 1.75, seed: int = 0, skeleton=None) -> FirstFrame:
    """Return the automatically solved FirstFrame (see the module docstring).

    Parameters
    ----------
    points_2d : ndarray (F, 17, 2), px, NaN where missing; frame 0 is solved, the next
        few frames break ties
    confidence : ndarray (F, 17)
    camera : Camera, the reconstructor's camera
    height : float, body height in metres
    skeleton : Skeleton or None, the subject's bone lengths if known (else the default
        proportions at ``height``)
    """
    points, conf, labels, data_args, borrowed = _frame0(points_2d, confidence, camera)
    skeleton = default_skeleton(height) if skeleton is None else skeleton
    weights = DEFAULT_WEIGHTS
    facing = _facing_yaw(labels)
    depth = _depth_guess(labels, camera, height)
    base = _base_pose(labels, camera, skeleton, facing, depth)
    torso = _solve_torso(base, data_args, skeleton, weights)
    pose, ambiguous = _complete_pose(torso, data_args, points, conf, camera, skeleton, weights,
                                     np.random.default_rng(seed))
    source, turned = f"auto-init, height {height} m", 0.0
    if points.shape[0] >= TURN_MIN_FRAMES:
        best = facing_score = _track_residual(pose, points, conf, camera, skeleton, weights)
        wide = widened(skeleton, 1.0 / np.cos(np.radians(TURN_DEG)))
        for turn in (-TURN_DEG, TURN_DEG):
            option = _turned_pose(labels, data_args, points, conf, camera, wide, facing + turn,
                                  depth, seed)
            score = _track_residual(option[0], points, conf, camera, wide, weights)
            if score < min(TURN_GAIN * best, best - TURN_MARGIN_PX):
                (pose, ambiguous), skeleton, best, turned = option, wide, score, turn
                frames = min(TURN_LOOKAHEAD_FRAMES, points.shape[0])
                source = (f"auto-init, height {height} m, turned {turn:+.0f} degrees from the "
                          f"camera (over the first {frames} frames it tracks the labels to "
                          f"{score:.2f} px, facing the camera to {facing_score:.2f} px)")
    return FirstFrame(skeleton, pose.root, rotvecs_from_matrices(pose.local),
                      tuple(ambiguous), source=source + borrowed_note(borrowed),
                      turned_deg=turned, solved_from_labels=True)
