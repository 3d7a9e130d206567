"""Auto-init checked by reconstruction: which way the subject turns, told by mtp+.

A torso turned by +a or -a from the camera projects alike in frame 0, and auto-init
(:mod:`recon.mtp.auto`) settles the sign by tracking the clip's start with the paper's
per-frame MTP. That test is weak: the per-frame tracker loses fast limbs whichever way
the subject turns, and its residual hardly follows the turn. Off the subject's front the
wrong sign was common, and a wrong sign costs the whole clip (2026-12-23, ``monocap eval
--all-shared --modes mtp+ --inits auto --azimuth 45``: stretches 292 mm, 02_01 walk 252 mm,
their 2D residual 5.0 and 5.4 px).

mtp+ itself is the better judge: with the right turn it follows the labels to about the
label noise, with a wrong one it cannot. So :func:`probe_auto_init` reconstructs
(mode "mtp+") the clip's first :data:`PROBE_FRAMES` frames from auto-init's own first frame
and from frame 0 solved again turned by each of :data:`PROBE_TURNS_DEG` from the facing
(:func:`recon.mtp.auto.turned_first_frame`), and keeps the first frame whose reconstruction
scores lowest: the mean distance (px) between the projected joints and the labels, weighted
by the labels' confidence, plus a posture cost in px (:data:`PRIOR_PX` times the pose
prior's negative log density of the limbs, :data:`LIMITS_PX` times their joint-limit
penalty; :func:`recon.mtp.branches.posture_costs`). A wrongly turned body that fits the
labels nearly as well as the right one often does so with limbs no one holds: the jumping
jacks video seen from azimuth -50 was taken turned -60 degrees (1.67 px against 1.76 for
+60), its knees and elbows bent the wrong ways (a limit penalty of 19.1 against 0.0), and
came out at 145 mm over the probe's frames against 46. Each probe costs a frame-0 solve and a
reconstruction of :data:`PROBE_FRAMES` frames (the kick sample: 1.3 s of CPU for the ten,
auto-init alone 0.26 s).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from typing import Iterator

import numpy as np

from .camera import Camera
from .mtp.auto import TURN_MIN_FRAMES, turned_first_frame
from .mtp.branches import posture_costs
from .mtp.init import FirstFrame
from .mtp.proportions import Proportions, auto_init_with_proportions
from .reconstruct import reconstruct
from .tracks import Tracks

GUESSED_HEIGHT = 1.75
"""Body height (m) auto-init takes when none is told."""
PROBE_FRAMES = 100
"""Frames reconstructed per probe (the clip's start)."""
PROBE_TURNS_DEG = (-60.0, -45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0, 60.0)
"""Turns from the facing (degrees) whose first frames are probed besides auto-init's own."""
PRIOR_PX = 0.002
"""px of a probe's score per unit of its limbs' negative log density under the pose prior
(summed over the four limbs, averaged over the frames; a natural clip scores -15 to 100, a
mirrored or wrongly turned one up to 300 more). Chosen on the first 100 frames of every probe
of the 15 videos of ``benchmarks/video_to_bvh.py`` and of the shared clips synthesized at
azimuths 0, +-30, 45, -45, +-90 (78 clips, seed 0 / 1; a scratch study, 2026-12-25): the
probe chosen there came to 69.6 mm by the residual alone, 64.8 with 0.002, 64.9 with 0.002
and :data:`LIMITS_PX` 0.1, 65.9 with 0.01, against 57.1 for the best probe of each clip."""
LIMITS_PX = 0.1
"""px of a probe's score per unit of its limbs' joint-limit penalty
(:func:`recon.mtp.branches.limit_penalty`, summed and averaged as :data:`PRIOR_PX`'s)."""


@dataclass(frozen=True)
class Probe:
    """One probed first frame.

    Attributes
    ----------
    turn_deg : float or None, its turn from the facing; None for auto-init's own
    residual_px : float, mean label residual of its mtp+ reconstruction, px
    posture_px : float, its posture cost (:data:`PRIOR_PX`, :data:`LIMITS_PX`), px
    """

    turn_deg: float | None
    residual_px: float
    posture_px: float = 0.0

    @property
    def score(self) -> float:
        """The probe's score (px): its residual plus its posture cost; the lowest wins."""
        return self.residual_px + self.posture_px


def chosen_probe(probes: list[Probe]) -> Probe | None:
    """Return the probe that replaced auto-init's own first frame, or None if none did.

    The first of the lowest scores wins, as in :func:`iter_probe_auto_init`.
    """
    if not probes:
        return None
    best = min(probes, key=lambda p: p.score)
    return None if best is probes[0] else best


def label_residual_px(positions: np.ndarray, tracks: Tracks, camera: Camera) -> float:
    """Return the confidence-weighted mean distance (px) between projected joints and labels.

    positions : ndarray (F, 17, 3), camera coordinates, metres; tracks : the labels of
    those F frames; camera : the reconstructor's camera. NaN joints and unseen labels
    do not count; inf if nothing counts.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        gaps = np.linalg.norm(camera.project(positions) - tracks.points, axis=2)
    weight = np.where(np.isfinite(gaps), tracks.confidence, 0.0)
    total = float(weight.sum())
    return float(np.nansum(gaps * weight) / total) if total > 0 else float("inf")


def posture_px(positions: np.ndarray) -> float:
    """Return the posture cost (px) of a reconstruction's positions (F, 17, 3):
    :data:`PRIOR_PX` and :data:`LIMITS_PX` times :func:`recon.mtp.branches.posture_costs`."""
    prior, limits = posture_costs(positions)
    return PRIOR_PX * prior + LIMITS_PX * limits


def iter_probe_auto_init(tracks: Tracks, camera: Camera, height: float | None = None, *,
                         weights=None, min_confidence: float = 0.0,
                         cancel: threading.Event | None = None) -> Iterator[tuple[int, int]]:
    """Auto-init with the turn chosen by probing (see the module docstring), as a generator.

    Yields (done, total) after auto-init and after each probe; returns (by
    ``StopIteration.value``) ``(FirstFrame, Proportions, probes)``, probes a list of
    :class:`Probe`, auto-init's own first. A clip shorter than
    :data:`recon.mtp.auto.TURN_MIN_FRAMES` keeps auto-init's first frame unprobed.

    Parameters
    ----------
    tracks : Tracks, the whole clip's labels (px)
    camera : Camera, the reconstructor's camera (its focal length is used)
    height : float, body height, metres; None for :data:`GUESSED_HEIGHT`, marked as
        guessed (``FirstFrame.height_guessed``: mtp+ may shrink the body where the clip's
        jumps say it is smaller, :mod:`recon.mtp.gravity`)
    weights : Weights or None, the DF weights the probes reconstruct with
    min_confidence : float, labels below it are left out of the probes and their residual,
        as :func:`recon.reconstruct.reconstruct` leaves them out (the tracker's gap fills)
    cancel : threading.Event; when set, raises
        :class:`recon.reconstruct.ReconstructionCancelled`
    """
    total = 1 + len(PROBE_TURNS_DEG)
    guessed = height is None
    height = GUESSED_HEIGHT if guessed else float(height)
    first, sized = auto_init_with_proportions(tracks.points, tracks.confidence, camera,
                                              height, tracks.fps)
    yield 1, total
    if tracks.n_frames < TURN_MIN_FRAMES:
        return replace(first, height_guessed=guessed), sized, []
    n = min(PROBE_FRAMES, tracks.n_frames)
    start = Tracks(tracks.points[:n], tracks.confidence[:n], tracks.width, tracks.height,
                   tracks.fps).without_below(min_confidence)
    probes: list[Probe] = []
    best, best_score = first, np.inf
    for i, turn in enumerate((None,) + PROBE_TURNS_DEG):
        candidate = first if turn is None else turned_first_frame(
            tracks.points, tracks.confidence, camera, sized.skeleton, turn, height)
        # without the second branch choice: it hardly moves the residual a probe is judged
        # by, it changed which turn won (a squat turned -30 degrees was found at -60), and
        # it would cost a quarter of each probe; and without the re-seed's turned starts:
        # they let a wrong turn find the labels again, which blurs the very residual the
        # probe is judged by (jumping jacks from azimuth -50: 51 to 127 mm with them); nor
        # the refinement again from nearer: it too would bring a wrong turn nearer its labels
        rec = reconstruct(start, first_frame=candidate, focal_px=camera.focal_px,
                          weights=weights, mode="mtp+", cancel=cancel, choose_again=False,
                          reseed_turns=(), retry_nearer=False)
        probe = Probe(turn, label_residual_px(rec.positions_camera, start, camera),
                      posture_px(rec.positions_camera))
        probes.append(probe)
        if probe.score < best_score:
            best, best_score, best_probe = candidate, probe.score, probe
        if i > 0:
            yield i + 1, total
    if best is first:
        return replace(first, height_guessed=guessed), sized, probes
    note = (f"{best.source} (mtp+ over the first {n} frames follows the labels to "
            f"{best_probe.residual_px:.2f} px with a posture cost of "
            f"{best_probe.posture_px:.2f} px, from auto-init's own first frame to "
            f"{probes[0].residual_px:.2f} and {probes[0].posture_px:.2f} px); "
            f"{sized.summary()}")
    return replace(best, source=note, height_guessed=guessed), sized, probes


def probe_auto_init(tracks: Tracks, camera: Camera, height: float | None = None, *, weights=None,
                    min_confidence: float = 0.0, cancel: threading.Event | None = None
                    ) -> tuple[FirstFrame, Proportions, list[Probe]]:
    """Return :func:`iter_probe_auto_init`'s result, run to the end."""
    steps = iter_probe_auto_init(tracks, camera, height, weights=weights,
                                 min_confidence=min_confidence, cancel=cancel)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value
