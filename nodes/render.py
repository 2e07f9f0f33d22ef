"""The compositor: re-render a clip with its parts at a new pose, deformations and overlays.

Every output frame starts from the source frame. Parts whose pose (and deformation) differ from
the source pose are *changed*: where they were (outline dilated by ``erase_margin_px``, feathered)
the clean plate shows; then, inside one region of interest around everything that changed, every
part is drawn back to front (largest depth first) at the new pose, with overlay strokes drawn just
before the part of their depth so nearer parts hide them. Changed parts come from their sprites
(bent, then affine-deformed in local coordinates: the Deformation contract in nodes/types.py);
unchanged parts keep their own source pixels except where a changed nearer part hid them (there:
sprite). Outside the region of interest the source frame passes through untouched, so a pose equal
to the source pose reproduces the input exactly and the cost is proportional to what changed.

Deformation (local coordinates of the part, axis a from the pivot, lateral n = a turned by +90 deg
in the kinematics convention, n = (-a_y, a_x)): a point at s = x.a along the axis moves by
``bend * (s / length)^2`` along n, then ``affine`` (2x3) applies. Both are exactly invertible, so
sprites are sampled with an inverse map (cv2.remap); a rigid part uses cv2.warpAffine.

Coordinates: image pixels (x right, y down), pixel centres at integers. Pose row r shows clip frame
``pose.start_frame + r``; Overlay frame f is row f of the pose it was made from
(``overlay.meta["start_frame"]`` gives that pose's first clip frame, default the new pose's).
Frames are streamed one at a time: memory does not grow with clip length.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, OutputFile, node
from nodes.background import SUBPIXEL, SUBPIXEL_SHIFT, dilate, erode, fill_polygons
from nodes.kinematics import Doll, PoseTrajectory, world_transforms


# --- sprites and deformation ------------------------------------------------------------------
@dataclass
class PreparedSprite:
    """A part's sprite as premultiplied float32 BGRA (alpha in [0, 1]), with its local geometry."""

    name: str
    depth: int
    order: int
    premul: np.ndarray
    origin: np.ndarray
    polygon: np.ndarray  # local
    outline: np.ndarray  # local polygon densified (for bounds under bending)


def densify(polygon: np.ndarray, step_px: float = 6.0) -> np.ndarray:
    """Closed polygon resampled so no edge is longer than ``step_px``."""
    out = []
    for a, b in zip(polygon, np.roll(polygon, -1, 0), strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_px)))
        out.append(a + (b - a) * (np.arange(n) / n)[:, None])
    return np.concatenate(out)


def prepare_sprites(doll: Doll, sprites: dict[str, dict]) -> dict[str, PreparedSprite]:
    out = {}
    for order, part in enumerate(doll.parts):
        if part.name not in sprites:
            raise NodeError(
                f"part {part.name!r}: no sprite (sprites has {sorted(sprites)}); wire "
                "sprites.extract from the same doll"
            )
        rgba = np.asarray(sprites[part.name]["rgba"])
        if rgba.ndim != 3 or rgba.shape[2] != 4:
            raise NodeError(f"part {part.name!r}: sprite must be (h, w, 4) BGRA, got {rgba.shape}")
        a = rgba[..., 3:4].astype(np.float32) / 255.0
        premul = np.concatenate([rgba[..., :3].astype(np.float32) * a, a], axis=2)
        out[part.name] = PreparedSprite(
            part.name,
            int(part.depth),
            order,
            np.ascontiguousarray(premul),
            np.asarray(sprites[part.name]["origin"], np.float64),
            part.polygon,
            densify(part.polygon),
        )
    return out


@dataclass
class PartDeformation:
    """One frame's deformation of one part (local coordinates)."""

    axis: np.ndarray
    length: float
    bend: float
    affine: np.ndarray  # (2, 3)

    @property
    def normal(self) -> np.ndarray:
        return np.array([-self.axis[1], self.axis[0]])

    def is_identity(self, extent_px: float, tol_px: float) -> bool:
        """True when no point within ``extent_px`` of the pivot moves by ``tol_px`` or more."""
        lin = self.affine[:, :2] - np.eye(2)
        moved = abs(self.bend) * (extent_px / self.length) ** 2
        moved += np.abs(lin).sum(1).max() * extent_px + np.abs(self.affine[:, 2]).max()
        return moved < tol_px

    def forward(self, local: np.ndarray) -> np.ndarray:
        """Undeformed local points (..., 2) -> deformed local points."""
        s = local @ self.axis
        bent = local + (self.bend * (s / self.length) ** 2)[..., None] * self.normal
        return bent @ self.affine[:, :2].T + self.affine[:, 2]

    def inverse(self, local: np.ndarray) -> np.ndarray:
        """Deformed local points (..., 2) -> undeformed (the exact inverse of ``forward``)."""
        A = self.affine[:, :2]
        bent = (local - self.affine[:, 2]) @ np.linalg.inv(A).T
        s = bent @ self.axis  # bending moves points along n only, so s is unchanged
        return bent - (self.bend * (s / self.length) ** 2)[..., None] * self.normal


