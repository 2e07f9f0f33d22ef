"""snake.fit: shrink-wrap rough user outlines onto part boundaries on the first frame (paper §2).

``method: snake`` (ALGORITHMS.md "snake.fit"): the rough outline (lying outside the part) is
resampled densely and relaxed as a closed Kass-Witkin-Terzopoulos snake, semi-implicitly,
``(A + gamma I) x' = gamma x + F_edge(x) + balloon * g(x) * n_in(x)`` (A circulant: solved by FFT),
where A holds the elasticity (alpha) and rigidity (beta), F_edge pulls points up the gradient of the
normalised edge map (colour gradient of the Gaussian-smoothed frame), and the inward balloon is
scaled by g: with ``colour`` on, g = background likeness (colours seen along the outline, which
lies outside the part) damped on strong edges; else g = (1 - edge / edge_threshold)^2 clipped at 0.
Loops are cut as they form; the snake stops when the area it sweeps stops changing, its points are
snapped to the edge ridge within ``snap`` px along the normal, and the polygon is simplified with
``cv2.approxPolyDP``. A snake that shrinks to nothing is an error naming the part.

``method: grabcut``: cv2.grabCut seeded by the outline (outside = background, the outline's inner
band = probable background, its core = probable foreground); the largest component's contour.

Overlapping parts: see ``fit_contours`` for how the other outlines are used. docs/snake.md has the
measurements. Coordinates: image pixels, x right, y down, on the outlines' frame of the clip.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.types import Contours


# --- geometry ----------------------------------------------------------------------------------
def polygon_area(polygon: np.ndarray) -> float:
    """Signed shoelace area, px^2 (positive = clockwise on screen, since y points down)."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def resample_closed(polygon: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` px (arc length) along a closed polygon; at least 8 points."""
    ring = np.vstack([polygon, polygon[:1]])
    seg = np.hypot(*np.diff(ring, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = arc[-1]
    count = max(8, int(round(total / spacing)))
    s = np.linspace(0.0, total, count, endpoint=False)
    return np.stack([np.interp(s, arc, ring[:, 0]), np.interp(s, arc, ring[:, 1])], axis=1)


def rasterise(polygon: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Boolean (h, w) mask of a polygon (sub-pixel vertices, anti-aliasing off)."""
    import cv2

    width, height = size
    mask = np.zeros((height, width), np.uint8)
    cv2.fillPoly(mask, [np.round(polygon * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    return mask.astype(bool)


def polygon_iou(a: np.ndarray, b: np.ndarray, size: tuple[int, int]) -> float:
    """Intersection over union of two polygons, rasterised on a (width, height) frame."""
    ma, mb = rasterise(a, size), rasterise(b, size)
    union = np.logical_or(ma, mb).sum()
    return float(np.logical_and(ma, mb).sum() / union) if union else 0.0


def bilinear(field: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Sample an (h, w) or (h, w, c) array at float (x, y) points, clamped to the border."""
    h, w = field.shape[:2]
    x = np.clip(points[:, 0], 0, w - 1.001)
    y = np.clip(points[:, 1], 0, h - 1.001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    if field.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    top = field[y0, x0] * (1 - fx) + field[y0, x0 + 1] * fx
    bottom = field[y0 + 1, x0] * (1 - fx) + field[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def remove_loops(points: np.ndarray, max_passes: int = 20) -> np.ndarray:
    """Cut the loops of a closed polyline that crosses itself (keep the longer side of a crossing).

    A balloon snake pinned on a long edge (a floor line) can fold over itself; the fold's normals
    point outwards and the balloon would inflate it. Edges i -> i+1 and j -> j+1 crossing means
    points i+1..j form a loop (or the rest does); the shorter run is dropped.
    """
    from nodes.io import self_intersection

    for _ in range(max_passes):
        if len(points) < 8:
            return points
        hit = self_intersection(points)
        if hit is None:
            return points
        i, j = hit
        inner = j - i
        if inner <= len(points) - inner:
            points = np.concatenate([points[: i + 1], points[j + 1 :]])
        else:
            points = points[i + 1 : j + 1]
    return points


def simplify(polygon: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker (cv2.approxPolyDP) of a closed polygon, px tolerance."""
    import cv2

    if tolerance <= 0:
        return polygon
    out = cv2.approxPolyDP(polygon.astype(np.float32).reshape(-1, 1, 2), tolerance, True)
    out = out.reshape(-1, 2).astype(np.float64)
    return out if len(out) >= 3 else polygon


MAX_STEP = 1.0  # px per iteration: keeps the explicit edge force from overshooting a ridge


# --- the snake ---------------------------------------------------------------------------------
def edge_map(image: np.ndarray, sigma: float) -> np.ndarray:
    """Colour gradient magnitude of the Gaussian-smoothed image (grey levels per px), (h, w).

    sqrt of the sum over channels of |grad I_c|^2: saturated parts on a grey wall give strong edges
    even where their brightness matches the wall's.
    """
    import cv2

    img = image.astype(np.float32)
    if sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigma)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    energy = gx * gx + gy * gy
    if energy.ndim == 3:
        energy = energy.sum(axis=2)
    return np.sqrt(energy)


def internal_row(count: int, alpha: float, beta: float) -> np.ndarray:
    """First row of the circulant matrix A of the snake's elasticity (alpha) and rigidity (beta):
    A x = -alpha x_ss + beta x_ssss in finite differences over the N points."""
    row = np.zeros(count)
    row[[0, 1, -1]] = [2 * alpha + 6 * beta, -alpha - 4 * beta, -alpha - 4 * beta]
    row[[2, -2]] = beta
    return row


def solve_circulant(row: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with C x = rhs for the symmetric circulant C whose first row is ``row`` (FFT)."""
    return np.real(np.fft.ifft(np.fft.fft(rhs, axis=0) / np.fft.fft(row)[:, None], axis=0))


def inward_normals(points: np.ndarray, orientation: float | None = None) -> np.ndarray:
    """Unit normals pointing into a closed polygon.

    ``orientation``: the sign of the polygon's shoelace area (computed when None). A snake keeps the
    sign of its initial outline, so that a loop that crosses itself never flips every normal.
    """
    tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # left of the tangent
    # a positive shoelace area is counter-clockwise in (x, y) (whatever the screen shows): the left
    # of the tangent is inside
    if orientation is None:
        orientation = polygon_area(points)
    return normal if orientation > 0 else -normal


class SnakeParams(BaseModel):
    """Parameters of snake.fit."""

    method: Literal["snake", "grabcut"] = Field(
        "snake",
        description="snake: balloon snake on edges; grabcut: colour-model graph cut",
        json_schema_extra={"unit": ""},
    )
    colour: bool = Field(
        True,
        description="snake: the balloon runs over colours seen along the "
        "outline and stalls on the part's own (else on strong edges only)",
        json_schema_extra={"unit": ""},
    )
    alpha: float = Field(
        0.05,
        ge=0.0,
        le=10.0,
        description="elasticity (resists stretching)",
        json_schema_extra={"unit": "1/px"},
    )
    beta: float = Field(
        0.02,
        ge=0.0,
        le=10.0,
        description="rigidity (resists bending)",
        json_schema_extra={"unit": "1/px^3"},
    )
    gamma: float = Field(
        1.0,
        gt=0.0,
        le=100.0,
        description="viscosity: 1 / time step",
        json_schema_extra={"unit": "1"},
    )
    sigma: float = Field(
        1.5,
        ge=0.0,
        le=10.0,
        description="Gaussian smoothing before the gradient",
        json_schema_extra={"unit": "px"},
    )
    balloon: float = Field(
        0.5,
        ge=0.0,
        le=5.0,
        description="inward balloon speed away from edges (px per iteration x gamma)",
        json_schema_extra={"unit": "px"},
    )
    edge_weight: float = Field(
        2.0,
        ge=0.0,
        le=50.0,
        description="pull of the normalised edge map towards its ridges",
        json_schema_extra={"unit": "px"},
    )
    edge_threshold: float = Field(
        12.0,
        gt=0.0,
        le=255.0,
        description="edge strength at which the balloon is halved (stalls on stronger edges)",
        json_schema_extra={"unit": "grey levels/px"},
    )
    iterations: int = Field(
        600, ge=1, le=20000, description="maximum snake iterations", json_schema_extra={"unit": "1"}
    )
    spacing: float = Field(
        1.5, ge=0.25, le=20.0, description="snake point spacing", json_schema_extra={"unit": "px"}
    )
    tolerance: float = Field(
        0.02,
        ge=0.0,
        le=5.0,
        description="converged when no point moves more than this per iteration",
        json_schema_extra={"unit": "px"},
    )
    snap: float = Field(
        2.0,
        ge=0.0,
        le=10.0,
        description="after the snake stops, move points to the edge ridge within "
        "this distance along the normal (0 = off)",
        json_schema_extra={"unit": "px"},
    )
    simplify: float = Field(
        1.0,
        ge=0.0,
        le=20.0,
        description="approxPolyDP tolerance of the output",
        json_schema_extra={"unit": "px"},
    )
    min_area_fraction: float = Field(
        0.04,
        ge=0.0,
        le=1.0,
        description="a fit smaller than this fraction of its outline's area has collapsed (error)",
        json_schema_extra={"unit": "1"},
    )
    grabcut_iterations: int = Field(
        5, ge=1, le=50, description="cv2.grabCut iterations", json_schema_extra={"unit": "1"}
    )
    grabcut_band: float = Field(
        16.0,
        ge=0.0,
        le=200.0,
        description="grabcut: width of the outline's inner band marked "
        "probable background (the rest inside is probable foreground)",
        json_schema_extra={"unit": "px"},
    )


def background_likeness(
    image: np.ndarray, outline: np.ndarray, sigma: float, bins: int = 12
) -> np.ndarray:
    """(h, w) in [0, 1]: how much each pixel's colour looks like what lies around the outline.

    The rough outline is drawn a few px outside the part, so a ring along it (4 px outside to 3 px
    inside) is background (or other parts). A pixel's likeness is h_ring(c) / (h_ring(c) + h_in(c))
    over colour histograms of the ring and of the outline's interior (part plus some background),
    rescaled so that ring colours read 1 and colours found only inside read 0.
    """
    import cv2

    h, w = image.shape[:2]
    inside = rasterise(outline, (w, h)).astype(np.uint8)
    grown = cv2.dilate(inside, np.ones((9, 9), np.uint8))
    shrunk = cv2.erode(inside, np.ones((7, 7), np.uint8))
    ring = (grown > 0) & (shrunk == 0)
    core = shrunk > 0
    smooth = cv2.GaussianBlur(image, (0, 0), max(sigma, 0.5))
    index = (smooth.astype(np.int32) * bins) // 256
    flat = (index[..., 0] * bins + index[..., 1]) * bins + index[..., 2]
    size = bins**3
    h_ring = np.bincount(flat[ring], minlength=size).astype(np.float64)
    h_core = np.bincount(flat[core], minlength=size).astype(np.float64)
    h_ring /= max(h_ring.sum(), 1.0)
    h_core /= max(h_core.sum(), 1.0)
    ratio = h_ring / np.maximum(h_ring + h_core, 1e-12)
    likeness = np.clip((ratio[flat] - 0.2) / 0.3, 0.0, 1.0).astype(np.float32)
    return cv2.GaussianBlur(likeness, (0, 0), 1.0)


def relax_snake(
    edges: np.ndarray,
    outline: np.ndarray,
    params: SnakeParams,
    blocked: np.ndarray | None = None,
    likeness: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Shrink a closed snake from ``outline`` onto the strong edges of ``edges`` (h, w).

    ``blocked`` (h, w) in [0, 1] scales the edge map down where edges are not this part's.
    ``likeness`` (h, w) in [0, 1] (background_likeness) scales the balloon: it runs over what looks
    like the surroundings and stops where the part's own colours begin.
    Returns the final snake (N, 2) and the number of iterations run.
    """
    import cv2

    strength = edges if blocked is None else edges * blocked
    peak = max(float(np.percentile(strength, 99.5)), 1e-6)
    normalised = np.clip(strength / peak, 0, 1).astype(np.float32)
    normalised = cv2.GaussianBlur(normalised, (0, 0), 1.0)
    force = np.stack(np.gradient(normalised)[::-1], axis=-1)  # (fx, fy) up the ridge
    if likeness is None:
        stall = np.clip(1.0 - strength / params.edge_threshold, 0.0, 1.0) ** 2
    else:
        stall = likeness / (1.0 + (strength / (3 * params.edge_threshold)) ** 2)

    points = resample_closed(outline, params.spacing)
    orientation = np.sign(polygon_area(points))
    system = None
    still = 0
    last_area = initial = abs(polygon_area(points))
    iteration = 0
    for iteration in range(1, params.iterations + 1):
        if system is None:
            system = internal_row(len(points), params.alpha, params.beta)
            system[0] += params.gamma
        normals = inward_normals(points, orientation)
        push = params.balloon * bilinear(stall, points)[:, None] * normals
        pull = params.edge_weight * bilinear(force, points)
        moved = solve_circulant(system, params.gamma * points + push + pull)
        delta = moved - points
        length = np.linalg.norm(delta, axis=1, keepdims=True)
        moved = points + delta * np.minimum(1.0, MAX_STEP / np.maximum(length, 1e-9))
        points = moved
        if iteration % 10 == 0:
            # converged: the area swept in 10 iterations is below tolerance px along the perimeter
            signed = polygon_area(points)
            if (
                np.sign(signed) != orientation
                or abs(signed) < 0.25 * params.min_area_fraction * initial
            ):
                return np.zeros((0, 2)), iteration  # shrank to nothing (and turned inside out)
            area = abs(signed)
            perimeter = float(np.hypot(*np.diff(np.vstack([points, points[:1]]), axis=0).T).sum())
            still = still + 1 if abs(last_area - area) < 10 * params.tolerance * perimeter else 0
            last_area = area
            if still >= 3:
                break
            resampled = resample_closed(remove_loops(points), params.spacing)
            if len(resampled) != len(points):
                system = None
            points = resampled
    if params.snap > 0:
        points = snap_to_edges(remove_loops(points), strength, orientation, params.snap)
    return points, iteration


def snap_to_edges(
    points: np.ndarray, edges: np.ndarray, orientation: float, reach: float, step: float = 0.25
) -> np.ndarray:
    """Move each snake point along its normal to the strongest edge within +-``reach`` px.

    The balloon stalls where the part's colours begin, which blur spreads a little outside the
    boundary; the edge ridge is the boundary. A point whose profile has no clear peak stays.
    """
    normals = inward_normals(points, orientation)
    offsets = np.arange(-reach, reach + step / 2, step)
    samples = points[:, None, :] + offsets[None, :, None] * normals[:, None, :]
    profile = bilinear(edges, samples.reshape(-1, 2)).reshape(len(points), len(offsets))
    best = profile.argmax(axis=1)
    peak = profile[np.arange(len(points)), best]
    clear = peak > 1.2 * np.median(profile, axis=1)
    shift = np.where(clear, offsets[best], 0.0)
    # a median over neighbours keeps single points from jumping to a stray texture edge
    stacked = np.stack([np.roll(shift, k) for k in (-2, -1, 0, 1, 2)])
    shift = np.median(stacked, axis=0)
    return points + shift[:, None] * normals


def grabcut_region(
    image: np.ndarray,
    outline: np.ndarray,
    band: float,
    iterations: int,
    sure_background: np.ndarray | None = None,
) -> np.ndarray:
    """Polygon of the foreground cv2.grabCut finds inside ``outline`` (image coords).

    Mask seeds: outside the outline = background; within ``band`` px inside it = probable
    background; the rest = probable foreground (a thin outline keeps a core of at least 1/3 of its
    inscribed radius). ``sure_background`` (h, w) bool adds known background inside the outline.
    """
    import cv2

    h, w = image.shape[:2]
    inside = rasterise(outline, (w, h)).astype(np.uint8)
    depth = cv2.distanceTransform(inside, cv2.DIST_L2, 5)
    core_depth = min(band, 0.67 * float(depth.max()))
    mask = np.full((h, w), cv2.GC_BGD, np.uint8)
    mask[inside > 0] = cv2.GC_PR_BGD
    mask[depth > core_depth] = cv2.GC_PR_FGD
    if sure_background is not None:
        mask[sure_background & (inside > 0)] = cv2.GC_BGD
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.grabCut(image, mask, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    fg = ((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)).astype(np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(fg, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    largest = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    return largest


def crop_box(
    outline: np.ndarray, margin: float, size: tuple[int, int]
) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) integer box around ``outline`` grown by ``margin``, inside the frame."""
    width, height = size
    x0, y0 = np.floor(outline.min(axis=0) - margin).astype(int)
    x1, y1 = np.ceil(outline.max(axis=0) + margin).astype(int) + 1
    return max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)


def fit_part(
    image: np.ndarray, outline: np.ndarray, params: SnakeParams, blocked: np.ndarray | None = None
) -> np.ndarray:
    """Fit one part inside its rough outline on ``image`` (BGR uint8, full frame); image coords.

    ``blocked`` (h, w) in [0, 1], full frame: where edges belong to other parts (1 = this part's).
    Returns the simplified polygon, or an empty (0, 2) array if nothing was found.
    """
    h, w = image.shape[:2]
    x0, y0, x1, y1 = crop_box(outline, 12 + 3 * params.sigma, (w, h))
    crop = image[y0:y1, x0:x1]
    local = outline - [x0, y0]
    if params.method == "grabcut":
        sure_bg = None if blocked is None else blocked[y0:y1, x0:x1] < 0.5
        polygon = grabcut_region(
            crop, local, params.grabcut_band, params.grabcut_iterations, sure_bg
        )
    else:
        edges = edge_map(crop, params.sigma)
        likeness = background_likeness(crop, local, params.sigma) if params.colour else None
        polygon, _ = relax_snake(
            edges, local, params, None if blocked is None else blocked[y0:y1, x0:x1], likeness
        )
    if len(polygon) < 3:
        return np.zeros((0, 2))
    return simplify(polygon, params.simplify) + [x0, y0]


def fit_contours(
    image: np.ndarray, contours: Contours, params: SnakeParams
) -> dict[str, np.ndarray]:
    """Fit every part's outline on ``image``; part name -> polygon (image coords).

    Overlaps: a first pass fits every part alone. Then a part Q whose first fit lies mostly (>= 70%
    of its area) inside part P's outline, and is smaller than P's, is taken to be drawn over P (a
    beater over its base): when P is refitted, edges inside Q's first fit (grown by 2 px) are
    ignored, so P's snake runs through Q and closes over it with its own tension instead of wrapping
    around Q. Raises NodeError naming the part when a fit collapses.
    """
    import cv2

    h, w = image.shape[:2]
    first = {}
    for name, outline in contours.parts.items():
        first[name] = _checked_fit(name, contours.frame, image, outline, params, None)
    if len(first) < 2:
        return first
    areas = {n: abs(polygon_area(p)) for n, p in first.items()}
    fitted = dict(first)
    for name, outline in contours.parts.items():
        outline_mask = rasterise(outline, (w, h))
        covered = np.zeros((h, w), bool)
        for other, polygon in first.items():
            if other == name or areas[other] >= areas[name]:
                continue
            other_mask = rasterise(polygon, (w, h))
            inside = np.logical_and(other_mask, outline_mask).sum() / max(other_mask.sum(), 1)
            if inside >= 0.7:
                covered |= other_mask
        if covered.any():
            grown = cv2.dilate(covered.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
            fitted[name] = _checked_fit(
                name,
                contours.frame,
                image,
                outline,
                params,
                np.where(grown, 0.0, 1.0).astype(np.float32),
            )
    return fitted


def _checked_fit(
    name: str,
    frame: int,
    image: np.ndarray,
    outline: np.ndarray,
    params: SnakeParams,
    blocked: np.ndarray | None,
) -> np.ndarray:
    polygon = fit_part(image, outline, params, blocked)
    outline_area = abs(polygon_area(outline))
    if len(polygon) < 3 or abs(polygon_area(polygon)) < params.min_area_fraction * outline_area:
        area = abs(polygon_area(polygon)) if len(polygon) >= 3 else 0.0
        raise NodeError(
            f"part {name!r}, frame {frame}: the {params.method} fit collapsed to {area:.0f} px^2 "
            f"of the outline's {outline_area:.0f} px^2: no part boundary (edges or texture) "
            "inside the outline; draw it around the part, or check the frame"
        )
    return polygon


@node(
    "snake.fit",
    version=1,
    params=SnakeParams,
    inputs={"video": "Video", "contours": "Contours"},
    outputs={"polygons": "Contours"},
)
def run_snake_fit(ctx, params: SnakeParams, video, contours: Contours):
    """Shrink-wrap the rough outlines onto the parts' boundaries on the outlines' frame."""
    if contours.size is not None and tuple(contours.size) != tuple(video.size):
        raise NodeError(
            f"contours were drawn on a {contours.size[0]}x{contours.size[1]} frame, "
            f"the video is {video.width}x{video.height}"
        )
    if not 0 <= contours.frame < video.frame_count:
        raise NodeError(
            f"contours are on frame {contours.frame}, the clip has frames "
            f"0..{video.frame_count - 1}"
        )
    image = video.frame(contours.frame)
    ctx.progress(0, len(contours.parts), "fitting outlines")
    polygons = fit_contours(image, contours, params)
    for name, polygon in polygons.items():
        ctx.log(
            f"part {name!r}: {len(polygon)} vertices, {abs(polygon_area(polygon)):.0f} px^2 "
            f"(outline {abs(polygon_area(contours.parts[name])):.0f} px^2)"
        )
    ctx.progress(len(contours.parts), len(contours.parts), "fitted")
    return {"polygons": Contours(parts=polygons, frame=contours.frame, size=video.size)}
