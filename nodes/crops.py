"""Integer crops and masks in image px: the boxes the tracker works in instead of whole frames."""

from __future__ import annotations

import math

import numpy as np


def bbox(points: np.ndarray, margin: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer box (x0, y0, x1, y1), end exclusive, around points grown by margin, clipped."""
    w, h = size
    lo, hi = points.min(0), points.max(0)
    # plain Python on the four scalars: np.clip per scalar cost more than the whole box
    x0 = min(max(math.floor(lo[0] - margin), 0), w)
    y0 = min(max(math.floor(lo[1] - margin), 0), h)
    x1 = min(max(math.ceil(hi[0] + margin) + 1, 0), w)
    y1 = min(max(math.ceil(hi[1] + margin) + 1, 0), h)
    return x0, y0, x1, y1


def raster(polys: list[np.ndarray], box: tuple[int, int, int, int]) -> np.ndarray:
    """uint8 mask (255 inside any of the polygons) over the box."""
    import cv2

    x0, y0, x1, y1 = box
    mask = np.zeros((max(y1 - y0, 1), max(x1 - x0, 1)), np.uint8)
    shift = 4
    pts = [np.round((p - [x0, y0]) * (1 << shift)).astype(np.int32) for p in polys]
    for poly in pts:  # one call per polygon: fillPoly fills a list even-odd (overlaps left empty)
        cv2.fillPoly(mask, [poly], 255, lineType=cv2.LINE_8, shift=shift)
    return mask


def inside(points: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """(N,) bool: points (image coords) falling on nonzero pixels of a mask over ``box``."""
    x0, y0, x1, y1 = box
    ix = np.floor(points[:, 0] + 0.5).astype(int) - x0
    iy = np.floor(points[:, 1] + 0.5).astype(int) - y0
    ok = (ix >= 0) & (iy >= 0) & (ix < mask.shape[1]) & (iy < mask.shape[0])
    out = np.zeros(len(points), bool)
    out[ok] = mask[iy[ok], ix[ok]] > 0
    return out
