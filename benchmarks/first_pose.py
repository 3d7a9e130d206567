"""The GUI's first pose: reconstructed from the limbs fitted to the labels or from the auto pose.

The Pose tab, opened on tracks with no pose yet, fits the limbs of a T-pose to frame 0's
labels at once and then runs the auto pose (``--auto-init``) itself
(:meth:`app.gui.views.pose_panel.PosePanel.ensure_pose`). This prints, per sample video
(its committed ``*_tracks.csv`` and ``*_truth.json``), what mode mtp+ makes of each of the
two as the GUI passes them (a guessed height; the fitted limbs as an operator's pose, held,
the auto pose as solved, as `monocap run` reconstructs auto-init's): the 2D residual (mean
and max over the seen labels, px), MPJPE (mm) and the flip rate.

    python benchmarks/first_pose.py [NAME ...]     # default: every sample video

Measured (the seventh session of 2026-12-25): the fitted limbs 127-144 mm and 2.1-4.0 px
mean residual, the auto pose 43.3-51.2 mm and 0.5-0.7 px (held as an operator's pose, as
the GUI passed it before: 33.0-56.1 mm; the tenth session of 2026-12-24: 133-140 and 62-89).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.commands.reconstruct import DEFAULT_MIN_CONFIDENCE  # noqa: E402
from app.gui.pipeline import camera_for, pose_from_first_frame  # noqa: E402
from app.gui.posing import default_pose, fit_to_labels  # noqa: E402
from recon.auto_probe import probe_auto_init  # noqa: E402
from recon.metrics import summarize  # noqa: E402
from recon.mtp.init import FirstFrame  # noqa: E402
from recon.reconstruct import reconstruct  # noqa: E402
from recon.tracks import read_tracks  # noqa: E402

SAMPLES = ROOT / "sample_videos"
HEIGHT = 1.75   # the Pose tab's default body height


def scores(tracks, camera, pose, truth: np.ndarray, solved: bool = False) -> str:
    """Return one cell: residual mean / max px, MPJPE mm, flips %, of ``pose`` as frame 0
    (``solved``: the auto pose as solved, as the GUI passes it)."""
    first = FirstFrame(pose.skeleton, pose.root_position, pose.rotvecs(),
                       source="pose set in the GUI", height_guessed=True,
                       solved_from_labels=solved)
    rec = reconstruct(tracks, first_frame=first, focal_px=camera.focal_px, mode="mtp+",
                      min_confidence=DEFAULT_MIN_CONFIDENCE)
    metrics = summarize(np.asarray(rec.positions_camera), truth, tracks.fps)
    summary = rec.report["summary"]            # what `monocap reconstruct` prints
    return (f"{summary['residual_mean_px']:5.2f} / {summary['residual_max_px']:5.1f} px "
            f"{metrics['mpjpe_mm']:6.1f} mm {100 * metrics['flip_rate']:5.1f} %")


def main(argv: list[str] | None = None) -> int:
    """Print a row per sample video."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="sample video names (kick, squat, ...)")
    args = parser.parse_args(argv)
    names = args.names or sorted(p.name[:-len("_tracks.csv")] for p in SAMPLES.glob("*_tracks.csv"))
    print(f"{'video':<8} {'fitted limbs':>34} {'auto pose':>34}")
    for name in names:
        tracks = read_tracks(SAMPLES / f"{name}_tracks.csv")
        truth = json.loads((SAMPLES / f"{name}_truth.json").read_text(encoding="utf-8"))
        positions = np.asarray(truth["positions_camera"], dtype=float)
        camera = camera_for(tracks.width, tracks.height, None)
        fitted = fit_to_labels(default_pose(HEIGHT), camera, tracks.points[0])
        auto = pose_from_first_frame(probe_auto_init(tracks, camera, HEIGHT,
                                                     min_confidence=DEFAULT_MIN_CONFIDENCE)[0])
        print(f"{name:<8} {scores(tracks, camera, fitted, positions):>34} "
              f"{scores(tracks, camera, auto, positions, solved=True):>34}")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
