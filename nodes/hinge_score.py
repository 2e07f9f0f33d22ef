"""Scoring track.hinged's candidates: their cost tables over the clip, the cost limit the footage
sets, the smooth path and score of each, which tracked frames the images overrule or the path
cannot reach, the frames a hinge fits, and the choice between twins (one joint, two parents).

Coordinates: image px of the tracks' first frame (x right, y down); angles in radians; costs in
grey levels.
"""

from __future__ import annotations

import numpy as np

from nodes.hinge_geometry import angle_costs, transform_scales
from nodes.hinge_path import distinct_minimum, refine_on_grid, smooth_path
from nodes.hinge_samples import (
    blurred_grey,
    covered,
    part_samples,
    possibly_nearer,
)
from nodes.hinge_types import Candidate, HingeParams
from nodes.parallel import each_frame
from nodes.pivots import tracked_frames
from nodes.transforms import apply_transforms, transform_angles
from nodes.types import PartTracks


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


TWIN_JOINT_PX = 3.0  # two parents' candidates this close (first-frame px) are one shared joint


TWIN_SCORE_RATIO = 1.25  # ... and scores this close: the images do not tell them apart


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


def hinge_fits(
    c: Candidate, parent_known: np.ndarray, limit: float, params: HingeParams
) -> np.ndarray:
    """(T,) bool: frames where the hinge's pose fits the images: measured, the parent known, the
    visible cost within ``limit`` and a distinct minimum in angle."""
    fits = np.isfinite(c.path_cost) & parent_known & (c.path_cost <= limit)
    return fits & distinct_minimum(c.cost, c.angles, c.extra["grid"], params)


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
