"""doll.build / doll.save: hierarchy, root, depth order, pose, FK residual, the doll JSON; and the
recovery end to end on rendered synth.figure clips (640x480, noise sigma 3, H.264) through
track.parts.

Bounds (issue 4): every part's parent and the depth order of every overlapping pair exactly right;
pivot position vs truth, median over frames, <= max(2 px, 2% of the child's length); pendulum pivot
outside the frame within 3% of the pendulum's length.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from doll_truth import child_length, overlapping_pairs, truth_and_tracks

from engine.registry import NodeError
from nodes.doll import (
    DollParams,
    DollSaveParams,
    build_doll,
    depth_ranks,
    run_doll_build,
    run_doll_save,
)
from nodes.kinematics import forward_kinematics, world_pivots
from nodes.pivot_params import PivotParams
from nodes.pivots import detect_pivots
from nodes.types import PartTracks

FIGURES = ["metronome", "pendulum", "contraption", "lamp", "walker"]


def check_recovery(truth, tracks, method: str = "global") -> dict:
    """Build the doll and assert the issue's bounds; returns the measured numbers."""
    graph = detect_pivots(tracks, PivotParams(method=method))
    doll, pose, report = build_doll(tracks, graph, DollParams())
    true_parent = {p.name: p.parent for p in truth.doll.parts}
    assert report["parents"] == true_parent, f"parents {report['parents']} != {true_parent}"
    # root auto picked the true root: nothing to advise (the lamp's base is an end too)
    assert report["root_advice"] is None, report["root_advice"]
    true_depth = {p.name: p.depth for p in truth.doll.parts}
    for a, b in overlapping_pairs(truth):
        got = np.sign(report["depth"][a] - report["depth"][b])
        assert got == np.sign(true_depth[a] - true_depth[b]), f"depth of {a} vs {b}"
    assert doll.hung_from_world() == truth.doll.hung_from_world()
    est = world_pivots(doll, pose)
    errors = {}
    for name, true in truth.world_pivots.items():
        err = float(np.median(np.linalg.norm(est[name] - true, axis=1)))
        bound = max(2.0, 0.02 * child_length(truth, name))
        assert err <= bound, f"pivot of {name}: {err:.2f} px > {bound:.2f}"
        errors[name] = err
    return {"pivot_err_px": errors, "fk": report["fk_residual_px"], "doll": doll, "pose": pose}


@pytest.fixture(scope="module")
def figure_tracks():
    return {fig: truth_and_tracks(fig, frames=120, noise_px=0.5, seed=5) for fig in FIGURES}


@pytest.mark.parametrize("figure", FIGURES)
def test_doll_from_truth_tracks_matches_truth(figure_tracks, figure):
    truth, tracks = figure_tracks[figure]
    out = check_recovery(truth, tracks)
    # FK reproduces the tracked polygons to about the tracks' own noise
    assert out["fk"]["rms"] < 1.5 and out["fk"]["max"] < 5.0
    assert out["doll"].meta["fk_residual_px"] == out["fk"]


@pytest.mark.parametrize("figure", ["lamp", "walker"])
def test_svd_method_builds_the_same_doll(figure_tracks, figure):
    truth, tracks = figure_tracks[figure]
    check_recovery(truth, tracks, method="svd")


def test_pose_follows_the_kinematics_conventions(figure_tracks):
    truth, tracks = figure_tracks["contraption"]
    graph = detect_pivots(tracks, PivotParams())
    doll, pose, _ = build_doll(tracks, graph, DollParams())
    assert pose.columns == ["root.x", "root.y"] + [f"{p.name}.theta" for p in doll.parts]
    assert np.abs(pose.values[0, 2:]).max() < 1e-9  # first-frame angles are 0 by construction
    # relative angles: the change since frame 0 equals the truth's, within a degree
    for p in doll.parts:
        got = pose.column(f"{p.name}.theta")
        true = truth.pose.column(f"{p.name}.theta")
        err = np.degrees(np.abs((got - got[0]) - (true - true[0])))
        assert np.sqrt(np.mean(err**2)) < 1.0, p.name
    # the root's origin is its first-frame centroid, carried along
    c = pose.values[:, :2]
    true_c = truth.pose.values[:, :2]
    assert np.median(np.linalg.norm(c - true_c, axis=1)) < 1.5


