"""How often a gap fill lands within 3 px of the truth, per confidence it was given.

    python benchmarks/track_fill_confidence.py                    # the sample videos
    python benchmarks/track_fill_confidence.py --extra            # and the extra renders
    python benchmarks/track_fill_confidence.py --fills proposed   # fills of tracking.fills
    python benchmarks/track_fill_confidence.py VIDEO.mp4 ...      # other rendered videos
    python benchmarks/track_fill_confidence.py --max-gap 15

A fill's confidence is honest when about that share of the fills given it lie within 3 px
of the truth: the reconstructor weights labels by confidence, so a fill that claims more
than it delivers does harm. Prints one line per band of confidence (0.1 wide): fills, the
mean confidence claimed, the share within 3 px and 6 px, and the median error; then the
same over all fills. The videos and truths are those of ``benchmarks/track_accuracy.py``
(its ``--extra`` renders are reused when present); ``--fills`` is as there.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from track_accuracy import SAMPLES, canonical, render_extra, tracked, truth_of  # noqa: E402
from tracking.flags import TrackFlag  # noqa: E402


def fill_errors(video: Path, max_gap: int, fills: str = "shipped") -> np.ndarray:
    """Return (N, 2): confidence given and error (px) of every filled label-frame."""
    true_points, _ = truth_of(video)
    points, confidence, flags = canonical(tracked(video, fills, max_gap))
    filled = (flags & np.uint8(TrackFlag.FILLED)) > 0
    errors = np.linalg.norm(points - true_points, axis=2)
    return np.stack([confidence[filled], errors[filled]], axis=1)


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
    parser.add_argument("--fills", choices=("shipped", "proposed"), default="shipped",
                        help="fill gaps as finish_tracks does now, or by tracking.fills")
    args = parser.parse_args(argv)
    videos = args.videos or sorted(SAMPLES.glob("*.mp4"))
    if args.extra:
        out_dir = Path("/tmp/monocap_track_accuracy")
        out_dir.mkdir(exist_ok=True)
        videos += render_extra(out_dir)
    rows = [np.zeros((0, 2))]
    for video in videos:
        try:
            rows.append(fill_errors(video, args.max_gap, args.fills))
        except (ValueError, OSError) as exc:
            print(f"{video.name}: not tracked: {exc}", file=sys.stderr)
    rows = np.concatenate(rows)
    if not len(rows):
        print("no filled label-frames")
        return 0
    print_bands(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
