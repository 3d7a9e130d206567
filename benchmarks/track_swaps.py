"""Where the tracker swaps identities: per clip, every swap event and what it saw there.

Usage::

    python benchmarks/track_swaps.py                 # the sample videos
    python benchmarks/track_swaps.py --extra         # and the renders of other motions
    python benchmarks/track_swaps.py VIDEO.mp4 ...   # videos with NAME_truth.json beside them

A swap event (as in :func:`tracking.render_accuracy.swapped_pairs`) is a run of frames in
which joint j's detection lies nearer joint k's truth than its own (and more than 3 px
from its own). Per event it prints the frames, the two joints and their label colours
("same colour": one joint took a label of another of its colour; "different colours":
a colour was misread, e.g. a blend of two labels read as a third, or a partly hidden
label was placed off, towards a neighbour's label a few pixels away), the distance between their true
positions (px), how much of each label the renderer showed (seen share), the blob area
each joint was given against the usual area the tracker held for it then, how far the
tracker's prediction was from the truth ("pred err"), the error of the detection ("raw
err") and of the final track after spikes and gap fills ("final"), and the tracker's
flags. The renders of ``--extra`` are
those of ``benchmarks/track_accuracy.py`` (cached in /tmp/monocap_track_accuracy).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from track_accuracy import canonical, truth_of, videos_to_check  # noqa: E402

from recon.skeleton import JOINTS  # noqa: E402
from tracking.flags import TrackFlag  # noqa: E402
from tracking.markers import load_markers  # noqa: E402
from tracking.render_accuracy import swapped_pairs  # noqa: E402
from tracking.tracker import FrameTracker, finish_tracks  # noqa: E402
from tracking.video import iter_frames, read_video_info  # noqa: E402


def _flag_names(bits: int) -> str:
    return "|".join(f.name.lower() for f in TrackFlag if f and bits & f) or "-"


def swap_events(pairs: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Return (joint j, joint k, first frame, stop frame) of every run of a (F, J, J) mask."""
    events = []
    for j, k in zip(*np.nonzero(pairs.any(axis=0))):
        edges = np.diff(np.concatenate([[0], pairs[:, j, k].astype(int), [0]]))
        events += [(int(j), int(k), int(a), int(b))
                   for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]
    return sorted(events, key=lambda e: e[2])


def _track_with_state(video: Path, markers, max_gap: int):
    """Return the frame detections of ``video`` and, per frame, the usual area (J,) and
    prediction (J, 2) the tracker held before it (NaN in the first frame)."""
    tracker = FrameTracker(markers, max_gap)
    detections, usual, predicted = [], [], []
    for index, frame in iter_frames(video, None):
        usual.append(tracker.motion.area.copy())
        predicted.append(tracker.motion.predict() if tracker.motion.started
                         else np.full((len(markers.joints), 2), np.nan))
        detections.append(tracker.step(frame, index))
    return detections, np.stack(usual), np.stack(predicted)


def diagnose(video: Path, max_gap: int = 10) -> list[str]:
    """Return the lines describing every swap event of ``video``."""
    markers = load_markers()
    info = read_video_info(video, None)
    detections, usual, predicted = _track_with_state(video, markers, max_gap)
    result = finish_tracks(detections, info, markers.joints, max_gap)
    order = [markers.joints.index(name) for name in JOINTS]
    raw = np.stack([d.points for d in detections])[:, order]
    areas = np.stack([d.areas for d in detections])[:, order]
    flags = np.stack([d.flags for d in detections])[:, order]
    usual, predicted = usual[:, order], predicted[:, order]
    colour = [markers.labels[markers.joint_label_index[i]].name for i in order]
    truth, seen = truth_of(video)
    points, confidence, _ = canonical(result)
    detected = (confidence >= 1.0) & np.isfinite(points).all(axis=2)
    lines = []
    for j, k, first, stop in swap_events(swapped_pairs(points, detected, truth)):
        kind = "same colour" if colour[j] == colour[k] else "different colours"
        lines.append(f"  frames {first}-{stop - 1}: {JOINTS[j]} ({colour[j]}) / {JOINTS[k]} "
                     f"({colour[k]}), {kind}")
        for f in range(max(first - 1, 0), min(stop + 1, len(truth))):
            gap = np.linalg.norm(truth[f, j] - truth[f, k])
            cells = [f"    f{f:<4} true dist {gap:6.1f}"]
            for i in (j, k):
                raw_error = np.linalg.norm(raw[f, i] - truth[f, i])
                final_error = np.linalg.norm(points[f, i] - truth[f, i])
                predicted_error = np.linalg.norm(predicted[f, i] - truth[f, i])
                cells.append(f"{JOINTS[i]:>10}: seen {seen[f, i]:4.2f} area {areas[f, i]:5.0f}"
                             f"/{usual[f, i]:4.0f} pred err {predicted_error:5.1f} raw err "
                             f"{raw_error:5.1f} final {final_error:5.1f}"
                             f" {_flag_names(int(flags[f, i]))}")
            lines.append("  ".join(cells))
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("videos", nargs="*", type=Path, help="rendered videos (default: samples)")
    parser.add_argument("--extra", action="store_true",
                        help="also the renders of benchmarks/track_accuracy.py --extra")
    parser.add_argument("--max-gap", type=int, default=10, help="the tracker's --max-gap")
    args = parser.parse_args(argv)
    videos = videos_to_check(args.videos, args.extra)
    for video in videos:
        lines = diagnose(video, args.max_gap)
        print(f"{video.name}: {sum(1 for s in lines if s.startswith('  frames'))} swap events")
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
