"""snake.fit: shrink-wrap rough user outlines onto part boundaries on the first frame (paper §2).

``method: snake`` (default; ``fit_outlines_jointly``): the joint outline-offset snake. The part's
boundary is its rough outline moved in along the outline's normals by a looseness d(s) (6-15 px,
``loose_min``/``loose_max``) that varies slowly along the outline. d is measured on the first edge
(colour gradient) along each normal, then on the first edge into the part's own colours, smoothed
robustly; where a nearer part hides the boundary (depth order of overlapping parts from colour,
``depth_order``) d is bridged from the visible stretches on both sides, relaxing towards the
median looseness seen on all outlines over long gaps (``hidden_length``), so the polygon is the
whole part.

``method: balloon`` (ALGORITHMS.md "snake.fit"): the rough outline is resampled densely and relaxed
as a closed Kass-Witkin-Terzopoulos snake, semi-implicitly,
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

Overlapping parts (balloon, grabcut): see ``fit_contours``. docs/snake.md has the measurements.
Coordinates: image pixels, x right, y down, pixel (i, j) centred on (x, y) = (j, i), on the
outlines' frame of the clip.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.geometry import polygon_area
from nodes.types import Contours


# --- geometry ----------------------------------------------------------------------------------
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


def visible_fractions(
    polygons: dict[str, np.ndarray], depth: dict[str, int], size: tuple[int, int]
) -> dict[str, float]:
    """Per part: the fraction of its polygon's pixels (``rasterise``) that no nearer part's
    polygon covers (``depth``: 0 = nearest)."""
    masks = {n: rasterise(p, size) for n, p in polygons.items()}
    out = {}
    for n, mask in masks.items():
        shown = mask.copy()
        for other, m in masks.items():
            if depth[other] < depth[n]:
                shown &= ~m
        out[n] = float(shown.sum() / max(mask.sum(), 1))
    return out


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


MIN_LOOP_AREA = 1.0  # px^2: reversed loops smaller than this are left in the polygon


def cut_reversed_loops(points: np.ndarray, reach: int = 64) -> np.ndarray:
    """Cut the loops of a closed polyline (K, 2) that wind against its own orientation: the
    swallowtails an inward offset makes where the outline bends tighter than the offset (its
    corners). A crossing of edges i and j (at most ``reach`` points apart) closes the loop of
    points i+1..j; a reversed one of at least MIN_LOOP_AREA is replaced by the crossing point.
    Loops wound the polyline's own way (a curl into the part) are kept."""
    from nodes.io import segments_cross

    k = len(points)
    reach = min(reach, k // 2)
    if k < 8 or reach < 3:
        return points
    own = np.sign(polygon_area(points))
    ends = np.roll(points, -1, axis=0)
    i = np.repeat(np.arange(k), reach - 1)
    j = (i + np.tile(np.arange(2, reach + 1), k)) % k
    hit = segments_cross(points[i], ends[i], points[j], ends[j])
    points = points.copy()
    keep = np.ones(k, bool)
    for a, b in sorted(zip(i[hit], j[hit], strict=True), key=lambda e: (e[1] - e[0]) % k):
        loop = (a + 1 + np.arange((b - a) % k)) % k
        # smaller loops are the sub-pixel wiggles of a smooth outline's offset: left, since the
        # tracks downstream move with a fit's last tenth of a pixel (docs/snake.md, step 6)
        if not keep[loop].all() or polygon_area(points[loop]) * own > -MIN_LOOP_AREA:
            continue
        # the two edges as the cuts so far left them (a cut moves its loop's first point)
        p, q, r, s = points[a], points[(a + 1) % k], points[b], points[(b + 1) % k]
        u, v = q - p, s - r
        den = u[0] * v[1] - u[1] * v[0]
        t = ((r - p)[0] * v[1] - (r - p)[1] * v[0]) / den if den else 0.5
        points[loop[0]] = p + t * u
        keep[loop[1:]] = False
    return points[keep]


def simplify(polygon: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker (cv2.approxPolyDP) of a closed polygon, px tolerance."""
    import cv2

    if tolerance is None or tolerance <= 0:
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

    method: Literal["snake", "balloon", "grabcut"] = Field(
        "snake",
        description="snake: joint outline-offset snake over all parts (completes hidden "
        "boundaries); balloon: balloon snake per part; grabcut: colour-model graph cut",
        json_schema_extra={"unit": ""},
    )
    loose_min: float = Field(
        6.0,
        ge=0.0,
        le=100.0,
        description="snake: the least distance of a rough outline outside its part",
        json_schema_extra={"unit": "px"},
    )
    loose_max: float = Field(
        15.0,
        ge=0.5,
        le=200.0,
        description="snake: the largest distance of a rough outline outside its part",
        json_schema_extra={"unit": "px"},
    )
    window: int = Field(
        15,
        ge=1,
        le=200,
        description="snake: half-width of the running median of the looseness along "
        "the outline (outline points, 1 px apart)",
        json_schema_extra={"unit": "px"},
    )
    colour: bool = Field(
        True,
        description="snake: a boundary is an edge into the part's own colours; balloon: the "
        "balloon runs over colours seen along the outline and stalls on the part's own "
        "(off: edges only)",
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
        description="balloon: Gaussian smoothing before the gradient",
        json_schema_extra={"unit": "px"},
    )
    profile_sigma: float = Field(
        1.0,
        ge=0.0,
        le=10.0,
        description="snake: Gaussian smoothing before the gradient sampled along the "
        "outline's normals (1.5: rich-texture thin parts lose 0.02-0.05 IoU)",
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
        description="balloon: edge strength at which the balloon is halved (stalls on "
        "stronger edges); snake: a third of it is the least edge of a boundary",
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
    simplify: float | None = Field(
        None,
        ge=0.0,
        le=20.0,
        description="approxPolyDP tolerance of the output; None: 0.1 for the snake (its points "
        "are 1 px apart; 0.3 px already costs thin parts 0.01 IoU), 1.0 for balloon and grabcut",
        json_schema_extra={"unit": "px"},
    )
    hidden_length: float | None = Field(
        10.0,
        gt=0.0,
        le=1000.0,
        description="snake: a stretch without a boundary measurement (hidden, or no edge in "
        "range) is bridged from its ends, relaxing over this length towards the median "
        "looseness seen on all outlines (None: linear)",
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
    if params.method == "snake":
        polygons, seen = fit_outlines_jointly(image, {"part": outline}, params)
        if seen["part"] < MIN_SEEN:
            return np.zeros((0, 2))
        return simplify(polygons["part"], _tolerance(params))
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
    return simplify(polygon, _tolerance(params)) + [x0, y0]


# --- method "snake": the joint outline-offset snake -------------------------------------------
# A rough outline runs 6-15 px outside its part, roughly parallel to its boundary, so the part's
# boundary is the outline moved inwards along its normals by a looseness d(s) that varies slowly
# along the outline. The snake is that offset curve: d is measured where the boundary is seen
# (the first edge into the part's own colours along the inward normal) and smoothed robustly
# (running median; points far from it dropped), and where a nearer part hides the boundary d is
# interpolated along the outline from the visible stretches on both sides. Parts are fitted
# together: which of two overlapping parts is nearer is decided from colour (the pixels the two
# fits share look like the nearer part's own pixels).
PROFILE_NEAR, PROFILE_FAR, PROFILE_STEP = 2.0, 20.0, 0.25  # px along the inward normal
COLOUR_BINS = 8  # histogram bins per channel of the colour models
ROBUST_TOLERANCE = 1.5  # px: a measured looseness this far from the running median is dropped
OCCLUSION_REACH = 1.0  # px: a boundary found this close to a nearer part is that part's edge
COLOUR_RELATIVE = 0.2  # colour re-measure: least edge, x the profile's maximum
RARE_LEVEL = 0.5  # a colour below this x the uniform density around the outline is not background


def smooth_normals(points: np.ndarray, orientation: float, half: int = 3) -> np.ndarray:
    """Unit inward normals of a densely sampled closed curve, from chords over +-``half`` points."""
    tangent = np.roll(points, -half, axis=0) - np.roll(points, half, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return normal if orientation > 0 else -normal


def _circular_window(values: np.ndarray, half: int) -> np.ndarray:
    n = len(values)
    return values[(np.arange(n)[:, None] + np.arange(-half, half + 1)[None]) % n]


def circular_interp(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``values`` of a closed sequence with the invalid entries linearly interpolated (cyclic)."""
    n = len(values)
    if valid.all() or not valid.any():
        return values.copy()
    index = np.flatnonzero(valid)
    xp = np.concatenate([index - n, index, index + n])
    return np.interp(np.arange(n), xp, np.tile(values[valid], 3))


def bridge_fill(
    values: np.ndarray, valid: np.ndarray, prior: float, length: float | None
) -> np.ndarray:
    """``values`` of a closed sequence (1 px apart) with the invalid runs filled (cyclic).

    A gap is filled with the conditional mean of an Ornstein-Uhlenbeck process of mean ``prior``
    and correlation length ``length`` (px) pinned to the values at both ends: linear
    interpolation across a short gap, relaxing towards ``prior`` in the middle of a long one
    (None: plain linear interpolation).
    """
    n = len(values)
    if valid.all() or not valid.any():
        return values.copy()
    index = np.flatnonzero(valid)
    known = np.concatenate([index - n, index, index + n])
    tiled = np.tile(values[valid], 3) - prior
    pos = np.arange(n)
    right = np.searchsorted(known, pos)
    a = (pos - known[right - 1]).astype(float)  # px to the previous valid point
    b = (known[right] - pos).astype(float)  # px to the next one
    if length is None:
        filled = (tiled[right - 1] * b + tiled[right] * a) / (a + b)
    else:
        # sinh ratios, written with exponentials that cannot overflow on long gaps
        g = (a + b) / length
        wl = np.exp(-a / length) * (1 - np.exp(-2 * b / length)) / (1 - np.exp(-2 * g))
        wr = np.exp(-b / length) * (1 - np.exp(-2 * a / length)) / (1 - np.exp(-2 * g))
        filled = tiled[right - 1] * wl + tiled[right] * wr
    return np.where(b == 0, tiled[right], filled) + prior


def robust_looseness(
    d: np.ndarray,
    valid: np.ndarray,
    half: int,
    prior: float,
    length: float | None,
    hidden: np.ndarray | None = None,
    rounds: int = 1,
) -> np.ndarray:
    """Smooth looseness (px) along a closed outline from measurements ``d`` where ``valid``.

    A running median (+-``half`` points) of the valid measurements (gaps linearly bridged) gives
    the looseness where the boundary is seen; invalid runs are filled from it by ``bridge_fill``:
    on ``hidden`` points (behind a nearer part) towards ``prior`` over gaps much longer than
    ``length``, elsewhere (no edge in range, outliers) linearly; a running mean (+-half/2)
    smooths the result. Measured points farther than ROBUST_TOLERANCE from it are dropped and the
    smoothing is redone (``rounds`` times).
    """
    ok = valid if valid.sum() >= 3 else np.ones_like(valid)

    def smooth(mask: np.ndarray) -> np.ndarray:
        median = np.median(_circular_window(circular_interp(d, mask), half), axis=1)
        filled = bridge_fill(median, mask, prior, None)
        if hidden is not None and hidden.any():
            filled = np.where(hidden, bridge_fill(median, mask, prior, length), filled)
        return _circular_window(filled, max(1, half // 2)).mean(axis=1)

    estimate = smooth(ok)
    for _ in range(rounds):
        keep = ok & (np.abs(d - estimate) <= ROBUST_TOLERANCE)
        if keep.sum() < 3:
            break
        ok = keep
        estimate = smooth(ok)
    return estimate


def profile_peaks(profile: np.ndarray, relative: float) -> np.ndarray:
    """(N, K) bool: local maxima of each row at least ``relative`` x the row's maximum."""
    top = profile.max(axis=1, keepdims=True)
    peak = np.zeros_like(profile, bool)
    inner = profile[:, 1:-1]
    peak[:, 1:-1] = (
        (inner >= profile[:, :-2]) & (inner > profile[:, 2:]) & (inner >= relative * top)
    )
    return peak


def subpixel_offset(profile: np.ndarray, index: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Offsets (px) of the peaks ``index`` of each profile row, refined by a parabola."""
    i = np.clip(index, 1, profile.shape[1] - 2)
    rows = np.arange(len(profile))
    a, b, c = profile[rows, i - 1], profile[rows, i], profile[rows, i + 1]
    den = a - 2 * b + c
    safe = np.where(np.abs(den) > 1e-9, den, 1.0)
    shift = np.where(np.abs(den) > 1e-9, 0.5 * (a - c) / safe, 0.0)
    step = offsets[1] - offsets[0]
    return offsets[i] + np.clip(shift, -1.0, 1.0) * step


def colour_index(image: np.ndarray, bins: int = COLOUR_BINS) -> np.ndarray:
    """(h, w) int: index of each pixel's colour in a bins^3 histogram (BGR uint8 image)."""
    q = (image.astype(np.int32) * bins) // 256
    return (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]


def _histogram(index: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    if mask.sum() == 0:
        return None
    h = np.bincount(index[mask], minlength=COLOUR_BINS**3).astype(np.float64)
    return h / h.sum()


def depth_order(
    masks: dict[str, np.ndarray], index: np.ndarray, min_pixels: int = 60
) -> dict[tuple[str, str], bool | None]:
    """(p, q) -> True when part p is in front of q (None: no overlap to judge), from colour.

    Where the masks of p and q overlap (pixels of few other masks), the image shows the nearer
    part: the overlap's colour histogram is compared (Bhattacharyya) with each part's own pixels
    (inside no other mask, else outside the other one). A part whose own pixels are too few is
    judged alone: in front when the overlap looks like the other part with coefficient < 0.5.
    """
    import cv2

    names = list(masks)
    count = sum(m.astype(np.uint8) for m in masks.values())
    kernel = np.ones((3, 3), np.uint8)

    def eroded(mask: np.ndarray) -> np.ndarray:
        return cv2.erode(mask.astype(np.uint8), kernel) > 0

    front: dict[tuple[str, str], bool | None] = {}
    for i, p in enumerate(names):
        for q in names[i + 1 :]:
            overlap = np.zeros_like(count, bool)
            for layers in (2, 3, len(names)):
                overlap = eroded(masks[p] & masks[q] & (count <= layers))
                if overlap.sum() >= 20:
                    break
            if overlap.sum() < 20:
                front[p, q] = front[q, p] = None
                continue
            scores = []
            for a, b in ((p, q), (q, p)):
                own = eroded(masks[a] & (count == 1))
                if own.sum() < min_pixels:
                    own = eroded(masks[a] & ~masks[b])
                h_own, h_overlap = _histogram(index, own), _histogram(index, overlap)
                ok = own.sum() >= min_pixels and h_own is not None
                scores.append(float(np.sqrt(h_own * h_overlap).sum()) if ok else None)
            sp, sq = scores
            if sp is None and sq is None:
                front[p, q] = front[q, p] = None
                continue
            p_front = sq < 0.5 if sp is None else (sp >= 0.5 if sq is None else sp >= sq)
            front[p, q], front[q, p] = p_front, not p_front
    return front


class _Outline:
    """One part's outline, its normals, edge profiles and measured looseness (working state)."""

    def __init__(self, outline: np.ndarray, edges: np.ndarray, index: np.ndarray):
        self.points = resample_closed(outline, 1.0)
        self.normals = smooth_normals(self.points, np.sign(polygon_area(self.points)))
        self.offsets = np.arange(PROFILE_NEAR, PROFILE_FAR + PROFILE_STEP / 2, PROFILE_STEP)
        samples = self.points[:, None, :] + self.offsets[None, :, None] * self.normals[:, None, :]
        flat = samples.reshape(-1, 2)
        self.profile = bilinear(edges, flat).reshape(len(self.points), len(self.offsets))
        h, w = edges.shape
        col = np.clip(np.round(flat[:, 0]).astype(int), 0, w - 1)
        row = np.clip(np.round(flat[:, 1]).astype(int), 0, h - 1)
        self.colours = index[row, col].reshape(self.profile.shape)
        peaks = profile_peaks(self.profile, 0.5)
        first = np.where(peaks.any(axis=1), peaks.argmax(axis=1), self.profile.argmax(axis=1))
        self.d = subpixel_offset(self.profile, first, self.offsets)
        self.strength = self.profile[np.arange(len(first)), first]
        self.valid = np.ones(len(self.points), bool)
        self.estimate = self.d.copy()

    def inrange(self, params: SnakeParams) -> np.ndarray:
        return (self.d >= params.loose_min) & (self.d <= params.loose_max)

    def polygon(self, params: SnakeParams, prior: float) -> np.ndarray:
        self.estimate = robust_looseness(
            self.d,
            self.valid & self.inrange(params),
            params.window,
            prior,
            params.hidden_length,
            ~(self.valid & self.inrange(params)),
        )
        # the offset curve folds back over itself where the outline bends tighter than the
        # looseness (its corners): those swallowtails are no boundary
        return cut_reversed_loops(self.points + self.estimate[:, None] * self.normals)

    def remeasure_by_colour(self, likeness: np.ndarray, rare: np.ndarray) -> None:
        """The first edge (>= COLOUR_RELATIVE x the profile's peak) with others' colours outside
        (likeness < 0.5 over 2 px) and inside this part's colours (likeness >= 0.5) or colours
        rare around the outline (``rare`` >= 0.5: a blotch of the part's texture lying on its
        boundary is not background); points with none keep their value."""
        k = int(round(2.0 / PROFILE_STEP))
        inside = np.stack([np.roll(likeness, -j, axis=1) for j in range(2, k + 1)]).mean(0)
        outside = np.stack([np.roll(likeness, j, axis=1) for j in range(2, k + 1)]).mean(0)
        rare_in = np.stack([np.roll(rare, -j, axis=1) for j in range(2, k + 1)]).mean(0)
        inner = (inside >= 0.5) | (rare_in >= 0.5)
        peaks = profile_peaks(self.profile, COLOUR_RELATIVE) & inner & (outside < 0.5)
        peaks[:, : k + 1] = False
        peaks[:, -k - 1 :] = False
        found = peaks.any(axis=1)
        d = subpixel_offset(self.profile, peaks.argmax(axis=1), self.offsets)
        self.d = np.where(found, d, self.d)


def looseness_prior(state: dict[str, _Outline], params: SnakeParams) -> float:
    """The looseness (px) a long hidden stretch relaxes to: the median looseness measured where
    the boundaries are seen, over every outline (how loosely this user draws)."""
    seen = [s.d[s.valid & s.inrange(params)] for s in state.values()]
    seen = np.concatenate(seen) if seen else np.zeros(0)
    return float(np.median(seen)) if len(seen) else 0.5 * (params.loose_min + params.loose_max)


def fit_outlines_jointly(
    image: np.ndarray,
    outlines: dict[str, np.ndarray],
    params: SnakeParams,
    passes: int = 3,
    placed: dict[str, np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Method "snake": every part's polygon (image coords) from all the outlines together.

    Pass 1 measures each outline's looseness from the first strong edge along its inward normals.
    Then, ``passes`` times: rasterise the current polygons, decide the depth order of overlapping
    pairs (``depth_order``), re-measure (first two passes, ``colour`` on) on the first edge into
    the part's own colours (histogram of the pixels only it covers against what lies around its
    outline), and drop the points whose boundary lies on (within OCCLUSION_REACH of) a nearer
    part: those stretches are hidden and interpolated. ``placed``: polygons of other parts on
    this image (fitted elsewhere and carried here), which take part in the depth order and hide
    boundaries but are not refitted. Returns the polygons and, per part, the fraction of outline
    points whose boundary edge was seen (strength >= edge_threshold / 3).
    """
    import cv2

    h, w = image.shape[:2]
    edges = edge_map(image, params.profile_sigma)
    index = colour_index(cv2.GaussianBlur(image, (0, 0), 1.0))
    state = {n: _Outline(o, edges, index) for n, o in outlines.items()}
    seen = {n: float(np.mean(s.strength >= params.edge_threshold / 3)) for n, s in state.items()}
    prior = looseness_prior(state, params)
    polygons = {n: s.polygon(params, prior) for n, s in state.items()}
    placed = placed or {}
    if len(state) + len(placed) == 1 and not params.colour:
        return polygons, seen
    grow = np.ones((3, 3), np.uint8)
    for k in range(passes):
        masks = {n: rasterise(p, (w, h)) for n, p in (placed | polygons).items()}
        front = depth_order(masks, index)
        count = sum(m.astype(np.uint8) for m in masks.values())
        if params.colour and k < 2:
            for n, s in state.items():
                own = cv2.erode(
                    (masks[n] & (count == 1)).astype(np.uint8), np.ones((5, 5), np.uint8)
                )
                drawn = rasterise(outlines[n], (w, h)).astype(np.uint8)
                around = cv2.dilate(drawn, np.ones((9, 9), np.uint8))
                rest = (around > 0) & ~(cv2.dilate(masks[n].astype(np.uint8), grow) > 0)
                h_own = np.bincount(index[own > 0], minlength=COLOUR_BINS**3) + 0.5
                h_rest = np.bincount(index[rest], minlength=COLOUR_BINS**3) + 0.5
                h_own, h_rest = h_own / h_own.sum(), h_rest / h_rest.sum()
                rare = (h_rest < RARE_LEVEL / COLOUR_BINS**3).astype(float)
                s.remeasure_by_colour((h_own / (h_own + h_rest))[s.colours], rare[s.colours])
        distance = {
            n: cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, 3)
            for n, m in masks.items()
        }
        for n, s in state.items():
            foot = s.points + s.d[:, None] * s.normals
            col = np.clip(np.round(foot[:, 0]).astype(int), 0, w - 1)
            row = np.clip(np.round(foot[:, 1]).astype(int), 0, h - 1)
            s.valid = np.ones(len(s.points), bool)
            for other in masks:
                if other != n and front.get((other, n)):
                    s.valid &= distance[other][row, col] > OCCLUSION_REACH
        prior = looseness_prior(state, params)
        polygons = {n: s.polygon(params, prior) for n, s in state.items()}
    return polygons, seen


def fit_contours(
    image: np.ndarray,
    contours: Contours,
    params: SnakeParams,
    placed: dict[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Fit every part's outline on ``image``; part name -> polygon (image coords).

    Overlaps: a first pass fits every part alone. Then a part Q whose first fit lies mostly (>= 70%
    of its area) inside part P's outline, and is smaller than P's, is taken to be drawn over P (a
    beater over its base): when P is refitted, edges inside Q's first fit (grown by 2 px) are
    ignored, so P's snake runs through Q and closes over it with its own tension instead of wrapping
    around Q. ``placed``: other parts' polygons on ``image`` (method snake only; see
    fit_outlines_jointly). Raises NodeError naming the part when a fit collapses.
    """
    import cv2

    if params.method == "snake":
        return _fit_jointly_checked(image, contours, params, placed)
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


def _tolerance(params: SnakeParams) -> float:
    """The output's approxPolyDP tolerance (px): params.simplify, or the method's default."""
    if params.simplify is not None:
        return params.simplify
    return 0.1 if params.method == "snake" else 1.0


MIN_SEEN = 0.2  # method snake: a part whose outline sees its boundary on fewer points has none


def _fit_jointly_checked(
    image: np.ndarray,
    contours: Contours,
    params: SnakeParams,
    placed: dict[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    polygons, seen = fit_outlines_jointly(image, dict(contours.parts), params, placed=placed)
    out = {}
    for name, polygon in polygons.items():
        outline_area = abs(polygon_area(contours.parts[name]))
        polygon = simplify(polygon, _tolerance(params))
        area = abs(polygon_area(polygon))
        if seen[name] < MIN_SEEN or area < params.min_area_fraction * outline_area:
            raise NodeError(
                f"part {name!r}, frame {contours.frame}: the snake fit collapsed: a boundary edge "
                f"(>= {params.edge_threshold / 3:.1f} grey levels/px) is seen from "
                f"{100 * seen[name]:.0f}% of the outline (needs {100 * MIN_SEEN:.0f}%), fit "
                f"{area:.0f} px^2 of the outline's {outline_area:.0f} px^2: no part boundary "
                "(edges or texture) inside the outline; draw it around the part, or check the frame"
            )
        out[name] = polygon
    return out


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


def carried_polygons(
    video, polygons: dict[str, np.ndarray], fitted_on: dict[str, int], frame: int
) -> tuple[dict[str, np.ndarray], str]:
    """``polygons`` (image px, each on its frame ``fitted_on``, all before ``frame``) carried to
    ``frame`` by track.parts' tracker (default parameters) from the first of those frames, and
    what was left out: parts it loses on the way, or all of them where it cannot track them
    (its message)."""
    from nodes.track import TrackParams, track_parts

    start = min(fitted_on.values())
    rows = {n: f - start for n, f in fitted_on.items() if f > start}
    try:
        tracks = track_parts(
            video.frames(start, frame + 1), polygons, TrackParams(), part_rows=rows
        )
    except NodeError as error:
        return {}, f" (not tracked: {error})"
    row = frame - start
    carried = {n: tracks.polygons(n)[row] for n in polygons if not tracks.lost[n][row]}
    lost = [n for n in polygons if n not in carried]
    return carried, (f"; lost on the way: {', '.join(lost)}" if lost else "")


@node(
    "snake.fit",
    version=6,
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
    by_frame: dict[int, dict[str, np.ndarray]] = {}
    for name, outline in contours.parts.items():
        by_frame.setdefault(contours.frame_of(name), {})[name] = outline
    for frame, parts in sorted(by_frame.items()):
        if not 0 <= frame < video.frame_count:
            raise NodeError(
                f"contours: {', '.join(parts)} outlined on frame {frame}, the clip has frames "
                f"0..{video.frame_count - 1}"
            )
    ctx.progress(0, len(contours.parts), "fitting outlines")
    polygons: dict[str, np.ndarray] = {}
    fitted_on: dict[str, int] = {}
    # parts outlined on a later frame are fitted on that frame, with the others outlined there
    # and the parts fitted on earlier frames carried there (they hide those parts' boundaries)
    for frame, parts in sorted(by_frame.items()):
        placed = {}
        if polygons and params.method == "snake":
            placed, why = carried_polygons(video, polygons, fitted_on, frame)
            ctx.log(
                f"frame {frame}: {', '.join(placed) or 'no part'} of the parts fitted before "
                f"carried there by tracking{why}"
            )
        fitted = fit_contours(
            video.frame(frame), Contours(parts=parts, frame=frame), params, placed
        )
        polygons.update(fitted)
        fitted_on.update(dict.fromkeys(fitted, frame))
    polygons = {name: polygons[name] for name in contours.parts}
    for name, polygon in polygons.items():
        ctx.log(
            f"part {name!r}: {len(polygon)} vertices, {abs(polygon_area(polygon)):.0f} px^2 "
            f"(outline {abs(polygon_area(contours.parts[name])):.0f} px^2)"
            + (f", frame {contours.frame_of(name)}" if name in contours.part_frames else "")
        )
    ctx.progress(len(contours.parts), len(contours.parts), "fitted")
    return {
        "polygons": Contours(
            parts=polygons,
            frame=contours.frame,
            size=video.size,
            part_frames=dict(contours.part_frames),
        )
    }
