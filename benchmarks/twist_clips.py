"""Eval on shared clips given a twist of the spine: motions that the shared mocap lacks.

    python benchmarks/twist_clips.py [--degrees 45] [--hz 0.4] [--inits true,auto]
                                     [--clips 14_14_squats,...] [--keep DIR] [--weights W]
                                     [--azimuth DEG]

The held-out checks include motions that none of the nine shared clips holds, such as
twisting the trunk from side to side. This script makes such motions from the shared
cgspeed "max" clips (`../shared/mocap/cmu_cgspeed_max/`, one skeleton, its spine
`lowerback`, `Chest`, `Chest2`): each spine joint's Y rotation (about the spine, in that
skeleton's Y-up rest pose) gets ``degrees / 3 * sin(2 pi hz t)``, eased in over the first
second, so the shoulders turn ``degrees`` either way against the hips. The twisted clips
are written to a temporary directory (or ``--keep DIR``), never into the repository, and
``monocap eval --modes mtp+`` runs on them and on the untwisted originals, printing both
tables' mean rows. A twisted clip is named ``SOURCE[twist45].bvh``, so that eval gives it
the pose prior held out from its source clip, as it gives the source.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

MAX_DIR = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu_cgspeed_max"
SPINE = ("lowerback", "Chest", "Chest2")
DEFAULT_CLIPS = ("14_14_arm_stretches", "14_14_squats", "14_14_jumping_jacks",
                 "14_14_jog_in_place")


def channel_columns(lines: list[str]) -> dict[tuple[str, str], int]:
    """Return {(joint, channel): column} of a BVH's hierarchy lines."""
    columns, column, name = {}, 0, None
    for line in lines:
        words = line.split()
        if not words:
            continue
        if words[0] in ("ROOT", "JOINT"):
            name = words[1]
        elif words[0] == "CHANNELS":
            for i, channel in enumerate(words[2:2 + int(words[1])]):
                columns[(name, channel)] = column + i
            column += int(words[1])
        elif words[0] == "MOTION":
            break
    return columns


def twisted(text: str, degrees: float, hz: float) -> str:
    """Return the BVH text with the spine twisted by ``degrees`` at ``hz`` (see above)."""
    lines = text.splitlines()
    columns = channel_columns(lines)
    missing = [j for j in SPINE if (j, "Yrotation") not in columns]
    if missing:
        raise SystemExit(f"error: the clip has no Yrotation on {missing}; pick a cgspeed "
                         f"'max' clip (joints {', '.join(SPINE)})")
    start = next(i for i, line in enumerate(lines) if line.strip() == "MOTION")
    frame_time = float(re.split(r":\s*", lines[start + 2].strip(), maxsplit=1)[1])
    out = lines[:start + 3]
    frame = 0
    for line in lines[start + 3:]:
        if not line.strip():
            continue
        values = np.array(line.split(), float)
        t = frame * frame_time
        angle = min(1.0, t) * degrees / len(SPINE) * np.sin(2 * np.pi * hz * t)
        for joint in SPINE:
            values[columns[(joint, "Yrotation")]] += angle
        out.append(" ".join(f"{v:.5f}" for v in values))
        frame += 1
    return "\n".join(out) + "\n"


def mean_rows(paths: list[Path], inits: str, weights: Path | None = None,
              azimuth: float | None = None) -> list[str]:
    """Run ``monocap eval`` on paths (in this process); return its mean table's rows."""
    from app.cli import main as monocap
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = monocap(["eval", *map(str, paths), "--modes", "mtp+", "--inits", inits]
                       + (["--weights", str(weights)] if weights else [])
                       + ([f"--azimuth={azimuth:g}"] if azimuth is not None else []))
    if code:
        raise SystemExit(f"error: monocap eval exited with {code}")
    lines = out.getvalue().splitlines()
    at = max(i for i, line in enumerate(lines) if line.startswith("mean"))
    return [line for line in lines[at + 1:] if line.startswith(("mode", "mtp+"))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--degrees", type=float, default=45.0,
                        help="the shoulders' twist either way against the hips (45)")
    parser.add_argument("--hz", type=float, default=0.4, help="twists per second (0.4)")
    parser.add_argument("--inits", default="true,auto", help="eval's --inits (true,auto)")
    parser.add_argument("--clips", default=",".join(DEFAULT_CLIPS),
                        help="cgspeed max clip names, comma-separated")
    parser.add_argument("--keep", type=Path, help="write the twisted clips here")
    parser.add_argument("--weights", type=Path, help="eval's --weights (the shipped ones)")
    parser.add_argument("--azimuth", type=float, help="eval's --azimuth, degrees (0)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        originals, made = [], []
        for name in args.clips.split(","):
            source = MAX_DIR / f"{name}.bvh"
            if not source.is_file():
                raise SystemExit(f"error: no clip {source}")
            originals.append(source)
            # "name[...]": eval scores it with the pose prior held out from its source clip
            target = folder / f"{name}[twist{args.degrees:g}].bvh"
            target.write_text(twisted(source.read_text(), args.degrees, args.hz))
            made.append(target)
        print(f"untwisted ({len(originals)} clips):")
        print("\n".join(mean_rows(originals, args.inits, args.weights, args.azimuth)))
        print(f"twisted {args.degrees:g} degrees at {args.hz:g} Hz:")
        print("\n".join(mean_rows(made, args.inits, args.weights, args.azimuth)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
