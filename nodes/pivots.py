"""pivot.detect: joints between tracked rigid parts (paper eq. 5-10) and the ``world`` pseudo-part.

Coordinates: first-frame image pixels (x right, y down). A part's transform A(t) (PartTracks)
maps first-frame image coordinates to frame t. A joint between parts a and b is a first-frame
point j that both carry to the same place at every frame: A_a(t) j = A_b(t) j. ``world`` is a
pseudo-part whose transform is the identity, so a pendulum's pivot (outside the frame, its string
invisible) is the first-frame point about which the bob turns in the image.

Two estimators (docs/pivots.md has the benchmark):
- ``svd`` (the paper): for each instant t, b's points expressed in a's frame at t and t + dt give
  the rows of eq. 9; the right-singular vector of the smallest singular value gives R, u and the
  fixed point f = (I - R)^-1 u (eq. 10). Points are centred and scaled first (Hartley). Done for
  both roles (a held still, b held still); per-instant estimates combined by a weighted median.
- ``global``: least squares over all frames of A_a(t) f_a = A_b(t) f_b (four unknowns,
  Huber-weighted), far better conditioned: it uses the rotation since frame 0, not that over dt.
Neither estimates pivot and translation together (the paper's ambiguity, §2): the pivot is fixed
in both parts' frames by construction.

A candidate is accepted when the roles agree within ``tolerance_px``, the joint keeps the two parts
together (median separation |A_a(t) j - A_b(t) j| within ``tolerance_px``), and j lies inside both
parts' polygons grown by ``margin_px`` in nearly all frames. For world edges the inside test is
replaced by a circle test: the part's centroid keeps a constant distance to the pivot.

World pivots from the arc (``arc``): a circle fitted to the part's centroid path (Kasa, then
Gauss-Newton) gives a second world pivot; it is used (edge ``source: "arc"``) when it is well
conditioned and the rotation-based estimate failed or the part's own rotation disagrees with the
arc's angle (a bob that spins on its string, or is too smooth to show its rotation).
"""

from __future__ import annotations

import numpy as np

from engine.registry import node
from nodes.geometry import polygon_area, polygon_centroid
from nodes.pivot_estimators import pivot_global, pivot_svd_role
from nodes.pivot_params import PivotParams
from nodes.transforms import (
    apply_transforms,
    compose_transforms,
    identity_transforms,
    invert_transforms,
    transform_angles,
)
from nodes.types import WORLD, PartTracks, PivotGraph
from nodes.world_pivot import world_arc, world_edge_from_arc


