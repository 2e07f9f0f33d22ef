"""Deformation cues: squash/stretch along the motion and drag bending against angular acceleration.

Output is a ``Deformation`` (nodes/types.py): per part and frame, in the part's *local* frame
(origin at its pivot; the root's at c; see nodes/kinematics.py), px and radians, derivatives per
second.

The mapping of a local point p at frame t (``deform_points``; the compositor reads it the same way):
  1. bend:   s = p . axis;  p <- p + bend[t] * (s / length)^2 * normal  (the contract in
             nodes/types.py), normal = (-axis_y, axis_x): the direction a positive
             (clockwise-on-screen) rotation moves points at s > 0. The pivot does not move, the
             tip (s = length) moves by bend[t] px; s is unchanged, so it is exactly invertible.
  2. affine: p <- A[t] @ [p, 1], A (2, 3). Squash/stretch is A = [M | (I - M) o] with
             M = k d d^T + (1/k) n n^T (det M = 1: area preserved), d the local direction of the
             part's motion, n its normal, o the point it scales about (the part's local origin).

Bending: bend(t) = -max_bend * tanh(gain * alpha(t) * length / max_bend), alpha = the part's
*world* angular acceleration (Savitzky-Golay), so the part lags behind its rotation (the paper's
Fig. 5 beater) and |bend| < max_bend, smoothly. Stretch: log k(t) = log(max_stretch) *
tanh(gain * a_t(t) / log max_stretch), a_t = the part centroid's acceleration along its velocity
(> 0 speeding up: stretch; < 0 slowing down: squash), faded to k = 1 where the part hardly moves.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.kinematics import Doll, PoseTrajectory, world_transforms
from nodes.types import Deformation

# --- derivatives -----------------------------------------------------------------------------


def savgol_derivative(values: np.ndarray, fps: float, window: int, deriv: int) -> np.ndarray:
    """d^deriv/dt^deriv of values (T, ...) along axis 0 by Savitzky-Golay (cubic), per second."""
    from nodes.savgol import savgol_filter

    n = values.shape[0]
    window = min(window if window % 2 else window + 1, n if n % 2 else n - 1)
    order = min(3, window - 1)
    if window < 3 or deriv > order:
        return np.zeros_like(values, dtype=np.float64)
    return savgol_filter(values, window, order, deriv=deriv, delta=1.0 / fps)


def world_angles(doll: Doll, pose: PoseTrajectory) -> dict[str, np.ndarray]:
    """World orientation (T,) of every part, radians, unwrapped."""
    world = world_transforms(doll, pose.values, pose.columns)
    return {n: np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0])) for n, (R, _) in world.items()}


def part_axis(polygon: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit axis from the local origin towards the polygon's far end, length along it in px).

    The axis points at the polygon vertex farthest from the origin (the pivot), so a beater's axis
    runs from its pivot to its tip; length = the farthest projection of the polygon on it.
    """
    poly = np.asarray(polygon, float).reshape(-1, 2)
    far = poly[int(np.argmax(np.linalg.norm(poly, axis=1)))]
    # steadier than one vertex: the mean of the vertices on the far side
    side = poly[poly @ far > 0.5 * far @ far]
    direction = side.mean(axis=0) if len(side) else far
    norm = float(np.linalg.norm(direction))
    if norm < 1e-9:
        return np.array([0.0, 1.0]), 0.0
    axis = direction / norm
    return axis, float(max((poly @ axis).max(), 0.0))


# --- the two cues, pure --------------------------------------------------------------------


def drag_bend(
    alpha: np.ndarray, length: float, gain: float, max_bend: float, smoothing_frames: float = 0.0
) -> np.ndarray:
    """Tip displacement (T,) px against the angular acceleration alpha (T,) rad/s^2.

    bend = -max_bend * tanh(gain * alpha * length / max_bend): linear (gain s^2 x tangential
    acceleration at the tip) for small alpha, never beyond max_bend. Optional Gaussian smoothing
    (sigma in frames) before the clamp.
    """
    raw = -gain * np.asarray(alpha, float) * length
    raw = gaussian_smooth(raw, smoothing_frames)
    if max_bend <= 0:
        return np.zeros_like(raw)
    return max_bend * np.tanh(raw / max_bend)


