"""pivot.detect: the eq. 9-10 estimator, the global fit, acceptance tests, world pivots, bad input.

Accuracy bounds (issue 4): pivot position vs truth, median over frames, <= max(2 px, 2% of the
child's length); pendulum: the pivot outside the frame within 3% of the pendulum's length. Tracks
here come from synth.figure's truth with 0.5 px vertex jitter (tests/doll_truth.py); the rendered,
tracked end-to-end runs are in tests/test_doll.py.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from doll_truth import child_length, truth_and_tracks

from nodes.kinematics import rotation
from nodes.pivot_estimators import fixed_points_svd, pivot_global
from nodes.pivot_params import PivotParams
from nodes.pivots import detect_pivots, run_pivot_detect, signed_distance
from nodes.transforms import apply_transforms, compose_transforms
from nodes.types import WORLD, PartTracks

FIGURES = ["metronome", "pendulum", "contraption", "lamp", "walker"]


def rotation_about(f: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(T, 2, 3) rotations by theta (rad) about the point f."""
    R = rotation(np.asarray(theta, float))
    A = np.zeros((len(R), 2, 3))
    A[:, :, :2] = R
    A[:, :, 2] = f - np.einsum("tij,j->ti", R, f)
    return A


def edge_between(graph, a: str, b: str) -> dict:
    return next(e for e in graph.edges if {e["a"], e["b"]} == {a, b})


# --- the estimators ------------------------------------------------------------------------------
def test_svd_recovers_rotation_and_fixed_point_exactly():
    rng = np.random.default_rng(1)
    f_true = np.array([[123.4, -56.7], [5000.0, 4000.0], [-3.0, 250.0]])
    theta = np.radians([7.0, -3.0, 25.0])
    x = rng.uniform(0, 300, (3, 30, 2)) + f_true[:, None] * np.array([0, 1, 0])[:, None, None]
    R = rotation(theta)
    y = np.einsum("tij,tnj->tni", R, x - f_true[:, None]) + f_true[:, None]
    f, R_est, ok = fixed_points_svd(x, y)
    assert ok.all()
    assert np.abs(f - f_true).max() < 1e-6
    assert np.abs(R_est - R).max() < 1e-9


def test_svd_without_rotation_is_flagged_degenerate():
    x = np.random.default_rng(2).uniform(0, 100, (1, 20, 2))
    _, _, ok = fixed_points_svd(x, x + [3.0, -1.0])  # a pure translation has no fixed point
    assert not ok[0]


def test_global_fit_recovers_a_joint_carried_by_two_moving_parts():
    T = 80
    t = np.arange(T)
    j = np.array([200.0, 150.0])
    theta_a = 0.3 * np.sin(t / 9)
    A_a = rotation_about(j, theta_a)
    A_a[:, :, 2] += np.stack([2 * t, np.sin(t / 5) * 20], 1)  # a translates and turns
    A_b = A_a.copy()
    rel = rotation_about(j, 0.8 * np.sin(t / 7 + 1))
    A_b[:, :, :2] = A_a[:, :, :2] @ rel[:, :, :2]
    A_b[:, :, 2] = np.einsum("tij,tj->ti", A_a[:, :, :2], rel[:, :, 2]) + A_a[:, :, 2]
    f_a, f_b = pivot_global(A_a, A_b, np.ones(T, bool))
    assert np.linalg.norm(f_a - j) < 1e-6 and np.linalg.norm(f_b - j) < 1e-6


def test_signed_distance_inside_negative_outside_positive():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    pts = np.array([[5, 5], [15, 5], [5, -3], [10, 10]], float)
    d = signed_distance(np.broadcast_to(square, (4, 4, 2)), pts)
    assert d[0] == pytest.approx(-5) and d[1] == pytest.approx(5) and d[2] == pytest.approx(3)
    assert abs(d[3]) < 1e-9


# --- per figure, from truth tracks -------------------------------------------------------------
@pytest.fixture(scope="module")
def figure_tracks():
    return {fig: truth_and_tracks(fig, frames=120, noise_px=0.5, seed=3) for fig in FIGURES}


