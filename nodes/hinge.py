"""track.hinged: re-fit weakly tracked parts as a rotation about a joint with a tracked neighbour.

A part mostly hidden behind nearer ones (a far thigh behind the near leg, a far arm behind the
torso) shows too few points for a 4-DOF similarity per frame, so ``track.parts`` flags it lost.
Hinged on a neighbour whose pose is known, the same part has one unknown per frame: its angle. For
every frame the part's visible frame-0 pixels are compared with the frame at a full circle of
angles (truncated absolute grey difference; pixels that nearer parts cover count a neutral cost),
and a dynamic programme over the clip picks the smooth angle path of least total cost.

Joint candidates for a part P and a neighbour N whose pose is known: the accepted pivot between
them; the least-squares joint over frames where both are known; and N's accepted pivots with other
parts that lie inside P (two thighs on one hip). Each is scored by the fit and the best kept.

Coordinates: image px of the tracks' first frame (x right, y down); angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from engine.registry import NodeError, node
from nodes.depth_cues import MIN_VOTE_MARGIN, front_by_error, overlap_errors
from nodes.geometry import bbox_diagonal
from nodes.hinge_chain import Chain, shoulder_at_length, solve_chain
from nodes.hinge_geometry import angle_costs, hinge_transforms, transform_scales
from nodes.parallel import each_frame
from nodes.pivots import (
    WORLD,
    _adjacent,
    apply_transforms,
    invert_transforms,
    pivot_global,
    riders,
    signed_distance,
    tracked_frames,
    transform_angles,
)
from nodes.types import PartTracks, PivotGraph


class HingeParams(BaseModel):
    """Parameters of track.hinged."""

    model_config = ConfigDict(extra="forbid")

    margin_px: float = Field(
        12.0, ge=0, description="neighbours: frame-0 polygons within this distance (px)"
    )
    angle_step_deg: float = Field(1.0, gt=0, le=5, description="angle grid step (deg)")
    max_step_deg: float = Field(
        15.0, gt=0, le=90, description="largest change of a part's angle between frames (deg)"
    )
    smoothness: float = Field(
        0.05, ge=0, description="path cost per degree of change between frames (grey levels)"
    )
    truncate: float = Field(
        40.0, gt=0, description="grey differences above this count as this much (grey levels)"
    )
    hidden_cost: float = Field(
        20.0, ge=0, description="cost of a point that a nearer part covers (grey levels)"
    )
    inset_px: int = Field(
        3, ge=0, le=10, description="reference points keep this far inside the outline (px)"
    )
    max_points: int = Field(400, ge=20, le=10000, description="reference points per part, at most")
    min_visible: float = Field(
        0.15, gt=0, le=1, description="a frame is measured when this fraction of points shows"
    )
    min_points: int = Field(20, ge=3, description="... and at least this many points show")
    part_cost: float = Field(
        0.35,
        gt=0,
        le=1,
        description="a hinge is taken when the median cost of its visible points over measured "
        "frames is at most this fraction of hidden_cost (and a frame when its own is)",
    )
    footage_cost: float = Field(
        1.75,
        ge=0,
        description="... or, if more, this multiple of what the footage's parts cost at their "
        "own tracked poses (median over the parts' tracked frames; real cloth folds and the "
        "light changes, synth barely does), at most hidden_cost; a chain's frame is found "
        "only within this multiple of the chain's own median cost",
    )
    contrast: float = Field(
        2.0,
        ge=0,
        description="a hinged frame is found when turning the part by contrast_deg or more "
        "costs at least this many grey levels more",
    )
    contrast_deg: float = Field(8.0, gt=0, description="see contrast (deg)")
    min_frames: int = Field(
        8, ge=3, description="least-squares joint candidates need this many frames of both"
    )
    min_rotation_deg: float = Field(
        10.0, ge=0, description="... and this range of relative rotation (deg)"
    )
    joint_tolerance_px: float = Field(
        4.0, gt=0, description="... and a median separation within this (px)"
    )
    blur_sigma: float = Field(1.0, ge=0, description="Gaussian blur of the grey frames (px)")
    chain_gain: float = Field(
        0.2,
        ge=0,
        le=1,
        description="a chain (a too-hidden part between a known one and one that shows) replaces "
        "the shown part's own hinge only when it lowers that part's cost by this fraction",
    )
    refine_joint_px: float = Field(
        1.5,
        ge=0,
        description="after choosing a joint, fit the images with it moved on a 3x3 grid of this "
        "step (px) and move it to the quadratic's minimum (0 = off)",
    )
    joint_slack_px: float = Field(
        1.5,
        ge=0,
        description="an end part (no other joint) hinged on a part that is itself hinged "
        "re-fits its hinged frames with the joint free within this distance (px) of where the "
        "parent carries it: the parent's pose is a hinge's guess too (0 = off)",
    )


@dataclass
class Candidate:
    """A hinge of ``part`` on ``parent`` at ``joint`` (first-frame image px)."""

    part: str
    parent: str
    joint: np.ndarray
    source: str
    cost: np.ndarray | None = None  # (T, A) mean cost per frame and angle, NaN where unmeasured
    visible: np.ndarray | None = None  # (T, A) fraction of points visible
    seen_cost: np.ndarray | None = None  # (T, A) mean cost of the visible points
    angles: np.ndarray | None = None  # (T,) chosen world angle since frame 0 (rad)
    path_cost: np.ndarray | None = None  # (T,) cost at the chosen angle
    score: float = np.inf
    extra: dict = field(default_factory=dict)


# --- pure functions ------------------------------------------------------------------------------
def reference_samples(
    grey0: np.ndarray, polygon: np.ndarray, hidden0: np.ndarray, max_points: int, inset: int
) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 2) on a grid inside ``polygon`` (at least ``inset`` px from its edge and from
    any part that may cover it on frame 0, ``hidden0`` bool image), and their grey values (K,)."""
    import cv2

    h, w = grey0.shape
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(polygon).astype(np.int32)], 1)
    mask &= ~hidden0.astype(np.uint8) & 1
    if inset > 0:
        mask = cv2.erode(mask, np.ones((2 * inset + 1, 2 * inset + 1), np.uint8))
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    step = max(1, int(np.ceil(np.sqrt(len(xs) / max_points))))
    keep = (xs % step == 0) & (ys % step == 0)
    pts = np.stack([xs[keep], ys[keep]], 1).astype(np.float64)
    return pts, grey0[ys[keep], xs[keep]].astype(np.float64)


