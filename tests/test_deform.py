"""Squash/stretch and drag bending (nodes/deform.py): area, signs, clamps, zero where nothing
happens."""

from __future__ import annotations

import numpy as np
import pytest

from nodes.deform import DeformParams, deform_points, deformation, drag_bend, run_deform
from nodes.geometry import polygon_area
from nodes.kinematics import Doll, Part, PoseTrajectory, world_transforms

FPS = 30.0


def ball(x: np.ndarray, y: np.ndarray) -> tuple[Doll, PoseTrajectory]:
    """A free 30x30 root part ("bob") moving along (x(t), y(t)), never rotating."""
    box = Part("bob", None, [[-15, -15], [15, -15], [15, 15], [-15, 15]], None, 0)
    doll = Doll([box], FPS)
    values = np.stack([x, y, np.zeros_like(x)], 1)
    return doll, PoseTrajectory(doll.pose_columns(), values, FPS)


def beater(theta: np.ndarray) -> tuple[Doll, PoseTrajectory]:
    """A base with a 180 px beater pivoted on it, pointing up (local -y), angle theta(t)."""
    base = Part("base", None, [[-60, -20], [60, -20], [60, 20], [-60, 20]], None, 1)
    rod = Part("beater", "base", [[-4, 10], [4, 10], [4, -180], [-4, -180]], [0, -20], 0)
    doll = Doll([base, rod], FPS)
    T = len(theta)
    values = np.stack([np.full(T, 320.0), np.full(T, 400.0), np.zeros(T), theta], 1)
    return doll, PoseTrajectory(doll.pose_columns(), values, FPS)


def test_squash_stretch_preserves_area_and_follows_the_acceleration():
    t = np.arange(90) / FPS
    # speeds up for 1.5 s, then slows down (x'' = +400 then -400 px/s^2), moving right at 60..660
    # px/s
    accel = np.where(t < 1.5, 400.0, -400.0)
    v = 60 + np.cumsum(accel) / FPS
    x = 50 + np.cumsum(v) / FPS
    doll, pose = ball(x, np.full_like(x, 200.0))
    params = DeformParams(stretch_parts=["bob"], stretch_gain=0.0008, max_stretch=1.25)
    d = deformation(doll, pose, params).parts["bob"]
    A = d["affine"]
    local = doll.part("bob").polygon
    for k in range(90):
        assert np.linalg.det(A[k, :, :2]) == pytest.approx(1.0, abs=1e-9)
        area = polygon_area(deform_points(local, d, k))
        assert area == pytest.approx(polygon_area(local), rel=0.01)
    # the scale along the motion (x, since the part does not rotate) is A[0, 0]
    sx, sy = A[:, 0, 0], A[:, 1, 1]
    speeding, slowing = slice(10, 40), slice(50, 80)
    assert np.all(sx[speeding] > 1.05) and np.all(sy[speeding] < 1 / 1.05)
    assert np.all(sx[slowing] < 1 / 1.05) and np.all(sy[slowing] > 1.05)
    assert np.all(sx <= 1.25 + 1e-9) and np.all(sx >= 1 / 1.25 - 1e-9)
    assert np.abs(A[:, 0, 1]).max() < 1e-6  # no shear: the axis is the motion


def test_stretch_is_clamped_and_constant_velocity_does_not_deform():
    t = np.arange(60) / FPS
    doll, pose = ball(100 + 5000 * t**2, np.full_like(t, 100.0))  # 10000 px/s^2
    d = deformation(
        doll, pose, DeformParams(stretch_parts=["bob"], stretch_gain=0.05, max_stretch=1.3)
    ).parts["bob"]
    sx = d["affine"][:, 0, 0]
    assert sx.max() <= 1.3 + 1e-9 and sx[10:50].min() > 1.29  # saturates at the clamp, smoothly
    doll, pose = ball(100 + 200 * t, 80 + 50 * t)  # constant velocity, diagonal
    d = deformation(doll, pose, DeformParams(stretch_parts=["bob"])).parts["bob"]
    assert np.abs(d["affine"] - [[1, 0, 0], [0, 1, 0]]).max() < 1e-6


