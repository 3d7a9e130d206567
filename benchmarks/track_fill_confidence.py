"""How often a gap fill lands within 3 px of the truth, per confidence it was given.

    python benchmarks/track_fill_confidence.py            # the sample videos
    python benchmarks/track_fill_confidence.py --extra    # and the extra renders
    python benchmarks/track_fill_confidence.py --max-gap 15

A fill's confidence (``tracking.gaps.gap_confidence``, falling with the gap's length) is
honest when about that share of the fills given it lie within 3 px of the truth: the
reconstructor weights labels by confidence, so a fill that claims more than it delivers
does harm. Prints one line per confidence (one per gap length): fills, the share within
3 px and 6 px, and the median error. The videos and truths are those of
``benchmarks/track_accuracy.py`` (its ``--extra`` renders are reused when present).
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from recon.skeleton import JOINTS  # noqa: E402
from track_accuracy import SAMPLES, render_extra, truth_of  # noqa: E402
from tracking.flags import TrackFlag  # noqa: E402
from tracking.markers import load_markers  # noqa: E402
from tracking.tracker import track_video  # noqa: E402


def fill_errors(video: Path, max_gap: int) -> dict[float, list[float]]:
    """Return, per confidence given, the errors (px) of the filled label-frames of a video."""
    true_points, _ = truth_of(video)
    markers = load_markers()
    result = track_video(video, markers, max_gap)
    order = [markers.joints.index(name) for name in JOINTS]
    points, confidence = result.points[:, order], result.confidence[:, order]
    filled = (result.flags[:, order] & np.uint8(TrackFlag.FILLED)) > 0
    errors = np.linalg.norm(points - true_points, axis=2)
    out: dict[float, list[float]] = defaultdict(list)
    for f, j in zip(*np.nonzero(filled)):
        out[round(float(confidence[f, j]), 3)].append(float(errors[f, j]))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--extra", action="store_true", help="also the extra renders")
    parser.add_argument("--max-gap", type=int, default=10)
    args = parser.parse_args(argv)
    videos = sorted(SAMPLES.glob("*.mp4"))
    if args.extra:
        out_dir = Path("/tmp/monocap_track_accuracy")
        out_dir.mkdir(exist_ok=True)
        videos += render_extra(out_dir)
    errors: dict[float, list[float]] = defaultdict(list)
    for video in videos:
        for conf, values in fill_errors(video, args.max_gap).items():
            errors[conf] += values
    print(f"{'confidence':>10} {'fills':>6} {'within 3 px':>11} {'within 6 px':>11} "
          f"{'median px':>9}")
    for conf in sorted(errors, reverse=True):
        e = np.array(errors[conf])
        print(f"{conf:>10.3f} {len(e):>6} {np.mean(e <= 3):>11.2f} {np.mean(e <= 6):>11.2f} "
              f"{np.median(e):>9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
