"""A part followed by its colour silhouette (track.parts ``silhouette``; docs/tracking.md "Real
footage"): a hue-saturation model of the part against its surroundings on its first frame, and
the edges of its back-projection matched near a predicted pose. Pure functions on numpy arrays;
coordinates are image px (x right, y down)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nodes.crops import bbox, raster
from nodes.geometry import polygon_area
from nodes.rigid import apply

SILHOUETTE_RATIO = 0.5  # colour bins less than this part-vs-scene ratio score 0
SILHOUETTE_BLUR = 1.5  # px, Gaussian sigma on the back-projections before their edges are taken


@dataclass(frozen=True)
class ColourModel:
    """A part's colour model from its first frame."""

    hist: np.ndarray  # (30, 32) float32: H-S bin weights 0..255, part / (part + surroundings)
    score: float  # its mean back-projection inside the first frame's outline (0..1)
    template: np.ndarray  # edges of that back-projection inside the outline (the silhouette)
    offset: np.ndarray  # the first frame's centroid minus the template's top-left corner (px)


def silhouette_edges(bp: np.ndarray) -> np.ndarray:
    """Gradient magnitude of a back-projection (float32) blurred by SILHOUETTE_BLUR: the
    silhouette's outline, what the match locates. Matching the back-projection itself weighs every
    pixel by how well its colour matches frame 0's, so a part whose inner colours change (the
    globe's beads, spinning) pulls the match towards the pixels that still match; its outline stays
    (measured on pendulum_globe: bob-pivot distance spread 2.6% -> 1.4%, docs/tracking.md)."""
    import cv2

    b = cv2.GaussianBlur(bp, (0, 0), SILHOUETTE_BLUR)
    gx = cv2.Sobel(b, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(b, cv2.CV_32F, 0, 1, ksize=3)
    return np.sqrt(gx * gx + gy * gy)


def back_projection(
    hist: np.ndarray, frame: np.ndarray, box: tuple[int, int, int, int]
) -> np.ndarray:
    """Back-projection (0..255, float32) of an H-S histogram over ``box`` of a BGR frame."""
    import cv2

    x0, y0, x1, y1 = box
    hsv = cv2.cvtColor(frame[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
    return cv2.calcBackProject([hsv], [0, 1], hist, [0, 180, 0, 256], 1).astype(np.float32)


def colour_model(
    first: np.ndarray,
    polygon: np.ndarray,
    centre: np.ndarray,
    radius: float,
    size: tuple[int, int],
) -> ColourModel:
    """The part's hue-saturation histogram against the rest of the frame's (a ring of two
    radii around the outline and the whole frame outside it): ratio part / (part + rest), bins
    below SILHOUETTE_RATIO zeroed, so the scene's colours score 0. Its back-projection inside
    the outline on ``first`` (BGR) is the silhouette template (and its mean the reference score).
    ``polygon``, ``centre``: the part on ``first`` (px); ``radius``: its size (px)."""
    import cv2

    r = max(radius, 8.0)
    box = bbox(polygon, 2 * r, size)
    x0, y0, x1, y1 = box
    hsv = cv2.cvtColor(first[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
    mask = raster([polygon], box)
    ring = (cv2.dilate(mask, np.ones((5, 5), np.uint8), iterations=2) == 0).astype(np.uint8)
    rest = np.ones(first.shape[:2], np.uint8)
    rest[y0:y1, x0:x1] = ring
    bins, ranges = [30, 32], [0, 180, 0, 256]
    part = cv2.calcHist([hsv], [0, 1], mask, bins, ranges)
    around = cv2.calcHist([hsv], [0, 1], ring, bins, ranges)
    scene = cv2.calcHist([cv2.cvtColor(first, cv2.COLOR_BGR2HSV)], [0, 1], rest, bins, ranges)
    part /= max(part.sum(), 1.0)
    around = around / max(around.sum(), 1.0) + scene / max(scene.sum(), 1.0)
    ratio = part / (part + around + 1e-3 / part.size)
    ratio[ratio < SILHOUETTE_RATIO] = 0
    hist = (255 * ratio / max(ratio.max(), 1e-9)).astype(np.float32)
    bp = back_projection(hist, first, box)
    inside = mask > 0
    score = float(bp[inside].mean()) / 255 if inside.any() else 0.0
    lo = np.floor(polygon.min(0)).astype(int)
    hi = np.ceil(polygon.max(0)).astype(int) + 1
    tx0, ty0 = np.maximum(lo - [x0, y0], 0)
    tx1, ty1 = hi - [x0, y0]
    template = silhouette_edges((bp * inside)[ty0:ty1, tx0:tx1])
    # the first frame's centroid relative to the template's top-left corner
    offset = centre - np.array([tx0 + x0, ty0 + y0], float)
    return ColourModel(hist, score, template, offset)


def silhouette_match(
    model: ColourModel,
    frame: np.ndarray,
    polygon: np.ndarray,
    centre: np.ndarray,
    last_good: np.ndarray,
    A_pred: np.ndarray,
    nearer: list[np.ndarray],
    reach: float,
    min_score: float,
    size: tuple[int, int],
) -> tuple[np.ndarray | None, float]:
    """Find the part by its colour silhouette near the predicted pose ``A_pred`` (2x3, first
    frame -> this BGR frame): the model's template matched (normalised cross-correlation,
    sub-pixel peak) against the edges of this frame's back-projection, where ``nearer`` parts'
    polygons are zeroed. Gives a translation; rotation and scale are carried from ``last_good``.
    (None, 0) when the part's colours score below ``min_score`` x the first frame's inside the
    matched outline, or the match lies farther than ``reach`` px from the prediction: no silent
    jump. Else (transform, confidence <= 0.45: below the depth votes' 0.5; a silhouette fit is
    coarser than an appearance fit). ``polygon``, ``centre``: the part on its first frame."""
    import cv2

    T = model.template
    if model.score <= 0.05 or T.max() <= 0:
        return None, 0.0
    L = last_good[:, :2]
    th, tw = T.shape
    c_pred = apply(A_pred, centre[None])[0]
    corner = c_pred - model.offset
    box = bbox(np.vstack([corner, corner + [tw, th]]), reach + 2, size)
    x0, y0, x1, y1 = box
    if x1 - x0 <= tw + 2 or y1 - y0 <= th + 2:
        return None, 0.0  # (mostly) out of the frame
    bp = back_projection(model.hist, frame, box)
    if nearer:
        bp[raster(nearer, box) > 0] = 0
    res = cv2.matchTemplate(silhouette_edges(bp), T, cv2.TM_CCORR_NORMED)
    _, _, _, (mx, my) = cv2.minMaxLoc(res)
    sub = []
    for i, (a, b, c) in enumerate(
        (
            (res[my, max(mx - 1, 0)], res[my, mx], res[my, min(mx + 1, res.shape[1] - 1)]),
            (res[max(my - 1, 0), mx], res[my, mx], res[min(my + 1, res.shape[0] - 1), mx]),
        )
    ):
        edge = (mx, my)[i] in (0, res.shape[1 - i] - 1)
        curve = a - 2 * b + c
        sub.append(0.0 if edge or curve >= 0 else float(np.clip(0.5 * (a - c) / curve, -1, 1)))
    found = np.array([x0 + mx + sub[0], y0 + my + sub[1]]) + model.offset
    if np.hypot(*(found - c_pred)) > reach:
        return None, 0.0
    A = np.hstack([L, (found - L @ centre)[:, None]])
    mask = raster([apply(A, polygon)], box)
    if nearer:
        mask[raster(nearer, box) > 0] = 0
    if (mask > 0).sum() < 0.25 * max(abs(polygon_area(polygon)), 1.0):
        return None, 0.0
    raw = back_projection(model.hist, frame, box)
    score = float(raw[mask > 0].mean()) / 255 / model.score
    if score < min_score:
        return None, 0.0
    return A, float(0.45 * min(score, 1.0))