def stretch_factor(
    velocity: np.ndarray,
    acceleration: np.ndarray,
    gain: float,
    max_stretch: float,
    min_speed: float,
    smoothing_frames: float = 0.0,
) -> np.ndarray:
    """Scale k (T,) along the motion: > 1 while speeding up, < 1 while slowing, in [1/max, max].

    velocity, acceleration: (T, 2) px/s and px/s^2; gain: log-stretch per (px/s^2) of tangential
    acceleration; the effect fades out below min_speed px/s (where the direction is undefined).
    """
    speed = np.linalg.norm(velocity, axis=1)
    direction = velocity / np.maximum(speed, 1e-12)[:, None]
    tangential = np.einsum("ti,ti->t", acceleration, direction)
    fade = np.clip(speed / max(min_speed, 1e-9), 0, 1) ** 2
    raw = gaussian_smooth(gain * tangential * fade, smoothing_frames)
    limit = np.log(max(max_stretch, 1.0))
    if limit <= 0:
        return np.ones_like(raw)
    return np.exp(limit * np.tanh(raw / limit))


def gaussian_smooth(signal: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a (T,) signal with sigma in samples (reflecting ends); 0 =
    unchanged."""
    if sigma <= 0 or len(signal) < 3:
        return np.asarray(signal, float)
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(np.asarray(signal, float), sigma, mode="nearest")


def stretch_affine(
    scale: np.ndarray, direction_local: np.ndarray, origin: np.ndarray
) -> np.ndarray:
    """(T, 2, 3) area-preserving scale by k along unit directions d (T, 2) about a local point o."""
    d = direction_local / np.maximum(np.linalg.norm(direction_local, axis=1), 1e-12)[:, None]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    k = np.asarray(scale, float)[:, None, None]
    M = k * np.einsum("ti,tj->tij", d, d) + (1 / k) * np.einsum("ti,tj->tij", n, n)
    shift = origin - np.einsum("tij,j->ti", M, origin)
    return np.concatenate([M, shift[:, :, None]], axis=2)


def deform_points(points: np.ndarray, part: dict, frame: int) -> np.ndarray:
    """A ``Deformation.parts`` entry applied at ``frame`` to local points (K, 2)."""
    pts = np.asarray(points, float).reshape(-1, 2)
    axis = np.asarray(part["axis"], float)
    normal = np.array([-axis[1], axis[0]])
    length = float(part["length"])
    bend = float(np.asarray(part["bend"])[frame])
    if length > 0 and bend != 0:
        s = pts @ axis
        pts = pts + (bend * (s / length) ** 2)[:, None] * normal
    A = np.asarray(part["affine"])[frame]
    return pts @ A[:, :2].T + A[:, 2]


# --- per doll ------------------------------------------------------------------------------


class DeformParams(BaseModel):
    bend_gain: float = Field(
        0.004,
        ge=0,
        le=1.0,
        description="tip bend per unit tangential acceleration at the tip (alpha x length)",
        json_schema_extra={"unit": "s^2"},
    )
    max_bend: float = Field(
        0.12,
        ge=0,
        le=1.0,
        description="largest tip bend, as a fraction of the part's length",
        json_schema_extra={"unit": "1"},
    )
    bend_parts: list[str] | None = Field(
        None,
        description="parts that bend (None = every part hinged at a pivot: non-root parts and a "
        "root hung from the world)",
        json_schema_extra={"unit": "part names"},
    )
    stretch_gain: float = Field(
        0.0002,
        ge=0,
        le=0.1,
        description="log-stretch per unit tangential acceleration of the part's centroid",
        json_schema_extra={"unit": "s^2/px"},
    )
    max_stretch: float = Field(
        1.2,
        ge=1.0,
        le=3.0,
        description="largest stretch k (squash is 1/k at most)",
        json_schema_extra={"unit": "1"},
    )
    min_speed: float = Field(
        40.0,
        ge=0,
        le=1e5,
        description="squash/stretch fades out below this centroid speed",
        json_schema_extra={"unit": "px/s"},
    )
    stretch_parts: list[str] | None = Field(
        None,
        description="parts that squash and stretch (None = parts that mostly translate: centroid "
        "speed at least `linear_ratio` x their own spin speed at their rim, median over frames; "
        "a hinged part only if its pivot lies within its own extent)",
        json_schema_extra={"unit": "part names"},
    )
    linear_ratio: float = Field(
        2.5,
        ge=0,
        le=100,
        description="how translational a part must be to squash/stretch (auto)",
        json_schema_extra={"unit": "1"},
    )
    derivative_window: int = Field(
        9,
        ge=3,
        le=201,
        description="Savitzky-Golay window of the derivatives",
        json_schema_extra={"unit": "frames"},
    )
    smoothing: float = Field(
        1.5,
        ge=0,
        le=50,
        description="Gaussian smoothing of bend and stretch over time (sigma)",
        json_schema_extra={"unit": "frames"},
    )


def _check_names(doll: Doll, names: list[str] | None, param: str) -> None:
    if names is None:
        return
    unknown = [n for n in names if n not in doll.names]
    if unknown:
        raise NodeError(f"parameter {param}: parts {unknown} are not in the doll ({doll.names})")


def deformation(doll: Doll, pose: PoseTrajectory, params: DeformParams) -> Deformation:
    """Drag bending and squash/stretch for every part of ``doll`` over ``pose``."""
    _check_names(doll, params.bend_parts, "bend_parts")
    _check_names(doll, params.stretch_parts, "stretch_parts")
    fps, T = float(pose.fps), len(pose)
    world = world_transforms(doll, pose.values, pose.columns)
    angles = world_angles(doll, pose)
    window = params.derivative_window
    out: dict[str, dict] = {}
    report: dict[str, dict] = {}
    for part in doll.parts:
        R, t = world[part.name]
        axis, length = part_axis(part.polygon)
        hinged = part.parent is not None or part.pivot is not None
        bends = hinged if params.bend_parts is None else part.name in params.bend_parts
        alpha = savgol_derivative(angles[part.name], fps, window, 2)
        if bends and length > 0:
            bend = drag_bend(
                alpha, length, params.bend_gain, params.max_bend * length, params.smoothing
            )
        else:
            bend = np.zeros(T)

        centroid_local = part.polygon.mean(axis=0)
        centroid = np.einsum("tij,j->ti", R, centroid_local) + t
        velocity = savgol_derivative(centroid, fps, window, 1)
        acceleration = savgol_derivative(centroid, fps, window, 2)
        omega = savgol_derivative(angles[part.name], fps, window, 1)
        rim = float(np.linalg.norm(part.polygon - centroid_local, axis=1).max())
        speed = np.linalg.norm(velocity, axis=1)
        moving = speed > params.min_speed
        ratio = (
            float(np.median(speed[moving] / np.maximum(np.abs(omega[moving]) * rim, 1e-9)))
            if moving.any()
            else 0.0
        )
        if params.stretch_parts is None:
            # a hinged part scales about its pivot; one hung far from its body (a pendulum from
            # the ceiling) would shrink towards that pivot, so only parts whose pivot is on them
            pivot_on_part = not hinged or float(np.linalg.norm(centroid_local)) <= rim
            stretches = moving.any() and ratio >= params.linear_ratio and pivot_on_part
        else:
            stretches = part.name in params.stretch_parts
        if stretches:
            k = stretch_factor(
                velocity,
                acceleration,
                params.stretch_gain,
                params.max_stretch,
                params.min_speed,
                params.smoothing,
            )
            # the direction of motion in the part's local frame: R^T v
            direction = np.einsum("tji,tj->ti", R, velocity)
            still = np.linalg.norm(direction, axis=1) < 1e-9
            direction[still] = [1.0, 0.0]
            affine = stretch_affine(k, direction, np.zeros(2))
        else:
            k = np.ones(T)
            affine = np.tile(np.array([[1.0, 0, 0], [0, 1.0, 0]]), (T, 1, 1))
        out[part.name] = {"axis": axis, "length": length, "bend": bend, "affine": affine}
        report[part.name] = {
            "bends": bool(bends),
            "stretches": bool(stretches),
            "translation_ratio": round(ratio, 3),
            "max_abs_bend_px": round(float(np.abs(bend).max()), 3),
            "stretch_range": [round(float(k.min()), 4), round(float(k.max()), 4)],
        }
    return Deformation(
        out, meta={"cue": "deform", "parts": report, "start_frame": int(pose.start_frame)}
    )


def deformation_summary(info: dict) -> str:
    """One line on what ``deformation`` did to a part, from its report entry."""
    bend = f"bends up to {info['max_abs_bend_px']:.1f} px" if info["bends"] else "no bending"
    low, high = info["stretch_range"]
    stretch = f"stretches x{low:.2f}-{high:.2f}" if info["stretches"] else "no stretch"
    return (
        f"{bend}, {stretch} (centroid speed {info['translation_ratio']:.2f} x its spin speed "
        "at its rim)"
    )


@node(
    "cue.deform",
    version=1,
    params=DeformParams,
    inputs={"doll": "Doll", "pose": "PoseTrajectory"},
    outputs={"deformation": "Deformation"},
)
def run_deform(ctx, params: DeformParams, doll: Doll, pose: PoseTrajectory) -> dict:
    """Squash/stretch along the motion and drag bending against angular acceleration, per part."""
    missing = [c for c in doll.pose_columns() if c not in pose.columns]
    if missing:
        raise NodeError(f"pose has no columns {missing} for the doll's parts {doll.names}")
    if len(pose) < 3:
        raise NodeError(f"pose has {len(pose)} frame(s): deformation needs at least 3")
    result = deformation(doll, pose, params)
    for name, info in result.meta["parts"].items():
        ctx.log(f"deform {name!r}: {deformation_summary(info)}")
    return {"deformation": result}
