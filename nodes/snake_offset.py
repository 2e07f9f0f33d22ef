"""snake.fit's method ``snake``: each rough outline moved inwards along its normals by a
looseness d(s) measured from the edges it crosses, fitted jointly with the depth order of the
outlines (a nearer part's edge is not this one's; hidden stretches are bridged). Pure functions
on numpy arrays; image px (docs/snake.md "Methods")."""

from __future__ import annotations

import numpy as np

from nodes.geometry import polygon_area, resample_closed
from nodes.snake_geometry import bilinear, cut_reversed_loops, edge_map, rasterise
from nodes.snake_params import SnakeParams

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