# --- polygon geometry ----------------------------------------------------------------------------
def signed_distance(polygons: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance (px, negative inside) of point t to polygon t: polygons (T, K, 2), points
    (T, 2)."""
    a = polygons
    b = np.roll(polygons, -1, axis=1)
    ab = b - a
    ap = points[:, None, :] - a
    denom = np.maximum((ab**2).sum(-1), 1e-12)
    u = np.clip((ap * ab).sum(-1) / denom, 0, 1)
    dist = np.linalg.norm(ap - u[..., None] * ab, axis=-1).min(1)
    py = points[:, None, 1]
    px = points[:, None, 0]
    crosses = (a[..., 1] > py) != (b[..., 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[..., 0] + (py - a[..., 1]) * ab[..., 0] / ab[..., 1]
    inside = (crosses & (px < x_at)).sum(1) % 2 == 1
    return np.where(inside, -dist, dist)


def interior_points(poly: np.ndarray, count: int = 40) -> np.ndarray:
    """The polygon's vertices plus about ``count`` grid points inside it (first-frame px)."""
    poly = np.asarray(poly, dtype=np.float64)
    lo, hi = poly.min(0), poly.max(0)
    area = max(abs(polygon_area(poly)), 1.0)
    step = max(np.sqrt(area / count), 0.5)
    xs = np.arange(lo[0] + step / 2, hi[0], step)
    ys = np.arange(lo[1] + step / 2, hi[1], step)
    grid = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    if len(grid):
        d = signed_distance(np.broadcast_to(poly, (len(grid),) + poly.shape), grid)
        grid = grid[d < 0]
    return np.concatenate([poly, grid])


# --- one candidate edge ---------------------------------------------------------------------------


def _names(a: str, b: str) -> str:
    return f"part {b!r} and the world" if a == WORLD else f"parts {a!r}, {b!r}"


def evaluate_pair(
    a: str,
    b: str,
    A_a: np.ndarray,
    A_b: np.ndarray,
    ref_a: np.ndarray | None,
    ref_b: np.ndarray,
    valid: np.ndarray,
    params: PivotParams,
) -> dict:
    """Estimate and test the joint between a (or ``world``, ref_a None) and b. Returns an edge
    dict."""
    T = len(valid)
    used = int(valid.sum())
    is_world = a == WORLD
    edge = {
        "a": a,
        "b": b,
        "method": params.method,
        "pivot": None,
        "pivot_in": {},
        "frames_used": used,
        "frames_total": T,
        "rotation_range_deg": 0.0,
        "residual_px": None,
        "agreement_px": None,
        "spread_px": None,
        "inside_fraction": None,
        "radius_px": None,
        "radius_spread": None,
        "score": 0.0,
        "accepted": False,
        "why": "",
        "barely_rotate": False,
    }
    if used < params.min_frames:
        edge["why"] = (
            f"no pivot: {_names(a, b)} are both tracked in only {used} of {T} frames "
            f"(min_frames {params.min_frames})"
        )
        return edge
    rel = compose_transforms(invert_transforms(A_a[valid]), A_b[valid])
    phi = transform_angles(rel)
    rng = float(np.degrees(phi.max() - phi.min()))
    edge["rotation_range_deg"] = rng
    min_rot = np.radians(params.min_rotation)
    if rng < params.min_rotation:
        edge["barely_rotate"] = True
        edge["why"] = (
            f"no pivot: {_names(a, b)} rotate by at most {rng:.1f} deg relative to each "
            f"other over the clip (min_rotation {params.min_rotation:g} deg)"
        )
        if not is_world and ref_a is not None and _overlap_fraction(ref_a, ref_b) > 0.5:
            edge["why"] += "; they overlap: the same rigid part outlined twice?"
        return edge

    if not is_world and not _ever_touch(A_a[valid], A_b[valid], ref_a, ref_b, params.margin_px):
        edge["why"] = (
            f"no pivot: {_names(a, b)} never come within margin_px {params.margin_px:g} px of "
            f"each other"
        )
        return edge

    if params.method == "svd":
        pts_b = interior_points(ref_b)
        pts_a = pts_b if is_world else interior_points(ref_a)
        role_a = pivot_svd_role(A_a, A_b, pts_b, valid, params.dt, min_rot)
        role_b = pivot_svd_role(A_b, A_a, pts_a, valid, params.dt, min_rot)
        n_inst = min(len(role_a["instants"]), len(role_b["instants"]))
        if role_a["pivot"] is None or role_b["pivot"] is None or n_inst < params.min_frames:
            step = np.degrees(max(role_a["max_step_rad"], role_b["max_step_rad"]))
            edge["why"] = (
                f"no pivot: {_names(a, b)} turn by at most {step:.1f} deg over dt="
                f"{params.dt} frames: {n_inst} instants reach min_rotation "
                f"{params.min_rotation:g} deg (need {params.min_frames}; raise dt)"
            )
            return edge
        f_a, f_b = role_a["pivot"], role_b["pivot"]
        edge["spread_px"] = max(role_a["spread_px"], role_b["spread_px"])
        edge["instants"] = n_inst
    else:
        f_a, f_b = pivot_global(A_a, A_b, valid, huber_px=max(params.tolerance_px / 2, 0.5))
    edge["pivot_in"] = {a: f_a.tolist(), b: f_b.tolist()}
    pivot = (f_a + f_b) / 2
    edge["pivot"] = pivot.tolist()
    agreement = float(np.linalg.norm(f_a - f_b))
    # world positions of the joint as carried by each part, on tracked frames
    ja = apply_transforms(A_a[valid], f_a[None])[:, 0]
    jb = apply_transforms(A_b[valid], f_b[None])[:, 0]
    residual = float(np.median(np.linalg.norm(ja - jb, axis=1)))
    edge["agreement_px"], edge["residual_px"] = agreement, residual
    tol = params.tolerance_px
    reasons = []
    if is_world:
        centre = polygon_centroid(ref_b)
        c_t = apply_transforms(A_b[valid], centre[None])[:, 0]
        r = np.linalg.norm(c_t - pivot, axis=1)
        radius = float(r.mean())
        spread = float(r.std() / max(radius, 1e-9))
        edge["radius_px"], edge["radius_spread"] = radius, spread
        # far pivots magnify angular noise: the tolerance grows with the radius
        tol = max(tol, params.circle_tolerance * radius / 3)
        quality = max(0.0, 1 - spread / params.circle_tolerance)
        if spread > params.circle_tolerance:
            reasons.append(
                f"its centroid's distance to the pivot varies by {100 * spread:.1f}% "
                f"(circle_tolerance {100 * params.circle_tolerance:g}%)"
            )
    else:
        pa = apply_transforms(A_a[valid], ref_a)
        pb = apply_transforms(A_b[valid], ref_b)
        mid = (ja + jb) / 2
        grown = (signed_distance(pa, mid) <= params.margin_px) & (
            signed_distance(pb, mid) <= params.margin_px
        )
        inside = float(grown.mean())
        edge["inside_fraction"] = inside
        quality = inside
        if inside < params.min_inside:
            reasons.append(
                f"the joint lies inside both parts (grown by {params.margin_px:g} px) in "
                f"only {100 * inside:.0f}% of frames (min_inside "
                f"{100 * params.min_inside:g}%)"
            )
    if agreement > tol:
        reasons.append(
            f"the two roles' estimates differ by {agreement:.1f} px (tolerance {tol:.1f})"
        )
    if residual > tol:
        reasons.append(
            f"the joint does not hold them together: median separation {residual:.1f} px "
            f"(tolerance {tol:.1f})"
        )
    edge["score"] = float(quality / (1 + residual / tol + agreement / tol))
    if reasons:
        edge["why"] = f"no pivot: {_names(a, b)}: " + "; ".join(reasons)
    else:
        edge["accepted"] = True
        where = "outside the frame " if is_world and not _in_frame(pivot, None) else ""
        edge["why"] = (
            f"pivot {where}at ({pivot[0]:.1f}, {pivot[1]:.1f}) px, separation "
            f"{residual:.2f} px, roles agree within {agreement:.2f} px"
        )
    if used < T:
        edge["why"] += f" [used {used} of {T} frames where both are tracked]"
    return edge


def _in_frame(point: np.ndarray, size: tuple[int, int] | None) -> bool:
    if size is None:
        return True
    return 0 <= point[0] < size[0] and 0 <= point[1] < size[1]


def _ever_touch(
    A_a: np.ndarray, A_b: np.ndarray, ref_a: np.ndarray, ref_b: np.ndarray, margin: float
) -> bool:
    """Can the two parts' polygons come within ``margin`` of each other on some frame?

    Bounding circles about each polygon's centroid, in a's first-frame frame (conservative: True
    unless they never touch). A joint must lie inside both grown polygons, so parts that never
    touch have none and need no estimate.
    """
    ca, cb = polygon_centroid(ref_a), polygon_centroid(ref_b)
    ra = np.linalg.norm(ref_a - ca, axis=1).max()
    rb = np.linalg.norm(ref_b - cb, axis=1).max() * np.sqrt(np.abs(np.linalg.det(A_b[:, :, :2])))
    ra_t = ra * np.sqrt(np.abs(np.linalg.det(A_a[:, :, :2])))
    gap = np.linalg.norm(apply_transforms(A_b, cb)[:, 0] - apply_transforms(A_a, ca)[:, 0], axis=1)
    return bool(np.any(gap <= ra_t + rb + margin))


def _overlap_fraction(p: np.ndarray, q: np.ndarray) -> float:
    """Fraction of the smaller polygon's interior points inside the other (first frame)."""
    small, big = (p, q) if abs(polygon_area(p)) < abs(polygon_area(q)) else (q, p)
    pts = interior_points(small)
    d = signed_distance(np.broadcast_to(big, (len(pts),) + big.shape), pts)
    return float((d < 0).mean())


def inside_fraction(p: np.ndarray, q: np.ndarray) -> float:
    """Fraction of polygon p's interior points inside polygon q (first-frame px)."""
    pts = interior_points(p)
    d = signed_distance(np.broadcast_to(q, (len(pts),) + q.shape), pts)
    return float((d < 0).mean())


def riding_motion(A_x: np.ndarray, A_n: np.ndarray, ref_x: np.ndarray) -> np.ndarray:
    """(T,) px: farthest any vertex of x's polygon lies from where n's motion carries it (x's
    motion relative to n, per frame)."""
    rel = compose_transforms(invert_transforms(A_n), A_x)
    return np.linalg.norm(apply_transforms(rel, ref_x) - ref_x, axis=-1).max(1)


def riders(
    names: list[str],
    A: dict[str, np.ndarray],
    ref: dict[str, np.ndarray],
    valid: dict[str, np.ndarray],
    ride_px: float = 2.0,
    min_frames: int = 5,
) -> dict[str, tuple[str, str]]:
    """Parts that move as another part they lie inside: {rider: (carrier, explanation)}.

    A part hidden behind a bigger one on the outlines' frame (a far arm behind the torso) has only
    the bigger part's texture inside its outline; tracked, it moves with that part, and every joint
    the bigger part has is found again as the rider's. Of a pair, the part with fewer tracked
    frames (then the smaller) rides. ``ride_px``: see PivotParams; ``min_frames``: frames both
    must be tracked on."""
    out: dict[str, tuple[str, str]] = {}
    if ride_px <= 0:
        return out
    for x in names:
        for n in names:
            if n == x or x in out or out.get(n, ("",))[0] == x:
                continue
            both = valid[x] & valid[n]
            if both.sum() < min_frames:
                continue
            if (valid[x].sum(), abs(polygon_area(ref[x]))) > (
                valid[n].sum(),
                abs(polygon_area(ref[n])),
            ):
                continue
            inside = inside_fraction(ref[x], ref[n])
            if inside < 0.5:
                continue
            # most frames, not all: a rider's false recoveries elsewhere are what it also shows
            riding = riding_motion(A[x][both], A[n][both], ref[x]) <= ride_px
            if riding.mean() >= 0.8:
                out[x] = (
                    n,
                    f"part {x!r} lies {100 * inside:.0f}% inside {n!r}'s outline and moves with it "
                    f"(within ride_px {ride_px:g} px on {int(riding.sum())} of the "
                    f"{int(both.sum())} frames both are tracked): what was tracked is {n!r}'s "
                    f"texture or a part fixed on it",
                )
    return out


def polygons_touch(p: np.ndarray, q: np.ndarray, margin: float) -> bool:
    """Do the first-frame polygons touch (within margin)?"""
    dp = signed_distance(np.broadcast_to(q, (len(p),) + q.shape), p)
    dq = signed_distance(np.broadcast_to(p, (len(q),) + p.shape), q)
    return bool(min(dp.min(), dq.min()) <= margin)


def tracked_frames(tracks: PartTracks, name: str) -> np.ndarray:
    """(T,) bool: frames where the part is tracked (not lost, finite transform)."""
    A = tracks.transforms[name]
    ok = np.isfinite(A).all(axis=(1, 2))
    lost = tracks.lost.get(name)
    if lost is not None:
        ok &= ~np.asarray(lost, bool)
    return ok


def detect_pivots(tracks: PartTracks, params: PivotParams) -> PivotGraph:
    """Every pair of parts (and each part with the world): estimate, test, explain."""
    names = list(tracks.names)
    T = len(tracks)
    valid = {n: tracked_frames(tracks, n) for n in names}
    A = {n: np.where(np.isfinite(tracks.transforms[n]), tracks.transforms[n], 0.0) for n in names}
    ref = {n: np.asarray(tracks.reference[n], float) for n in names}
    edges: list[dict] = []
    messages: list[str] = []
    for n in names:
        lost = T - int(valid[n].sum())
        if lost:
            messages.append(
                f"part {n!r}: lost in {lost} of {T} frames; pairs use only frames where "
                f"both parts are tracked"
            )
    pairs = [(names[i], names[j]) for i in range(len(names)) for j in range(i + 1, len(names))]
    if params.world:
        pairs += [(WORLD, n) for n in names]
    for a, b in pairs:
        if a == WORLD:
            A_a, ref_a, v = identity_transforms(T), None, valid[b]
        else:
            A_a, ref_a, v = A[a], ref[a], valid[a] & valid[b]
        edge = evaluate_pair(a, b, A_a, A[b], ref_a, ref[b], v, params)
        if a == WORLD and params.arc and v.sum() >= params.min_frames:
            edge = world_edge_from_arc(edge, world_arc(A[b][v], ref[b], params), b, params)
        if edge["accepted"] and a == WORLD:
            edge["outside_frame"] = not _in_frame(np.array(edge["pivot"]), tuple(tracks.size))
            if edge["outside_frame"]:
                edge["why"] = edge["why"].replace("pivot at", "pivot outside the frame at")
        edges.append(edge)
        near = a == WORLD or polygons_touch(ref[a], ref[b], params.margin_px)
        if not edge["accepted"] and near and (a != WORLD or len(names) == 1):
            messages.append(edge["why"])
    for x, (n, explanation) in riders(
        names, A, ref, valid, params.ride_px, params.min_frames
    ).items():
        messages.append(explanation)
        for e in edges:
            if e["accepted"] and x in (e["a"], e["b"]) and n not in (e["a"], e["b"]):
                other = e["b"] if e["a"] == x else e["a"]
                e["accepted"], e["score"] = False, 0.0
                e["why"] = (
                    f"no pivot: {explanation}, so its joint with {other!r} would be {n!r}'s "
                    f"(was: {e['why']})"
                )
                messages.append(e["why"])
    for n in names:
        mine = [e for e in edges if n in (e["a"], e["b"])]
        if not any(e["accepted"] for e in mine):
            if mine and all(e["barely_rotate"] for e in mine):
                messages.append(
                    f"part {n!r}: no pivot claimed: it rotates by at most "
                    f"{max(e['rotation_range_deg'] for e in mine):.1f} deg relative to "
                    f"every other part{' and the world' if params.world else ''} "
                    f"(min_rotation {params.min_rotation:g} deg)"
                )
            else:
                messages.append(
                    f"part {n!r}: no pivot with any part{' or the world' if params.world else ''}"
                )
    accepted = [e for e in edges if e["accepted"]]
    if not accepted:
        messages.append("no pivot claimed anywhere in the clip")
    return PivotGraph(names=names, edges=edges, messages=messages)


# --- node wrapper ------------------------------------------------------------------------------
@node(
    "pivot.detect",
    version=4,
    params=PivotParams,
    inputs={"tracks": "PartTracks"},
    outputs={"pivots": "PivotGraph"},
)
def run_pivot_detect(ctx, params: PivotParams, tracks: PartTracks) -> dict:
    """Joints between tracked parts and the world: the paper's SVD method or a global fit."""
    graph = detect_pivots(tracks, params)
    for e in graph.edges:
        if e["accepted"]:
            ctx.log(f"{e['a']} - {e['b']}: {e['why']}")
    for m in graph.messages:
        ctx.log(m)
    return {"pivots": graph}
