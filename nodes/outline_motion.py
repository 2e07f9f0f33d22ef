"""snake.refine: each part's outline moved to where the pixels stop moving with the part.

snake.fit places a boundary from one frame's gradient. Once track.parts knows each part's
motion, every later frame is a second look: carried back into the first frame's coordinates by
the part's own transform, a frame shows the part's pixels in place and everything around it
(background, other parts) moving. The per-pixel spread of those warped frames about their
median is the noise level inside the part and larger outside it wherever what lies behind is
textured; the boundary is where the spread crosses half-way between the two. That measurement's
errors are unlike the gradient's (which a blotch next to the edge displaces), so the two are
averaged; where the motion puts the boundary well inside the fit, it is taken as it is (pixels
that do not move with the part are not the part, while pixels outside it may move with it).
Coordinates: first-frame image px, pixel (i, j) centred on (x, y) = (j, i), as
everywhere (docs/snake.md "Refined by motion").
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import networkx as nx
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from engine.registry import NodeError, node
from nodes.depth_cues import depth_graph
from nodes.geometry import polygon_area, resample_closed
from nodes.snake_geometry import bilinear, simplify
from nodes.snake_offset import bridge_fill, circular_interp, smooth_normals
from nodes.types import PartTracks

GREY_WEIGHTS = np.array([0.114, 0.587, 0.299], np.float32)  # BGR -> luma (BT.601)


class RefineParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    weight: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="share of the motion boundary in the result (the rest: the fitted outline)",
        json_schema_extra={"unit": "1"},
    )
    max_frames: int = Field(
        40,
        ge=5,
        le=1000,
        description="at most this many of a part's found frames, evenly spaced, are compared",
        json_schema_extra={"unit": "frames"},
    )
    min_found: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="a part found on a smaller share of the frames (its poses are doubtful) is "
        "left as fitted",
        json_schema_extra={"unit": "1"},
    )
    reach: float = Field(
        5.0,
        gt=1.0,
        le=20.0,
        description="the boundary is looked for this far either side of the outline",
        json_schema_extra={"unit": "px"},
    )
    min_contrast: float = Field(
        4.0,
        gt=0.0,
        le=255.0,
        description="spread outside minus inside a point needs to be measured there",
        json_schema_extra={"unit": "grey levels"},
    )
    max_shift_out: float = Field(
        1.5,
        gt=0.0,
        le=20.0,
        description="a point measured farther than this outside the outline is not used (what "
        "lies outside a part can move with it too: a neighbour near their joint, the floor under "
        "a planted foot, a flat wall)",
        json_schema_extra={"unit": "px"},
    )
    max_shift_in: float = Field(
        4.0,
        gt=0.0,
        le=20.0,
        description="a point measured farther than this inside the outline is not used",
        json_schema_extra={"unit": "px"},
    )
    full_shift_in: float = Field(
        2.5,
        gt=0.0,
        le=20.0,
        description="where the smoothed shift is inwards by more than max_shift_out, the "
        "outline moves by a share rising linearly from weight to 1 at this many px: pixels that "
        "do not move with the part are not the part",
        json_schema_extra={"unit": "px"},
    )
    window: int = Field(
        6,
        ge=1,
        le=50,
        description="running median of the shifts: +- this many outline points (1 px apart)",
        json_schema_extra={"unit": "points"},
    )
    hidden_length: float = Field(
        10.0,
        gt=0.0,
        le=200.0,
        description="over a stretch with no measurement the shift relaxes to 0 over this length",
        json_schema_extra={"unit": "px"},
    )

    @model_validator(mode="after")
    def _check(self) -> RefineParams:
        if self.full_shift_in <= self.max_shift_out:
            raise ValueError(
                f"need full_shift_in > max_shift_out, got {self.full_shift_in} and "
                f"{self.max_shift_out}"
            )
        return self


PROFILE_STEP = 0.25  # px between samples along a normal
LEVEL_BAND = 1.0  # px at each end of a profile whose median is the inside / outside level
MIN_FRAMES = 8  # frames a spread needs at the least
CROSSING_RUN = 1.0  # px the spread stays above its level outside a crossing and below inside
OCCLUDER_MARGIN = 2  # px a nearer part's polygon is grown by before its pixels are left out


def frames_to_compare(found: np.ndarray, max_frames: int) -> np.ndarray:
    """Rows (indices of ``found``, a (T,) bool) to compare: at most max_frames, evenly spaced."""
    rows = np.flatnonzero(found)
    if len(rows) <= max_frames:
        return rows
    return rows[np.round(np.linspace(0, len(rows) - 1, max_frames)).astype(int)]


def nearer_parts(names: list[str], occlusion: np.ndarray) -> dict[str, list[str]]:
    """Part -> the parts in front of it in the depth order doll.build takes (``depth_graph``:
    the votes' majority, cycles broken, and what lies in front of those), in ``names`` order."""
    graph = depth_graph(names, occlusion)
    return {b: [names[i] for i in sorted(nx.ancestors(graph, j))] for j, b in enumerate(names)}


def crop_box(polygon: np.ndarray, pad: float) -> tuple[np.ndarray, tuple[int, int]]:
    """(origin (2,) px, (width, height)) of the first-frame box around a polygon, grown by pad."""
    lo = np.floor(polygon.min(0) - pad)
    hi = np.ceil(polygon.max(0) + pad)
    return lo, (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)


def carried_back(
    grey: np.ndarray,
    A: np.ndarray,
    origin: np.ndarray,
    size: tuple[int, int],
    occluders: list[np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """A frame seen in the part's first-frame box: J(u) = grey(A (u + origin)).

    ``occluders``: polygons (frame px) of nearer parts on this frame. Returns (J float32
    (h, w), usable bool (h, w): inside the frame and clear of the occluders by
    OCCLUDER_MARGIN px).
    """
    import cv2

    M = A.astype(np.float64).copy()
    M[:, 2] = A[:, :2] @ origin + A[:, 2]
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    J = cv2.warpAffine(grey, M, size, flags=flags, borderMode=cv2.BORDER_REPLICATE)
    inside = np.full(grey.shape, 255, np.uint8)
    usable = cv2.warpAffine(inside, M, size, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
    if occluders:
        L = np.linalg.inv(M[:, :2])
        cover = np.zeros((size[1], size[0]), np.uint8)
        for poly in occluders:
            local = (poly - M[:, 2]) @ L.T  # frame px -> box px
            cv2.fillPoly(cover, [np.round(local * 16).astype(np.int32)], 255, cv2.LINE_8, 4)
        grow = 2 * OCCLUDER_MARGIN + 1
        usable &= cv2.dilate(cover, np.ones((grow, grow), np.uint8)) == 0
    return J.astype(np.float32), usable


def stability_spread(stack: np.ndarray, usable: np.ndarray, min_count: int) -> np.ndarray:
    """Per pixel, the median over frames of |J - median J| (grey levels); NaN where fewer than
    ``min_count`` frames are usable. stack, usable: (N, h, w)."""
    values = np.where(usable, stack, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels: set to NaN below
        centre = np.nanmedian(values, axis=0)
        spread = np.nanmedian(np.abs(values - centre[None]), axis=0)
    spread[usable.sum(0) < min_count] = np.nan
    return spread


def motion_boundary(
    polygon: np.ndarray,
    spread: np.ndarray,
    origin: np.ndarray,
    reach: float,
    min_contrast: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the spread crosses half-way between its inside and outside levels, along each
    outline point's inward normal.

    Returns (points (N, 2) the polygon resampled 1 px apart, inward normals (N, 2), shift (N,)
    px along the normal, positive inwards, measured (N,) bool). A point is measured where its
    whole profile is defined, outside exceeds inside by min_contrast, and a crossing exists.
    """
    points = resample_closed(polygon, 1.0)
    normals = smooth_normals(points, np.sign(polygon_area(points)))
    offsets = np.arange(-reach, reach + PROFILE_STEP / 2, PROFILE_STEP)
    samples = points[:, None, :] + offsets[None, :, None] * normals[:, None, :] - origin
    flat = samples.reshape(-1, 2)
    missing = bilinear(np.isnan(spread).astype(np.float64), flat).reshape(len(points), -1) > 0
    profile = bilinear(np.nan_to_num(spread, nan=0.0), flat).reshape(len(points), -1)
    band = int(round(LEVEL_BAND / PROFILE_STEP)) + 1
    outside = np.median(profile[:, :band], axis=1)
    inside = np.median(profile[:, -band:], axis=1)
    level = 0.5 * (inside + outside)
    above = profile > level[:, None]
    # a crossing j: profile[j] and RUN px outside it above the level, profile[j + 1] and RUN px
    # inside it not (a one-sample dip or spike is noise, not an edge)
    run = int(round(CROSSING_RUN / PROFILE_STEP))
    K = profile.shape[1]
    crossing = np.zeros((len(points), K - 1), bool)
    for j in range(run - 1, K - 1 - run):
        outer, inner = above[:, j - run + 1 : j + 1], above[:, j + 1 : j + 1 + run]
        crossing[:, j] = outer.all(axis=1) & ~inner.any(axis=1)
    measured = ~missing.any(axis=1) & (outside - inside >= min_contrast) & crossing.any(axis=1)
    # the innermost crossing: nearer parts' blur and flat background lie outside it
    j = crossing.shape[1] - 1 - np.argmax(crossing[:, ::-1], axis=1)
    rows = np.arange(len(points))
    a, b = profile[rows, j], profile[rows, j + 1]
    frac = np.where(a > b, (a - level) / np.where(a > b, a - b, 1.0), 0.5)
    shift = offsets[j] + frac * PROFILE_STEP
    return points, normals, np.where(measured, shift, 0.0), measured


def moved_share(shift: np.ndarray, params: RefineParams) -> np.ndarray:
    """Share of each smoothed shift (px, positive inwards) the outline moves by: ``weight``, rising
    linearly to 1 from ``max_shift_out`` to ``full_shift_in`` px inwards. Near the outline the
    fit's edge and the motion's err alike and their average does better than either; far inside
    it, the fit took an edge outside the part (a blotch of a neighbour's texture, a wrong peak)
    and the pixels between do not move with the part."""
    ramp = (shift - params.max_shift_out) / (params.full_shift_in - params.max_shift_out)
    return params.weight + (1.0 - params.weight) * np.clip(ramp, 0.0, 1.0)


def blended_outline(
    points: np.ndarray,
    normals: np.ndarray,
    shift: np.ndarray,
    used: np.ndarray,
    params: RefineParams,
) -> np.ndarray:
    """The outline moved by ``moved_share`` x the smoothed shift: a running median (+-window) of the
    ``used`` shifts, relaxing to 0 over stretches with none (hidden_length), a running mean
    (+-window/2). Returns the polygon, simplified at 0.1 px as snake.fit's."""
    n = len(points)
    if used.sum() < 3:
        return simplify(points, 0.1)
    index = (np.arange(n)[:, None] + np.arange(-params.window, params.window + 1)[None]) % n
    median = np.median(circular_interp(shift, used)[index], axis=1)
    filled = bridge_fill(median, used, 0.0, params.hidden_length)
    half = max(1, params.window // 2)
    mean_index = (np.arange(n)[:, None] + np.arange(-half, half + 1)[None]) % n
    smooth = filled[mean_index].mean(axis=1)
    moved = moved_share(smooth, params) * smooth
    return simplify(points + moved[:, None] * normals, 0.1)


def part_spreads(
    frames, tracks: PartTracks, params: RefineParams
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray, int]], dict[str, dict]]:
    """One pass over ``frames`` (BGR, the tracks' rows in order): per part found often enough,
    (spread (h, w) over its first-frame box, the box's origin (2,) px, frames compared); and,
    per part left out, why."""
    T = len(tracks)
    nearer = nearer_parts(tracks.names, tracks.occlusion)
    plan: dict[str, set[int]] = {}
    skipped: dict[str, dict] = {}
    for name in tracks.names:
        found = ~tracks.lost[name].astype(bool)
        rows = frames_to_compare(found, params.max_frames)
        if found.mean() < params.min_found or len(rows) < MIN_FRAMES:
            skipped[name] = {
                "refined": False,
                "frames": int(found.sum()),
                "why": f"found on {int(found.sum())} of {T} frames (needs {params.min_found:.0%} "
                f"and at least {MIN_FRAMES})",
            }
            continue
        plan[name] = set(rows.tolist())
    boxes = {n: crop_box(tracks.reference[n], params.reach + 4.0) for n in plan}
    stacks: dict[str, list] = {n: [] for n in plan}
    # a nearer part's pose on its lost frames is the tracker's guess; the median over frames
    # outvotes the few where it is wrong
    tracked = {o: tracks.polygons(o) for n in plan for o in nearer[n]}  # (T, K, 2) each
    for t, frame in enumerate(frames):
        if t >= T:
            break
        if not any(t in rows for rows in plan.values()):
            continue
        grey = (frame.astype(np.float32) @ GREY_WEIGHTS) if frame.ndim == 3 else frame
        grey = np.ascontiguousarray(grey, dtype=np.float32)
        for name, rows in plan.items():
            if t in rows:
                origin, size = boxes[name]
                occluders = [tracked[o][t] for o in nearer[name]]
                stacks[name].append(
                    carried_back(grey, tracks.transforms[name][t], origin, size, occluders)
                )
    spreads = {}
    for name, rows in plan.items():
        J = np.stack([j for j, _ in stacks[name]])
        usable = np.stack([u for _, u in stacks[name]])
        spread = stability_spread(J, usable, max(5, len(rows) // 4))
        spreads[name] = (spread, boxes[name][0], len(rows))
    return spreads, skipped


def refine_outlines(
    frames, tracks: PartTracks, params: RefineParams
) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """Every part's first-frame polygon refined by its motion over ``frames`` (BGR, the tracks'
    rows in order). Returns (part -> polygon, part -> report)."""
    spreads, report = part_spreads(frames, tracks, params)
    polygons: dict[str, np.ndarray] = {}
    for name, (spread, origin, n_frames) in spreads.items():
        reference = tracks.reference[name]
        points, normals, shift, measured = motion_boundary(
            reference, spread, origin, params.reach, params.min_contrast
        )
        used = measured & (shift >= -params.max_shift_out) & (shift <= params.max_shift_in)
        polygons[name] = blended_outline(points, normals, shift, used, params)
        report[name] = {
            "refined": True,
            "frames": n_frames,
            "measured_fraction": round(float(used.mean()), 3),
            "median_shift_px": round(float(np.median(shift[used])), 3) if used.any() else 0.0,
            "area_change": round(
                abs(polygon_area(polygons[name])) / abs(polygon_area(reference)) - 1.0, 4
            ),
        }
    return polygons, {n: report[n] for n in tracks.names}


@node(
    "snake.refine",
    version=3,
    params=RefineParams,
    inputs={"video": "Video", "tracks": "PartTracks"},
    outputs={"tracks": "PartTracks"},
)
def run_snake_refine(ctx, params: RefineParams, video, tracks: PartTracks):
    """The tracks with each part's first-frame polygon refined by where its pixels move with it."""
    T = len(tracks)
    if tuple(tracks.size) != tuple(video.size):
        raise NodeError(
            f"snake.refine: the tracks were made on a {tracks.size[0]}x{tracks.size[1]} clip, "
            f"the video is {video.width}x{video.height}"
        )
    if tracks.start_frame + T > video.frame_count:
        raise NodeError(
            f"snake.refine: the tracks cover frames {tracks.start_frame}.."
            f"{tracks.start_frame + T - 1}, the video has {video.frame_count}"
        )
    ctx.progress(0, T, "comparing frames")
    polygons, report = refine_outlines(
        video.frames(tracks.start_frame, tracks.start_frame + T), tracks, params
    )
    for name, r in report.items():
        if r["refined"]:
            ctx.log(
                f"part {name!r}: {r['frames']} frames, boundary measured on "
                f"{r['measured_fraction']:.0%} of the outline, median shift "
                f"{r['median_shift_px']:+.2f} px, area {r['area_change']:+.1%}"
            )
        else:
            ctx.log(f"part {name!r}: left as fitted ({r['why']})")
    ctx.progress(T, T, "refined")
    reference = {n: polygons.get(n, p) for n, p in tracks.reference.items()}
    meta = {**tracks.meta, "snake_refine": report}
    return {"tracks": replace(tracks, reference=reference, meta=meta)}
