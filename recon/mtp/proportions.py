"""The subject's body proportions (bone lengths) estimated from the whole 2D track.

A bone's projected length, times its depth over the focal length, is a lower bound
of its true length, and nearly equal to it in the frames where the bone lies
parallel to the image. Limbs swing, so a high percentile of these scaled lengths
over the clip estimates the bone. The depth of each frame is unknown; it comes from
the bones themselves, alternating two steps from the default proportions:

1. **Per-frame scale** (depth over focal, metres per normalised image unit): every
   bone gives an upper bound, its length over its projected length; the frame's
   scale is a low quantile of these bounds (the bones nearly parallel to the image
   bound it tightly), then a running median over about a second, because the
   subject's depth changes slowly;
2. **Per-bone length**: the chosen percentile of projected length times scale over
   the frames, left and right bones pooled (symmetry).

The overall scale is unobservable from one camera (a subject twice as big and twice
as far projects the same), so after each round the skeleton is scaled to the given
body height: its thighs and shins to those of :func:`recon.skeleton.default_skeleton`
at that height (:data:`recon.skeleton.LEG_BONES`: the head joint, which sets the
ankle-to-head height, sits differently on different skeletons).
Labels with confidence below 1 (gap fills, see ``recon.tracks``) are skipped; a
bone measured in too few frames keeps its default proportion, with the reason.

Limbs keep the default bone directions (:func:`recon.mtp.init.skeleton_from_bone_lengths`).
The torso does not: where the neck, shoulders and hips sit against the spine differs
much between subjects and mocap skeletons (the shoulders -2 to 18 cm above the chest
joint on the shared clips, the default 17 cm at 1.75 m), and default offsets leave those labels
off by several pixels whatever the lengths. So the torso's offsets (up and sideways,
depth 0) are measured in the frames where the subject faces the camera or away
(:func:`torso_offsets`).

Known limits: weak perspective (a limb swung towards the camera looks longer than
the pelvis depth makes it, about +7 % on a shin in the tests); a bone never parallel
to the image is underestimated (the shared 14_14 clips' shins: -17 %; a shin is therefore
raised to :data:`MIN_SHIN_OVER_THIGH` times the thigh where it measures shorter); a subject
never seen from the front keeps the default torso directions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from ..skeleton import (JOINT_INDEX, JOINTS, PARENTS, Skeleton, default_skeleton, leg_length,
                        rest_positions)
from .init import skeleton_from_bone_lengths

BONE_GROUPS: dict[str, tuple[str, ...]] = {
    "waist": ("waist",), "chest": ("chest",), "neck": ("neck",), "head": ("head",),
    "shoulder": ("l_shoulder", "r_shoulder"), "upper_arm": ("l_elbow", "r_elbow"),
    "forearm": ("l_wrist", "r_wrist"), "hip": ("l_hip", "r_hip"),
    "thigh": ("l_knee", "r_knee"), "shin": ("l_ankle", "r_ankle"),
}
"""Bones estimated together (left and right are one length), named by their end joints."""

PERCENTILE = 95.0
"""Percentile of the scaled projected lengths taken as a bone's length."""
SCALE_QUANTILE = 0.2
"""Quantile of a frame's per-bone scale bounds taken as its scale."""
MIN_BONE_PX = 15.0
"""Projected bones shorter than this bound the scale too loosely (1 px noise is 10 %)."""
MIN_FRAMES = 10
"""A bone group measured in fewer frames keeps its default proportion."""
SCALE_WINDOW_S = 1.0
"""Running-median window of the per-frame scale, seconds."""
ROUNDS = 6


class ProportionsError(ValueError):
    """Tracks from which no proportions can be estimated; the message says why."""


@dataclass(frozen=True)
class BoneEstimate:
    """One bone group's length and how it was found.

    Attributes
    ----------
    group : str, a key of :data:`BONE_GROUPS`
    length_m : float, the length used, metres
    default_m : float, the default proportion at the same height, metres
    frames : int, frame-bone samples that measured it (left and right both count)
    spread : float, relative spread of the top of the samples: (P99 - P90) / length;
        NaN when not measured (None in :meth:`as_dict`)
    source : str, "measured" or "default: <why>"
    """

    group: str
    length_m: float
    default_m: float
    frames: int
    spread: float
    source: str

    def as_dict(self) -> dict:
        """Return the estimate as JSON-ready data."""
        return {"length_m": round(self.length_m, 4), "default_m": round(self.default_m, 4),
                "frames": self.frames,
                "spread": round(self.spread, 4) if np.isfinite(self.spread) else None,
                "source": self.source}