def smooth_path(
    cost: np.ndarray, max_step: int, penalty: float, anchor: np.ndarray | None = None
) -> np.ndarray:
    """Indices (T,) into the circular angle grid minimising sum_t cost[t, a_t] + penalty |a_t -
    a_{t-1}| with |a_t - a_{t-1}| <= max_step (Viterbi). NaN cost rows carry no information."""
    T, A = cost.shape
    c = np.where(np.isfinite(cost), cost, 0.0)
    if anchor is not None:
        c = c + anchor
    steps = np.arange(-max_step, max_step + 1)
    source = (np.arange(A)[None, :] - steps[:, None]) % A  # options[k, a] come from a - steps[k]
    cost_of_step = penalty * np.abs(steps)[:, None]
    columns = np.arange(A)
    D = c[0].copy()
    back = np.zeros((T, A), np.int32)
    for t in range(1, T):
        options = D[source] + cost_of_step
        best = np.argmin(options, 0)
        back[t] = source[best, columns]
        D = options[best, columns] + c[t]
    path = np.zeros(T, np.int64)
    path[-1] = int(np.argmin(D))
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def refine_on_grid(cost: np.ndarray, path: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Sub-step angle (T,) at each path index by a parabola through the neighbouring costs."""
    T, A = cost.shape
    step = grid[1] - grid[0]
    out = grid[path].astype(np.float64)
    for t in range(T):
        i = path[t]
        c0, c1, c2 = cost[t, (i - 1) % A], cost[t, i], cost[t, (i + 1) % A]
        den = c0 - 2 * c1 + c2
        if np.isfinite(den) and den > 1e-9:
            out[t] += step * float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
    return out


def distinct_minimum(
    cost: np.ndarray, angles: np.ndarray, grid: np.ndarray, params: HingeParams
) -> np.ndarray:
    """(T,) bool: the cost at the chosen angle is at least ``contrast`` below the least cost at
    angles ``contrast_deg`` to 3 x ``contrast_deg`` away (a measured, not a flat, minimum)."""
    T, A = cost.shape
    step = grid[1] - grid[0]
    i = np.round((angles - grid[0]) / step).astype(int) % A
    near = int(round(np.radians(params.contrast_deg) / step))
    offsets = np.concatenate([np.arange(near, 3 * near + 1), -np.arange(near, 3 * near + 1)])
    around = cost[np.arange(T)[:, None], (i[:, None] + offsets[None, :]) % A]
    here = cost[np.arange(T), i]
    around = np.where(np.isfinite(around), around, np.inf).min(1)
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(around - here, nan=-1.0, posinf=-1.0) >= params.contrast


def motion_joint(
    transforms: dict[str, np.ndarray],
    known: dict[str, np.ndarray],
    part: str,
    parent: str,
    params: HingeParams,
) -> tuple[np.ndarray, int] | None:
    """The least-squares joint (first-frame px, as ``parent`` carries it; ``pivot_global``) of
    the two parts' motions over the frames both are known on, and how many those are; or None:
    fewer than ``min_frames``, a relative turn under ``min_rotation_deg``, or the joint holding
    them further apart than ``joint_tolerance_px`` (median)."""
    both = known[part] & known[parent]
    if both.sum() < params.min_frames:
        return None
    rel = np.unwrap(
        transform_angles(transforms[part][both]) - transform_angles(transforms[parent][both])
    )
    if np.degrees(rel.max() - rel.min()) < params.min_rotation_deg:
        return None
    f_parent, f_part = pivot_global(transforms[parent], transforms[part], both)
    sep = np.linalg.norm(
        apply_transforms(transforms[parent][both], f_parent)
        - apply_transforms(transforms[part][both], f_part),
        axis=-1,
    )
    if float(np.median(sep)) > params.joint_tolerance_px:
        return None
    return f_parent, int(both.sum())


def joint_candidates(
    part: str,
    parent: str,
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    edges: list[dict],
    params: HingeParams,
) -> list[Candidate]:
    """Joints (first-frame px) at which ``part`` may hang from ``parent``."""
    out: list[Candidate] = []
    ref = np.asarray(tracks.reference[part], float)
    for e in edges:
        if e["accepted"] and {e["a"], e["b"]} == {part, parent}:
            out.append(
                Candidate(
                    part,
                    parent,
                    np.asarray(e["pivot_in"][parent], float),
                    "pivot",
                    extra={"motion_frames": int(e.get("frames_used") or 0)},
                )
            )
    fit = motion_joint(transforms, known, part, parent, params)
    if fit is not None:
        joint, frames = fit
        out.append(Candidate(part, parent, joint, "least squares", extra={"motion_frames": frames}))
    for e in edges:
        if not e["accepted"] or parent not in (e["a"], e["b"]) or part in (e["a"], e["b"]):
            continue
        other = e["b"] if e["a"] == parent else e["a"]
        if other == WORLD:
            continue
        j = np.asarray(e["pivot_in"][parent], float)
        if signed_distance(ref[None], j[None])[0] <= params.margin_px:
            out.append(
                Candidate(part, parent, j, f"shared with {other!r}", extra={"shared": other})
            )
    overlap = overlap_centre(ref, np.asarray(tracks.reference[parent], float), params.margin_px)
    if overlap is not None and not out:
        out.append(Candidate(part, parent, overlap, "outline overlap"))
    unique: list[Candidate] = []
    for c in out:
        if all(np.linalg.norm(c.joint - u.joint) > 1.0 for u in unique):
            unique.append(c)
    return unique


def overlap_centre(p: np.ndarray, q: np.ndarray, margin: float) -> np.ndarray | None:
    """Centre (px) of where two frame-0 polygons overlap, each grown by ``margin``/2 (None if
    they do not): where the joint of two parts drawn overlapping at it lies."""
    import cv2

    lo = np.floor(np.minimum(p.min(0), q.min(0)) - margin).astype(int)
    hi = np.ceil(np.maximum(p.max(0), q.max(0)) + margin).astype(int)
    w, h = hi - lo + 1
    masks = []
    for poly in (p, q):
        m = np.zeros((h, w), np.uint8)
        cv2.fillPoly(m, [np.round(poly - lo).astype(np.int32)], 1)
        r = int(round(margin / 2))
        if r > 0:
            m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        masks.append(m)
    ys, xs = np.nonzero(masks[0] & masks[1])
    if len(xs) == 0:
        return None
    return np.array([xs.mean(), ys.mean()]) + lo


def coverage_bits(polygons: dict[int, np.ndarray], size: tuple[int, int]) -> np.ndarray:
    """(h, w) int64: bit i set where polygon i covers the pixel."""
    import cv2

    w, h = size
    out = np.zeros((h, w), np.int64)
    for i, poly in polygons.items():
        pts = np.round(poly).astype(np.int32)
        x0, y0 = np.maximum(pts.min(0), 0)
        x1, y1 = np.minimum(pts.max(0) + 1, (w, h))
        if x1 <= x0 or y1 <= y0:
            continue
        layer = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(layer, [pts - (x0, y0)], 1)
        out[y0:y1, x0:x1] |= layer.astype(np.int64) << i
    return out


def possibly_nearer(names: list[str], occlusion: np.ndarray, lead: float = 2.0) -> dict[str, int]:
    """Per part, the bit mask of the parts that may be in front of it: all others except those
    it is seen in front of by at least ``lead`` votes (track.parts' belief rule)."""
    occ = np.asarray(occlusion, float)
    out = {}
    for i, n in enumerate(names):
        bits = 0
        for j in range(len(names)):
            if j != i and occ[i, j] - occ[j, i] < lead:
                bits |= 1 << j
        out[n] = bits
    return out


def grey_of(frame: np.ndarray) -> np.ndarray:
    """A frame as uint8 grey (BGR or grey in)."""
    import cv2

    return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame


FRAME_CACHE_BYTES = 256 * 2**20  # grey frames kept between hinge_parts' passes over the clip


def cached_greys(video_frames, budget: int = FRAME_CACHE_BYTES):
    """``video_frames(start, stop)`` whose frames come back as uint8 grey, each decoded once while
    they fit in ``budget`` bytes; the rest are decoded again on every pass. hinge_parts passes
    over the clip once per candidate set and chain evaluation (39 times on the bvh walker)."""
    store: dict[int, np.ndarray] = {}
    used = 0

    def frames(start: int, stop: int):
        nonlocal used
        source = None
        for t in range(start, stop):
            if source is None and t in store:
                yield store[t]
                continue
            if source is None:
                source = iter(video_frames(t, stop))  # decoding from here on
            frame = next(source, None)
            if frame is None:
                return
            grey = grey_of(frame)
            if t not in store and used + grey.nbytes <= budget:
                store[t] = grey
                used += grey.nbytes
            yield grey

    return frames


def blurred_grey(frame: np.ndarray, params: HingeParams) -> np.ndarray:
    """A frame as float32 grey, blurred by ``blur_sigma``: what the costs compare."""
    import cv2

    grey = grey_of(frame).astype(np.float32)
    return cv2.GaussianBlur(grey, (0, 0), params.blur_sigma) if params.blur_sigma > 0 else grey


def covered(
    tracks: PartTracks,
    transforms: dict[str, np.ndarray],
    known: dict[str, np.ndarray],
    t: int,
    skip: tuple[str, ...] = (),
) -> np.ndarray:
    """``coverage_bits`` of frame t: bit i set where part names[i] (known there, not in ``skip``)
    lies at its pose."""
    names = list(tracks.names)
    polys = {
        names.index(n): apply_transforms(transforms[n][t : t + 1], tracks.reference[n])[0]
        for n in names
        if known[n][t] and n not in skip
    }
    return coverage_bits(polys, tracks.size)


def appearance_greys(video_frames, tracks: PartTracks) -> dict[int, np.ndarray]:
    """Row -> uint8 grey of every row a part takes its appearance from (row 0 always)."""
    rows = {0} | {tracks.appearance_row(n) for n in tracks.names}
    out = {}
    for row in sorted(rows):
        frame = next(iter(video_frames(tracks.start_frame + row, tracks.start_frame + row + 1)))
        out[row] = grey_of(frame)
    return out


def part_appearance(
    tracks: PartTracks, transforms: dict[str, np.ndarray], name: str, greys: dict[int, np.ndarray]
) -> np.ndarray:
    """Part ``name``'s appearance in first-frame coordinates: row 0's grey, or, for a part
    outlined on a later row k, row k's grey brought back by the part's transform there."""
    import cv2

    row = tracks.appearance_row(name)
    if row == 0:
        return greys[0]
    w, h = tracks.size
    A = transforms[name][row]
    return cv2.warpAffine(greys[row], A, (w, h), flags=cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR)


def part_samples(
    part: str,
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    greys: dict[int, np.ndarray],
    nearer: dict[str, int],
    params: HingeParams,
) -> tuple[np.ndarray, np.ndarray]:
    """``reference_samples`` of a part on its appearance row (first-frame coordinates)."""
    import cv2

    names = list(tracks.names)
    row = tracks.appearance_row(part)
    grey = greys[row].astype(np.float32)
    if params.blur_sigma > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), params.blur_sigma)
    polys = {
        n: apply_transforms(transforms[n][row : row + 1], np.asarray(tracks.reference[n], float))[0]
        for n in names
        if known[n][row]
    }
    bits = coverage_bits({names.index(n): q for n, q in polys.items()}, tracks.size)
    A = transforms[part][row : row + 1]
    polygon = apply_transforms(A, np.asarray(tracks.reference[part], float))[0]
    hidden = (bits & nearer[part]) != 0
    pts, vals = reference_samples(grey, polygon, hidden, params.max_points, params.inset_px)
    few = THIN_SAMPLES * params.min_points
    if len(pts) < few and params.inset_px > 1:
        # a thin part that shows (the bvh far forearm through snake.fit, ~5.5 px wide: 13-22
        # samples 3 px in) would go unmeasured on any frame a tenth of it is hidden; 1 px nearer
        # its edge it has 152-161. A part with fewer than min_points 3 px in and few 2 px in is
        # too hidden to match, as it was (the far upper arm: 0 and 0-3).
        thin = reference_samples(grey, polygon, hidden, params.max_points, params.inset_px - 1)
        if len(pts) >= params.min_points or len(thin[0]) >= few:
            pts, vals = thin
    if row and len(pts):
        pts = apply_transforms(invert_transforms(A), pts)[0]
    return pts, vals


