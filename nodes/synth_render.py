"""Rendering synth.figure's frames: part textures, the background, each part's exact pixel
coverage, composited far to near. Pure functions; frames are BGR uint8, streamed."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from nodes.kinematics import (
    Part,
    world_transforms,
)
from nodes.synth_figures import DESIGN_H, DESIGN_W
from nodes.synth_params import SynthParams
from nodes.types import GroundTruth

_PALETTE = np.array(
    [
        [40, 90, 200],
        [200, 120, 40],
        [60, 170, 80],
        [170, 60, 160],
        [40, 170, 200],
        [200, 200, 60],
        [90, 60, 190],
        [60, 110, 230],
        [150, 180, 40],
        [200, 80, 110],
        [230, 150, 40],
        [40, 210, 170],
        [130, 40, 220],
        [210, 160, 210],
    ],
    float,
)  # BGR, saturated: parts stand out from the muted background; 14 colours, so no two parts of a


def _smooth_noise(rng: np.random.Generator, h: int, w: int, cell: float) -> np.ndarray:
    """Value noise in [0, 1] of (h, w), feature size ~cell px (bicubic upsampled random grid)."""
    import cv2

    gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
    grid = rng.random((gh, gw)).astype(np.float32)
    big = cv2.resize(grid, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)
    return np.clip(big[:h, :w], 0, 1)


def _part_sprite(part: Part, index: int, texture: str, seed: int, dark: bool) -> tuple:
    """(bgr float32 (h, w, 3), origin (2,)): a part's texture over its local bounding box."""
    import cv2

    rng = np.random.default_rng([seed, 1000 + index])
    margin = 3
    lo = np.floor(part.polygon.min(0)) - margin
    hi = np.ceil(part.polygon.max(0)) + margin
    w, h = int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1
    origin = -lo
    base = _PALETTE[index % len(_PALETTE)]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    shade = 0.85 + 0.3 * (1 - yy / max(h, 1)) * 0.5 + 0.1 * (xx / max(w, 1))
    img = np.ones((h, w, 3), np.float32) * base.astype(np.float32) * shade[..., None]
    if texture == "rich":
        n_blots = max(6, int(w * h / 180))
        for _ in range(n_blots):
            color = rng.uniform(20, 240, 3)
            center = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            axes = (int(rng.uniform(2, 7)), int(rng.uniform(2, 7)))
            cv2.ellipse(
                img,
                center,
                axes,
                float(rng.uniform(0, 180)),
                0,
                360,
                color.tolist(),
                -1,
                cv2.LINE_AA,
            )
        check = ((xx // 9 + yy // 9) % 2).astype(np.float32)
        img *= (0.85 + 0.3 * check)[..., None]
        img += (rng.normal(0, 10, (h, w, 1))).astype(np.float32)
    elif texture == "sparse":
        for _ in range(max(2, int(w * h / 2500))):
            color = rng.uniform(10, 250, 3)
            center = (int(rng.uniform(0.2, 0.8) * w), int(rng.uniform(0.15, 0.85) * h))
            cv2.circle(img, center, int(rng.uniform(2, 4)), color.tolist(), -1, cv2.LINE_AA)
    if dark:
        img *= 0.6
    return np.clip(img, 0, 255), origin


COVERAGE_SUPERSAMPLE = 8  # sub-pixels per pixel side of the coverage raster


def _inset(polygon: np.ndarray, d: float) -> np.ndarray:
    """Move every vertex of a closed polygon ``d`` px inwards (miter of its two edges' normals)."""
    p = polygon
    area = 0.5 * (np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))

    def normal(e: np.ndarray) -> np.ndarray:
        e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)
        n = np.stack([-e[:, 1], e[:, 0]], 1)  # left of the edge: inside when area > 0
        return n if area > 0 else -n

    n1, n2 = normal(p - np.roll(p, 1, axis=0)), normal(np.roll(p, -1, axis=0) - p)
    scale = np.maximum(1.0 + (n1 * n2).sum(1), 0.2)  # miter length 2 / (1 + cos), capped
    return p + d * (n1 + n2) / scale[:, None]


