"""Where a part may hang from a neighbour (track.hinged's joint candidates: an accepted pivot,
the least-squares joint of the two motions, a pivot the neighbour shares, the outlines' overlap),
moving a chosen joint to where the images fit best, and the hinge joints as pivot-graph edges.

Coordinates: image px of the tracks' first frame (x right, y down).
"""

from __future__ import annotations

import numpy as np

from nodes.hinge_score import evaluate_candidates, solve_candidate
from nodes.hinge_types import Candidate, HingeParams
from nodes.pivot_estimators import pivot_global
from nodes.pivots import signed_distance
from nodes.transforms import apply_transforms, transform_angles
from nodes.types import WORLD, PartTracks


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


def with_hinge_edge(edges: list[dict], c: Candidate, frames: int, T: int) -> list[dict]:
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