def evaluate_candidates(
    frames,
    candidates: list[Candidate],
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    params: HingeParams,
    greys: dict[int, np.ndarray],
) -> None:
    """One pass over the frames: each candidate's (T, A) cost and visibility tables. ``greys``:
    the appearance rows (``appearance_greys``)."""

    T = len(tracks)
    names = list(tracks.names)
    nearer = possibly_nearer(names, tracks.occlusion)
    grid = np.radians(np.arange(-180.0, 180.0, params.angle_step_deg))
    refs = {
        p: part_samples(p, tracks, known, transforms, greys, nearer, params)
        for p in {c.part for c in candidates}
    }
    for c in candidates:
        c.cost = np.full((T, len(grid)), np.nan, np.float32)
        c.visible = np.zeros((T, len(grid)), np.float32)
        c.seen_cost = np.full((T, len(grid)), np.nan, np.float32)

    def measure(t: int, frame: np.ndarray) -> None:
        grey = blurred_grey(frame, params)
        bits = covered(tracks, transforms, known, t)
        for c in candidates:
            pts, vals = refs[c.part]
            if len(pts) < params.min_points or not known[c.parent][t]:
                continue
            A_par = transforms[c.parent][t : t + 1]
            joint_t = apply_transforms(A_par, c.joint)[0, 0]
            scale = float(transform_scales(A_par)[0])
            cost, vis, seen_cost = angle_costs(
                grey,
                (bits & nearer[c.part]) != 0,
                pts - c.joint,
                vals,
                joint_t,
                scale,
                grid,
                params.truncate,
                params.hidden_cost,
            )
            c.cost[t], c.visible[t], c.seen_cost[t] = cost, vis, seen_cost

    each_frame(frames, T, measure)
    for c in candidates:
        c.extra["grid"] = grid
        c.extra["points"] = len(refs[c.part][0])


def tracked_pose_costs(
    frames,
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    samples: dict[str, tuple[np.ndarray, np.ndarray]],
    params: HingeParams,
) -> dict[str, np.ndarray]:
    """Per part, the visible cost (grey levels) of its reference samples at its own tracked pose,
    on each ``known`` frame where enough of them show (``min_visible``, ``min_points``): what a
    right pose costs on this footage. ``frames`` iterates the tracks' clip."""

    names = list(tracks.names)
    nearer = possibly_nearer(names, tracks.occlusion)
    out: dict[str, list[float]] = {n: [] for n in names}
    for t, frame in enumerate(frames):
        if t >= len(tracks):
            break
        grey = blurred_grey(frame, params)
        bits = covered(tracks, tracks.transforms, known, t)
        for n in names:
            pts, vals = samples[n]
            if not known[n][t] or len(pts) < params.min_points:
                continue
            A = tracks.transforms[n][t]
            _, visible, seen = angle_costs(
                grey,
                (bits & nearer[n]) != 0,
                pts,
                vals,
                A[:, 2],
                float(transform_scales(A[None])[0]),
                np.array([np.arctan2(A[1, 0], A[0, 0])]),
                params.truncate,
                params.hidden_cost,
            )
            if visible[0] >= params.min_visible and visible[0] * len(pts) >= params.min_points:
                out[n].append(float(seen[0]))
    return {n: np.array(v) for n, v in out.items()}


def cost_limit(costs: dict[str, np.ndarray], params: HingeParams) -> tuple[float, float]:
    """(limit, footage) grey levels: a hinge (and a hinged frame) is taken when its visible cost
    is at most ``limit``: ``part_cost`` x ``hidden_cost``, or ``footage_cost`` x ``footage`` if
    more (``footage``: the median of ``tracked_pose_costs`` over every part's frames; NaN if
    none), at most ``hidden_cost``."""
    pooled = [v for v in costs.values() if len(v)]
    footage = float(np.median(np.concatenate(pooled))) if pooled else float("nan")
    limit = params.part_cost * params.hidden_cost
    if np.isfinite(footage):
        limit = max(limit, min(params.footage_cost * footage, params.hidden_cost))
    return limit, footage


def overruled_frames(
    seen_cost: np.ndarray,
    measured: np.ndarray,
    found: np.ndarray,
    phi: np.ndarray,
    grid: np.ndarray,
    contrast: float,
) -> np.ndarray:
    """(T,) bool: tracked frames whose pose the images reject. ``phi``: tracked angles (rad) on
    the ``found`` frames. Rejected: the visible cost at the tracked angle exceeds the frame's best
    by ``contrast`` and by 1.5x, or the tracked pose hides the part while another angle shows it
    (a few points of a mostly hidden part pin a similarity poorly; the hinge has one unknown)."""
    out = np.zeros(len(found), bool)
    if not found.any():
        return out
    d = np.abs((grid[None, :] - phi[:, None] + np.pi) % (2 * np.pi) - np.pi)
    cost = seen_cost[found]
    at_tracked = cost[np.arange(len(phi)), np.argmin(d, 1)]
    best = np.where(measured[found] & np.isfinite(cost), cost, np.inf).min(1)  # inf: unmeasured
    with np.errstate(invalid="ignore"):
        wrong = (at_tracked > best + contrast) & (at_tracked > 1.5 * best)
    wrong |= ~np.isfinite(at_tracked) & np.isfinite(best)
    out[np.nonzero(found)[0][wrong]] = True
    return out


def jumped_frames(
    angles: np.ndarray, found: np.ndarray, phi: np.ndarray, max_step: float, row: int = 0
) -> np.ndarray:
    """(T,) bool: tracked frames (not ``row``, the part's appearance row, which defines the
    reference) whose tracked angle ``phi`` lies more than ``max_step`` (rad) from the smooth path
    ``angles``: a jump of track.parts' that the path, held by the clip's other frames, cannot
    follow."""
    out = np.zeros(len(found), bool)
    if found.any():
        gap = np.abs((angles[found] - phi + np.pi) % (2 * np.pi) - np.pi)
        out[np.nonzero(found)[0][gap > max_step]] = True
        out[row] = False
    return out


def unreachable_from_fits(
    phi: np.ndarray, angles: np.ndarray, fits: np.ndarray, max_step: float
) -> np.ndarray:
    """(T,) bool: frames whose angle ``phi`` (rad) no frame the hinge fits can reach: the
    nearest fitting frame on each side that has one puts its hinge angle (``angles``) more than
    ``max_step`` (rad) a frame of the gap away; False where no frame fits."""
    T = len(fits)
    idx = np.arange(T)
    fit_idx = np.nonzero(fits)[0]
    if not len(fit_idx):
        return np.zeros(T, bool)
    k = np.searchsorted(fit_idx, idx)
    before = np.where(k > 0, fit_idx[np.maximum(k - 1, 0)], -1)
    after = np.where(k < len(fit_idx), fit_idx[np.minimum(k, len(fit_idx) - 1)], -1)
    out = np.ones(T, bool)
    for s in (before, after):
        has = s >= 0
        gap = np.abs((phi[has] - angles[s[has]] + np.pi) % (2 * np.pi) - np.pi)
        out[has] &= gap > max_step * np.abs(idx[has] - s[has])
    out[fits] = False
    return out


def solve_candidate(c: Candidate, tracks: PartTracks, params: HingeParams) -> None:
    """The smooth angle path of a candidate, its per-frame visible cost and its score (median
    visible cost over the measured frames track.parts lost, lower is better); the tracked frames
    it overrules and the jumps it catches (``extra``)."""
    grid = c.extra["grid"]
    measured = (c.visible >= params.min_visible) & (
        c.visible * c.extra["points"] >= params.min_points
    )
    # frames where the part itself was tracked anchor the path at the tracked angle, unless the
    # images reject the tracked pose
    found = tracked_frames(tracks, c.part)
    phi = transform_angles(tracks.transforms[c.part][found])
    row = tracks.appearance_row(c.part)
    overrule = overruled_frames(c.seen_cost, measured, found, phi, grid, params.contrast)
    overrule[row] = False  # its appearance row defines the reference
    anchor = np.zeros_like(c.cost)
    held = ~overrule[found]  # of the found frames
    if held.any():
        d = np.abs((grid[None, :] - phi[held, None] + np.pi) % (2 * np.pi) - np.pi)
        anchor[found & ~overrule] = np.minimum(np.degrees(d), 10.0) * 0.5
    path = smooth_path(
        c.cost,
        int(round(params.max_step_deg / params.angle_step_deg)),
        params.smoothness * params.angle_step_deg,
        anchor,
    )
    c.angles = refine_on_grid(c.cost, path, grid)
    c.path_cost = np.where(measured, c.seen_cost, np.nan)[np.arange(len(path)), path]
    ok = np.isfinite(c.path_cost) & ~found  # scored where track.parts lost the part
    if not ok.any():
        # none of those measured (bvh seed 0's far shin, lost on one frame): scored where it was
        # tracked, so the step-6 tests still get to overrule track.parts' poses
        ok = np.isfinite(c.path_cost)
    c.score = float(np.median(c.path_cost[ok])) if ok.any() else np.inf
    c.extra["measured"] = ok
    c.extra["overrule"] = overrule
    c.extra["jumped"] = jumped_frames(c.angles, found, phi, np.radians(params.max_step_deg), row)


