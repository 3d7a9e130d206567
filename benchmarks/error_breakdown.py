"""Where mtp+'s 3D error is: by joint, in depth or across the image, and the trunk's lean.

For each clip (issue 3's conditions, as ``monocap eval``: 20 fps, camera unseen, focal 20 %
off, 1 px noise; the true first frame unless ``--init auto``) the reconstruction is scored
joint by joint, pelvis-centred (each frame's pelvis moved onto the truth's, no rotation or
scale: what MPJPE measures):

* per joint, the mean error (mm) and the mean of its depth part (the camera's z), so that
  a joint whose error is all depth, the labels' blind direction, shows it;
* the trunk's lean: the pelvis-to-neck line's angle towards the face (the hip line
  crossed with the camera's up), degrees, 2nd to 98th percentile in the truth and in the
  reconstruction, and their mean absolute difference;
* balance: over the frames where an ankle's label stands still
  (:func:`recon.reconstruct.standing_ankles`), how far the centre of mass lies across the
  floor from the standing ankles (:func:`recon.mtp.balance.centre_of_mass`; the floor level
  with the camera's :data:`ELEVATION_DEG`), median and the share of frames past 0.15 m, in
  the truth and in the reconstruction.

    python benchmarks/error_breakdown.py [CLIP.bvh ...] [--seed 0] [--init true|auto]

What it found (the tenth session of 2026-12-24, at e27039e, seed 0, the true first frame):
35.5 of the 37.3 mm per joint is depth; chest 36, neck 38, head 48 mm, the shoulders 40-41 and
the wrists 56-63 follow the trunk; the truth leans -11 to +34 degrees over the clips, mtp+ -8
to +21, 11.8 degrees off on average on the forward jumps; the centre of mass stands as far from
the standing ankles in mtp+ as in the truth (see `docs/recon_measured.md`, "Where the error is").
"""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recon.evaluate import (EvalConditions, first_frame_for, prior_context,  # noqa: E402
                            recon_camera, scene_from_bvh)
from recon.kinematics import unit_vectors  # noqa: E402
from recon.mtp.balance import centre_of_mass  # noqa: E402
from recon.reconstruct import reconstruct, standing_ankles  # noqa: E402
from recon.skeleton import JOINT_INDEX, JOINTS  # noqa: E402
from recon.synth import synthesize  # noqa: E402

MOCAP = ROOT.parent / "shared" / "mocap"
CAMERA_UP = np.array([0.0, -1.0, 0.0])   # camera y points down
# the eval camera's elevation: recon.synth's default (monocap eval gives no other here)
ELEVATION_DEG = inspect.signature(synthesize).parameters["elevation"].default
FAR_M = 0.15


def forward_lean_deg(x: np.ndarray) -> np.ndarray:
    """Return the pelvis-to-neck lean towards the face (F,), degrees, of positions (F, 17, 3)
    in camera coordinates, against the camera's up."""
    left = x[:, JOINT_INDEX["l_hip"]] - x[:, JOINT_INDEX["r_hip"]]
    forward = unit_vectors(np.cross(left, CAMERA_UP))
    trunk = unit_vectors(x[:, JOINT_INDEX["neck"]] - x[:, JOINT_INDEX["pelvis"]])
    return np.degrees(np.arcsin(np.clip(np.sum(trunk * forward, axis=-1), -1.0, 1.0)))


