"""Finding colour-label blobs in a frame: HSV threshold, 3x3 opening, components, centroids.

:meth:`LabelDetector.detect` looks at one rectangle (the tracker passes the window round
its predictions, or nothing for the whole frame; ../shared/TRACKING.md found the window
design the fastest accurate one). HSV units and the red wrap are those of
:mod:`tracking.markers`.

Centroids are sub-pixel and saturation-weighted: every pixel of a blob, grown by one pixel
so that the soft edge a lossy codec leaves counts too, weighs by its saturation above half
the lowest label threshold. Compressed chroma is stored at half resolution, and this cuts
the error of a plain binary centroid by about a third. Where labels of different colours
touch, each colour's pieces are measured apart, and the blend of two colours' edges
(which can take a third label's hue) is not taken for a label. :func:`fit_disc_centre`
places a partly hidden label from the visible part of its edge.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from .markers import MarkerSet

MIN_AREA_PX = 3
"""Smallest blob (pixels, after the opening) that counts as a label; noise is smaller."""

BLEND_SHARE = 0.5
"""A piece of a contour of several colours, smaller than this share of its largest label and
lying between two labels whose hues enclose its own, is their blended edge."""

FRINGE_SHARE = 0.15
"""In a contour of several colours, a colour covering less than this share of the largest
is the blended edge between two labels, not a label."""

PATCH_MARGIN = 3
"""Pixels kept round each contour's bounding box, to see the labels beside it."""

_KERNEL = np.ones((3, 3), np.uint8)
_NEAR_KERNEL = np.ones((2 * PATCH_MARGIN + 1, 2 * PATCH_MARGIN + 1), np.uint8)


