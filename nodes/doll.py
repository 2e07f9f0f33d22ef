"""doll.build and doll.save: the articulated doll and its pose trajectory from tracks and pivots.

Coordinates: image pixels (x right, y down), radians; nodes/kinematics.py's conventions. Every
part's local axes are the image axes at the first frame, so every first-frame angle is 0; a part's
local origin is its joint with its parent (the root's: its first-frame area centroid c, or its
world pivot when it hangs from the world).

Structure (docs/pivots.md):
- unjoined parts (``unjoined: drop``): only the root's group of joined parts is kept (root auto:
  the largest group), the rest are logged and listed in ``doll.meta["dropped_parts"]``; by default
  a doll that the pivots do not join is an error;
- tree: the maximum-score spanning tree (networkx) of the accepted part-part pivot edges; then a
  part whose joint is shared with its grandparent (both thighs on one hip) hangs from the
  grandparent;
- root (``root: auto``): the part that turns least in the world (RMS of its world angle since the
  first frame), ties (within 0.5 deg) broken by the most pivot edges; it hangs from the world when
  it has an accepted world pivot scoring at least HANG_MIN_SCORE (a pendulum's; else its position
  is tracked and the report's ``weak_world_pivot`` holds the score);
- root angle: its tracked world rotation; for a root hung from the world by an arc-fitted pivot
  (pivot.detect ``source: arc``: a bob that spins on its string or shows no rotation to track), the
  angle of its centroid about the pivot instead, so FK swings the centroid along the arc (the FK
  residual of its polygon then includes the spin; ``root_centroid_rms`` is the centroid's);
- pose: from each part's tracked world angle (lost frames interpolated), then fitted frame by
  frame so the doll's polygons lie nearest the tracked ones (nodes/doll_fit.py); the FK residual
  reported is the fitted pose's;
- depth: topological order of the majority "in front of" relation of PartTracks.occlusion (cycles
  broken at their weakest vote margin), ties by fewer "behind" votes; ranks 0 .. n-1, 0 nearest.
  Pairs set by hand (``in_front``) override the votes. Parts that overlap in the doll's pose but
  that no vote orders, directly or through other parts, are ordered by which of the two is lost
  where they overlap (``depth_from_loss``, ``votes_from_loss``); those still open are reported
  (``depth_unordered``): their order is the tie rule's guess, which the video does not confirm.
"""

from __future__ import annotations

from typing import Literal

import networkx as nx
import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.depth_cues import MIN_VOTE_MARGIN, depth_graph
from nodes.doll_fit import fit_pose
from nodes.file_kinds import JsonFile
from nodes.geometry import overlap_area, polygon_area, polygon_centroid
from nodes.kinematics import Doll, Part, PoseTrajectory, forward_kinematics
from nodes.pivots import tracked_frames
from nodes.transforms import apply_transforms, transform_angles
from nodes.types import WORLD, PartTracks, PivotGraph
from nodes.world_pivot import arc_angles, centroid_path


class DollParams(BaseModel):
    """Parameters of doll.build."""

    root: str = Field(
        "auto",
        description="the root part's name, or auto: the part turning least in the world",
        json_schema_extra={"unit": ""},
    )
    unjoined: Literal["error", "drop"] = Field(
        "error",
        description="parts the accepted pivots do not join to the root: error (the node fails "
        "naming the separate groups) or drop (the doll is the root's group; the others are "
        "logged with pivot.detect's reasons; root auto: the largest group)",
        json_schema_extra={"unit": ""},
    )
    shared_joint_px: float = Field(
        6.0,
        ge=0,
        le=100,
        description="a part hangs from its grandparent when their joints are this close (a shared "
        "hip)",
        json_schema_extra={"unit": "px"},
    )
    in_front: list[tuple[str, str]] = Field(
        default_factory=list,
        description="pairs [a, b] ordered by hand, a in front of b, whatever the occlusion votes "
        "(for the pairs the log calls unordered: the video shows no overlap of theirs)",
        json_schema_extra={"unit": "part names"},
    )


