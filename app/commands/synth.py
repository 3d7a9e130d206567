"""``monocap synth``: project a mocap clip to 2D tracks, with the truth beside them."""

from __future__ import annotations

import argparse
import sys
import textwrap

from recon.bvh_write import NAME_PRESETS, UNITS, write_bvh
from recon.synth import MARGIN_FRACTION, synthesize, write_truth
from recon.tracks import write_tracks

DESCRIPTION = f"""\
Synthesized input (the paper's Section 3). Reads MOTION.bvh (cgspeed CMU, Daz, Meta
fair1 or any skeleton whose joint names can be matched; else give --joint-map), skips
its leading T-pose, resamples it to --fps, retargets it to the 17 joints, fits our
skeleton to it (that fit is the truth) and films it with a pinhole camera aimed at the
subject: azimuth 0 is in front of the subject as it faces at the first frame, positive
azimuth towards its left; the default distance is the nearest at which every joint of
every frame stays {MARGIN_FRACTION:.0%} of the image size inside the 640x480 frame;
the default focal length is a 60-degree horizontal field of view (554.3 px). Writes the 2D
tracks CSV (Gaussian --noise-px, labels dropped at --drop-rate, labels outside the
image missing) and the truth JSON (joints, fps, camera, positions_camera, bone_lengths,
points_2d_clean, positions_world, fit errors, skipped frames, ...).

BVH name presets for --bvh-names:
{chr(10).join(textwrap.fill(f'{k}: {" ".join(v)}', 88, subsequent_indent='  ')
              for k, v in NAME_PRESETS.items())}"""


def add_camera_arguments(p: argparse.ArgumentParser) -> None:
    """Add --distance, --azimuth, --elevation and --focal-px as synth means them.

    The video renderer films with the same :func:`recon.synth.camera_for_clip`, so it can
    share these options.
    """
    p.add_argument("--distance", type=float, help="camera distance, m (default: fit the frame)")
    p.add_argument("--azimuth", type=float, default=0.0,
                   help="camera azimuth, degrees; 0 = in front of the subject (0)")
    p.add_argument("--elevation", type=float, default=5.0, help="camera elevation, degrees (5)")
    p.add_argument("--focal-px", type=float, help="focal length, px (default: 60 deg FOV)")


def add_parser(subparsers) -> None:
    """Register ``monocap synth``."""
    p = subparsers.add_parser("synth", help="project a mocap BVH to 2D tracks and truth",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("motion", metavar="MOTION.bvh", help="mocap clip")
    p.add_argument("-o", "--output", required=True, metavar="TRACKS.csv",
                   help="2D tracks to write")
    p.add_argument("--truth-out", required=True, metavar="TRUTH.json",
                   help="ground truth to write")
    p.add_argument("--fps", type=float, default=20.0, help="output frame rate (20)")
    add_camera_arguments(p)
    p.add_argument("--noise-px", type=float, default=0.0, help="label noise sigma, px (0)")
    p.add_argument("--drop-rate", type=float, default=0.0,
                   help="probability that a label is missing in a frame (0)")
    p.add_argument("--seed", type=int, default=0, help="seed of noise and drops (0)")
    p.add_argument("--joint-map", metavar="MAP.toml",
                   help="joint map for a skeleton not recognised automatically "
                        "(format: python -c 'import recon.retarget; help(recon.retarget)')")
    p.add_argument("--keep-tpose", action="store_true",
                   help="keep the leading T-pose frames (skipped by default)")
    p.add_argument("--bvh-out", metavar="FIT.bvh",
                   help="also write the truth, fitted onto our skeleton, as BVH")
    p.add_argument("--units", choices=tuple(UNITS), default="cm", help="BVH units (cm)")
    p.add_argument("--bvh-names", choices=tuple(NAME_PRESETS), default="conventional",
                   help="BVH joint names (conventional)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Synthesize, write the outputs and print a summary to stderr."""
    result = synthesize(args.motion, fps=args.fps, distance=args.distance,
                        azimuth=args.azimuth, elevation=args.elevation,
                        focal_px=args.focal_px, noise_px=args.noise_px,
                        drop_rate=args.drop_rate, seed=args.seed, joint_map=args.joint_map,
                        keep_tpose=args.keep_tpose)
    write_tracks(args.output, result.tracks)
    write_truth(args.truth_out, result)
    if args.bvh_out:
        write_bvh(args.bvh_out, result.motion, units=args.units, names=args.bvh_names)
    info = result.info
    spread = max(info["source_bone_length_spread"].values())
    print(f"{args.motion}: {result.tracks.n_frames} frames at {args.fps:g} fps "
          f"(skipped {info['skipped_tpose_frames']} T-pose frames); joint map "
          f"{info['joint_map']}; {info['units_note']}; fit error max "
          f"{1000 * info['fit_max_error_m']:.1f} mm, mean {1000 * info['fit_mean_error_m']:.2f} mm;"
          f" source bone-length spread {100 * spread:.2f} %; camera "
          f"{result.camera.focal_px:.1f} px at {info['camera_distance_m']:.2f} m", file=sys.stderr)
    return 0

