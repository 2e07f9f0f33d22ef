"""One composited frame of render.video: the clean plate where parts moved away, each part's
sprite warped to its new pose (deformed where cue.deform says) far to near, the strokes over
them; only the regions that change are touched. Image px, BGR uint8."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.registry import NodeError
from nodes.background import dilate, fill_polygons, plate_likeness
from nodes.render_sprites import PartDeformation, PreparedSprite
from nodes.render_strokes import Stroke, stroke_coverage


@dataclass
class PartFrame:
    """Where one part was (source) and is to be (new) on one frame."""

    R_src: np.ndarray
    t_src: np.ndarray
    R_new: np.ndarray
    t_new: np.ndarray
    deformation: PartDeformation | None
    changed: bool


@dataclass
class CompositeSettings:
    erase_margin_px: float = 3.0
    feather_px: float = 1.0
    live_texture: bool = True


def _box_union(boxes, width: int, height: int) -> tuple[int, int, int, int] | None:
    if not boxes:
        return None
    b = np.array(boxes)
    x0 = max(0, int(np.floor(b[:, 0].min())))
    y0 = max(0, int(np.floor(b[:, 1].min())))
    x1 = min(width, int(np.ceil(b[:, 2].max())) + 1)
    y1 = min(height, int(np.ceil(b[:, 3].max())) + 1)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _bounds(points: np.ndarray, pad: float) -> tuple[float, float, float, float]:
    lo, hi = points.min(0) - pad, points.max(0) + pad
    return lo[0], lo[1], hi[0], hi[1]


def _new_outline(sprite: PreparedSprite, pf: PartFrame) -> np.ndarray:
    local = sprite.outline if pf.deformation is None else pf.deformation.forward(sprite.outline)
    return local @ pf.R_new.T + pf.t_new


def _deformed_local(pf: PartFrame, x0: int, y0: int, w: int, h: int) -> np.ndarray:
    """Undeformed local coordinates (h, w, 2) of the pixels of the box at (x0, y0)."""
    xs = np.arange(x0, x0 + w, dtype=np.float64)
    ys = np.arange(y0, y0 + h, dtype=np.float64)
    grid = np.stack(np.meshgrid(xs, ys), -1)
    return pf.deformation.inverse((grid - pf.t_new) @ pf.R_new)  # R^T (p - t), then undeform


def _affine_rgba(image: np.ndarray, M: np.ndarray, w: int, h: int) -> np.ndarray:
    """``image`` (BGRA) under the 2x3 map ``M`` into a (h, w) box, bilinear, transparent outside."""
    import cv2

    return cv2.warpAffine(
        image,
        M,
        (w, h),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0, 0),
    )


def _remap_rgba(image: np.ndarray, maps: np.ndarray) -> np.ndarray:
    """``image`` (BGRA) sampled at ``maps`` ((h, w, 2) float32 x, y), bilinear, transparent
    outside."""
    import cv2

    return cv2.remap(
        image,
        maps[..., 0],
        maps[..., 1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0, 0),
    )


def _warp_sprite(
    sprite: PreparedSprite,
    pf: PartFrame,
    x0: int,
    y0: int,
    w: int,
    h: int,
    local: np.ndarray | None = None,
) -> np.ndarray:
    """The part's premultiplied BGRA at its new pose in the box at (x0, y0), float32 (h, w, 4)."""
    if pf.deformation is None:
        M = np.empty((2, 3))
        M[:, :2] = pf.R_new
        M[:, 2] = pf.t_new - pf.R_new @ sprite.origin - (x0, y0)
        return _affine_rgba(sprite.premul, M, w, h)
    if local is None:
        local = _deformed_local(pf, x0, y0, w, h)
    maps = (local + sprite.origin).astype(np.float32)
    return _remap_rgba(sprite.premul, maps)


def _live_layer(
    src_rgba: np.ndarray,
    sprite: PreparedSprite,
    pf: PartFrame,
    roi_origin: tuple[int, int],
    x0: int,
    y0: int,
    w: int,
    h: int,
    local: np.ndarray | None = None,
) -> np.ndarray:
    """The source frame's own pixels of a part carried from its source pose to its new pose.

    ``src_rgba`` (ROI of the source, float32 BGRA: colour premultiplied by where the part is
    visible in the source, that visibility in the alpha channel; or any (h, w) map of the ROI).
    Returns it warped into the box at (x0, y0) of the new pose, float32 (h, w, 4) or (h, w).
    """
    ox, oy = roi_origin
    if pf.deformation is None:
        A = pf.R_new @ pf.R_src.T
        M = np.empty((2, 3))
        M[:, :2] = A
        M[:, 2] = A @ (ox, oy) + pf.t_new - A @ pf.t_src - (x0, y0)
        return _affine_rgba(src_rgba, M, w, h)
    if local is None:
        local = _deformed_local(pf, x0, y0, w, h)
    maps = (local @ pf.R_src.T + pf.t_src - (ox, oy)).astype(np.float32)
    return _remap_rgba(src_rgba, maps)


def _soft_hole(
    polys: list[np.ndarray], x0: int, y0: int, w: int, h: int, settings: CompositeSettings
) -> np.ndarray:
    """float32 (h, w): 1 over the (dilated) outlines, a feathered ramp outside them."""
    import cv2

    mask = fill_polygons((h, w), [p - (x0, y0) for p in polys])
    mask = dilate(mask, settings.erase_margin_px).astype(np.float32) / 255.0
    if settings.feather_px > 0:
        mask = cv2.GaussianBlur(mask, (0, 0), settings.feather_px)
        # keep 1 over the dilated outline itself: the feather ramps outward only
        mask = np.maximum(
            mask,
            dilate(
                fill_polygons((h, w), [p - (x0, y0) for p in polys]),
                max(0.0, settings.erase_margin_px - 2 * settings.feather_px),
            ).astype(np.float32)
            / 255.0,
        )
    return mask


