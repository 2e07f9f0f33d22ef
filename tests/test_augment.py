"""Streak-lines and ghosting (nodes/augment.py): measured against the known motion of small
dolls."""

from __future__ import annotations

import numpy as np
import pytest

from nodes.augment import (
    GhostParams,
    StreakParams,
    cut_at_reversal,
    ghost_overlay,
    points_in_polygon,
    preview_frame,
    run_ghosts,
    run_streaks,
    streak_overlay,
)
from nodes.kinematics import Doll, Part, PoseTrajectory, forward_kinematics

FPS = 30.0


def sliding_box(speed_px_s: float, frames: int = 30, accel: float = 0.0):
    """A 40x20 box translating right at ``speed`` px/s (plus optional acceleration px/s^2)."""
    box = Part("box", None, [[-20, -10], [20, -10], [20, 10], [-20, 10]], None, depth=2)
    doll = Doll([box], FPS)
    t = np.arange(frames) / FPS
    x = 60 + speed_px_s * t + 0.5 * accel * t**2
    values = np.stack([x, np.full(frames, 100.0), np.zeros(frames)], 1)
    return doll, PoseTrajectory(doll.pose_columns(), values, FPS)


def swinging_beater(frames: int = 60, amplitude: float = 0.6, period_s: float = 1.2):
    """A metronome-like rod hung from a world pivot (150, 20), length 150 px, plus a bob child."""
    rod = Part("rod", None, [[-4, 0], [4, 0], [4, 150], [-4, 150]], [150, 20], depth=1)
    bob = Part("bob", "rod", [[-14, -10], [14, -10], [14, 10], [-14, 10]], [0, 100], depth=0)
    doll = Doll([rod, bob], FPS)
    t = np.arange(frames) / FPS
    theta = amplitude * np.sin(2 * np.pi * t / period_s)
    values = np.stack([np.full(frames, 150.0), np.full(frames, 20.0), theta, 0 * t], 1)
    return doll, PoseTrajectory(doll.pose_columns(), values, FPS)


def strokes(ov, frame=None, depth=None):
    out = []
    for s in range(len(ov.frame)):
        if frame is not None and ov.frame[s] != frame:
            continue
        if depth is not None and ov.depth[s] != depth:
            continue
        a, b = ov.offsets[s], ov.offsets[s + 1]
        out.append((s, ov.points[a:b], ov.width[a:b], ov.alpha[a:b]))
    return out


def test_streaks_trail_behind_a_translating_part():
    speed = 300.0  # 10 px per frame
    doll, pose = sliding_box(speed)
    params = StreakParams(length_frames=6, count=3, spacing=6, gap=2, stagger=0.0, smoothing=0)
    ov = streak_overlay(doll, pose, params)
    row = 20
    lines = strokes(ov, frame=row)
    assert len(lines) == 3
    x_box = pose.values[row, 0]
    for _, pts, width, alpha in lines:
        head, tail = pts[0], pts[-1]
        # head on the trailing (left) edge, gap px behind it; the streak runs back along -x
        assert head[0] == pytest.approx(x_box - 20 - params.gap, abs=0.8)
        assert tail[0] < head[0]
        assert np.abs(pts[:, 1] - head[1]).max() < 1e-6  # straight, horizontal
        length = head[0] - tail[0]
        assert length == pytest.approx(speed / FPS * params.length_frames - params.gap, abs=1.5)
        assert np.all(np.diff(width) <= 1e-9) and np.all(np.diff(alpha[5:]) <= 1e-9)
        assert width[0] == pytest.approx(params.width, rel=0.05)
        assert width[-1] == pytest.approx(params.width * (1 - params.taper), abs=0.35)
        assert alpha[-1] < 0.05
    heads_y = np.sort([pts[0, 1] for _, pts, _, _ in lines])
    # neighbouring streaks along the back edge, `spacing` apart
    assert np.diff(heads_y) == pytest.approx([params.spacing] * 2, abs=1.0)
    assert set(ov.depth.tolist()) == {2}


def test_streak_count_spacing_and_minimum_speed():
    doll, slow = sliding_box(40.0)
    assert len(streak_overlay(doll, slow, StreakParams(min_speed=60)).frame) == 0
    doll, fast = sliding_box(90.0)
    ov = streak_overlay(doll, fast, StreakParams(min_speed=60, count=5, spacing=4, min_length=1))
    per_frame = np.bincount(ov.frame)
    assert per_frame.max() <= 5 and per_frame[5:].min() >= 3


def test_streaks_of_a_swing_are_smooth_arcs_that_never_fold_back():
    doll, pose = swinging_beater()
    ov = streak_overlay(doll, pose, StreakParams(length_frames=10, count=3))
    assert len(ov.frame) > 50
    pivot = np.array([150.0, 20.0])
    worst_turn, worst_radius = 0.0, 0.0
    for s, pts, _, _ in strokes(ov, depth=1):  # the rod: every point moves on a circle
        r = np.linalg.norm(pts - pivot, axis=1)
        worst_radius = max(worst_radius, float(np.ptp(r)))
        seg = np.diff(pts, axis=0)
        ang = np.arctan2(seg[:, 1], seg[:, 0])
        turn = np.abs(np.angle(np.exp(1j * np.diff(ang))))
        worst_turn = max(worst_turn, float(np.degrees(turn.max())))
        dist = np.linalg.norm(pts - pts[0], axis=1)
        assert np.all(np.diff(dist) > -0.5), f"stroke {s} folds back"
    assert worst_turn < 12.0  # degrees between consecutive 1.5 px segments
    assert worst_radius < 2.5  # px off the true arc (smoothing shrinks arcs a little)


