"""The smooth angle path of a hinge over the clip: a Viterbi pass over the (T, A) cost table of a
circular angle grid, sub-step refinement, and the test for a distinct minimum. Angles in radians."""

from __future__ import annotations

import numpy as np

from nodes.hinge_types import HingeParams


def smooth_path(
    cost: np.ndarray, max_step: int, penalty: float, anchor: np.ndarray | None = None
) -> np.ndarray:
    """Indices (T,) into the circular angle grid minimising sum_t cost[t, a_t] + penalty |a_t -
    a_{t-1}| with |a_t - a_{t-1}| <= max_step (Viterbi). NaN cost rows carry no information."""
    T, A = cost.shape
    c = np.where(np.isfinite(cost), cost, 0.0)
    if anchor is not None:
        c = c + anchor
    steps = np.arange(-max_step, max_step + 1)
    source = (np.arange(A)[None, :] - steps[:, None]) % A  # options[k, a] come from a - steps[k]
    cost_of_step = penalty * np.abs(steps)[:, None]
    columns = np.arange(A)
    D = c[0].copy()
    back = np.zeros((T, A), np.int32)
    for t in range(1, T):
        options = D[source] + cost_of_step
        best = np.argmin(options, 0)
        back[t] = source[best, columns]
        D = options[best, columns] + c[t]
    path = np.zeros(T, np.int64)
    path[-1] = int(np.argmin(D))
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def refine_on_grid(cost: np.ndarray, path: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Sub-step angle (T,) at each path index by a parabola through the neighbouring costs."""
    T, A = cost.shape
    step = grid[1] - grid[0]
    out = grid[path].astype(np.float64)
    for t in range(T):
        i = path[t]
        c0, c1, c2 = cost[t, (i - 1) % A], cost[t, i], cost[t, (i + 1) % A]
        den = c0 - 2 * c1 + c2
        if np.isfinite(den) and den > 1e-9:
            out[t] += step * float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
    return out


def distinct_minimum(
    cost: np.ndarray, angles: np.ndarray, grid: np.ndarray, params: HingeParams
) -> np.ndarray:
    """(T,) bool: the cost at the chosen angle is at least ``contrast`` below the least cost at
    angles ``contrast_deg`` to 3 x ``contrast_deg`` away (a measured, not a flat, minimum)."""
    T, A = cost.shape
    step = grid[1] - grid[0]
    i = np.round((angles - grid[0]) / step).astype(int) % A
    near = int(round(np.radians(params.contrast_deg) / step))
    offsets = np.concatenate([np.arange(near, 3 * near + 1), -np.arange(near, 3 * near + 1)])
    around = cost[np.arange(T)[:, None], (i[:, None] + offsets[None, :]) % A]
    here = cost[np.arange(T), i]
    around = np.where(np.isfinite(around), around, np.inf).min(1)
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(around - here, nan=-1.0, posinf=-1.0) >= params.contrast
