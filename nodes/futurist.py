"""Futurist stills after Duchamp's "Nude Descending a Staircase" (paper §3.3; ALGORITHMS.md).

Coordinates: image pixels (x right, y down) of the clip (or of the figure's bounding box when no
video is given); times in trajectory rows; colours BGR 0..255.

The feet drive everything. Each foot's off-floor *quarter cycles* (``phase`` events from
gait.phases, state "off"; without events, see ``quarter_cycles``) cut the clip into intervals. For
each limb and each quarter cycle the limb's world polygons over the interval are welded into their
convex hull, which keeps the limb's depth. Hulls are painted back to front, partly transparent,
nearer ones brighter (and shaded along the sweep, so each reads as a plane in motion). Ghost marks
(outlines of the near limbs at a few instants of the near foot's quarter cycles) go over the hulls;
streak-lines (traces of the rear limbs' outline points over the rear foot's quarter cycles, clipped
against the rear limbs' welded hulls) are painted last, on top.

Pure functions first; the ``futurist.still`` node wrapper is at the bottom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.file_kinds import PngFile
from nodes.kinematics import Doll, PoseTrajectory, forward_kinematics, limb_parts
from nodes.png import write_png
from nodes.types import Events, Image

BGR = tuple[float, float, float]

# --- which intervals, which limbs ----------------------------------------------------------


def runs_of(mask: np.ndarray, min_length: int = 1) -> list[tuple[int, int]]:
    """[start, end) of each run of True in a (T,) bool array, at least min_length long."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [
        (int(a), int(b))
        for a, b in zip(edges[::2], edges[1::2], strict=True)
        if b - a >= min_length
    ]


def find_feet(doll: Doll, polygons: dict[str, np.ndarray]) -> list[str]:
    """The two feet: the parts named '*foot*' if there are two, else the two lowest leaves."""
    named = [p.name for p in doll.parts if "foot" in p.name.lower()]
    if len(named) == 2:
        return named
    leaves = [p.name for p in doll.parts if not doll.children(p.name) and p.parent is not None]
    if len(leaves) < 2:
        return []
    lowest = sorted(leaves, key=lambda n: -float(polygons[n][..., 1].max(axis=1).mean()))
    return lowest[:2]


def off_floor_from_motion(
    foot_polygons: np.ndarray, fps: float, fraction: float, min_frames: int
) -> list[tuple[int, int]]:
    """Fallback quarter cycles of one foot: runs where its centroid moves faster than
    ``fraction`` of its 95th-percentile speed (a planted foot is still), >= ``min_frames`` long."""
    centre = foot_polygons.mean(axis=1)
    speed = np.zeros(len(centre))
    if len(centre) > 1:
        step = np.linalg.norm(np.diff(centre, axis=0), axis=1) * fps
        speed[1:] = step
        speed[0] = step[0]
    top = float(np.percentile(speed, 95)) if len(speed) else 0.0
    if top <= 0:
        return []
    return runs_of(speed > fraction * top, min_frames)


@dataclass
class QuarterCycles:
    """Off-floor intervals [start, end) per foot, the near/rear foot, and where they came from."""

    intervals: dict[str, list[tuple[int, int]]]
    near_foot: str | None
    rear_foot: str | None
    source: str


