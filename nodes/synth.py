"""Synthetic articulated figures with exact truth: the material every later stage is measured on.

A figure is a ``Doll`` (textured rigid polygons, pivots, depth ranks) and a pose trajectory p(t)
(nodes/kinematics.py conventions: image pixels, x right, y down, radians). The truth polygons and
pivots come from ``forward_kinematics`` of that doll and pose, so they are exact by construction.

Figures are designed in a 640x480 "design space" and scaled (uniformly, centred) to the requested
frame size. Pure functions: ``figure_truth`` (no pixels), ``render_frames`` (streamed BGR uint8),
``rough_outlines`` (first-frame outlines 6-15 px loose, irregular), ``synthesize`` (writes the
clip).
The node ``synth.figure`` wraps ``synthesize``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import InputFile, NodeError, node
from nodes.kinematics import (
    Doll,
    Part,
    PoseTrajectory,
    forward_kinematics,
    rotation,
    world_pivots,
    world_transforms,
)
from nodes.types import Contours, GroundTruth
from nodes.video import Video

DESIGN_W, DESIGN_H = 640.0, 480.0
FIGURES = ("metronome", "pendulum", "contraption", "lamp", "walker", "stairs", "bvh")


class SynthParams(BaseModel):
    """Parameters of ``synth.figure``."""

    figure: Literal["metronome", "pendulum", "contraption", "lamp", "walker", "stairs", "bvh"] = (
        Field(
            "metronome",
            description="which articulated figure to render",
            json_schema_extra={"unit": ""},
        )
    )
    width: int = Field(
        640, ge=64, le=3840, description="frame width", json_schema_extra={"unit": "px"}
    )
    height: int = Field(
        480, ge=48, le=2160, description="frame height", json_schema_extra={"unit": "px"}
    )
    fps: float = Field(
        30.0, gt=0, le=240, description="frame rate", json_schema_extra={"unit": "1/s"}
    )
    frames: int = Field(
        90,
        ge=1,
        le=20000,
        description="number of frames in the clip",
        json_schema_extra={"unit": "frames"},
    )
    start: int = Field(
        0,
        ge=0,
        le=1_000_000,
        description="first motion frame of the clip "
        "(the clip covers motion frames start .. start+frames-1)",
        json_schema_extra={"unit": "frames"},
    )
    seed: int = Field(
        0,
        ge=0,
        le=2**31 - 1,
        description="seed of textures, outlines and noise",
        json_schema_extra={"unit": ""},
    )
    amplitude: float = Field(
        1.0,
        ge=0.0,
        le=2.0,
        description="motion amplitude, x the figure's default",
        json_schema_extra={"unit": "1"},
    )
    speed: float = Field(
        1.0,
        gt=0.0,
        le=5.0,
        description="motion speed, x the figure's default",
        json_schema_extra={"unit": "1"},
    )
    texture: Literal["rich", "sparse", "flat"] = Field(
        "rich",
        description="part texture: rich (blotches, checks, noise), sparse (few features), "
        "flat (one colour, mild shading)",
        json_schema_extra={"unit": ""},
    )
    noise_sigma: float = Field(
        2.0,
        ge=0.0,
        le=50.0,
        description="Gaussian sensor noise",
        json_schema_extra={"unit": "grey levels"},
    )
    blur: float = Field(
        0.6,
        ge=0.0,
        le=10.0,
        description="Gaussian optical blur sigma (0 = none)",
        json_schema_extra={"unit": "px"},
    )
    flicker: float = Field(
        0.0,
        ge=0.0,
        le=0.5,
        description="lighting flicker: relative brightness amplitude",
        json_schema_extra={"unit": "1"},
    )
    compression: Literal["none", "h264"] = Field(
        "h264",
        description="h264: write an H.264 MP4 through a real codec; "
        "none: lossless FFV1 Matroska (clip.mkv)",
        json_schema_extra={"unit": ""},
    )
    crf: int = Field(
        18,
        ge=0,
        le=51,
        description="H.264 constant rate factor (lower is better)",
        json_schema_extra={"unit": ""},
    )
    bvh_path: InputFile | None = Field(
        None,
        description="BVH file driving figure 'bvh' "
        "(e.g. ../shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh)",
        json_schema_extra={"unit": ""},
    )
    bvh_plane: str = Field(
        "auto",
        description="projection plane for figure 'bvh': "
        "auto | travel | frontal | xy | zy (see nodes/bvh.py)",
        json_schema_extra={"unit": ""},
    )
    bvh_follow: bool = Field(
        True,
        description="figure 'bvh': camera pans with the root's mean velocity "
        "so the walker stays in frame",
        json_schema_extra={"unit": ""},
    )
    bvh_height: float = Field(
        0.62,
        ge=0.1,
        le=1.0,
        description="figure 'bvh': figure height / frame height",
        json_schema_extra={"unit": "1"},
    )
    outline_frames: dict[str, int] = Field(
        default_factory=dict,
        description="part -> frame its rough outline is drawn on (a part hidden on the first "
        "frame outlined where it shows); other parts on frame 0",
        json_schema_extra={"unit": "frame"},
    )


# --- small geometry helpers ------------------------------------------------------------------
def _polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (K, 2)."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-9:
        return poly.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)


def _rounded_rect(x0: float, y0: float, x1: float, y1: float, r: float, n: int = 4) -> np.ndarray:
    """Axis-aligned rectangle with rounded corners (radius r), clockwise on screen."""
    corners = [
        (x1 - r, y0 + r, -90),
        (x1 - r, y1 - r, 0),
        (x0 + r, y1 - r, 90),
        (x0 + r, y0 + r, 180),
    ]
    pts = []
    for cx, cy, a0 in corners:
        for k in range(n + 1):
            a = math.radians(a0 + 90.0 * k / n)
            pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    return np.array(pts)


def _limb(
    length: float, w0: float, w1: float, r_top: float = 0.0, r_bottom: float = 0.0
) -> np.ndarray:
    """A tapered limb hanging down its local +y axis from the pivot (0, 0) to (0, length).

    It overlaps its pivot by ``r_top`` above and extends ``r_bottom`` past the far joint.
    """
    top, bot = -r_top, length + r_bottom
    pts = []
    for k in range(5):  # rounded top
        a = math.pi + math.pi * k / 4
        pts.append((0.5 * w0 * math.cos(a), top + 0.5 * w0 * math.sin(a) * 0.6))
    for k in range(5):  # rounded bottom
        a = math.pi * k / 4
        pts.append((0.5 * w1 * math.cos(a), bot + 0.5 * w1 * math.sin(a) * 0.6))
    return np.array(pts)


def _disc(cx: float, cy: float, r: float, n: int = 20) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], 1)


def _root_part(name: str, polygon: np.ndarray, depth: int) -> tuple[Part, np.ndarray]:
    """Root part with its local origin at its polygon's area centroid; returns (part, centroid)."""
    c = _polygon_centroid(polygon)
    return Part(name, None, polygon - c, None, depth), c