# a root hangs from its world pivot only when that edge scores this (pendulums: the synth bob 0.93,
# pendulum_bauble 0.90, pendulum_globe 0.85; the frontal wave's torso, swaying about its hips and
# not about one world point, 0.16: hung there its FK residual was 2.9 px RMS, 8.7 max)
HANG_MIN_SCORE = 0.5


# --- structure ---------------------------------------------------------------------------------
def world_rotation_rms(tracks: PartTracks, name: str) -> float:
    """RMS (rad) of a part's world angle since the first frame, over its tracked frames."""
    valid = tracked_frames(tracks, name)
    if not valid.any():
        return np.inf
    phi = transform_angles(tracks.transforms[name][valid])
    return float(np.sqrt(np.mean((phi - phi[0]) ** 2)))


def choose_root(tracks: PartTracks, edges: list[dict], requested: str = "auto") -> str:
    """The root part: ``requested`` if it names a part, else the least world-turning part."""
    names = list(tracks.names)
    if requested != "auto":
        if requested not in names:
            raise NodeError(
                f"doll.build: root {requested!r} is not a tracked part (parts: {names})"
            )
        return requested
    degree = {
        n: sum(1 for e in edges if n in (e["a"], e["b"]) and WORLD not in (e["a"], e["b"]))
        for n in names
    }
    rms = {n: world_rotation_rms(tracks, n) for n in names}
    tie = np.radians(0.5)
    least = min(rms.values())
    candidates = [n for n in names if rms[n] <= least + tie]
    return max(candidates, key=lambda n: (degree[n], -rms[n]))


def spanning_parents(names: list[str], edges: list[dict], root: str) -> dict[str, str | None]:
    """Parent of every part in the maximum-score spanning tree of ``edges``, directed from ``root``.

    Raises NodeError when the accepted edges do not connect every part.
    """
    graph = nx.Graph()
    graph.add_nodes_from(names)
    for e in edges:
        if WORLD in (e["a"], e["b"]):
            continue
        old = graph.get_edge_data(e["a"], e["b"])
        if old is None or old["score"] < e["score"]:
            graph.add_edge(e["a"], e["b"], score=e["score"], edge=e)
    components = list(nx.connected_components(graph))
    if len(components) > 1:
        groups = "; ".join(
            "{" + ", ".join(sorted(c)) + "}" for c in sorted(components, key=lambda c: -len(c))
        )
        raise NodeError(
            f"doll.build: the accepted pivots do not join all parts into one doll: separate groups "
            f"{groups}. See pivot.detect's messages for why each missing joint was rejected"
        )
    tree = nx.maximum_spanning_tree(graph, weight="score")
    parents: dict[str, str | None] = {root: None}
    for u, v in nx.bfs_edges(tree, root):
        parents[v] = u
    return parents


def joined_groups(names: list[str], edges: list[dict]) -> list[set[str]]:
    """Connected groups of parts under the accepted part-part edges, largest first."""
    graph = nx.Graph()
    graph.add_nodes_from(names)
    graph.add_edges_from((e["a"], e["b"]) for e in edges if WORLD not in (e["a"], e["b"]))
    return sorted(nx.connected_components(graph), key=lambda c: (-len(c), min(c)))


def keep_joined(
    tracks: PartTracks, accepted: list[dict], requested: str
) -> tuple[PartTracks, list[dict], list[str]]:
    """The tracks and edges of the root's group only (``requested``'s, or the largest group)."""
    names = list(tracks.names)
    groups = joined_groups(names, accepted)
    keep = next((g for g in groups if requested in g), groups[0])
    if len(keep) == len(names):
        return tracks, accepted, []
    idx = [i for i, n in enumerate(names) if n in keep]
    kept = [names[i] for i in idx]

    def sub(d: dict) -> dict:
        return {n: d[n] for n in kept}

    small = PartTracks(
        names=kept,
        reference=sub(tracks.reference),
        transforms=sub(tracks.transforms),
        inliers=sub(tracks.inliers),
        confidence=sub(tracks.confidence),
        lost=sub(tracks.lost),
        occlusion=np.asarray(tracks.occlusion)[np.ix_(idx, idx)],
        fps=tracks.fps,
        size=tracks.size,
        start_frame=tracks.start_frame,
        meta=tracks.meta,
        reference_frame={n: r for n, r in tracks.reference_frame.items() if n in kept},
    )
    edges = [e for e in accepted if {e["a"], e["b"]} <= (keep | {WORLD})]
    return small, edges, [n for n in names if n not in keep]


