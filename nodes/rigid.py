"""Rigid and similarity fits between point sets, and 2x3 transform algebra (paper eq. 3-4).

Coordinates are image pixels (x right, y down). A transform is a 2x3 matrix ``A`` acting on
``[x, y, 1]``; a similarity is ``A = [s R | t]`` with R a rotation by theta (nodes/kinematics.py's
convention: theta > 0 turns clockwise on screen). Pure numpy; no OpenCV here.
"""

from __future__ import annotations

import math

import numpy as np


def fit_similarity(
    src: np.ndarray,
    dst: np.ndarray,
    allow_scale: bool = True,
) -> np.ndarray:
    """Least-squares similarity (or rigid, ``allow_scale=False``) 2x3 mapping src (N, 2) to dst.

    Umeyama's closed form; with three points and no noise it is the exact R, u of eq. 4.
    Needs N >= 2 distinct points.
    """
    src = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    dst = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    # the operations (weights 1/N, their dot products, numpy's hypot) are kept as they were so
    # the fit is the same to the last bit: the tracker's discrete choices (RANSAC inliers, depth
    # votes) amplify a 1e-13 change into a different track
    w = np.full(len(src), 1.0 / len(src))
    mu_s = w @ src
    mu_d = w @ dst
    a = src - mu_s
    b = dst - mu_d
    a0, a1, b0, b1 = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    # 2D: the optimal rotation angle is atan2 of the summed cross and dot products
    dot = float(w @ (a0 * b0 + a1 * b1))
    cross = float(w @ (a0 * b1 - a1 * b0))
    theta = math.atan2(cross, dot)
    c, s_ = math.cos(theta), math.sin(theta)
    scale = 1.0
    if allow_scale:
        var = float(w @ (a0 * a0 + a1 * a1))
        scale = float(np.hypot(dot, cross)) / var if var > 0 else 1.0
    A = np.empty((2, 3))
    A[0, 0] = A[1, 1] = scale * c
    A[0, 1], A[1, 0] = scale * -s_, scale * s_
    A[:, 2] = mu_d - A[:, :2] @ mu_s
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


_PAIRS: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}


def _sample_pairs(seed: int, iterations: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Fixed index pairs (i, j), i != j, of ``iterations`` 2-point samples from n points: drawn
    from uniform [0, 1) numbers fixed per (seed, iterations), so deterministic and no generator
    per call; kept per n (the tracker asks for a few hundred different n at most)."""
    key = (seed, iterations, n)
    if key not in _PAIRS:
        rng = np.random.default_rng(seed)
        u1, u2 = rng.random(iterations), rng.random(iterations)
        i = (u1 * n).astype(np.int64)
        _PAIRS[key] = i, (i + 1 + (u2 * (n - 1)).astype(np.int64)) % n
    return _PAIRS[key]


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
    src = np.ascontiguousarray(src, dtype=np.float64).reshape(-1, 2)
    dst = np.ascontiguousarray(dst, dtype=np.float64).reshape(-1, 2)
    n = len(src)
    if n < 2:
        return None, np.zeros(n, dtype=bool)
    i, j = _sample_pairs(seed, iterations, n)
    # complex-number form of a 2-point similarity: z' = m z + k with m = dd / ds; the (N, 2)
    # float rows viewed as N complex numbers x + iy (no copy)
    ps, pd = src.view(np.complex128)[:, 0], dst.view(np.complex128)[:, 0]
    zs = ps[j] - ps[i]
    ok = np.abs(zs) > 1.0
    if not ok.all():
        if not ok.any():
            return None, np.zeros(n, dtype=bool)
        i, j, zs = i[ok], j[ok], zs[ok]
    m = (pd[j] - pd[i]) / zs
    if not allow_scale:
        m = m / np.abs(m)
        # centre the rigid model on the pair's midpoint, not its first point
        k = (pd[i] + pd[j]) / 2 - m * (ps[i] + ps[j]) / 2
    else:
        k = pd[i] - m * ps[i]
    fits = m[:, None] * ps[None, :]
    fits += k[:, None]
    fits -= pd[None, :]
    within = np.abs(fits) < threshold_px
    best = within[int(np.argmax(np.add.reduce(within, 1)))]
    if np.count_nonzero(best) < 2:
        return None, best
    A = fit_similarity(src[best], dst[best], allow_scale=allow_scale)
    # re-select the inliers with the refit model; refit where they changed
    inl = np.abs(ps * complex(A[0, 0], A[1, 0]) + complex(A[0, 2], A[1, 2]) - pd) < threshold_px
    if np.count_nonzero(inl) >= 2 and not np.array_equal(inl, best):
        best = inl
        A = fit_similarity(src[best], dst[best], allow_scale=allow_scale)
    return A, best