def test_requested_root_reverses_the_chain(figure_tracks):
    truth, tracks = figure_tracks["metronome"]
    graph = detect_pivots(tracks, PivotParams())
    doll, pose, report = build_doll(tracks, graph, DollParams(root="beater"))
    assert report["parents"] == {"beater": None, "base": "beater"}
    assert doll.meta["fk_residual_px"]["rms"] < 1.5
    with pytest.raises(NodeError, match="'plinth' is not a tracked part"):
        build_doll(tracks, graph, DollParams(root="plinth"))


def _chain_doll():
    """A 3-link chain (40 x 8 px links, joints at the links' ends), rooted at its first link."""
    from nodes.kinematics import Doll, Part

    link = np.array([[-4.0, -4.0], [36.0, -4.0], [36.0, 4.0], [-4.0, 4.0]])
    parts = [
        Part("a", None, link, None),
        Part("b", "a", link, np.array([32.0, 0.0])),
        Part("c", "b", link, np.array([32.0, 0.0])),
    ]
    return Doll(parts, 30.0, meta={})


def test_fit_pose_puts_a_chain_where_its_parts_are_tracked():
    """Tracked polygons exactly the doll's at a true pose (3 links, 20 frames); the start pose
    up to 5 px and 3 deg off: the fit finds the true pose to 0.002 px and rad (what is left is
    the weak pull to the start). A part lost on a frame with nothing tracked below it keeps its
    start angle there; columns held fixed stay as they were."""
    from nodes.doll_fit import fit_pose
    from nodes.kinematics import PoseTrajectory

    doll = _chain_doll()
    columns = ["root.x", "root.y", "a.theta", "b.theta", "c.theta"]
    T = 20
    t = np.arange(T)
    true = np.stack(
        [100 + t, 50 + 0.5 * t, 0.2 * np.sin(t / 3), 0.5 * np.sin(t / 4), -0.4 * np.cos(t / 5)], 1
    )
    tracked = forward_kinematics(doll, PoseTrajectory(columns, true, 30.0))
    rng = np.random.default_rng(0)
    start = true + rng.uniform(-1, 1, true.shape) * [5, 2, 0.05, 0.05, 0.05]
    valid = {n: np.ones(T, bool) for n in "abc"}
    fitted = fit_pose(doll, start, columns, tracked, valid)
    np.testing.assert_allclose(fitted, true, atol=2e-3)
    valid["c"][7] = False
    fitted = fit_pose(doll, start, columns, tracked, valid)
    assert fitted[7, 4] == pytest.approx(start[7, 4], abs=1e-9)
    np.testing.assert_allclose(np.delete(fitted, 7, 0), np.delete(true, 7, 0), atol=2e-3)
    np.testing.assert_allclose(fitted[7, :4], true[7, :4], atol=2e-3)
    held = fit_pose(doll, start, columns, tracked, valid, fixed={"root.x", "root.y"})
    np.testing.assert_array_equal(held[:, :2], start[:, :2])


def test_fit_pose_spreads_a_parents_error_over_the_chain():
    """The middle link tracked 3 deg off, the others right: chaining the tracked angles puts the
    end link's polygon ~2 px off where it is tracked, the fitted pose nearer every part's tracked
    polygon on the whole (FK residual, RMS over all vertices) and the end link nearer its own."""
    from nodes.doll_fit import fit_pose
    from nodes.kinematics import PoseTrajectory

    doll = _chain_doll()
    columns = ["root.x", "root.y", "a.theta", "b.theta", "c.theta"]
    true = np.array([[100.0, 50.0, 0.1, 0.4, -0.3]] * 5)
    tracked = forward_kinematics(doll, PoseTrajectory(columns, true, 30.0))
    off = true.copy()
    off[:, 3] += np.radians(3)
    off[:, 4] -= np.radians(3)  # c's world angle as tracked: right
    wrong_b = forward_kinematics(doll, PoseTrajectory(columns, off, 30.0))["b"]
    tracked["b"] = wrong_b
    valid = {n: np.ones(5, bool) for n in "abc"}

    def rms(values, parts="abc"):
        fk = forward_kinematics(doll, PoseTrajectory(columns, values, 30.0))
        return float(np.sqrt(np.mean([np.sum((fk[n] - tracked[n]) ** 2, -1) for n in parts])))

    fitted = fit_pose(doll, off, columns, tracked, valid)
    assert rms(off, "c") > 1.5  # the chained angles: c carried off by b's error
    assert rms(fitted) < 0.6 * rms(off), (rms(fitted), rms(off))
    assert rms(fitted, "c") < 0.5 * rms(off, "c"), (rms(fitted, "c"), rms(off, "c"))


