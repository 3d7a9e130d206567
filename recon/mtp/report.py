"""The reconstruction report: JSON-ready per-frame, per-joint DF terms and residuals.

Schema (``schema_version`` 1)::

    {
      "schema_version": 1, "mode": "mtp", "weights": {...}, "fps": 20.0,
      "focal_px": 554.3, "filter_passes": 1, "cutoff_hz": 5.0, "min_confidence": 0.95,
      "joints": [17 names],
      "first_frame": {"source": "...", "ambiguous_limbs": ["l_leg", ...],
                      "proportions": {...},    # --auto-init only: the bone lengths measured
                                               # from the track (recon.mtp.proportions)
                      "size_scale": 1.0,       # the factor the clip's free fall applied
                                               # to a guessed size (recon.mtp.gravity)
                      "free_fall_ratio": 0.4}, # mtp+: the jumps' fall over g at the size
                                               # given (null in the other modes)
      "summary": {"frames", "failed_frames", "residual_mean_px", "residual_max_px",
                  "flagged_frames", "torso_turned_frames", "trunk_twisted_frames"},
      "refined_nearer": 1.0,   # mtp+: the refinement's start, as a share of the depth the
                               # depth scales gave (below 1 where the clip at their depth
                               # missed its labels; recon.reconstruct._refine_clip_nearer)
      "flagged_frames": [{"frame": 41, "residual_max_px": 9.1, "jump_px": 7.9}, ...],
      "torso_turned": [{"first": 102, "last": 165}, ...],  # mtp+: runs of frames whose
                                               # torso was turned the other way: by the walk
                                               # (recon.mtp.facing.choose_facing), or after
                                               # a swing by the labels' fit (facing.swings)
      "trunk_twisted": [{"first": 52, "last": 70}, ...],  # mtp+: runs of frames whose upper
                                               # body took the other twist (recon.mtp.twist)
      "frames": [
        {"frame": 0, "ok": true, "message": "",
         "residual_px": {joint: px or null},           # final (filtered) result
         "df": {joint: {"total": .., "orientation": .., "position": .., "length": ..,
                        "predictor_3d": .., "predictor_z": .., "leaf": ..,
                        "translation": ..}}}          # the per-frame MTP solve
      ]
    }

DF values are the weighted terms of the per-frame solve (before filtering), in px.
A frame is *flagged* when its largest joint residual jumps by more than
``JUMP_PX`` over the previous frame's: the mark of a limb flipping in depth.
"""

from __future__ import annotations

import math

import numpy as np

from ..skeleton import JOINTS

SCHEMA_VERSION = 1
JUMP_PX = 4.0


def _num(value: float) -> float | None:
    value = float(value)
    return round(value, 4) if math.isfinite(value) else None


def flagged_frames(residuals: np.ndarray, jump_px: float = JUMP_PX) -> list[dict]:
    """Return the frames whose largest joint residual (F, 17) jumps by more than ``jump_px``."""
    with np.errstate(all="ignore"):
        worst = np.where(np.isfinite(residuals).any(axis=1), np.nanmax(
            np.where(np.isfinite(residuals), residuals, -np.inf), axis=1), np.nan)
    jumps = np.diff(worst, prepend=worst[:1])
    rows = np.flatnonzero(np.nan_to_num(jumps) > jump_px)
    return [{"frame": int(k), "residual_max_px": _num(worst[k]), "jump_px": _num(jumps[k])}
            for k in rows]


def _nums(values: np.ndarray) -> list:
    """Return ``values`` rounded to 4 decimals as nested lists, None where not finite."""
    values = np.asarray(values, float)
    out = np.round(values, 4).astype(object)
    out[~np.isfinite(values)] = None
    return out.tolist()


def _frame_entries(fits: list, raw_fits: list) -> list[dict]:
    """Return the per-frame entries of the report, built from arrays (not value by value)."""
    if not fits:
        return []
    terms = list(raw_fits[0].terms)
    df = np.array([[r.terms[t] for t in terms] for r in raw_fits]).transpose(0, 2, 1)
    # Flat lists read in order: zip takes len(terms) values a joint, len(JOINTS) a frame.
    # (Nested lists would be 36,000 more objects for the garbage collector to go through.)
    df_values = iter(_nums(df.ravel()))                                       # (F, 17, T)
    residuals = iter(_nums(np.array([f.residual_px for f in fits]).ravel()))  # (F, 17)
    return [{"frame": k, "ok": bool(raw) and bool(final),
             "message": "; ".join(m for m in (raw.message, final.message) if m),
             "residual_px": dict(zip(JOINTS, residuals)),
             "df": {name: dict(zip(terms, df_values)) for name in JOINTS}}
            for k, (final, raw) in enumerate(zip(fits, raw_fits))]


def runs_of(flags: np.ndarray) -> list[dict]:
    """Return the runs of True in ``flags`` (F,) as [{"first": frame, "last": frame}, ...]."""
    edges = np.diff(np.r_[0, np.asarray(flags, int), 0])
    return [{"first": int(a), "last": int(b) - 1}
            for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0])]


def build_report(fits: list, raw_fits: list, *, mode: str, weights, first_frame, fps: float,
                 filter_passes: int, cutoff_hz: float, focal_px: float,
                 min_confidence: float = 0.0, turned: np.ndarray | None = None,
                 twisted: np.ndarray | None = None) -> dict:
    """Return the report dict (schema in the module docstring); ``turned`` (F,) bool, the
    frames whose torso was turned the other way; ``twisted`` (F,) bool, those whose upper
    body took the other twist."""
    turned = np.zeros(len(fits), dtype=bool) if turned is None else np.asarray(turned, bool)
    twisted = np.zeros(len(fits), dtype=bool) if twisted is None else np.asarray(twisted, bool)
    residuals = np.array([f.residual_px for f in fits])
    flagged = flagged_frames(residuals)
    finite = residuals[np.isfinite(residuals)]
    return {
        "schema_version": SCHEMA_VERSION, "mode": mode, "weights": weights.to_dict(),
        "fps": float(fps), "focal_px": float(focal_px), "filter_passes": int(filter_passes),
        "cutoff_hz": float(cutoff_hz), "min_confidence": float(min_confidence),
        "joints": list(JOINTS),
        "first_frame": {"source": first_frame.source,
                        "ambiguous_limbs": list(first_frame.ambiguous_limbs)},
        "summary": {
            "frames": len(fits),
            "failed_frames": int(sum(1 for a, b in zip(fits, raw_fits) if not (a and b))),
            "residual_mean_px": _num(finite.mean()) if finite.size else None,
            "residual_max_px": _num(finite.max()) if finite.size else None,
            "flagged_frames": len(flagged),
            "torso_turned_frames": int(turned.sum()),
            "trunk_twisted_frames": int(twisted.sum()),
        },
        "flagged_frames": flagged,
        "torso_turned": runs_of(turned),
        "trunk_twisted": runs_of(twisted),
        "frames": _frame_entries(fits, raw_fits),
    }