def _world_angle_down(v: np.ndarray) -> np.ndarray:
    """World angle theta rotating local +y (hanging down) onto vector v (..., 2)."""
    return np.arctan2(-v[..., 0], v[..., 1])


def _smooth_triangle(phase: np.ndarray, sharpness: float = 0.97) -> np.ndarray:
    """A triangle-ish wave in [-1, 1] with sharp (slightly rounded) turn-arounds."""
    return np.arcsin(sharpness * np.sin(phase)) / np.arcsin(sharpness)


# --- figures in design space: (doll, values (T, D), contact, meta) -----------------------------
def _fig_metronome(t: np.ndarray, amp: float, speed: float) -> tuple:
    base_poly = np.array([[-75, 0], [75, 0], [40, -150], [-40, -150]], float) + [320, 455]
    base, c = _root_part("base", base_poly, depth=1)
    pivot = np.array([320.0, 415.0]) - c  # 40 px above the base's foot, in the base's frame
    # rod with a sliding weight, one simple polygon
    beater_poly = np.array(
        [
            [-4, 10],
            [4, 10],
            [4, -130],
            [16, -134],
            [16, -162],
            [4, -166],
            [3, -188],
            [-3, -188],
            [-4, -166],
            [-16, -162],
            [-16, -134],
            [-4, -130],
        ],
        float,
    )
    beater = Part("beater", "base", beater_poly, pivot, depth=0)
    period = 1.2 / speed
    theta = 0.5 * amp * _smooth_triangle(2 * np.pi * t / period)
    values = np.stack([np.full_like(t, c[0]), np.full_like(t, c[1]), np.zeros_like(t), theta], 1)
    return [base, beater], values, {}, {"period_s": period, "floor_y": 455.0}


def _fig_pendulum(t: np.ndarray, amp: float, speed: float) -> tuple:
    world_pivot = np.array([320.0, -144.0])  # above the frame
    rod = np.array([[-5, 290], [5, 290]], float)
    bob = _disc(0, 440, 36, 24)
    # one outline: the rod stub's top corners, then the bob's circle minus the arc under the rod
    ang = np.mod(
        np.arctan2(bob[:, 1] - 440, bob[:, 0]) + np.pi / 2, 2 * np.pi
    )  # 0 = top of the bob
    keep = (ang > 0.16) & (ang < 2 * np.pi - 0.16)
    bob_pts = bob[keep][np.argsort(ang[keep])]
    poly = np.concatenate([rod[:2], bob_pts])
    part = Part("bob", None, poly, world_pivot, depth=0)
    period = 1.7 / speed
    theta = 0.36 * amp * np.exp(-t / 30.0) * np.sin(2 * np.pi * t / period)
    values = np.stack([np.full_like(t, world_pivot[0]), np.full_like(t, world_pivot[1]), theta], 1)
    return [part], values, {}, {"period_s": period, "world_pivot": world_pivot.tolist()}


def _fig_contraption(t: np.ndarray, amp: float, speed: float) -> tuple:
    body_poly = np.array(
        [[-80, -45], [-20, -45], [-10, -55], [30, -55], [40, -45], [80, -45], [80, 45], [-80, 45]],
        float,
    )
    body = Part("body", None, body_poly - _polygon_centroid(body_poly), None, depth=2)
    c0 = _polygon_centroid(body_poly)
    arm1 = Part("arm1", "body", _limb(110, 26, 22, 14, 12), np.array([55.0, -40.0]) - c0, depth=1)
    arm2 = Part("arm2", "arm1", _limb(85, 20, 30, 11, 14), np.array([0.0, 110.0]), depth=0)
    flap = Part("flap", "body", _limb(75, 30, 18, 16, 10), np.array([-62.0, 20.0]) - c0, depth=3)
    w = 2 * np.pi * speed / 3.0
    cx = 300 + 80 * amp * np.sin(w * t)
    cy = 300 + 22 * amp * np.sin(2 * w * t + 0.5)
    th_body = 0.22 * amp * np.sin(0.7 * w * t + 0.3)
    th_arm1 = np.pi * 0.78 + 0.55 * amp * np.sin(1.3 * w * t)
    th_arm2 = -0.9 + 0.6 * amp * np.sin(1.9 * w * t + 1.0)
    th_flap = 0.5 + 0.5 * amp * np.sin(1.6 * w * t + 2.0)
    values = np.stack([cx, cy, th_body, th_arm1, th_arm2, th_flap], 1)
    return [body, arm1, arm2, flap], values, {}, {}


