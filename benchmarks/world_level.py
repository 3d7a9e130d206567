"""How level the floor is in the BVH's world: the standing ankles' height there, per clip.

    python benchmarks/world_level.py [CLIP.bvh ...] [--elevations 5,15]

For each shared mocap clip (issue 3's conditions, true first frame, mtp+) and camera
elevation, the reconstruction is turned into its Y-up world twice: levelled on the median
spine (pelvis to neck), and as ``reconstruct`` does it (on the floor the standing ankles keep
to, where they stand at least :data:`recon.reconstruct.FLOOR_SPAN_M` apart in depth; see
:func:`recon.reconstruct.estimate_tilt`). It prints the spread (5th to 95th percentile) of
the standing ankles' heights in each world, in metres, and the slope of those heights along
the depth, in degrees: a walker levelled on the spine climbs or sinks as they come nearer.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from recon.evaluate import EvalConditions, first_frame_for, recon_camera, scene_from_bvh
from recon.reconstruct import reconstruct, standing_ankles, world_from_camera
from recon.skeleton import JOINT_INDEX

MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"
ANKLES = [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]]


def level(positions: np.ndarray, still: np.ndarray, rotation: np.ndarray) -> tuple[float, float]:
    """Return the standing ankles' height spread (m) and slope along the depth (degrees)."""
    world = positions @ rotation.T
    height, depth = world[:, ANKLES, 1][still], world[:, ANKLES, 2][still]
    if len(height) < 10:
        return float("nan"), float("nan")
    slope = np.degrees(np.arctan(np.polyfit(depth, height, 1)[0]))
    return float(np.subtract(*np.percentile(height, [95, 5]))), float(slope)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("clips", nargs="*", type=Path, help="mocap clips (default: all shared)")
    parser.add_argument("--elevations", default="5,15", help="camera elevations, degrees")
    args = parser.parse_args(argv)
    clips = args.clips or sorted(MOCAP.glob("*/*.bvh"))
    print(f"{'clip':<34} {'elev':>4}  {'spine: spread m':>15} {'slope':>6}  "
          f"{'floor: spread m':>15} {'slope':>6}")
    for elevation in (float(e) for e in args.elevations.split(",")):
        conditions = EvalConditions(elevation=elevation)
        for clip in clips:
            scene = scene_from_bvh(clip, conditions)
            camera = recon_camera(scene, conditions)
            first = first_frame_for("true", scene, camera, conditions.height)
            rec = reconstruct(scene.tracks, first_frame=first, focal_px=camera.focal_px,
                              mode="mtp+")
            positions = np.asarray(rec.positions_camera)
            still = standing_ankles(scene.tracks)
            spine = level(positions, still, world_from_camera(positions))
            floor = level(positions, still, world_from_camera(positions, still=still))
            print(f"{scene.name:<34} {elevation:>4.0f}  {spine[0]:>15.3f} {spine[1]:>6.1f}  "
                  f"{floor[0]:>15.3f} {floor[1]:>6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
