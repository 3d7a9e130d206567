"""``monocap reconstruct``: 2D joint tracks to 3D motion (BVH), the MTP reconstructor."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import sys
import threading
from pathlib import Path

import numpy as np
from tqdm import tqdm

DESCRIPTION = """\
Reconstruct the 3D motion of a person from a tracks CSV (monocap track or monocap synth)
with the Motion Trend Prediction solver, and write it as BVH.

The first frame must be given one of three ways: --first-frame POSE.json (a pose file as
the GUI saves it), --first-frame-3d FILE (JSON {"joints": [...17 names...], "positions":
[[x, y, z], ...]} in camera coordinates, metres), or --auto-init (solved from the labels
for a person --height metres tall, the body proportions measured from the whole track;
the report's first_frame.proportions lists them). Without --height the body is taken as
1.75 m tall, and mode mtp+ shrinks it where the clip's jumps fall faster than gravity.

Modes: "independent" (each frame on its own, no predictors), "mtp" (the paper),
"mtp+" (ours: the paper's per-frame solve, lost frames re-seeded by a wide search, then
the whole clip refined at once with labels, bone lengths and smoothness as soft
constraints; the default because it measured better in monocap eval: lower MPJPE,
PA-MPJPE, 2D residual and jitter; see the README).
"""

MODES = ("independent", "mtp", "mtp+")
DEFAULT_MODE = "mtp+"
DEFAULT_MIN_CONFIDENCE = 0.95
"""Labels below this confidence are left out of the solve: the tracker's gap fills
(confidence in (0, 1)) are left to the reconstructor's own trend prediction. On the 15
rendered videos (true first frame) this took MPJPE from 77.9 to 66.1 mm."""


class ReconstructOptionError(ValueError):
    """Command-line options that do not go together."""


def add_parser(subparsers) -> None:
    """Register ``monocap reconstruct``."""
    p = subparsers.add_parser("reconstruct", help="2D tracks CSV to 3D motion (BVH)",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tracks", type=Path, metavar="TRACKS.csv", help="the 2D tracks")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.bvh",
                   help="the BVH file to write")
    add_first_frame_arguments(p)
    add_solver_arguments(p)
    p.add_argument("--report", type=Path, metavar="REPORT.json",
                   help="write per-frame, per-joint DF terms and residuals")
    p.set_defaults(run=run)


def add_first_frame_arguments(p) -> None:
    """Add the three mutually exclusive ways of giving the first frame."""
    first = p.add_mutually_exclusive_group()
    first.add_argument("--first-frame", type=Path, metavar="POSE.json",
                       help="pose file of frame 0 (schema: recon/mtp/init.py)")
    first.add_argument("--first-frame-3d", type=Path, metavar="FILE",
                       help="3D joint positions of frame 0, camera coordinates, metres")
    first.add_argument("--auto-init", action="store_true",
                       help="solve frame 0 from the labels (uses --height)")


def add_solver_arguments(p) -> None:
    """Add the options of the solve and of the BVH (shared with ``monocap run``)."""
    p.add_argument("--height", type=float, default=None,
                   help="body height for --auto-init, m: the skeleton's thighs and shins are "
                        "sized to it (default: 1.75, and with mode mtp+ the body is shrunk "
                        "where the clip's jumps fall faster than gravity)")
    p.add_argument("--focal-px", type=float,
                   help="focal length, px (default: 60 degree FOV); if unsure, guess long: "
                        "one told too short costs more than one told too long")
    p.add_argument("--weights", type=Path, metavar="W.toml", help="DF weights (default: shipped)")
    p.add_argument("--mode", choices=MODES, default=DEFAULT_MODE,
                   help=f"solver mode (default {DEFAULT_MODE})")
    p.add_argument("--min-confidence", type=float, default=DEFAULT_MIN_CONFIDENCE,
                   help="leave out labels below this confidence (default "
                        f"{DEFAULT_MIN_CONFIDENCE}: the tracker's gap fills, which are in (0, 1), "
                        "are left to the 3D trend prediction; 0 uses them)")
    p.add_argument("--filter-passes", type=int, default=1,
                   help="low-pass + re-solve rounds (default 1; 0 for none)")
    p.add_argument("--cutoff-hz", type=float, help="low-pass cut-off, Hz (default 5, "
                   "lowered for slow frame rates)")
    p.add_argument("--units", choices=("cm", "m"), default="cm", help="BVH length unit")
    p.add_argument("--bvh-names", default=None, metavar="PRESET",
                   help="joint names in the BVH (see monocap synth --help; default: the "
                        "writer's default preset)")
    p.add_argument("--positions-out", type=Path, metavar="POS.csv",
                   help="write 3D joint positions per frame (camera coordinates, metres)")
    prior = p.add_mutually_exclusive_group()
    prior.add_argument("--no-pose-prior", action="store_true",
                       help="choose mtp+'s limb branches without the prior of natural limb "
                            "postures (recon/mtp/pose_prior.py)")
    prior.add_argument("--pose-prior-without", metavar="CLIP",
                       help="use the pose prior fitted without the mocap clip CLIP (a BVH "
                            "file's name without .bvh): for measuring on a video rendered "
                            "from that clip (benchmarks/video_to_bvh.py)")


def first_frame_and_proportions(args: argparse.Namespace, tracks, camera, weights=None):
    """Return (FirstFrame, Proportions or None): the options' first frame, and with
    --auto-init the body proportions estimated from the whole track (the turn from the
    camera chosen by probing, :mod:`recon.auto_probe`, with a progress bar)."""
    from recon.auto_probe import chosen_probe, iter_probe_auto_init
    from recon.mtp.init import first_frame_from_3d, first_frame_from_pose_file
    if args.first_frame is not None:
        return first_frame_from_pose_file(args.first_frame), None
    if args.first_frame_3d is not None:
        return first_frame_from_3d(args.first_frame_3d, tracks.points[0], camera), None
    if args.auto_init:
        steps = iter_probe_auto_init(tracks, camera, args.height, weights=weights,
                                     min_confidence=args.min_confidence)
        with tqdm(desc="auto-init", unit="probe", file=sys.stderr) as bar:
            while True:
                try:
                    done, total = next(steps)
                except StopIteration as finished:
                    first, proportions, probes = finished.value
                    break
                bar.total = total
                bar.update(done - bar.n)
        if first.turned_deg or chosen_probe(probes) is not None:
            print(f"monocap reconstruct: {first.source.split(';')[0]}", file=sys.stderr)
        return first, proportions
    raise ReconstructOptionError("no first frame given: add --first-frame POSE.json, "
                                 "--first-frame-3d FILE or --auto-init")


def write_positions_csv(path: Path, positions: np.ndarray) -> None:
    """Write positions (F, 17, 3) as CSV frame,joint,x,y,z, atomically."""
    from recon.atomic import atomic_text
    from recon.skeleton import JOINTS
    with atomic_text(path) as out:
        out.write("# 3D joint positions in camera coordinates, metres: x right, y down, "
                  "z forward (see recon/camera.py)\n")
        out.write("frame,joint,x,y,z\n")
        for f, frame in enumerate(positions):
            for name, (x, y, z) in zip(JOINTS, frame):
                out.write(f"{f},{name},{x:.6f},{y:.6f},{z:.6f}\n")


def bvh_writer():
    """Return ``recon.bvh_write.write_bvh``; raise a clear error if it is not installed."""
    try:
        return importlib.import_module("recon.bvh_write").write_bvh
    except ModuleNotFoundError as exc:
        if exc.name != "recon.bvh_write":
            raise
        raise ReconstructOptionError("this installation has no BVH writer (recon.bvh_write); "
                                     "use --positions-out or --report meanwhile") from None


def _write_bvh(path: Path, motion, units: str, names: str | None) -> None:
    write = bvh_writer()
    if names is None:
        write(path, motion, units=units)
    else:
        write(path, motion, units=units, names=names)


def pose_prior_context(args: argparse.Namespace):
    """Return the context in which the options' pose prior is the one in use."""
    from recon.mtp import pose_prior
    if getattr(args, "no_pose_prior", False):
        return pose_prior.using_prior(None)
    name = getattr(args, "pose_prior_without", None)
    if name is None:
        return contextlib.nullcontext()
    held = pose_prior.held_out_prior(name)
    if held is None:
        _, clips = pose_prior.read_prior(pose_prior.PRIOR_PATH)
        raise ReconstructOptionError(f"--pose-prior-without {name}: the shipped pose prior "
                                     f"was not fitted to a clip of that name; its clips are "
                                     f"{', '.join(clips)}")
    return pose_prior.using_prior(held)


def run(args: argparse.Namespace) -> int:
    """Reconstruct and write the outputs (with the options' pose prior)."""
    with pose_prior_context(args):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from recon.camera import Camera
    from recon.mtp.weights import load_weights
    from recon.reconstruct import reconstruct, reconstruct_steps
    from recon.tracks import read_tracks
    from recon.atomic import write_text_atomic
    from recon.mtp.gravity import TOLD_SIZE_WARNING

    tracks = read_tracks(args.tracks)
    if args.filter_passes < 0:
        raise ReconstructOptionError(f"--filter-passes must be 0 or more, got {args.filter_passes}")
    if not 0.0 <= args.min_confidence <= 1.0:
        raise ReconstructOptionError(f"--min-confidence must lie in [0, 1], got {args.min_confidence}")
    bvh_writer()   # fail before the work, not after it
    camera = Camera.default(tracks.width, tracks.height, focal_px=args.focal_px)
    weights = load_weights(args.weights) if args.weights is not None else None
    first, proportions = first_frame_and_proportions(args, tracks, camera, weights)
    if proportions is not None:
        print(f"monocap reconstruct: auto-init {proportions.summary()}, the legs sized "
              f"to a body {proportions.height} m tall (the report's first_frame.proportions "
              "lists them)",
              file=sys.stderr)
        if args.height is None:
            print(f"monocap reconstruct: {proportions.height} m is the default height: one "
                  "camera cannot tell a body's size, and every length and the distance scale "
                  "with it; give --height for the subject's own (unless a jump's free fall "
                  "measures it, below)", file=sys.stderr)
    if first.ambiguous_limbs:
        print(f"monocap reconstruct: auto-init found these limbs ambiguous in frame 0: "
              f"{', '.join(first.ambiguous_limbs)}", file=sys.stderr)
    cancel = threading.Event()
    total = reconstruct_steps(tracks.n_frames, args.mode, args.filter_passes, weights)
    bar = tqdm(total=total, desc="reconstruct", unit="frame", file=sys.stderr)

    def progress(step: int, _total: int) -> None:
        bar.update(step + 1 - bar.n)

    try:
        result = reconstruct(tracks, first_frame=first, focal_px=camera.focal_px,
                             weights=weights, mode=args.mode, filter_passes=args.filter_passes,
                             cutoff_hz=args.cutoff_hz, min_confidence=args.min_confidence,
                             cancel=cancel, progress=progress)
    finally:
        cancel.set()
        bar.close()
    _write_bvh(args.output, result.motion, args.units, args.bvh_names)
    if proportions is not None:
        # Beside the first frame's source: which bone lengths auto-init used, and why.
        result.report["first_frame"]["proportions"] = proportions.as_dict()
        if result.size_scale != 1.0:
            print(f"monocap reconstruct: the jumps fall faster than gravity for a body "
                  f"{proportions.height} m tall: scaled by {result.size_scale:.3f}, to about "
                  f"{proportions.height * result.size_scale:.2f} m (give --height to keep a "
                  "measured height)", file=sys.stderr)
    if result.size_scale == 1.0 and result.free_fall_ratio > TOLD_SIZE_WARNING:
        print(f"monocap reconstruct: warning: in the clip's jumps the body falls at "
              f"{result.free_fall_ratio:.2f} g at the size it was given, and nothing falls "
              f"faster than g: the subject is probably about {1 / result.free_fall_ratio:.0%} "
              f"of that size (check --height or the first frame's skeleton)", file=sys.stderr)
    if args.report is not None:
        write_text_atomic(args.report, json.dumps(result.report) + "\n")
    if args.positions_out is not None:
        write_positions_csv(args.positions_out, result.positions_camera)
    summary = result.report["summary"]
    print(f"{tracks.n_frames} frames -> {args.output}; residual mean "
          f"{summary['residual_mean_px']} px, max {summary['residual_max_px']} px, "
          f"{summary['failed_frames']} failed, {summary['flagged_frames']} flagged"
          + _turned_note(result.report), file=sys.stderr)
    return 0


def _runs_note(report: dict, runs_key: str, count_key: str, what: str) -> str:
    """Return ", WHAT in N frames (a-b, ...)" for the report's runs ``runs_key``, or ""."""
    runs = report.get(runs_key) or []
    if not runs:
        return ""
    spans = ", ".join(f"{r['first']}-{r['last']}" if r["last"] > r["first"] else f"{r['first']}"
                      for r in runs)
    return f", {what} in {report['summary'][count_key]} frames ({spans})"


def _turned_note(report: dict) -> str:
    """Return ", the torso turned the other way in N frames (a-b, ...)" (by its walk and
    limbs, or its labels after a swing) and ", the trunk twisted the other way in N frames
    (...)", or ""."""
    return (_runs_note(report, "torso_turned", "torso_turned_frames",
                       "the torso turned the other way")
            + _runs_note(report, "trunk_twisted", "trunk_twisted_frames",
                         "the trunk twisted the other way"))
