"""Evaluation of the reconstructor on synthesized clips: synth, reconstruct, metrics.

One clip is projected once (:func:`recon.synth.synthesize`, the camera unseen by
the reconstructor), then reconstructed for every mode and first-frame init, and
each result is scored against the truth with :func:`recon.metrics.summarize`:

* ``init="true"``: the first frame from the true 3D positions, as the operator
  would set it (:func:`recon.mtp.init.first_frame_from_3d`);
* ``init="auto"``: :func:`recon.mtp.init.auto_init` on the skeleton estimated from the
  whole track (:func:`recon.mtp.proportions.estimate_proportions`), ``height`` tall;
  ``height`` 0 means the truth's own height (as an operator who measured the subject
  would give it), because one camera cannot tell the overall size: a wrong height
  scales every joint's error.

The reconstructor assumes a focal length ``recon_focal_px``, by default 20 % off
the true one (the issue's conditions); the principal point is the image centre.
Predictions and truth are both in camera coordinates; the 2D residual is measured
against the noise-free projections of the truth.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from . import metrics
from .mtp import pose_prior
from .camera import Camera
from .skeleton import Skeleton, height_from_legs
from .tracks import Tracks

MODES: tuple[str, ...] = ("independent", "mtp", "mtp+")
"""Reconstructor modes compared side by side: per-frame baseline, the paper, ours."""

INITS: tuple[str, ...] = ("true", "auto")
"""First-frame initialisations: the true 3D first frame, or ``auto_init``."""

DEFAULT_FOCAL_ERROR = 0.2
"""Relative error of the focal length the reconstructor assumes (issue 3, Targets)."""

TARGETS: dict[str, tuple[str, float]] = {
    "residual_2d_mean_px": ("<=", 0.5),
    "residual_2d_max_px": ("<=", 3.0),
    "mpjpe_mm": ("<=", 30.0),
    "pa_mpjpe_mm": ("<=", 20.0),
    "flip_rate": ("<=", 0.01),
    "jitter_ratio": ("within", 0.2),
}
"""Issue 3's targets for the true first frame; auto-init's MPJPE target is 45 mm."""

AUTO_INIT_MPJPE_TARGET_MM = 45.0


class EvaluationError(ValueError):
    """An evaluation that cannot run as asked; the message says what to change."""


POSE_PRIORS = ("held-out", "shipped", "none")
"""Which pose prior the branch choice uses (:mod:`recon.mtp.pose_prior`): "held-out" the
shipped one fitted without the clip evaluated, where it was fitted to it (else the
shipped one); "shipped" the one fitted to every clip; "none" none."""


def prior_context(clip: str, choice: str = "held-out"):
    """Return the context in which clip ``clip`` (a BVH stem, or a window of one as
    :meth:`Scene.window` names it) is reconstructed with the pose prior ``choice`` of
    :data:`POSE_PRIORS`."""
    if choice == "none":
        return pose_prior.using_prior(None)
    if choice == "held-out":
        held = pose_prior.held_out_prior(clip.split("[")[0])
        if held is not None:
            return pose_prior.using_prior(held)
    return contextlib.nullcontext()


@dataclass(frozen=True)
class EvalConditions:
    """How clips are synthesized and reconstructed for an evaluation.

    ``None`` for a camera option means the synthesizer's default. The reconstructor
    gets ``recon_focal_px`` if given, else the true focal times ``1 + focal_error``.
    ``height`` is the body height auto-init is told, metres; 0 for the truth's; None for
    none (auto-init guesses 1.75 m, and mtp+ may shrink it by the clip's free fall).
    ``pose_prior`` is one of :data:`POSE_PRIORS` (:func:`prior_context`).
    """

    fps: float = 20.0
    distance: float | None = None
    azimuth: float | None = None
    elevation: float | None = None
    focal_px: float | None = None
    recon_focal_px: float | None = None
    focal_error: float = DEFAULT_FOCAL_ERROR
    noise_px: float = 1.0
    drop_rate: float = 0.0
    seed: int = 0
    height: float | None = None
    modes: tuple[str, ...] = MODES
    inits: tuple[str, ...] = INITS
    filter_passes: int | None = None
    cutoff_hz: float | None = None
    pose_prior: str = "held-out"

    def __post_init__(self) -> None:
        if self.pose_prior not in POSE_PRIORS:
            raise EvaluationError(f"unknown pose prior {self.pose_prior!r}; choose from "
                                  f"{', '.join(POSE_PRIORS)}")
        bad = [m for m in self.modes if m not in MODES]
        if bad or not self.modes:
            raise EvaluationError(f"unknown reconstruction mode(s) {bad or self.modes}; "
                                  f"choose from {', '.join(MODES)}")
        bad = [i for i in self.inits if i not in INITS]
        if bad or not self.inits:
            raise EvaluationError(f"unknown first-frame init(s) {bad or self.inits}; "
                                  f"choose from {', '.join(INITS)}")
        if not self.fps > 0:
            raise EvaluationError(f"fps must be positive, got {self.fps}")
        if not (self.height is None or self.height == 0 or 0.5 < self.height < 2.5):
            raise EvaluationError(f"auto-init height must be 0.5-2.5 m, or 0 for the truth's "
                                  f"own height; got {self.height}")
        if not -0.9 < self.focal_error < 10:
            raise EvaluationError(f"focal error must be a fraction above -0.9, got {self.focal_error}")

    def synth_kwargs(self) -> dict:
        """Return the keyword arguments for :func:`recon.synth.synthesize` (defaults left out)."""
        given = {"distance": self.distance, "azimuth": self.azimuth,
                 "elevation": self.elevation, "focal_px": self.focal_px}
        kwargs = {k: v for k, v in given.items() if v is not None}
        return kwargs | {"fps": self.fps, "noise_px": self.noise_px,
                         "drop_rate": self.drop_rate, "seed": self.seed}

    def recon_focal(self, true_focal_px: float) -> float:
        """Return the focal length (px) the reconstructor is told."""
        if self.recon_focal_px is not None:
            return float(self.recon_focal_px)
        return float(true_focal_px) * (1.0 + self.focal_error)


@dataclass(frozen=True)
class Scene:
    """One synthesized clip as the evaluation sees it.

    Attributes
    ----------
    name : str
    tracks : Tracks, the noisy 2D input of the reconstructor
    points_clean : ndarray, shape (F, 17, 2), pixels, noise-free projections of the truth
    positions_truth : ndarray, shape (F, 17, 3), metres, camera coordinates
    camera : Camera, the true camera (never shown to the reconstructor)
    truth_skeleton : Skeleton or None, the truth's (for its height only)
    """

    name: str
    tracks: Tracks
    points_clean: np.ndarray = field(repr=False)
    positions_truth: np.ndarray = field(repr=False)
    camera: Camera
    truth_skeleton: Skeleton | None = None

    def out_of_view(self) -> float:
        """Return the fraction of the true labels (F x 17) outside the image."""
        p, t = self.points_clean, self.tracks
        inside = ((p[..., 0] >= 0) & (p[..., 0] < t.width)
                  & (p[..., 1] >= 0) & (p[..., 1] < t.height))
        return float(1.0 - inside.mean())

    def window(self, start: int, stop: int) -> "Scene":
        """Return the frames ``start:stop`` as a scene of their own."""
        t = self.tracks
        tracks = Tracks(t.points[start:stop], t.confidence[start:stop], t.width, t.height, t.fps)
        return Scene(f"{self.name}[{start}:{stop}]", tracks, self.points_clean[start:stop],
                     self.positions_truth[start:stop], self.camera, self.truth_skeleton)


@dataclass(frozen=True)
class RunResult:
    """The metrics of one reconstruction of one clip (see :func:`recon.metrics.summarize`).

    ``focal_px`` is (true, assumed by the reconstructor); ``failed_frames`` counts
    the frames the reconstructor reported it could not fit; ``out_of_view`` is the
    fraction of the true labels outside the image (:meth:`Scene.out_of_view`).
    """

    clip: str
    mode: str
    init: str
    metrics: dict
    seconds: float
    failed_frames: int = 0
    focal_px: tuple[float, float] = (float("nan"), float("nan"))
    out_of_view: float = 0.0


def _synthesize(bvh_path, **kwargs):
    # Imported here so that metrics and tables work without the synth module.
    from .synth import synthesize
    return synthesize(bvh_path, **kwargs)


def scene_from_bvh(bvh_path: str | Path, conditions: EvalConditions) -> Scene:
    """Return the synthesized scene of one mocap clip under ``conditions``."""
    result = _synthesize(bvh_path, **conditions.synth_kwargs())
    motion = getattr(result, "motion", None)
    return Scene(Path(bvh_path).stem, result.tracks, np.asarray(result.points_clean),
                 np.asarray(result.positions_camera), result.camera,
                 None if motion is None else motion.skeleton)


def auto_init_height(scene: Scene, height: float | None) -> float | None:
    """Return the body height (m) auto-init is told: ``height``, or the truth's if it is 0
    (None: none is told)."""
    if height is None:
        return None
    if height > 0:
        return float(height)
    if scene.truth_skeleton is None:
        raise EvaluationError(f"{scene.name}: height 0 asks for the truth's height, but the "
                              "scene has no truth skeleton; give a height in metres")
    # auto-init sizes its skeleton by the legs (recon.skeleton.LEG_BONES)
    return height_from_legs(scene.truth_skeleton)


def first_frame_for(init: str, scene: Scene, camera: Camera, height: float | None,
                    prior: str = "held-out"):
    """Return the FirstFrame of ``init``: from the true 3D frame 0, or ``auto_init``
    (whose probes reconstruct with the pose prior ``prior``, :func:`prior_context`)."""
    from .mtp.init import first_frame_from_3d
    from .auto_probe import probe_auto_init
    tracks = scene.tracks
    if init == "true":
        return first_frame_from_3d(scene.positions_truth[0], tracks.points[0], camera)
    with prior_context(scene.name, prior):
        return probe_auto_init(tracks, camera, auto_init_height(scene, height))[0]


def _reconstruct(tracks: Tracks, **kwargs):
    from .reconstruct import reconstruct
    return reconstruct(tracks, **kwargs)


def recon_camera(scene: Scene, conditions: EvalConditions) -> Camera:
    """Return the camera the reconstructor assumes: its focal, the image centre, no pose."""
    t = scene.tracks
    return Camera.default(t.width, t.height, focal_px=conditions.recon_focal(scene.camera.focal_px))


def run_once(scene: Scene, mode: str, init: str, conditions: EvalConditions, *,
             weights=None, first_frame=None,
             cancel: threading.Event | None = None) -> RunResult:
    """Return the metrics of one reconstruction of ``scene``.

    Parameters
    ----------
    scene : Scene
    mode : str, one of :data:`MODES`
    init : str, one of :data:`INITS`
    conditions : EvalConditions, for the focal length, height and filter settings
    weights : recon.mtp.weights.Weights or None for the shipped defaults
    first_frame : FirstFrame for ``init``, if already made (it does not depend on the mode)
    cancel : threading.Event, optional
    """
    camera = recon_camera(scene, conditions)
    start = time.perf_counter()
    if first_frame is None:
        first_frame = first_frame_for(init, scene, camera, conditions.height,
                                      conditions.pose_prior)
    extra = {k: v for k, v in (("filter_passes", conditions.filter_passes),
                               ("cutoff_hz", conditions.cutoff_hz)) if v is not None}
    if weights is not None:
        extra["weights"] = weights
    with prior_context(scene.name, conditions.pose_prior):
        rec = _reconstruct(scene.tracks, first_frame=first_frame, focal_px=camera.focal_px,
                           mode=mode, cancel=cancel, **extra)
    seconds = time.perf_counter() - start
    pred = np.asarray(rec.positions_camera, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        points_pred = camera.project(pred)
    summary = metrics.summarize(pred, scene.positions_truth, scene.tracks.fps,
                                points_pred=points_pred, points_ref=scene.points_clean)
    return RunResult(scene.name, mode, init, summary, seconds, _failed_frames(rec),
                     (float(scene.camera.focal_px), float(camera.focal_px)), scene.out_of_view())


def _failed_frames(rec) -> int:
    fits = getattr(rec, "fits", None)
    if fits is None:
        return 0
    return int(sum(1 for fit in fits if not fit))


@dataclass(frozen=True)
class Skipped:
    """Runs that :func:`iter_evaluate` could not make: a clip that cannot be synthesized
    under the conditions (``init`` "all"), or one init whose first frame cannot be made."""

    clip: str
    init: str
    runs: int
    reason: str


def _skippable_errors() -> tuple[type, ...]:
    """Return the errors of a clip that these conditions cannot evaluate (not of the code)."""
    from .bvh import BvhError
    from .mtp.init import FirstFrameError
    from .retarget import RetargetError
    from .synth import SynthError
    return (BvhError, EvaluationError, FirstFrameError, RetargetError, SynthError)


def iter_evaluate(clips: list[str | Path], conditions: EvalConditions, *, weights=None,
                  cancel: threading.Event | None = None,
                  skipped: list[Skipped] | None = None) -> Iterator[RunResult]:
    """Yield one :class:`RunResult` per clip, mode and init, clip by clip.

    Each clip is synthesized once; its runs follow in the order of
    ``conditions.modes`` x ``conditions.inits``; the first frame of each init is
    made once per clip and shared by the modes (``seconds`` counts reconstruction
    only, then). Stops early when ``cancel`` is set.

    A clip that cannot be synthesized under the conditions (the camera in its path, a
    skeleton that cannot be read) or whose first frame cannot be made (auto-init without
    enough labels) raises, unless ``skipped`` is a list: then a :class:`Skipped` is
    appended to it and the evaluation goes on with the other runs.
    """
    errors = _skippable_errors() if skipped is not None else ()
    per_init = len(conditions.modes)
    for clip in clips:
        if cancel is not None and cancel.is_set():
            return
        try:
            scene = scene_from_bvh(clip, conditions)
        except errors as exc:
            skipped.append(Skipped(Path(clip).stem, "all", per_init * len(conditions.inits),
                                   str(exc)))
            continue
        camera = recon_camera(scene, conditions)
        first_frames = {}
        for mode in conditions.modes:
            for init in conditions.inits:
                if cancel is not None and cancel.is_set():
                    return
                if init not in first_frames:
                    try:
                        first_frames[init] = first_frame_for(init, scene, camera,
                                                             conditions.height,
                                                             conditions.pose_prior)
                    except errors as exc:
                        first_frames[init] = None
                        skipped.append(Skipped(scene.name, init, per_init, str(exc)))
                if first_frames[init] is None:
                    continue
                yield run_once(scene, mode, init, conditions, weights=weights,
                               first_frame=first_frames[init], cancel=cancel)


def _aggregate(name: str, values: list[float]) -> float:
    """Combine one metric over clips: frames add up, maxima take the largest, others average."""
    if name == "frames":
        return float(np.nansum(values))
    if name.endswith("_max_px"):
        finite = [v for v in values if math.isfinite(v)]
        return max(finite) if finite else float("nan")
    return _nanmean(values)


def mean_rows(results: list[RunResult]) -> list[RunResult]:
    """Return one row per (mode, init) over the clips, each clip counting once.

    Metrics are averaged over the clips, except the 2D maximum (the largest of the
    clips') and the frame count (the total).
    """
    keys = list(dict.fromkeys((r.mode, r.init) for r in results))
    rows = []
    for mode, init in keys:
        group = [r for r in results if (r.mode, r.init) == (mode, init)]
        names = group[0].metrics.keys()
        avg = {k: _aggregate(k, [r.metrics[k] for r in group]) for k in names}
        rows.append(RunResult("mean", mode, init, avg, sum(r.seconds for r in group),
                              sum(r.failed_frames for r in group)))
    return rows


def _nanmean(values: list[float]) -> float:
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    return float(v[ok].mean()) if ok.any() else float("nan")


def target_misses(row: RunResult) -> list[str]:
    """Return the names of issue 3's targets that ``row`` misses (true init: all; auto: MPJPE)."""
    m = row.metrics
    if row.init == "auto":
        return ["mpjpe_mm"] if not m["mpjpe_mm"] <= AUTO_INIT_MPJPE_TARGET_MM else []
    missed = []
    for key, (kind, limit) in TARGETS.items():
        value = m[key]
        ok = abs(value - 1.0) <= limit if kind == "within" else value <= limit
        if not ok:
            missed.append(key)
    return missed


COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("2D mean px", "residual_2d_mean_px", "{:.2f}"),
    ("2D max px", "residual_2d_max_px", "{:.2f}"),
    ("MPJPE mm", "mpjpe_mm", "{:.1f}"),
    ("PA-MPJPE mm", "pa_mpjpe_mm", "{:.1f}"),
    ("root mm", "root_error_mm", "{:.1f}"),
    ("jitter m/s2", "jitter_m_s2", "{:.2f}"),
    ("truth m/s2", "jitter_truth_m_s2", "{:.2f}"),
    ("flips %", "flip_rate", "{:.1%}"),
    ("slide m/s", "foot_slide_m_s", "{:.3f}"),
    ("truth m/s", "foot_slide_truth_m_s", "{:.3f}"),
)


SHORT_NAMES = {"residual_2d_mean_px": "2Dmean", "residual_2d_max_px": "2Dmax",
               "mpjpe_mm": "MPJPE", "pa_mpjpe_mm": "PA", "flip_rate": "flips",
               "jitter_ratio": "jitter"}


def _cell(fmt: str, value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return fmt.format(value).rstrip("%") if fmt.endswith("%}") else fmt.format(value)


def format_table(title: str, rows: list[RunResult], *, show_targets: bool = False) -> str:
    """Return a plain-text table: one line per row, the columns of :data:`COLUMNS`."""
    head = ["mode", "init"] + [c[0] for c in COLUMNS] + ["s"] + (["targets"] if show_targets else [])
    body = []
    for r in rows:
        cells = [r.mode, r.init] + [_cell(fmt, r.metrics.get(key, float("nan")))
                                    for _, key, fmt in COLUMNS] + [f"{r.seconds:.1f}"]
        if show_targets:
            missed = [SHORT_NAMES[k] for k in target_misses(r)]
            cells.append("all met" if not missed else "missed " + ",".join(missed))
        body.append(cells)
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
    lines = [title, "  ".join(h.rjust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(cells, widths)) for cells in body]
    return "\n".join(lines)


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else value


def results_to_json(results: list[RunResult], conditions: EvalConditions, clips: list,
                    command: str = "") -> dict:
    """Return all numbers of an evaluation as JSON-ready data."""
    def row(r: RunResult) -> dict:
        return {"clip": r.clip, "mode": r.mode, "init": r.init, "seconds": r.seconds,
                "failed_frames": r.failed_frames, "out_of_view": r.out_of_view,
                "focal_px_true": _json_number(r.focal_px[0]),
                "focal_px_recon": _json_number(r.focal_px[1]),
                "metrics": {k: _json_number(v) for k, v in r.metrics.items()},
                "targets_missed": target_misses(r)}
    return {"schema_version": 1, "command": command,
            "conditions": {k: list(v) if isinstance(v, tuple) else v
                           for k, v in asdict(conditions).items()},
            "clips": [str(c) for c in clips],
            "runs": [row(r) for r in results], "mean": [row(r) for r in mean_rows(results)]}

