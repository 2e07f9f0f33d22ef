"""Chains in track.hinged: which to try (a part too hidden to match between a known one and one
that shows), which to take (they must earn their second angle), and applying one to the tracks.
The two-link solver itself is nodes/hinge_chain.py.

Coordinates: image px of the tracks' first frame (x right, y down); angles in radians.
"""

from __future__ import annotations

import numpy as np

from nodes.geometry import bbox_diagonal
from nodes.hinge_chain import Chain, shoulder_at_length, solve_chain
from nodes.hinge_joints import joint_candidates, overlap_centre, with_hinge_edge
from nodes.hinge_samples import blurred_grey, covered, possibly_nearer
from nodes.hinge_score import hinge_fits, off_joint
from nodes.hinge_types import Candidate, HingeParams, Refit
from nodes.pivots import polygons_touch
from nodes.transforms import transform_angles
from nodes.types import WORLD, PartTracks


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
        if len(samples_of(p)[0]) >= params.min_points and p not in params.untracked:
            continue
        for n in sorted(done):
            if not polygons_touch(ref[p], ref[n], params.margin_px):
                continue
            for c in sorted(todo - {p}):
                if (n, p, c) in tried or not polygons_touch(ref[p], ref[c], params.margin_px):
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
        refit.edges = with_hinge_edge(
            refit.edges,
            Candidate(part, on, at, chain.source, extra={"shared": shared}),
            int(take.sum()),
            T,
        )
        refit.todo.discard(part)
        refit.done.add(part)
    unmatched = (
        "is named in untracked"
        if chain.hidden in params.untracked
        else "has too few pixels of its own to match"
    )
    refit.report["messages"].append(
        f"parts {chain.hidden!r} and {chain.child!r}: hinged as a chain on {chain.parent!r} "
        f"({chain.source}; shoulder ({chain.shoulder[0]:.1f}, {chain.shoulder[1]:.1f}) px, "
        f"elbow ({chain.elbow[0]:.1f}, {chain.elbow[1]:.1f}) px): {chain.hidden!r} {unmatched}, "
        f"{chain.child!r}'s pixels pin both angles; found on "
        f"{int(chain.found.sum())} frames (cost {chain.score:.1f} grey levels); of "
        f"{chain.child!r}'s tracked frames {int(corrected.sum())} re-fitted and "
        f"{int(demoted.sum())} flagged lost (their elbow is more than "
        f"joint_tolerance_px {params.joint_tolerance_px:g} from the {chain.hidden!r}'s end)"
    )