def composite_frame(
    source: np.ndarray,
    plate: np.ndarray | None,
    sprites: dict[str, PreparedSprite],
    parts: dict[str, PartFrame],
    strokes: list[Stroke],
    settings: CompositeSettings,
) -> tuple[np.ndarray, tuple[int, int, int, int] | None]:
    """Render one frame; returns (frame, region of interest re-rendered or None)."""
    H, W = source.shape[:2]
    changed = [n for n, pf in parts.items() if pf.changed]
    if not changed and not strokes:
        return source, None
    margin = settings.erase_margin_px + 3 * settings.feather_px + 2
    src_outline = {n: sprites[n].polygon @ parts[n].R_src.T + parts[n].t_src for n in parts}
    new_outline = {n: _new_outline(sprites[n], parts[n]) for n in parts}
    boxes = [_bounds(src_outline[n], margin) for n in changed]
    boxes += [_bounds(new_outline[n], 2) for n in changed]
    boxes += [s.bounds() for s in strokes]
    roi = _box_union(boxes, W, H)
    if roi is None:
        return source, None
    x0, y0, x1, y1 = roi
    w, h = x1 - x0, y1 - y0
    src_roi = source[y0:y1, x0:x1].astype(np.float32)
    out = src_roi.copy()
    holes = {}
    if changed:
        if plate is None:
            raise NodeError("render.video: parts moved but no background plate is available")
        for n in changed:
            holes[n] = _soft_hole([src_outline[n]], x0, y0, w, h, settings)
        hole = np.maximum.reduce(list(holes.values()))[..., None]
        out = out * (1 - hole) + plate[y0:y1, x0:x1].astype(np.float32) * hole

    layers = [((-s.depth, 0, i), "stroke", s) for i, s in enumerate(strokes)]
    layers += [((-sprites[n].depth, 1, sprites[n].order), "part", n) for n in parts]
    layers.sort(key=lambda item: item[0])
    for _, kind, item in layers:
        if kind == "stroke":
            bx = _box_union([item.bounds()], W, H)
            if bx is None:
                continue
            sx0, sy0 = max(bx[0], x0), max(bx[1], y0)
            sx1, sy1 = min(bx[2], x1), min(bx[3], y1)
            if sx1 <= sx0 or sy1 <= sy0:
                continue
            a = stroke_coverage(item, sx0, sy0, sx1 - sx0, sy1 - sy0)[..., None]
            view = out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0]
            view *= 1 - a
            view += a * item.color.astype(np.float32)
            continue
        name = item
        pf = parts[name]
        bx = _box_union([_bounds(new_outline[name], 2)], W, H)
        if bx is None:
            continue
        px0, py0 = max(bx[0], x0), max(bx[1], y0)
        px1, py1 = min(bx[2], x1), min(bx[3], y1)
        if px1 <= px0 or py1 <= py0:
            continue
        box = (px0, py0, px1 - px0, py1 - py0)
        local = None if pf.deformation is None else _deformed_local(pf, *box)
        layer = _warp_sprite(sprites[name], pf, *box, local=local)
        a = layer[..., 3:4]
        rgb = layer[..., :3]
        if pf.changed and settings.live_texture:
            # where the source frame shows this part, carry its own pixels along (same lighting,
            # blur and grain as the footage); the sprite fills what the source hides
            # (and where it shows the wall inside the outline, the part is not drawn: the new
            # place's own background shows there)
            nearer = [src_outline[n] for n in parts if sprites[n].depth < sprites[name].depth]
            outline = fill_polygons((h, w), [src_outline[name] - (x0, y0)])
            seen = dilate(outline, 2.0)
            if nearer:
                hidden = fill_polygons((h, w), [p - (x0, y0) for p in nearer])
                seen[dilate(hidden, settings.erase_margin_px) > 0] = 0
            vis = seen.astype(np.float32)[..., None] / 255.0
            wall = plate_likeness(source[y0:y1, x0:x1], plate[y0:y1, x0:x1], outline)
            wall = np.ascontiguousarray(wall * vis[..., 0])
            carry = (sprites[name], pf, (x0, y0), *box)
            live = _live_layer(np.concatenate([src_roi * vis, vis], axis=2), *carry, local=local)
            rgb = a * live[..., :3] + (1 - live[..., 3:4]) * rgb
            # one channel apart: OpenCV warps 4 channels ~3x faster than 5
            part = 1 - _live_layer(wall, *carry, local=local)[..., None]
            rgb, a = rgb * part, a * part
        if not pf.changed:
            # its own source pixels, except where a changed nearer part hid it
            nearer = [holes[n] for n in changed if sprites[n].depth < sprites[name].depth]
            sub = (slice(py0 - y0, py1 - y0), slice(px0 - x0, px1 - x0))
            own = a * src_roi[sub]
            if nearer:
                hid = np.maximum.reduce(nearer)[sub][..., None]
                rgb = own * (1 - hid) + rgb * hid
            else:
                rgb = own
        view = out[py0 - y0 : py1 - y0, px0 - x0 : px1 - x0]
        view *= 1 - a
        view += rgb
    frame = source.copy()
    frame[y0:y1, x0:x1] = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    return frame, roi
