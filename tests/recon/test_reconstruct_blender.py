"""A reconstructed BVH stands upright in Blender 3.4 with its default import axes."""

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from recon.bvh_write import NAME_PRESETS

from .test_blender import blender_positions, by_names

pytestmark = pytest.mark.blender

MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"


def test_reconstructed_bvh_stands_upright_from_a_raised_camera(tmp_path):
    clip = MOCAP / "cmu_cgspeed_mb" / "02_01_walk.bvh"
    tracks, truth = tmp_path / "t.csv", tmp_path / "truth.json"
    assert main(["synth", str(clip), "-o", str(tracks), "--truth-out", str(truth),
                 "--elevation", "15", "--noise-px", "1", "--seed", "3"]) == 0
    data = json.loads(truth.read_text())
    first = tmp_path / "f0.json"
    first.write_text(json.dumps({"joints": data["joints"], "positions": data["positions_camera"][0]}))
    out = tmp_path / "o.bvh"
    assert main(["reconstruct", str(tracks), "-o", str(out), "--first-frame-3d", str(first),
                 "--units", "m", "--bvh-names", "monocap"]) == 0
    pos = by_names(*blender_positions(out, tmp_path, "default")["default"], NAME_PRESETS["monocap"])
    spine = pos[:, 3] - pos[:, 0]          # neck minus pelvis, Blender axes (Z up)
    tilt = np.degrees(np.arccos(spine[:, 2] / np.linalg.norm(spine, axis=1)))
    assert np.median(tilt) < 12.0
    ankles = pos[:, [13, 16], 2].min(axis=1)
    assert np.all(pos[:, 4, 2] > ankles + 1.0) and abs(np.median(ankles)) < 0.15