def joint_errors(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return each joint's mean pelvis-centred error (17,) and its depth part's (17,), mm."""
    pelvis = JOINT_INDEX["pelvis"]
    d = (pred - pred[:, pelvis:pelvis + 1]) - (truth - truth[:, pelvis:pelvis + 1])
    return (1000 * np.nanmean(np.linalg.norm(d, axis=-1), axis=0),
            1000 * np.nanmean(np.abs(d[..., 2]), axis=0))


def balance_offsets(x: np.ndarray, still: np.ndarray) -> np.ndarray:
    """Return how far (m) the centre of mass lies across the floor from the standing ankles,
    over the frames where one stands (S,), of positions x (F, 17, 3) in camera coordinates;
    still (F, 2) the standing ankles (left, right)."""
    pitch = np.radians(ELEVATION_DEG)
    up = np.array([0.0, -np.cos(pitch), -np.sin(pitch)])
    standing = still.any(axis=1)
    weight = still[standing].astype(float)
    ankles = x[standing][:, [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]]]
    base = np.einsum("fa,fak->fk", weight, ankles) / weight.sum(axis=1, keepdims=True)
    d = centre_of_mass(x[standing]) - base
    return np.linalg.norm(d - (d @ up)[:, None] * up, axis=1)


def reconstructed(clip: Path, conditions: EvalConditions, init: str):
    """Return (prediction, truth), each (F, 17, 3) m in camera coordinates, and the standing
    ankles (F, 2) of one clip."""
    scene = scene_from_bvh(clip, conditions)
    camera = recon_camera(scene, conditions)
    first = first_frame_for(init, scene, camera, conditions.height, conditions.pose_prior)
    with prior_context(scene.name, conditions.pose_prior):
        rec = reconstruct(scene.tracks, first_frame=first, focal_px=camera.focal_px,
                          mode="mtp+")
    return (np.asarray(rec.positions_camera, dtype=float), scene.positions_truth,
            standing_ankles(scene.tracks))


def main(argv: list[str] | None = None) -> int:
    """Print the per-joint table and the lean table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("clips", nargs="*", type=Path)
    parser.add_argument("--seed", type=int, default=0, help="label noise seed (0)")
    parser.add_argument("--init", choices=("true", "auto"), default="true")
    args = parser.parse_args(argv)
    clips = args.clips or sorted(MOCAP.glob("*/*.bvh"))
    if not clips:
        parser.error(f"no clips given and none in {MOCAP}")
    conditions = EvalConditions(modes=("mtp+",), inits=(args.init,), seed=args.seed)
    short = " ".join(f"{name[:5]:>5}" for name in JOINTS)
    print(f"pelvis-centred error per joint, mm (mtp+, {args.init} first frame, seed {args.seed})")
    print(f"{'clip':<24} {'all':>5} {'depth':>5}  {short}")
    totals, depths, leans, balance = [], [], [], []
    for clip in clips:
        pred, truth, still = reconstructed(clip, conditions, args.init)
        error, depth = joint_errors(pred, truth)
        totals.append(error)
        depths.append(depth)
        print(f"{clip.stem[:24]:<24} {error.mean():5.1f} {depth.mean():5.1f}  "
              + " ".join(f"{v:5.0f}" for v in error))
        leans.append((clip.stem, forward_lean_deg(truth), forward_lean_deg(pred)))
        balance.append((clip.stem, int(still.any(axis=1).sum()), len(still),
                        balance_offsets(truth, still), balance_offsets(pred, still)))
        sys.stdout.flush()
    total, depth = np.mean(totals, axis=0), np.mean(depths, axis=0)
    print(f"{'mean':<24} {total.mean():5.1f} {depth.mean():5.1f}  "
          + " ".join(f"{v:5.0f}" for v in total))
    print(f"{'mean depth part':<24} {'':5} {'':5}  " + " ".join(f"{v:5.0f}" for v in depth))
    print()
    print("the trunk's lean towards the face, degrees (2nd to 98th percentile)")
    print(f"{'clip':<24} {'truth':>13} {'mtp+':>13} {'mean |diff|':>12}")
    for name, lean_truth, lean_pred in leans:
        t2, t98 = np.nanpercentile(lean_truth, [2, 98])
        p2, p98 = np.nanpercentile(lean_pred, [2, 98])
        diff = np.nanmean(np.abs(lean_pred - lean_truth))
        print(f"{name[:24]:<24} {t2:6.1f}..{t98:5.1f} {p2:6.1f}..{p98:5.1f} {diff:12.1f}")
    print()
    print(f"the centre of mass across the floor from the standing ankles, m (median; share of "
          f"frames past {FAR_M} m)")
    print(f"{'clip':<24} {'standing':>9} {'truth':>13} {'mtp+':>13}")
    for name, n_standing, n, off_truth, off_pred in balance:
        if not n_standing:
            print(f"{name[:24]:<24} {0:>4} / {n:<3} (no standing ankle)")
            continue
        cells = [f"{np.median(o):5.3f}; {np.mean(o > FAR_M):4.2f}" for o in (off_truth, off_pred)]
        print(f"{name[:24]:<24} {n_standing:>4} / {n:<3} {cells[0]:>13} {cells[1]:>13}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
