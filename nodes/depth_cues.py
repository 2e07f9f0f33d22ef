"""Depth evidence between overlapping parts (image px, grey levels): which outline shows on the
first frame (``first_frame_depth``) and, on later frames, whose frame-0 appearance the overlap's
pixels match (``overlap_errors``, ``front_by_error``). track.parts votes with them; track.hinged
re-votes the parts it hinged. ``depth_graph``: the order the votes make, which doll.build ranks
and snake.refine masks by."""

from __future__ import annotations

import networkx as nx
import numpy as np

from nodes.crops import bbox, raster
from nodes.geometry import polygon_area
from nodes.rigid import apply, invert

PRIOR_WEIGHT = 3  # the frame-0 boundary cue counts as this many frames of overlap votes
MIN_VOTE_MARGIN = 2  # a depth order is believed once it leads by this many votes
SMALL_OVERLAP_PX = 8  # informative pixels below which an overlap is not even pooled


def boundary_contrast(
    smooth: np.ndarray,
    poly: np.ndarray,
    other: np.ndarray,
    offset: float = 3.0,
    spacing: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Colour contrast across ``poly``'s outline where it runs inside ``other`` (and across a line
    ``2 * offset`` px further inside ``poly``, as the texture's own baseline).

    ``smooth`` is a box-filtered BGR float image. Returns (edge, baseline) contrasts per sample
    (grey levels). If ``poly`` is in front of ``other``, its outline separates two different
    textures there; if it is behind, the outline is invisible and the edge contrast is no stronger
    than the baseline.
    """
    import cv2

    h, w = smooth.shape[:2]
    pts, normals = [], []
    sign = 1.0 if polygon_area(poly) > 0 else -1.0  # outward normal direction for either winding
    for a, b in zip(poly, np.roll(poly, -1, 0), strict=True):
        d = b - a
        length = float(np.hypot(*d))
        if length < 1e-6:
            continue
        k = max(int(length / spacing), 1)
        u = (np.arange(k) + 0.5) / k
        pts.append(a + u[:, None] * d)
        n = np.array([d[1], -d[0]]) / length * sign
        normals.append(np.broadcast_to(n, (k, 2)))
    if not pts:
        return np.zeros(0), np.zeros(0)
    p = np.vstack(pts)
    n = np.vstack(normals)
    contour = other.astype(np.float32).reshape(-1, 1, 2)
    depth = np.array([cv2.pointPolygonTest(contour, (float(x), float(y)), True) for x, y in p])
    margin = 2 * offset + 2
    ok = depth > margin
    ok &= (p[:, 0] > margin + 3 * offset) & (p[:, 0] < w - margin - 3 * offset)
    ok &= (p[:, 1] > margin + 3 * offset) & (p[:, 1] < h - margin - 3 * offset)
    p, n = p[ok], n[ok]
    if len(p) == 0:
        return np.zeros(0), np.zeros(0)

    def sample(q: np.ndarray) -> np.ndarray:
        ix = np.clip(np.round(q[:, 0]).astype(int), 0, w - 1)
        iy = np.clip(np.round(q[:, 1]).astype(int), 0, h - 1)
        return smooth[iy, ix]

    outside, inside1, inside2 = (
        sample(p + offset * n),
        sample(p - offset * n),
        sample(p - 3 * offset * n),
    )
    edge = np.linalg.norm(outside - inside1, axis=1)
    baseline = np.linalg.norm(inside1 - inside2, axis=1)
    return edge, baseline


# frame-0 cue, one outline inside the other: its edge contrast over the texture's baseline above
# EDGE_SEEN: it is in front; below EDGE_UNSEEN: behind. Measured on the first frames of 6 figures x
# 5 seeds (107-111 pairs decided): EDGE_UNSEEN 0.8 and 0.85 both make 8 wrong calls (thighs at the
# hip), 0.85 one more right one (the bvh walker's far upper arm, wholly behind the torso: 0.81;
# undecided, track.parts followed the torso's texture with it); 0.9 makes 3 more wrong calls
EDGE_SEEN = 1.3
EDGE_UNSEEN = 0.85


def first_frame_depth(
    frame: np.ndarray, polygons: dict[str, np.ndarray], names: list[str], min_samples: int = 6
) -> np.ndarray:
    """Frame-0 depth guess per overlapping pair from which outline is visible inside the overlap.

    Returns (n, n) int: prior[i, j] = 1 when part i looks in front of part j on the first frame.
    """
    import cv2

    smooth = cv2.blur(frame.astype(np.float32), (5, 5))
    n = len(names)
    prior = np.zeros((n, n), np.int64)
    for i, a in enumerate(names):
        for j in range(i + 1, n):
            b = names[j]
            pa, pb = polygons[a], polygons[b]
            if np.any(np.minimum(pa.max(0), pb.max(0)) - np.maximum(pa.min(0), pb.min(0)) < 4):
                continue
            score = []
            for poly, other in ((pa, pb), (pb, pa)):
                edge, baseline = boundary_contrast(smooth, poly, other)
                if len(edge) < min_samples:
                    score.append(None)
                else:
                    score.append(float(np.median(edge)) / (float(np.median(baseline)) + 2.0))
            sa, sb = score
            if sa is not None and sb is not None:
                if max(sa, sb) > 1.2 * min(sa, sb):
                    prior[(i, j) if sa > sb else (j, i)] = 1
            elif sa is not None or sb is not None:
                k, other_k, s_k = (i, j, sa) if sa is not None else (j, i, sb)
                if s_k > EDGE_SEEN:
                    prior[k, other_k] = 1
                elif s_k < EDGE_UNSEEN:
                    prior[other_k, k] = 1
    return prior


def overlap_errors(
    gray: np.ndarray,
    ref_a: np.ndarray,
    ref_b: np.ndarray,
    poly_a: np.ndarray,
    poly_b: np.ndarray,
    A_a: np.ndarray,
    A_b: np.ndarray,
) -> tuple[int, int, float, float] | None:
    """Depth evidence where two parts' current polygons (image px) overlap, each eroded by 1 px:
    (overlap pixels, informative pixels, mean |frame - a's frame-0 pixels fetched through A_a|,
    the same for b) over the informative pixels, those the two motions (2x3, frame 0 -> now) send
    to frame-0 places more than 1.5 px apart: there the front part's reference matches the
    frame and the hidden one's does not, whatever the order on frame 0. ``ref_a``, ``ref_b``: each
    part's appearance in frame-0 coordinates (frame 0's grey for parts outlined there). Errors in
    grey levels, NaN without informative pixels; None where the boxes barely overlap. Grey images
    uint8."""
    import cv2

    lo = np.maximum(poly_a.min(0), poly_b.min(0))
    hi = np.minimum(poly_a.max(0), poly_b.max(0))
    if np.any(hi - lo < 2):
        return None
    box = bbox(np.array([lo, hi]), 1, gray.shape[1::-1])
    x0, y0, x1, y1 = box
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    kernel = np.ones((3, 3), np.uint8)
    overlap = (cv2.erode(raster([poly_a], box), kernel) > 0) & (
        cv2.erode(raster([poly_b], box), kernel) > 0
    )
    ys, xs = np.nonzero(overlap)
    pix = np.stack([xs + x0, ys + y0], 1).astype(np.float64)
    to_a, to_b = invert(A_a), invert(A_b)
    # where the two frame-0 places differ: one affine map of the pixels, not two
    informative = np.sum(apply(to_a - to_b, pix) ** 2, 1) > 1.5**2
    n_info = int(np.count_nonzero(informative))
    if n_info == 0:
        return len(xs), 0, np.nan, np.nan
    pix = pix[informative]
    cur = gray[y0:y1, x0:x1][ys[informative], xs[informative]].astype(np.float32)
    errors = []
    for back, ref_gray in ((apply(to_a, pix), ref_a), (apply(to_b, pix), ref_b)):
        mx = back[:, 0].astype(np.float32).reshape(1, -1)
        my = back[:, 1].astype(np.float32).reshape(1, -1)
        ref = cv2.remap(ref_gray, mx, my, cv2.INTER_LINEAR).reshape(-1)
        errors.append(float(np.mean(np.abs(cur - ref.astype(np.float32)))))
    return len(xs), n_info, errors[0], errors[1]


def front_by_error(error_a: float, error_b: float) -> int:
    """1 when a is in front (its reference matches the overlap clearly better: by max(1.5, 20%)
    grey levels), -1 when b is, 0 when neither."""
    if abs(error_a - error_b) > max(1.5, 0.2 * max(error_a, error_b)):
        return 1 if error_a < error_b else -1
    return 0


def depth_graph(
    names: list[str], occlusion: np.ndarray, in_front: list[tuple[str, str]] = ()
) -> nx.DiGraph:
    """The "in front of" relation of occlusion votes (n, n; [i, j]: i seen in front of j): an edge
    i -> j where i leads, the pairs set by hand (``in_front``, names; acyclic, which doll.build
    checks) added with an infinite margin, cycles broken at their weakest margin. The depth order
    of doll.build and the nearer parts of snake.refine."""
    occ = np.asarray(occlusion, dtype=np.float64)
    n = len(names)
    graph = nx.DiGraph()
    graph.add_nodes_from(range(n))
    for i in range(n):
        for j in range(n):
            margin = occ[i, j] - occ[j, i]
            if margin > 0:
                graph.add_edge(i, j, margin=margin)
    for a, b in in_front:
        i, j = names.index(a), names.index(b)
        if graph.has_edge(j, i):
            graph.remove_edge(j, i)
        graph.add_edge(i, j, margin=np.inf)
    while True:
        try:
            cycle = nx.find_cycle(graph)
        except nx.NetworkXNoCycle:
            break
        weakest = min(cycle, key=lambda e: graph.edges[e[0], e[1]]["margin"])
        graph.remove_edge(weakest[0], weakest[1])
    return graph