@dataclass(frozen=True)
class Proportions:
    """Estimated skeleton and per-bone diagnostics.

    Attributes
    ----------
    skeleton : Skeleton, default bone directions, estimated lengths, ``height`` tall
    bones : tuple of BoneEstimate, one per :data:`BONE_GROUPS` entry
    height : float, body height the skeleton was scaled to, metres
    frames : int, frames of the track
    """

    skeleton: Skeleton
    bones: tuple[BoneEstimate, ...] = field(repr=False)
    height: float = 1.75
    frames: int = 0

    def as_dict(self) -> dict:
        """Return the proportions as JSON-ready data (for the reconstruction report)."""
        return {"height_m": self.height, "frames": self.frames,
                "bone_lengths": {k: round(v, 4) for k, v in self.skeleton.bone_length_dict().items()},
                "bones": {b.group: b.as_dict() for b in self.bones}}

    def summary(self) -> str:
        """Return a one-line description of the measured and defaulted bones."""
        measured = sum(b.source.startswith("measured") for b in self.bones)
        return f"proportions from the labels ({measured}/{len(self.bones)} bone groups measured)"


_BONES = np.arange(1, len(JOINTS))
_PARENT = np.array(PARENTS)[_BONES]
_GROUP_OF = {JOINT_INDEX[j]: g for g, joints in BONE_GROUPS.items() for j in joints}


def _check(points_2d: np.ndarray, confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points_2d, dtype=float)
    conf = np.asarray(confidence, dtype=float)
    if pts.ndim != 3 or pts.shape[1:] != (len(JOINTS), 2) or conf.shape != pts.shape[:2]:
        raise ProportionsError(f"proportions need points (F, 17, 2) and confidence (F, 17), "
                               f"got {pts.shape} and {conf.shape}")
    return pts, conf


def projected_bone_lengths(points_2d: np.ndarray, confidence: np.ndarray,
                           camera: Camera) -> np.ndarray:
    """Return projected bone lengths, shape (F, 17), normalised image units (px / focal).

    Column j is the bone from joint j's parent to j (column 0, the root, is NaN);
    NaN where either end is missing or is a fill (confidence below 1).
    """
    pts, conf = _check(points_2d, confidence)
    seen = (conf >= 1.0) & np.isfinite(pts).all(axis=2)
    seg = pts[:, _BONES] - pts[:, _PARENT]
    lengths = np.full(conf.shape, np.nan)
    ok = seen[:, _BONES] & seen[:, _PARENT]
    lengths[:, _BONES] = np.where(ok, np.linalg.norm(seg, axis=2), np.nan) / camera.focal_px
    return lengths