@pytest.mark.parametrize("method", ["global", "svd"])
@pytest.mark.parametrize("figure", FIGURES)
def test_every_true_joint_is_found_within_bound(figure_tracks, figure, method):
    truth, tracks = figure_tracks[figure]
    graph = detect_pivots(tracks, PivotParams(method=method))
    for part in truth.doll.parts:
        if part.parent is None and part.pivot is None:
            continue
        parent = part.parent or WORLD
        edge = edge_between(graph, parent, part.name)
        assert edge["accepted"], edge["why"]
        f = np.array(edge["pivot_in"][parent])
        if parent == WORLD:
            world = np.tile(f, (len(tracks), 1))
        else:
            world = apply_transforms(tracks.transforms[parent], f)[:, 0]
        err = np.median(np.linalg.norm(world - truth.world_pivots[part.name], axis=1))
        bound = max(2.0, 0.02 * child_length(truth, part.name))
        assert err <= bound, f"{figure} {method} {parent}-{part.name}: {err:.2f} px > {bound:.2f}"


@pytest.mark.parametrize("figure", ["metronome", "contraption", "lamp", "walker"])
def test_non_joints_between_parts_are_rejected_except_shared_joints(figure_tracks, figure):
    """Accepted part-part edges are true joints, or siblings sharing one joint (two thighs)."""
    truth, tracks = figure_tracks[figure]
    graph = detect_pivots(tracks, PivotParams())
    parent = {p.name: p.parent for p in truth.doll.parts}
    for e in graph.edges:
        if not e["accepted"] or WORLD in (e["a"], e["b"]):
            continue
        a, b = e["a"], e["b"]
        if parent[a] == b or parent[b] == a:
            continue
        # siblings on one joint: the same world point at frame 0
        assert parent[a] == parent[b], f"{figure}: {a}-{b} accepted: {e['why']}"
        gap = np.linalg.norm(truth.world_pivots[a][0] - truth.world_pivots[b][0])
        assert gap < 2.0, f"{figure}: siblings {a}, {b} accepted with joints {gap:.1f} px apart"


def test_pendulum_world_pivot_outside_frame_within_three_percent(figure_tracks):
    truth, tracks = figure_tracks["pendulum"]
    graph = detect_pivots(tracks, PivotParams())
    edge = edge_between(graph, WORLD, "bob")
    assert edge["accepted"], edge["why"]
    assert edge["outside_frame"] and "outside the frame" in edge["why"]
    true_pivot = truth.world_pivots["bob"][0]
    bob_centre = truth.world_polygons["bob"][0][3:].mean(0)  # the disc's points
    length = np.linalg.norm(bob_centre - true_pivot)
    err = np.linalg.norm(np.array(edge["pivot"]) - true_pivot)
    assert err <= 0.03 * length, f"{err:.1f} px vs length {length:.0f} px"
    assert edge["radius_spread"] < 0.01


def test_world_pivot_rejected_for_a_walking_torso(figure_tracks):
    _, tracks = figure_tracks["walker"]
    graph = detect_pivots(tracks, PivotParams())
    assert not any(e["accepted"] for e in graph.edges if e["a"] == WORLD)


# --- bad input ---------------------------------------------------------------------------------
def _tracks(names, transforms, polys, lost=None) -> PartTracks:
    T = len(next(iter(transforms.values())))
    return PartTracks(
        names=list(names),
        reference=dict(polys),
        transforms=dict(transforms),
        inliers={n: np.full(T, 40) for n in names},
        confidence={n: np.ones(T) for n in names},
        lost=lost or {n: np.zeros(T, bool) for n in names},
        occlusion=np.zeros((len(names), len(names))),
        fps=30.0,
        size=(640, 480),
    )


def _jitter(A: np.ndarray, seed: int, angle_sd: float = 0.002, shift_sd: float = 0.2):
    rng = np.random.default_rng(seed)
    T = len(A)
    J = rotation_about(np.array([300.0, 200.0]), rng.normal(0, angle_sd, T))
    J[:, :, 2] += rng.normal(0, shift_sd, (T, 2))
    out = A.copy()
    out[:, :, :2] = J[:, :, :2] @ A[:, :, :2]
    out[:, :, 2] = np.einsum("tij,tj->ti", J[:, :, :2], A[:, :, 2]) + J[:, :, 2]
    return out


def test_same_part_outlined_twice_names_both():
    T = 60
    arm = np.array([[290, 100], [310, 100], [310, 300], [290, 300]], float)
    A = rotation_about(np.array([300.0, 110.0]), 0.5 * np.sin(np.arange(T) / 6))
    tracks = _tracks(
        ["arm", "arm_again"],
        {"arm": _jitter(A, 1), "arm_again": _jitter(A, 2)},
        {"arm": arm, "arm_again": arm + 1.5},
    )
    graph = detect_pivots(tracks, PivotParams())
    edge = edge_between(graph, "arm", "arm_again")
    assert not edge["accepted"]
    msg = [m for m in graph.messages if "'arm', 'arm_again'" in m]
    assert msg and "rotate by at most" in msg[0] and "outlined twice" in msg[0]
    assert edge["rotation_range_deg"] < 1.0