def deformation_rows(deformation, part: str, rows: int) -> tuple[dict, int] | None:
    if deformation is None or part not in deformation.parts:
        return None
    d = deformation.parts[part]
    bend = np.asarray(d["bend"], np.float64).reshape(-1)
    affine = np.asarray(d["affine"], np.float64).reshape(-1, 2, 3)
    if len(bend) != len(affine):
        raise NodeError(
            f"part {part!r}: deformation has {len(bend)} bend rows but {len(affine)} affine rows"
        )
    axis = np.asarray(d["axis"], np.float64).reshape(2)
    norm = np.linalg.norm(axis)
    length = float(d["length"])
    if norm == 0:
        raise NodeError(f"part {part!r}: deformation axis must be non-zero")
    if length <= 0:  # a part with no extent along its axis cannot bend
        length, bend = 1.0, np.zeros_like(bend)
    return {"axis": axis / norm, "length": length, "bend": bend, "affine": affine}, len(bend)


# --- strokes ----------------------------------------------------------------------------------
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


# --- one frame --------------------------------------------------------------------------------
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
    import cv2

    if pf.deformation is None:
        M = np.empty((2, 3))
        M[:, :2] = pf.R_new
        M[:, 2] = pf.t_new - pf.R_new @ sprite.origin - (x0, y0)
        return cv2.warpAffine(
            sprite.premul,
            M,
            (w, h),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(0, 0, 0, 0),
        )
    if local is None:
        local = _deformed_local(pf, x0, y0, w, h)
    maps = (local + sprite.origin).astype(np.float32)
    return cv2.remap(
        sprite.premul,
        maps[..., 0],
        maps[..., 1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0, 0),
    )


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

    ``src_rgba`` (ROI of the source, float32 BGRA): colour premultiplied by where the part is
    visible in the source, that visibility in the alpha channel. Returns it warped into the box at
    (x0, y0) of the new pose, float32 (h, w, 4).
    """
    import cv2

    ox, oy = roi_origin
    if pf.deformation is None:
        A = pf.R_new @ pf.R_src.T
        M = np.empty((2, 3))
        M[:, :2] = A
        M[:, 2] = A @ (ox, oy) + pf.t_new - A @ pf.t_src - (x0, y0)
        return cv2.warpAffine(
            src_rgba,
            M,
            (w, h),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(0, 0, 0, 0),
        )
    if local is None:
        local = _deformed_local(pf, x0, y0, w, h)
    maps = (local @ pf.R_src.T + pf.t_src - (ox, oy)).astype(np.float32)
    return cv2.remap(
        src_rgba,
        maps[..., 0],
        maps[..., 1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0, 0),
    )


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
            nearer = [src_outline[n] for n in parts if sprites[n].depth < sprites[name].depth]
            seen = fill_polygons((h, w), [src_outline[name] - (x0, y0)])
            seen = erode(seen, 1.0)
            if nearer:
                hidden = fill_polygons((h, w), [p - (x0, y0) for p in nearer])
                seen[dilate(hidden, settings.erase_margin_px) > 0] = 0
            vis = seen.astype(np.float32)[..., None] / 255.0
            live = _live_layer(
                np.concatenate([src_roi * vis, vis], axis=2),
                sprites[name],
                pf,
                (x0, y0),
                *box,
                local=local,
            )
            rgb = a * live[..., :3] + (1 - live[..., 3:4]) * rgb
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


# --- a whole clip -----------------------------------------------------------------------------
def _rows_for(pose: PoseTrajectory, clip_frame: int, what: str) -> int:
    r = clip_frame - pose.start_frame
    if not 0 <= r < len(pose):
        raise NodeError(
            f"{what}: has no row for clip frame {clip_frame} (it covers frames "
            f"{pose.start_frame}..{pose.start_frame + len(pose) - 1})"
        )
    return r


def plan_parts(
    doll: Doll,
    sprites: dict[str, PreparedSprite],
    pose: PoseTrajectory,
    source_pose: PoseTrajectory,
    deformation=None,
    still_tolerance_px: float = 0.25,
    full_redraw: bool = False,
):
    """Per output row: {part: PartFrame}. A generator (one row at a time)."""
    for col in doll.pose_columns():
        for p, what in ((pose, "pose"), (source_pose, "source_pose")):
            if col not in p.columns:
                raise NodeError(f"{what}: no column {col!r} for the doll (has {p.columns})")
    new_w = world_transforms(doll, pose.values, pose.columns)
    src_w = world_transforms(doll, source_pose.values, source_pose.columns)
    deform = {}
    d_start = pose.start_frame
    if deformation is not None:
        d_start = int(deformation.meta.get("start_frame", pose.start_frame))
        for part in doll.parts:
            rows = deformation_rows(deformation, part.name, len(pose))
            if rows is not None:
                deform[part.name] = rows[0]
    for r in range(len(pose)):
        clip = pose.start_frame + r
        s = _rows_for(source_pose, clip, "source_pose")
        frame = {}
        for part in doll.parts:
            sp = sprites[part.name]
            Rn, tn = new_w[part.name][0][r], new_w[part.name][1][r]
            Rs, ts = src_w[part.name][0][s], src_w[part.name][1][s]
            pdef = None
            if part.name in deform:
                d = deform[part.name]
                k = clip - d_start
                if 0 <= k < len(d["bend"]):
                    pdef = PartDeformation(
                        d["axis"], d["length"], float(d["bend"][k]), d["affine"][k]
                    )
                    extent = float(np.linalg.norm(sp.polygon, axis=1).max())
                    if pdef.is_identity(extent, 0.05):
                        pdef = None
            moved = np.abs(sp.polygon @ (Rn - Rs).T + (tn - ts)).max()
            changed = full_redraw or pdef is not None or moved >= still_tolerance_px
            frame[part.name] = PartFrame(Rs, ts, Rn, tn, pdef, bool(changed))
        yield clip, frame


class ThreadedWriter:
    """A VideoWriter fed through a short queue by a worker thread, so H.264 encoding (which runs
    outside the GIL) overlaps decoding and compositing. At most ``depth`` frames wait in memory."""

    def __init__(self, path: Path, fps: float, width: int, height: int, crf: int, depth: int = 3):
        import queue
        import threading

        from nodes.video import VideoWriter

        self._writer = VideoWriter(path, fps, width, height, crf)
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            frame = self._queue.get()
            if frame is None:
                return
            if self._error is None:
                try:
                    self._writer.write(frame)
                except BaseException as exc:  # re-raised in the caller's thread
                    self._error = exc

    def write(self, frame: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(frame)

    @property
    def frames_written(self) -> int:
        return self._writer.frames_written

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._writer.close()
        if self._error is not None:
            raise self._error

    def __enter__(self) -> ThreadedWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def contact_sheet(thumbs: list[tuple[int, np.ndarray]], columns: int = 4) -> np.ndarray:
    """A grid of (frame number, BGR thumbnail) with the frame number under each, on dark grey."""
    import cv2

    th, tw = thumbs[0][1].shape[:2]
    label, gap = 18, 6
    rows = (len(thumbs) + columns - 1) // columns
    sheet = np.full((gap + rows * (th + label + gap), gap + columns * (tw + gap), 3), 32, np.uint8)
    for i, (frame_no, img) in enumerate(thumbs):
        r, c = divmod(i, columns)
        y, x = gap + r * (th + label + gap), gap + c * (tw + gap)
        sheet[y : y + th, x : x + tw] = img
        cv2.putText(
            sheet,
            f"frame {frame_no}",
            (x + 2, y + th + 13),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (220, 220, 220),
            1,
            cv2.LINE_AA,
        )
    return sheet


def render_clip(
    video,
    doll: Doll,
    pose: PoseTrajectory,
    source_pose: PoseTrajectory,
    out_path: Path,
    plate: np.ndarray | None = None,
    sprites: dict[str, dict] | None = None,
    overlays: list | None = None,
    deformation=None,
    side_by_side_path: Path | None = None,
    contact_frames: int = 0,
    crf: int = 18,
    still_tolerance_px: float = 0.25,
    settings: CompositeSettings | None = None,
    full_redraw: bool = False,
    progress=None,
) -> dict:
    """Render every row of ``pose`` to ``out_path`` (H.264 MP4); returns stats and thumbnails.

    ``plate``/``sprites`` are computed from ``video`` + ``source_pose`` when not given.
    """
    import time

    import cv2

    from nodes.background import extract_sprites, plate_from_polygons
    from nodes.kinematics import forward_kinematics

    settings = settings or CompositeSettings()
    if full_redraw:  # checking sprites: every part from its sprite, no live pixels
        settings = CompositeSettings(settings.erase_margin_px, settings.feather_px, False)
    if pose.start_frame + len(pose) > video.frame_count or pose.start_frame < 0:
        raise NodeError(
            f"pose: rows cover clip frames {pose.start_frame}..{pose.start_frame + len(pose) - 1}"
            f" but video {video.path} has {video.frame_count} frames"
        )
    if sprites is None:
        sprites, _ = extract_sprites(video, doll, source_pose)
    prepared = prepare_sprites(doll, sprites)
    if plate is not None and plate.shape[:2] != (video.height, video.width):
        raise NodeError(
            f"plate is {plate.shape[1]}x{plate.shape[0]} but video {video.path} is "
            f"{video.width}x{video.height}"
        )
    strokes = strokes_by_frame(overlays or [], pose.start_frame)
    plan = list(
        plan_parts(doll, prepared, pose, source_pose, deformation, still_tolerance_px, full_redraw)
    )
    any_change = any(pf.changed for _, fr in plan for pf in fr.values())
    if any_change and plate is None:
        plate, _ = plate_from_polygons(
            video, forward_kinematics(doll, source_pose), source_pose.start_frame
        )
    plate_f = None if plate is None else np.ascontiguousarray(plate[..., :3])

    T = len(pose)
    sheet_rows = set()
    if contact_frames > 0:
        sheet_rows = set(np.linspace(0, T - 1, min(contact_frames, T)).round().astype(int).tolist())
    thumb_w = min(320, video.width)
    thumb_h = max(1, int(round(video.height * thumb_w / video.width)))
    thumbs = []
    rerendered = 0
    roi_area = 0
    written = 0
    composite_s = 0.0
    W, H = video.width, video.height
    sbs = ThreadedWriter(side_by_side_path, video.fps, 2 * W, H, crf) if side_by_side_path else None
    try:
        with ThreadedWriter(out_path, video.fps, W, H, crf) as writer:
            frames = video.frames(pose.start_frame, pose.start_frame + T)
            for r, ((clip, parts), source) in enumerate(zip(plan, frames, strict=False)):
                t0 = time.perf_counter()
                frame, roi = composite_frame(
                    source, plate_f, prepared, parts, strokes.get(clip, []), settings
                )
                composite_s += time.perf_counter() - t0
                writer.write(frame)
                written += 1
                if sbs is not None:
                    sbs.write(np.hstack([source, frame]))
                if roi is not None:
                    rerendered += 1
                    roi_area += (roi[2] - roi[0]) * (roi[3] - roi[1])
                if r in sheet_rows:
                    thumbs.append(
                        (clip, cv2.resize(frame, (thumb_w, thumb_h), interpolation=cv2.INTER_AREA))
                    )
                if progress is not None:
                    progress(r + 1, T)
    finally:
        if sbs is not None:
            sbs.close()
    if written != T:
        raise NodeError(f"video {video.path}: decoded {written} of the {T} frames the pose needs")
    return {
        "frames": T,
        "rerendered_frames": rerendered,
        "composite_s": composite_s,
        "mean_roi_fraction": roi_area / max(1, T) / (W * H),
        "thumbs": thumbs,
    }


# --- node wrapper -----------------------------------------------------------------------------
class RenderParams(BaseModel):
    path: OutputFile | None = Field(
        None,
        description="where to write the rendered MP4 (H.264, yuv420p); none: cache only",
        json_schema_extra={"unit": "path"},
    )
    side_by_side: OutputFile | None = Field(
        None,
        description="also write original | rendered side by side to this MP4",
        json_schema_extra={"unit": "path"},
    )
    contact_sheet: OutputFile | None = Field(
        None,
        description="also write a PNG grid of evenly spaced rendered frames",
        json_schema_extra={"unit": "path"},
    )
    contact_frames: int = Field(
        12,
        ge=1,
        le=64,
        description="frames on the contact sheet",
        json_schema_extra={"unit": "frames"},
    )
    crf: int = Field(
        18,
        ge=0,
        le=51,
        description="H.264 quality (constant rate factor; lower is better)",
        json_schema_extra={"unit": "1"},
    )
    still_tolerance_px: float = Field(
        0.25,
        ge=0,
        le=5,
        description="a part that moves less than this from its source pose keeps its own pixels",
        json_schema_extra={"unit": "px"},
    )
    erase_margin_px: float = Field(
        3.0,
        ge=0,
        le=30,
        description="a moved part's old outline is dilated by this before the plate replaces it",
        json_schema_extra={"unit": "px"},
    )
    feather_px: float = Field(
        1.0,
        ge=0,
        le=10,
        description="softness of the seam between plate and source pixels",
        json_schema_extra={"unit": "px"},
    )
    live_texture: bool = Field(
        True,
        description="a moved part keeps the source frame's own pixels where the source shows it "
        "(same lighting, blur and grain as the footage); the sprite fills only what is hidden",
        json_schema_extra={"unit": ""},
    )
    full_redraw: bool = Field(
        False,
        description="draw every part from its sprite on every frame, even where the pose "
        "is unchanged (to check sprites; slower)",
        json_schema_extra={"unit": ""},
    )


@node(
    "render.video",
    version=1,
    params=RenderParams,
    inputs={
        "video": "Video",
        "doll": "Doll",
        "pose": "PoseTrajectory",
        "source_pose": "PoseTrajectory",
        "plate": "Image",
        "sprites": "Sprites",
        "streaks": "Overlay",
        "ghosts": "Overlay",
        "overlay": "Overlay",
        "deformation": "Deformation",
    },
    outputs={"video": "Video"},
    optional_inputs=("plate", "sprites", "streaks", "ghosts", "overlay", "deformation"),
)
def run_render(
    ctx,
    params: RenderParams,
    video,
    doll,
    pose,
    source_pose,
    plate=None,
    sprites=None,
    streaks=None,
    ghosts=None,
    overlay=None,
    deformation=None,
):
    """Re-render the clip with parts at `pose` (where they were: `source_pose`), plus cues.

    Wire `source_pose` to the pose the video shows (doll.pose). Plate and sprites are computed
    from the video when not wired. Writes an H.264 MP4 (and optionally a side-by-side MP4 and a
    contact-sheet PNG).
    """
    import cv2

    from engine.fsutil import atomic_output
    from engine.types import hash_file
    from nodes.video import Video

    out = Path(ctx.workdir) / "render.mp4"
    settings = CompositeSettings(params.erase_margin_px, params.feather_px, params.live_texture)
    sbs_tmp = Path(ctx.workdir) / "side_by_side.mp4" if params.side_by_side else None
    stats = render_clip(
        video,
        doll,
        pose,
        source_pose,
        out,
        plate=None if plate is None else plate.pixels,
        sprites=None if sprites is None else sprites.parts,
        overlays=[streaks, ghosts, overlay],
        deformation=deformation,
        side_by_side_path=sbs_tmp,
        contact_frames=params.contact_frames if params.contact_sheet else 0,
        crf=params.crf,
        still_tolerance_px=params.still_tolerance_px,
        settings=settings,
        full_redraw=params.full_redraw,
        progress=lambda done, total: ctx.progress(done, total, "rendering"),
    )
    if params.path:
        with atomic_output(params.path) as tmp:
            import shutil

            shutil.copyfile(out, tmp)
        ctx.log(f"wrote {params.path}")
    if sbs_tmp is not None:
        with atomic_output(params.side_by_side) as tmp:
            import shutil

            shutil.move(sbs_tmp, tmp)
        ctx.log(f"wrote {params.side_by_side}")
    if params.contact_sheet and stats["thumbs"]:
        ok, buf = cv2.imencode(".png", contact_sheet(stats["thumbs"]))
        if not ok:
            raise NodeError(f"contact_sheet {params.contact_sheet}: cannot encode PNG")
        with atomic_output(params.contact_sheet) as tmp:
            tmp.write_bytes(buf.tobytes())
        ctx.log(f"wrote {params.contact_sheet}")
    ctx.log(
        f"rendered {stats['frames']} frames; {stats['rerendered_frames']} re-composited, "
        f"mean region {100 * stats['mean_roi_fraction']:.1f}% of the frame"
    )
    result = Video(
        path=out,
        fps=video.fps,
        width=video.width,
        height=video.height,
        frame_count=stats["frames"],
        content_hash=hash_file(out),
        owned=True,
    )
    return {"video": result}
