"""Interactive costs of the operator GUI, in milliseconds: posing and stepping through frames.

    python benchmarks/gui_speed.py [VIDEO]     # default: sample_videos/kick.mp4

Runs offscreen. The video is copied to a temporary folder, tracked and reconstructed
there with the real pipeline (the first frame fitted to the labels), so nothing is
written beside the original. Prints per-call times of a joint drag, of fitting the
limbs to the labels, and of one frame step (decode, overlays, plots and the orbit
view) in the Track and Review tabs.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

ROOT = Path(__file__).resolve().parents[1]


def per_call_ms(func, repeats: int) -> float:
    """Return the mean wall time of ``func()`` in milliseconds."""
    start = time.perf_counter()
    for _ in range(repeats):
        func()
    return (time.perf_counter() - start) / repeats * 1000


def run_step(window, start, app) -> None:
    """Run one long step of the window to its end."""
    start()
    while window.workspace.runner.busy:
        app.processEvents()
        time.sleep(0.01)


def main(video: Path) -> None:
    from PySide6.QtWidgets import QApplication

    from app.gui.main_window import MainWindow
    from app.gui.posing import default_pose, drag_joint, fit_to_labels
    from recon.skeleton import JOINT_INDEX

    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as folder:
        os.environ["MONOCAP_CONFIG_DIR"] = folder
        copy = Path(folder) / video.name
        shutil.copy(video, copy)
        window = MainWindow(dialogs=False)
        window.open_path(copy)
        window.show()
        run_step(window, window.track_panel.start, app)
        tracks, camera, pose = window.workspace.tracks, window.workspace.camera, default_pose()
        print(f"video {video.name}: {tracks.n_frames} frames")
        print(f"drag an elbow (3-DOF shoulder): "
              f"{per_call_ms(lambda: drag_joint(pose, camera, JOINT_INDEX['l_elbow'], [380, 200]), 100):.1f} ms")
        print(f"drag a wrist (1-DOF elbow):     "
              f"{per_call_ms(lambda: drag_joint(pose, camera, JOINT_INDEX['l_wrist'], [400, 150]), 100):.1f} ms")
        print(f"fit limbs to labels:            "
              f"{per_call_ms(lambda: fit_to_labels(pose, camera, tracks.points[0]), 5):.0f} ms")
        started = time.perf_counter()  # Pose: the limbs fitted on entry, then the auto pose
        run_step(window, lambda: window.tabs.setCurrentIndex(2), app)
        print(f"auto pose on entering the Pose tab: {time.perf_counter() - started:.1f} s "
              f"({window.pose_panel.status.text()[:40]}...)")
        window.tabs.setCurrentIndex(3)
        run_step(window, window.reconstruct_panel.start, app)
        for tab in (1, 4):
            window.tabs.setCurrentIndex(tab)
            n = window.workspace.n_frames

            def step_all():
                for k in range(n):
                    window.workspace.set_frame(k)
                    app.processEvents()
            ms = per_call_ms(step_all, 1) / n
            print(f"one frame step, {window.tabs.tabText(tab)} tab: {ms:.1f} ms")
        window.close()


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "sample_videos" / "kick.mp4")