def test_single_static_part_claims_no_pivot_and_says_why():
    T = 50
    box = np.array([[100, 100], [200, 100], [200, 180], [100, 180]], float)
    A = _jitter(rotation_about(np.zeros(2), np.zeros(T)), 4, angle_sd=0.001)
    graph = detect_pivots(_tracks(["robot"], {"robot": A}, {"robot": box}), PivotParams())
    assert not any(e["accepted"] for e in graph.edges)
    text = "\n".join(graph.messages)
    assert "'robot'" in text and "no pivot claimed" in text and "min_rotation 2 deg" in text


@pytest.mark.parametrize("method", ["global", "svd"])
def test_lost_frames_are_left_out_and_counted(figure_tracks, method):
    truth, tracks = figure_tracks["metronome"]
    T = len(tracks)
    A = tracks.transforms["beater"].copy()
    A[40:70, :, 2] += 80.0  # garbage where the tracker says it lost the part
    lost = {n: np.zeros(T, bool) for n in tracks.names}
    lost["beater"][40:70] = True
    broken = _tracks(tracks.names, {**tracks.transforms, "beater": A}, tracks.reference, lost)
    graph = detect_pivots(broken, PivotParams(method=method))
    edge = edge_between(graph, "base", "beater")
    assert edge["accepted"], edge["why"]
    assert edge["frames_used"] == T - 30 and f"used {T - 30} of {T} frames" in edge["why"]
    err = np.linalg.norm(np.array(edge["pivot_in"]["base"]) - truth.world_pivots["beater"][0])
    assert err <= 2.0
    assert any("lost in 30 of" in m for m in graph.messages)


def test_node_wrapper_logs_accepted_pivots(figure_tracks, ctx):
    _, tracks = figure_tracks["lamp"]
    out = run_pivot_detect(ctx, PivotParams(), tracks=tracks)
    assert sum(e["accepted"] for e in out["pivots"].edges) >= 3
    assert any("link1 - link2" in line for line in ctx.logs)


