"""How often a gap fill lands within 3 px of the truth, per confidence it was given.

    python benchmarks/track_fill_confidence.py                    # the sample videos
    python benchmarks/track_fill_confidence.py --extra            # and the extra renders
    python benchmarks/track_fill_confidence.py VIDEO.mp4 ...      # other rendered videos
    python benchmarks/track_fill_confidence.py --max-gap 15
    python benchmarks/track_fill_confidence.py --extra --fit      # fit tracking.fills' table

A fill's confidence is honest when about that share of the fills given it lie within 3 px
of the truth: a fill that claims more than it delivers misleads whoever weighs labels by
confidence. Prints one line per band of confidence (0.1 wide): fills, the
mean confidence claimed, the share within 3 px and 6 px, and the median error; then the
same over all fills. The videos and truths are those of ``benchmarks/track_accuracy.py``
(its ``--extra`` renders are reused when present).

``--fit`` fits :data:`tracking.fills.FILL_CONFIDENCE` instead: for every fill of
:func:`tracking.fills.iter_fills` (before its confidence floor) it takes the drift and
whether the fill lay within 3 px, and per method finds the (confidence at no drift,
drift that halves it) with the least squared error against hit (1) or miss (0). It
prints that fit, the error of the table in use, and the error of fits made on half of
the videos and scored on the other half (both ways): what the table is worth on clips
it was not fitted to.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from recon.skeleton import JOINTS  # noqa: E402
from track_accuracy import canonical, tracked, truth_of, videos_to_check  # noqa: E402
from tracking import fills, tracker  # noqa: E402
from tracking.flags import TrackFlag  # noqa: E402

FIRST_GRID = np.round(np.arange(0.30, 0.96, 0.05), 2)
HALVING_GRID = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0, 40.0, 60.0,
                100.0)


def fill_errors(video: Path, max_gap: int) -> np.ndarray:
    """Return (N, 2): confidence given and error (px) of every filled label-frame."""
    true_points, _ = truth_of(video)
    points, confidence, flags = canonical(tracked(video, max_gap))
    filled = (flags & np.uint8(TrackFlag.FILLED)) > 0
    errors = np.linalg.norm(points - true_points, axis=2)
    return np.stack([confidence[filled], errors[filled]], axis=1)


def fill_outcomes(video: Path, max_gap: int) -> dict[str, np.ndarray]:
    """Return per fill method (N, 2): drift (px) and hit (1: within 3 px) of every fill
    :func:`tracking.fills.iter_fills` makes in the tracks of ``video``."""
    inputs = []

    def recording(points, valid, gap, parents, rigid):
        inputs.append((points, valid, gap, parents, rigid))
        return fills.fill_tracks(points, valid, gap, parents, rigid)

    with mock.patch.object(tracker, "fill_tracks", recording):
        result = tracked(video, max_gap)
    true_points, _ = truth_of(video)
    truth = true_points[:, [JOINTS.index(name) for name in result.joints]]
    out: dict[str, list] = defaultdict(list)
    for fill in fills.iter_fills(*inputs[0]):
        error = np.linalg.norm(fill.positions - truth[fill.frames, fill.joint], axis=1)
        out[fill.method] += list(zip(fill.drift_px, error <= 3))
    return {method: np.array(rows, float) for method, rows in out.items()}


def fit_confidence(rows: np.ndarray) -> tuple[float, float]:
    """Return the (confidence at no drift, halving drift) of least squared error on
    ``rows`` (N, 2) of drift and hit."""
    first, halving = FIRST_GRID[:, None, None], np.array(HALVING_GRID)[None, :, None]
    claimed = first * 0.5 ** (rows[None, None, :, 0] / halving)
    error = ((claimed - rows[None, None, :, 1]) ** 2).mean(axis=2)
    i, k = np.unravel_index(np.argmin(error), error.shape)
    return float(FIRST_GRID[i]), float(HALVING_GRID[k])


def squared_error(rows: np.ndarray, first: float, halving: float) -> float:
    """Return the mean squared error of claiming first * 0.5 ** (drift / halving)."""
    return float(np.mean((first * 0.5 ** (rows[:, 0] / halving) - rows[:, 1]) ** 2))


def print_fit(outcomes: list[dict[str, np.ndarray]]) -> None:
    """Print per method the fit on all videos, the error of the table in use and, leaving
    out one video at a time, the error on it of the fit to the others and of a constant."""
    print(f"{'method':<13} {'fills':>5} {'hit':>5} {'fit first':>9} {'halving':>7} "
          f"{'err fit':>7} {'err now':>7} {'held out: fit':>13} {'constant':>8}")
    for method in sorted({m for o in outcomes for m in o}):
        rows = _rows(outcomes, method)
        first, halving = fit_confidence(rows)
        fitted = constant = count = 0.0
        for k in range(len(outcomes)):
            left = _rows(outcomes[k:k + 1], method)
            others = _rows(outcomes[:k] + outcomes[k + 1:], method)
            if len(left) and len(others):
                fitted += squared_error(left, *fit_confidence(others)) * len(left)
                constant += np.sum((others[:, 1].mean() - left[:, 1]) ** 2)
                count += len(left)
        print(f"{method:<13} {len(rows):>5} {rows[:, 1].mean():>5.2f} {first:>9.2f} "
              f"{halving:>7g} {squared_error(rows, first, halving):>7.3f} "
              f"{squared_error(rows, *fills.FILL_CONFIDENCE[method]):>7.3f} "
              f"{fitted / max(count, 1):>13.3f} {constant / max(count, 1):>8.3f}")


def _rows(outcomes: list[dict[str, np.ndarray]], method: str) -> np.ndarray:
    return np.concatenate([o.get(method, np.zeros((0, 2))) for o in outcomes])


def print_bands(rows: np.ndarray) -> None:
    """Print the share within 3 px per band of confidence, and over all fills."""
    print(f"{'confidence':>10} {'fills':>6} {'claimed':>7} {'within 3 px':>11} "
          f"{'within 6 px':>11} {'median px':>9}")
    bands = np.minimum(np.floor(rows[:, 0] * 10), 9)
    for band in sorted(set(bands), reverse=True):
        _print_row(f"{band / 10:.1f}-{(band + 1) / 10:.1f}", rows[bands == band])
    _print_row("all", rows)


def _print_row(name: str, rows: np.ndarray) -> None:
    conf, error = rows[:, 0], rows[:, 1]
    print(f"{name:>10} {len(rows):>6} {conf.mean():>7.2f} {np.mean(error <= 3):>11.2f} "
          f"{np.mean(error <= 6):>11.2f} {np.median(error):>9.1f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("videos", nargs="*", type=Path, help="rendered videos (default: samples)")
    parser.add_argument("--extra", action="store_true", help="also the extra renders")
    parser.add_argument("--max-gap", type=int, default=10)
    parser.add_argument("--fit", action="store_true",
                        help="fit tracking.fills.FILL_CONFIDENCE to the videos' fills")
    args = parser.parse_args(argv)
    videos = videos_to_check(args.videos, args.extra)
    rows = [np.zeros((0, 2))]
    for video in videos:
        try:
            rows.append(fill_outcomes(video, args.max_gap) if args.fit
                        else fill_errors(video, args.max_gap))
        except (ValueError, OSError) as exc:
            print(f"{video.name}: not tracked: {exc}", file=sys.stderr)
    if args.fit:
        print_fit(rows[1:])
        return 0
    rows = np.concatenate(rows)
    if not len(rows):
        print("no filled label-frames")
        return 0
    print_bands(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