def coverage(polygon: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Fraction of each pixel's area inside ``polygon``, float32 (h, w) for size (w, h).

    Pixel (i, j) (row i, column j) is the unit square centred on image point (x, y) = (j, i). The
    polygon is filled on a raster 8x finer (sub-pixel centres inside count) and averaged down;
    fillPoly also fills the sub-pixels its edges touch (+0.5 sub-pixel), so the polygon is first
    moved in by half a sub-pixel. Measured: the coverage sums to the shoelace area within
    0.03 px x perimeter, its centroid within 0.07 px of the polygon's (tests/test_synth.py).
    The alpha of every rendered part: its edge sits on its truth polygon.
    """
    import cv2

    w, h = size
    k = COVERAGE_SUPERSAMPLE
    fine = np.zeros((h * k, w * k), np.uint8)
    # sub-pixel (a, b) centre = image point (x, y) = ((a + 0.5) / k - 0.5, (b + 0.5) / k - 0.5)
    pts = np.round(((_inset(polygon, 0.5 / k) + 0.5) * k - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(fine, [pts], 1, cv2.LINE_8, shift=4)
    return fine.reshape(h, k, w, k).mean(axis=(1, 3), dtype=np.float32)


def _background(params: SynthParams, width: int, height: int, meta: dict) -> np.ndarray:
    """Textured background (muted wall clutter, a floor or staircase), BGR float32 (h, w, 3)."""
    import cv2

    rng = np.random.default_rng([params.seed, 7])
    low = _smooth_noise(rng, height, width, 90.0)
    mid = _smooth_noise(rng, height, width, 18.0)
    bg = np.empty((height, width, 3), np.float32)
    tint = np.array([150, 150, 140], np.float32)
    bg[:] = tint * (0.75 + 0.35 * low[..., None]) + 30 * (mid[..., None] - 0.5)
    s = min(params.height / DESIGN_H, params.width / DESIGN_W)
    for _ in range(int(width * height / 2500)):  # wall clutter: muted rectangles and blobs
        color = (tint * rng.uniform(0.55, 1.2) + rng.normal(0, 12, 3)).tolist()
        x, y = int(rng.uniform(0, width)), int(rng.uniform(0, height))
        if rng.random() < 0.5:
            sz = rng.uniform(4, 26, 2) * s
            cv2.rectangle(bg, (x, y), (int(x + sz[0]), int(y + sz[1])), color, -1, cv2.LINE_AA)
        else:
            cv2.circle(bg, (x, y), int(rng.uniform(2, 10) * s) + 1, color, -1, cv2.LINE_AA)
    bg += rng.normal(0, 4, (height, width, 1)).astype(np.float32)
    floor_y = meta.get("floor_y")
    if "stairs" in meta:
        g = meta["stairs"]
        for j in range(g["count"] + 1):
            x0 = g["x0"] + j * g["tread_depth"]
            y0 = g["top_y"] + j * g["rise"]
            x_left = 0 if j <= 0 else int(round(x0))
            x_right = width if j >= g["count"] else int(round(x0 + g["tread_depth"]))
            shade = 0.9 - 0.03 * (j % 2)
            color = (np.array([95, 120, 150]) * shade).tolist()
            cv2.rectangle(bg, (x_left, int(round(y0))), (x_right, height), color, -1)
            cv2.line(
                bg,
                (x_left, int(round(y0))),
                (x_right, int(round(y0))),
                (60, 80, 105),
                max(1, int(2 * s)),
            )
        bg_noise = rng.normal(0, 5, (height, width, 1)).astype(np.float32)
        bg += bg_noise
    elif floor_y is not None:
        fy = int(round(floor_y))
        if fy < height:
            planks = _smooth_noise(rng, height - fy, width, 12.0)
            floor = np.array([80, 110, 140], np.float32) * (0.8 + 0.4 * planks[..., None])
            xs = np.arange(width)
            floor[:, (xs % max(8, int(60 * s))) < 2] *= 0.7
            bg[fy:] = floor
    return bg


def _affine_local_to_sprite_world(R: np.ndarray, t: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """2x3 map from sprite pixels to world pixels: world = R (sprite - origin) + t."""
    return np.concatenate([R, (t - R @ origin)[:, None]], 1)


def render_frames(params: SynthParams, truth: GroundTruth) -> Iterator[np.ndarray]:
    """Stream the clip's frames, BGR uint8 (height, width, 3); parts drawn back to front by depth.

    Each part's alpha is its truth polygon's pixel coverage (``coverage``); its colour is the
    part's texture warped by its pose (bilinear). Then blur, noise, uint8.
    """
    import cv2

    doll, pose = truth.doll, truth.pose
    W, H = params.width, params.height
    pan = np.asarray(truth.meta.get("camera_x", np.zeros(len(pose))), float)
    pan_range = (float(pan.min()), float(pan.max())) if len(pan) else (0.0, 0.0)
    extra = int(math.ceil(pan_range[1] - pan_range[0])) + 2
    background = _background(params, W + extra, H, truth.meta)
    far_names = set(truth.meta.get("far_parts", []))
    sprites = {
        p.name: _part_sprite(
            p,
            i,
            params.texture,
            params.seed,
            dark=p.name in far_names,
        )
        for i, p in enumerate(doll.parts)
    }
    order = sorted(doll.parts, key=lambda p: -p.depth)
    world = world_transforms(doll, pose.values, pose.columns)
    for i in range(len(pose)):
        shift = float(pan[i] - pan_range[0])
        if shift == 0.0:
            frame = background[:, :W].copy()
        else:  # sub-pixel pan, so a planted foot and the floor under it move together
            M_pan = np.array([[1.0, 0.0, shift], [0.0, 1.0, 0.0]])
            frame = cv2.warpAffine(
                background, M_pan, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
            )
        for p in order:
            img, origin = sprites[p.name]
            R, t = world[p.name][0][i], world[p.name][1][i]
            M = _affine_local_to_sprite_world(R, t, origin)
            poly = truth.world_polygons[p.name][i]
            x0, y0 = np.floor(poly.min(0)).astype(int) - 3
            x1, y1 = np.ceil(poly.max(0)).astype(int) + 3
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
            if x1 <= x0 or y1 <= y0:
                continue
            Mroi = M.copy()
            Mroi[:, 2] -= [x0, y0]
            size = (x1 - x0, y1 - y0)
            col = cv2.warpAffine(
                img, Mroi, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
            a = coverage(poly - [x0, y0], size)
            roi = frame[y0:y1, x0:x1]
            roi += (col - roi) * a[..., None]
        if params.flicker > 0:
            rng_f = np.random.default_rng([params.seed, 11, params.start + i])
            gain = 1 + params.flicker * (
                0.6 * math.sin(2 * math.pi * 1.3 * (params.start + i) / params.fps)
                + 0.4 * rng_f.uniform(-1, 1)
            )
            frame *= gain
        if params.blur > 0:
            frame = cv2.GaussianBlur(frame, (0, 0), params.blur)
        if params.noise_sigma > 0:
            rng_n = np.random.default_rng([params.seed, 13, params.start + i])
            frame += rng_n.normal(0, params.noise_sigma, frame.shape).astype(np.float32)
        yield np.clip(np.rint(frame), 0, 255).astype(np.uint8)
