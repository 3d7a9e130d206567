"""The evaluation under a focal length told wrong by various amounts, both ways.

    python benchmarks/focal_sweep.py [--errors -0.3,-0.2,-0.1,0,0.1,0.2,0.3,0.5]
                                     [--seeds 3] [--seed 0] [--modes mtp+] [--inits true]

Issue 3's conditions (``monocap eval --all-shared``: 20 fps, synth's camera, 1 px noise)
with the reconstructor told the true focal length times ``1 + error`` for each error in
turn (issue 3's own condition is +0.2). It prints one mean row per error, mode and init
over ``--seeds`` label-noise seeds from ``--seed`` (each clip and seed counting once),
with each row's spread over the seeds: an operator rarely knows the focal length of the
camera, and the reconstruction should not depend much on which way the guess is wrong.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from recon.evaluate import EvalConditions, iter_evaluate, mean_rows

MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"
ERRORS = "-0.3,-0.2,-0.1,0,0.1,0.2,0.3,0.5"
SHOWN = (("2D mean px", "residual_2d_mean_px", 1.0, 2), ("MPJPE mm", "mpjpe_mm", 1.0, 1),
         ("PA-MPJPE mm", "pa_mpjpe_mm", 1.0, 1), ("root mm", "root_error_mm", 1.0, 0),
         ("flips %", "flip_rate", 100.0, 1))
"""(column, metric, scale, decimals)"""
CELL = 22
"""Characters of a table cell: a mean with its seeds' range."""


def sweep(error: float, seeds: list[int], modes: tuple[str, ...], inits: tuple[str, ...],
          clips: list[Path]) -> dict[tuple[str, str], list[dict]]:
    """Return {(mode, init): [mean metrics over ``clips`` of each seed]} at one focal error."""
    rows: dict[tuple[str, str], list[dict]] = {}
    for seed in seeds:
        conditions = EvalConditions(focal_error=error, seed=seed, modes=modes, inits=inits)
        for row in mean_rows(list(iter_evaluate(clips, conditions))):
            rows.setdefault((row.mode, row.init), []).append(row.metrics)
    return rows


def format_row(label: str, per_seed: list[dict]) -> str:
    """Return one table row: each metric's mean over the seeds, with its min-max if several."""
    cells = []
    for name, key, scale, digits in SHOWN:
        values = np.array([m.get(key, float("nan")) for m in per_seed]) * scale
        cell = f"{np.nanmean(values):.{digits}f}"
        if len(values) > 1:
            cell += f" ({np.nanmin(values):.{digits}f}-{np.nanmax(values):.{digits}f})"
        cells.append(f"{cell:>{CELL}}")
    return label + "".join(cells)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--errors", default=ERRORS,
                        help="the told focal length's error, fractions, comma separated")
    parser.add_argument("--seeds", type=int, default=3, help="label-noise seeds per error")
    parser.add_argument("--seed", type=int, default=0, help="the first seed")
    parser.add_argument("--modes", default="mtp+")
    parser.add_argument("--inits", default="true")
    args = parser.parse_args(argv)
    clips = sorted(MOCAP.glob("*/*.bvh"))
    if not clips:
        print(f"focal_sweep: no clips in {MOCAP}", file=sys.stderr)
        return 2
    errors = [float(e) for e in args.errors.split(",")]
    seeds = list(range(args.seed, args.seed + args.seeds))
    modes, inits = tuple(args.modes.split(",")), tuple(args.inits.split(","))
    print(f"{len(clips)} clips x seeds {seeds[0]}-{seeds[-1]}; mean over them "
          f"(min-max of the seeds' means)")
    print(f"{'error':>6} {'mode':>5} {'init':>5}" + "".join(f"{name:>{CELL}}"
                                                              for name, *_ in SHOWN))
    for error in errors:
        for (mode, init), per_seed in sweep(error, seeds, modes, inits, clips).items():
            print(format_row(f"{error:>+6.2f} {mode:>5} {init:>5}", per_seed))
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