def test_depth_ranks_are_a_total_order_even_with_a_vote_cycle():
    names = ["a", "b", "c", "d"]
    occ = np.zeros((4, 4))
    occ[0, 1], occ[1, 2], occ[2, 0] = 30, 25, 3  # a>b>c, weak c>a: the weak vote is dropped
    occ[3, 0], occ[0, 3] = 2, 1
    ranks = depth_ranks(names, occ)
    assert sorted(ranks.values()) == [0, 1, 2, 3]
    assert ranks["d"] < ranks["a"] < ranks["b"] < ranks["c"]


def unvoted_lamp() -> tuple[PartTracks, object]:
    """The lamp's truth tracks (60 frames) with every occlusion vote removed, and their pivots."""
    _truth, tracks = truth_and_tracks("lamp", frames=60, noise_px=0.5, seed=5)
    graph = detect_pivots(tracks, PivotParams())
    return PartTracks(**{**tracks.__dict__, "occlusion": np.zeros((4, 4))}), graph


def test_overlapping_parts_no_vote_orders_are_reported(ctx):
    """No votes at all: the lamp's three overlapping pairs are listed as unordered (the tie rule
    ranks them) and the log says how to order them by hand; link2 lost on frames 10-29 changes
    nothing (the three pairs, neighbours at their joints, overlap on every frame)."""
    tracks, graph = unvoted_lamp()
    out = run_doll_build(ctx, DollParams(), tracks=tracks, pivots=graph)
    report = build_doll(tracks, graph, DollParams())[2]
    assert report["depth_unordered"] == [("base", "link1"), ("link1", "link2"), ("link2", "shade")]
    assert report["depth_from_loss"] == []
    assert out["doll"].part("link2").depth == report["depth"]["link2"]
    assert any(
        "parts 'link1' and 'link2' overlap, but no occlusion vote orders them" in line
        and "set in_front to order them" in line
        for line in ctx.logs
    ), ctx.logs
    tracks.lost["link2"][10:30] = True
    again = build_doll(tracks, graph, DollParams())[2]
    assert again["depth_from_loss"] == [] and again["depth_unordered"] == report["depth_unordered"]


def test_a_part_lost_where_it_overlaps_an_unordered_one_is_put_behind_it(ctx):
    """The walker's truth tracks with no occlusion vote, and the far shin lost wherever the near
    shin covers a tenth of it (as a tracker loses what is hidden): doll.build puts the far shin
    behind the near shin and behind every other part it is lost under (all as in the truth),
    and says so. Pairs that overlap on every frame (the far shin and its thigh, at the knee)
    get no order from it: their losses cannot be put down to each other."""
    from nodes.geometry import overlap_area, polygon_area

    truth, tracks = truth_and_tracks("walker", frames=60, noise_px=0.5, seed=5)
    graph = detect_pivots(tracks, PivotParams())
    near, far = truth.world_polygons["shin_near"], truth.world_polygons["shin_far"]
    covered = np.array(
        [overlap_area(near[t], far[t]) >= 0.1 * abs(polygon_area(far[t])) for t in range(60)]
    )
    assert 10 <= covered.sum() <= 40, covered.sum()  # the shins cross on part of the clip
    lost = {n: v.copy() for n, v in tracks.lost.items()}
    lost["shin_far"] |= covered
    n = len(tracks.names)
    unvoted = PartTracks(**{**tracks.__dict__, "occlusion": np.zeros((n, n)), "lost": lost})
    out = run_doll_build(ctx, DollParams(), tracks=unvoted, pivots=graph)
    report = build_doll(unvoted, graph, DollParams())[2]
    ordered = {(d["front"], d["behind"]): d for d in report["depth_from_loss"]}
    assert ("shin_near", "shin_far") in ordered, report["depth_from_loss"]
    # counted on the doll's pose, which interpolates the far shin where it is lost (15 of 17)
    assert 0.8 * covered.sum() <= ordered[("shin_near", "shin_far")]["frames"] <= covered.sum()
    true_depth = {p.name: p.depth for p in truth.doll.parts}
    for front, behind in ordered:
        assert behind == "shin_far" and true_depth[front] < true_depth[behind], (front, behind)
    assert ("thigh_far", "shin_far") not in ordered and ("shin_far", "thigh_far") not in ordered
    assert frozenset(("thigh_far", "shin_far")) in {frozenset(p) for p in report["depth_unordered"]}
    depth = report["depth"]
    assert all(depth[front] < depth[behind] for front, behind in ordered)
    assert out["doll"].part("shin_far").depth == depth["shin_far"]
    assert any(
        "'shin_near' put in front of 'shin_far': no occlusion vote orders them, and 'shin_far' is "
        f"lost on {ordered[('shin_near', 'shin_far')]['frames']} of the" in line
        for line in ctx.logs
    ), ctx.logs


