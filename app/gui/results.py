"""A reconstruction as the GUI keeps it: what Review plots and Export writes, saved as ``.npz``."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from recon.motion import Motion
from recon.skeleton import JOINTS, Skeleton


class ResultError(ValueError):
    """A saved reconstruction that cannot be read; the message says what to do."""


@dataclass(frozen=True)
class ReviewData:
    """A reconstruction as the GUI reviews and exports it.

    Attributes
    ----------
    motion : Motion, Y-up world (ready for the BVH writer)
    positions_camera : ndarray, shape (F, 17, 3), metres, camera coordinates
    residual_px : ndarray, shape (F, 17), pixels; NaN where a label was missing
    deviation : ndarray, shape (F,), the summed DF of each frame (pixels)
    ok : ndarray, shape (F,), bool: False for frames the solver could not fit
    flagged : ndarray, shape (F,), bool: True where the residual jumps (a likely
        depth flip, as the reconstruction report flags it); None: no frame flagged
    turned : ndarray, shape (F,), bool: True where mtp+ turned the torso the other way:
        to face the way the subject walks, its limbs where people hold them, or after a
        swing where its labels fit better (the report's ``torso_turned``); None: no frame
        turned
    twisted : ndarray, shape (F,), bool: True where mtp+'s upper body took the other twist
        against the hips, where its labels fit better (the report's ``trunk_twisted``);
        None: no frame twisted
    """

    motion: Motion
    positions_camera: np.ndarray = field(repr=False)
    residual_px: np.ndarray = field(repr=False)
    deviation: np.ndarray = field(repr=False)
    ok: np.ndarray = field(repr=False)
    flagged: np.ndarray | None = field(default=None, repr=False)
    turned: np.ndarray | None = field(default=None, repr=False)
    twisted: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        n = self.motion.n_frames
        for name in ("flagged", "turned", "twisted"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(n, dtype=bool))
        shapes = {"positions_camera": (n, 17, 3), "residual_px": (n, 17),
                  "deviation": (n,), "ok": (n,), "flagged": (n,), "turned": (n,),
                  "twisted": (n,)}
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise ResultError(f"reconstruction {name} must have shape {shape}, "
                                    f"got {value.shape}")

    def positions_world(self) -> np.ndarray:
        """Return joint positions, shape (F, 17, 3), metres, Y-up world."""
        return self.motion.positions()

    def save(self, path: str | os.PathLike) -> None:
        """Write the reconstruction to an ``.npz`` file, atomically."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.part.npz")
        m = self.motion
        try:
            np.savez_compressed(tmp, offsets=m.skeleton.offsets,
                                root_positions=m.root_positions,
                                local_rotations=m.local_rotations, fps=m.fps,
                                positions_camera=self.positions_camera,
                                residual_px=self.residual_px, deviation=self.deviation,
                                ok=self.ok, flagged=self.flagged, turned=self.turned,
                                twisted=self.twisted)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)   # gone already when the replace succeeded

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ReviewData":
        """Return the reconstruction saved in ``path`` by :meth:`save`."""
        try:
            with np.load(path) as data:
                motion = Motion(Skeleton(data["offsets"]), data["root_positions"],
                                data["local_rotations"], float(data["fps"]))
                # saved before these were kept: nothing flagged, turned or twisted
                kept = {name: data[name] if name in data.files else None
                        for name in ("flagged", "turned", "twisted")}
                return cls(motion, data["positions_camera"], data["residual_px"],
                           data["deviation"], data["ok"], **kept)
        except (KeyError, ValueError, OSError) as exc:
            raise ResultError(f"cannot read the reconstruction {path}: {exc}; "
                                "run Reconstruct again") from None


def review_from_reconstruction(rec) -> ReviewData:
    """Return the reviewable part of a :class:`recon.reconstruct.Reconstruction`."""
    fits = list(rec.fits)
    n = len(fits)
    residual = np.full((n, len(JOINTS)), np.nan)
    deviation = np.full(n, np.nan)
    ok = np.ones(n, dtype=bool)
    for k, fit in enumerate(fits):
        residual[k] = np.asarray(fit.residual_px, dtype=float)
        deviation[k] = _frame_deviation(fit)
        ok[k] = bool(fit)
    report = getattr(rec, "report", None) or {}
    flagged = np.zeros(n, dtype=bool)
    for entry in report.get("flagged_frames", []):
        if 0 <= int(entry["frame"]) < n:
            flagged[int(entry["frame"])] = True
    turned, twisted = (_runs(report.get(key, []), n) for key in ("torso_turned", "trunk_twisted"))
    return ReviewData(rec.motion, np.asarray(rec.positions_camera), residual, deviation, ok,
                      flagged, turned, twisted)


def _runs(runs: list, n: int) -> np.ndarray:
    """Return the frames (n,) bool of a report's runs ``[{"first": a, "last": b}, ...]``."""
    out = np.zeros(n, dtype=bool)
    for run in runs:
        out[max(int(run["first"]), 0):max(int(run["last"]) + 1, 0)] = True
    return out


def _frame_deviation(fit) -> float:
    terms = getattr(fit, "terms", None) or {}
    if "total" in terms:
        return float(np.nansum(terms["total"]))
    if not terms:
        return float("nan")
    return float(sum(np.nansum(v) for v in terms.values()))