def _fig_lamp(t: np.ndarray, amp: float, speed: float) -> tuple:
    base_poly = np.array(
        [[-80, 0], [80, 0], [70, -22], [18, -30], [-18, -30], [-70, -22]], float
    ) + [300, 455]
    base, c = _root_part("base", base_poly, depth=3)
    link1 = Part("link1", "base", _limb(140, 20, 18, 12, 10), np.array([300.0, 430.0]) - c, depth=1)
    link2 = Part("link2", "link1", _limb(120, 18, 16, 10, 10), np.array([0.0, 140.0]), depth=2)
    shade = np.array([[-10, -10], [10, -10], [14, 40], [40, 95], [-40, 95], [-14, 40]], float)
    head = Part("shade", "link2", shade, np.array([0.0, 120.0]), depth=0)
    w = 2 * np.pi * speed / 3.4
    th1 = np.pi - 0.35 + 0.3 * amp * np.sin(w * t)
    th2 = 1.5 - 0.45 * amp * np.sin(1.4 * w * t + 0.8)
    th3 = 1.1 + 0.5 * amp * np.sin(2.1 * w * t + 2.0)
    values = np.stack(
        [np.full_like(t, c[0]), np.full_like(t, c[1]), np.zeros_like(t), th1, th2, th3], 1
    )
    return [base, link1, link2, head], values, {}, {"floor_y": 455.0}


