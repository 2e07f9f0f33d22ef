"""render.video's strokes (streak-lines, ghosts' edges): overlays sorted by frame and each
stroke's anti-aliased pixel coverage over a box. Image px."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nodes.background import SUBPIXEL, SUBPIXEL_SHIFT


@dataclass
class Stroke:
    points: np.ndarray  # (n, 2) image coordinates
    width: np.ndarray  # (n,) px
    alpha: np.ndarray  # (n,) 0..1
    color: np.ndarray  # (3,) BGR float
    filled: bool
    depth: int

    def bounds(self) -> tuple[float, float, float, float]:
        r = float(self.width.max()) / 2 + 2 if len(self.width) else 2.0
        lo, hi = self.points.min(0) - r, self.points.max(0) + r
        return lo[0], lo[1], hi[0], hi[1]


def strokes_by_frame(overlays: list, start_frame: int) -> dict[int, list[Stroke]]:
    """Group every overlay's strokes by the clip frame they are drawn on."""
    out: dict[int, list[Stroke]] = {}
    for ov in overlays:
        if ov is None:
            continue
        base = int(ov.meta.get("start_frame", start_frame)) if ov.meta else start_frame
        offsets = np.asarray(ov.offsets, np.int64)
        points = np.asarray(ov.points, np.float64).reshape(-1, 2)
        for s in range(len(offsets) - 1):
            a, b = offsets[s], offsets[s + 1]
            if b <= a:
                continue
            stroke = Stroke(
                points[a:b],
                np.asarray(ov.width[a:b], np.float64),
                np.clip(np.asarray(ov.alpha[a:b], np.float64), 0, 1),
                np.asarray(ov.color[s], np.float64).reshape(3),
                bool(ov.filled[s]),
                int(ov.depth[s]),
            )
            out.setdefault(base + int(ov.frame[s]), []).append(stroke)
    return out


def _subdivide(
    points: np.ndarray,
    width: np.ndarray,
    alpha: np.ndarray,
    max_alpha_step: float = 0.04,
    max_width_step: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polyline resampled so that width and alpha change little along one piece (each piece is
    drawn with one value); width/alpha interpolated linearly."""
    if len(points) < 2:
        return points, width, alpha
    steps = np.maximum(
        np.abs(np.diff(alpha)) / max_alpha_step, np.abs(np.diff(width)) / max_width_step
    )
    n = np.maximum(1, np.ceil(steps).astype(int))
    if (n == 1).all():
        return points, width, alpha
    t = np.concatenate([i + np.arange(k) / k for i, k in enumerate(n)] + [[len(points) - 1]])
    idx = np.arange(len(points))
    out = np.stack([np.interp(t, idx, points[:, 0]), np.interp(t, idx, points[:, 1])], 1)
    return out, np.interp(t, idx, width), np.interp(t, idx, alpha)


def stroke_coverage(stroke: Stroke, x0: int, y0: int, w: int, h: int) -> np.ndarray:
    """float32 (h, w) alpha of one anti-aliased stroke in the box at (x0, y0): per-point width and
    alpha, round joins; overlapping pieces do not add up (cv2 AA drawing paints, never sums)."""
    import cv2

    canvas = np.zeros((h, w), np.uint8)
    pts = (stroke.points - (x0, y0)) * SUBPIXEL
    if stroke.filled:
        if len(pts) >= 3:
            value = int(round(255 * float(stroke.alpha.mean())))
            cv2.fillPoly(
                canvas, [np.round(pts).astype(np.int32)], value, cv2.LINE_AA, SUBPIXEL_SHIFT
            )
        return canvas.astype(np.float32) / 255.0
    pts, widths, alphas = _subdivide(pts / SUBPIXEL, stroke.width, stroke.alpha)
    pts = pts * SUBPIXEL
    widths = np.maximum(widths, 1e-3)
    # sub-pixel widths: draw 1 px wide, fainter in proportion
    values = 255 * alphas * np.minimum(widths, 1.0)
    # cv2 fills inclusive of the outline's pixel centres (about 1 px fatter): draw 0.5 px inside
    radii = np.maximum(np.maximum(widths, 1.0) / 2 - 0.5, 0.0)
    d = np.diff(pts, axis=0)
    length = np.linalg.norm(d, axis=1)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading))))
    turns = np.concatenate([[False], turn > np.radians(8), [False]])
    normal = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(length, 1e-9)[:, None]
    r0 = (radii[:-1] * SUBPIXEL)[:, None] * normal
    r1 = (radii[1:] * SUBPIXEL)[:, None] * normal
    p, q = pts[:-1], pts[1:]
    quads = np.round(np.stack([p + r0, q + r1, q - r1, p - r0], 1)).astype(np.int32)
    seg_values = np.round(0.5 * (values[:-1] + values[1:])).astype(int).tolist()
    centres = np.round(pts).astype(np.int32).tolist()
    circle_r = np.round(radii * SUBPIXEL).astype(int).tolist()
    for i, value in enumerate(seg_values):
        if value <= 0:
            continue
        if length[i] > 1e-6:
            cv2.fillConvexPoly(canvas, quads[i], value, cv2.LINE_AA, SUBPIXEL_SHIFT)
        if turns[i]:  # round join where the stroke bends
            cv2.circle(canvas, centres[i], circle_r[i], value, -1, cv2.LINE_AA, SUBPIXEL_SHIFT)
    if len(pts) == 1 and values[0] > 0:
        cv2.circle(
            canvas,
            tuple(int(v) for v in np.round(pts[0])),
            int(round(radii[0] * SUBPIXEL)),
            int(round(values[0])),
            -1,
            cv2.LINE_AA,
            SUBPIXEL_SHIFT,
        )
    return canvas.astype(np.float32) / 255.0
