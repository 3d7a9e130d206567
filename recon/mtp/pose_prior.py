"""A prior of natural limb postures, learned from motion capture, for the branch choice.

Near the image plane a limb's two front/back branches fit the labels alike and both lie
inside the joint limits, so the branch choice (:mod:`recon.mtp.branches`) had only the
smoothness of the path to go by. People hold their limbs in some directions far more
often than in others: an elbow in front of the shoulder more than behind it, a knee bent
with the thigh forward more than back. This module scores a limb's posture by a Gaussian
mixture over its two bone directions in the body's frame, learned from mocap clips (the
approach of SMPLify's pose prior, there over SMPL's joint angles, also from CMU mocap).

Features of one limb (:func:`limb_features`): the unit vectors of its upper bone
(hip to knee, shoulder to elbow) and lower bone (knee to ankle, elbow to wrist), each in
the body axes (sideways outwards, up, forward) of :func:`recon.mtp.branches.body_axes`;
left limbs are mirrored onto right ones (the sideways component times +1 for left,
-1 for right), so one mixture serves both sides.

The shipped mixtures (``recon/data/pose_prior.npz``) are fitted by
``python benchmarks/build_pose_prior.py``, which names the clips in the file. An
evaluation on those same clips must leave each clip out of its own prior
(``monocap eval --prior-holdout``), or it measures memory, not generalisation.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..kinematics import unit_vectors

PRIOR_PATH = Path(__file__).resolve().parents[1] / "data" / "pose_prior.npz"
KINDS = ("leg", "arm")
COMPONENTS = 24
"""Mixture components per limb kind."""
REGULARISATION = 1e-3
"""Added to each component's covariance diagonal (unit-vector components, squared)."""


@dataclass(frozen=True)
class Mixture:
    """A Gaussian mixture over D-dimensional features.

    Attributes
    ----------
    weights : ndarray (K,), summing to 1
    means : ndarray (K, D)
    covariances : ndarray (K, D, D)
    """

    weights: np.ndarray = field(repr=False)
    means: np.ndarray = field(repr=False)
    covariances: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        chol = np.linalg.cholesky(self.covariances)
        log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        d = self.means.shape[1]
        norm = np.log(self.weights) - 0.5 * (log_det + d * np.log(2.0 * np.pi))
        # (x - m)' P (x - m) = x' P x - 2 (P m)' x + m' P m, as one matrix product with the
        # features [x_i x_j (i <= j), x_i, 1] of :meth:`_quadratic_features`
        precision = np.linalg.inv(self.covariances)
        iu = np.triu_indices(d)
        pair = precision[:, iu[0], iu[1]] * np.where(iu[0] == iu[1], 1.0, 2.0)
        pm = np.einsum("kij,kj->ki", precision, self.means)
        const = np.einsum("ki,ki->k", pm, self.means)
        # (Q, K): Q = D (D + 1) / 2 + D + 1 quadratic features, 28 for D = 6
        coeffs = np.concatenate([pair, -2.0 * pm, const[:, None]], axis=1).T
        object.__setattr__(self, "_coeffs", np.ascontiguousarray(coeffs))
        object.__setattr__(self, "_log_norm", norm)
        object.__setattr__(self, "_pairs", iu)

    def _quadratic_features(self, x: np.ndarray) -> np.ndarray:
        i, j = self._pairs
        return np.concatenate([x[..., i] * x[..., j], x, np.ones(x.shape[:-1] + (1,))], axis=-1)

    def component_logpdf(self, x: np.ndarray) -> np.ndarray:
        """Return log(weight_k N(x; mean_k, cov_k)), shape (..., K), of features x (..., D)."""
        return self._log_norm - 0.5 * (self._quadratic_features(x) @ self._coeffs)

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        """Return the log density (...,) of features x (..., D)."""
        comp = self.component_logpdf(np.asarray(x, dtype=float))
        top = comp.max(axis=-1, keepdims=True)
        return top[..., 0] + np.log(np.exp(comp - top).sum(axis=-1))