def quarter_cycles(
    doll: Doll,
    pose: PoseTrajectory,
    polygons: dict[str, np.ndarray],
    events: Events | None,
    fallback_fraction: float = 0.25,
    fallback_interval: int = 12,
    min_frames: int = 3,
    max_interval_fraction: float = 0.5,
) -> QuarterCycles:
    """Each foot's off-floor quarter cycles.

    1. ``phase`` events with state "off" (gait.phases), per foot; rows clipped to the pose. Events
       whose off-floor interval spans more than ``max_interval_fraction`` of a clip of 40+ frames
       are not quarter cycles (a contact detector that missed every step); then 2. is used, and
       ``source`` says why.
    2. Without them: a foot is off the floor while it moves (``off_floor_from_motion``).
    3. No feet at all (a metronome, a lamp): consecutive intervals of ``fallback_interval`` frames,
       shared by every part ("near" and "rear" then split the parts by depth).
    """
    T = len(pose)
    depth = {p.name: p.depth for p in doll.parts}
    if events is not None:
        off = [e for e in events.of_kind("phase") if e.get("state") == "off"]
        feet = sorted({e["foot"] for e in off})
        unknown = [f for f in feet if f not in depth]
        if unknown:
            raise NodeError(
                f"events: phase events name feet {unknown} that are not doll parts ({doll.names})"
            )
        if feet:
            intervals = {f: [] for f in feet}
            for e in off:
                a, b = max(0, int(e["start"])), min(T, int(e["end"]))
                if b - a >= 2:
                    intervals[e["foot"]].append((a, b))
            longest = max((b - a for ivs in intervals.values() for a, b in ivs), default=0)
            if T < 40 or longest <= max_interval_fraction * T:
                return _with_near_rear(intervals, depth, "events: gait phases")
            why = f"events ignored: an off-floor interval of {longest} of {T} frames; "
    else:
        why = ""
    feet = find_feet(doll, polygons)
    if feet:
        intervals = {
            f: off_floor_from_motion(polygons[f], pose.fps, fallback_fraction, min_frames)
            for f in feet
        }
        if any(intervals.values()):
            return _with_near_rear(intervals, depth, why + "fallback: feet moving = off the floor")
    step = max(2, fallback_interval)
    chunks = [(a, min(a + step, T)) for a in range(0, T - 1, step) if min(a + step, T) - a >= 2]
    return QuarterCycles(
        {"*": chunks}, None, None, why + f"fallback: every {step} frames (no feet)"
    )


def _with_near_rear(intervals: dict, depth: dict, source: str) -> QuarterCycles:
    feet = sorted(intervals, key=lambda f: depth[f])
    near = feet[0]
    rear = feet[-1] if len(feet) > 1 else None
    return QuarterCycles(intervals, near, rear, source)


def limb_chain(doll: Doll, foot: str, other: str | None) -> list[str]:
    """The parts of the foot's limb (``limb_parts``, the foot first) that are not ``other``'s."""
    theirs = set(limb_parts(doll, other)) if other else set()
    return [n for n in limb_parts(doll, foot) if n not in theirs]


