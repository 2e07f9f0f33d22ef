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

The stages live in their own modules: hinge_types (parameters, a candidate, the working state),
hinge_samples (the frames and reference samples compared), hinge_joints (joint candidates and
their refinement), hinge_score (cost tables, paths, scores, what a hinge overrules), hinge_path
(the Viterbi path), hinge_chain and hinge_chain_choice (a hidden link and the part it carries),
hinge_slack (joint slack down a chain of hinges). This module runs the rounds
(``hinge_parts``) and applies each chosen hinge.

Coordinates: image px of the tracks' first frame (x right, y down); angles in radians.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from engine.registry import NodeError, node
from nodes.depth_cues import MIN_VOTE_MARGIN, front_by_error, overlap_errors
from nodes.geometry import bbox_diagonal
from nodes.hinge_chain_choice import apply_chain, best_chains, chain_candidates
from nodes.hinge_geometry import hinge_transforms, transform_scales
from nodes.hinge_joints import joint_candidates, refine_joints, with_hinge_edge
from nodes.hinge_samples import (
    appearance_greys,
    cached_greys,
    grey_of,
    part_appearance,
    part_samples,
    possibly_nearer,
)
from nodes.hinge_score import (
    OFF_JOINT_SHARE,
    cost_limit,
    evaluate_candidates,
    hinge_fits,
    least_turning_twin,
    off_joint,
    solve_candidate,
    tracked_pose_costs,
    unreachable_from_fits,
)
from nodes.hinge_slack import slack_refit
from nodes.hinge_types import Candidate, HingeParams, Refit
from nodes.pivots import polygons_touch, riders, tracked_frames
from nodes.transforms import apply_transforms, transform_angles
from nodes.types import PartTracks, PivotGraph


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
    refit.edges = with_hinge_edge(refit.edges, best, int(take.sum()), T)
    refit.todo.discard(p)
    refit.done.add(p)


# --- the re-fit ---------------------------------------------------------------------------------
def hinge_parts(
    video_frames, tracks: PartTracks, pivots: PivotGraph, params: HingeParams
) -> tuple[PartTracks, PivotGraph, dict]:
    """Re-fit every part's lost frames as a hinge on a neighbour; returns new tracks, a pivot
    graph with the hinge joints added, and a report. ``video_frames(start, stop)`` yields frames."""
    video_frames = cached_greys(video_frames)
    tracks, pivots, named = without_untracked(tracks, pivots, params.untracked)
    tracks = with_in_front(tracks, params.in_front)
    greys = appearance_greys(video_frames, tracks)
    nearer = possibly_nearer(list(tracks.names), tracks.occlusion)
    refit = start_refit(video_frames, tracks, pivots, greys, nearer, params)
    refit.untracked.update(named)
    refit.report["messages"][:0] = list(named.values()) + [
        f"depth: {a!r} in front of {b!r} where they overlap, as in_front says"
        for a, b in params.in_front
    ]
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def samples_of(part: str) -> tuple[np.ndarray, np.ndarray]:
        if part not in samples:
            samples[part] = part_samples(
                part, tracks, refit.known, refit.transforms, greys, nearer, params
            )
        return samples[part]

    points = hinge_rounds(refit, video_frames, tracks, greys, samples_of, params)
    slack_refit(video_frames, refit, tracks, greys, params)
    unseen = count_unseen_as_lost(refit, tracks, points, params)
    report_unhinged(refit, tracks, points, unseen, params)
    out = with_in_front(
        hinged_tracks(refit, tracks, video_frames, greys, samples_of, params), params.in_front
    )
    graph = PivotGraph(
        names=list(pivots.names),
        edges=refit.edges,
        messages=list(pivots.messages) + refit.report["messages"],
    )
    return out, graph, refit.report


