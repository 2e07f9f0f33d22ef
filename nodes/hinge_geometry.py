"""A part turned about a joint that a neighbour carries, and what the image says of each angle.

Pure functions on numpy arrays shared by track.hinged's single hinges (nodes/hinge.py) and its
chains (nodes/hinge_chain.py). Coordinates: image px of the tracks' first frame (x right, y down);
angles are world angles since the first frame (rad).
"""

from __future__ import annotations

import threading

import numpy as np

from nodes.transforms import apply_transforms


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
    # float32 throughout and a block of joints at a time: the (joints x angles, points) arrays
    # are most of track.hinged's time, and remap samples at 1/32 px anyway
    joints = np.asarray(joint_t, float).reshape(-1, 2).astype(np.float32)
    ca, sa = np.cos(grid) * scale, np.sin(grid) * scale
    px, py = points[:, 0], points[:, 1]
    rx = (ca[:, None] * px - sa[:, None] * py).astype(np.float32)
    ry = (sa[:, None] * px + ca[:, None] * py).astype(np.float32)
    covered = np.asarray(hidden, np.uint8)
    values32 = values.astype(np.float32)
    n = len(points)
    seen = np.empty((len(joints), len(grid)), np.int64)
    visible_sum = np.empty((len(joints), len(grid)), np.float32)
    # at least one joint a block; fewer than 32767 rows (OpenCV's remap takes no more)
    block = max(1, min(BLOCK_POINTS // max(1, len(grid) * n), (2**15 - 1) // len(grid)))
    for i in range(0, len(joints), block):
        rows = slice(i, i + block)
        shown, diffs = _visible_sums(grey, covered, joints[rows], rx, ry, values32, truncate)
        seen[rows], visible_sum[rows] = (v.reshape(-1, len(grid)) for v in (shown, diffs))
    total = visible_sum + hidden_cost * (n - seen)
    shape = (len(grid),) if np.ndim(joint_t) == 1 else (len(joint_t), len(grid))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / n, seen / n, visible_sum / seen
    return tuple(v.reshape(shape) for v in out)


BLOCK_POINTS = 1 << 17  # sample points in a block of angle_costs' joints (cache-sized arrays)
_scratch = threading.local()


def _buffers(rows: int, cols: int) -> tuple[np.ndarray, ...]:
    """This thread's work arrays (rows, cols): x, y, grey float32; on-frame, shown bool; nearest
    cover uint8. Kept between calls: allocating and freeing arrays this size on every call, on
    2 threads, cost as much kernel time (page faults) as the work itself (bvh walker)."""
    size = rows * cols
    held = getattr(_scratch, "arrays", None)
    if held is None or held[0].size < size:
        held = tuple(
            np.empty(max(size, BLOCK_POINTS), dtype)
            for dtype in (np.float32, np.float32, np.float32, bool, bool, np.uint8)
        )
        _scratch.arrays = held
    return tuple(a[:size].reshape(rows, cols) for a in held)


def _visible_sums(
    grey: np.ndarray,
    covered: np.ndarray,
    joints: np.ndarray,
    rx: np.ndarray,
    ry: np.ndarray,
    values: np.ndarray,
    truncate: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per joint (J, 2) and angle: how many of the sample points at joint + (rx, ry) (A, K)
    show (on the frame, the nearest pixel of ``covered`` (uint8) 0), and the sum of their
    truncated absolute grey differences from ``values`` (K,); each (J * A,)."""
    import cv2

    h, w = grey.shape
    A, K = rx.shape
    x, y, diff, on_frame, shown, cover = _buffers(len(joints) * A, K)
    np.add(joints[:, 0, None, None], rx, out=x.reshape(-1, A, K))
    np.add(joints[:, 1, None, None], ry, out=y.reshape(-1, A, K))
    np.greater_equal(x, 0, out=on_frame)
    on_frame &= np.less_equal(x, w - 1, out=shown)
    on_frame &= np.greater_equal(y, 0, out=shown)
    on_frame &= np.less_equal(y, h - 1, out=shown)
    cv2.remap(
        covered, x, y, cv2.INTER_NEAREST, dst=cover, borderMode=cv2.BORDER_CONSTANT, borderValue=1
    )
    np.equal(cover, 0, out=shown)
    shown &= on_frame
    cv2.remap(grey, x, y, cv2.INTER_LINEAR, dst=diff, borderMode=cv2.BORDER_REPLICATE)
    np.subtract(diff, values, out=diff)
    np.abs(diff, out=diff)
    np.minimum(diff, np.float32(truncate), out=diff)
    np.multiply(diff, shown, out=diff)
    return shown.sum(1), diff.sum(1)
