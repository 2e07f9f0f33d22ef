"""A part turned about a joint that a neighbour carries, and what the image says of each angle.

Pure functions on numpy arrays shared by track.hinged's single hinges (nodes/hinge.py) and its
chains (nodes/hinge_chain.py). Coordinates: image px of the tracks' first frame (x right, y down);
angles are world angles since the first frame (rad).
"""

from __future__ import annotations

import numpy as np

from nodes.pivots import apply_transforms


def hinge_transforms(
    joint: np.ndarray, A_parent: np.ndarray, angles: np.ndarray, scale: np.ndarray
) -> np.ndarray:
    """(T, 2, 3) similarities: rotate by angles[t] (and scale) about ``joint``, carried to where
    the parent holds the joint at t."""
    c = apply_transforms(A_parent, joint)[:, 0]
    ca, sa = np.cos(angles) * scale, np.sin(angles) * scale
    L = np.stack([np.stack([ca, -sa], -1), np.stack([sa, ca], -1)], 1)
    t = c - np.einsum("tij,j->ti", L, joint)
    return np.concatenate([L, t[:, :, None]], 2)


def transform_scales(A: np.ndarray) -> np.ndarray:
    """(T,) uniform scale of (T, 2, 3) similarities."""
    return np.sqrt(np.abs(np.linalg.det(A[:, :, :2])))


def angle_costs(
    grey: np.ndarray,
    hidden: np.ndarray,
    points: np.ndarray,
    values: np.ndarray,
    joint_t: np.ndarray,
    scale: float,
    grid: np.ndarray,
    truncate: float,
    hidden_cost: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean cost (A,), visible fraction (A,) and mean cost of the visible points (A,; NaN where
    none shows) of the reference points rotated by each grid angle
    about the joint (frame-0 px ``joint``... carried to ``joint_t`` at this frame). With
    ``joint_t`` (U, 2), one joint per row: each output is (U, A), row u that of joint u (one call
    instead of U: the same numbers).

    ``points`` are relative to the frame-0 joint. A point is hidden where ``hidden`` (bool image)
    is set, or off the frame.
    """
    import cv2

    h, w = grey.shape
    joints = np.asarray(joint_t, float).reshape(-1, 1, 1, 2)
    ca, sa = np.cos(grid) * scale, np.sin(grid) * scale
    x = joints[..., 0] + ca[:, None] * points[None, :, 0] - sa[:, None] * points[None, :, 1]
    y = joints[..., 1] + sa[:, None] * points[None, :, 0] + ca[:, None] * points[None, :, 1]
    x, y = x.reshape(-1, len(points)), y.reshape(-1, len(points))
    inside = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    xi = np.clip(np.round(x).astype(np.int32), 0, w - 1)
    yi = np.clip(np.round(y).astype(np.int32), 0, h - 1)
    shown = inside & ~hidden[yi, xi]
    sampled = cv2.remap(
        grey,
        x.astype(np.float32),
        y.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    diff = np.minimum(np.abs(sampled - values[None, :].astype(np.float32)), truncate)
    n = points.shape[0]
    seen = shown.sum(1)
    visible_sum = np.where(shown, diff, 0.0).sum(1)
    total = visible_sum + hidden_cost * (n - seen)
    shape = (len(grid),) if np.ndim(joint_t) == 1 else (len(joints), len(grid))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / n, shown.mean(1), visible_sum / seen
    return tuple(v.reshape(shape) for v in out)