def least_turning_twin(
    best: Candidate,
    candidates: list[Candidate],
    transforms: dict[str, np.ndarray],
    known: dict[str, np.ndarray],
    limit: float,
) -> Candidate:
    """Of the hinges at the joint two parents share with ``best`` (a far thigh on the torso or on
    the near thigh, at the hip), the one whose parent turns least against the part.

    At one joint the images fit both about equally (bvh seed 0: 1.81 vs 1.89 grey levels on one
    encode, 1.51 vs 1.49 on another), so which scores lower is the codec's noise; a twin is
    taken only within ``TWIN_SCORE_RATIO`` of the best score. A joint found
    ``e`` px off puts the part ``|R_parent - R_part| e`` off: least on the parent whose angle
    against the part's varies least (the spread, RMS about its mean over the frames both are
    known; the torso against the far thigh, not the near thigh swinging the other way)."""
    if best.score > limit:
        return best

    def twin(c: Candidate) -> bool:
        shared = best.parent == c.extra.get("shared") or c.parent == best.extra.get("shared")
        return (
            shared
            and c.parent != best.parent
            and c.score <= min(limit, TWIN_SCORE_RATIO * best.score)
            and float(np.linalg.norm(c.joint - best.joint)) <= TWIN_JOINT_PX
        )

    twins = [best] + [c for c in candidates if twin(c)]
    if len(twins) == 1:
        return best

    def spread(c: Candidate) -> float:
        both = known[c.parent] & np.isfinite(c.angles)
        if not both.any():
            return np.inf
        rel = np.unwrap(c.angles[both] - transform_angles(transforms[c.parent][both]))
        return float(np.sqrt(np.mean((rel - rel.mean()) ** 2)))

    return min(twins, key=spread)


THIN_SAMPLES = 4  # a part with fewer than this x min_points samples takes them 1 px nearer its edge
TWIN_JOINT_PX = 3.0  # two parents' candidates this close (first-frame px) are one shared joint
TWIN_SCORE_RATIO = 1.25  # ... and scores this close: the images do not tell them apart


def quadratic_minimum(scores: np.ndarray) -> np.ndarray | None:
    """Offset (dx, dy) in grid steps of the minimum of a quadratic fitted to a 3x3 grid of scores
    (scores[i, j] at dx = i - 1, dy = j - 1), clipped to +-1; None where it is not convex."""
    d = np.array([(i - 1, j - 1) for i in range(3) for j in range(3)], float)
    M = np.stack([d[:, 0] ** 2, d[:, 1] ** 2, d[:, 0] * d[:, 1], d[:, 0], d[:, 1], np.ones(9)], 1)
    a, b, c, e, f, _ = np.linalg.lstsq(M, scores.reshape(9), rcond=None)[0]
    H = np.array([[2 * a, c], [c, 2 * b]])
    if np.linalg.eigvalsh(H).min() <= 1e-9:
        return None
    return np.clip(np.linalg.solve(H, [-e, -f]), -1.0, 1.0)


# refine_joints leaves alone a joint fitted to the tracked motions on this x the image frames
MOTION_OVER_IMAGES = 4


def refine_joints(
    video_frames,
    chosen: dict[str, Candidate],
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    params: HingeParams,
    greys: dict[int, np.ndarray],
) -> dict[str, Candidate]:
    """Each chosen joint moved to where the images fit best: costs on a 3x3 grid of joints
    (``refine_joint_px`` apart; scored over the frames the chosen joint measured), a quadratic's
    minimum, and that joint kept if it scores better than the chosen one. A joint fitted to the
    two parts' tracked motions (``pivot``, ``least squares``) on at least MOTION_OVER_IMAGES x the
    frames it is scored on is not moved."""
    T = len(tracks)
    step = params.refine_joint_px
    offsets = [(i - 1, j - 1) for i in range(3) for j in range(3)]

    def evaluate(joints: dict[str, list[np.ndarray]]) -> dict[str, list[Candidate]]:
        cands = {
            p: [Candidate(p, chosen[p].parent, j, chosen[p].source) for j in js]
            for p, js in joints.items()
        }
        flat = [c for cs in cands.values() for c in cs]
        evaluate_candidates(
            video_frames(tracks.start_frame, tracks.start_frame + T),
            flat,
            tracks,
            known,
            transforms,
            params,
            greys,
        )
        for c in flat:
            solve_candidate(c, tracks, params)
        return cands

    def score(c: Candidate, frames: np.ndarray) -> float:
        vals = c.path_cost[frames]
        return float(np.nanmean(vals)) if np.isfinite(vals).any() else np.inf

    # a joint fitted to both parts' tracked motions on MOTION_OVER_IMAGES x the frames the images
    # measure it on, or more, stays where the motions put it (docs/hinge.md "Joints the motions
    # fix"): the bvh near foot, lost on 2 frames, had its pivot (58 frames, 0.12 px from the
    # truth) moved 2.1 px by those 2 frames' costs
    movable = {
        p: c
        for p, c in chosen.items()
        if c.extra.get("motion_frames", 0) < MOTION_OVER_IMAGES * int(np.sum(c.extra["measured"]))
    }
    if not movable:
        return dict(chosen)
    grid = evaluate(
        {p: [c.joint + step * np.array(o) for o in offsets] for p, c in movable.items()}
    )
    moved = {}
    for p, cands in grid.items():
        frames = chosen[p].extra["measured"]
        scores = np.array([score(c, frames) for c in cands]).reshape(3, 3)
        if not np.isfinite(scores).all():
            continue
        shift = quadratic_minimum(scores)
        if shift is not None:
            moved[p] = [chosen[p].joint + step * shift]
    out = dict(chosen)
    for p, (c,) in evaluate(moved).items() if moved else ():
        frames = chosen[p].extra["measured"]
        if score(c, frames) < score(chosen[p], frames):
            c.extra["candidates"] = chosen[p].extra["candidates"]
            out[p] = c
    return out


SLACK_STEP_PX = 0.5  # joint offsets tried, per axis (px)
SLACK_SPAN_DEG, SLACK_STEP_DEG = 4.0, 0.25  # angles tried about the hinge's own (deg)
SLACK_JOINT_SHIFT = 3.0  # x joint_slack_px: the most the re-fitted motions may move the joint
SLACK_JOINT_FRAMES = 2.0  # x the frames the joint was fitted on: what the re-fitted ones must be
SLACK_INSET_PX = 1  # samples this far in: near the silhouette, where a smooth part's pose shows


def slack_pose(
    grey: np.ndarray,
    hidden: np.ndarray,
    points: np.ndarray,
    values: np.ndarray,
    joint: np.ndarray,
    joint_t: np.ndarray,
    angle: float,
    scale: float,
    slack: float,
    params: HingeParams,
) -> tuple[np.ndarray, float]:
    """The (2, 3) similarity of least cost turning ``points`` (first-frame px, grey ``values``)
    about ``joint`` by ``angle`` +- SLACK_SPAN_DEG, with the joint carried to ``joint_t`` moved by
    up to ``slack`` px along each axis (on a SLACK_STEP_PX grid), and the joint's move (px)."""
    steps = np.arange(-slack, slack + 1e-9, SLACK_STEP_PX)
    offsets = np.stack(np.meshgrid(steps, steps), -1).reshape(-1, 2)
    span = np.radians(np.arange(-SLACK_SPAN_DEG, SLACK_SPAN_DEG + 1e-9, SLACK_STEP_DEG))
    cost, _, _ = angle_costs(
        grey,
        hidden,
        points - joint,
        values,
        joint_t[None] + offsets,
        scale,
        angle + span,
        params.truncate,
        params.hidden_cost,
    )
    k, i = np.unravel_index(int(np.nanargmin(cost)), cost.shape)
    a = angle + span[i]
    L = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = joint_t + offsets[k]
    return np.concatenate([L, (centre - L @ joint)[:, None]], 1), float(np.hypot(*offsets[k]))