def _running_median(values: np.ndarray, half: int) -> np.ndarray:
    """Return the NaN-ignoring running median of ``values`` (F,) over +-half frames."""
    padded = np.concatenate([np.full(half, np.nan), values, np.full(half, np.nan)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    out = np.full(values.shape, np.nan)
    seen = np.isfinite(windows).any(axis=1)
    out[seen] = np.nanmedian(windows[seen], axis=1)
    return out


def frame_scales(projected: np.ndarray, lengths: np.ndarray, focal_px: float,
                 half_window: int) -> np.ndarray:
    """Return each frame's scale (depth over focal, metres per normalised unit), shape (F,).

    Parameters
    ----------
    projected : ndarray (F, 17), projected bone lengths, normalised units, NaN unseen
    lengths : ndarray (17,), current bone lengths, metres
    focal_px : float, for the minimum projected length in pixels
    half_window : int, frames each side of the running median
    """
    usable = projected * focal_px >= MIN_BONE_PX
    with np.errstate(invalid="ignore", divide="ignore"):
        bounds = np.where(usable, lengths[None] / projected, np.nan)
    raw = np.full(projected.shape[0], np.nan)
    enough = np.isfinite(bounds).sum(axis=1) >= 3
    if enough.any():
        raw[enough] = np.nanquantile(bounds[enough], SCALE_QUANTILE, axis=1)
    scales = _running_median(raw, half_window)
    if not np.isfinite(scales).any():
        raise ProportionsError("no frame shows 3 bones longer than "
                               f"{MIN_BONE_PX:.0f} px; the subject is too small or unseen")
    # Frames far from any measured one take the clip's median scale.
    return np.where(np.isfinite(scales), scales, np.nanmedian(scales))


def _group_lengths(samples: np.ndarray, defaults: np.ndarray) -> tuple[np.ndarray, list]:
    """Return lengths (17,) per bone from scaled samples (F, 17), and per-group stats."""
    lengths = defaults.copy()
    stats = []
    for group, joints in BONE_GROUPS.items():
        cols = [JOINT_INDEX[j] for j in joints]
        values = samples[:, cols].ravel()
        values = values[np.isfinite(values)]
        if values.size < MIN_FRAMES:
            stats.append((group, values.size, np.nan, f"default: measured in {values.size} "
                          f"frame-bones, fewer than {MIN_FRAMES}"))
            continue
        top, p90, p99 = np.percentile(values, [PERCENTILE, 90.0, 99.0])
        lengths[cols] = top
        stats.append((group, values.size, (p99 - p90) / top, "measured"))
    return lengths, stats


MIN_SHIN_OVER_THIGH = 1.0
"""A measured shin shorter than this times the thigh is raised to it. Each measurement is a
lower bound, and a shin that never lies parallel to the image (knees kept bent towards the
camera) is measured short: the shared 14_14 clips' shins by 17 %, which the scaling to the body
height then passed on to every other bone. People's shins are about as long as their thighs
(Winter's segment lengths: 0.246 and 0.245 of the body height; the shared mocap 0.95-1.23).
At 0.9 the 14_14 clips' shins still came out 7-10 % short (measured 0.90-0.93 x the thigh
against the truth's 0.98), and a squat's auto-init turned the body 45 degrees to make up for
them (``monocap eval --all-shared --modes mtp+ --inits auto``, seeds 0-2: 73.4 mm at 0.9, 72.7
at 0.95, 70.9 at 1.0, sized by the ankle-to-head height; sized by the legs, seed 0: 54.9 at 0.9,
55.8 at 0.95, 49.8 at 1.0, 50.6 at 1.05)."""


MIN_FOREARM_OVER_UPPER_ARM = 0.65
"""A measured forearm shorter than this times the upper arm is raised to it, for the shin's
reason: a jogger's forearms, bent towards the camera all clip long, measured 0.54 x the upper
arm (the truth 0.65; the shared mocap 0.65-0.88, Winter's segment lengths 0.146 and 0.186 of
the body height: 0.78)."""


def _limb_floors(lengths: np.ndarray, stats: list) -> tuple[np.ndarray, list]:
    """Return lengths (17,) with the shins at least :data:`MIN_SHIN_OVER_THIGH` x the thighs
    and the forearms :data:`MIN_FOREARM_OVER_UPPER_ARM` x the upper arms, and the stats with
    the raised bone's source saying so."""
    for group, upper_name, upper, lower, ratio in (
            ("shin", "thigh", "l_knee", ("l_ankle", "r_ankle"), MIN_SHIN_OVER_THIGH),
            ("forearm", "upper arm", "l_elbow", ("l_wrist", "r_wrist"),
             MIN_FOREARM_OVER_UPPER_ARM)):
        cols = [JOINT_INDEX[j] for j in lower]
        floor = ratio * lengths[JOINT_INDEX[upper]]
        if lengths[cols[0]] >= floor:
            continue
        note = (f"measured {lengths[cols[0]] / lengths[JOINT_INDEX[upper]]:.2f} x the "
                f"{upper_name}, raised to {ratio} x (a {group} never parallel to the image "
                "is measured short)")
        lengths = lengths.copy()
        lengths[cols] = floor
        stats = [(g, n, sp, note if g == group and src == "measured" else src)
                 for g, n, sp, src in stats]
    return lengths, stats


TORSO_BONES: tuple[str, ...] = ("waist", "chest", "neck", "head", "l_shoulder", "l_hip")
"""Bones whose rest offset (not only length) is measured, in frames facing the camera
(the right shoulder and hip mirror the left ones); limbs keep the default directions."""
FRONTAL_FRACTION = 0.9
"""Frames whose trunk height and shoulder + hip width are at least this fraction of their
95th percentile count as facing the camera (or away from it) and upright."""
MIN_WIDTH_FRACTION = 0.35
"""Torso offsets are kept only if the half shoulder width over the pelvis-to-neck height
is at least this fraction of the default proportions' (else the default directions)."""
_SPINE = ("waist", "chest", "neck", "head")
_DEFAULT_WIDTH = (default_skeleton(1.0).offsets[JOINT_INDEX["l_shoulder"], 0]
                  / default_skeleton(1.0).offsets[[1, 2, 3], 1].sum())
_MIRROR = {"l_shoulder": "r_shoulder", "l_hip": "r_hip"}


def _trunk_axes(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return per-frame image axes (F, 2): up the trunk, and towards the subject's left.

    NaN in frames without the neck or pelvis label; the left is told by whichever of the
    shoulder and hip pairs is seen (NaN where neither is).
    """
    j = JOINT_INDEX
    with np.errstate(invalid="ignore"):
        up = pts[:, j["neck"]] - pts[:, j["pelvis"]]
        up = up / np.linalg.norm(up, axis=1, keepdims=True)
    side = np.stack([-up[:, 1], up[:, 0]], axis=1)
    pairs = np.stack([pts[:, j["l_shoulder"]] - pts[:, j["r_shoulder"]],
                      pts[:, j["l_hip"]] - pts[:, j["r_hip"]]])         # (2, F, 2)
    seen = np.isfinite(pairs).all(axis=2)
    width = np.where(seen[..., None], pairs, 0.0).sum(axis=0)
    facing = np.sign(np.sum(width * side, axis=1, keepdims=True))
    facing = np.where(seen.any(axis=0)[:, None], np.where(facing == 0, 1.0, facing), np.nan)
    return up, side * facing


def _frontal_frames(pts: np.ndarray, scales: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Return a mask (F,) of frames whose trunk is upright and faces the camera or away.

    The trunk's height (pelvis to neck) must be seen, and be :data:`FRONTAL_FRACTION` of
    its 95th percentile or more; so must the shoulder + hip width, or where one of the two
    pairs is missing, the other pair's width against its own 95th percentile (a label
    missing here and there leaves the frame's other evidence).
    """
    j = JOINT_INDEX
    with np.errstate(invalid="ignore"):
        trunk = scales * np.linalg.norm(pts[:, j["neck"]] - pts[:, j["pelvis"]], axis=1)
        shoulders, hips = (scales * np.abs(np.sum((pts[:, j["l_" + n]] - pts[:, j["r_" + n]])
                                                  * side, axis=1)) for n in ("shoulder", "hip"))
    both = shoulders + hips
    ok = np.isfinite(trunk) & (np.isfinite(shoulders) | np.isfinite(hips))
    if not ok.any():
        return ok
    keep = np.zeros(len(pts), dtype=bool)
    with np.errstate(invalid="ignore"):
        ok &= trunk >= FRONTAL_FRACTION * np.percentile(trunk[ok], 95)
        for width, alone in ((both, np.ones(len(pts), dtype=bool)),
                             (shoulders, ~np.isfinite(hips)), (hips, ~np.isfinite(shoulders))):
            seen = np.isfinite(width) & alone
            if seen.any():
                p95 = np.percentile(width[np.isfinite(width)], 95)
                keep |= seen & (width >= FRONTAL_FRACTION * p95)
    return ok & keep


def _frontal_width(pts: np.ndarray, side: np.ndarray, frontal: np.ndarray) -> float:
    """Return the median over the ``frontal`` frames (F,) that show the shoulders, neck and
    pelvis of the half shoulder width (along ``side`` (F, 2)) over the pelvis-to-neck height
    (0 if none do): the default proportions' is :data:`_DEFAULT_WIDTH`."""
    j = JOINT_INDEX
    with np.errstate(invalid="ignore"):
        shoulders = pts[:, j["l_shoulder"]] - pts[:, j["r_shoulder"]]
        ratio = (0.5 * np.abs(np.sum(shoulders * side, axis=1))
                 / np.linalg.norm(pts[:, j["neck"]] - pts[:, j["pelvis"]], axis=1))
    ratio = ratio[frontal & np.isfinite(ratio)]
    return float(np.median(ratio)) if ratio.size else 0.0


def torso_offsets(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera,
                  scales: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, int], str]:
    """Return the torso bones' rest offsets {joint: (3,)} in metres, the frames each was
    measured in {joint: n}, and why any is missing ("" when none is).

    Measured in the frames where the subject faces the camera (or away) upright: each
    bone's image offset in the trunk's axes (up, the subject's left) times the frame's
    scale, median over those of the frames where its two labels are seen; depth 0 (it is
    unseen there). The spine is held on the body's midline. A bone seen so in fewer than
    :data:`MIN_FRAMES` frames is left out (it keeps the default direction); all are when
    the shoulders look narrow even there (:data:`MIN_WIDTH_FRACTION`).

    Each bone takes its own frames: with 10 % of the labels missing at random, a frame
    shows all eleven torso labels about one time in three, and 02_01 walk's 57 frames had
    9 such frontal frames, too few; its default shoulders, 8 cm above its own, left the
    neck's label 6 px off and the clip 178.6 mm off with auto-init, 55.0 measured bone by
    bone (``monocap eval --all-shared --modes mtp+ --inits auto --drop-rate 0.1``, seed 0).

    Parameters
    ----------
    points_2d, confidence : as for :func:`estimate_proportions`
    camera : Camera
    scales : ndarray (F,), per-frame scale (:func:`frame_scales`), metres per normalised unit
    """
    pts, conf = _check(points_2d, confidence)
    pts = np.where(((conf >= 1.0) & np.isfinite(pts).all(axis=2))[..., None], pts, np.nan)
    pts = pts / camera.focal_px
    up, side = _trunk_axes(pts)
    frontal = _frontal_frames(pts, scales, side) & np.isfinite(side).all(axis=1)
    out: dict[str, np.ndarray] = {}
    counts: dict[str, int] = {}
    for name in TORSO_BONES:
        j = JOINT_INDEX[name]
        rows = [(j, 1.0)] + ([(JOINT_INDEX[_MIRROR[name]], -1.0)] if name in _MIRROR else [])
        # a left and right pair only where both are seen: a frame hiding one shoulder (an
        # arm across the body, a turn) is not a fair sample of where the other one sits
        d = [(pts[:, child] - pts[:, PARENTS[child]]) * scales[:, None] for child, _ in rows]
        use = frontal & np.all([np.isfinite(x).all(axis=1) for x in d], axis=0)
        counts[name] = int(use.sum())
        if counts[name] < MIN_FRAMES:
            continue
        # The trunk's image axes are the rest pose's +Y (up) and +X (left).
        samples = np.concatenate([np.stack([sign * np.sum(x[use] * side[use], axis=1),
                                            np.sum(x[use] * up[use], axis=1)], axis=1)
                                  for x, (_, sign) in zip(d, rows)])
        lat, vert = np.median(samples, axis=0)
        out[name] = np.array([0.0 if name in _SPINE else lat, vert, 0.0])
    missing = [name for name in TORSO_BONES if name not in out]
    if len(missing) == len(TORSO_BONES):
        most = max(counts.values())
        return {}, counts, (f"only {most} frames face the camera upright with the torso's "
                            f"labels seen, fewer than {MIN_FRAMES}")
    width = _frontal_width(pts, side, frontal)
    if not width >= MIN_WIDTH_FRACTION * _DEFAULT_WIDTH:
        # Its widest frames are still turned: the clip never shows the subject's front.
        return {}, counts, (f"the shoulders never look wider than {width / _DEFAULT_WIDTH:.0%}"
                            " of the default's against the trunk: the subject never faces "
                            "the camera")
    note = "" if not missing else (
        f"{', '.join(missing)} seen facing the camera in fewer than {MIN_FRAMES} frames")
    return out, counts, note


def _skeleton(lengths: np.ndarray, torso: dict[str, np.ndarray]) -> Skeleton:
    """Return the skeleton of ``lengths`` (sized by :func:`_to_height`) with the measured torso
    offsets (which leave the legs, and so the size, as they were)."""
    offsets = skeleton_from_bone_lengths(lengths).offsets.copy()
    for name, offset in torso.items():
        offsets[JOINT_INDEX[name]] = offset
        if name in _MIRROR:
            offsets[JOINT_INDEX[_MIRROR[name]]] = offset * [-1.0, 1.0, 1.0]
    offsets[0] = 0.0
    offsets[0, 1] = -rest_positions(Skeleton(offsets))[[13, 16], 1].min()
    return Skeleton(offsets)


def _to_height(lengths: np.ndarray, height: float) -> np.ndarray:
    """Return bone lengths (17,) scaled to the legs of the default skeleton at ``height``
    (:data:`recon.skeleton.LEG_BONES`)."""
    return lengths * (leg_length(default_skeleton(height).bone_lengths) / leg_length(lengths))


def estimate_proportions(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera,
                         height: float = 1.75, fps: float = 20.0) -> Proportions:
    """Return the subject's skeleton estimated from all frames of the labels.

    Parameters
    ----------
    points_2d : ndarray, shape (F, 17, 2), pixels, x right, y down; NaN where missing
    confidence : ndarray, shape (F, 17); labels below 1 (fills) are not measured
    camera : Camera, focal length and principal point (its error cancels out: the
        height fixes the scale)
    height : float, body height, metres (floor to the top of the head)
    fps : float, frames per second (for the time window of the depth)
    """
    projected = projected_bone_lengths(points_2d, confidence, camera)
    defaults = default_skeleton(height).bone_lengths
    half = max(1, int(round(SCALE_WINDOW_S * fps / 2)))
    lengths, stats = defaults.copy(), []
    for _ in range(ROUNDS):
        scales = frame_scales(projected, lengths, camera.focal_px, half)
        lengths, stats = _group_lengths(projected * scales[:, None], defaults)
        lengths, stats = _limb_floors(lengths, stats)
        lengths = _to_height(lengths, height)
    torso, n_frontal, torso_note = torso_offsets(points_2d, confidence, camera, scales)
    skeleton = _skeleton(lengths, torso)
    final = skeleton.bone_lengths
    bones = []
    for group, n, spread, source in stats:
        first = BONE_GROUPS[group][0]
        if first in torso:
            source, n = (f"measured (offset from {n_frontal[first]} frames facing the camera)",
                         n_frontal[first])
        elif first in TORSO_BONES and source == "measured":
            source = f"measured length, default direction: {torso_note}"
        bones.append(BoneEstimate(group, float(final[JOINT_INDEX[first]]),
                                  float(defaults[JOINT_INDEX[first]]), int(n), float(spread),
                                  source))
    return Proportions(skeleton, tuple(bones), float(height), int(projected.shape[0]))


def default_proportions(height: float, frames: int, reason: str) -> Proportions:
    """Return the default proportions at ``height`` as a Proportions, every bone citing ``reason``."""
    lengths = default_skeleton(height).bone_lengths
    bones = tuple(BoneEstimate(g, float(lengths[JOINT_INDEX[j[0]]]), float(lengths[JOINT_INDEX[j[0]]]),
                               0, float("nan"), reason) for g, j in BONE_GROUPS.items())
    return Proportions(default_skeleton(height), bones, float(height), int(frames))


RETRY_RESIDUAL_PX = 8.0
"""An auto-init whose frame-0 fit leaves a label further than this is solved again."""
RETRY_SEEDS = (1, 2)


def _worst_label_px(first, points_2d: np.ndarray, camera: Camera) -> float:
    """Return the largest distance (px) between frame 0's labels and the fit's projection."""
    with np.errstate(invalid="ignore"):
        gaps = np.linalg.norm(camera.project(first.positions()) - points_2d[0], axis=1)
    return float(np.nanmax(gaps)) if np.isfinite(gaps).any() else 0.0


def auto_init_with_proportions(points_2d: np.ndarray, confidence: np.ndarray, camera: Camera,
                               height: float = 1.75, fps: float = 20.0):
    """Return (FirstFrame, Proportions): ``auto_init`` on the skeleton estimated from the track.

    The auto-init's limb search starts from random postures; when its fit leaves a
    label of frame 0 more than :data:`RETRY_RESIDUAL_PX` away (a limb it did not
    find), it is solved again from other random starts and the closest fit kept.
    The FirstFrame's ``source`` says that the proportions came from the labels; the
    Proportions hold the per-bone diagnostics (:meth:`Proportions.as_dict` for a report).
    Arguments as for :func:`estimate_proportions`.
    """
    from dataclasses import replace

    from .auto import solve_first_frame
    from .init import auto_init
    try:
        sized = estimate_proportions(points_2d, confidence, camera, height, fps)
    except ProportionsError as exc:
        # Too little to measure is no reason to refuse auto-init: the default will do.
        sized = default_proportions(height, len(points_2d), f"default: {exc}")
    first = auto_init(points_2d, confidence, camera, height, skeleton=sized.skeleton)
    worst = _worst_label_px(first, points_2d, camera)
    for seed in RETRY_SEEDS:
        if worst <= RETRY_RESIDUAL_PX:
            break
        again = solve_first_frame(points_2d, confidence, camera, height, seed=seed,
                                  skeleton=sized.skeleton)
        again_worst = _worst_label_px(again, points_2d, camera)
        if again_worst < worst:
            first, worst = again, again_worst
    return replace(first, source=f"{first.source}; {sized.summary()}"), sized
