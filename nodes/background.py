"""Clean background plate and part sprites: what lies behind the parts, and what they look like.

``background.plate``: per pixel, the temporal median over a bounded sample of frames of the pixels
no part covers (part outlines dilated by a margin); pixels no sampled frame uncovers are inpainted.
``sprites.extract``: each part's texture and alpha in its local frame (nodes/kinematics.py): texels
are taken from the frame where nearer parts hide the least of it, and texels hidden there are filled
from the next best frames.

Where parts are comes from the doll and a pose (forward kinematics): that works for a tracked doll
(``doll.build``'s doll + pose) and for synthetic truth alike. ``background.plate`` also accepts the
raw ``tracks`` (PartTracks) instead, since the plate needs only outlines, not the hierarchy.

Coordinates: image pixels (x right, y down), pixel centres at integer coordinates (OpenCV's
convention). Pose row r shows clip frame ``pose.start_frame + r`` of the video handle.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.kinematics import Doll, PoseTrajectory, forward_kinematics, world_transforms

SUBPIXEL_SHIFT = 4  # cv2 drawing: coordinates in 1/16 px
SUBPIXEL = 1 << SUBPIXEL_SHIFT


# --- masks ------------------------------------------------------------------------------------
def fill_polygons(
    shape: tuple[int, int], polygons: list[np.ndarray], value: int = 255, antialias: bool = False
) -> np.ndarray:
    """uint8 (H, W) mask of the union of polygons (image coordinates, sub-pixel accurate)."""
    import cv2

    mask = np.zeros(shape, np.uint8)
    pts = [np.round(np.asarray(p, np.float64) * SUBPIXEL).astype(np.int32) for p in polygons]
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    for p in pts:  # one call per polygon: a single call fills overlaps even-odd (holes)
        cv2.fillPoly(mask, [p], int(value), line, SUBPIXEL_SHIFT)
    return mask


def dilate(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """Dilate a uint8 mask by a disc of ``radius_px``."""
    import cv2

    r = int(np.ceil(radius_px))
    if r <= 0:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask, kernel)


def erode(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """Erode a uint8 mask by a disc of ``radius_px``."""
    import cv2

    r = int(np.ceil(radius_px))
    if r <= 0:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.erode(mask, kernel)


def cover_mask(
    shape: tuple[int, int], polygons: dict[str, np.ndarray], row: int, margin_px: float
) -> np.ndarray:
    """bool (H, W): pixels any part covers on pose row ``row``, dilated by ``margin_px``."""
    mask = fill_polygons(shape, [p[row] for p in polygons.values()])
    return dilate(mask, margin_px) > 0


def depth_from_occlusion(names: list[str], occlusion: np.ndarray) -> dict[str, int]:
    """Depth rank per part (0 = nearest) from PartTracks.occlusion (i seen in front of j)."""
    occ = np.asarray(occlusion, np.float64)
    in_front = occ.sum(1) - occ.sum(0)
    order = np.argsort(-in_front, kind="stable")
    return {names[i]: int(rank) for rank, i in enumerate(order)}


# --- plate ------------------------------------------------------------------------------------
def choose_plate_rows(
    polygons: dict[str, np.ndarray],
    shape: tuple[int, int],
    max_frames: int,
    extra_frames: int,
    margin_px: float,
) -> list[int]:
    """Pose rows to sample for the plate: ``max_frames`` evenly spaced, then up to ``extra_frames``
    chosen greedily to uncover pixels the even sample never sees (computed at 1/4 resolution)."""
    T = next(iter(polygons.values())).shape[0]
    rows = sorted(set(np.linspace(0, T - 1, min(max_frames, T)).round().astype(int).tolist()))
    if extra_frames <= 0 or T <= len(rows):
        return rows
    scale = 0.25
    small = (max(1, int(shape[0] * scale)), max(1, int(shape[1] * scale)))
    small_polys = {k: v * scale for k, v in polygons.items()}
    candidates = np.linspace(0, T - 1, min(T, 120)).round().astype(int)
    free = {
        int(r): ~cover_mask(small, small_polys, int(r), margin_px * scale + 1)
        for r in set(candidates.tolist()) | set(rows)
    }
    seen = np.zeros(small, bool)
    for r in rows:
        seen |= free[r]
    for _ in range(extra_frames):
        gains = {r: int((m & ~seen).sum()) for r, m in free.items() if r not in rows}
        if not gains:
            break
        best = max(gains, key=lambda r: (gains[r], -r))
        if gains[best] == 0:
            break
        rows.append(best)
        seen |= free[best]
    return sorted(rows)


def masked_median(samples: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel, per-channel median of uint8 samples (N, H, W, C) over valid (N, H, W) entries.

    Returns (median (H, W, C) uint8, count (H, W) of valid samples). Pixels with no valid sample
    get 0. The lower median is taken for an even count (a value that occurred, never a blend).
    """
    n = valid.sum(0)
    filled = np.where(valid[..., None], samples, np.uint8(255))
    filled.sort(axis=0)  # invalid entries (255) sort last; a valid 255 is the same value anyway
    index = np.clip((n - 1) // 2, 0, None)
    median = np.take_along_axis(filled, index[None, :, :, None], axis=0)[0]
    median[n == 0] = 0
    return median, n


def clean_plate(
    frames: list[np.ndarray],
    free: list[np.ndarray],
    inpaint_radius_px: float = 5.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Background plate (H, W, 3) uint8 from sampled frames and their bool free-pixel masks.

    Returns (plate, never_seen) where never_seen (H, W) bool marks the inpainted pixels.
    """
    import cv2

    median, count = masked_median(np.stack(frames), np.stack(free))
    never_seen = count == 0
    if never_seen.all():
        raise NodeError("background.plate: parts cover every pixel of every sampled frame")
    if never_seen.any():
        median = cv2.inpaint(
            median, never_seen.astype(np.uint8) * 255, float(inpaint_radius_px), cv2.INPAINT_TELEA
        )
    return median, never_seen


def sample_frames(video, rows: list[int], start_frame: int) -> list[np.ndarray]:
    """Decode the clip frames of pose rows ``rows`` in one streamed pass."""
    wanted = sorted(set(rows))
    lo, hi = start_frame + wanted[0], start_frame + wanted[-1] + 1
    keep = {start_frame + r for r in wanted}
    out = {}
    for i, frame in enumerate(video.frames(lo, hi), start=lo):
        if i in keep:
            out[i] = frame
    missing = keep - set(out)
    if missing:
        raise NodeError(
            f"video {video.path}: frames {sorted(missing)[:5]} could not be decoded "
            f"(clip has {video.frame_count} frames)"
        )
    return [out[start_frame + r] for r in rows]


def plate_from_polygons(
    video,
    polygons: dict[str, np.ndarray],
    start_frame: int,
    max_frames: int = 25,
    extra_frames: int = 8,
    margin_px: float = 4.0,
    inpaint_radius_px: float = 5.0,
) -> tuple[np.ndarray, dict]:
    """The plate of ``video`` given per-row world polygons; returns (plate, info)."""
    shape = (video.height, video.width)
    rows = choose_plate_rows(polygons, shape, max_frames, extra_frames, margin_px)
    frames = sample_frames(video, rows, start_frame)
    free = [~cover_mask(shape, polygons, r, margin_px) for r in rows]
    plate, never_seen = clean_plate(frames, free, inpaint_radius_px)
    info = {
        "rows": rows,
        "inpainted_fraction": float(never_seen.mean()),
        "margin_px": margin_px,
    }
    return plate, info


# A part's outline is drawn a little loose, so its rim holds the wall behind it: rim pixels this
# like the clean plate (grey levels, largest channel; codec noise is ~4) are that wall, not
# the part, and are left out at the new place; fully left out at PLATE_ALIKE, kept from UNLIKE.
RIM_BAND_PX = 8.0
PLATE_ALIKE, PLATE_UNLIKE = 6.0, 16.0
_LIKENESS = np.clip(
    (PLATE_UNLIKE - np.arange(256)) / (PLATE_UNLIKE - PLATE_ALIKE), 0.0, 1.0
).astype(np.float32)


def plate_likeness(
    source: np.ndarray, plate: np.ndarray, outline: np.ndarray, band_px: float = RIM_BAND_PX
) -> np.ndarray:
    """float32 (h, w) in [0, 1]: how much each pixel of uint8 BGR ``source`` looks like the uint8
    ``plate`` (1: within PLATE_ALIKE grey levels, largest channel; 0: PLATE_UNLIKE or more apart),
    counted only where the wall reaches in from outside the filled uint8 ``outline`` through such
    pixels, and at most ``band_px`` deep: a part's own pixels that look like the wall, further
    in, stay the part."""
    import cv2

    b, g, r = cv2.split(cv2.absdiff(source, plate))
    difference = cv2.max(cv2.max(b, g), r)
    alike = cv2.LUT(difference, _LIKENESS)
    # deeper than band_px (along the axes; a square erodes ~5x faster than a disc)
    side = 2 * int(round(band_px)) + 1
    alike[cv2.erode(outline, np.ones((side, side), np.uint8)) > 0] = 0.0
    wall = (alike > 0).astype(np.uint8)
    count, labels = cv2.connectedComponents(wall, connectivity=4)
    reached = np.zeros(count, bool)
    reached[labels[(outline == 0) & (wall > 0)]] = True
    reached[0] = False  # label 0: the pixels unlike the wall
    alike[~reached[labels]] = 0.0
    return alike


# --- sprites ----------------------------------------------------------------------------------
def sprite_frame(polygon_local: np.ndarray, pad_px: int) -> tuple[tuple[int, int], np.ndarray]:
    """Sprite size (w, h) and origin (u, v) = sprite pixel of local (0, 0) for a local polygon."""
    lo = np.floor(polygon_local.min(0)) - pad_px
    hi = np.ceil(polygon_local.max(0)) + pad_px
    size = (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)
    return size, -lo


def sprite_to_image(R: np.ndarray, t: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """2x3 matrix mapping sprite pixels to image pixels for a part at world transform (R, t)."""
    M = np.empty((2, 3))
    M[:, :2] = R
    M[:, 2] = t - R @ origin
    return M


def part_speed(polygons: np.ndarray) -> np.ndarray:
    """(T,) largest vertex displacement per frame (px/frame, central differences) of (T, K, 2)."""
    if len(polygons) < 2:
        return np.zeros(len(polygons))
    step = np.linalg.norm(np.gradient(polygons, axis=0), axis=2)
    return step.max(1)


# a frame's texels show the part as on the first row when their median grey differs by at most
# this (grey levels): measured on the real bauble, 2-6 at the swing's end on the first frame's
# side, 19 at the other end (the light); on the wave's misplaced arms 25-110
SAME_TEXELS_GREY = 12.0


def texel_disagreement(
    video,
    start_frame: int,
    rows: np.ndarray,
    world: dict[str, tuple[np.ndarray, np.ndarray]],
    plans: dict[str, dict],
    seen: dict[str, dict[int, np.ndarray]],
) -> tuple[dict[str, dict[int, float]], dict[str, dict[int, np.ndarray]]]:
    """Per part, per candidate pose row: the median |grey - grey on rows[0]| (grey levels) of the
    part's texels visible on both (``seen``), sampled into its sprite frame by the pose
    (``world``); NaN where they share under half the part. Also, per part and row, the frame's
    BGR texels in the sprite frame (bicubic: what a sprite is made of), so that the chosen rows
    need no second decode. One streamed pass over the clip."""
    import cv2

    wanted = {start_frame + int(r): int(r) for r in rows}
    first: dict[str, np.ndarray] = {}
    out: dict[str, dict[int, float]] = {name: {} for name in plans}
    colour: dict[str, dict[int, np.ndarray]] = {name: {} for name in plans}
    lo, hi = min(wanted), max(wanted) + 1
    for i, frame in enumerate(video.frames(lo, hi), start=lo):
        if i not in wanted:
            continue
        r = wanted[i]
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
        for name, plan in plans.items():
            R, t = world[name]
            M = sprite_to_image(R[r], t[r], plan["origin"])
            colour[name][r] = cv2.warpAffine(
                frame,
                M,
                plan["size"],
                flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_REPLICATE,
            )
            texels = cv2.warpAffine(
                grey,
                M,
                plan["size"],
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_REPLICATE,
            )
            if name not in first:
                first[name] = texels
            both = seen[name][r] & seen[name][int(rows[0])]
            if both.sum() < 0.5 * plan["inside"].sum():
                out[name][r] = float("nan")
            else:
                out[name][r] = float(np.median(np.abs(texels - first[name])[both]))
    return out, colour


def extract_sprites(
    video,
    doll: Doll,
    pose: PoseTrajectory,
    max_frames: int = 6,
    candidates: int = 120,
    pad_px: int = 4,
    occluder_margin_px: float = 2.0,
    matte_frames: int = 0,
    matte_band_px: float = 5.0,
    matte_threshold: float = 25.0,
    plate: np.ndarray | None = None,
) -> tuple[dict[str, dict], dict]:
    """Each part's BGRA sprite in its local frame, from the least occluded frames (of those, the
    least moving among the frames whose texels look as on the pose's first row).

    For every part, candidate rows are ranked by how many of its texels are visible (inside the
    image, not under a nearer part dilated by ``occluder_margin_px``); texels are taken greedily
    from up to ``max_frames`` frames (each adding the most still-missing texels). Texels never
    visible are inpainted and counted in the returned info (``coverage`` per part). With the
    clean ``plate`` (uint8 BGR, the clip's size), the wall a loose outline holds on the frame a
    texel comes from is left out of the alpha (``plate_likeness``).
    """
    import cv2

    T = len(pose)
    world = world_transforms(doll, pose.values, pose.columns)
    polys = forward_kinematics(doll, pose)
    rows = np.unique(np.linspace(0, T - 1, min(T, candidates)).round().astype(int))
    H, W = video.height, video.width

    plans: dict[str, dict] = {}
    seen: dict[str, dict[int, np.ndarray]] = {}
    for part in doll.parts:
        (sw, sh), origin = sprite_frame(part.polygon, pad_px)
        inside = fill_polygons((sh, sw), [part.polygon + origin]) > 0
        if not inside.any():
            raise NodeError(f"part {part.name!r}: its polygon has no area (no texels to take)")
        R, t = world[part.name]
        nearer = [q for q in doll.parts if q.depth < part.depth]
        uu, vv = np.meshgrid(np.arange(sw, dtype=np.float64), np.arange(sh, dtype=np.float64))
        local = np.stack([uu - origin[0], vv - origin[1]], -1)
        visible = {}
        for r in rows:
            img = local @ R[r].T + t[r]
            ok = inside & (img[..., 0] >= 0) & (img[..., 0] <= W - 1)
            ok &= (img[..., 1] >= 0) & (img[..., 1] <= H - 1)
            if nearer:
                # nearer parts' outlines in this part's sprite pixels
                hidden = [(polys[q.name][r] - t[r]) @ R[r] + origin for q in nearer]
                ok &= ~(dilate(fill_polygons((sh, sw), hidden), occluder_margin_px) > 0)
            visible[int(r)] = ok
        seen[part.name] = visible
        plans[part.name] = {"size": (sw, sh), "origin": origin, "inside": inside}
    disagreement, colour = texel_disagreement(video, pose.start_frame, rows, world, plans, seen)
    for part in doll.parts:
        plan, visible = plans[part.name], seen[part.name]
        sw, sh = plan["size"]
        inside = plan["inside"]
        # among frames that show about as much (within 1% of the part), those whose texels look
        # as on the pose's first row (the outlines' frame: track.parts starts there): elsewhere
        # the pose is a tracker's, and a few px off on a thin part leave the sprite holding the
        # ground (wave_arms_frontal's 7 px arms, least moving where they hang along the torso
        # or cross overhead: there 15-36% of three arm sprites were dark skin, 25-110 grey
        # levels off the first row's; tests/test_wave_real.py); among those the frame where the
        # part moves least: the least motion blur (the real bauble's first frame is its fastest)
        speed = part_speed(polys[part.name])
        quantum = max(1, int(0.01 * inside.sum()))
        alike = {r: not d > SAME_TEXELS_GREY for r, d in disagreement[part.name].items()}
        chosen: list[int] = []
        have = np.zeros((sh, sw), bool)
        for _ in range(max_frames):
            gains = {r: int((m & ~have).sum()) for r, m in visible.items() if r not in chosen}
            if not gains:
                break
            best = max(
                gains, key=lambda r: (gains[r] // quantum, alike[r], -speed[r], gains[r], -r)
            )
            if gains[best] == 0:
                break
            chosen.append(best)
            have |= visible[best]
        plan["chosen"] = chosen
        plan["texels"] = {r: colour[part.name][r] for r in chosen}
        del colour[part.name]  # the rows not chosen: free them as we go
        plan["visible"] = {r: visible[r] for r in chosen}
        plan["matte_rows"] = []
        if matte_frames > 0:
            step = max(1, len(rows) // matte_frames)
            plan["matte_rows"] = [int(r) for r in rows[::step][:matte_frames]]
            plan["visible"].update({r: visible[r] for r in plan["matte_rows"]})

    needed = sorted({r for p in plans.values() for r in p["matte_rows"]})  # whole frames
    frames = (
        dict(zip(needed, sample_frames(video, needed, pose.start_frame), strict=True))
        if needed
        else {}
    )

    sprites: dict[str, dict] = {}
    info: dict[str, dict] = {}
    for part in doll.parts:
        plan = plans[part.name]
        sw, sh = plan["size"]
        origin = plan["origin"]
        R, t = world[part.name]
        texture = np.zeros((sh, sw, 3), np.uint8)
        have = np.zeros((sh, sw), bool)
        wall = np.zeros((sh, sw), np.float32)
        inside = plan["inside"]
        outline = inside.astype(np.uint8) * 255
        for r in plan["chosen"]:
            M = sprite_to_image(R[r], t[r], origin)
            flags = cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP
            warped = plan["texels"][r]
            take = plan["visible"][r] & ~have
            texture[take] = warped[take]
            if plate is not None:
                behind = cv2.warpAffine(
                    plate, M, (sw, sh), flags=flags, borderMode=cv2.BORDER_REPLICATE
                )
                alike = plate_likeness(warped, behind, outline)
                if not have.any():  # the anti-aliased edge just outside: as on the first frame
                    wall[~inside] = alike[~inside]
                wall[take] = alike[take]
            have |= take
        coverage = float((have & inside).sum() / inside.sum())
        if not have.any():
            raise NodeError(
                f"part {part.name!r}: never visible in any frame (outside the image or always "
                "behind nearer parts); no texture to take"
            )
        # Extend colours past the outline (and into never-seen texels) so that sampling at the
        # feathered edge never pulls in black.
        missing = ~have
        if missing.any():
            texture = cv2.inpaint(texture, missing.astype(np.uint8) * 255, 3, cv2.INPAINT_TELEA)
        alpha = fill_polygons((sh, sw), [part.polygon + origin], antialias=True)
        rim = matte_rim(
            texture,
            inside,
            {r: frames[r] for r in plan["matte_rows"]},
            plan["visible"],
            R,
            t,
            origin,
            matte_band_px,
            matte_threshold,
        )
        rim_fraction = float(rim.sum() / inside.sum())
        if 0 < rim_fraction < 0.5:  # more would mean the pose, not the outline, is off
            # the part's texels plus 1 px (its anti-aliased edge), softened
            region = dilate((inside & ~rim).astype(np.uint8) * 255, 1).astype(np.float32) / 255
            region *= cv2.GaussianBlur(region, (0, 0), 0.7)
            alpha = np.round(alpha * region).astype(np.uint8)
        else:
            rim_fraction = 0.0
        alpha = np.round(alpha * (1 - wall)).astype(np.uint8)
        sprites[part.name] = {
            "rgba": np.dstack([texture, alpha]),
            "origin": [float(origin[0]), float(origin[1])],
        }
        info[part.name] = {
            "rows": plan["chosen"],
            "coverage": round(coverage, 6),
            "matted_fraction": round(rim_fraction, 6),
            "wall_fraction": round(float(wall[inside].sum() / inside.sum()), 6),
        }
    return sprites, info


def matte_rim(
    texture: np.ndarray,
    inside: np.ndarray,
    frames: dict[int, np.ndarray],
    visible: dict[int, np.ndarray],
    R: np.ndarray,
    t: np.ndarray,
    origin: np.ndarray,
    band_px: float,
    threshold: float,
    min_piece_texels: int = 40,
) -> np.ndarray:
    """bool (h, w): texels inside the outline, within ``band_px`` of it, that are not the part.

    A part is rigid, so in its own frame its texels look the same on every frame; what the outline
    took in by mistake (background or a farther part around a thin rod) changes as the part moves.
    A texel is matted out when it differs from the sprite texture by more than ``threshold``
    (grey levels, largest channel) on more than 60% of the frames where it is visible (at least
    four). Only texels connected to the outside through such texels count (never interior holes);
    crumbs left between matted texels (pieces under ``min_piece_texels`` cut off from the part's
    interior) go too.
    """
    import cv2

    sh, sw = inside.shape
    differs = np.zeros((sh, sw), np.int32)
    seen = np.zeros((sh, sw), np.int32)
    tex = texture.astype(np.int16)
    for r, frame in frames.items():
        warped = cv2.warpAffine(
            frame,
            sprite_to_image(R[r], t[r], origin),
            (sw, sh),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
        vis = visible[r]
        differs += vis & (np.abs(warped.astype(np.int16) - tex).max(2) > threshold)
        seen += vis
    band = inside & (dilate((~inside).astype(np.uint8) * 255, band_px) > 0)
    candidate = band & (seen >= 4) & (differs * 10 > 6 * seen)
    # keep only what touches the outside (flood from the sprite's transparent margin)
    grow = (~inside).astype(np.uint8)
    reach = candidate.astype(np.uint8)
    count, labels = cv2.connectedComponents(np.maximum(grow, reach), connectivity=4)
    outside_labels = np.unique(labels[~inside])
    rim = candidate & np.isin(labels, outside_labels)
    # what is left in the band after matting: open it (crumbs of the background between matted
    # texels) and drop pieces cut off from the interior
    keep = (inside & ~rim).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    opened = cv2.morphologyEx(keep, cv2.MORPH_OPEN, kernel) > 0
    keep = (keep > 0) & (opened | ~band)
    count, labels = cv2.connectedComponents(keep.astype(np.uint8), connectivity=8)
    sizes = np.bincount(labels[keep], minlength=count)
    anchored = set(np.unique(labels[inside & ~band & keep]).tolist())
    if count > 1:
        anchored.add(int(np.argmax(sizes[1:]) + 1))  # a part thinner than the band
    big = {i for i in range(1, count) if sizes[i] >= min_piece_texels}
    keep &= np.isin(labels, sorted((anchored | big) - {0}))
    return inside & ~keep


# --- node wrappers ----------------------------------------------------------------------------
class PlateParams(BaseModel):
    max_frames: int = Field(
        25,
        ge=3,
        le=101,
        description="frames sampled evenly for the per-pixel median",
        json_schema_extra={"unit": "frames"},
    )
    extra_frames: int = Field(
        8,
        ge=0,
        le=50,
        description="further frames chosen to uncover pixels the even sample never sees",
        json_schema_extra={"unit": "frames"},
    )
    margin_px: float = Field(
        4.0,
        ge=0,
        le=50,
        description="part outlines are dilated by this before sampling",
        json_schema_extra={"unit": "px"},
    )
    inpaint_radius_px: float = Field(
        5.0,
        ge=1,
        le=50,
        description="inpainting radius for pixels no sample uncovers",
        json_schema_extra={"unit": "px"},
    )


def _polygons_for(video, tracks, doll, pose) -> tuple[dict[str, np.ndarray], int]:
    if doll is not None and pose is not None:
        polygons, start = forward_kinematics(doll, pose), pose.start_frame
    elif tracks is not None:
        polygons = {n: tracks.polygons(n) for n in tracks.names}
        start = tracks.start_frame
    else:
        raise NodeError("background.plate: wire either `tracks`, or both `doll` and `pose`")
    T = next(iter(polygons.values())).shape[0]
    if start + T > video.frame_count:
        raise NodeError(
            f"background.plate: the part outlines cover clip frames {start}..{start + T - 1} but "
            f"video {video.path} has {video.frame_count} frames"
        )
    return polygons, start


@node(
    "background.plate",
    version=1,
    params=PlateParams,
    inputs={"video": "Video", "tracks": "PartTracks", "doll": "Doll", "pose": "PoseTrajectory"},
    outputs={"image": "Image"},
    optional_inputs=("tracks", "doll", "pose"),
)
def run_plate(ctx, params: PlateParams, video, tracks=None, doll=None, pose=None):
    """Clean plate: temporal median of the pixels no part covers, inpainting the never uncovered.

    Where parts are: `doll` + `pose` (forward kinematics) or else `tracks`.
    """
    from nodes.types import Image

    polygons, start = _polygons_for(video, tracks, doll, pose)
    plate, info = plate_from_polygons(
        video,
        polygons,
        start,
        params.max_frames,
        params.extra_frames,
        params.margin_px,
        params.inpaint_radius_px,
    )
    ctx.log(
        f"plate from {len(info['rows'])} frames; {100 * info['inpainted_fraction']:.1f}% of "
        "pixels never uncovered (inpainted)"
    )
    return {"image": Image(plate)}


class SpriteParams(BaseModel):
    max_frames: int = Field(
        6,
        ge=1,
        le=50,
        description="at most this many frames contribute texels to one part",
        json_schema_extra={"unit": "frames"},
    )
    candidates: int = Field(
        120,
        ge=1,
        le=2000,
        description="frames (evenly spaced) considered per part",
        json_schema_extra={"unit": "frames"},
    )
    pad_px: int = Field(
        4,
        ge=1,
        le=64,
        description="sprite margin around the part outline (room for feathering)",
        json_schema_extra={"unit": "px"},
    )
    occluder_margin_px: float = Field(
        2.0,
        ge=0,
        le=20,
        description="nearer parts' outlines are dilated by this when judging "
        "which texels are visible",
        json_schema_extra={"unit": "px"},
    )
    matte_frames: int = Field(
        0,
        ge=0,
        le=60,
        description="frames used to matte the outline's rim by rigidity (texels "
        "that change as the part moves are not the part); 0 = off, use the outline as is",
        json_schema_extra={"unit": "frames"},
    )


@node(
    "sprites.extract",
    version=3,
    params=SpriteParams,
    inputs={"video": "Video", "doll": "Doll", "pose": "PoseTrajectory", "plate": "Image"},
    outputs={"sprites": "Sprites"},
    optional_inputs=("plate",),
)
def run_sprites(ctx, params: SpriteParams, video, doll, pose, plate=None):
    """Each part's texture and alpha in its local frame, from frames where nothing covers it;
    with the clean `plate`, the wall a loose outline holds is left out of the alpha."""
    from nodes.types import Sprites

    if pose.start_frame + len(pose) > video.frame_count:
        raise NodeError(
            f"sprites.extract: pose rows cover clip frames {pose.start_frame}.."
            f"{pose.start_frame + len(pose) - 1} but video {video.path} has "
            f"{video.frame_count} frames"
        )
    if plate is not None and plate.pixels.shape[:2] != (video.height, video.width):
        raise NodeError(
            f"sprites.extract: plate is {plate.pixels.shape[1]}x{plate.pixels.shape[0]} but "
            f"video {video.path} is {video.width}x{video.height}"
        )
    parts, info = extract_sprites(
        video,
        doll,
        pose,
        params.max_frames,
        params.candidates,
        params.pad_px,
        params.occluder_margin_px,
        params.matte_frames,
        plate=None if plate is None else np.ascontiguousarray(plate.pixels[..., :3]),
    )
    for name, i in info.items():
        if i["coverage"] < 0.999:
            ctx.log(
                f"part {name!r}: {100 * (1 - i['coverage']):.1f}% of texels never seen (inpainted)"
            )
    return {"sprites": Sprites(parts, meta={"parts": info})}
