"""Joint slack (track.hinged step 6b): an end part hinged on a hinged part re-fits each hinged
frame with the joint free within ``joint_slack_px`` of where the parent carries it, then the
joint moves to where the re-fitted motions fix it (docs/hinge.md "Joint slack down a chain of
hinges").

Coordinates: image px of the tracks' first frame (x right, y down); angles in radians.
"""

from __future__ import annotations

import numpy as np

from nodes.hinge_geometry import angle_costs, transform_scales
from nodes.hinge_joints import motion_joint
from nodes.hinge_samples import blurred_grey, covered, part_samples, possibly_nearer
from nodes.hinge_types import HingeParams, Refit
from nodes.parallel import each_frame
from nodes.transforms import apply_transforms, transform_angles
from nodes.types import PartTracks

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
