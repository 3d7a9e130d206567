"""``monocap track``: follow the colour labels of a 640x480 video; write the tracks CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from recon.skeleton import JOINTS
from recon.tracks import Tracks, write_tracks
from tracking.flags import TrackFlag
from tracking.markers import load_markers
from tracking.tracker import LabelsMissingError, TrackResult, finish_tracks, iter_track
from tracking.video import frames_to_track, read_video_info

DESCRIPTION = """\
Track the colour labels of VIDEO (640x480) and write the 2D tracks CSV (the format is in
the README and in recon/tracks.py). Each joint's label is looked for near where its
motion predicts it, and over the whole frame when it was lost; where joints share a
colour, prediction, bone lengths and one-to-one assignment tell them apart. A label that
is hidden has confidence 0 and empty x, y; gaps of up to --max-gap frames are filled and
get a confidence between 0 and 1 (lower for longer gaps); detections that jump away for a
frame or two and come back are rejected as spikes. Every label must be visible in the
first frame tracked: where the video starts before the subject stands in view with every
label showing, --start-frame skips the frames before (and --end-frame the ones after).
Make a marker set for your own labels with `monocap calibrate`."""


def add_parser(subparsers) -> None:
    """Register ``monocap track``."""
    p = subparsers.add_parser("track", help="track the colour labels of a video to 2D tracks",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", metavar="VIDEO", type=Path, help="640x480 video of the labels")
    p.add_argument("-o", "--output", required=True, metavar="TRACKS.csv", type=Path,
                   help="tracks CSV to write")
    p.add_argument("--markers", metavar="markers.toml", type=Path,
                   help="marker set (default: the shipped set, tracking/data/markers.toml)")
    p.add_argument("--max-gap", type=int, default=10, metavar="N",
                   help="fill gaps of up to N frames (10); 0 fills none")
    add_frame_range_arguments(p)
    p.set_defaults(run=run)


def add_frame_range_arguments(p) -> None:
    """Add ``--start-frame`` and ``--end-frame`` (the frames of the video to track)."""
    p.add_argument("--start-frame", type=int, default=0, metavar="N",
                   help="track from frame N (0-based; default 0): the tracks, and the BVH, "
                        "start there, and every label must show in it")
    p.add_argument("--end-frame", type=int, default=None, metavar="M",
                   help="stop before frame M (default: the video's end)")


def check_frame_range(start: int, end: int | None) -> None:
    """Raise ValueError unless ``--start-frame`` / ``--end-frame`` make a range (a start
    past the video's end is told by the video reader, which counts the frames)."""
    if start < 0:
        raise ValueError(f"--start-frame must be 0 or more, got {start}")
    if end is not None and end <= start:
        raise ValueError(f"--end-frame ({end}) must be after --start-frame ({start})")


def tracks_from_result(result: TrackResult) -> Tracks:
    """Return the tracker's result as a :class:`recon.tracks.Tracks` in canonical joint order."""
    missing = [j for j in JOINTS if j not in result.joints]
    if missing:
        raise ValueError(f"the marker set has no label for {', '.join(missing)}; a tracks "
                         "file needs all 17 joints (see tracking/data/markers.toml)")
    order = [result.joints.index(j) for j in JOINTS]
    return Tracks(result.points[:, order],
                  result.confidence[:, order], result.width, result.height, result.fps)


def summary(result: TrackResult) -> str:
    """Return a one-line account of what the tracker found, filled and rejected."""
    flags = result.flags
    cells = flags.size
    count = lambda flag: int(np.count_nonzero(flags & flag))  # noqa: E731
    missing = int(np.count_nonzero(result.confidence == 0))
    return (f"{result.n_frames} frames: {100 * count(TrackFlag.DETECTED) / cells:.1f} % of "
            f"label-frames detected, {count(TrackFlag.FILLED)} filled, {missing} missing, "
            f"{count(TrackFlag.SPIKE)} spikes rejected, {count(TrackFlag.MERGED)} merged")


def run(args: argparse.Namespace) -> int:
    """Track ``args.video`` and write ``args.output``."""
    if args.max_gap < 0:
        raise ValueError(f"--max-gap must be 0 or more, got {args.max_gap}")
    markers = load_markers(args.markers)
    info = read_video_info(args.video)
    start, end = args.start_frame, args.end_frame
    check_frame_range(start, end)
    detections = []
    frames = iter_track(args.video, markers, max_gap=args.max_gap, start=start, stop=end)
    with tqdm(frames, total=frames_to_track(info, start, end), unit="frame", desc="track",
              file=sys.stderr, disable=None) as bar:
        try:
            for _, found in bar:
                detections.append(found)
        except LabelsMissingError as error:
            raise LabelsMissingError(f"{error}. If the subject comes into view later, start "
                                     f"there: --start-frame N") from None
    result = finish_tracks(detections, info, markers.joints, args.max_gap)
    write_tracks(args.output, tracks_from_result(result), start_frame=start)
    span = ("" if start == 0 and end is None
            else f" (video frames {start} to {start + result.n_frames - 1})")
    print(f"wrote {args.output}{span}: {summary(result)}", file=sys.stderr)
    return 0