def _joint(edge: dict, parent: str) -> np.ndarray:
    """The joint's first-frame position as estimated with ``parent`` held still."""
    return np.asarray(edge["pivot_in"][parent], dtype=np.float64)


def hang_shared_joints(
    parents: dict[str, str | None], edges: dict[frozenset, dict], tolerance_px: float
) -> dict[str, str | None]:
    """Move a part up to its grandparent while they share its joint (two thighs on one hip)."""
    parents = dict(parents)
    changed = True
    while changed:
        changed = False
        for child, parent in list(parents.items()):
            if parent is None or parents[parent] is None:
                continue
            grand = parents[parent]
            direct = edges.get(frozenset((grand, child)))
            if direct is None:
                continue
            here = _joint(edges[frozenset((parent, child))], parent)
            there = _joint(direct, grand)
            if np.linalg.norm(here - there) <= tolerance_px:
                parents[child] = grand
                changed = True
    return parents


def topological_parts(parents: dict[str, str | None], order: list[str]) -> list[str]:
    """Parts with every parent before its children (root first), siblings in ``order``."""
    out: list[str] = []
    frontier = [n for n in order if parents[n] is None]
    while frontier:
        n = frontier.pop(0)
        out.append(n)
        frontier += [c for c in order if parents[c] == n]
    return out


def depth_ranks(
    names: list[str], occlusion: np.ndarray, in_front: list[tuple[str, str]] = ()
) -> dict[str, int]:
    """0 = nearest: topological order of ``depth_graph``; ties go to the part with fewer "behind"
    votes, then to the first-listed part."""
    graph = depth_graph(names, occlusion, in_front)
    behind = np.asarray(occlusion, dtype=np.float64).sum(0)
    order = list(nx.lexicographical_topological_sort(graph, key=lambda i: (behind[i], i)))
    return {names[i]: rank for rank, i in enumerate(order)}


def unordered_pairs(names: list[str], graph: nx.DiGraph) -> list[tuple[str, str]]:
    """Pairs (in ``names`` order) that ``depth_graph`` does not order, directly or through other
    parts."""
    reach = {i: nx.descendants(graph, i) for i in graph.nodes}
    return [
        (a, names[j])
        for i, a in enumerate(names)
        for j in range(i + 1, len(names))
        if j not in reach[i] and i not in reach[j]
    ]


def shared_areas(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T,) area (px^2) two parts' polygons (T, K, 2; image px) share on each frame."""
    return np.array([overlap_area(a[t], b[t]) for t in range(len(a))])


