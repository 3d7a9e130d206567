"""Search of the DF weights on synthesized clips (issue 3, item 4: ``monocap tune``).

The paper finds its weights by a parameter search on synthesized data; this is
ours. Each *case* is a short window of a mocap clip, synthesized under a camera,
focal length and noise drawn at random (the reconstructor is told a focal length
up to 20 % off, as in the eval). Every trial reconstructs all cases with the true
first frame and scores them; the same cases serve every trial, so trials differ
only by their weights.

Score (lower is better), millimetres: mean MPJPE over the cases, plus
:data:`FLIP_PENALTY_MM` times the mean limb-flip rate (a flip is the failure
users notice even when it costs little MPJPE), plus :data:`JITTER_PENALTY_MM`
times the mean excess of ``|jitter / truth's jitter - 1|`` over the 20 % the
issue allows (without it the search buys MPJPE with shaking).

Search, derivative-free, in log-weight space (a weight of 0.1 and 10 are equally
far from 1; ``velocity_gain`` is a fraction and is searched linearly):

1. random search: half the trials sample around the best point so far
   (log-normal steps of factor about 2);
2. coordinate refinement: the rest try each parameter up and down by a step that
   halves after a sweep without improvement.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from .atomic import write_text_atomic
from . import evaluate
from .evaluate import EvalConditions, Scene, recon_camera, run_once, scene_from_bvh

FLIP_PENALTY_MM = 200.0
"""Score added per unit of flip rate: 1 % of frames flipped costs 2 mm."""

JITTER_PENALTY_MM = 100.0
JITTER_TOLERANCE = 0.2
"""Jitter within 20 % of the truth's is free; each further 10 % costs 10 mm."""

PAPER_PARAMETERS: tuple[str, ...] = (
    "w_orientation", "w_length", "w_3d", "w_z", "w_leaf", "w_depth_trend", "w_refine_prior")
"""Weights the paper's DF (and the filter's re-solve) uses; ``w_position`` stays 1 as
the unit of the others."""

FIXED_PARAMETERS: tuple[str, ...] = ("w_position",)

LINEAR_BOUNDS: dict[str, tuple[float, float]] = {"velocity_gain": (0.0, 1.2)}
"""Parameters searched linearly within bounds; all others in log space."""

LOG_BOUNDS = (1e-3, 1e2)
LOG_STEP = math.log(2.0)
LINEAR_STEP = 0.25


class TuneError(ValueError):
    """A tuning run that cannot start as asked."""


@dataclass(frozen=True)
class Case:
    """One synthesized window, the conditions it was made and is scored under, its first frame."""

    scene: Scene
    conditions: EvalConditions
    first_frame: object = None


@dataclass(frozen=True)
class Trial:
    """One evaluated set of weights.

    Attributes
    ----------
    index : int, 0 for the starting weights
    phase : str, "start", "random" or "coordinate"
    weights : Weights
    score : float, mm (see the module docstring)
    mpjpe_mm, flip_rate, jitter_ratio : float, means over the cases
    best_score : float, the best score up to and including this trial
    """

    index: int
    phase: str
    weights: object
    score: float
    mpjpe_mm: float
    flip_rate: float
    jitter_ratio: float
    best_score: float


def parameters_for(mode: str) -> tuple[str, ...]:
    """Return the weight names searched for ``mode``.

    "mtp+" searches every field of :class:`recon.mtp.weights.Weights` but
    ``w_position`` (the unit); "mtp" the paper's; "independent" the 2D terms.
    """
    if mode == "mtp+":
        from .mtp.weights import Weights
        return tuple(f.name for f in dataclasses.fields(Weights)
                     if f.name not in FIXED_PARAMETERS)
    if mode == "mtp":
        return PAPER_PARAMETERS
    return ("w_orientation", "w_length", "w_refine_prior")


def check_parameters(names: Sequence[str] | None, mode: str) -> tuple[str, ...]:
    """Return ``names`` checked against the weights ``mode`` may search (all of them if None)."""
    allowed = parameters_for(mode)
    if names is None:
        return allowed
    names = tuple(names)
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise TuneError(f"cannot tune {', '.join(bad) or 'nothing'} in mode {mode}; "
                        f"choose from {', '.join(allowed)}")
    return names


def random_conditions(rng: np.random.Generator, fps: float = 20.0) -> EvalConditions:
    """Return a camera, focal, focal error and noise level drawn for one tuning case."""
    return EvalConditions(
        fps=fps, distance=float(rng.uniform(3.5, 6.0)), azimuth=float(rng.uniform(-60, 60)),
        elevation=float(rng.uniform(0.0, 20.0)), focal_px=float(rng.uniform(450.0, 700.0)),
        focal_error=float(rng.uniform(-0.2, 0.2)), noise_px=float(rng.uniform(0.5, 1.5)),
        seed=int(rng.integers(2 ** 31)), modes=("mtp",), inits=("true",))