def slack_refit(video_frames, refit: Refit, tracks: PartTracks, greys, params: HingeParams) -> None:
    """Re-fit the hinged frames of every end part hinged on a hinged part (not a chain's hidden
    link) by ``slack_pose``, with its samples SLACK_INSET_PX in. Down a chain of hinges (far
    thigh, shin, foot) each parent's pose carries its own error to the joint, and a foot ~25 px
    long turns ~2 deg to meet a joint 1 px off. Only end parts (no other accepted joint): a part
    others hang from keeps its hinge's pose, so their joints stay where it carries them (the bvh
    far shin re-fitted too put the doll's far ankle 1.55 -> 2.15 px off, seed 1). Then the joint
    moves to where the re-fitted motions fix it (``joint_from_motions``)."""
    if params.joint_slack_px <= 0:
        return
    hidden_links = {h for h, _ in refit.chained}
    chain_links = {x for pair in refit.chained for x in pair}

    def is_end(p: str, parent: str) -> bool:
        return all(
            {e["a"], e["b"]} == {p, parent}
            for e in refit.edges
            if e["accepted"] and p in (e["a"], e["b"])
        )

    todo = {
        p: h
        for p, h in refit.report["hinged"].items()
        if p not in hidden_links
        and h["parent"] in refit.report["hinged"]
        and is_end(p, h["parent"])
        and refit.hinged_frames.get(p, np.zeros(0, bool)).any()
    }
    if not todo:
        return
    names = list(tracks.names)
    nearer = possibly_nearer(names, tracks.occlusion)
    near_edge = params.model_copy(update={"inset_px": SLACK_INSET_PX})
    samples = {
        p: part_samples(p, tracks, refit.known, refit.transforms, greys, nearer, near_edge)
        for p in todo
    }
    moved: dict[str, list[float]] = {p: [] for p in todo}

    def measure(t: int, frame: np.ndarray) -> None:
        parts = [p for p in todo if refit.hinged_frames[p][t] and len(samples[p][0])]
        if not parts:
            return
        grey = blurred_grey(frame, params)
        # frame t's masks as hinged: taken before any of its parts is re-fitted (an end part is
        # no other's parent, and each call writes only its own frame)
        bits = covered(tracks, refit.transforms, refit.known, t)
        for p in parts:
            q, joint = todo[p]["parent"], np.asarray(todo[p]["joint"], float)
            A_par = refit.transforms[q][t : t + 1]
            pts, vals = samples[p]
            refit.transforms[p][t], move = slack_pose(
                grey,
                (bits & nearer[p]) != 0,
                pts,
                vals,
                joint,
                apply_transforms(A_par, joint)[0, 0],
                float(transform_angles(refit.transforms[p][t : t + 1])[0]),
                float(transform_scales(A_par)[0]),
                params.joint_slack_px,
                params,
            )
            moved[p].append(move)

    each_frame(video_frames(tracks.start_frame, tracks.start_frame + refit.T), refit.T, measure)
    for p, h in todo.items():
        if not moved[p]:
            continue
        refit.report["messages"].append(
            f"part {p!r}: {len(moved[p])} hinged frames re-fitted with the joint free within "
            f"{params.joint_slack_px:g} px of where {h['parent']!r} (itself hinged) carries "
            f"it: moved {np.median(moved[p]):.2f} px (median)"
        )
        # not on a chain's links: the chain placed that joint from this part's pixels (the far
        # elbow: 0.9 -> 1.7 px, seed 0), or the parent's pose is a chain's with its hidden link
        # (seed 1's far shin, its knee 1.8 px off: the far ankle 1.55 -> 2.07 px)
        if h["parent"] not in chain_links:
            joint_from_motions(refit, p, h, params)


def joint_from_motions(refit: Refit, part: str, hinge: dict, params: HingeParams) -> None:
    """Move ``part``'s hinge joint (``hinge``: its entry in the report, updated in place with the
    hinge edge) to the least-squares joint of its re-fitted motion and its parent's
    (``motion_joint``), where those frames are at least SLACK_JOINT_FRAMES x the ones the joint
    was fitted on and the move is at most SLACK_JOINT_SHIFT x ``joint_slack_px``. The re-fitted
    poses meet the parent's where the images put the joint: bvh seed 0's far ankle, pivot.detect's
    from the 15 frames track.parts found both parts on, was 2.2 px off; this is 0.5."""
    parent = hinge["parent"]
    fit = motion_joint(refit.transforms, refit.known, part, parent, params)
    if fit is None:
        return
    joint, frames = fit
    if frames < SLACK_JOINT_FRAMES * hinge.get("motion_frames", 0):
        return
    shift = float(np.linalg.norm(joint - np.asarray(hinge["joint"], float)))
    if shift > SLACK_JOINT_SHIFT * params.joint_slack_px:
        return
    hinge["joint"] = [float(joint[0]), float(joint[1])]
    for e in refit.edges:
        if e["accepted"] and e.get("source") == "hinge" and {e["a"], e["b"]} == {part, parent}:
            e["pivot"] = hinge["joint"]
            e["pivot_in"] = {parent: hinge["joint"], part: hinge["joint"]}
            e["why"] += f"; moved {shift:.2f} px to where the re-fitted motions fix it"
    refit.report["messages"].append(
        f"part {part!r}: joint on {parent!r} moved {shift:.2f} px to ({joint[0]:.1f}, "
        f"{joint[1]:.1f}) px, where its re-fitted motion and the parent's fix it (least squares "
        f"over {frames} frames; the joint's own fit: {hinge.get('motion_frames', 0)})"
    )


def depth_votes(
    frames,
    tracks: PartTracks,
    hinged: dict[str, np.ndarray],
    min_pixels: int,
    greys: dict[int, np.ndarray],
) -> np.ndarray:
    """Occlusion votes (n, n; [i, j]: i seen in front of j) on the frames a part was hinged.

    track.parts votes only where both parts are found, so a part it lost (a far thigh behind the
    near leg) has no depth order with the parts it passes behind. Its rule (``overlap_errors``,
    ``front_by_error``) is applied on each hinged frame to the hinged part and every known part it
    overlaps, with at least ``min_pixels`` overlapping and informative pixels.

    ``hinged``: per part, (T,) bool frames it was hinged. Frames: BGR or grey, the tracks' clip;
    ``greys``: its appearance rows (``appearance_greys``).
    """
    names = list(tracks.names)
    votes = np.zeros((len(names), len(names)), np.int64)
    known = {q: tracked_frames(tracks, q) for q in names}
    ref = {q: np.asarray(tracks.reference[q], float) for q in names}
    looks = {q: part_appearance(tracks, tracks.transforms, q, greys) for q in names}
    for t, frame in enumerate(frames):
        if t >= len(tracks):
            break
        grey = grey_of(frame)
        now = {
            q: apply_transforms(tracks.transforms[q][t : t + 1], ref[q])[0]
            for q in names
            if known[q][t]
        }
        for p, take in hinged.items():
            if not take[t]:
                continue
            for q, poly_q in now.items():
                if q == p:
                    continue
                found = overlap_errors(
                    grey,
                    looks[p],
                    looks[q],
                    now[p],
                    poly_q,
                    tracks.transforms[p][t],
                    tracks.transforms[q][t],
                )
                if found is None or min(found[0], found[1]) < min_pixels:
                    continue
                front = front_by_error(found[2], found[3])
                if front:
                    i, j = names.index(p), names.index(q)
                    votes[(i, j) if front > 0 else (j, i)] += 1
    return votes


# --- chains: a part too hidden to match between a known one and one that shows -----------------
def chain_candidates(
    todo: set[str],
    done: set[str],
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    edges: list[dict],
    params: HingeParams,
    tried: set[tuple[str, str, str]],
    samples_of,
):
    """Chains (nodes/hinge_chain.py) not tried yet: a not-yet-hinged part with fewer than
    ``min_points`` samples of its own, touching a done part (the shoulder: its joint candidates
    with it, not from the part's own tracked motion) and a not-yet-hinged part that shows (the
    elbow: the centre of the two outlines' overlap), the joints at least half the hidden part's
    bounding-box diagonal apart."""
    ref = {n: np.asarray(tracks.reference[n], float) for n in tracks.names}
    for p in sorted(todo):
        if len(samples_of(p)[0]) >= params.min_points:
            continue
        for n in sorted(done):
            if not _adjacent(ref[p], ref[n], params.margin_px):
                continue
            for c in sorted(todo - {p}):
                if (n, p, c) in tried or not _adjacent(ref[p], ref[c], params.margin_px):
                    continue
                tried.add((n, p, c))
                if len(samples_of(c)[0]) < params.min_points:
                    continue
                elbow = overlap_centre(ref[p], ref[c], params.margin_px)
                if elbow is None:
                    continue
                length = bbox_diagonal(ref[p])
                # what track.parts found for p is not its motion (it has nothing of its own to
                # match): no joint from it, only the parent's other joints or the overlap
                unknown = {**known, p: np.zeros_like(known[p])}
                others = [e for e in edges if p not in (e["a"], e["b"])]
                for j in joint_candidates(p, n, tracks, unknown, transforms, others, params):
                    # a link spans its two joints (not a stub at its parent's joint)
                    if np.linalg.norm(elbow - j.joint) >= length / 2:
                        chain = Chain(
                            p, n, c, j.joint, elbow, f"{j.source}; elbow: outline overlap"
                        )
                        shared = chain.extra["shared"] = j.extra.get("shared")
                        span = float(np.linalg.norm(elbow - j.joint))
                        twin = (
                            twin_length(shared, n, j.joint, others, span) if shared in ref else None
                        )
                        if twin is not None:
                            chain.extra["twin_length"] = twin
                        yield chain


def twin_length(
    twin: str, parent: str, shoulder: np.ndarray, edges: list[dict], guess: float
) -> tuple[float, str] | None:
    """(length px, its child) of ``twin``, the part that shares a chain's shoulder with the
    parent (the near upper arm for the far one): from the shoulder to the twin's other accepted
    joint whose distance is nearest ``guess`` (the hidden link's own span, shoulder to elbow), if
    within TWIN_TOLERANCE of it; None without one. The hidden link's outline is no guide to its
    size (the far upper arm's snake fit on a 5 px strip is 41% larger than the near one's)."""
    spans = [
        (float(np.linalg.norm(np.asarray(e["pivot_in"][twin], float) - shoulder)), other)
        for e in edges
        if e["accepted"] and twin in (e["a"], e["b"])
        for other in [e["b"] if e["a"] == twin else e["a"]]
        if other not in (parent, WORLD)
    ]
    spans = [s for s in spans if abs(s[0] - guess) <= TWIN_TOLERANCE * guess]
    return min(spans, key=lambda s: abs(s[0] - guess)) if spans else None


TWIN_TOLERANCE = 0.25  # a twin's span within this fraction of the hidden link's own