def test_module_does_not_load_heavy_libraries():
    code = (
        "import sys, nodes.pivots, nodes.doll; "
        "print(sorted({'cv2', 'scipy', 'av', 'matplotlib'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --- world pivots from the arc of the centroid --------------------------------------------------
def test_fit_circle_on_a_short_noisy_arc():
    """A 20 deg arc of a 1500 px circle (the real bauble's geometry), 1 px noise."""
    from nodes.world_pivot import fit_circle

    rng = np.random.default_rng(7)
    centre, radius = np.array([330.0, -1300.0]), 1500.0
    a = np.radians(90 + 10 * np.sin(np.linspace(0, 12, 300)))
    pts = centre + radius * np.c_[np.cos(a), np.sin(a)] + rng.normal(0, 1.0, (300, 2))
    fit = fit_circle(pts)
    assert fit["ok"]
    err = np.linalg.norm(fit["centre"] - centre)
    assert err <= 0.03 * radius, f"centre off by {err:.0f} px"
    assert abs(fit["radius"] - radius) <= 3 * fit["radius_se"] + 1
    assert 0.8 <= fit["rms_px"] <= 1.2 * np.sqrt(2)


def spinning_bob(T: int = 240, spin: float = 4.0) -> tuple[PartTracks, np.ndarray, float]:
    """A bob on a 900 px string from a pivot above the frame, swinging +-12 deg, that also turns
    about its own centre by ``spin`` x the swing (so its own rotation is not the swing)."""
    pivot, length = np.array([320.0, -600.0]), 900.0
    t = np.arange(T)
    swing = np.radians(12) * np.sin(2 * np.pi * t / 60)
    c0 = pivot + length * np.array([0.0, 1.0])
    path = pivot + length * np.c_[-np.sin(swing), np.cos(swing)]
    own = swing * spin
    R = rotation(own)
    A = np.zeros((T, 2, 3))
    A[:, :, :2] = R
    A[:, :, 2] = path - np.einsum("tij,j->ti", R, c0)
    A = _jitter(A, 11, angle_sd=0.001, shift_sd=0.3)
    k = np.radians(np.arange(0, 360, 30))
    bob = c0 + 30 * np.c_[np.cos(k), np.sin(k)]
    return _tracks(["bob"], {"bob": A}, {"bob": bob}), pivot, length


def test_world_pivot_from_the_arc_when_the_bob_spins(ctx):
    from nodes.doll import DollParams, run_doll_build

    tracks, pivot, length = spinning_bob()
    graph = detect_pivots(tracks, PivotParams())
    edge = edge_between(graph, WORLD, "bob")
    assert edge["accepted"], edge["why"]
    assert edge["source"] == "arc" and "from the arc of its centroid" in edge["why"]
    assert edge["outside_frame"]
    err = np.linalg.norm(np.array(edge["pivot"]) - pivot)
    assert err <= 0.03 * length, f"arc pivot {err:.1f} px from the truth"
    out = run_doll_build(ctx, DollParams(), tracks=tracks, pivots=graph)
    doll, pose = out["doll"], out["pose"]
    assert doll.hung_from_world() and doll.meta["root_angle"] == "arc"
    # theta is the swing (the arc's angle), not the bob's spin
    from nodes.kinematics import forward_kinematics

    c_fk = forward_kinematics(doll, pose)["bob"].mean(1)
    c_tr = tracks.polygons("bob").mean(1)
    assert np.sqrt(np.mean(np.sum((c_fk - c_tr) ** 2, 1))) <= 2.0
    assert any("angle from the arc" in line for line in ctx.logs)


def test_rigid_pendulum_keeps_the_rotation_based_pivot():
    tracks, pivot, length = spinning_bob(spin=1.0)  # turns with the swing: a rigid pendulum
    edge = edge_between(detect_pivots(tracks, PivotParams()), WORLD, "bob")
    assert edge["accepted"] and edge["source"] == "rotation", edge["why"]
    assert edge["arc"]["rotation_agrees"]


def test_a_straight_path_gives_no_arc_pivot():
    T = 120
    A = _jitter(rotation_about(np.zeros(2), 0.3 * np.sin(np.arange(T) / 8)), 3)
    A[:, :, 2] += np.c_[np.arange(T) * 3.0, np.zeros(T)]  # walks right while it rocks
    box = np.array([[100, 100], [140, 100], [140, 180], [100, 180]], float)
    edge = edge_between(
        detect_pivots(_tracks(["torso"], {"torso": A}, {"torso": box}), PivotParams()),
        WORLD,
        "torso",
    )
    assert not edge["accepted"], edge["why"]
    assert "circle fit to its centroid" in edge["why"]


def test_a_part_riding_inside_another_claims_none_of_its_joints():
    """An outline drawn over a part hidden behind the torso holds only torso texture: tracked, it
    moves with the torso, and the torso's shoulder joint with the near arm is found again as its
    own. The rider's joints with third parts are refused, naming the carrier; with the rule off
    (ride_px 0) the false joint is accepted, so the rule is what refuses it."""
    T = 60
    t = np.arange(T)
    torso = np.array([[280, 100], [330, 100], [330, 260], [280, 260]], float)
    arm = np.array([[295, 110], [315, 110], [315, 220], [295, 220]], float)
    hidden = np.array([[290, 105], [322, 105], [322, 200], [290, 200]], float)
    shoulder = np.array([305.0, 120.0])
    A_torso = rotation_about(np.array([305.0, 250.0]), 0.05 * np.sin(t / 9))
    A_torso[:, 0, 2] += 2.0 * t  # walking right
    A_arm = compose_transforms(A_torso, rotation_about(shoulder, 0.5 * np.sin(t / 7)))
    tracks = _tracks(
        ["torso", "arm_R", "arm_L"],
        {"torso": _jitter(A_torso, 5), "arm_R": _jitter(A_arm, 6), "arm_L": _jitter(A_torso, 7)},
        {"torso": torso, "arm_R": arm, "arm_L": hidden},
    )
    off = detect_pivots(tracks, PivotParams(ride_px=0.0))
    assert edge_between(off, "arm_L", "arm_R")["accepted"]  # the false joint, without the rule
    graph = detect_pivots(tracks, PivotParams())
    assert edge_between(graph, "torso", "arm_R")["accepted"]
    refused = edge_between(graph, "arm_L", "arm_R")
    assert not refused["accepted"]
    assert "part 'arm_L' lies 100% inside 'torso''s outline and moves with it" in refused["why"]
    assert "its joint with 'arm_R' would be 'torso''s" in refused["why"]
    pivot = np.asarray(edge_between(graph, "torso", "arm_R")["pivot"])
    assert np.linalg.norm(pivot - shoulder) <= 1.0
