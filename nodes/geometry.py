"""Exact geometry of polygons in image px: area centroid, arc-length resampling, and (shapely)
the areas of intersections and unions."""

from __future__ import annotations

import numpy as np


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (K, 2); the vertex mean if it is degenerate."""
    poly = np.asarray(poly, dtype=np.float64)
    x, y = poly[:, 0], poly[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = cross.sum() / 2
    if abs(area) < 1e-9:
        return poly.mean(0)
    cx = ((x + np.roll(x, -1)) * cross).sum() / (6 * area)
    cy = ((y + np.roll(y, -1)) * cross).sum() / (6 * area)
    return np.array([cx, cy])


def polygon_area(polygon: np.ndarray) -> float:
    """Signed shoelace area of a (K, 2) polygon, px^2 (positive = clockwise on screen, since y
    points down)."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def resample_closed(polygon: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` px of arc length around a closed polygon (K, 2) -> (M, 2), from
    its first vertex; at least 8 points (a polygon of no length: its first vertex)."""
    poly = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    ring = np.vstack([poly, poly[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ring, axis=0).T))])
    total = arc[-1]
    if total <= 0:
        return poly[:1].copy()
    count = max(8, int(round(total / max(spacing, 1e-6))))
    s = np.linspace(0.0, total, count, endpoint=False)
    return np.stack([np.interp(s, arc, ring[:, 0]), np.interp(s, arc, ring[:, 1])], axis=1)


def bbox_diagonal(polygon: np.ndarray) -> float:
    """Length (px) of the diagonal of a (K, 2) polygon's bounding box: a part's size."""
    polygon = np.asarray(polygon, float)
    return float(np.linalg.norm(polygon.max(0) - polygon.min(0)))


def _shape(polygon: np.ndarray):
    import shapely

    shape = shapely.Polygon(np.asarray(polygon, float))
    return shape if shape.is_valid else shapely.make_valid(shape)


def polygon_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two (K, 2) polygons, by exact areas (px^2): a fitted polygon
    that crosses itself counts the area it encloses (shapely's make_valid)."""
    pa, pb = _shape(a), _shape(b)
    union = pa.union(pb).area
    return float(pa.intersection(pb).area / union) if union > 0 else 0.0


def overlap_area(a: np.ndarray, b: np.ndarray) -> float:
    """Area (px^2) two (K, 2) polygons share, exact; 0 where their bounding boxes are apart."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if np.any(np.maximum(a.min(0), b.min(0)) >= np.minimum(a.max(0), b.max(0))):
        return 0.0
    return float(_shape(a).intersection(_shape(b)).area)