def prepared_frames(
    video_frames,
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    chain: Chain,
    params: HingeParams,
):
    """Per frame of the tracks' clip: None where the chain's parent is not known, else (blurred
    float32 grey, bool image where a known part that may be in front of the child lies, the same
    for the hidden link)."""

    names = list(tracks.names)
    nearer = possibly_nearer(names, tracks.occlusion)
    T = len(tracks)
    for t, frame in enumerate(video_frames(tracks.start_frame, tracks.start_frame + T)):
        if t >= T:
            break
        if not known[chain.parent][t]:
            yield None
            continue
        bits = covered(tracks, transforms, known, t, skip=(chain.hidden, chain.child))
        grey = blurred_grey(frame, params)
        yield grey, (bits & nearer[chain.child]) != 0, (bits & nearer[chain.hidden]) != 0


@dataclass
class Refit:
    """What hinge_parts changes as it goes (the arrays are updated in place)."""

    T: int
    transforms: dict[str, np.ndarray]
    known: dict[str, np.ndarray]
    lost: dict[str, np.ndarray]
    confidence: dict[str, np.ndarray]
    hinged_frames: dict[str, np.ndarray]
    report: dict
    edges: list[dict]
    todo: set[str]
    done: set[str]
    limit: float  # grey levels: the visible cost a hinge (and a hinged frame) may have
    # parts whose track.parts poses are no evidence (riders; a chain's hidden link), so neither
    # are the occlusion votes track.parts cast at them: {part: why}
    untracked: dict[str, str] = field(default_factory=dict)
    chained: list[tuple[str, str]] = field(default_factory=list)  # (hidden link, child) per chain


def hinge_fits(
    c: Candidate, parent_known: np.ndarray, limit: float, params: HingeParams
) -> np.ndarray:
    """(T,) bool: frames where the hinge's pose fits the images: measured, the parent known, the
    visible cost within ``limit`` and a distinct minimum in angle."""
    fits = np.isfinite(c.path_cost) & parent_known & (c.path_cost <= limit)
    return fits & distinct_minimum(c.cost, c.angles, c.extra["grid"], params)


def apply_hinge(refit: Refit, best: Candidate, tracks: PartTracks, params: HingeParams) -> None:
    """Take a chosen hinge: its found, re-fitted and demoted frames; its joint as an edge."""
    p, T = best.part, refit.T
    transforms, known, lost = refit.transforms, refit.known, refit.lost
    fits = hinge_fits(best, known[best.parent], refit.limit, params)
    take = lost[p] & fits
    # a tracked pose off the joint (the real walk's far thigh: its hip 24-39 px from the torso's,
    # lying on the near leg: docs/hinge.md) jumps as surely as one off the path's angle; where
    # the parent's own pose is a hinge's, it carries the joint off by its own error too, and a
    # tracked pose is off only past OFF_JOINT_SHARE of the part's size there (the real walk's
    # near foot, its ankle 1.4 px from the tape, 4-9 px from where the re-fitted shin put it)
    size = bbox_diagonal(tracks.reference[p])
    guessed = refit.hinged_frames.get(best.parent, np.zeros(T, bool))
    tolerance = np.where(
        guessed, max(params.joint_tolerance_px, OFF_JOINT_SHARE * size), params.joint_tolerance_px
    )
    jumped = best.extra["jumped"] | off_joint(
        transforms[best.parent],
        transforms[p],
        best.joint,
        known[p],
        tracks.appearance_row(p),
        params,
        tolerance,
    )
    corrected = (best.extra["overrule"] | jumped) & fits
    # a jump the images cannot confirm either way is not believed: flagged lost; so is one where
    # the parent is lost but the hinge fits on the frames either side (bvh seed 1 on one encode:
    # the far foot's false recovery, 55-61 deg off, kept on the 3 frames the far shin was lost)
    between_fits = np.zeros(T, bool)
    between_fits[1:-1] = fits[:-2] & fits[2:]
    # ... and one no angle the hinge fits next to it can reach at max_step_deg a frame (the real
    # walk's far shin "recovered" at the hip, 104-125 deg off the fitted frames beside it, on
    # frames 77-78 and 81, where the far thigh is lost)
    unreachable = unreachable_from_fits(
        transform_angles(transforms[p]), best.angles, fits, np.radians(params.max_step_deg)
    )
    demoted = jumped & ~fits & (known[best.parent] | between_fits | unreachable)
    scale = transform_scales(transforms[best.parent])
    A_h = hinge_transforms(best.joint, transforms[best.parent], best.angles, scale)
    guess = (lost[p] & known[best.parent]) | corrected | demoted
    transforms[p][guess] = A_h[guess]
    lost[p] |= demoted
    known[p] &= ~demoted
    refit.confidence[p][demoted] = 0.0
    known[p] |= take
    lost[p] &= ~take
    hinge_conf = 0.5 * np.clip(1 - best.path_cost / params.truncate, 0, 1)
    refit.confidence[p][take | corrected] = hinge_conf[take | corrected]
    refit.hinged_frames[p] = take | corrected
    refit.report["hinged"][p] = {
        "parent": best.parent,
        "joint": [float(best.joint[0]), float(best.joint[1])],
        "source": best.source,
        "frames": int(take.sum()),
        "corrected": int(corrected.sum()),
        "demoted": int(demoted.sum()),
        "still_lost": int(lost[p].sum()),
        "cost": float(best.score),
        "candidates": best.extra["candidates"],
        "motion_frames": int(best.extra.get("motion_frames", 0)),
    }
    refit.report["messages"].append(
        f"part {p!r}: hinged on {best.parent!r} at ({best.joint[0]:.1f}, "
        f"{best.joint[1]:.1f}) px ({best.source}): found on {int(take.sum())} more "
        f"frames, still lost on {int(lost[p].sum())} of {T}; {int(corrected.sum())} "
        f"tracked frames re-fitted (the images fit the hinge better than track.parts' "
        f"pose), {int(demoted.sum())} flagged lost (track.parts' pose jumps off the "
        f"hinge's path and the images do not decide)"
    )
    refit.edges = _with_hinge_edge(refit.edges, best, int(take.sum()), T)
    refit.todo.discard(p)
    refit.done.add(p)


def best_chains(
    pending: list[Chain],
    chosen: dict[str, Candidate],
    video_frames,
    tracks: PartTracks,
    refit: Refit,
    samples_of,
    params: HingeParams,
) -> list[Chain]:
    """Solve the pending chains; keep those within ``refit.limit`` that lower their child's cost
    by ``chain_gain`` from its own chosen hinge (if any), the best first, each part in one
    chain."""
    kept = []
    for chain in pending:
        chain.hidden_samples = samples_of(chain.hidden)
        solve_chain(
            lambda chain=chain: prepared_frames(
                video_frames, tracks, refit.known, refit.transforms, chain, params
            ),
            chain,
            refit.transforms[chain.parent],
            samples_of(chain.child),
            transform_angles(refit.transforms[chain.child]),
            refit.known[chain.child],
            params,
            refit.limit,
        )
        if "twin_length" in chain.extra and np.isfinite(chain.score):
            _place_shoulder_at_twin_length(chain, video_frames, tracks, refit, samples_of, params)
        rival = chosen.get(chain.child)
        # two angles fit any pixels at least as well as one: the chain must earn its extra one,
        # on the frames the child's own hinge was scored on
        ok = chain.score <= refit.limit and chain.found.any()
        versus = ""
        if rival is not None:
            same = np.isfinite(rival.path_cost) & np.isfinite(chain.path_cost)
            alone, there = np.inf, np.inf
            if same.any():
                alone = float(np.median(rival.path_cost[same]))
                there = float(np.median(chain.path_cost[same]))
            # ... and fit the child on CHAIN_FOUND_SHARE as many frames as that hinge does
            alone_found = int(
                hinge_fits(rival, refit.known[rival.parent], refit.limit, params).sum()
            )
            ok &= there <= (1 - params.chain_gain) * alone
            ok &= int(chain.found.sum()) >= CHAIN_FOUND_SHARE * alone_found
            versus = (
                f"; on the {int(same.sum())} frames both measure, {chain.child!r} alone on "
                f"{rival.parent!r} costs {alone:.2f}, the chain {there:.2f} (chain_gain "
                f"{params.chain_gain:g}); found on {alone_found} frames alone"
            )
        refit.report["messages"].append(
            f"chain {chain.parent!r} - {chain.hidden!r} - {chain.child!r} ({chain.source}; "
            f"shoulder ({chain.shoulder[0]:.1f}, {chain.shoulder[1]:.1f}) px): cost "
            f"{chain.score:.2f} grey levels on {chain.extra['measured']} frames, "
            f"{int(chain.found.sum())} found{versus}: {'taken' if ok else 'not taken'}"
        )
        if ok:
            kept.append(chain)
    out, used = [], set()
    for chain in sorted(kept, key=lambda c: c.score):
        if not {chain.hidden, chain.child} & used:
            out.append(chain)
            used |= {chain.hidden, chain.child}
    return out


# A look-alike chain fits lower where it fits at all: on bvh seed 1's other encode the far thigh
# on the far forearm on the near one or the near upper arm was found on 10 and 13 frames, the far
# thigh's own hinge on 50 (0.20, 0.26). The far arm's chains: 20-31 frames against the far
# forearm's own 25-38 (0.58-1.24; seeds 0-2, docs/hinge.md "Fragile to the codec").
CHAIN_FOUND_SHARE = 0.5
# a tracked pose is off a joint its parent's hinged pose carries past this share of its own size
# (the bbox diagonal): the near foot's, 4-9 px off the re-fitted near shin's ankle, are right
OFF_JOINT_SHARE = 0.25