def without_untracked(
    tracks: PartTracks, pivots: PivotGraph, names: list[str]
) -> tuple[PartTracks, PivotGraph, dict[str, str]]:
    """The tracks with ``names``' frames but their appearance rows flagged lost and their
    occlusion votes dropped (their poses are no evidence, the user says), the pivot graph without
    the joints found from those poses, and {part: what was dropped} for the report."""
    if not names:
        return tracks, pivots, {}
    lost, confidence = dict(tracks.lost), dict(tracks.confidence)
    occlusion = np.array(tracks.occlusion, float)
    why = {}
    for n in names:
        row = np.arange(len(tracks)) == tracks.appearance_row(n)
        was = np.asarray(tracks.lost[n], bool)
        lost[n] = ~row | was
        confidence[n] = np.where(row, tracks.confidence[n], 0.0)
        i = tracks.names.index(n)
        votes = int(occlusion[i].sum() + occlusion[:, i].sum())
        occlusion[i, :] = occlusion[:, i] = 0
        why[n] = (
            f"part {n!r}: named in untracked: its {int((~row & ~was).sum())} tracked frames "
            f"count as lost, its {votes} occlusion votes are dropped"
        )
    edges = [dict(e) for e in pivots.edges]
    for e in edges:
        if e["accepted"] and {e["a"], e["b"]} & set(names):
            e["accepted"] = False
            e["why"] = f"no pivot: found from poses named in untracked; was: {e['why']}"
    return (
        dataclasses.replace(tracks, lost=lost, confidence=confidence, occlusion=occlusion),
        dataclasses.replace(pivots, edges=edges),
        why,
    )


def with_in_front(tracks: PartTracks, pairs: list[tuple[str, str]]) -> PartTracks:
    """The tracks with each pair [a, b]'s occlusion votes set so that a leads b by the margin at
    which an order is believed (MIN_VOTE_MARGIN), where they do not already."""
    if not pairs:
        return tracks
    occlusion = np.array(tracks.occlusion, float)
    for a, b in pairs:
        i, j = tracks.names.index(a), tracks.names.index(b)
        occlusion[i, j] = max(occlusion[i, j], occlusion[j, i] + MIN_VOTE_MARGIN)
    return dataclasses.replace(tracks, occlusion=occlusion)


def start_refit(
    video_frames,
    tracks: PartTracks,
    pivots: PivotGraph,
    greys: dict[int, np.ndarray],
    nearer: dict[str, int],
    params: HingeParams,
) -> Refit:
    """The re-fit's working state: track.parts' poses with riders' tracked frames counted as
    lost, the parts to re-fit (lost somewhere, known somewhere) and those done, and the cost
    limit the footage sets (``tracked_pose_costs``, ``cost_limit``)."""
    names = list(tracks.names)
    T = len(tracks)
    transforms = {n: np.array(tracks.transforms[n], float) for n in names}
    known = {n: tracked_frames(tracks, n) for n in names}
    lost = {n: ~known[n] for n in names}
    confidence = {n: np.array(tracks.confidence[n], float) for n in names}
    ref = {n: np.asarray(tracks.reference[n], float) for n in names}
    report: dict = {"hinged": {}, "rejected": {}, "messages": []}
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
        T,
        transforms,
        known,
        lost,
        confidence,
        {},
        report,
        [dict(e) for e in pivots.edges],
        todo,
        done,
        limit,
    )
    refit.untracked.update(
        {x: f"its poses rode on {carrier!r}" for x, (carrier, _) in rode.items()}
    )
    return refit


