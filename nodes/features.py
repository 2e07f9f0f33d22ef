"""The points track.parts follows: Harris corners and a textured grid inside a part's mask, and
pyramidal Lucas-Kanade between two crops. Image coordinates (px, x right, y down)."""

from __future__ import annotations

import numpy as np

from nodes.track_params import TrackParams


def harris_corners(
    gray: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int], params: TrackParams
) -> np.ndarray:
    """Harris corners (image coords, (N, 2) float32) of ``gray`` inside ``mask`` over ``box``."""
    import cv2

    x0, y0, x1, y1 = box
    pts = cv2.goodFeaturesToTrack(
        gray[y0:y1, x0:x1],
        maxCorners=params.max_corners,
        qualityLevel=params.corner_quality,
        minDistance=params.corner_spacing,
        mask=mask,
        blockSize=5,
        useHarrisDetector=True,
        k=0.04,
    )
    if pts is None:
        return np.zeros((0, 2), np.float32)
    pts = pts.reshape(-1, 2)
    # an absolute floor: in a flat region the relative threshold alone would keep noise "corners"
    strength = cv2.cornerMinEigenVal(gray[y0:y1, x0:x1], 5, 3)
    ix, iy = np.round(pts).astype(int).T
    pts = pts[strength[iy, ix] >= params.min_corner_strength]
    return pts + np.array([x0, y0], np.float32)


def reference_points(
    gray: np.ndarray,
    mask: np.ndarray,
    box: tuple[int, int, int, int],
    params: TrackParams,
    corners: np.ndarray,
) -> np.ndarray:
    """Points aligned against the reference: the Harris corners plus a grid (``grid_spacing``) of
    well-textured pixels (Shi-Tomasi strength >= 2x the corner floor) inside ``mask``.

    The grid makes small or half-hidden parts, which have few true corners, well constrained.
    Image coordinates (N, 2) float64.
    """
    import cv2

    x0, y0, x1, y1 = box
    pts = [np.asarray(corners, np.float64).reshape(-1, 2)]
    step = params.grid_spacing
    if step > 0:
        # small (or mostly hidden) parts get a finer grid: aim for ~80 points
        step = int(np.clip(np.sqrt(np.count_nonzero(mask) / 80.0), 3, step))
        strength = cv2.cornerMinEigenVal(gray[y0:y1, x0:x1], 5, 3)
        inner = cv2.erode(mask, np.ones((3, 3), np.uint8))
        gy, gx = np.mgrid[step // 2 : y1 - y0 : step, step // 2 : x1 - x0 : step]
        gx, gy = gx.ravel(), gy.ravel()
        ok = (inner[gy, gx] > 0) & (strength[gy, gx] >= 2 * params.min_corner_strength)
        grid = np.stack([gx[ok] + x0, gy[ok] + y0], 1).astype(np.float64)
        if len(pts[0]) and len(grid):
            d2 = ((grid[:, None, :] - pts[0][None, :, :]) ** 2).sum(-1).min(1)
            grid = grid[d2 > 4.0]
        pts.append(grid)
    out = np.vstack(pts)
    if len(out) > params.max_points:
        keep = np.linspace(0, len(out) - 1, params.max_points).round().astype(int)
        out = out[keep]
    return out


def lucas_kanade(
    img0: np.ndarray,
    img1: np.ndarray,
    p0: np.ndarray,
    p1_guess: np.ndarray,
    params: TrackParams,
    levels: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Pyramidal LK from img0 at p0 to img1, seeded at p1_guess (all in the images' coords)."""
    import cv2

    if len(p0) == 0:
        return p1_guess.astype(np.float32), np.zeros(0, bool)
    p1, status, _err = cv2.calcOpticalFlowPyrLK(
        img0,
        img1,
        p0.astype(np.float32).reshape(-1, 1, 2),
        p1_guess.astype(np.float32).reshape(-1, 1, 2).copy(),
        winSize=(params.window, params.window),
        maxLevel=levels,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.02),
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    return p1.reshape(-1, 2), status.reshape(-1).astype(bool)