def test_streaks_start_on_the_trailing_edge():
    doll, pose = swinging_beater()
    ov = streak_overlay(doll, pose, StreakParams(gap=0, smoothing=0))
    polys = forward_kinematics(doll, pose)
    for row in (5, 25, 40):
        for _, pts, _, _ in strokes(ov, frame=row):
            # a point a little further back along the streak is outside every part (it trails)
            probe = pts[min(3, len(pts) - 1)]
            inside = any(points_in_polygon(probe[None], polys[n][row])[0] for n in polys)
            assert not inside


def test_cut_at_reversal_keeps_the_head_to_the_turn():
    path = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [2.2, 0], [1, 0]], float)
    assert len(cut_at_reversal(path)) == 4


def test_ghost_echoes_decay_and_sit_at_earlier_frames():
    doll, pose = sliding_box(300.0)
    params = GhostParams(mode="silhouette", spacing=3, count=4, opacity=0.8, decay=0.5)
    ov = ghost_overlay(doll, pose, params)
    polys = forward_kinematics(doll, pose)["box"]
    row = 20
    echoes = strokes(ov, frame=row)
    assert len(echoes) == 4
    for k, (s, pts, _, alpha) in enumerate(echoes, start=1):
        assert ov.filled[s]
        assert alpha == pytest.approx(0.8 * 0.5 ** (k - 1), abs=1e-9)
        assert np.abs(pts - polys[row - 3 * k]).max() < 1e-9


def test_ghost_trailing_edge_is_the_back_of_the_part():
    doll, pose = sliding_box(300.0)
    ov = ghost_overlay(doll, pose, GhostParams(mode="trailing_edge", spacing=2, count=2))
    row = 15
    echoes = strokes(ov, frame=row)
    assert len(echoes) == 2
    for k, (_, pts, _, _) in enumerate(echoes, start=1):
        x_then = pose.values[row - 2 * k, 0]
        assert np.all(pts[:, 0] <= x_then + 1e-6)  # all on the back half
        assert np.abs(pts[:, 0] - (x_then - 20)).max() < 2.5  # the left edge (and its corners)


def test_node_wrappers_and_preview(ctx):
    doll, pose = swinging_beater(frames=30)
    ov = run_streaks(ctx, StreakParams(), doll=doll, pose=pose)["overlay"]
    gh = run_ghosts(ctx, GhostParams(), doll=doll, pose=pose)["overlay"]
    assert ov.kind == "streaks" and gh.kind == "ghosts"
    assert ov.offsets[-1] == len(ov.points) == len(ov.width) == len(ov.alpha)
    assert ov.color.shape == (len(ov.frame), 3)
    frame = np.full((240, 320, 3), 230, np.uint8)
    out = preview_frame(frame, 8, doll, pose, [gh, ov])
    assert (np.abs(out.astype(int) - frame).sum(axis=2) > 30).sum() > 50  # marks were drawn


def test_overlay_and_deformation_survive_the_cache_codec(tmp_path):
    from nodes.deform import DeformParams, deformation
    from nodes.types import Deformation, Overlay, dataclass_loader, save_dataclass

    doll, pose = swinging_beater(frames=20)
    ov = streak_overlay(doll, pose, StreakParams())
    (tmp_path / "o").mkdir()
    save_dataclass(ov, tmp_path / "o")
    back = dataclass_loader(Overlay)(tmp_path / "o")
    assert np.array_equal(back.points, ov.points) and np.array_equal(back.offsets, ov.offsets)
    assert back.meta == ov.meta
    d = deformation(doll, pose, DeformParams())
    (tmp_path / "d").mkdir()
    save_dataclass(d, tmp_path / "d")
    dback = dataclass_loader(Deformation)(tmp_path / "d")
    assert np.array_equal(dback.parts["rod"]["bend"], d.parts["rod"]["bend"])
    assert np.array_equal(dback.parts["rod"]["affine"], d.parts["rod"]["affine"])


def streak_hops(doll, pose, ov, jump_px: float = 9.0) -> tuple[int, int]:
    """Frames where a part's streaks jump to other outline points than on the frame before, and all.

    Measured in the part's own frame, where the same anchor stays put. A jump is a head moving more
    than ``jump_px`` (1.5 x the anchor spacing of the test): sliding to the neighbouring anchor
    sample (one spacing) reads as a small slide, a jump further as a visible hop."""
    from nodes.kinematics import world_transforms

    hops = total = 0
    for part in doll.parts:
        heads: dict[int, list] = {}
        for s in np.nonzero(ov.depth == part.depth)[0]:
            heads.setdefault(int(ov.frame[s]), []).append(ov.points[ov.offsets[s]])
        for r in sorted(heads):
            if r - 1 not in heads or len(heads[r]) != len(heads[r - 1]):
                continue
            total += 1
            R, t = world_transforms(doll, pose.values[[r - 1, r]], pose.columns)[part.name]
            a = (np.array(heads[r - 1]) - t[0]) @ R[0]
            b = (np.array(heads[r]) - t[1]) @ R[1]
            hops += np.linalg.norm(a[:, None] - b[None], axis=2).min(axis=1).max() > jump_px
    return int(hops), total


def test_streaks_keep_their_anchors_from_frame_to_frame():
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="walker", frames=60, width=320, height=240))
    params = StreakParams(spacing=6, gap=2)
    ov = streak_overlay(truth.doll, truth.pose, params)
    hops, total = streak_hops(truth.doll, truth.pose, ov)
    assert total > 100
    # measured: 7 of 199 (3.5%); without the seed hysteresis 14 of 200 (7%)
    assert hops <= 0.06 * total, f"{hops} of {total} frames hop"
