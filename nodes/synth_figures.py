"""synth.figure's procedural figures in their 640x480 design space: each a list of ``Part`` (rigid
polygons, pivots, depth ranks) and a pose trajectory p(t) (image px, x right, y down, radians),
foot contact and meta; the walker and the stairs from a gait. Pure functions on numpy arrays."""

from __future__ import annotations

import math

import numpy as np

from nodes.geometry import polygon_centroid
from nodes.kinematics import (
    Part,
    rotation,
)

DESIGN_W, DESIGN_H = 640.0, 480.0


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
    c = polygon_centroid(polygon)
    return Part(name, None, polygon - c, None, depth), c


def _world_angle_down(v: np.ndarray) -> np.ndarray:
    """World angle theta rotating local +y (hanging down) onto vector v (..., 2)."""
    return np.arctan2(-v[..., 0], v[..., 1])


def _smooth_triangle(phase: np.ndarray, sharpness: float = 0.97) -> np.ndarray:
    """A triangle-ish wave in [-1, 1] with sharp (slightly rounded) turn-arounds."""
    return np.arcsin(sharpness * np.sin(phase)) / np.arcsin(sharpness)


# --- figures in design space: (doll, values (T, D), contact, meta) -----------------------------
def metronome_figure(t: np.ndarray, amp: float, speed: float) -> tuple:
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


def pendulum_figure(t: np.ndarray, amp: float, speed: float) -> tuple:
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


def contraption_figure(t: np.ndarray, amp: float, speed: float) -> tuple:
    body_poly = np.array(
        [[-80, -45], [-20, -45], [-10, -55], [30, -55], [40, -45], [80, -45], [80, 45], [-80, 45]],
        float,
    )
    body = Part("body", None, body_poly - polygon_centroid(body_poly), None, depth=2)
    c0 = polygon_centroid(body_poly)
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


def lamp_figure(t: np.ndarray, amp: float, speed: float) -> tuple:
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


def walker_figure(t: np.ndarray, amp: float, speed: float, duration: float) -> tuple:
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


def stairs_figure(t: np.ndarray, amp: float, speed: float, duration: float) -> tuple:
    s, geo = _stairs_layout(duration, speed)
    d, r, x0, top = geo["tread_depth"], geo["rise"], geo["x0"], geo["top_y"]
    ah = 13.0 * s

    def landing_y(j: float) -> float:
        return top + r * (j + 1) - ah

    # landing j is on tread j + 1 (tread 0 is the top landing), ankle a little behind its middle
    meta = {"stairs": geo, "floor_y": top, "far_parts": ["thigh_far", "shin_far", "foot_far"]}
    x_start = x0 + d * (1 + 0.4) - d * 0.62
    return _gait(t, s, amp, speed, d, x_start, landing_y, meta, vary_height=True)
