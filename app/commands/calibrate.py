"""``monocap calibrate``: measure the label colours of a video into a marker set TOML."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tracking.calibrate import calibrate_markers, read_points
from tracking.markers import load_markers, save_markers
from tracking.video import read_frame

DESCRIPTION = """\
Measure the colours of the labels in frame N of VIDEO and write a marker set for
`monocap track --markers`. POINTS.csv has the header joint,x,y and one row per joint: a
pixel inside that joint's label (the GUI writes it from your clicks). Around each point
the label's pixels give a hue, saturation and value range, widened to tolerate shading
and a change of light. Joints whose labels have the same colour share one label; labels
whose ranges would overlap are narrowed to meet halfway (with a warning), or refused when
they cannot be told apart. Choose a frame where every label is visible and unblurred."""


def add_parser(subparsers) -> None:
    """Register ``monocap calibrate``."""
    p = subparsers.add_parser("calibrate", help="measure label colours into a marker set",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", metavar="VIDEO", type=Path, help="640x480 video of the labels")
    p.add_argument("--frame", type=int, default=0, metavar="N",
                   help="frame to measure, counted from 0 (0)")
    p.add_argument("--points", required=True, type=Path, metavar="POINTS.csv",
                   help="a point on each joint's label: CSV joint,x,y")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="markers.toml",
                   help="marker set to write")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Calibrate and write ``args.output``."""
    if args.frame < 0:
        raise ValueError(f"--frame must be 0 or more, got {args.frame}")
    points = read_points(args.points)
    frame = read_frame(args.video, args.frame)
    markers, warnings = calibrate_markers(frame, points, load_markers().joints)
    for warning in warnings:
        print(f"monocap calibrate: warning: {warning}", file=sys.stderr)
    save_markers(args.output, markers)
    for label in markers.labels:
        r = label.hsv
        joints = ", ".join(markers.joints[j] for j in markers.joints_of(label.name))
        print(f"{label.name:9s} H {r.h_low:3d}-{r.h_high:3d}  S >= {r.s_low:3d}  "
              f"V >= {r.v_low:3d}  {joints}", file=sys.stderr)
    print(f"wrote {args.output}: {len(markers.labels)} labels for {len(markers.joints)} joints",
          file=sys.stderr)
    return 0
