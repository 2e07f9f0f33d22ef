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
The method ``snake`` is nodes/snake_offset.py, the polygon geometry nodes/snake_geometry.py, the
parameters nodes/snake_params.py.
Coordinates: image pixels, x right, y down, pixel (i, j) centred on (x, y) = (j, i), on the
outlines' frame of the clip.
"""

from __future__ import annotations

import numpy as np

from engine.registry import NodeError, node
from nodes.geometry import polygon_area, resample_closed
from nodes.snake_geometry import (
    bilinear,
    edge_map,
    rasterise,
    remove_loops,
    simplify,
)
from nodes.snake_offset import fit_outlines_jointly
from nodes.snake_params import SnakeParams
from nodes.types import Contours

# --- methods "balloon" and "grabcut": one part at a time ------------------------------------
MAX_STEP = 1.0  # px per iteration: keeps the explicit edge force from overshooting a ridge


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


# --- fitting every outline ----------------------------------------------------------------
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
    from nodes.track import track_parts
    from nodes.track_params import TrackParams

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