def off_joint(
    A_parent: np.ndarray,
    A_part: np.ndarray,
    joint: np.ndarray,
    known: np.ndarray,
    row: int,
    params: HingeParams,
    tolerance: float | np.ndarray | None = None,
) -> np.ndarray:
    """(T,) bool: the part's known frames (but ``row``, its appearance row) whose pose puts the
    first-frame ``joint`` more than ``tolerance`` (px, or (T,) per frame; default
    ``joint_tolerance_px``) from where the parent carries it."""
    tolerance = params.joint_tolerance_px if tolerance is None else tolerance
    gap = np.linalg.norm(
        apply_transforms(A_parent, joint) - apply_transforms(A_part, joint), axis=-1
    ).reshape(-1)
    out = known & ~(gap <= tolerance)  # NaN counts as off
    out[row] = False
    return out


def _place_shoulder_at_twin_length(
    chain: Chain, video_frames, tracks: PartTracks, refit: Refit, samples_of, params: HingeParams
) -> None:
    """Move a solved chain's shoulder to the twin's distance from the elbow, in the direction the
    images fit best (``shoulder_at_length``), and solve it again there."""
    length, twin_child = chain.extra["twin_length"]

    def prepared():
        return prepared_frames(video_frames, tracks, refit.known, refit.transforms, chain, params)

    A_parent = refit.transforms[chain.parent]
    placed = shoulder_at_length(prepared, chain, A_parent, samples_of(chain.child), params, length)
    if placed is None:
        return
    shoulder, cost, before = placed
    refit.report["messages"].append(
        f"chain {chain.parent!r} - {chain.hidden!r} - {chain.child!r}: shoulder moved from "
        f"({chain.shoulder[0]:.1f}, {chain.shoulder[1]:.1f}) to ({shoulder[0]:.1f}, "
        f"{shoulder[1]:.1f}) px, {length:.1f} px from the elbow as {chain.extra['shared']!r} "
        f"is from its joint with {twin_child!r} (cost {before:.2f} -> {cost:.2f} grey levels)"
    )
    chain.shoulder = shoulder
    chain.source += f"; shoulder at {chain.extra['shared']!r}'s length"
    solve_chain(
        prepared,
        chain,
        A_parent,
        samples_of(chain.child),
        transform_angles(refit.transforms[chain.child]),
        refit.known[chain.child],
        params,
        refit.limit,
    )


def apply_chain(refit: Refit, chain: Chain, tracks: PartTracks, params: HingeParams) -> None:
    """Take a chain: the hidden link's frames all from the chain (but its outline's row), the
    child's lost frames where the chain finds it; the two joints as edges."""
    T, known, lost = refit.T, refit.known, refit.lost
    A_hidden, A_child = chain.transforms(refit.transforms[chain.parent])
    for part, A, on, at in (
        (chain.hidden, A_hidden, chain.parent, chain.shoulder),
        (chain.child, A_child, chain.hidden, chain.elbow),
    ):
        corrected = demoted = np.zeros(T, bool)
        if part == chain.hidden:
            # too hidden to match: what track.parts found for it is not evidence; only its
            # outline's row stays as tracked
            refit.untracked.setdefault(part, "too hidden to match, hinged as a chain's link")
            refit.chained.append((chain.hidden, chain.child))
            keep = np.arange(T) == tracks.appearance_row(part)
            known[part] = keep | chain.found
            refit.transforms[part][~keep] = A[~keep]
            take = chain.found & ~keep
        else:
            take = lost[part] & chain.found
            # a tracked pose that puts the elbow off the hidden link's end is a false recovery
            # (bvh seed 1 frame 37: the far forearm 12.8 px off): re-fitted where the chain finds
            # the frame, else flagged lost. At joint_tolerance_px, not apply_hinge's looser
            # OFF_JOINT_SHARE where the parent's pose is a hinge's: the hidden link's is the
            # chain's on every frame, and those 12.8 px are within a quarter of the forearm's 62
            row = tracks.appearance_row(part)
            broken = off_joint(A_hidden, refit.transforms[part], at, known[part], row, params)
            # ... and so is one the chain, anchored at it, fits worse than its own frames may
            # (bvh seed 1 through snake.fit frame 34: the far shin 14.4 px off, the chain there
            # bent 11 deg both ways to meet it at 5.6 grey levels, its median 2.0)
            with np.errstate(invalid="ignore"):
                poor = known[part] & (chain.path_cost > chain.extra["frame_limit"])
            poor[row] = False
            broken |= poor
            corrected, demoted = broken & chain.found, broken & ~chain.found
            refit.transforms[part][lost[part] | corrected] = A[lost[part] | corrected]
            known[part] = (known[part] & ~demoted) | take
            refit.confidence[part][demoted] = 0.0
        lost[part] = ~known[part]
        hinged = take | corrected
        cost = np.nan_to_num(chain.path_cost, nan=params.truncate)
        refit.confidence[part][hinged] = 0.5 * np.clip(1 - cost[hinged] / params.truncate, 0, 1)
        refit.hinged_frames[part] = hinged
        refit.report["hinged"][part] = {
            "parent": on,
            "joint": [float(at[0]), float(at[1])],
            "source": chain.source,
            "frames": int(take.sum()),
            "corrected": int(corrected.sum()),
            "demoted": int(demoted.sum()),
            "still_lost": int(lost[part].sum()),
            "cost": float(chain.score),
            "candidates": {},
        }
        shared = chain.extra.get("shared") if part == chain.hidden else None
        refit.edges = _with_hinge_edge(
            refit.edges,
            Candidate(part, on, at, chain.source, extra={"shared": shared}),
            int(take.sum()),
            T,
        )
        refit.todo.discard(part)
        refit.done.add(part)
    refit.report["messages"].append(
        f"parts {chain.hidden!r} and {chain.child!r}: hinged as a chain on {chain.parent!r} "
        f"({chain.source}; shoulder ({chain.shoulder[0]:.1f}, {chain.shoulder[1]:.1f}) px, "
        f"elbow ({chain.elbow[0]:.1f}, {chain.elbow[1]:.1f}) px): {chain.hidden!r} has too few "
        f"pixels of its own to match, {chain.child!r}'s pixels pin both angles; found on "
        f"{int(chain.found.sum())} frames (cost {chain.score:.1f} grey levels); of "
        f"{chain.child!r}'s tracked frames {int(corrected.sum())} re-fitted and "
        f"{int(demoted.sum())} flagged lost (their elbow is more than "
        f"joint_tolerance_px {params.joint_tolerance_px:g} from the {chain.hidden!r}'s end)"
    )


