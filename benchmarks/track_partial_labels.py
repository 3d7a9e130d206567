"""Where the tracker places labels it takes for partly hidden, against the truth.

    python benchmarks/track_partial_labels.py            # the samples and the extra renders

The tracker treats a blob smaller than ``PARTIAL_SHARE`` of its joint's usual area as a
partly hidden label: it places it by the circle of the usual radius through its visible
edge (:func:`tracking.detect.fit_disc_centre`), or drops it under ``TOO_PARTIAL_SHARE``.
This records every such blob (it wraps ``FrameTracker._place``; where a frame is searched
twice, the second search's) and prints, per band of
the share of the label the renderer showed, how often each way of placing it lands
within 3 px of the truth (and the median error): as placed (a dropped label counts as a
miss; before spike rejection, which later removes some of the worst), the disc fit on
every blob, the blob's centroid, and of those two the one nearer the tracker's
prediction. The videos are those of ``benchmarks/track_accuracy.py
--extra`` (rendered there when missing).
"""

from __future__ import annotations

import sys
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from recon.skeleton import JOINTS  # noqa: E402
from track_accuracy import SAMPLES, render_extra, truth_of  # noqa: E402
from tracking import tracker  # noqa: E402
from tracking.detect import fit_disc_centre  # noqa: E402

BANDS = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 0.95), (0.95, 1.01))
WAYS = ("as placed", "disc fit", "centroid", "nearer prediction")


def partial_placements(video: Path) -> np.ndarray:
    """Return (N, 6): seen share, then the error (px) of each of WAYS, for every blob the
    tracker placed as a partly hidden label in ``video``."""
    true_points, seen = truth_of(video)
    rows, frame = {}, [0]
    place, step = tracker.FrameTracker._place, tracker.FrameTracker.step

    def stepping(self, image, index=0):
        frame[0] = index
        return step(self, image, index)

    def placing(self, j, col, blobs, labels, free, predicted, found):
        place(self, j, col, blobs, labels, free, predicted, found)
        usual = float(self.motion.area[j])
        if blobs.areas[col] >= tracker.PARTIAL_SHARE * usual:
            return  # placed whole: not a partial placement
        k = JOINTS.index(self.markers.joints[j])
        truth = true_points[frame[0], k]
        disc = fit_disc_centre(blobs.outline(col), np.sqrt(max(usual, 1.0) / np.pi) - 0.5,
                               predicted[j])
        centroid = blobs.centroids[col]
        nearer = min((disc, centroid), key=lambda p: np.linalg.norm(p - predicted[j]))
        errors = [np.linalg.norm(p - truth) for p in (found.points[j], disc, centroid, nearer)]
        rows[frame[0], j] = [seen[frame[0], k]] + errors  # a second search in a frame wins

    with mock.patch.object(tracker.FrameTracker, "_place", placing), \
            mock.patch.object(tracker.FrameTracker, "step", stepping):
        tracker.track_video(video)
    return np.array(list(rows.values()), float).reshape(-1, 1 + len(WAYS))


def print_bands(rows: np.ndarray) -> None:
    """Print per band of seen share the share within 3 px / median error of each way."""
    print(f"{'seen':<10} {'blobs':>5} " + " ".join(f"{w:>17}" for w in WAYS))
    for low, high in BANDS:
        band = rows[(rows[:, 0] >= low) & (rows[:, 0] < high)]
        if len(band):
            cells = [f"{np.mean(e <= 3):.2f} / {np.nanmedian(e):4.1f}" for e in band[:, 1:].T]
            print(f"{low:.2f}-{high:.2f} {len(band):>5} " + " ".join(f"{c:>17}" for c in cells))
    for name, part in (("hidden", rows[rows[:, 0] < 0.5]), ("visible", rows[rows[:, 0] >= 0.5])):
        if len(part):
            print(f"{name:<10} {len(part):>5} "
                  + " ".join(f"{np.mean(e <= 3):>17.2f}" for e in part[:, 1:].T))


def main() -> int:
    out_dir = Path("/tmp/monocap_track_accuracy")
    out_dir.mkdir(exist_ok=True)
    videos = sorted(SAMPLES.glob("*.mp4")) + render_extra(out_dir)
    rows = []
    for video in videos:
        try:
            rows.append(partial_placements(video))
        except (ValueError, OSError) as exc:
            print(f"{video.name}: not tracked: {exc}", file=sys.stderr)
    print_bands(np.concatenate(rows))
    print("cells: share within 3 px / median px; a dropped label (NaN) counts as a miss")
    return 0


if __name__ == "__main__":
    sys.exit(main())