def test_drag_bend_opposes_the_angular_acceleration_and_grows_from_the_pivot():
    t = np.arange(120) / FPS
    theta = 0.5 * np.sin(2 * np.pi * t / 1.2)
    doll, pose = beater(theta)
    result = deformation(doll, pose, DeformParams(bend_gain=0.004, max_bend=0.12, smoothing=0))
    d = result.parts["beater"]
    alpha = -0.5 * (2 * np.pi / 1.2) ** 2 * np.sin(2 * np.pi * t / 1.2)
    strong = np.abs(alpha) > 0.3 * np.abs(alpha).max()
    assert np.all(np.sign(d["bend"][strong]) == -np.sign(alpha[strong]))
    assert d["length"] == pytest.approx(180.0, abs=1.0)
    assert np.abs(d["bend"]).max() <= 0.12 * d["length"] + 1e-9
    assert np.abs(d["bend"]).max() > 5.0  # visible: several px at the tip
    assert result.parts["base"]["bend"].max() == 0  # the root is not hinged
    # the tip moves by `bend` along the direction a positive rotation moves it, half-way by a
    # quarter
    k = int(np.argmax(np.abs(d["bend"])))
    axis = np.asarray(d["axis"])
    normal = np.array([-axis[1], axis[0]])
    tip, mid = axis * d["length"], axis * d["length"] / 2
    moved = deform_points(np.stack([tip, mid]), d, k) - np.stack([tip, mid])
    assert moved[0] @ normal == pytest.approx(d["bend"][k], abs=1e-9)
    assert moved[1] @ normal == pytest.approx(d["bend"][k] / 4, abs=1e-9)
    # in the world, the tip is displaced against its tangential acceleration
    R, _ = world_transforms(doll, pose.values, pose.columns)["beater"]
    tip_accel_dir = R[k] @ normal * np.sign(alpha[k])  # world direction of the tip's acceleration
    assert (R[k] @ moved[0]) @ tip_accel_dir < 0


def test_bend_is_zero_at_constant_angular_velocity_and_clamped_when_violent():
    t = np.arange(60) / FPS
    doll, pose = beater(0.8 * t)  # constant spin
    d = deformation(doll, pose, DeformParams()).parts["beater"]
    assert np.abs(d["bend"]).max() < 1e-6
    violent = drag_bend(np.full(20, 1e5), length=100.0, gain=0.01, max_bend=12.0)
    assert np.all(np.abs(violent) <= 12.0) and violent.max() <= 0 and violent.min() < -11.9


def test_auto_part_selection_and_node(ctx):
    t = np.arange(60) / FPS
    doll, pose = beater(0.4 * np.sin(2 * np.pi * t))
    out = run_deform(ctx, DeformParams(), doll=doll, pose=pose)["deformation"]
    info = out.meta["parts"]
    assert info["beater"]["bends"] and not info["beater"]["stretches"]  # spins about its pivot
    assert not info["base"]["bends"] and not info["base"]["stretches"]  # does not move
    assert set(out.parts) == {"base", "beater"}
    for part in out.parts.values():
        assert part["affine"].shape == (60, 2, 3) and part["bend"].shape == (60,)
    # the log says it in words, with the figures
    bent = next(line for line in ctx.logs if line.startswith("deform 'beater'"))
    assert f"bends up to {info['beater']['max_abs_bend_px']:.1f} px, no stretch" in bent, bent
    assert "{" not in "".join(ctx.logs), ctx.logs


def test_matches_the_compositor_reading_of_the_contract():
    render = pytest.importorskip("nodes.render", reason="compositor module not present")
    t = np.arange(40) / FPS
    doll, pose = beater(0.5 * np.sin(2 * np.pi * t))
    d = deformation(doll, pose, DeformParams()).parts["beater"]
    pts = doll.part("beater").polygon
    for k in (5, 17, 30):
        pdef = render.PartDeformation(d["axis"], d["length"], float(d["bend"][k]), d["affine"][k])
        assert np.abs(pdef.forward(pts) - deform_points(pts, d, k)).max() < 1e-9