def hinge_rounds(
    refit: Refit,
    video_frames,
    tracks: PartTracks,
    greys: dict[int, np.ndarray],
    samples_of,
    params: HingeParams,
) -> dict[str, int]:
    """Rounds until every part is re-fitted or a round adds none: each tries every part left on
    every done neighbour (joint candidates, their paths and scores, the best within the cost
    limit, its joint refined), and the chains a part too hidden to match makes possible. Returns
    the reference points each part tried had."""
    T, known, transforms, report = refit.T, refit.known, refit.transforms, refit.report
    todo, done, limit = refit.todo, refit.done, refit.limit
    ref = {n: np.asarray(tracks.reference[n], float) for n in tracks.names}
    points: dict[str, int] = {}
    tried: set[tuple[str, str, str]] = set()
    while todo:
        candidates = []
        for p in sorted(todo):
            for q in sorted(done):
                if polygons_touch(ref[p], ref[q], params.margin_px):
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
        # (and so does a named untracked link's own hinge: the chain may take it)
        waiting = {c.child for c in pending} | {c.hidden for c in pending}
        for p in [p for p in chosen if p not in waiting]:
            apply_hinge(refit, chosen.pop(p), tracks, params)
            progressed = True
        for chain in best_chains(pending, chosen, video_frames, tracks, refit, samples_of, params):
            chosen.pop(chain.child, None)
            chosen.pop(chain.hidden, None)
            apply_chain(refit, chain, tracks, params)
            progressed = True
        for best in chosen.values():
            apply_hinge(refit, best, tracks, params)
            progressed = True
        if not progressed:
            break
    return points


def count_unseen_as_lost(
    refit: Refit, tracks: PartTracks, points: dict[str, int], params: HingeParams
) -> dict[str, np.ndarray]:
    """Per part left with fewer than ``min_points`` reference points, the frames track.parts
    found it on but its appearance row, now flagged lost, and pivot.detect's joints with it
    rejected; returns those frames."""
    T, known, lost, todo, edges = refit.T, refit.known, refit.lost, refit.todo, refit.edges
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
    return unseen


def report_unhinged(
    refit: Refit,
    tracks: PartTracks,
    points: dict[str, int],
    unseen: dict[str, np.ndarray],
    params: HingeParams,
) -> None:
    """A message per part not re-fitted, saying why."""
    T, lost, report, limit = refit.T, refit.lost, refit.report, refit.limit
    for p in sorted(refit.todo):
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


def hinged_tracks(
    refit: Refit,
    tracks: PartTracks,
    video_frames,
    greys: dict[int, np.ndarray],
    samples_of,
    params: HingeParams,
) -> PartTracks:
    """The re-fitted tracks: occlusion votes on poses that are no evidence dropped, votes cast on
    the hinged frames (``depth_votes``) added where track.parts' own do not decide."""
    names, T, report = list(tracks.names), refit.T, refit.report
    transforms, confidence, lost = refit.transforms, refit.confidence, refit.lost
    hinged_frames = refit.hinged_frames
    # votes track.parts cast at poses that are no evidence are none either (bvh far upper arm,
    # riding on the torso: "in front of" the near upper arm, 8 to 5, and of the far forearm)
    occlusion = np.asarray(tracks.occlusion).copy()
    for x, why in refit.untracked.items():
        if x in params.untracked:
            continue  # dropped before the hinges (without_untracked); in_front may have set some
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
    return out


# --- node wrapper ------------------------------------------------------------------------------
@node(
    "track.hinged",
    version=19,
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
    named = {"untracked": params.untracked, "in_front": [n for p in params.in_front for n in p]}
    for param, names in named.items():
        unknown = sorted(set(names) - set(tracks.names))
        if unknown:
            raise NodeError(
                f"track.hinged: {param} names {', '.join(map(repr, unknown))}, which the tracks "
                f"do not hold (parts: {', '.join(tracks.names)})"
            )
    for a, b in params.in_front:
        if a == b or (b, a) in params.in_front:
            raise NodeError(
                f"track.hinged: in_front [{a!r}, {b!r}] "
                + ("pairs a part with itself" if a == b else f"contradicts [{b!r}, {a!r}]")
            )
    out, graph, report = hinge_parts(lambda a, b: video.frames(a, b), tracks, pivots, params)
    for m in report["messages"]:
        ctx.log(m)
    return {"tracks": out, "pivots": graph}
