"""Finding colour-label blobs in a frame: HSV threshold, 3x3 opening, components, centroids.

:meth:`LabelDetector.detect_all` looks for blobs that reach into a few rectangles (the
tracker passes a window round each predicted joint, or nothing for the whole frame;
../shared/TRACKING.md found the window design the fastest accurate one) and measures each
blob whole, wherever it extends. HSV units and the red wrap are those of
:mod:`tracking.markers`; the pixel loops are the numba kernels of :mod:`tracking.blob_kernels`.

A pixel belongs to a label when its hue is in the label's range and its S and V within the
label's bounds. Centroids are sub-pixel and saturation-weighted: every pixel of a blob
(holes filled), grown by one pixel so that the soft edge a lossy codec leaves counts too,
weighs by its saturation above half the lowest label threshold. Compressed chroma is stored
at half resolution, and this cuts the error of a plain binary centroid by about a third.
Where labels of different colours touch, each colour's pieces are measured apart, and the
blend of two colours' edges (which can take a third label's hue) is not taken for a label.
:func:`fit_disc_centre` places a partly hidden label from the visible part of its edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import blob_kernels as kernels
from .blob_measure import mask_roundness
from .disc_fit import fit_disc_centre  # noqa: F401  (part of this module's interface)
from .markers import MarkerSet
from .mixed_kernels import split_mixed

MIN_AREA_PX = 3
"""Smallest blob (pixels, after the opening) that counts as a label; noise is smaller."""

BLEND_SHARE = 0.5
"""A piece of a blob of several colours, smaller than this share of its largest label and
lying between two labels whose hues enclose its own, is their blended edge."""

FRINGE_SHARE = 0.15
"""In a blob of several colours, a colour covering less than this share of the largest
is the blended edge between two labels, not a label."""

PATCH_MARGIN = 3
"""Pixels kept round a blob of several colours, to see the labels beside it."""



@dataclass(frozen=True)
class Blobs:
    """Label blobs found in one frame.

    Attributes
    ----------
    centroids : ndarray, shape (N, 2), pixels, x right, y down (full-frame coordinates)
    areas : ndarray, shape (N,), pixels inside the blob (holes filled)
    labels : ndarray, shape (N,), int, the label index of each blob
    boxes : ndarray, shape (N, 5), int: x0, y0, width, height of each blob's filled mask
        and its offset in ``masks``; only partly hidden labels need the masks (for
        their outline, :meth:`outline`)
    masks : ndarray, shape (M,), uint8, the masks (255 inside), each row-major
    """

    centroids: np.ndarray
    areas: np.ndarray
    labels: np.ndarray
    boxes: np.ndarray
    masks: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.areas)
        if (self.centroids.shape != (n, 2) or self.labels.shape != (n,)
                or self.boxes.shape != (n, 5)):
            raise ValueError(f"inconsistent blob arrays: centroids {self.centroids.shape}, "
                             f"areas {self.areas.shape}, labels {self.labels.shape}, "
                             f"boxes {self.boxes.shape}")

    def __len__(self) -> int:
        return len(self.areas)

    def mask(self, k: int) -> tuple[np.ndarray, tuple[int, int]]:
        """Return blob ``k``'s filled mask (h, w) uint8 and its top-left pixel (x0, y0)."""
        x0, y0, w, h, offset = self.boxes[k].tolist()
        return self.masks[offset:offset + w * h].reshape(h, w), (x0, y0)

    def roundness(self, k: int) -> float:
        """Return the ratio (0-1) of the smaller to the larger variance of blob ``k``'s
        pixels: about 1 for a whole disc, 0.5 for a disc cut to three quarters, 0.28
        for a half disc."""
        return mask_roundness(self.mask(k)[0])

    def outline(self, k: int) -> np.ndarray:
        """Return the boundary pixels (M, 2) of blob ``k``, full-frame pixels, in contour order."""
        mask, origin = self.mask(k)
        contours, _ = cv2.findContours(np.ascontiguousarray(mask), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
        if not contours:
            return np.zeros((0, 2), int)
        return np.concatenate([c.reshape(-1, 2) for c in contours]) + origin

    def of_label(self, label: int) -> Blobs:
        """Return the blobs of one label."""
        return self.subset(np.flatnonzero(self.labels == label))

    def subset(self, rows: np.ndarray) -> Blobs:
        """Return the blobs ``rows`` (indices), in that order."""
        return Blobs(self.centroids[rows], self.areas[rows], self.labels[rows],
                     self.boxes[rows], self.masks)

    @staticmethod
    def empty() -> Blobs:
        """Return a Blobs holding none."""
        return Blobs(np.zeros((0, 2)), np.zeros(0), np.zeros(0, int), np.zeros((0, 5), int),
                     np.zeros(0, np.uint8))

    @staticmethod
    def concatenate(parts: list[Blobs]) -> Blobs:
        """Return the blobs of all ``parts`` in one Blobs."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return Blobs.empty()
        if len(parts) == 1:
            return parts[0]
        boxes, offset = [], 0
        for p in parts:
            shifted = p.boxes.copy()
            shifted[:, 4] += offset
            boxes.append(shifted)
            offset += len(p.masks)
        return Blobs(np.concatenate([p.centroids for p in parts]),
                     np.concatenate([p.areas for p in parts]),
                     np.concatenate([p.labels for p in parts]), np.concatenate(boxes),
                     np.concatenate([p.masks for p in parts]))


class LabelDetector:
    """Thresholds and blob extraction for all labels of one marker set at once.

    Holds frame-sized scratch arrays between calls (so it serves one thread). A blob of
    one colour is measured by the kernel; one where differently coloured labels touch is
    measured per label on a small patch round it (:func:`tracking.mixed_kernels.split_mixed`).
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
        loosest = [min(r.s_low for r in ranges), 255, min(r.v_low for r in ranges), 255]
        self._bounds = np.array([loosest] + [[r.s_low, r.s_high, r.v_low, r.v_high]
                                             for r in ranges], np.int64)
        self._s_table, self._h_table = kernels.hsv_division_tables()
        # Saturation below half the lowest threshold is background: it weighs nothing.
        self._rim_floor = min(r.s_low for r in ranges) // 2
        self._hue_centres = np.array([((r.h_low + ((r.h_high - r.h_low) % 180) / 2) % 180)
                                      for r in ranges])
        self._scratch_shape = None
        self._grow_outputs(256)

    def hsv(self, bgr: np.ndarray) -> np.ndarray:
        """Return the (H, W, 3) uint8 OpenCV HSV of a BGR image (what ``cv2.cvtColor`` gives)."""
        return kernels.bgr_to_hsv(np.ascontiguousarray(bgr), self._s_table, self._h_table)

    def label_image(self, hsv: np.ndarray) -> np.ndarray:
        """Return (H, W) uint8: 1 + the label index whose range holds each HSV pixel, 0 for none."""
        ids = self._lut[hsv[..., 0]]
        s, v = hsv[..., 1].astype(int), hsv[..., 2].astype(int)
        b = self._bounds[ids]
        inside = (s >= b[..., 0]) & (s <= b[..., 1]) & (v >= b[..., 2]) & (v <= b[..., 3])
        return np.where(inside, ids, 0).astype(np.uint8)

    def detect(self, frame: np.ndarray,
               rects: tuple[int, int, int, int] | np.ndarray | None = None) -> list[Blobs]:
        """Return per label the blobs that reach into ``rects`` (see :meth:`detect_all`)."""
        found = self.detect_all(frame, rects)
        return [found.of_label(k) for k in range(len(self.markers.labels))]

    def detect_all(self, frame: np.ndarray,
                   rects: tuple[int, int, int, int] | np.ndarray | None = None,
                   clipped: bool = False) -> Blobs:
        """Return the blobs of all labels that reach into ``rects``, each measured whole.

        Parameters
        ----------
        frame : ndarray, shape (H, W, 3), uint8 BGR
        rects : (x0, y0, x1, y1) pixels, x1/y1 exclusive, or an array (R, 4) of them;
            None for the whole frame. A blob is found when a 3x3 block of it lies
            inside (after the opening every blob holds one).
        clipped : ``rects`` is already an int64 array (R, 4) inside the frame, as
            :func:`tracking.motion_kernels.search_rects` gives (no checks, per frame)
        """
        frame = _checked_frame(frame)
        height, width = frame.shape[:2]
        if rects is None:
            rects = np.array([[0, 0, width, height]], np.int64)
        if not clipped:
            rects = np.asarray(rects, np.int64).reshape(-1, 4)
            rects = np.clip(rects, 0, [width, height, width, height])
        return self._blobs_of(frame, rects)

    def _blobs_of(self, frame: np.ndarray, rects: np.ndarray, again: bool = False) -> Blobs:
        labels, stats, boxes, masks = self._run_kernel(frame, rects, again)
        if not (labels < 0).any():  # contiguous centroids: one compiled signature downstream
            return Blobs(np.ascontiguousarray(stats[:, :2]), stats[:, 2].copy(), labels, boxes,
                         masks)
        return Blobs(*split_mixed(frame, labels, stats, boxes, masks, PATCH_MARGIN, self._lut,
                                  self._bounds, self._s_table, self._h_table, self._rim_floor,
                                  self.min_area, self._hue_centres, FRINGE_SHARE, BLEND_SHARE))

    def detect_rest(self, frame: np.ndarray, found: Blobs) -> Blobs:
        """Return ``found`` and the blobs of the rest of the frame: what :meth:`detect_all`
        of the whole frame gives, if ``found`` is what the last call gave for this frame.

        The blobs already found are not measured again (the full-frame search for a lost
        label only has to look where the windows did not).
        """
        frame = _checked_frame(frame)
        height, width = frame.shape[:2]
        rest = self._blobs_of(frame, np.array([[0, 0, width, height]], np.int64), again=True)
        return Blobs.concatenate([found, rest])

    def _run_kernel(self, frame: np.ndarray, rects: np.ndarray, again: bool = False):
        """Return (labels (N,), stats (N, 3), boxes (N, 5), masks) from :func:`find_blobs`.

        The output arrays are kept between calls (fresh ones would page-fault on every
        frame); what a call found is copied out of them. ``again``: the same frame as the
        last call, whose blobs are not to be found again.
        """
        self._ensure_scratch(frame.shape[:2], again)
        while True:
            if not again:
                self._stamp += 1
            labels, stats, boxes, masks = self._outputs
            n, used, status = kernels.find_blobs(
                frame, rects, self._lut, self._bounds, self._s_table, self._h_table,
                self._rim_floor, self.min_area, self._state, self._stamp, self._queue,
                self._stack,
                labels, stats, boxes, masks)
            if status == kernels.STATUS_OK:
                return labels[:n].copy(), stats[:n].copy(), boxes[:n].copy(), masks[:used].copy()
            self._grow_outputs(4 * len(labels))  # a frame full of colour

    def _grow_outputs(self, capacity: int) -> None:
        self._outputs = (np.empty(capacity, np.int64), np.empty((capacity, 3)),
                         np.empty((capacity, 5), np.int64), np.empty(capacity * 512, np.uint8))

    def _ensure_scratch(self, shape: tuple[int, int], again: bool = False) -> None:
        # Never cleared between a search and its continuation on the same frame (``again``),
        # which goes on with that search's stamp.
        if self._scratch_shape != shape or (self._stamp >= kernels.MAX_STAMP and not again):
            self._state = np.zeros(shape, np.int32)
            self._queue = np.empty((shape[0] * shape[1], 2), np.int32)
            self._stack = np.empty((shape[0] * shape[1], 2), np.int32)
            self._scratch_shape = shape
            self._stamp = 0


def _checked_frame(frame: np.ndarray) -> np.ndarray:
    """Return ``frame`` as a C-contiguous (H, W, 3) uint8 array, or raise ValueError."""
    frame = np.ascontiguousarray(frame)
    if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"a frame must be an (H, W, 3) uint8 BGR image, as OpenCV decodes "
                         f"it; got shape {frame.shape}, dtype {frame.dtype}")
    return frame


def window_around(center: np.ndarray, half: float,
                  size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Return the rect (x0, y0, x1, y1) of half-size ``half`` px around ``center``, clipped."""
    width, height = size
    cx, cy = float(center[0]), float(center[1])
    x0, y0 = max(0, int(cx - half)), max(0, int(cy - half))
    x1, y1 = min(width, int(cx + half) + 1), min(height, int(cy + half) + 1)
    return (x0, y0, max(x0, x1), max(y0, y1))