def test_in_front_orders_pairs_by_hand_and_is_checked() -> None:
    tracks, graph = unvoted_lamp()
    pairs = [("shade", "link2"), ("link1", "link2"), ("link1", "base")]
    report = build_doll(tracks, graph, DollParams(in_front=pairs))[2]
    assert report["depth_unordered"] == []
    depth = report["depth"]
    assert depth["shade"] < depth["link2"] and depth["link1"] < depth["link2"]
    assert depth["link1"] < depth["base"]
    # a hand-set pair beats the votes
    voted = PartTracks(**{**tracks.__dict__, "occlusion": np.zeros((4, 4))})
    voted.occlusion[2, 1] = 50  # link2 "in front of" link1, 50 to 0
    report = build_doll(voted, graph, DollParams(in_front=[("link1", "link2")]))[2]
    assert report["depth"]["link1"] < report["depth"]["link2"]
    with pytest.raises(NodeError, match=r"in_front \['link1', 'lamp'\] names 'lamp', which is not"):
        build_doll(tracks, graph, DollParams(in_front=[("link1", "lamp")]))
    with pytest.raises(NodeError, match="pairs a part with itself"):
        build_doll(tracks, graph, DollParams(in_front=[("base", "base")]))
    cycle = [("base", "link1"), ("link1", "shade"), ("shade", "base")]
    with pytest.raises(NodeError, match="in_front orders parts in a cycle"):
        build_doll(tracks, graph, DollParams(in_front=cycle))


def test_parts_without_joints_fail_with_the_groups_named():
    T = 40
    rng = np.random.default_rng(0)

    def spin(centre, speed):
        th = speed * np.sin(np.arange(T) / 5)
        c, s = np.cos(th), np.sin(th)
        A = np.zeros((T, 2, 3))
        A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1] = c, -s, s, c
        A[:, :, 2] = centre - np.einsum("tij,j->ti", A[:, :, :2], centre)
        A[:, :, 2] += rng.normal(0, 0.1, (T, 2))
        return A

    left = np.array([[50, 50], [90, 50], [90, 200], [50, 200]], float)
    right = left + [400, 0]
    tracks = PartTracks(
        names=["left", "right"],
        reference={"left": left, "right": right},
        transforms={
            "left": spin(np.array([70.0, 60]), 0.4),
            "right": spin(np.array([470, 190.0]), 0.6),
        },
        inliers={n: np.full(T, 30) for n in ("left", "right")},
        confidence={n: np.ones(T) for n in ("left", "right")},
        lost={n: np.zeros(T, bool) for n in ("left", "right")},
        occlusion=np.zeros((2, 2)),
        fps=30.0,
        size=(640, 480),
    )
    graph = detect_pivots(tracks, PivotParams(world=False))
    with pytest.raises(NodeError, match=r"separate groups \{left\}; \{right\}") as failed:
        build_doll(tracks, graph, DollParams())
    # ... and says how to go on
    assert "unjoined: drop keeps the root's group" in str(failed.value), failed.value
    assert "track.hinged between pivot.detect and doll.build" in str(failed.value)


def test_lost_frames_interpolated_in_pose_and_reported(figure_tracks, ctx):
    truth, tracks = figure_tracks["lamp"]
    T = len(tracks)
    lost = {n: np.zeros(T, bool) for n in tracks.names}
    lost["shade"][50:60] = True
    A = dict(tracks.transforms)
    A["shade"] = A["shade"].copy()
    A["shade"][50:60] = np.nan
    broken = PartTracks(**{**tracks.__dict__, "transforms": A, "lost": lost})
    graph = detect_pivots(broken, PivotParams())
    out = run_doll_build(ctx, DollParams(), tracks=broken, pivots=graph)
    doll, pose = out["doll"], out["pose"]
    assert np.isfinite(pose.values).all()
    assert doll.meta["interpolated_frames"] == {"shade": 10}
    assert any("10 untracked frames interpolated" in line for line in ctx.logs)
    assert any("FK reproduces" in line for line in ctx.logs)
    fk = forward_kinematics(doll, pose)["shade"]
    err = np.linalg.norm(fk - truth.world_polygons["shade"], axis=-1)
    assert np.sqrt(np.mean(err[50:60] ** 2)) < 6.0  # interpolated over a third of a second