def fit_mixture(samples: np.ndarray, components: int = COMPONENTS, iterations: int = 200,
                seed: int = 0) -> Mixture:
    """Return a Gaussian mixture fitted to samples (N, D) by expectation-maximisation.

    Started from k-means++ picks of the samples; every covariance gets
    :data:`REGULARISATION` on its diagonal so that no component collapses.
    """
    x = np.asarray(samples, dtype=float)
    x = x[np.isfinite(x).all(axis=1)]
    n, d = x.shape
    if n < components * (d + 1):
        raise ValueError(f"{n} samples are too few for {components} components in {d} dimensions")
    rng = np.random.default_rng(seed)
    means = [x[rng.integers(n)]]
    for _ in range(components - 1):
        gap = np.min(((x[:, None] - np.array(means)[None]) ** 2).sum(-1), axis=1)
        total = gap.sum()
        means.append(x[rng.choice(n, p=gap / total) if total > 0 else rng.integers(n)])
    means = np.array(means)
    cov = np.repeat((np.cov(x.T) / components + REGULARISATION * np.eye(d))[None],
                    components, axis=0)
    weights = np.full(components, 1.0 / components)
    last = -np.inf
    for _ in range(iterations):
        comp = Mixture(weights, means, cov).component_logpdf(x)
        top = comp.max(axis=1, keepdims=True)
        total = top[:, 0] + np.log(np.exp(comp - top).sum(axis=1))
        resp = np.exp(comp - total[:, None])                 # (N, K)
        mass = resp.sum(axis=0) + 1e-12
        weights = mass / n
        means = (resp.T @ x) / mass[:, None]
        diff = x[:, None, :] - means[None]                    # (N, K, D)
        cov = np.einsum("nk,nki,nkj->kij", resp, diff, diff) / mass[:, None, None]
        cov += REGULARISATION * np.eye(d)
        mean_ll = float(total.mean())
        if mean_ll - last < 1e-6:
            break
        last = mean_ll
    return Mixture(weights, means, cov)


def limb_features(root: np.ndarray, mid: np.ndarray, end: np.ndarray, axes, side: float
                  ) -> np.ndarray:
    """Return a limb's features (..., 6): its two bone directions in the body's axes.

    root, mid, end : ndarray (..., 3), the limb's joints (hip, knee, ankle or shoulder,
    elbow, wrist), metres; axes : (left, up, forward) unit vectors broadcastable to them;
    side : +1 for a left limb, -1 for a right one (mirrors it onto a right limb's frame
    with the sideways axis pointing outwards).
    """
    left, up, forward = axes
    out = []
    for bone in (unit_vectors(mid - root), unit_vectors(end - mid)):
        out += [side * np.sum(bone * left, axis=-1), np.sum(bone * up, axis=-1),
                np.sum(bone * forward, axis=-1)]
    return np.stack(out, axis=-1)


def save_prior(path: str | Path, mixtures: dict[str, dict[str, Mixture]],
               clips: list[str]) -> None:
    """Write sets of mixtures per kind, and the clips they were fitted to, as npz.

    ``mixtures`` maps a set's name to its mixtures per kind: ``"all"`` for the one fitted
    to every clip, a clip's name for the one fitted without that clip. The file also names
    the body axes the features were read in (:data:`recon.mtp.branches.AXES`).
    """
    from .branches import AXES                  # here: the branch choice imports this module
    arrays = {"clips": np.array(clips), "sets": np.array(list(mixtures)),
              "axes": np.array(AXES)}
    for name, per_kind in mixtures.items():
        for kind, mix in per_kind.items():
            arrays[f"{name}/{kind}/weights"] = mix.weights
            arrays[f"{name}/{kind}/means"] = mix.means
            arrays[f"{name}/{kind}/covariances"] = mix.covariances
    np.savez_compressed(path, **arrays)