# --- the re-fit ---------------------------------------------------------------------------------
def hinge_parts(
    video_frames, tracks: PartTracks, pivots: PivotGraph, params: HingeParams
) -> tuple[PartTracks, PivotGraph, dict]:
    """Re-fit every part's lost frames as a hinge on a neighbour; returns new tracks, a pivot
    graph with the hinge joints added, and a report. ``video_frames(start, stop)`` yields frames."""
    names = list(tracks.names)
    T = len(tracks)
    transforms = {n: np.array(tracks.transforms[n], float) for n in names}
    known = {n: tracked_frames(tracks, n) for n in names}
    lost = {n: ~known[n] for n in names}
    confidence = {n: np.array(tracks.confidence[n], float) for n in names}
    edges = [dict(e) for e in pivots.edges]
    ref = {n: np.asarray(tracks.reference[n], float) for n in names}
    report: dict = {"hinged": {}, "rejected": {}, "messages": []}
    points: dict[str, int] = {}
    hinged_frames: dict[str, np.ndarray] = {}
    video_frames = cached_greys(video_frames)
    greys = appearance_greys(video_frames, tracks)
    nearer = possibly_nearer(names, tracks.occlusion)
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def samples_of(part: str) -> tuple[np.ndarray, np.ndarray]:
        if part not in samples:
            samples[part] = part_samples(part, tracks, known, transforms, greys, nearer, params)
        return samples[part]

    tried: set[tuple[str, str, str]] = set()

    # a part that rides on one it lies inside (its outline holds only that part's texture: a far
    # arm behind the torso) was not tracked itself; its frames but its appearance row count as lost
    rode = riders(names, transforms, ref, known)
    for x, (_carrier, why) in rode.items():
        flagged = known[x].copy()
        flagged[tracks.appearance_row(x)] = False
        known[x] &= ~flagged
        lost[x] |= flagged
        report["messages"].append(f"{why}: its {int(flagged.sum())} tracked frames count as lost")
    todo = {n for n in names if lost[n].any() and known[n].any()}
    done = {n for n in names if n not in todo}
    if not done:  # every part is lost somewhere: start from the one tracked most
        first = max(names, key=lambda n: known[n].sum())
        done.add(first)
        todo.discard(first)
    costs = tracked_pose_costs(
        video_frames(tracks.start_frame, tracks.start_frame + T),
        tracks,
        known,
        # not samples_of's cache: a chain samples its child after this round's hinges
        {n: part_samples(n, tracks, known, transforms, greys, nearer, params) for n in names},
        params,
    )
    limit, footage = cost_limit(costs, params)
    report["cost_limit"] = {"limit": limit, "footage": footage}
    report["messages"].append(
        f"cost limit {limit:.1f} grey levels: the parts cost {footage:.1f} (median) at their "
        f"tracked poses, x footage_cost {params.footage_cost:g} = "
        f"{params.footage_cost * footage:.1f}; part_cost x hidden_cost = "
        f"{params.part_cost * params.hidden_cost:.1f}"
    )
    refit = Refit(
        T, transforms, known, lost, confidence, hinged_frames, report, edges, todo, done, limit
    )
    refit.untracked.update(
        {x: f"its poses rode on {carrier!r}" for x, (carrier, _) in rode.items()}
    )
    while todo:
        candidates = []
        for p in sorted(todo):
            for q in sorted(done):
                if _adjacent(ref[p], ref[q], params.margin_px):
                    candidates += joint_candidates(
                        p, q, tracks, known, transforms, refit.edges, params
                    )
        if not candidates:
            break
        evaluate_candidates(
            video_frames(tracks.start_frame, tracks.start_frame + T),
            candidates,
            tracks,
            known,
            transforms,
            params,
            greys,
        )
        for c in candidates:
            points[c.part] = c.extra["points"]
        progressed = False
        chosen: dict[str, Candidate] = {}
        for p in sorted(todo):
            mine = [c for c in candidates if c.part == p]
            for c in mine:
                solve_candidate(c, tracks, params)
            mine = [c for c in mine if np.isfinite(c.score)]
            if not mine:
                continue
            best = least_turning_twin(
                min(mine, key=lambda c: c.score), mine, transforms, known, limit
            )
            if best.score > limit:
                report["rejected"][p] = {f"{c.parent} ({c.source})": float(c.score) for c in mine}
                continue
            best.extra["candidates"] = {f"{c.parent} ({c.source})": float(c.score) for c in mine}
            chosen[p] = best
        if chosen and params.refine_joint_px > 0:
            chosen = refine_joints(video_frames, chosen, tracks, known, transforms, params, greys)
        pending = list(
            chain_candidates(
                todo, done, tracks, known, transforms, refit.edges, params, tried, samples_of
            )
        )
        # a chain's child waits for the chain, which is judged with this round's other hinges
        # in place (they may cover the child)
        children = {c.child for c in pending}
        for p in [p for p in chosen if p not in children]:
            apply_hinge(refit, chosen.pop(p), tracks, params)
            progressed = True
        for chain in best_chains(pending, chosen, video_frames, tracks, refit, samples_of, params):
            chosen.pop(chain.child, None)
            apply_chain(refit, chain, tracks, params)
            progressed = True
        for best in chosen.values():
            apply_hinge(refit, best, tracks, params)
            progressed = True
        if not progressed:
            break
    slack_refit(video_frames, refit, tracks, greys, params)
    edges = refit.edges
    # a part with nothing of its own to match: what track.parts found for it after its appearance
    # row was other parts' texture (the bvh walker's far forearm: 7 px, "found" 17 deg off)
    unseen = {
        p: known[p] & (np.arange(T) != tracks.appearance_row(p))
        for p in todo
        if p in points and points[p] < params.min_points
    }
    for p, frames in unseen.items():
        lost[p] |= frames
    # ... and so are the joints pivot.detect found from that motion
    for e in edges:
        if e["accepted"] and e.get("source") != "hinge" and {e["a"], e["b"]} & set(unseen):
            e["accepted"] = False
            e["why"] = (
                f"no pivot: found from frames track.hinged counts as lost "
                f"({', '.join(sorted({e['a'], e['b']} & set(unseen)))} has too few pixels of "
                f"its own); was: {e['why']}"
            )
    for p in sorted(todo):
        if p in unseen:
            why = (
                f"only {points[p]} of its pixels show on frame "
                f"{tracks.start_frame + tracks.appearance_row(p)}, where it is outlined (nearer or "
                f"undecided parts cover the rest), too few to find it by; the "
                f"{int(unseen[p].sum())} other frames track.parts found it on count as lost (it "
                "had nothing of its own to match; outline it on a frame where it shows)"
            )
        elif p in report["rejected"]:
            best = min(report["rejected"][p].items(), key=lambda kv: kv[1])
            why = (
                f"no hinge fits the images: best {best[0]} costs {best[1]:.1f} grey levels "
                f"(the cost limit, {limit:.1f})"
            )
        else:
            why = "none of the parts it touches is tracked or hinged where it is lost"
        report["messages"].append(
            f"part {p!r}: not hinged ({why}); lost on {int(lost[p].sum())} of {T} frames as tracked"
        )
    # votes track.parts cast at poses that are no evidence are none either (bvh far upper arm,
    # riding on the torso: "in front of" the near upper arm, 8 to 5, and of the far forearm)
    occlusion = np.asarray(tracks.occlusion).copy()
    for x, why in refit.untracked.items():
        i = names.index(x)
        cast = int(occlusion[i].sum() + occlusion[:, i].sum())
        if cast:
            report["messages"].append(
                f"depth: track.parts' {cast} occlusion votes on {x!r} are dropped ({why})"
            )
        occlusion[i, :] = occlusion[:, i] = 0
    out = PartTracks(
        names=names,
        reference=tracks.reference,
        transforms=transforms,
        inliers=tracks.inliers,
        confidence=confidence,
        lost=lost,
        occlusion=occlusion,
        fps=tracks.fps,
        size=tracks.size,
        start_frame=tracks.start_frame,
        meta={**tracks.meta, "hinged": report["hinged"]},
        reference_frame=dict(tracks.reference_frame),
    )
    if hinged_frames:
        votes = depth_votes(
            video_frames(tracks.start_frame, tracks.start_frame + T),
            out,
            hinged_frames,
            params.min_points,
            greys,
        )
        # where track.parts' own evidence (both parts found, or the first frame) decides an
        # order, votes on hinged poses do not overturn it: the real walk's far thigh, hinged on
        # poses that are doubtful, "voted" itself in front of the near thigh on 33 frames
        decided = np.abs(occlusion - occlusion.T) >= MIN_VOTE_MARGIN
        votes = np.where(decided, 0, votes)
        # a chain's links overlap at their joint on every frame; where the hidden link has no
        # pixel of its own, its appearance there is whatever covered it on its outline's row (the
        # far upper arm's: the forearm's or the torso's; bvh seed 0 through snake.fit voted the
        # forearm in front 8 to 0): no evidence either way. (A far thigh with a few pixels of its
        # own, hinged as a link, keeps its votes over the far shin: right on seed 1.)
        for hidden, child in refit.chained:
            if len(samples_of(hidden)[0]):
                continue
            i, j = names.index(hidden), names.index(child)
            cast = int(votes[i, j] + votes[j, i])
            if cast:
                report["messages"].append(
                    f"depth: the {cast} votes between the chain's links {hidden!r} and {child!r} "
                    "on hinged frames are dropped (the hidden link has no pixels of its own)"
                )
            votes[i, j] = votes[j, i] = 0
        out.occlusion = occlusion + votes
        report["depth_votes"] = votes.tolist()
        for i, j in zip(*np.nonzero(votes), strict=True):
            if votes[i, j] > votes[j, i]:
                report["messages"].append(
                    f"depth: {names[i]!r} in front of {names[j]!r} on {int(votes[i, j])} hinged "
                    f"frames (behind on {int(votes[j, i])})"
                )
    graph = PivotGraph(
        names=list(pivots.names), edges=edges, messages=list(pivots.messages) + report["messages"]
    )
    return out, graph, report


def _with_hinge_edge(edges: list[dict], c: Candidate, frames: int, T: int) -> list[dict]:
    """Edges with the (parent, part) edge replaced by the hinge's joint (the hinged frames hold
    the part at it, so the doll must use it too). A joint the parent shares with another part
    (the hip of both thighs) is that part's too: an edge to it at the same point, so doll.build
    can hang the part where the two meet (``hang_shared_joints``)."""
    shared = c.extra.get("shared")
    for parent in [c.parent] + ([shared] if shared and shared != c.part else []):
        edges = _with_edge(edges, c, parent, frames, T)
    return edges


def _with_edge(edges: list[dict], c: Candidate, parent: str, frames: int, T: int) -> list[dict]:
    j = [float(c.joint[0]), float(c.joint[1])]
    keep = [e for e in edges if {e["a"], e["b"]} != {c.part, parent}]
    keep.append(
        {
            "a": parent,
            "b": c.part,
            "method": "hinge",
            "source": "hinge",
            "pivot": j,
            "pivot_in": {parent: j, c.part: j},
            "frames_used": frames,
            "frames_total": T,
            "accepted": True,
            "barely_rotate": False,
            "score": 0.5,
            "why": f"hinge at ({j[0]:.1f}, {j[1]:.1f}) px ({c.source}), track.hinged",
        }
    )
    return keep


# --- node wrapper ------------------------------------------------------------------------------
@node(
    "track.hinged",
    version=18,
    params=HingeParams,
    inputs={"video": "Video", "tracks": "PartTracks", "pivots": "PivotGraph"},
    outputs={"tracks": "PartTracks", "pivots": "PivotGraph"},
)
def run_track_hinged(ctx, params: HingeParams, video, tracks: PartTracks, pivots: PivotGraph):
    """Lost frames of weakly seen parts re-fit as rotations about a joint with a neighbour."""
    if tracks.start_frame + len(tracks) > video.frame_count:
        raise NodeError(
            f"track.hinged: the tracks cover frames {tracks.start_frame}.."
            f"{tracks.start_frame + len(tracks) - 1} but the video has {video.frame_count}"
        )
    out, graph, report = hinge_parts(lambda a, b: video.frames(a, b), tracks, pivots, params)
    for m in report["messages"]:
        ctx.log(m)
    return {"tracks": out, "pivots": graph}
