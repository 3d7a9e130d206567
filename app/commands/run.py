"""``monocap run``: the whole job on one video: track the labels, reconstruct, export BVH."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.commands import reconstruct, track

DESCRIPTION = """\
Turn a 640x480 video of a person wearing the colour labels into a BVH: track the labels
(as `monocap track`), then reconstruct the 3D motion (as `monocap reconstruct`) and write
it. The 2D tracks are kept beside the BVH (OUT.tracks.csv, or --tracks-out) so that the
reconstruction can be re-run or posed in the GUI without tracking again; a report of the
fit goes to OUT.report.json.

The first frame is solved from the labels (--auto-init, the default here, for a person
--height metres tall; without --height 1.75 m, shrunk by mode mtp+ where the clip's jumps
fall faster than gravity) unless a pose file (--first-frame, as the GUI saves it) or 3D positions
(--first-frame-3d) are given."""


def add_parser(subparsers) -> None:
    """Register ``monocap run``."""
    p = subparsers.add_parser("run", help="video to BVH in one go (track + reconstruct)",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", metavar="VIDEO", type=Path, help="640x480 video of the labels")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.bvh",
                   help="the BVH file to write")
    p.add_argument("--tracks-out", type=Path, metavar="TRACKS.csv",
                   help="where to keep the 2D tracks (default OUT.tracks.csv)")
    p.add_argument("--report", type=Path, metavar="REPORT.json",
                   help="fit report (default OUT.report.json)")
    p.add_argument("--markers", type=Path, metavar="markers.toml",
                   help="marker set (default: the shipped set)")
    p.add_argument("--max-gap", type=int, default=10, metavar="N",
                   help="fill tracking gaps of up to N frames (10)")
    track.add_frame_range_arguments(p)
    reconstruct.add_first_frame_arguments(p)
    reconstruct.add_solver_arguments(p)
    p.set_defaults(run=run)


def _beside(output: Path, suffix: str) -> Path:
    return output.with_name(output.stem + suffix)


def run(args: argparse.Namespace) -> int:
    """Track, then reconstruct; both steps check their inputs before any long work."""
    if not args.output.parent.is_dir():
        raise FileNotFoundError(f"cannot write {args.output}: folder {args.output.parent} "
                                "does not exist; create it first")
    tracks_path = args.tracks_out or _beside(args.output, ".tracks.csv")
    track.run(argparse.Namespace(video=args.video, output=tracks_path, markers=args.markers,
                                 max_gap=args.max_gap, start_frame=args.start_frame,
                                 end_frame=args.end_frame))
    recon_args = argparse.Namespace(**vars(args))
    recon_args.tracks = tracks_path
    recon_args.report = args.report or _beside(args.output, ".report.json")
    # Without an operator, the first frame is solved from the labels unless one is given.
    recon_args.auto_init = args.first_frame is None and args.first_frame_3d is None
    status = reconstruct.run(recon_args)
    print(f"monocap run: {args.video} -> {args.output} (tracks: {tracks_path})", file=sys.stderr)
    return status
