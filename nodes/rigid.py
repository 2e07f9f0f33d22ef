"""Rigid and similarity fits between point sets, and 2x3 transform algebra (paper eq. 3-4).

Coordinates are image pixels (x right, y down). A transform is a 2x3 matrix ``A`` acting on
``[x, y, 1]``; a similarity is ``A = [s R | t]`` with R a rotation by theta (nodes/kinematics.py's
convention: theta > 0 turns clockwise on screen). Pure numpy; no OpenCV here.
"""

from __future__ import annotations

import numpy as np


def fit_similarity(
    src: np.ndarray,
    dst: np.ndarray,
    weights: np.ndarray | None = None,
    allow_scale: bool = True,
) -> np.ndarray:
    """Least-squares similarity (or rigid, ``allow_scale=False``) 2x3 mapping src (N, 2) to dst.

    Umeyama's closed form; with three points and no noise it is the exact R, u of eq. 4.
    Needs N >= 2 distinct points.
    """
    src = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    dst = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    mu_s = w @ src
    mu_d = w @ dst
    a = src - mu_s
    b = dst - mu_d
    # 2D: the optimal rotation angle is atan2 of the summed cross and dot products
    dot = float(w @ (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    cross = float(w @ (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    theta = np.arctan2(cross, dot)
    c, s_ = np.cos(theta), np.sin(theta)
    R = np.array([[c, -s_], [s_, c]])
    scale = 1.0
    if allow_scale:
        var = float(w @ (a**2).sum(1))
        scale = np.hypot(dot, cross) / var if var > 0 else 1.0
    A = np.empty((2, 3))
    A[:, :2] = scale * R
    A[:, 2] = mu_d - scale * R @ mu_s
    return A


def apply(A: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 2x3 transform to points (..., 2)."""
    points = np.asarray(points, dtype=np.float64)
    return points @ A[:, :2].T + A[:, 2]


def compose(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The 2x3 transform x -> A(B(x))."""
    out = np.empty((2, 3))
    out[:, :2] = A[:, :2] @ B[:, :2]
    out[:, 2] = A[:, :2] @ B[:, 2] + A[:, 2]
    return out


def invert(A: np.ndarray) -> np.ndarray:
    """Inverse of an invertible 2x3 transform."""
    L = np.linalg.inv(A[:, :2])
    out = np.empty((2, 3))
    out[:, :2] = L
    out[:, 2] = -L @ A[:, 2]
    return out


def similarity_params(A: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(x, y, theta, log_scale): where A puts ``centre``, its rotation (rad) and log scale."""
    a, b = A[0, 0], A[1, 0]
    x, y = apply(A, np.asarray(centre, dtype=np.float64))
    return np.array([x, y, np.arctan2(b, a), np.log(np.hypot(a, b))])


def similarity_from_params(params: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Inverse of :func:`similarity_params`: the similarity putting ``centre`` at (x, y)."""
    x, y, theta, log_scale = params
    s = np.exp(log_scale)
    c, sn = np.cos(theta), np.sin(theta)
    A = np.empty((2, 3))
    A[:, :2] = s * np.array([[c, -sn], [sn, c]])
    A[:, 2] = np.array([x, y]) - A[:, :2] @ np.asarray(centre, dtype=np.float64)
    return A


def rotation_angle(A: np.ndarray) -> float:
    """Rotation (rad) of the linear part of a 2x3 similarity."""
    return float(np.arctan2(A[1, 0], A[0, 0]))


_SAMPLES: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def _sample_table(seed: int, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Fixed uniform [0, 1) draws per (seed, iterations): deterministic, no generator per call."""
    key = (seed, iterations)
    if key not in _SAMPLES:
        rng = np.random.default_rng(seed)
        _SAMPLES[key] = (rng.random(iterations), rng.random(iterations))
    return _SAMPLES[key]


def ransac_similarity(
    src: np.ndarray,
    dst: np.ndarray,
    threshold_px: float,
    allow_scale: bool = True,
    iterations: int = 128,
    seed: int = 0,
) -> tuple[np.ndarray | None, np.ndarray]:
    """RANSAC over 2-point samples (vectorised), then a least-squares refit on the inliers.

    Returns (A or None, inlier mask (N,) bool). Deterministic for a given seed.
    """
    src = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    dst = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    n = len(src)
    if n < 2:
        return None, np.zeros(n, dtype=bool)
    u1, u2 = _sample_table(seed, iterations)
    i = (u1 * n).astype(np.int64)
    j = (i + 1 + (u2 * (n - 1)).astype(np.int64)) % n
    ds, dd = src[j] - src[i], dst[j] - dst[i]
    # complex-number form of a 2-point similarity: z' = m z + k with m = dd / ds
    zs = ds[:, 0] + 1j * ds[:, 1]
    ok = np.abs(zs) > 1.0
    if not ok.any():
        return None, np.zeros(n, dtype=bool)
    m = (dd[:, 0] + 1j * dd[:, 1])[ok] / zs[ok]
    if not allow_scale:
        m = m / np.abs(m)
    ps = src[:, 0] + 1j * src[:, 1]
    pd = dst[:, 0] + 1j * dst[:, 1]
    k = pd[i[ok]] - m * ps[i[ok]]
    if not allow_scale:  # centre the rigid model on the pair's midpoint, not its first point
        k = (pd[i[ok]] + pd[j[ok]]) / 2 - m * (ps[i[ok]] + ps[j[ok]]) / 2
    resid2 = np.abs(m[:, None] * ps[None, :] + k[:, None] - pd[None, :]) ** 2
    counts = (resid2 < threshold_px**2).sum(1)
    best = resid2[int(np.argmax(counts))] < threshold_px**2
    if best.sum() < 2:
        return None, best
    A = fit_similarity(src[best], dst[best], allow_scale=allow_scale)
    for _ in range(1):  # re-select inliers with the refit model
        inl = np.sum((apply(A, src) - dst) ** 2, axis=1) < threshold_px**2
        if inl.sum() < 2:
            break
        best = inl
        A = fit_similarity(src[best], dst[best], allow_scale=allow_scale)
    return A, best
