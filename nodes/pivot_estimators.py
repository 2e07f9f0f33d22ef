"""The two joint estimators of pivot.detect (docs/pivots.md): the paper's per-instant SVD fixed
point (eq. 9-10), for one role, and the global least-squares joint over every frame. Pure
functions on (T, 2, 3) transform stacks; first-frame image px."""

from __future__ import annotations

import numpy as np

from nodes.transforms import (
    apply_transforms,
    compose_transforms,
    invert_transforms,
)


def fixed_points_svd(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per instant, the fixed point f of the motion x -> y (eq. 9-10), Hartley-normalised.

    x, y: (T, N, 2) the same points at t and t + dt, in the held-still part's first-frame frame.
    Returns f (T, 2) px, R (T, 2, 2) (the paper's sign convention undone: y = R x + u), ok (T,) bool
    (False where the solution is degenerate: no seventh component or I - R singular).
    """
    both = np.concatenate([x, y], axis=1)
    m = both.mean(1)  # (T, 2)
    scale = np.sqrt(2) / np.maximum(np.linalg.norm(both - m[:, None], axis=-1).mean(1), 1e-9)
    xn = (x - m[:, None]) * scale[:, None, None]
    yn = (y - m[:, None]) * scale[:, None, None]
    T, N, _ = x.shape
    M = np.zeros((T, 2 * N, 7))
    M[:, 0::2, 0] = xn[..., 0]
    M[:, 0::2, 1] = -xn[..., 1]
    M[:, 0::2, 4] = 1.0
    M[:, 0::2, 6] = -yn[..., 0]
    M[:, 1::2, 2] = xn[..., 0]
    M[:, 1::2, 3] = -xn[..., 1]
    M[:, 1::2, 5] = 1.0
    M[:, 1::2, 6] = -yn[..., 1]
    # the right-singular vector of M's smallest singular value = the eigenvector of M^T M's smallest
    # eigenvalue (7x7 per instant: far cheaper than the SVD of M; conditioned by the normalisation)
    _, vecs = np.linalg.eigh(M.transpose(0, 2, 1) @ M)
    v = vecs[:, :, 0]
    ok = np.abs(v[:, 6]) > 1e-12
    v = v / np.where(ok, v[:, 6], 1.0)[:, None]
    R = np.stack([np.stack([v[:, 0], -v[:, 1]], -1), np.stack([v[:, 2], -v[:, 3]], -1)], -2)
    u = v[:, 4:6]
    I_R = np.eye(2) - R
    det = np.linalg.det(I_R)
    ok &= np.abs(det) > 1e-12
    I_R[~ok] = np.eye(2)
    fn = np.linalg.solve(I_R, u[..., None])[..., 0]
    f = m + fn / scale[:, None]
    return f, R, ok


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    cw = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cw, cw[-1] / 2)])


def pivot_svd_role(
    A_fixed: np.ndarray,
    A_moving: np.ndarray,
    moving_points: np.ndarray,
    valid: np.ndarray,
    dt: int,
    min_rotation: float,
) -> dict:
    """The paper's estimate with one part held still.

    A_fixed, A_moving: (T, 2, 3); moving_points (N, 2) first-frame px of the moving part; valid (T,)
    frames where both are tracked; min_rotation in rad. Returns {"pivot" (2,) or None (first-frame
    px,
    the fixed part's frame), "instants" (t used), "estimates" (n, 2), "spread_px", "max_step_rad"}.
    """
    T = A_fixed.shape[0]
    rel = compose_transforms(invert_transforms(A_fixed), A_moving)
    t0 = np.arange(max(T - dt, 0))
    t1 = t0 + dt
    keep = valid[t0] & valid[t1]
    t0, t1 = t0[keep], t1[keep]
    step = compose_transforms(rel[t1], invert_transforms(rel[t0])) if len(t0) else rel[:0]
    rot = np.abs(np.arctan2(step[:, 1, 0], step[:, 0, 0]))
    max_step = float(rot.max()) if len(rot) else 0.0
    big = rot >= min_rotation
    t0, t1, rot = t0[big], t1[big], rot[big]
    out = {
        "pivot": None,
        "instants": t0,
        "estimates": np.zeros((0, 2)),
        "spread_px": np.inf,
        "max_step_rad": max_step,
    }
    if len(t0) == 0:
        return out
    x = apply_transforms(rel[t0], moving_points)
    y = apply_transforms(rel[t1], moving_points)
    f, _, ok = fixed_points_svd(x, y)
    f, rot, t0 = f[ok], rot[ok], t0[ok]
    if len(f) == 0:
        return out
    w = rot**2  # the fixed point's error scales as noise / rotation
    pivot = np.array([weighted_median(f[:, 0], w), weighted_median(f[:, 1], w)])
    out.update(
        pivot=pivot,
        instants=t0,
        estimates=f,
        spread_px=float(np.median(np.linalg.norm(f - pivot, axis=1))),
    )
    return out


def pivot_global(
    A_a: np.ndarray, A_b: np.ndarray, valid: np.ndarray, huber_px: float = 2.0, iterations: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """First-frame points (f_a, f_b) minimising sum_t rho(|A_a(t) f_a - A_b(t) f_b|), Huber rho.

    f_a is the joint as part a carries it, f_b as part b does (equal for a perfect joint). Rank
    deficient without relative rotation: the caller checks the rotation first. After the Huber
    passes, frames whose separation exceeds max(3 x the median, 2 x huber_px) get no weight and the
    fit is redone (twice): a mistracked frame (a foot flipped by 140 deg that the tracker did not
    flag) has high leverage, and Huber weights alone do not remove it.
    """
    La, ta = A_a[valid, :, :2], A_a[valid, :, 2]
    Lb, tb = A_b[valid, :, :2], A_b[valid, :, 2]
    n = len(La)
    M = np.concatenate([La, -Lb], axis=2).reshape(2 * n, 4)
    rhs = (tb - ta).reshape(2 * n)
    w = np.ones(n)
    sol = np.zeros(4)

    def solve(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sw = np.repeat(np.sqrt(w), 2)
        sol = np.linalg.lstsq(M * sw[:, None], rhs * sw, rcond=None)[0]
        return sol, np.linalg.norm((M @ sol - rhs).reshape(n, 2), axis=1)

    for _ in range(iterations):
        sol, r = solve(w)
        w = np.where(r <= huber_px, 1.0, huber_px / np.maximum(r, 1e-12))
    for _ in range(2):
        keep = r <= max(3 * float(np.median(r)), 2 * huber_px)
        if keep.all() or keep.sum() < max(3, n // 2):
            break
        sol, r = solve(np.where(keep, w, 0.0))
        w = np.where(r <= huber_px, 1.0, huber_px / np.maximum(r, 1e-12))
    return sol[:2], sol[2:]