@dataclass(frozen=True)
class Blobs:
    """Blobs of one label found in one frame.

    Attributes
    ----------
    centroids : ndarray, shape (N, 2), pixels, x right, y down (full-frame coordinates)
    areas : ndarray, shape (N,), pixels inside the thresholded blob
    outlines : tuple of N (points (M_i, 2), (dx, dy)): the boundary pixels of each blob,
        to be shifted by (dx, dy) into full-frame pixels (see :meth:`outline`); kept apart
        because only partly hidden labels need them
    """

    centroids: np.ndarray
    areas: np.ndarray
    outlines: tuple = ()

    def __len__(self) -> int:
        return len(self.areas)

    def outline(self, k: int) -> np.ndarray:
        """Return the boundary pixels (M, 2) of blob ``k``, full-frame pixels."""
        points, offset = self.outlines[k]
        return points + offset

    @staticmethod
    def empty() -> Blobs:
        """Return a Blobs holding none."""
        return Blobs(np.zeros((0, 2)), np.zeros(0), ())

    @staticmethod
    def concatenate(parts: list[Blobs]) -> Blobs:
        """Return the blobs of all ``parts`` in one Blobs."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return Blobs.empty()
        return Blobs(np.concatenate([p.centroids for p in parts]),
                     np.concatenate([p.areas for p in parts]),
                     tuple(o for p in parts for o in p.outlines))


def fit_disc_centre(outline: np.ndarray, radius: float, prior: np.ndarray,
                    tolerance: float = 0.75) -> np.ndarray:
    """Return the centre (2,) of a disc of known ``radius`` of which ``outline`` is what shows.

    A label partly hidden (by the body or by another label) keeps a piece of its round
    edge: those boundary pixels lie ``radius`` from the true centre, the edge of what hides
    it lies closer. Centres within ``radius`` of the visible part are tried on a 1 or 2 px
    grid (small or large labels), then on a grid four times finer around the best; the one with the most boundary pixels on
    the circle (and none far outside it) wins, ties going to the one nearest ``prior``
    (the prediction). The winner is refined by least squares on its circle's pixels.

    Parameters
    ----------
    outline : ndarray, shape (M, 2), boundary pixel centres, pixels
    radius : float, the disc's radius measured at boundary pixel centres, pixels
    prior : ndarray, shape (2,), where the centre is expected, pixels
    """
    points = np.asarray(outline, float)
    if len(points) > 48:  # a few dozen edge pixels place a circle as well as all of them
        points = points[np.linspace(0, len(points) - 1, 48).astype(int)]
    px, py = points[:, 0], points[:, 1]
    middle = points.mean(axis=0)

    def best_of(grid: np.ndarray) -> np.ndarray:
        dx, dy = px[None, :] - grid[:, :1], py[None, :] - grid[:, 1:]
        dist = np.sqrt(dx * dx + dy * dy)
        outside = (dist > radius + tolerance).sum(axis=1)
        on_circle = (np.abs(dist - radius) <= tolerance).sum(axis=1)
        prior_distance = np.hypot(grid[:, 0] - prior[0], grid[:, 1] - prior[1])
        return grid[np.argmax(on_circle - 3 * outside - 0.01 * prior_distance)]

    centre = best_of(middle + _grid(int(np.ceil(radius)), 1.0))  # coarse, then fine
    centre = best_of(centre + _grid(4, 0.25))
    inliers = points[np.abs(np.linalg.norm(points - centre, axis=1) - radius) <= tolerance]
    for _ in range(2):  # Gauss-Newton on the fixed-radius circle
        if len(inliers) < 3:
            break
        offsets = inliers - centre
        lengths = np.maximum(np.hypot(offsets[:, 0], offsets[:, 1]), 1e-6)
        jacobian = -offsets / lengths[:, None]
        normal = jacobian.T @ jacobian
        if abs(np.linalg.det(normal)) < 1e-9:  # the visible edge is too short to steer
            break
        centre = centre + np.linalg.solve(normal, -jacobian.T @ (lengths - radius))
    return centre


@functools.lru_cache(maxsize=64)
def _grid(half_steps: int, step: float) -> np.ndarray:
    """Return the (K, 2) offsets of a square grid of ``2 * half_steps + 1`` points a side."""
    ticks = np.arange(-half_steps, half_steps + 1) * step
    grid = np.stack(np.meshgrid(ticks, ticks), axis=-1).reshape(-1, 2)
    grid.setflags(write=False)
    return grid


class LabelDetector:
    """Thresholds and blob extraction for all labels of one marker set at once.

    One S/V ``inRange`` (the loosest S and V bounds of all labels) and a hue lookup table
    give a label image; a 3x3 opening removes noise; each contour of the opened mask is
    then measured on its own small patch, per label where differently coloured labels
    touch, with the label's own S and V bounds.
    """

    def __init__(self, markers: MarkerSet, min_area: int = MIN_AREA_PX):
        if len(markers.labels) > 254:
            raise ValueError(f"at most 254 labels are supported, got {len(markers.labels)}")
        self.markers = markers
        self.min_area = min_area
        ranges = [label.hsv for label in markers.labels]
        self._lut = np.zeros(256, np.uint8)
        for k, hsv in reversed(list(enumerate(ranges))):  # the first label wins an overlap
            self._lut[:180][hsv.hue_mask()] = k + 1
        self._sv_low = np.array([0, min(r.s_low for r in ranges), min(r.v_low for r in ranges)],
                                np.uint8)
        self._sv_high = np.array([255, max(r.s_high for r in ranges),
                                  max(r.v_high for r in ranges)], np.uint8)
        self._own_bounds = [None if (r.s_low, r.v_low, r.s_high, r.v_high) ==
                            (self._sv_low[1], self._sv_low[2], self._sv_high[1], self._sv_high[2])
                            else (np.array([0, r.s_low, r.v_low], np.uint8),
                                  np.array([255, r.s_high, r.v_high], np.uint8))
                            for r in ranges]
        # Saturation below half the lowest threshold is background: it weighs nothing.
        self._rim_floor = min(r.s_low for r in ranges) // 2
        self._hue_centres = [((r.h_low + ((r.h_high - r.h_low) % 180) / 2) % 180)
                             for r in ranges]

    def label_image(self, hsv: np.ndarray) -> np.ndarray:
        """Return (H, W) uint8: 1 + the label index whose range holds each pixel, 0 for none."""
        ids = cv2.LUT(cv2.extractChannel(hsv, 0), self._lut)
        return cv2.bitwise_and(ids, cv2.inRange(hsv, self._sv_low, self._sv_high))

    def detect(self, frame: np.ndarray,
               rect: tuple[int, int, int, int] | None = None) -> tuple[list[Blobs], list[np.ndarray]]:
        """Return, per label, the blobs inside ``rect`` and which of them touch its border.

        Parameters
        ----------
        frame : ndarray, shape (H, W, 3), uint8 BGR
        rect : (x0, y0, x1, y1) pixels, x1/y1 exclusive; None for the whole frame

        Returns
        -------
        blobs : list of Blobs, one per label, full-frame coordinates
        at_border : list of ndarray (N,) bool, one per label: the blob touches a side of
            ``rect`` that is not the image border, so its centroid may be biased
        """
        height, width = frame.shape[:2]
        x0, y0, x1, y1 = rect if rect is not None else (0, 0, width, height)
        hsv = cv2.cvtColor(frame[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
        ids = self.label_image(hsv)
        opened = cv2.morphologyEx(cv2.compare(ids, 0, cv2.CMP_GT), cv2.MORPH_OPEN, _KERNEL)
        contours, _ = cv2.findContours(opened, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        weights = cv2.subtract(cv2.extractChannel(hsv, 1), self._rim_floor)
        found: list[list[tuple[float, float, float, bool]]] = [[] for _ in self.markers.labels]
        inner = (x0 > 0, y0 > 0, x1 < width, y1 < height)
        rw, rh = x1 - x0, y1 - y0
        for contour in contours:
            if len(contour) < 4:  # a speck of a pixel or two: noise, not a label
                continue
            bx, by, bw, bh = cv2.boundingRect(contour)
            if bw * bh < self.min_area:
                continue
            at_border = ((inner[0] and bx == 0) or (inner[1] and by == 0)
                         or (inner[2] and bx + bw >= rw) or (inner[3] and by + bh >= rh))
            sx0, sy0 = max(bx - PATCH_MARGIN, 0), max(by - PATCH_MARGIN, 0)
            sx1, sy1 = min(bx + bw + PATCH_MARGIN, rw), min(by + bh + PATCH_MARGIN, rh)
            patch = (contour, sx0, sy0, hsv[sy0:sy1, sx0:sx1], ids[sy0:sy1, sx0:sx1],
                     weights[sy0:sy1, sx0:sx1])
            for label, cx, cy, area, outline in self._measure(patch):
                found[label].append((cx + sx0 + x0, cy + sy0 + y0, area, at_border,
                                     (outline, (x0, y0))))
        blobs = [Blobs(np.array([b[:2] for b in f], float).reshape(-1, 2),
                       np.array([b[2] for b in f], float), tuple(b[4] for b in f))
                 for f in found]
        return blobs, [np.array([b[3] for b in f], bool) for f in found]

    def _measure(self, patch: tuple):
        """Yield (label, x, y, area, outline (M, 2)) in patch pixels per label in one contour.

        ``patch`` is (contour, x0, y0, hsv, ids, weights): the contour in window pixels,
        the patch's corner in the window, and the window's arrays cut to the patch.
        """
        contour, x0, y0, hsv, ids, weights = patch
        filled = np.zeros(ids.shape, np.uint8)
        cv2.drawContours(filled, [contour], -1, 255, -1, offset=(-x0, -y0))
        low, high = cv2.minMaxLoc(ids, filled)[:2]
        if low == high and self._own_bounds[int(low) - 1] is None:
            area = cv2.countNonZero(filled)
            if area >= self.min_area:
                # Grow the blob by one pixel so that the soft rim a codec leaves counts
                # too, by its saturation.
                grown = cv2.dilate(filled, _KERNEL)
                yield (int(low) - 1, *_weighted_centroid(weights, grown), float(area),
                       contour.reshape(-1, 2))
            return
        measured = [m for value in range(int(low), int(high) + 1)
                    for m in self._measure_label(hsv, ids, weights, filled, value)]
        # Where two colours meet, the blend of their edges can take a third hue: a piece
        # far smaller than the largest label of the contour, or one lying between two
        # labels whose hues enclose its own, is such a fringe, not a label.
        largest = max((m[3] for m in measured), default=0.0)
        for label, x, y, area, outline, touching in measured:
            small = area < BLEND_SHARE * largest
            if area >= FRINGE_SHARE * largest and not (small and self._is_blend(label, touching)):
                yield label, x, y, area, outline + (x0, y0)

    def _is_blend(self, label: int, touching: set[int]) -> bool:
        """True when ``label``'s hue lies between the hues of two labels it touches."""
        hue = self._hue_centres[label]
        others = sorted(touching - {label})
        for i, a in enumerate(others):
            for b in others[i + 1:]:
                ha, hb = self._hue_centres[a], self._hue_centres[b]
                span = (hb - ha) % 180
                if span > 90:  # the short way round goes from b to a
                    ha, span = hb, 180 - span
                if 0 < (hue - ha) % 180 < span:
                    return True
        return False

    def _measure_label(self, hsv: np.ndarray, ids: np.ndarray, weights: np.ndarray,
                       filled: np.ndarray, value: int):
        """Yield (label, x, y, area, outline, touching labels) for each piece of label
        ``value - 1`` in a contour of several colours (patch pixels)."""
        label = value - 1
        own = cv2.compare(ids, value, cv2.CMP_EQ)
        mask = cv2.bitwise_and(own, filled)
        bounds = self._own_bounds[label]
        if bounds is not None:
            mask = cv2.bitwise_and(mask, cv2.inRange(hsv, *bounds))
        # The rim grows into background only, never into a touching label of another colour.
        rim_ok = cv2.bitwise_or(own, cv2.compare(ids, 0, cv2.CMP_EQ))
        pieces, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        for piece in pieces:
            region = cv2.drawContours(np.zeros_like(mask), [piece], -1, 255, -1)
            region = cv2.bitwise_and(region, mask)
            area = cv2.countNonZero(region)
            if area < self.min_area:
                continue
            ring = cv2.dilate(region, _KERNEL)
            # Neighbours within a few pixels in the label image: the opening may have cut
            # the link to a neighbouring label (then in another contour), and a blend's
            # hue passes through unlabelled shades on its way.
            near = cv2.dilate(region, _NEAR_KERNEL) > 0
            touching = {int(v) - 1 for v in np.unique(ids[near]) if v}
            grown = cv2.bitwise_and(ring, rim_ok)
            yield (label, *_weighted_centroid(weights, grown), float(area),
                   piece.reshape(-1, 2), touching)


def _weighted_centroid(weights: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """Return the (x, y) centroid (patch pixels) of ``weights`` (uint8) inside ``mask``."""
    m = cv2.moments(cv2.bitwise_and(weights, weights, mask=mask))
    if m["m00"] <= 0:
        ys, xs = np.nonzero(mask)
        return float(xs.mean()), float(ys.mean())
    return m["m10"] / m["m00"], m["m01"] / m["m00"]


def window_around(center: np.ndarray, half: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Return the rect (x0, y0, x1, y1) of half-size ``half`` px around ``center``, clipped."""
    width, height = size
    cx, cy = float(center[0]), float(center[1])
    x0, y0 = max(0, int(cx - half)), max(0, int(cy - half))
    x1, y1 = min(width, int(cx + half) + 1), min(height, int(cy + half) + 1)
    return (x0, y0, max(x0, x1), max(y0, y1))
