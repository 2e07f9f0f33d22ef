"""Rough first-frame outlines of synth.figure's parts, as a user draws them: 6-15 px loose and
irregular, the loose side not crossing other parts. Image px."""

from __future__ import annotations

import numpy as np

from engine.registry import NodeError
from nodes.synth_params import SynthParams
from nodes.types import Contours, GroundTruth


def _segment_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance (N,) from points (N, 2) to the closed polyline ``polygon`` (K, 2)."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    ab = b - a
    ap = points[:, None, :] - a[None]
    tt = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    closest = a[None] + tt[..., None] * ab[None]
    return np.sqrt(((points[:, None, :] - closest) ** 2).sum(-1)).min(1)


def loose_outline(
    polygon: np.ndarray,
    rng: np.random.Generator,
    lo: float = 7.5,
    hi: float = 13.5,
    step: float = 0.5,
) -> np.ndarray:
    """An irregular outline lo..hi px outside ``polygon`` (image coords), like a hand-drawn one.

    The outline is the level set distance(x, polygon) = offset(x), where offset varies smoothly
    between lo and hi (a few random sinusoids), traced on a ``step`` px grid and simplified.
    """
    import cv2

    pad = hi + 4
    x0, y0 = polygon.min(0) - pad
    x1, y1 = polygon.max(0) + pad
    xs = np.arange(x0, x1 + step, step)
    ys = np.arange(y0, y1 + step, step)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    dist = _segment_distance(pts, polygon).reshape(gx.shape)
    inside = np.zeros(gx.shape, np.uint8)
    cv2.fillPoly(
        inside,
        [np.round((polygon - [x0, y0]) / step * 16).astype(np.int32)],
        1,
        cv2.LINE_8,
        shift=4,
    )
    offset = np.zeros_like(gx)
    for _ in range(4):
        k = rng.uniform(0.02, 0.07, 2) * rng.choice([-1, 1], 2)
        offset += np.sin(k[0] * gx + k[1] * gy + rng.uniform(0, 2 * np.pi))
    offset = (offset - offset.min()) / max(float(np.ptp(offset)), 1e-9)
    offset = lo + (hi - lo) * offset
    region = ((dist < offset) | (inside > 0)).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea).astype(np.float32)
    contour = cv2.approxPolyDP(contour, 1.2, True).reshape(-1, 2).astype(np.float64)
    return contour * step + [x0, y0]


def rough_outlines(params: SynthParams, truth: GroundTruth) -> Contours:
    """Outlines of every part, 6-15 px loose outside it, irregular: on the clip's first frame, or
    on the frame ``params.outline_frames`` names for the part."""
    names = [p.name for p in truth.doll.parts]
    for name, frame in params.outline_frames.items():
        if name not in names:
            raise NodeError(
                f"outline_frames: figure {params.figure!r} has no part {name!r} "
                f"(parts: {', '.join(names)})"
            )
        if not 0 <= frame < params.frames:
            raise NodeError(
                f"outline_frames: part {name!r} on frame {frame}, the clip has frames "
                f"0..{params.frames - 1}"
            )
    parts = {}
    for i, name in enumerate(names):
        rng = np.random.default_rng([params.seed, 500 + i])
        frame = params.outline_frames.get(name, 0)
        outline = loose_outline(truth.world_polygons[name][frame], rng)
        outline[:, 0] = np.clip(outline[:, 0], 0, params.width - 1)
        outline[:, 1] = np.clip(outline[:, 1], 0, params.height - 1)
        parts[name] = outline
    return Contours(
        parts=parts,
        frame=0,
        size=(params.width, params.height),
        part_frames={n: int(k) for n, k in params.outline_frames.items() if k},
    )