def near_and_rear_limbs(doll: Doll, cycles: QuarterCycles) -> tuple[list[str], list[str]]:
    """Limbs of the near leg and of the rear leg (without feet: parts split at the median depth)."""
    if cycles.near_foot is None:
        depths = sorted(p.depth for p in doll.parts)
        middle = depths[len(depths) // 2]
        near = [p.name for p in doll.parts if p.depth < middle] or [doll.parts[-1].name]
        rear = [p.name for p in doll.parts if p.depth >= middle and p.name not in near]
        return near, rear
    near = limb_chain(doll, cycles.near_foot, cycles.rear_foot)
    rear = limb_chain(doll, cycles.rear_foot, cycles.near_foot) if cycles.rear_foot else []
    return near, rear


# --- geometry ------------------------------------------------------------------------------


def weld(polygons: np.ndarray) -> np.ndarray:
    """Convex hull (H, 2) of a limb's world polygons (N, K, 2) over an interval."""
    import cv2

    pts = np.asarray(polygons, np.float32).reshape(-1, 2)
    return cv2.convexHull(pts)[:, 0, :].astype(np.float64)


@dataclass
class Hull:
    part: str
    depth: int
    start: int
    end: int
    polygon: np.ndarray  # (H, 2) image px
    sweep: np.ndarray  # (2, 2) centroid at start and at end (shading direction)


def welded_hulls(
    doll: Doll, polygons: dict[str, np.ndarray], cycles: QuarterCycles, parts: list[str]
) -> list[Hull]:
    """Every selected limb welded over every quarter cycle, sorted back to front (then by time)."""
    spans = sorted({iv for ivs in cycles.intervals.values() for iv in ivs})
    hulls = []
    for name in parts:
        depth = doll.part(name).depth
        for a, b in spans:
            polys = polygons[name][a:b]
            centres = polys.mean(axis=1)
            hulls.append(Hull(name, depth, a, b, weld(polys), np.stack([centres[0], centres[-1]])))
    return sorted(hulls, key=lambda h: (-h.depth, h.start, h.part))


def figure_polygons(doll: Doll, pose: PoseTrajectory, travel: float = 1.0) -> dict[str, np.ndarray]:
    """World polygons (T, K, 2) per part, keeping only ``travel`` of the root's displacement from
    frame 0 (below 1 the repeats of a walking figure overlap and its limbs intertwine)."""
    polygons = forward_kinematics(doll, pose)
    if travel == 1.0:
        return polygons
    root = np.stack([pose.column("root.x"), pose.column("root.y")], axis=1)
    shift = (1.0 - travel) * (root - root[0])
    return {k: v - shift[:, None, :] for k, v in polygons.items()}


# --- painting ------------------------------------------------------------------------------


class FuturistParams(BaseModel):
    path: PngFile = Field(
        "",
        description="PNG file to write (empty: only the Image artifact)",
        json_schema_extra={"unit": "path"},
    )
    # colours and opacities: the presets version-I and version-II differ only in these
    paper_color: tuple[float, float, float] = Field(
        (150.0, 160.0, 150.0), description="ground colour, BGR", json_schema_extra={"unit": "BGR"}
    )
    hull_color_near: tuple[float, float, float] = Field(
        (150.0, 200.0, 215.0),
        description="colour of the nearest limbs' hulls, BGR",
        json_schema_extra={"unit": "BGR"},
    )
    hull_color_far: tuple[float, float, float] = Field(
        (40.0, 70.0, 95.0),
        description="colour of the farthest limbs' hulls, BGR",
        json_schema_extra={"unit": "BGR"},
    )
    hull_opacity: float = Field(
        0.45,
        ge=0,
        le=1,
        description="opacity of the nearest hulls",
        json_schema_extra={"unit": "1"},
    )
    hull_opacity_far: float = Field(
        0.3,
        ge=0,
        le=1,
        description="opacity of the farthest hulls",
        json_schema_extra={"unit": "1"},
    )
    far_brightness: float = Field(
        0.6,
        ge=0,
        le=1,
        description="brightness of the farthest hulls relative to the nearest",
        json_schema_extra={"unit": "1"},
    )
    edge_color: tuple[float, float, float] = Field(
        (25.0, 35.0, 45.0),
        description="colour of the hulls' edges, BGR",
        json_schema_extra={"unit": "BGR"},
    )
    edge_opacity: float = Field(
        0.5, ge=0, le=1, description="opacity of the hulls' edges", json_schema_extra={"unit": "1"}
    )
    edge_width: float = Field(
        1.6, ge=0, le=20, description="width of the hulls' edges", json_schema_extra={"unit": "px"}
    )
    ghost_color: tuple[float, float, float] = Field(
        (230.0, 240.0, 245.0),
        description="colour of the ghost marks on the near limbs, BGR",
        json_schema_extra={"unit": "BGR"},
    )
    ghost_opacity: float = Field(
        0.55,
        ge=0,
        le=1,
        description="opacity of the newest ghost mark",
        json_schema_extra={"unit": "1"},
    )
    ghost_count: int = Field(
        4,
        ge=0,
        le=30,
        description="ghost marks per near limb and quarter cycle",
        json_schema_extra={"unit": "1"},
    )
    ghost_decay: float = Field(
        0.7,
        ge=0,
        le=1,
        description="each older ghost keeps this fraction of the opacity",
        json_schema_extra={"unit": "1"},
    )
    ghost_width: float = Field(
        1.4, gt=0, le=20, description="width of the ghost marks", json_schema_extra={"unit": "px"}
    )
    streak_color: tuple[float, float, float] = Field(
        (245.0, 250.0, 250.0),
        description="colour of the streak-lines, BGR",
        json_schema_extra={"unit": "BGR"},
    )
    streak_opacity: float = Field(
        0.8, ge=0, le=1, description="opacity of the streak-lines", json_schema_extra={"unit": "1"}
    )
    streak_width: float = Field(
        1.3, gt=0, le=20, description="width of the streak-lines", json_schema_extra={"unit": "px"}
    )
    streak_spacing: float = Field(
        14.0,
        gt=1,
        le=500,
        description="distance between streak-lines along a rear limb's outline",
        json_schema_extra={"unit": "px"},
    )
    streak_count: int = Field(
        3,
        ge=0,
        le=100,
        description="streak-lines per rear limb and quarter cycle (the longest traces are kept)",
        json_schema_extra={"unit": "1"},
    )
    streak_dash: float = Field(
        0.0,
        ge=0,
        le=100,
        description="dash length of the streak-lines (0 = solid)",
        json_schema_extra={"unit": "px"},
    )
    brush: float = Field(
        0.12,
        ge=0,
        le=1,
        description="brush streaks inside each hull, along the limb's motion (0 = flat paint)",
        json_schema_extra={"unit": "1"},
    )
    grain: float = Field(
        10.0,
        ge=0,
        le=80,
        description="canvas grain: brightness variation of the ground",
        json_schema_extra={"unit": "grey levels"},
    )
    background_frame: int = Field(
        0,
        ge=0,
        le=10**7,
        description="video frame (row of the pose) shown faintly as the ground",
        json_schema_extra={"unit": "frames"},
    )
    background_opacity: float = Field(
        0.3,
        ge=0,
        le=1,
        description="how much of that frame shows through the ground colour",
        json_schema_extra={"unit": "1"},
    )
    parts: list[str] = Field(
        default_factory=list,
        description="limbs that are welded (empty = every part)",
        json_schema_extra={"unit": "part names"},
    )
    crop: bool = Field(
        True,
        description="frame the picture on the figure (its swept area plus `margin`) "
        "instead of the whole video frame",
        json_schema_extra={"unit": "on/off"},
    )
    margin: float = Field(
        0.08,
        ge=0,
        le=2,
        description="border around the figure, as a fraction of its larger side",
        json_schema_extra={"unit": "1"},
    )
    output_width: int = Field(
        900,
        ge=0,
        le=8000,
        description="width of the picture (0 = the clip's pixels, unscaled)",
        json_schema_extra={"unit": "px"},
    )
    vignette: float = Field(
        0.35,
        ge=0,
        le=1,
        description="darkening towards the corners",
        json_schema_extra={"unit": "1"},
    )
    supersample: int = Field(
        2,
        ge=1,
        le=4,
        description="render at this multiple of the size, then reduce (smooth edges)",
        json_schema_extra={"unit": "1"},
    )
    fallback_interval: int = Field(
        12,
        ge=2,
        le=10000,
        description="without feet or phase events: the length of each welded interval",
        json_schema_extra={"unit": "frames"},
    )
    travel: float = Field(
        1.0,
        ge=0,
        le=2,
        description="fraction of the figure's travel across the picture kept (1 = as filmed, "
        "0 = walking on the spot; below 1 the repeats overlap more)",
        json_schema_extra={"unit": "1"},
    )
    max_interval_fraction: float = Field(
        0.5,
        ge=0.05,
        le=1,
        description="phase events with an off-floor interval longer than this fraction of the clip "
        "(40+ frames) are distrusted and the motion fallback is used (1 = always trust events)",
        json_schema_extra={"unit": "1"},
    )
    seed: int = Field(
        0,
        ge=0,
        le=2**31 - 1,
        description="seed of the canvas grain",
        json_schema_extra={"unit": "1"},
    )


def _value_noise(rng: np.random.Generator, h: int, w: int, cell: float) -> np.ndarray:
    import cv2

    gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
    grid = rng.random((gh, gw)).astype(np.float32)
    return cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)