CAMERA_DRAWS = 100
"""Cameras drawn for a case before giving up."""
MAX_OUT_OF_VIEW = 0.01
"""A case's window may have at most this fraction of its labels outside the image."""


def _draw_case(clip, rng: np.random.Generator, fps: float, window: int,
               skip_frames: int) -> tuple[EvalConditions, Scene]:
    """Return random conditions and a random window of the clip's scene under them.

    A camera is drawn again when the subject walks into it (within 0.1 m or behind it)
    or out of the picture in the window (more than :data:`MAX_OUT_OF_VIEW` of its labels
    outside the image): a walk of several metres leaves a near camera's view, and the
    frames without labels then decide the score whatever the weights. The last of
    :data:`CAMERA_DRAWS` draws is kept even if its subject leaves the picture.
    """
    from .synth import CameraInPathError
    for attempt in range(CAMERA_DRAWS):
        last = attempt == CAMERA_DRAWS - 1
        conditions = random_conditions(rng, fps)
        try:
            scene = scene_from_bvh(clip, conditions)
        except CameraInPathError:
            if last:
                raise
            continue
        first = min(skip_frames, max(scene.tracks.n_frames - window, 0))
        last_start = max(scene.tracks.n_frames - window, first)
        start = int(rng.integers(first, last_start + 1))
        part = scene.window(start, start + window)
        if part.out_of_view() <= MAX_OUT_OF_VIEW or last:
            return conditions, part
    raise AssertionError("unreachable")


def make_cases(clips: Sequence[str | Path], *, cases_per_clip: int = 1, window: int = 40,
               seed: int = 0, fps: float = 20.0, skip_frames: int = 1,
               cancel: threading.Event | None = None) -> list[Case]:
    """Return the tuning cases: ``cases_per_clip`` random windows of each clip.

    Parameters
    ----------
    clips : mocap BVH paths
    cases_per_clip : int
    window : int, frames per case (whole clip if it is shorter)
    seed : int, seeds the cameras, noise and window starts
    skip_frames : int, frames never used at a clip's start (its T-pose frame 0)
    """
    if window < 5:
        raise TuneError(f"a tuning window needs at least 5 frames, got {window}")
    rng = np.random.default_rng(seed)
    cases = []
    for clip in clips:
        for _ in range(cases_per_clip):
            if cancel is not None and cancel.is_set():
                return cases
            conditions, part = _draw_case(clip, rng, fps, window, skip_frames)
            # The true first frame does not depend on the weights: fit it once.
            camera = recon_camera(part, conditions)
            first = evaluate.first_frame_for("true", part, camera, conditions.height)
            cases.append(Case(part, conditions, first))
    return cases


def score_weights(cases: Sequence[Case], weights, mode: str,
                  cancel: threading.Event | None = None) -> tuple[float, float, float, float]:
    """Return ``(score, mean MPJPE mm, mean flip rate, mean jitter ratio)`` over the cases."""
    runs = [run_once(case.scene, mode, "true", case.conditions, weights=weights,
                     first_frame=case.first_frame, cancel=cancel).metrics for case in cases]
    if not runs:
        return float("inf"), float("nan"), float("nan"), float("nan")
    mpjpe, flip, ratio = (float(np.mean([m[k] for m in runs]))
                          for k in ("mpjpe_mm", "flip_rate", "jitter_ratio"))
    excess = np.mean([max(0.0, abs(m["jitter_ratio"] - 1.0) - JITTER_TOLERANCE) for m in runs])
    score = mpjpe + FLIP_PENALTY_MM * flip + JITTER_PENALTY_MM * float(excess)
    return (score if math.isfinite(score) else float("inf")), mpjpe, flip, ratio


def _encode(weights, names: Sequence[str]) -> np.ndarray:
    values = [getattr(weights, n) for n in names]
    return np.array([v if n in LINEAR_BOUNDS else math.log(max(v, LOG_BOUNDS[0]))
                     for n, v in zip(names, values)])


def _decode(x: np.ndarray, base, names: Sequence[str]):
    changes = {}
    for n, v in zip(names, x):
        if n in LINEAR_BOUNDS:
            lo, hi = LINEAR_BOUNDS[n]
            changes[n] = float(np.clip(v, lo, hi))
        else:
            changes[n] = float(np.exp(np.clip(v, *np.log(LOG_BOUNDS))))
    return base.replace(**changes)


