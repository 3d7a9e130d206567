"""How close to the noise-free labels can temporal smoothing alone bring the noisy ones?

Issue 3 asks for a 2D residual (the reconstruction's projections against the noise-free
projections of the truth) of at most 0.5 px on average, under 1 px of label noise at
20 fps. This script puts that target next to what smoothing each label's track over time
reaches without any 3D model: a Whittaker smoother (least squares with a penalty of
``lam`` on the squared second differences, the same kind of prior as mtp+'s accelerations)
run on every label coordinate of each shared clip, synthesized as ``monocap eval`` does
(the default camera, 20 fps, 1 px noise, seed 0). It prints, per clip, the mean distance
to the noise-free labels of the noisy labels and of their smoothings for several ``lam``,
and the mean over clips.

    python benchmarks/label_smoothing_bound.py [--seed N] [--noise-px S] [CLIP.bvh ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recon.evaluate import EvalConditions, scene_from_bvh  # noqa: E402

SHARED = ROOT.parent / "shared" / "mocap"
LAMBDAS = (0.3, 1.0, 3.0, 10.0, 30.0)


def smoothed(points: np.ndarray, lam: float) -> np.ndarray:
    """Return the Whittaker smoothing of (F, ...) tracks along frames (second differences)."""
    n = len(points)
    d2 = sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n), dtype=float)
    solver = splu((sparse.eye(n, dtype=float) + lam * (d2.T @ d2)).tocsc())
    flat = points.reshape(n, -1)
    return solver.solve(flat).reshape(points.shape)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("clips", nargs="*", type=Path, help="mocap clips (default: the shared)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise-px", type=float, default=1.0)
    args = parser.parse_args(argv)
    clips = args.clips or sorted(SHARED.rglob("*.bvh"))
    conditions = EvalConditions(seed=args.seed, noise_px=args.noise_px)
    print(f"{'clip':34s} {'noisy':>6s} " + " ".join(f"{'lam ' + format(l, 'g'):>8s}"
                                                      for l in LAMBDAS) + "    best")
    rows = []
    for clip in clips:
        scene = scene_from_bvh(clip, conditions)
        noisy, clean = scene.tracks.points, scene.points_clean
        row = [float(np.linalg.norm(noisy - clean, axis=-1).mean())]
        row += [float(np.linalg.norm(smoothed(noisy, lam) - clean, axis=-1).mean())
                for lam in LAMBDAS]
        rows.append(row)
        print(f"{scene.name:34s} {row[0]:6.2f} " + " ".join(f"{v:8.2f}" for v in row[1:])
              + f"  {min(row[1:]):6.2f}")
    rows = np.array(rows)
    print(f"{'mean':34s} {rows[:, 0].mean():6.2f} "
          + " ".join(f"{v:8.2f}" for v in rows[:, 1:].mean(axis=0))
          + f"  {rows[:, 1:].min(axis=1).mean():6.2f} (each clip at its best lam)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
