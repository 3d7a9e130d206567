"""The swatch image of a marker set: one row per label, its colour, range and joints.

    python -m tracking.swatch [--markers markers.toml] [-o tracking/data/swatch.png]

Each row shows the label's display colour, the same colour in shade (60 %) and under
brighter light, a strip of every hue its range accepts, and the joints that wear it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from .markers import DEFAULT_MARKERS_PATH, MarkerSet, load_markers

ROW_PX = 44
WIDTH_PX = 760


def _hue_strip(markers: MarkerSet, row: int, width: int) -> np.ndarray:
    """Return (ROW_PX - 20, width, 3) BGR: every hue 0-179, dimmed where the label rejects it."""
    hues = np.linspace(0, 179, width).astype(np.uint8)
    accepted = markers.labels[row].hsv.hue_mask()[hues]
    hsv = np.stack([hues, np.full(width, 230, np.uint8),
                    np.where(accepted, 230, 45).astype(np.uint8)], axis=1)
    strip = cv2.cvtColor(hsv[None], cv2.COLOR_HSV2BGR)
    return np.repeat(strip, ROW_PX - 20, axis=0)


def swatch_image(markers: MarkerSet) -> np.ndarray:
    """Return the swatch (H, W, 3) uint8 BGR of ``markers``."""
    image = np.full((ROW_PX * len(markers.labels) + 30, WIDTH_PX, 3), 250, np.uint8)
    cv2.putText(image, "label   colour / shade / bright   hue range (OpenCV H 0-179)   joints",
                (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (40, 40, 40), 1, cv2.LINE_AA)
    for row, label in enumerate(markers.labels):
        top = 30 + row * ROW_PX
        cv2.putText(image, label.name, (8, top + 26), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (20, 20, 20), 1, cv2.LINE_AA)
        for k, gain in enumerate((1.0, 0.6, 1.15)):
            colour = tuple(int(min(255, c * gain)) for c in label.display_bgr)
            cv2.circle(image, (110 + 34 * k, top + 20), 14, colour, -1, cv2.LINE_AA)
        image[top + 2:top + ROW_PX - 18, 220:400] = _hue_strip(markers, row, 180)
        r = label.hsv
        text = f"H {r.h_low}-{r.h_high} S>={r.s_low} V>={r.v_low}"
        cv2.putText(image, text, (222, top + ROW_PX - 5), cv2.FONT_HERSHEY_PLAIN, 0.8,
                    (60, 60, 60), 1, cv2.LINE_AA)
        joints = ", ".join(markers.joints[j] for j in markers.joints_of(label.name))
        cv2.putText(image, joints, (410, top + 26), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (20, 20, 20), 1, cv2.LINE_AA)
    return image


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="draw the swatch image of a marker set")
    parser.add_argument("--markers", type=Path, default=DEFAULT_MARKERS_PATH)
    parser.add_argument("-o", "--output", type=Path,
                        default=DEFAULT_MARKERS_PATH.with_name("swatch.png"))
    args = parser.parse_args(argv)
    if not cv2.imwrite(str(args.output), swatch_image(load_markers(args.markers))):
        raise OSError(f"could not write {args.output}")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