# --- pose ----------------------------------------------------------------------------------------
def fill_lost(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Linear interpolation over untracked frames (held at the ends), per column of (T, D)."""
    if valid.all():
        return values
    t = np.arange(len(values))
    out = values.copy()
    for d in range(values.shape[1]):
        out[:, d] = np.interp(t, t[valid], values[valid, d])
    return out


def build_doll(
    tracks: PartTracks, pivots: PivotGraph, params: DollParams
) -> tuple[Doll, PoseTrajectory, dict]:
    """The doll (local polygons, pivots, depth), p(t), and a report (fk residual, choices)."""
    names = list(tracks.names)
    if not names:
        raise NodeError("doll.build: the tracks hold no parts")
    accepted = [e for e in pivots.edges if e["accepted"]]
    dropped: list[str] = []
    if params.unjoined == "drop":
        if params.root != "auto" and params.root not in names:
            choose_root(tracks, accepted, params.root)  # raises, naming the parts
        tracks, accepted, dropped = keep_joined(tracks, accepted, params.root)
        names = list(tracks.names)
    root = choose_root(tracks, accepted, params.root)
    part_edges = {frozenset((e["a"], e["b"])): e for e in accepted if WORLD not in (e["a"], e["b"])}
    if len(names) > 1:
        try:
            parents = spanning_parents(names, accepted, root)
        except NodeError as exc:
            why = "; ".join(pivots.messages[:12])
            remedy = (
                ". To go on: unjoined: drop keeps the root's group (root auto: the largest); "
                "track.hinged between pivot.detect and doll.build re-fits parts lost behind others "
                "as turns about a joint"
            )
            raise NodeError((f"{exc}: {why}" if why else str(exc)) + remedy) from None
        parents = hang_shared_joints(parents, part_edges, params.shared_joint_px)
    else:
        parents = {root: None}
    world_edge = next((e for e in accepted if e["a"] == WORLD and e["b"] == root), None)
    weak_world_edge = None
    if world_edge is not None and world_edge["score"] < HANG_MIN_SCORE:
        weak_world_edge, world_edge = world_edge, None
    in_front = checked_in_front(params.in_front, names, dropped)
    order = topological_parts(parents, names)

    T = len(tracks)
    valid = {n: tracked_frames(tracks, n) for n in names}
    ref = {n: np.asarray(tracks.reference[n], float) for n in names}
    interpolated = {n: int(T - valid[n].sum()) for n in names if not valid[n].all()}
    if any(not v.any() for v in valid.values()):
        raise NodeError(
            f"doll.build: part(s) {[n for n in names if not valid[n].any()]} are never tracked"
        )

    # joint (first-frame image px) of every part with its parent; the root's local origin
    if world_edge is not None:
        origin0 = _joint(world_edge, WORLD)
    else:
        origin0 = polygon_centroid(ref[root])
    joint0 = {root: origin0}
    for n in order[1:]:
        joint0[n] = _joint(part_edges[frozenset((parents[n], n))], parents[n])

    parts = []
    for n in order:
        p = parents[n]
        if p is None:
            pivot = None if world_edge is None else origin0
        else:
            pivot = joint0[n] - joint0[p]
        parts.append(Part(n, p, ref[n] - joint0[n], pivot))  # depth: below, from the votes

    # world angles since the reference pose (the rest polygon's; a part outlined on a later frame
    # has a first-frame stand-in, and its first found frame is not at angle 0), unwrapped; lost
    # frames interpolated
    phi = {}
    for n in names:
        a = np.zeros(T)
        a[valid[n]] = np.unwrap(transform_angles(tracks.transforms[n][valid[n]]))
        phi[n] = fill_lost(a[:, None], valid[n])[:, 0]
    from_arc = world_edge is not None and world_edge.get("source") == "arc"
    if from_arc:
        # the root's own rotation is not the swing (a spinning or smooth bob): its world angle is
        # the angle of its centroid about the pivot, so FK carries the centroid along the arc
        psi = np.zeros(T)
        path = centroid_path(tracks.transforms[root][valid[root]], ref[root])
        psi[valid[root]] = arc_angles(path, origin0)
        phi[root] = fill_lost(psi[:, None], valid[root])[:, 0]
        phi[root] = phi[root] - phi[root][np.argmax(valid[root])]
    A_root = np.where(np.isfinite(tracks.transforms[root]), tracks.transforms[root], 0.0)
    if world_edge is not None:
        c = np.tile(origin0, (T, 1))
    else:
        c = fill_lost(apply_transforms(A_root, origin0)[:, 0], valid[root])
    columns = ["root.x", "root.y"]
    cols = [c[:, 0], c[:, 1]]
    for n in order:
        columns.append(f"{n}.theta")
        rel = phi[n] if parents[n] is None else phi[n] - phi[parents[n]]
        cols.append(np.unwrap(rel))
    doll = Doll(parts, tracks.fps, meta={})
    # from the tracked angles, the pose that puts the doll's polygons nearest the tracked ones
    fixed = {"root.x", "root.y"} if world_edge is not None else set()
    if from_arc:
        fixed.add(f"{root}.theta")
    tracked = {n: tracks.polygons(n) for n in names}
    values = fit_pose(doll, np.stack(cols, 1), columns, tracked, valid, fixed)
    pose = PoseTrajectory(columns, values, tracks.fps, tracks.start_frame)
    fk = forward_kinematics(doll, pose)
    per_part = {}
    sq, worst = [], 0.0
    for n in names:
        err = np.linalg.norm(fk[n][valid[n]] - tracked[n][valid[n]], axis=-1)
        per_part[n] = {"rms": float(np.sqrt(np.mean(err**2))), "max": float(err.max())}
        sq.append(err.ravel() ** 2)
        worst = max(worst, float(err.max()))
    residual = {
        "rms": float(np.sqrt(np.mean(np.concatenate(sq)))),
        "max": worst,
        "per_part": per_part,
    }
    # depth: the votes; for pairs they do not order that overlap in the doll's pose (lost frames
    # interpolated), which of the two is lost where they overlap
    occlusion = np.asarray(tracks.occlusion, dtype=np.int64)
    shared = {
        pair: shared_areas(fk[pair[0]], fk[pair[1]])
        for pair in unordered_pairs(names, depth_graph(names, occlusion, in_front))
    }
    shared = {pair: areas for pair, areas in shared.items() if areas.max(initial=0.0) > 1.0}
    unvoted = list(shared)
    areas = {p.name: abs(polygon_area(p.polygon)) for p in doll.parts}  # rigid: every frame's
    lost_votes, lost_behind = votes_from_loss(names, shared, areas, valid)
    occlusion = occlusion + lost_votes
    depth = depth_ranks(names, occlusion, in_front)
    still = set(unordered_pairs(names, depth_graph(names, occlusion, in_front)))
    unordered = [pair for pair in unvoted if pair in still]
    for part in doll.parts:
        part.depth = depth[part.name]
    doll.meta.update(
        fk_residual_px=residual,
        root_rule="requested" if params.root != "auto" else "least world rotation",
        origin_frame0=[float(origin0[0]), float(origin0[1])],
        hung_from_world=world_edge is not None,
        root_angle="arc" if from_arc else "tracked rotation",
        interpolated_frames=interpolated,
        start_frame=int(tracks.start_frame),
        dropped_parts=dropped,
    )
    if from_arc:
        c_fk = fk[root].mean(axis=1)[valid[root]]
        c_tr = tracks.polygons(root).mean(axis=1)[valid[root]]
        err = np.linalg.norm(c_fk - c_tr, axis=1)
        residual["root_centroid_rms"] = float(np.sqrt(np.mean(err**2)))
    report = {
        "root": root,
        "root_angle": "arc" if from_arc else "tracked rotation",
        "parents": parents,
        "depth": depth,
        "depth_unordered": unordered,
        "depth_from_loss": lost_behind,
        "fk_residual_px": residual,
        "interpolated_frames": interpolated,
        "dropped": dropped,
        "root_advice": root_advice(tracks, parents, params.root),
        "weak_world_pivot": None if weak_world_edge is None else weak_world_edge["score"],
    }
    return doll, pose, report


def root_advice(tracks: PartTracks, parents: dict[str, str | None], requested: str) -> str | None:
    """What to set when ``root: auto`` picked an end of the tree while another part joins three
    or more (a standing figure's planted foot, which turns least, over its torso; the lamp's base,
    an end whose neighbour joins two, gets none), or None."""
    if requested != "auto":
        return None
    root = next(n for n, p in parents.items() if p is None)
    joins = {n: list(parents.values()).count(n) + (p is not None) for n, p in parents.items()}
    if joins[root] > 1 or max(joins.values()) < 3:
        return None
    turns = {n: np.degrees(world_rotation_rms(tracks, n)) for n in joins}
    hub = max(joins, key=lambda n: (joins[n], -turns[n]))
    return (
        f"root {root!r} (auto: the part turning least, {turns[root]:.1f} deg RMS) is an end of the "
        f"tree; {hub!r} joins {joins[hub]} parts and turns {turns[hub]:.1f} deg RMS: if it is "
        f"the body (a figure standing on {root!r}), set root: {hub}"
    )


def votes_from_loss(
    names: list[str],
    shared: dict[tuple[str, str], np.ndarray],
    areas: dict[str, float],
    valid: dict[str, np.ndarray],
    min_share: float = 0.1,
) -> tuple[np.ndarray, list[dict]]:
    """Occlusion votes (n, n; [i, j]: i in front of j) for the pairs of ``shared`` (the area, px^2,
    their polygons share on each frame) from where each part is lost.

    On the frames they overlap by at least ``min_share`` of the smaller one's area (``areas``,
    px^2), a part lost where the other is tracked (``valid``) is taken to be behind it (the
    tracker lost it because the other hid it), if it leads by MIN_VOTE_MARGIN frames and the part
    is lost more often where they overlap than where they do not. Parts that always overlap
    (neighbours at a joint) give no vote: their losses cannot be put down to each other.
    Returns (votes, [{front, behind, frames, of}] per pair ordered)."""
    votes = np.zeros((len(names), len(names)), np.int64)
    ordered = []
    for (a, b), area in shared.items():
        overlapping = area >= min_share * min(areas[a], areas[b])
        if overlapping.all():
            continue
        hidden = {x: int((overlapping & ~valid[x] & valid[y]).sum()) for x, y in ((a, b), (b, a))}
        behind, front = sorted((a, b), key=hidden.get, reverse=True)
        if hidden[behind] - hidden[front] < MIN_VOTE_MARGIN:
            continue
        if (~valid[behind][overlapping]).mean() <= (~valid[behind][~overlapping]).mean():
            continue
        i, j = names.index(front), names.index(behind)
        votes[i, j], votes[j, i] = hidden[behind], hidden[front]
        ordered.append(
            {
                "front": front,
                "behind": behind,
                "frames": hidden[behind],
                "of": int(overlapping.sum()),
            }
        )
    return votes, ordered


def checked_in_front(
    pairs: list[tuple[str, str]], names: list[str], dropped: list[str]
) -> list[tuple[str, str]]:
    """The hand-set depth pairs between parts of the doll (pairs with a dropped part are left
    out); a name the tracks do not hold, a part paired with itself, or pairs in a cycle are an
    error."""
    known = set(names) | set(dropped)
    out = []
    for a, b in pairs:
        for x in (a, b):
            if x not in known:
                raise NodeError(
                    f"doll.build: in_front [{a!r}, {b!r}] names {x!r}, which is not a part of "
                    f"the tracks ({', '.join(sorted(known))})"
                )
        if a == b:
            raise NodeError(f"doll.build: in_front [{a!r}, {b!r}] pairs a part with itself")
        if a in names and b in names:
            out.append((a, b))
    try:
        cycle = nx.find_cycle(nx.DiGraph(out))
    except nx.NetworkXNoCycle:
        return out
    order = " > ".join(a for a, _ in cycle)
    raise NodeError(f"doll.build: in_front orders parts in a cycle: {order}")


def first_frame_pose(doll: Doll) -> PoseTrajectory:
    """The one-row pose of the first frame: root at its origin, every angle 0 (module doc)."""
    origin = doll.meta.get("origin_frame0")
    if origin is None:
        raise NodeError("doll.save: the doll has no first-frame origin; connect its pose")
    values = np.zeros((1, len(doll.parts) + 2))
    values[0, :2] = origin
    return PoseTrajectory(doll.pose_columns(), values, doll.fps)


def doll_exchange(doll: Doll, pose: PoseTrajectory | None = None) -> dict:
    """DESIGN.md's doll JSON: parents, depth, pivots and polygons in first-frame image
    coordinates."""
    return doll.to_exchange(pose if pose is not None else first_frame_pose(doll), frame=0)


# --- node wrappers -------------------------------------------------------------------------------
@node(
    "doll.build",
    version=6,
    params=DollParams,
    inputs={"tracks": "PartTracks", "pivots": "PivotGraph"},
    outputs={"doll": "Doll", "pose": "PoseTrajectory"},
)
def run_doll_build(ctx, params: DollParams, tracks: PartTracks, pivots: PivotGraph) -> dict:
    """Spanning tree of the best pivots, root, depth from occlusion, and p(t)."""
    doll, pose, report = build_doll(tracks, pivots, params)
    for n in report["dropped"]:
        why = [m for m in pivots.messages if repr(n) in m and "no pivot" in m]
        ctx.log(
            f"part {n!r}: dropped from the doll (unjoined: drop): no accepted pivot joins it to "
            f"root {report['root']!r}" + (f"; {why[-1]}" if why else "")
        )
    tree = ", ".join(f"{p.name}<-{p.parent}" for p in doll.parts[1:]) or "single part"
    hung = " (hung from the world)" if doll.hung_from_world() else ""
    ctx.log(f"root {report['root']!r}{hung}; {tree}")
    if report["root_advice"]:
        ctx.log(report["root_advice"])
    if report["weak_world_pivot"] is not None:
        ctx.log(
            f"root {report['root']!r}: its world pivot scores {report['weak_world_pivot']:.2f}, "
            f"under {HANG_MIN_SCORE} (a pendulum's score 0.85 or more): not hung from it, its "
            "position is tracked"
        )
    fk = report["fk_residual_px"]
    ctx.log(f"FK reproduces the tracked polygons to {fk['rms']:.2f} px RMS, {fk['max']:.2f} px max")
    if report["root_angle"] == "arc":
        ctx.log(
            f"root {report['root']!r}: angle from the arc of its centroid about the world pivot "
            f"(its own tracked rotation is not the swing); FK centroid within "
            f"{fk['root_centroid_rms']:.2f} px RMS of the tracked one"
        )
    for n, k in report["interpolated_frames"].items():
        ctx.log(f"part {n!r}: {k} untracked frames interpolated in the pose")
    for d in report["depth_from_loss"]:
        ctx.log(
            f"depth: {d['front']!r} put in front of {d['behind']!r}: no occlusion vote orders "
            f"them, and {d['behind']!r} is lost on {d['frames']} of the {d['of']} frames the "
            f"two overlap in the doll's pose, {d['front']!r} tracked"
        )
    for a, b in report["depth_unordered"]:
        front, back = sorted((a, b), key=report["depth"].get)
        ctx.log(
            f"depth: parts {a!r} and {b!r} overlap, but no occlusion vote orders them (their "
            f"overlap never shows, or shows too little): {front!r} put in front of {back!r} by "
            f"the tie rule; set in_front to order them"
        )
    return {"doll": doll, "pose": pose}


class DollSaveParams(BaseModel):
    """Parameters of doll.save."""

    path: JsonFile = Field(
        "doll.json",
        description="where to write the doll JSON (DESIGN.md exchange format)",
        json_schema_extra={"unit": ""},
    )


@node(
    "doll.save",
    version=1,
    params=DollSaveParams,
    inputs={"doll": "Doll", "pose": "PoseTrajectory"},
    outputs={},
    optional_inputs=("pose",),
)
def run_doll_save(ctx, params: DollSaveParams, doll: Doll, pose: PoseTrajectory | None = None):
    """Write the doll JSON: parents, depth, pivots and polygons in first-frame image coordinates."""
    import json

    from engine.fsutil import atomic_output

    data = doll_exchange(doll, pose)
    with atomic_output(params.path) as tmp:
        tmp.write_text(json.dumps(data, indent=1) + "\n")
    ctx.log(f"wrote {params.path}: {len(data['parts'])} parts")
    return {}