def prior_axes(path: str | Path) -> str:
    """Return the body axes a prior file's features were read in ("" if it does not say)."""
    with np.load(path) as data:
        return _axes(data)


def _axes(data) -> str:
    return str(data["axes"]) if "axes" in data.files else ""


def read_prior(path: str | Path) -> tuple[dict[str, dict[str, Mixture]], list[str]]:
    """Return (sets of mixtures per kind, clip names) from a file :func:`save_prior` wrote.

    A file fitted in other body axes than the branch choice's (:data:`recon.mtp.branches.AXES`)
    would score every posture wrongly: it is refused, with the command that refits it.
    """
    from .branches import AXES
    with np.load(path) as data:
        axes = _axes(data)
        if axes != AXES:
            raise ValueError(f"{path}: the pose prior was fitted in the body axes "
                             f"{axes or 'of an older version'!r}, not {AXES!r}; refit it "
                             f"with python benchmarks/build_pose_prior.py -o {path}")
        sets = {str(name): {kind: Mixture(data[f"{name}/{kind}/weights"],
                                          data[f"{name}/{kind}/means"],
                                          data[f"{name}/{kind}/covariances"])
                            for kind in KINDS} for name in data["sets"]}
        return sets, [str(c) for c in data["clips"]]


@lru_cache(maxsize=1)
def _shipped() -> tuple[dict[str, dict[str, Mixture]], list[str]]:
    return read_prior(PRIOR_PATH)


def shipped_prior() -> dict[str, Mixture]:
    """Return the shipped mixtures fitted to every clip (``recon/data/pose_prior.npz``)."""
    return _shipped()[0]["all"]


def held_out_prior(clip: str) -> dict[str, Mixture] | None:
    """Return the shipped mixtures fitted without the clip named ``clip`` (a BVH file's
    stem), or None if the shipped prior was not fitted to it."""
    if not PRIOR_PATH.is_file():
        return None
    return _shipped()[0].get(clip) if clip != "all" else None


def fit_prior(clips_positions: list[np.ndarray], *, components: int = COMPONENTS,
              seed: int = 0) -> dict[str, Mixture]:
    """Return a mixture per limb kind fitted to joint positions of clips, each (F, 17, 3),
    the limbs and body axes being those of the branch choice (:mod:`recon.mtp.branches`)."""
    from ..skeleton import JOINT_INDEX as JI
    from .branches import LIMBS, body_axes      # here: the branch choice imports this module
    samples: dict[str, list[np.ndarray]] = {kind: [] for kind in KINDS}
    for x in clips_positions:
        x = np.asarray(x, dtype=float)
        for root, mid, end, kind in LIMBS:
            side = 1.0 if root.startswith("l_") else -1.0
            samples[kind].append(limb_features(x[:, JI[root]], x[:, JI[mid]], x[:, JI[end]],
                                               body_axes(x, kind), side))
    return {kind: fit_mixture(np.concatenate(s), components, seed=seed)
            for kind, s in samples.items()}


_LOCAL = threading.local()


def _stack() -> list:
    if not hasattr(_LOCAL, "stack"):
        _LOCAL.stack = []
    return _LOCAL.stack


class using_prior:
    """Context manager: in this thread, the branch choice uses ``mixtures`` (None: no prior)."""

    def __init__(self, mixtures: dict[str, Mixture] | None) -> None:
        self.mixtures = mixtures

    def __enter__(self):
        _stack().append(self.mixtures)
        return self.mixtures

    def __exit__(self, *exc) -> None:
        _stack().pop()


def active_prior() -> dict[str, Mixture] | None:
    """Return the mixtures in use in this thread: the innermost :class:`using_prior`'s, else
    the shipped ones (None if the file is missing)."""
    stack = _stack()
    if stack:
        return stack[-1]
    return shipped_prior() if PRIOR_PATH.is_file() else None