def paint_ground(
    size: tuple[int, int], params: FuturistParams, frame: np.ndarray | None
) -> np.ndarray:
    """(H, W, 3) float32 ground: paper colour (toned by the video frame's luminance), with grain."""
    import cv2

    w, h = size
    ground = np.empty((h, w, 3), np.float32)
    ground[:] = params.paper_color
    if frame is not None and params.background_opacity > 0:
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32) / 255.0
        grey = cv2.resize(grey, (w, h), interpolation=cv2.INTER_AREA)
        toned = ground * (
            0.35 + 1.0 * grey[..., None]
        )  # the frame's light and shade, in paper tones
        ground = ground * (1 - params.background_opacity) + toned * params.background_opacity
    if params.grain > 0:
        rng = np.random.default_rng(params.seed)
        coarse = _value_noise(rng, h, w, 60.0 * w / 640) - 0.5
        fine = _value_noise(rng, h, w, 3.0) - 0.5
        # brush-like streaks: noise stretched along one diagonal
        strokes = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 1.0)
        kernel = np.eye(15, dtype=np.float32) / 15
        strokes = cv2.filter2D(strokes, -1, kernel) - 0.5
        ground += params.grain * (1.2 * coarse + 0.5 * fine + 1.5 * strokes)[..., None]
    return ground


