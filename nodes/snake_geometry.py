"""Closed-polygon and image geometry for snake.fit: resampling, rasterising, visible fractions,
bilinear sampling, loops cut out of an offset curve, simplification, the colour edge map. Pure
functions on numpy arrays; image px."""

from __future__ import annotations

import numpy as np

from nodes.geometry import polygon_area


def rasterise(polygon: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Boolean (h, w) mask of a polygon (sub-pixel vertices, anti-aliasing off)."""
    import cv2

    width, height = size
    mask = np.zeros((height, width), np.uint8)
    cv2.fillPoly(mask, [np.round(polygon * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    return mask.astype(bool)


def visible_fractions(
    polygons: dict[str, np.ndarray], depth: dict[str, int], size: tuple[int, int]
) -> dict[str, float]:
    """Per part: the fraction of its polygon's pixels (``rasterise``) that no nearer part's
    polygon covers (``depth``: 0 = nearest)."""
    masks = {n: rasterise(p, size) for n, p in polygons.items()}
    out = {}
    for n, mask in masks.items():
        shown = mask.copy()
        for other, m in masks.items():
            if depth[other] < depth[n]:
                shown &= ~m
        out[n] = float(shown.sum() / max(mask.sum(), 1))
    return out


def bilinear(field: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Sample an (h, w) or (h, w, c) array at float (x, y) points, clamped to the border."""
    h, w = field.shape[:2]
    x = np.clip(points[:, 0], 0, w - 1.001)
    y = np.clip(points[:, 1], 0, h - 1.001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    if field.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    top = field[y0, x0] * (1 - fx) + field[y0, x0 + 1] * fx
    bottom = field[y0 + 1, x0] * (1 - fx) + field[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def remove_loops(points: np.ndarray, max_passes: int = 20) -> np.ndarray:
    """Cut the loops of a closed polyline that crosses itself (keep the longer side of a crossing).

    A balloon snake pinned on a long edge (a floor line) can fold over itself; the fold's normals
    point outwards and the balloon would inflate it. Edges i -> i+1 and j -> j+1 crossing means
    points i+1..j form a loop (or the rest does); the shorter run is dropped.
    """
    from nodes.io import self_intersection

    for _ in range(max_passes):
        if len(points) < 8:
            return points
        hit = self_intersection(points)
        if hit is None:
            return points
        i, j = hit
        inner = j - i
        if inner <= len(points) - inner:
            points = np.concatenate([points[: i + 1], points[j + 1 :]])
        else:
            points = points[i + 1 : j + 1]
    return points


MIN_LOOP_AREA = 1.0  # px^2: reversed loops smaller than this are left in the polygon


def cut_reversed_loops(points: np.ndarray, reach: int = 64) -> np.ndarray:
    """Cut the loops of a closed polyline (K, 2) that wind against its own orientation: the
    swallowtails an inward offset makes where the outline bends tighter than the offset (its
    corners). A crossing of edges i and j (at most ``reach`` points apart) closes the loop of
    points i+1..j; a reversed one of at least MIN_LOOP_AREA is replaced by the crossing point.
    Loops wound the polyline's own way (a curl into the part) are kept."""
    from nodes.io import segments_cross

    k = len(points)
    reach = min(reach, k // 2)
    if k < 8 or reach < 3:
        return points
    own = np.sign(polygon_area(points))
    ends = np.roll(points, -1, axis=0)
    i = np.repeat(np.arange(k), reach - 1)
    j = (i + np.tile(np.arange(2, reach + 1), k)) % k
    hit = segments_cross(points[i], ends[i], points[j], ends[j])
    points = points.copy()
    keep = np.ones(k, bool)
    for a, b in sorted(zip(i[hit], j[hit], strict=True), key=lambda e: (e[1] - e[0]) % k):
        loop = (a + 1 + np.arange((b - a) % k)) % k
        # smaller loops are the sub-pixel wiggles of a smooth outline's offset: left, since the
        # tracks downstream move with a fit's last tenth of a pixel (docs/snake.md, step 6)
        if not keep[loop].all() or polygon_area(points[loop]) * own > -MIN_LOOP_AREA:
            continue
        # the two edges as the cuts so far left them (a cut moves its loop's first point)
        p, q, r, s = points[a], points[(a + 1) % k], points[b], points[(b + 1) % k]
        u, v = q - p, s - r
        den = u[0] * v[1] - u[1] * v[0]
        t = ((r - p)[0] * v[1] - (r - p)[1] * v[0]) / den if den else 0.5
        points[loop[0]] = p + t * u
        keep[loop[1:]] = False
    return points[keep]


def simplify(polygon: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker (cv2.approxPolyDP) of a closed polygon, px tolerance."""
    import cv2

    if tolerance is None or tolerance <= 0:
        return polygon
    out = cv2.approxPolyDP(polygon.astype(np.float32).reshape(-1, 1, 2), tolerance, True)
    out = out.reshape(-1, 2).astype(np.float64)
    return out if len(out) >= 3 else polygon


def edge_map(image: np.ndarray, sigma: float) -> np.ndarray:
    """Colour gradient magnitude of the Gaussian-smoothed image (grey levels per px), (h, w).

    sqrt of the sum over channels of |grad I_c|^2: saturated parts on a grey wall give strong edges
    even where their brightness matches the wall's.
    """
    import cv2

    img = image.astype(np.float32)
    if sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigma)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    energy = gx * gx + gy * gy
    if energy.ndim == 3:
        energy = energy.sum(axis=2)
    return np.sqrt(energy)