@pytest.mark.parametrize("figure", ["lamp", "pendulum"])
def test_doll_save_writes_exchange_json_in_first_frame_image_coordinates(
    figure_tracks, figure, ctx, tmp_path
):
    truth, tracks = figure_tracks[figure]
    graph = detect_pivots(tracks, PivotParams())
    doll, pose, _ = build_doll(tracks, graph, DollParams())
    target = tmp_path / "out" / "doll.json"
    for p in (pose, None):  # the pose is optional: the doll knows its first-frame origin
        run_doll_save(ctx, DollSaveParams(path=str(target)), doll=doll, pose=p)
        data = json.loads(target.read_text())
        assert data["fps"] == tracks.fps
        by_name = {d["name"]: d for d in data["parts"]}
        assert set(by_name) == set(truth.doll.names)
        for part in truth.doll.parts:
            d = by_name[part.name]
            assert d["parent"] == part.parent
            assert np.abs(np.array(d["polygon"]) - tracks.reference[part.name]).max() < 1e-3
            if part.parent is None and part.pivot is None:
                assert d["pivot"] is None
            else:
                err = np.linalg.norm(np.array(d["pivot"]) - truth.world_pivots[part.name][0])
                assert err <= max(2.0, 0.02 * child_length(truth, part.name))
    assert not [f for f in target.parent.iterdir() if f.name != "doll.json"]  # no temp files left


# --- end to end: rendered clips through the tracker -------------------------------------------
E2E_FRAMES = {"metronome": 45, "pendulum": 45, "contraption": 45, "lamp": 45, "walker": 45}


@pytest.mark.parametrize("figure", FIGURES)
def test_end_to_end_on_rendered_clip(figure, tmp_path):
    from nodes.synth import SynthParams, synthesize
    from nodes.track import TrackParams, track_parts

    params = SynthParams(figure=figure, frames=E2E_FRAMES[figure], noise_sigma=3.0)
    video, _, truth = synthesize(params, tmp_path)
    start = {n: truth.world_polygons[n][0] for n in truth.doll.names}
    tracks = track_parts(video.frames(), start, TrackParams(), fps=video.fps)
    out = check_recovery(truth, tracks)
    assert out["fk"]["rms"] < 2.5


def test_unjoined_drop_keeps_the_root_group_and_names_the_rest(ctx):
    """The lamp's truth tracks plus a far-away spinning part no pivot joins: drop keeps the lamp."""
    truth, tracks = truth_and_tracks("lamp", frames=60, noise_px=0.5, seed=5)
    T = len(tracks)
    th = 0.5 * np.sin(np.arange(T) / 6)
    A = np.zeros((T, 2, 3))
    A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1] = np.cos(th), -np.sin(th), np.sin(th), np.cos(th)
    stray = np.array([[600, 20], [630, 20], [630, 90], [600, 90]], float)
    A[:, :, 2] = stray[0] - np.einsum("tij,j->ti", A[:, :, :2], stray[0])
    n = len(tracks.names)
    occ = np.zeros((n + 1, n + 1))
    occ[:n, :n] = tracks.occlusion
    more = PartTracks(
        names=[*tracks.names, "stray"],
        reference={**tracks.reference, "stray": stray},
        transforms={**tracks.transforms, "stray": A},
        inliers={**tracks.inliers, "stray": np.full(T, 30)},
        confidence={**tracks.confidence, "stray": np.ones(T)},
        lost={**tracks.lost, "stray": np.zeros(T, bool)},
        occlusion=occ,
        fps=tracks.fps,
        size=tracks.size,
    )
    graph = detect_pivots(more, PivotParams(world=False))
    with pytest.raises(NodeError, match="separate groups"):
        build_doll(more, graph, DollParams())
    out = run_doll_build(ctx, DollParams(unjoined="drop"), tracks=more, pivots=graph)
    doll = out["doll"]
    assert sorted(doll.names) == sorted(truth.doll.names)
    assert doll.meta["dropped_parts"] == ["stray"]
    assert any("part 'stray': dropped from the doll" in line for line in ctx.logs)