@dataclass
class Mask:
    """Coverage in [0, 1] over the pixel box [y0, y1) x [x0, x1) of the canvas."""

    values: np.ndarray
    y0: int
    x0: int

    @property
    def box(self) -> tuple[int, int, int, int]:
        h, w = self.values.shape
        return self.y0, self.y0 + h, self.x0, self.x0 + w


def _box_of(points: np.ndarray, pad: float, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    lo = np.floor(points.min(0) - pad).astype(int)
    hi = np.ceil(points.max(0) + pad).astype(int)
    x0, y0 = max(lo[0], 0), max(lo[1], 0)
    x1, y1 = min(hi[0], shape[1]), min(hi[1], shape[0])
    return y0, max(y1, y0), x0, max(x1, x0)


def poly_mask(shape: tuple[int, int], polygon: np.ndarray, scale: float) -> Mask:
    """Anti-aliased coverage of a filled polygon (image px x scale = canvas px)."""
    import cv2

    pts = polygon * scale
    y0, y1, x0, x1 = _box_of(pts, 2, shape)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    if mask.size:
        cv2.fillPoly(mask, [np.round((pts - [x0, y0]) * 4).astype(np.int32)], 255, cv2.LINE_AA, 2)
    return Mask(mask.astype(np.float32) / 255.0, y0, x0)


def line_mask(
    shape: tuple[int, int],
    lines: list[np.ndarray],
    width: float,
    scale: float,
    closed: bool = False,
    dash: float = 0.0,
) -> Mask:
    """Anti-aliased coverage of polylines ``width`` px wide (dashed every ``dash`` px if > 0)."""
    import cv2

    from nodes.augment import resample_open

    lines = [np.vstack([ln, ln[:1]]) if closed else ln for ln in lines if len(ln) >= 2]
    if not lines:
        return Mask(np.zeros((0, 0), np.float32), 0, 0)
    thick = max(1, int(round(width * scale)))
    y0, y1, x0, x1 = _box_of(np.concatenate(lines) * scale, thick + 2, shape)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    if not mask.size:
        return Mask(mask.astype(np.float32), y0, x0)
    pieces = []
    for line in lines:
        if dash > 0:
            dense = resample_open(line, 1.0)
            on = (np.arange(len(dense)) // max(1, int(round(dash)))) % 2 == 0
            pieces.extend(dense[a:b] for a, b in runs_of(on, 2))
        else:
            pieces.append(line)
    pts = [np.round((pc * scale - [x0, y0]) * 4).astype(np.int32) for pc in pieces]
    cv2.polylines(mask, pts, False, 255, thick, cv2.LINE_AA, 2)
    return Mask(mask.astype(np.float32) / 255.0, y0, x0)


def blend(canvas: np.ndarray, mask: Mask, color: np.ndarray | float, opacity: float) -> None:
    """canvas = canvas (1 - a) + color a inside the mask's box, a = coverage x opacity.

    ``color`` may be a (3,) colour or an array the size of the box (h, w, 3)."""
    if mask.values.size == 0:
        return
    y0, y1, x0, x1 = mask.box
    a = mask.values[..., None] * opacity
    roi = canvas[y0:y1, x0:x1]
    roi *= 1 - a
    roi += a * color


def _brush_texture(
    shape: tuple[int, int], hull: Hull, scale: float, rng: np.random.Generator
) -> np.ndarray:
    """Zero-mean streaks (about -1..1) along the limb's sweep: paint dragged with the motion."""
    import cv2

    h, w = shape
    d = hull.sweep[1] - hull.sweep[0]
    angle = float(np.arctan2(d[1], d[0])) if float(d @ d) > 1e-6 else 0.0
    size = max(3, int(round(12 * scale)) | 1)
    kernel = np.zeros((size, size), np.float32)
    c = size // 2
    dx, dy = np.cos(angle) * c, np.sin(angle) * c
    cv2.line(
        kernel,
        (int(round(c - dx)), int(round(c - dy))),
        (int(round(c + dx)), int(round(c + dy))),
        1.0,
        1,
        cv2.LINE_AA,
    )
    kernel /= max(float(kernel.sum()), 1e-6)
    noise = rng.standard_normal((h, w)).astype(np.float32)
    streaks = cv2.filter2D(noise, -1, kernel, borderType=cv2.BORDER_REFLECT)
    return streaks / max(float(streaks.std()), 1e-6) * 0.5


def _sweep_shade(box: tuple[int, int, int, int], hull: Hull, scale: float) -> np.ndarray:
    """In [0, 1] over the pixel box (y0, y1, x0, x1): 0 where the limb was at the interval's start,
    1 where it ended."""
    y0, y1, x0, x1 = box
    shape = (y1 - y0, x1 - x0)
    a, b = hull.sweep * scale
    d = b - a
    n = float(d @ d)
    if n < 1e-6:
        return np.full(shape, 0.5, np.float32)
    proj = hull.polygon * scale @ d
    lo, hi = float(proj.min()), float(proj.max())
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    u = (xs * d[0] + ys * d[1] - lo) / max(hi - lo, 1e-6)
    return np.clip(u, 0, 1)


def paint_still(
    doll: Doll,
    pose: PoseTrajectory,
    params: FuturistParams,
    events: Events | None = None,
    frame: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """The Futurist still (H, W, 3) BGR uint8 and a summary (intervals, limbs, hull count)."""
    import cv2

    polygons = figure_polygons(doll, pose, params.travel)
    parts = params.parts or doll.names
    unknown = [p for p in parts if p not in doll.names]
    if unknown:
        raise NodeError(f"parameter parts: {unknown} are not doll parts ({doll.names})")
    cycles = quarter_cycles(
        doll,
        pose,
        polygons,
        events,
        fallback_interval=params.fallback_interval,
        max_interval_fraction=params.max_interval_fraction,
    )
    near, rear = near_and_rear_limbs(doll, cycles)
    origin, size = _framing(polygons, parts, params, frame)
    zoom = params.output_width / size[0] if params.output_width else 1.0
    size = (int(round(size[0] * zoom)), int(round(size[1] * zoom)))
    # picture coordinates: (image px - origin) * zoom, then x supersample for drawing
    polygons = {k: (v - origin) * zoom for k, v in polygons.items()}
    ground_frame = None
    if frame is not None:
        M = np.array([[zoom, 0, -origin[0] * zoom], [0, zoom, -origin[1] * zoom]])
        ground_frame = cv2.warpAffine(
            frame, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
        )

    ss = params.supersample
    W, H = size[0] * ss, size[1] * ss
    shape = (H, W)
    canvas = paint_ground((W, H), params, ground_frame)

    hulls = welded_hulls(doll, polygons, cycles, parts)
    depths = [doll.part(p).depth for p in parts]
    dmin, dmax = min(depths), max(depths)
    near_c, far_c = np.array(params.hull_color_near), np.array(params.hull_color_far)
    edge = np.array(params.edge_color)
    rng = np.random.default_rng(params.seed + 1)
    for hull in hulls:
        nearness = 1.0 if dmax == dmin else (dmax - hull.depth) / (dmax - dmin)
        color = far_c + (near_c - far_c) * nearness
        color = color * (params.far_brightness + (1 - params.far_brightness) * nearness)
        color = color * rng.uniform(0.9, 1.1)  # each plane a slightly different mix of paint
        opacity = (
            params.hull_opacity_far + (params.hull_opacity - params.hull_opacity_far) * nearness
        )
        mask = poly_mask(shape, hull.polygon, ss)
        if mask.values.size == 0:
            continue
        # the plane is darker where the limb came from, lighter where it arrived
        shade = _sweep_shade(mask.box, hull, ss)
        tone = 0.7 + 0.5 * shade
        if params.brush > 0:
            tone = tone + params.brush * _brush_texture(mask.values.shape, hull, ss, rng)
        blend(canvas, mask, np.clip(tone[..., None] * color, 0, 255), opacity)
        if params.edge_width > 0 and params.edge_opacity > 0:
            blend(
                canvas,
                line_mask(shape, [hull.polygon], params.edge_width, ss, True),
                edge,
                params.edge_opacity * (0.6 + 0.4 * nearness),
            )

    # ghosting: outlines of the near limbs at a few instants of the near foot's quarter cycles
    near_spans = cycles.intervals.get(cycles.near_foot or "*", [])
    ghost_count = 0
    if params.ghost_count > 0 and params.ghost_opacity > 0 and near:
        ghost = np.array(params.ghost_color)
        for a, b in near_spans:
            rows = np.unique(np.linspace(a, b - 1, params.ghost_count).round().astype(int))
            for k, row in enumerate(rows[::-1]):  # newest first, opacity decaying into the past
                outlines = [polygons[n][row] for n in near]
                blend(
                    canvas,
                    line_mask(shape, outlines, params.ghost_width, ss, True),
                    ghost,
                    params.ghost_opacity * params.ghost_decay**k,
                )
                ghost_count += len(outlines)

    # streak-lines: traces of the rear limbs' outline points, clipped to the rear limbs' hulls
    rear_spans = cycles.intervals.get(cycles.rear_foot, []) if cycles.rear_foot else near_spans
    traces = []
    if rear and params.streak_opacity > 0 and params.streak_count > 0:
        from nodes.geometry import resample_closed

        for name in rear:
            local = resample_closed(doll.part(name).polygon, params.streak_spacing)
            index = _nearest_vertices(doll.part(name).polygon, local)
            for a, b in rear_spans:
                path = polygons[name][a:b][:, index]  # (N, M, 2)
                lengths = np.linalg.norm(np.diff(path, axis=0), axis=2).sum(axis=0)
                longest = _spread_choice(lengths, params.streak_count)
                traces.extend(_smooth_trace(path[:, m]) for m in longest)
        lines = line_mask(shape, traces, params.streak_width, ss, dash=params.streak_dash)
        if lines.values.size:
            clip = np.zeros(shape, np.float32)
            for hull in hulls:
                if hull.part in rear:
                    m = poly_mask(shape, hull.polygon, ss)
                    y0, y1, x0, x1 = m.box
                    np.maximum(clip[y0:y1, x0:x1], m.values, out=clip[y0:y1, x0:x1])
            y0, y1, x0, x1 = lines.box
            lines.values *= clip[y0:y1, x0:x1]
            blend(canvas, lines, np.array(params.streak_color), params.streak_opacity)
    streak_count = len(traces)

    if params.vignette > 0:
        ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((xs / W - 0.5) ** 2 + (ys / H - 0.5) ** 2) / 0.5
        canvas *= (1 - params.vignette * r2**1.5)[..., None]
    out = np.clip(canvas, 0, 255)
    if ss > 1:
        out = cv2.resize(out, size, interpolation=cv2.INTER_AREA)
    summary = {
        "source": cycles.source,
        "near_foot": cycles.near_foot,
        "rear_foot": cycles.rear_foot,
        "intervals": {k: [list(iv) for iv in v] for k, v in cycles.intervals.items()},
        "near_limbs": near,
        "rear_limbs": rear,
        "hulls": len(hulls),
        "streaks": streak_count,
        "ghosts": ghost_count,
        "origin": [float(v) for v in origin],
        "zoom": float(zoom),
        "size": [int(size[0]), int(size[1])],
    }
    return out.round().astype(np.uint8), summary


def _spread_choice(lengths: np.ndarray, count: int) -> list[int]:
    """Up to ``count`` indices of the longest traces, not two neighbours of one another."""
    chosen: list[int] = []
    for i in np.argsort(-lengths):
        if len(chosen) >= count:
            break
        if all(abs(int(i) - j) > 1 for j in chosen):
            chosen.append(int(i))
    return chosen


def _framing(
    polygons: dict[str, np.ndarray],
    parts: list[str],
    params: FuturistParams,
    frame: np.ndarray | None,
) -> tuple[np.ndarray, tuple[int, int]]:
    """(origin (2,) image px of the picture's top-left, size (w, h) in image px)."""
    if frame is not None and not params.crop:
        return np.zeros(2), (frame.shape[1], frame.shape[0])
    pts = np.concatenate([polygons[p].reshape(-1, 2) for p in parts])
    lo, hi = pts.min(0), pts.max(0)
    pad = params.margin * float((hi - lo).max())
    lo, hi = np.floor(lo - pad), np.ceil(hi + pad)
    return lo, (max(8, int(hi[0] - lo[0])), max(8, int(hi[1] - lo[1])))


def _nearest_vertices(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Indices of the polygon vertices nearest to each point (streaks follow real corners)."""
    d = np.linalg.norm(points[:, None] - polygon[None], axis=2)
    return np.unique(d.argmin(axis=1))


def _smooth_trace(path: np.ndarray) -> np.ndarray:
    from nodes.augment import resample_open, smooth_open

    dense = resample_open(path, 1.5)
    return smooth_open(dense, 2.0)


# --- node wrapper ----------------------------------------------------------------------------


@node(
    "futurist.still",
    version=2,
    params=FuturistParams,
    inputs={"video": "Video", "doll": "Doll", "pose": "PoseTrajectory", "events": "Events"},
    outputs={"image": "Image"},
    optional_inputs=("video", "events"),
)
def run_futurist(
    ctx,
    params: FuturistParams,
    doll: Doll,
    pose: PoseTrajectory,
    video=None,
    events: Events | None = None,
) -> dict:
    """A Futurist still: welded limb hulls per quarter cycle, ghosting, streak-lines; PNG."""
    missing = [c for c in doll.pose_columns() if c not in pose.columns]
    if missing:
        raise NodeError(f"pose has no columns {missing} for the doll's parts {doll.names}")
    if len(pose) < 2:
        raise NodeError(f"pose has {len(pose)} frame(s): a Futurist still needs motion")
    frame = None
    if video is not None:
        if params.background_frame >= video.frame_count:
            raise NodeError(
                f"parameter background_frame: {params.background_frame} is past the "
                f"clip's last frame {video.frame_count - 1}"
            )
        frame = video.frame(params.background_frame)
    pixels, summary = paint_still(doll, pose, params, events, frame)
    ctx.log(
        f"futurist: {summary['hulls']} hulls, {summary['streaks']} streaks; {summary['source']}"
    )
    if params.path:
        write_png(params.path, pixels, "futurist.still")
    return {"image": Image(pixels)}
