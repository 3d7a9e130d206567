"""Blender 3.4's own BVH importer reads our files as we mean them (issue 2, "Done when").

Each test starts Blender once, headless, with tests/blender_scripts/bvh_positions.py,
which imports the file and reads every pose bone's head in world space per frame.
"""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from recon.bvh_write import NAME_PRESETS, write_bvh

from .test_bvh_write import generated_motion

pytestmark = pytest.mark.blender

SCRIPT = Path(__file__).resolve().parents[1] / "blender_scripts" / "bvh_positions.py"
MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"


def blender_positions(bvh_path: Path, tmp_path: Path, *modes: str) -> dict:
    """Return {mode: positions (F, 17, 3) in the file's units, bone names} from Blender."""
    blender = shutil.which("blender")
    assert blender, "the blender executable is not on PATH (CI installs it)"
    out = tmp_path / "blender.json"
    run = subprocess.run([blender, "-b", "--factory-startup", "--python", str(SCRIPT), "--",
                          str(bvh_path), str(out), *modes],
                         capture_output=True, text=True, timeout=300)
    assert out.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    data = json.loads(out.read_text())
    return {mode: (np.array(d["positions"]), d["names"]) for mode, d in data.items()}


def by_names(positions, names, wanted):
    return positions[:, [names.index(n) for n in wanted]]


def test_blender_reads_our_fk_with_raw_and_default_axes(tmp_path):
    motion = generated_motion(n_frames=40, seed=4)
    path = tmp_path / "generated.bvh"
    write_bvh(path, motion, units="m", names="monocap")
    result = blender_positions(path, tmp_path, "raw", "default")
    truth = motion.positions()
    raw = by_names(*result["raw"], NAME_PRESETS["monocap"])
    assert raw.shape == truth.shape
    assert np.abs(raw - truth).max() < 1e-4
    default = by_names(*result["default"], NAME_PRESETS["monocap"])
    # Default axes (-Z forward, Y up): the file's (x, y, z) is Blender's (x, -z, y).
    assert np.abs(default - truth[..., [0, 2, 1]] * [1, -1, 1]).max() < 1e-4


def test_synth_bvh_out_lands_on_the_truth_and_stands_upright(tmp_path):
    clip = MOCAP / "cmu_cgspeed_max" / "14_14_jumping_jacks.bvh"
    bvh_path, truth_path = tmp_path / "fit.bvh", tmp_path / "truth.json"
    assert main(["synth", str(clip), "-o", str(tmp_path / "t.csv"), "--truth-out",
                 str(truth_path), "--bvh-out", str(bvh_path)]) == 0
    result = blender_positions(bvh_path, tmp_path, "raw", "default")
    world = by_names(*result["raw"], NAME_PRESETS["conventional"]) / 100.0   # cm
    truth = json.loads(truth_path.read_text())
    m = np.array(truth["camera"]["camera_from_world"])
    camera = world @ m[:3, :3].T + m[:3, 3]
    assert camera.shape == np.shape(truth["positions_camera"])
    assert np.abs(camera - np.array(truth["positions_camera"])).max() < 0.02
    assert np.abs(world - np.array(truth["positions_world"])).max() < 0.02
    # With Blender's default axes the mocap stands upright along Blender's Z.
    upright = by_names(*result["default"], NAME_PRESETS["conventional"])
    assert np.all(upright[:, 4, 2] > upright[:, 0, 2] + 30.0)     # head 30 cm over the pelvis