# --- walkers --------------------------------------------------------------------------------
def _two_link_ik(hip: np.ndarray, ankle: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Knee positions (T, 2) for hip -> ankle with thigh l1 and shin l2, knee bent forward (+x)."""
    d = ankle - hip
    dist = np.linalg.norm(d, axis=1)
    if np.any(dist > l1 + l2 - 1e-9):
        raise ValueError("walker gait: ankle out of the leg's reach")
    cos_a = np.clip((l1**2 + dist**2 - l2**2) / (2 * l1 * dist), -1, 1)
    alpha = np.arccos(cos_a)
    u = d / dist[:, None]
    # rotate u by -alpha (counter-clockwise on screen): for a leg pointing down, the knee goes to +x
    k1 = np.einsum("tij,tj->ti", rotation(-alpha), u)
    return hip + l1 * k1


def _walker_parts(s: float) -> tuple[list[Part], dict]:
    """Walker doll at body scale s (1 = the 640x480 design). Local limb axes hang down (+y)."""
    dims = {
        "thigh": 92 * s,
        "shin": 88 * s,
        "ankle_h": 13 * s,
        "upper_arm": 62 * s,
        "forearm": 58 * s,
    }
    torso_poly = (
        np.array(
            [
                [-20, 0],
                [22, 0],
                [28, -60],
                [24, -118],
                [10, -128],
                [6, -134],
                [16, -142],
                [18, -162],
                [4, -176],
                [-12, -172],
                [-18, -156],
                [-12, -138],
                [-10, -130],
                [-24, -120],
                [-28, -58],
            ],
            float,
        )
        * s
    )  # hip at (0, -6 s) ... shoulder near (0, -112 s), head on top
    hip_local = np.array([0.0, -8.0 * s])
    shoulder_local = np.array([2.0 * s, -110.0 * s])
    torso, c = _root_part("torso", torso_poly, depth=5)
    foot_poly = (
        np.array([[-10, -6], [6, -8], [34, 3], [44, 8], [45, 13], [-13, 13], [-15, 4]], float) * s
    )
    parts = [
        torso,
        Part(
            "upper_arm",
            "torso",
            _limb(dims["upper_arm"], 22 * s, 18 * s, 10 * s, 8 * s),
            shoulder_local - c,
            1,
        ),
        Part(
            "forearm",
            "upper_arm",
            _limb(dims["forearm"], 17 * s, 15 * s, 8 * s, 9 * s),
            np.array([0, dims["upper_arm"]]),
            0,
        ),
        Part(
            "thigh_near",
            "torso",
            _limb(dims["thigh"], 32 * s, 22 * s, 12 * s, 9 * s),
            hip_local - c,
            4,
        ),
        Part(
            "shin_near",
            "thigh_near",
            _limb(dims["shin"], 22 * s, 16 * s, 9 * s, 8 * s),
            np.array([0, dims["thigh"]]),
            3,
        ),
        Part("foot_near", "shin_near", foot_poly, np.array([0, dims["shin"]]), 2),
        Part(
            "thigh_far",
            "torso",
            _limb(dims["thigh"], 32 * s, 22 * s, 12 * s, 9 * s),
            hip_local - c,
            6,
        ),
        Part(
            "shin_far",
            "thigh_far",
            _limb(dims["shin"], 22 * s, 16 * s, 9 * s, 8 * s),
            np.array([0, dims["thigh"]]),
            7,
        ),
        Part("foot_far", "shin_far", foot_poly.copy(), np.array([0, dims["shin"]]), 8),
    ]
    dims["hip_from_c"] = hip_local - c
    dims["shoulder_from_c"] = shoulder_local - c
    return parts, dims


def _feet(
    t: np.ndarray,
    step: float,
    period: float,
    duty: float,
    x_start: float,
    landing_y: callable,
    l2: float,
    amp: float,
) -> tuple[dict, dict, dict]:
    """Ankle positions (T, 2), stance flags and world foot angles per foot ('near', 'far')."""
    ankles, contact, foot_world = {}, {}, {}
    for name, offset in (("near", 0.0), ("far", 0.5)):
        cyc = t / period - offset
        k = np.floor(cyc)
        u = cyc - k
        j0 = 2 * k + (0 if name == "near" else 1)
        x0 = x_start + step * (j0 + duty)
        x1 = x0 + 2 * step
        y0 = np.array([landing_y(j) for j in j0])
        y1 = np.array([landing_y(j) for j in j0 + 2])
        stance = u < duty
        sw = np.clip((u - duty) / (1 - duty), 0, 1)
        ease = 0.5 - 0.5 * np.cos(np.pi * sw)
        lift = (0.2 * l2 * (0.5 + 0.5 * amp) + np.abs(y1 - y0) * 0.6) * np.sin(np.pi * sw)
        ax = np.where(stance, x0, x0 + (x1 - x0) * ease)
        ay = np.where(stance, y0, y0 + (y1 - y0) * ease - lift)
        ankles[name] = np.stack([ax, ay], 1)
        contact[f"foot_{name}"] = stance
        foot_world[name] = np.where(
            stance, 0.0, 0.55 * np.sin(np.pi * sw) * (1 - sw) - 0.1 * np.sin(np.pi * sw)
        )
    return ankles, contact, foot_world


def _hip_line(
    t: np.ndarray,
    hip_x: np.ndarray,
    s: float,
    step: float,
    period: float,
    duty: float,
    x_start: float,
    landing_y: callable,
) -> tuple[np.ndarray, np.ndarray]:
    """(line_y, bob): the line through the landing points under the hip, and the hip's bob (px)."""
    slope = (landing_y(2) - landing_y(0)) / (2 * step)
    line_y = landing_y(0) + (hip_x - (x_start + step * duty)) * slope
    bob = -5.0 * s * np.cos(4 * np.pi * (t / period - duty / 2))  # highest (y least) at mid-stance
    return line_y, bob


def _hip_height(
    s: float,
    step: float,
    period: float,
    duty: float,
    x_start: float,
    landing_y: callable,
    legs: tuple[float, float],
    amp: float,
    vary: bool,
) -> callable:
    """Hip height above line + bob, as a function of time (px, y up), keeping both ankles in reach.

    H(t) = min over the feet of sqrt(reach^2 - dx^2) - e (e: ankle below line + bob) is the highest
    hip keeping every ankle within 98.5% of the leg; it is periodic in the gait cycle, so it is
    sampled on one cycle. ``vary`` False: the constant min H. True: a smooth lower envelope of H
    (a min filter of half-width a, then a Hann kernel of the same support: <= H everywhere).
    """
    reach = 0.985 * (legs[0] + legs[1])
    n = 512
    tc = (2 + np.arange(n) / n) * period  # one cycle, away from t = 0 (nothing special there)
    ankles, _, _ = _feet(tc, step, period, duty, x_start, landing_y, legs[1], amp)
    hip_x = x_start + 2 * step / period * tc
    line_y, bob = _hip_line(tc, hip_x, s, step, period, duty, x_start, landing_y)
    bound = np.full(n, np.inf)
    for a in ankles.values():
        dx = a[:, 0] - hip_x
        e = a[:, 1] - (line_y + bob)
        bound = np.minimum(bound, np.sqrt(np.maximum(reach**2 - dx**2, 0.0)) - e)
    if not vary:
        level = float(bound.min())
        return lambda t: np.full(np.shape(t), level)
    half = n // 8
    idx = (np.arange(n)[:, None] + np.arange(-half, half + 1)[None]) % n
    low = bound[idx].min(axis=1)
    kernel = np.hanning(2 * half + 3)[1:-1]
    kernel /= kernel.sum()
    envelope = (low[idx] * kernel[None]).sum(axis=1)

    def height(t: np.ndarray) -> np.ndarray:
        phase = np.mod(np.asarray(t, float) / period, 1.0) * n
        i0 = np.floor(phase).astype(int) % n
        f = phase - np.floor(phase)
        # linear interpolation can exceed the envelope's samples only by its curvature (< 0.01 px)
        return envelope[i0] * (1 - f) + envelope[(i0 + 1) % n] * f - 0.01

    return height


def _gait(
    t: np.ndarray,
    s: float,
    amp: float,
    speed: float,
    step: float,
    x_start: float,
    landing_y: callable,
    meta: dict,
    vary_height: bool = False,
) -> tuple:
    """Walker pose with planted feet.

    Each foot alternates stance (duty fraction of a cycle, ankle fixed at its landing point, sole
    flat) and swing (eased arc to its next landing). Landing j (feet alternate, near foot on even j)
    is at x = x_start + step (j + duty), y = landing_y(j) (ankle height). The hip moves at
    2 step / period and keeps the leg within reach (``_hip_height``; ``vary_height``: the height
    follows the gait phase, as on stairs); thigh and shin come from exact two-link IK, so FK puts
    the stance ankle exactly on its landing point.
    """
    parts, dims = _walker_parts(s)
    l1, l2, ah = dims["thigh"], dims["shin"], dims["ankle_h"]
    period = 1.1 / speed
    duty = 0.62
    v = 2 * step / period
    ankles, contact, foot_world = _feet(t, step, period, duty, x_start, landing_y, l2, amp)
    hip_x = x_start + v * t
    line_y, bob = _hip_line(t, hip_x, s, step, period, duty, x_start, landing_y)
    # hip height over the line: from the constraint over one whole gait cycle (a fine grid, so the
    # truth at a frame does not depend on the clip's length); constant for the walker, varying
    # with the gait phase on stairs (the hip drops as the leading foot reaches down a step)
    height = _hip_height(s, step, period, duty, x_start, landing_y, (l1, l2), amp, vary_height)
    hip = np.stack([hip_x, line_y + bob - height(t)], 1)
    th_torso = 0.06 + 0.03 * np.sin(4 * np.pi * t / period + 0.5)
    c = hip - np.einsum("tij,j->ti", rotation(th_torso), dims["hip_from_c"])
    cols = [c[:, 0], c[:, 1], th_torso]
    phase = 2 * np.pi * t / period
    th_upper = -0.45 * amp * np.sin(phase - np.pi * duty) - 0.05
    th_fore = -0.35 - 0.25 * amp * (0.5 - 0.5 * np.sin(phase - np.pi * duty))
    cols += [th_upper, th_fore]
    for name in ("near", "far"):
        knee = _two_link_ik(hip, ankles[name], l1, l2)
        phi1 = _world_angle_down(knee - hip)
        phi2 = _world_angle_down(ankles[name] - knee)
        cols += [phi1 - th_torso, phi2 - phi1, foot_world[name] - phi2]
    values = np.stack(cols, 1)
    meta.update({"period_s": period, "duty": duty, "step_px": step, "ankle_height_px": ah})
    return parts, values, contact, meta


def _fig_walker(t: np.ndarray, amp: float, speed: float, duration: float) -> tuple:
    floor_y = 440.0
    step = 62.0 * (0.6 + 0.4 * amp)
    period = 1.1 / speed
    travel = 2 * step / period * duration
    # the walk crosses the frame once over the clip, the hip from 320 - 275 to 320 + 275 at most
    # (the body reaches ~45 px beyond it): a longer walk is drawn smaller, so the walker is in
    # the frame from the first frame to the last (at the default speed, clips up to 126 frames
    # at 30 fps are drawn at full size)
    s = min(1.0, 275.0 / (travel / 2 + step * 0.6))
    step, travel = step * s, travel * s
    x_start = 320.0 - travel / 2 - step * 0.6
    meta = {"floor_y": floor_y, "far_parts": ["thigh_far", "shin_far", "foot_far"]}
    return _gait(t, s, amp, speed, step, x_start, lambda j: floor_y - 13.0 * s, meta)


def _stairs_layout(duration: float, speed: float) -> tuple[float, dict]:
    """Body scale and staircase of the 'stairs' figure in design space.

    Tread j spans x in [x0 + j d, x0 + (j + 1) d] at height top_y + j r; the figure is scaled down
    when a long clip needs more steps than fit in the frame.
    """
    period = 1.1 / speed
    n_steps = int(math.ceil(2 * duration / period)) + 1
    s = min(0.8, 440.0 / (375.0 + 35.0 * n_steps), 560.0 / (75.0 * (n_steps + 1)))
    d, r = 75.0 * s, 35.0 * s
    x0 = 320.0 - d * (n_steps + 1) / 2.0
    top = 465.0 - r * n_steps
    geo = {"tread_depth": d, "rise": r, "x0": x0, "top_y": top, "count": n_steps + 1}
    return s, geo


def _fig_stairs(t: np.ndarray, amp: float, speed: float, duration: float) -> tuple:
    s, geo = _stairs_layout(duration, speed)
    d, r, x0, top = geo["tread_depth"], geo["rise"], geo["x0"], geo["top_y"]
    ah = 13.0 * s

    def landing_y(j: float) -> float:
        return top + r * (j + 1) - ah

    # landing j is on tread j + 1 (tread 0 is the top landing), ankle a little behind its middle
    meta = {"stairs": geo, "floor_y": top, "far_parts": ["thigh_far", "shin_far", "foot_far"]}
    x_start = x0 + d * (1 + 0.4) - d * 0.62
    return _gait(t, s, amp, speed, d, x_start, landing_y, meta, vary_height=True)


# --- truth -----------------------------------------------------------------------------------
def _design_transform(params: SynthParams) -> tuple[float, np.ndarray]:
    s = min(params.width / DESIGN_W, params.height / DESIGN_H)
    offset = np.array([(params.width - DESIGN_W * s) / 2, (params.height - DESIGN_H * s) / 2])
    return s, offset


def _scale_figure(parts: list[Part], values: np.ndarray, s: float, offset: np.ndarray) -> tuple:
    scaled = [
        Part(
            p.name,
            p.parent,
            p.polygon * s,
            None
            if p.pivot is None
            else (p.pivot * s + offset if p.parent is None else p.pivot * s),
            p.depth,
        )
        for p in parts
    ]
    values = values.copy()
    values[:, 0] = values[:, 0] * s + offset[0]
    values[:, 1] = values[:, 1] * s + offset[1]
    return scaled, values


def figure_truth(params: SynthParams) -> GroundTruth:
    """Doll, p(t), world polygons/pivots per frame, foot contact and meta (no pixels)."""
    t = (params.start + np.arange(params.frames)) / params.fps
    duration = (params.start + params.frames) / params.fps
    amp, speed = params.amplitude, params.speed
    if params.figure == "bvh":
        return _bvh_truth(params)
    builders = {
        "metronome": lambda: _fig_metronome(t, amp, speed),
        "pendulum": lambda: _fig_pendulum(t, amp, speed),
        "contraption": lambda: _fig_contraption(t, amp, speed),
        "lamp": lambda: _fig_lamp(t, amp, speed),
        "walker": lambda: _fig_walker(t, amp, speed, duration),
        "stairs": lambda: _fig_stairs(t, amp, speed, duration),
    }
    parts, values, contact, meta = builders[params.figure]()
    s, offset = _design_transform(params)
    parts, values = _scale_figure(parts, values, s, offset)
    values = _unwrap_angles(values)
    meta = _scale_meta(dict(meta), s, offset)
    meta.update(
        {
            "figure": params.figure,
            "size": [params.width, params.height],
            "design_scale": s,
            "motion_start_frame": params.start,
        }
    )
    doll = Doll(parts, params.fps, meta={"figure": params.figure})
    columns = doll.pose_columns()
    pose = PoseTrajectory(columns, values, params.fps, 0)
    return GroundTruth(
        doll=doll,
        pose=pose,
        world_polygons=forward_kinematics(doll, pose),
        world_pivots=world_pivots(doll, pose),
        contact={k: np.asarray(v, bool) for k, v in contact.items()},
        meta=meta,
    )


def _unwrap_angles(values: np.ndarray) -> np.ndarray:
    values = values.copy()
    values[:, 2:] = np.unwrap(values[:, 2:], axis=0)
    return values


def _scale_meta(meta: dict, s: float, offset: np.ndarray) -> dict:
    if "floor_y" in meta:
        meta["floor_y"] = float(meta["floor_y"] * s + offset[1])
    for key in ("step_px", "ankle_height_px"):
        if key in meta:
            meta[key] = float(meta[key] * s)
    if "world_pivot" in meta:
        meta["world_pivot"] = (np.array(meta["world_pivot"]) * s + offset).tolist()
    if "stairs" in meta:
        g = dict(meta["stairs"])
        g["tread_depth"] *= s
        g["rise"] *= s
        g["x0"] = g["x0"] * s + offset[0]
        g["top_y"] = g["top_y"] * s + offset[1]
        meta["stairs"] = g
    return meta


def _bvh_truth(params: SynthParams) -> GroundTruth:
    from nodes import bvh as bvhmod

    if not params.bvh_path:
        raise NodeError("figure 'bvh': parameter bvh_path is empty (name a .bvh file)")
    path = Path(params.bvh_path)
    if not path.is_file():
        raise NodeError(f"figure 'bvh': bvh_path {path}: no such file")
    try:
        motion = bvhmod.read_bvh(path)
    except ValueError as exc:
        raise NodeError(f"figure 'bvh': {path}: {exc}") from None
    doll, pose, meta = bvhmod.bvh_to_doll(
        motion,
        plane=params.bvh_plane,
        frame_size=(params.width, params.height),
        height_fraction=params.bvh_height,
        follow=params.bvh_follow,
        fps=params.fps,
        start=params.start,
        frames=params.frames,
    )
    meta.update(
        {
            "figure": "bvh",
            "size": [params.width, params.height],
            "motion_start_frame": params.start,
            "bvh_path": str(path),
        }
    )
    contact = meta.pop("contact", {})
    return GroundTruth(
        doll=doll,
        pose=pose,
        world_polygons=forward_kinematics(doll, pose),
        world_pivots=world_pivots(doll, pose),
        contact={k: np.asarray(v, bool) for k, v in contact.items()},
        meta=meta,
    )


# --- textures and rendering ------------------------------------------------------------------
_PALETTE = np.array(
    [
        [40, 90, 200],
        [200, 120, 40],
        [60, 170, 80],
        [170, 60, 160],
        [40, 170, 200],
        [200, 200, 60],
        [90, 60, 190],
        [60, 110, 230],
        [150, 180, 40],
        [200, 80, 110],
        [230, 150, 40],
        [40, 210, 170],
        [130, 40, 220],
        [210, 160, 210],
    ],
    float,
)  # BGR, saturated: parts stand out from the muted background; 14 colours, so no two parts of a
# figure share one (the bvh doll has 11: with 10, its near forearm got the torso's orange and lay
# on the torso, snake IoU 0.69-0.73)


def _smooth_noise(rng: np.random.Generator, h: int, w: int, cell: float) -> np.ndarray:
    """Value noise in [0, 1] of (h, w), feature size ~cell px (bicubic upsampled random grid)."""
    import cv2

    gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
    grid = rng.random((gh, gw)).astype(np.float32)
    big = cv2.resize(grid, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)
    return np.clip(big[:h, :w], 0, 1)


def _part_sprite(part: Part, index: int, texture: str, seed: int, dark: bool) -> tuple:
    """(bgr float32 (h, w, 3), origin (2,)): a part's texture over its local bounding box."""
    import cv2

    rng = np.random.default_rng([seed, 1000 + index])
    margin = 3
    lo = np.floor(part.polygon.min(0)) - margin
    hi = np.ceil(part.polygon.max(0)) + margin
    w, h = int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1
    origin = -lo
    base = _PALETTE[index % len(_PALETTE)]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    shade = 0.85 + 0.3 * (1 - yy / max(h, 1)) * 0.5 + 0.1 * (xx / max(w, 1))
    img = np.ones((h, w, 3), np.float32) * base.astype(np.float32) * shade[..., None]
    if texture == "rich":
        n_blots = max(6, int(w * h / 180))
        for _ in range(n_blots):
            color = rng.uniform(20, 240, 3)
            center = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            axes = (int(rng.uniform(2, 7)), int(rng.uniform(2, 7)))
            cv2.ellipse(
                img,
                center,
                axes,
                float(rng.uniform(0, 180)),
                0,
                360,
                color.tolist(),
                -1,
                cv2.LINE_AA,
            )
        check = ((xx // 9 + yy // 9) % 2).astype(np.float32)
        img *= (0.85 + 0.3 * check)[..., None]
        img += (rng.normal(0, 10, (h, w, 1))).astype(np.float32)
    elif texture == "sparse":
        for _ in range(max(2, int(w * h / 2500))):
            color = rng.uniform(10, 250, 3)
            center = (int(rng.uniform(0.2, 0.8) * w), int(rng.uniform(0.15, 0.85) * h))
            cv2.circle(img, center, int(rng.uniform(2, 4)), color.tolist(), -1, cv2.LINE_AA)
    if dark:
        img *= 0.6
    return np.clip(img, 0, 255), origin


COVERAGE_SUPERSAMPLE = 8  # sub-pixels per pixel side of the coverage raster


def _inset(polygon: np.ndarray, d: float) -> np.ndarray:
    """Move every vertex of a closed polygon ``d`` px inwards (miter of its two edges' normals)."""
    p = polygon
    area = 0.5 * (np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))

    def normal(e: np.ndarray) -> np.ndarray:
        e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)
        n = np.stack([-e[:, 1], e[:, 0]], 1)  # left of the edge: inside when area > 0
        return n if area > 0 else -n

    n1, n2 = normal(p - np.roll(p, 1, axis=0)), normal(np.roll(p, -1, axis=0) - p)
    scale = np.maximum(1.0 + (n1 * n2).sum(1), 0.2)  # miter length 2 / (1 + cos), capped
    return p + d * (n1 + n2) / scale[:, None]


def coverage(polygon: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Fraction of each pixel's area inside ``polygon``, float32 (h, w) for size (w, h).

    Pixel (i, j) (row i, column j) is the unit square centred on image point (x, y) = (j, i). The
    polygon is filled on a raster 8x finer (sub-pixel centres inside count) and averaged down;
    fillPoly also fills the sub-pixels its edges touch (+0.5 sub-pixel), so the polygon is first
    moved in by half a sub-pixel. Measured: the coverage sums to the shoelace area within
    0.03 px x perimeter, its centroid within 0.07 px of the polygon's (tests/test_synth.py).
    The alpha of every rendered part: its edge sits on its truth polygon.
    """
    import cv2

    w, h = size
    k = COVERAGE_SUPERSAMPLE
    fine = np.zeros((h * k, w * k), np.uint8)
    # sub-pixel (a, b) centre = image point (x, y) = ((a + 0.5) / k - 0.5, (b + 0.5) / k - 0.5)
    pts = np.round(((_inset(polygon, 0.5 / k) + 0.5) * k - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(fine, [pts], 1, cv2.LINE_8, shift=4)
    return fine.reshape(h, k, w, k).mean(axis=(1, 3), dtype=np.float32)


def _background(params: SynthParams, width: int, height: int, meta: dict) -> np.ndarray:
    """Textured background (muted wall clutter, a floor or staircase), BGR float32 (h, w, 3)."""
    import cv2

    rng = np.random.default_rng([params.seed, 7])
    low = _smooth_noise(rng, height, width, 90.0)
    mid = _smooth_noise(rng, height, width, 18.0)
    bg = np.empty((height, width, 3), np.float32)
    tint = np.array([150, 150, 140], np.float32)
    bg[:] = tint * (0.75 + 0.35 * low[..., None]) + 30 * (mid[..., None] - 0.5)
    s = min(params.height / DESIGN_H, params.width / DESIGN_W)
    for _ in range(int(width * height / 2500)):  # wall clutter: muted rectangles and blobs
        color = (tint * rng.uniform(0.55, 1.2) + rng.normal(0, 12, 3)).tolist()
        x, y = int(rng.uniform(0, width)), int(rng.uniform(0, height))
        if rng.random() < 0.5:
            sz = rng.uniform(4, 26, 2) * s
            cv2.rectangle(bg, (x, y), (int(x + sz[0]), int(y + sz[1])), color, -1, cv2.LINE_AA)
        else:
            cv2.circle(bg, (x, y), int(rng.uniform(2, 10) * s) + 1, color, -1, cv2.LINE_AA)
    bg += rng.normal(0, 4, (height, width, 1)).astype(np.float32)
    floor_y = meta.get("floor_y")
    if "stairs" in meta:
        g = meta["stairs"]
        for j in range(g["count"] + 1):
            x0 = g["x0"] + j * g["tread_depth"]
            y0 = g["top_y"] + j * g["rise"]
            x_left = 0 if j <= 0 else int(round(x0))
            x_right = width if j >= g["count"] else int(round(x0 + g["tread_depth"]))
            shade = 0.9 - 0.03 * (j % 2)
            color = (np.array([95, 120, 150]) * shade).tolist()
            cv2.rectangle(bg, (x_left, int(round(y0))), (x_right, height), color, -1)
            cv2.line(
                bg,
                (x_left, int(round(y0))),
                (x_right, int(round(y0))),
                (60, 80, 105),
                max(1, int(2 * s)),
            )
        bg_noise = rng.normal(0, 5, (height, width, 1)).astype(np.float32)
        bg += bg_noise
    elif floor_y is not None:
        fy = int(round(floor_y))
        if fy < height:
            planks = _smooth_noise(rng, height - fy, width, 12.0)
            floor = np.array([80, 110, 140], np.float32) * (0.8 + 0.4 * planks[..., None])
            xs = np.arange(width)
            floor[:, (xs % max(8, int(60 * s))) < 2] *= 0.7
            bg[fy:] = floor
    return bg


def _affine_local_to_sprite_world(R: np.ndarray, t: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """2x3 map from sprite pixels to world pixels: world = R (sprite - origin) + t."""
    return np.concatenate([R, (t - R @ origin)[:, None]], 1)


def render_frames(params: SynthParams, truth: GroundTruth) -> Iterator[np.ndarray]:
    """Stream the clip's frames, BGR uint8 (height, width, 3); parts drawn back to front by depth.

    Each part's alpha is its truth polygon's pixel coverage (``coverage``); its colour is the
    part's texture warped by its pose (bilinear). Then blur, noise, uint8.
    """
    import cv2

    doll, pose = truth.doll, truth.pose
    W, H = params.width, params.height
    pan = np.asarray(truth.meta.get("camera_x", np.zeros(len(pose))), float)
    pan_range = (float(pan.min()), float(pan.max())) if len(pan) else (0.0, 0.0)
    extra = int(math.ceil(pan_range[1] - pan_range[0])) + 2
    background = _background(params, W + extra, H, truth.meta)
    far_names = set(truth.meta.get("far_parts", []))
    sprites = {
        p.name: _part_sprite(
            p,
            i,
            params.texture,
            params.seed,
            dark=p.name in far_names,
        )
        for i, p in enumerate(doll.parts)
    }
    order = sorted(doll.parts, key=lambda p: -p.depth)
    world = world_transforms(doll, pose.values, pose.columns)
    for i in range(len(pose)):
        shift = float(pan[i] - pan_range[0])
        if shift == 0.0:
            frame = background[:, :W].copy()
        else:  # sub-pixel pan, so a planted foot and the floor under it move together
            M_pan = np.array([[1.0, 0.0, shift], [0.0, 1.0, 0.0]])
            frame = cv2.warpAffine(
                background, M_pan, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
            )
        for p in order:
            img, origin = sprites[p.name]
            R, t = world[p.name][0][i], world[p.name][1][i]
            M = _affine_local_to_sprite_world(R, t, origin)
            poly = truth.world_polygons[p.name][i]
            x0, y0 = np.floor(poly.min(0)).astype(int) - 3
            x1, y1 = np.ceil(poly.max(0)).astype(int) + 3
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
            if x1 <= x0 or y1 <= y0:
                continue
            Mroi = M.copy()
            Mroi[:, 2] -= [x0, y0]
            size = (x1 - x0, y1 - y0)
            col = cv2.warpAffine(
                img, Mroi, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
            a = coverage(poly - [x0, y0], size)
            roi = frame[y0:y1, x0:x1]
            roi += (col - roi) * a[..., None]
        if params.flicker > 0:
            rng_f = np.random.default_rng([params.seed, 11, params.start + i])
            gain = 1 + params.flicker * (
                0.6 * math.sin(2 * math.pi * 1.3 * (params.start + i) / params.fps)
                + 0.4 * rng_f.uniform(-1, 1)
            )
            frame *= gain
        if params.blur > 0:
            frame = cv2.GaussianBlur(frame, (0, 0), params.blur)
        if params.noise_sigma > 0:
            rng_n = np.random.default_rng([params.seed, 13, params.start + i])
            frame += rng_n.normal(0, params.noise_sigma, frame.shape).astype(np.float32)
        yield np.clip(np.rint(frame), 0, 255).astype(np.uint8)


# --- rough outlines --------------------------------------------------------------------------
def _segment_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance (N,) from points (N, 2) to the closed polyline ``polygon`` (K, 2)."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    ab = b - a
    ap = points[:, None, :] - a[None]
    tt = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    closest = a[None] + tt[..., None] * ab[None]
    return np.sqrt(((points[:, None, :] - closest) ** 2).sum(-1)).min(1)


def loose_outline(
    polygon: np.ndarray,
    rng: np.random.Generator,
    lo: float = 7.5,
    hi: float = 13.5,
    step: float = 0.5,
) -> np.ndarray:
    """An irregular outline lo..hi px outside ``polygon`` (image coords), like a hand-drawn one.

    The outline is the level set distance(x, polygon) = offset(x), where offset varies smoothly
    between lo and hi (a few random sinusoids), traced on a ``step`` px grid and simplified.
    """
    import cv2

    pad = hi + 4
    x0, y0 = polygon.min(0) - pad
    x1, y1 = polygon.max(0) + pad
    xs = np.arange(x0, x1 + step, step)
    ys = np.arange(y0, y1 + step, step)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    dist = _segment_distance(pts, polygon).reshape(gx.shape)
    inside = np.zeros(gx.shape, np.uint8)
    cv2.fillPoly(
        inside,
        [np.round((polygon - [x0, y0]) / step * 16).astype(np.int32)],
        1,
        cv2.LINE_8,
        shift=4,
    )
    offset = np.zeros_like(gx)
    for _ in range(4):
        k = rng.uniform(0.02, 0.07, 2) * rng.choice([-1, 1], 2)
        offset += np.sin(k[0] * gx + k[1] * gy + rng.uniform(0, 2 * np.pi))
    offset = (offset - offset.min()) / max(float(np.ptp(offset)), 1e-9)
    offset = lo + (hi - lo) * offset
    region = ((dist < offset) | (inside > 0)).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea).astype(np.float32)
    contour = cv2.approxPolyDP(contour, 1.2, True).reshape(-1, 2).astype(np.float64)
    return contour * step + [x0, y0]


def rough_outlines(params: SynthParams, truth: GroundTruth) -> Contours:
    """Outlines of every part, 6-15 px loose outside it, irregular: on the clip's first frame, or
    on the frame ``params.outline_frames`` names for the part."""
    names = [p.name for p in truth.doll.parts]
    for name, frame in params.outline_frames.items():
        if name not in names:
            raise NodeError(
                f"outline_frames: figure {params.figure!r} has no part {name!r} "
                f"(parts: {', '.join(names)})"
            )
        if not 0 <= frame < params.frames:
            raise NodeError(
                f"outline_frames: part {name!r} on frame {frame}, the clip has frames "
                f"0..{params.frames - 1}"
            )
    parts = {}
    for i, name in enumerate(names):
        rng = np.random.default_rng([params.seed, 500 + i])
        frame = params.outline_frames.get(name, 0)
        outline = loose_outline(truth.world_polygons[name][frame], rng)
        outline[:, 0] = np.clip(outline[:, 0], 0, params.width - 1)
        outline[:, 1] = np.clip(outline[:, 1], 0, params.height - 1)
        parts[name] = outline
    return Contours(
        parts=parts,
        frame=0,
        size=(params.width, params.height),
        part_frames={n: int(k) for n, k in params.outline_frames.items() if k},
    )


# --- writing the clip ------------------------------------------------------------------------
def _content_hash(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    files = sorted(path.iterdir()) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode() if path.is_dir() else b"")
        h.update(f.read_bytes())
    return h.hexdigest()


class LosslessWriter:
    """FFV1 (bgr0) Matroska writer: decoded frames equal the written BGR frames bit for bit."""

    def __init__(self, path: Path, fps: float, width: int, height: int) -> None:
        from fractions import Fraction

        import av

        self.width, self.height = width, height
        self._container = av.open(str(path), "w", format="matroska")
        self._stream = self._container.add_stream(
            "ffv1", rate=Fraction(fps).limit_denominator(1001)
        )
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = "bgr0"
        self._stream.thread_count = 1

    def write(self, frame: np.ndarray) -> None:
        import av

        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="bgr24")
        for packet in self._stream.encode(vf.reformat(format="bgr0")):
            self._container.mux(packet)

    def __enter__(self) -> LosslessWriter:
        return self

    def __exit__(self, *exc) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()


def synthesize(
    params: SynthParams, out_dir: Path, progress=None
) -> tuple[Video, Contours, GroundTruth]:
    """Render the clip into ``out_dir`` (clip.mp4 for h264, lossless FFV1 clip.mkv for none)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = figure_truth(params)
    contours = rough_outlines(params, truth)
    n = len(truth.pose)
    if params.compression == "h264":
        from nodes.video import VideoWriter

        path = out_dir / "clip.mp4"
        with VideoWriter(path, params.fps, params.width, params.height, crf=params.crf) as writer:
            for i, frame in enumerate(render_frames(params, truth)):
                writer.write(frame)
                if progress:
                    progress(i + 1, n, "rendering")
    else:
        path = out_dir / "clip.mkv"
        with LosslessWriter(path, params.fps, params.width, params.height) as writer:
            for i, frame in enumerate(render_frames(params, truth)):
                writer.write(frame)
                if progress:
                    progress(i + 1, n, "rendering")
    video = Video(
        path=path,
        fps=params.fps,
        width=params.width,
        height=params.height,
        frame_count=n,
        start=0,
        content_hash=_content_hash(path),
        owned=True,
    )
    return video, contours, truth


@node(
    "synth.figure",
    version=4,
    params=SynthParams,
    inputs={},
    outputs={
        "video": "Video",
        "contours": "Contours",
        "truth": "GroundTruth",
        "doll": "Doll",
        "pose": "PoseTrajectory",
    },
)
def run_synth_figure(ctx, params: SynthParams) -> dict:
    """Render a textured articulated figure with exact truth (demo input and test fixture)."""
    try:
        video, contours, truth = synthesize(params, Path(ctx.workdir), progress=ctx.progress)
    except ValueError as exc:
        raise NodeError(f"synth.figure ({params.figure}): {exc}") from None
    return {
        "video": video,
        "contours": contours,
        "truth": truth,
        "doll": truth.doll,
        "pose": truth.pose,
    }