def _steps(names: Sequence[str]) -> np.ndarray:
    return np.array([LINEAR_STEP if n in LINEAR_BOUNDS else LOG_STEP for n in names])


def _coordinate_deltas(steps: np.ndarray) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yield ``(sweep, parameter, delta)``: each parameter up then down, sweep after sweep."""
    sweep = 0
    while True:
        for i in range(len(steps)):
            for sign in (1.0, -1.0):
                delta = np.zeros(len(steps))
                delta[i] = sign * steps[i]
                yield sweep, i, delta
        sweep += 1


def _stopped(cancel: threading.Event | None) -> bool:
    return cancel is not None and cancel.is_set()


def _coordinate_phase(attempt, best: dict, steps: np.ndarray, first_index: int, last_index: int,
                      cancel: threading.Event | None) -> Iterator[Trial]:
    """Yield coordinate-refinement trials ``first_index..last_index``.

    A step that helped is kept (and its opposite skipped); after a whole sweep
    without improvement the steps halve.
    """
    scale, improved_in_sweep, skip, current_sweep = 1.0, False, None, 0
    index = first_index
    for sweep, i, delta in _coordinate_deltas(steps):
        if index > last_index or _stopped(cancel):
            return
        if sweep != current_sweep:
            scale = scale if improved_in_sweep else scale / 2.0
            improved_in_sweep, current_sweep = False, sweep
        if skip == i:
            skip = None
            continue
        trial, improved = attempt(index, "coordinate", best["x"] + scale * delta)
        index += 1
        if improved:
            improved_in_sweep, skip = True, (i if delta[i] > 0 else None)
        yield trial


def iter_tune(cases: Sequence[Case], start, *, mode: str = "mtp+", trials: int = 30,
              seed: int = 0, names: Sequence[str] | None = None,
              cancel: threading.Event | None = None) -> Iterator[Trial]:
    """Yield every :class:`Trial`, the starting weights first, searching to lower the score.

    Parameters
    ----------
    cases : from :func:`make_cases`
    start : Weights to start from (and to keep for the parameters not searched)
    mode : str, the reconstructor mode the weights are tuned for
    trials : int, trials after the start: half random, half coordinate refinement
    seed : int, seeds the random phase
    names : weight names to search (default :func:`parameters_for` ``mode``); the
        others keep their values in ``start``
    cancel : threading.Event, optional: stops after the current trial
    """
    if not cases:
        raise TuneError("no tuning cases: give at least one clip")
    names = check_parameters(names, mode)
    rng = np.random.default_rng(seed)
    steps = _steps(names)
    best = {"x": _encode(start, names), "score": math.inf}

    def attempt(index: int, phase: str, x: np.ndarray) -> tuple[Trial, bool]:
        weights = start if phase == "start" else _decode(x, start, names)
        score, mpjpe, flip, jitter = score_weights(cases, weights, mode, cancel)
        improved = score < best["score"]
        if improved:
            best.update(x=_encode(weights, names), score=score)
        return Trial(index, phase, weights, score, mpjpe, flip, jitter, best["score"]), improved

    yield attempt(0, "start", best["x"])[0]
    n_random = trials // 2
    for index in range(1, n_random + 1):
        if _stopped(cancel):
            return
        yield attempt(index, "random", best["x"] + rng.normal(size=len(names)) * steps)[0]
    yield from _coordinate_phase(attempt, best, steps, n_random + 1, trials, cancel)


def best_trial(trials: Sequence[Trial]) -> Trial:
    """Return the trial with the lowest score (the earliest among equals)."""
    return min(trials, key=lambda t: (t.score, t.index))


def tuned_weights_text(weights, provenance: dict[str, str], comment_lines: Sequence[str]) -> str:
    """Return a weights TOML (``schema_version = 1``) with a comment block and provenance."""
    from .mtp.weights import SCHEMA_VERSION
    lines = [f"# {line}".rstrip() for line in comment_lines]
    lines += [f"schema_version = {SCHEMA_VERSION}", "", "[weights]"]
    lines += [f"{name} = {value!r}" for name, value in weights.to_dict().items()]
    lines += ["", "[provenance]"]
    lines += [f"{key} = {_toml_string(str(value))}" for key, value in provenance.items()]
    return "\n".join(lines) + "\n"


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def write_tuned_weights(path: str | Path, weights, provenance: dict[str, str],
                        comment_lines: Sequence[str]) -> None:
    """Write :func:`tuned_weights_text` to ``path`` atomically."""
    write_text_atomic(path, tuned_weights_text(weights, provenance, comment_lines))
