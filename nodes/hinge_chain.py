"""Two links hung in a chain: a part too hidden to match (a far upper arm behind the torso) between
a known part (the torso) and a part that shows (the far forearm).

The hidden link has one unknown per frame, its angle, and so has the visible one; the visible
one's pixels pin both, since where it hangs (the elbow) depends on the hidden link's angle. Pure
functions on numpy arrays; coordinates are image px of the tracks' first frame (x right, y down),
angles are world angles since the first frame (rad), as in nodes/hinge.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nodes.hinge_geometry import angle_costs, hinge_transforms, transform_scales
from nodes.parallel import each_frame


def two_link_costs(
    grey: np.ndarray,
    hidden: np.ndarray,
    points: np.ndarray,
    values: np.ndarray,
    shoulder_t: np.ndarray,
    arm: np.ndarray,
    scale: float,
    grid_u: np.ndarray,
    grid_f: np.ndarray,
    truncate: float,
    hidden_cost: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean cost, visible fraction and mean cost of the visible points, each (U, F), of the
    visible link's reference points with the hidden link at angle grid_u[i] and the visible one
    at grid_f[j].

    ``points``: (K, 2) the visible link's reference points relative to the second joint (elbow),
    first-frame px; ``values`` their grey levels. ``shoulder_t``: (2,) where the known part holds
    the first joint at this frame; ``arm``: (2,) elbow - shoulder on the first frame (px).
    ``hidden``: bool image, points there (or off the frame) cost ``hidden_cost``.
    """
    cu, su = np.cos(grid_u) * scale, np.sin(grid_u) * scale
    elbows = shoulder_t[None, :] + np.stack(
        [cu * arm[0] - su * arm[1], su * arm[0] + cu * arm[1]], 1
    )
    return angle_costs(grey, hidden, points, values, elbows, scale, grid_f, truncate, hidden_cost)


def _band_min(D: np.ndarray, axis: int, max_step: int, penalty: float):
    """min over s in [-max_step, max_step] of D shifted by s along ``axis`` (circular) +
    penalty |s|; returns (minimum, the s taken)."""
    best = np.full(D.shape, np.inf)
    arg = np.zeros(D.shape, np.int16)
    for s in range(-max_step, max_step + 1):
        option = np.roll(D, s, axis=axis) + penalty * abs(s)  # option[a] = D[a - s]
        better = option < best
        best = np.where(better, option, best)
        arg = np.where(better, s, arg)
    return best, arg


def smooth_path_2d(
    cost: np.ndarray, max_step: int, penalty: float, anchor: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Index paths (T,), (T,) into two circular angle grids minimising sum_t cost[t, u_t, f_t] +
    penalty (|u_t - u_{t-1}| + |f_t - f_{t-1}|), each step at most ``max_step`` (Viterbi; the
    band is separable, so two 1-D passes a frame). NaN costs carry no information."""
    T, U, F = cost.shape
    c = np.where(np.isfinite(cost), cost, 0.0)
    if anchor is not None:
        c = c + anchor
    D = c[0].copy()
    step_u = np.zeros((T, U, F), np.int16)
    step_f = np.zeros((T, U, F), np.int16)
    for t in range(1, T):
        M, step_u[t] = _band_min(D, 0, max_step, penalty)
        D, step_f[t] = _band_min(M, 1, max_step, penalty)
        D = D + c[t]
    u = np.zeros(T, np.int64)
    f = np.zeros(T, np.int64)
    u[-1], f[-1] = np.unravel_index(int(np.argmin(D)), D.shape)
    for t in range(T - 1, 0, -1):
        f_prev = (f[t] - step_f[t, u[t], f[t]]) % F
        u[t - 1] = (u[t] - step_u[t, u[t], f_prev]) % U
        f[t - 1] = f_prev
    return u, f


def refine_2d(
    cost: np.ndarray, u: np.ndarray, f: np.ndarray, grid_u: np.ndarray, grid_f: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-step angles (T,), (T,) at the path by a parabola along each grid through the
    neighbouring costs."""
    T, U, F = cost.shape
    out_u = grid_u[u].astype(np.float64)
    out_f = grid_f[f].astype(np.float64)
    for t in range(T):
        for out, line, i, step in (
            (out_u, cost[t, :, f[t]], u[t], grid_u[1] - grid_u[0]),
            (out_f, cost[t, u[t], :], f[t], grid_f[1] - grid_f[0]),
        ):
            n = len(line)
            c0, c1, c2 = line[(i - 1) % n], line[i], line[(i + 1) % n]
            den = c0 - 2 * c1 + c2
            if np.isfinite(den) and den > 1e-9:
                out[t] += step * float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
    return out_u, out_f


# --- the driver used by track.hinged ---------------------------------------------------------------
@dataclass
class Chain:
    """``hidden`` (too hidden to match) hung on the known ``parent`` at ``shoulder``, ``child``
    (which shows) hung on ``hidden`` at ``elbow``; first-frame px."""

    hidden: str
    parent: str
    child: str
    shoulder: np.ndarray
    elbow: np.ndarray
    source: str
    angles_u: np.ndarray | None = None  # (T,) world angle of ``hidden`` since the first frame
    angles_f: np.ndarray | None = None  # (T,) of ``child``
    # (T,) visible cost there of the child's samples (and the hidden link's own), NaN unmeasured
    path_cost: np.ndarray | None = None
    found: np.ndarray | None = None  # (T,) frames both are found on
    # the hidden link's own samples (points (K, 2) first-frame px, grey values (K,)); K may be 0
    hidden_samples: tuple[np.ndarray, np.ndarray] | None = None
    score: float = np.inf
    extra: dict = field(default_factory=dict)

    def transforms(self, A_parent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, 2, 3) of ``hidden`` and of ``child`` from the parent's transforms."""
        scale = transform_scales(A_parent)
        A_u = hinge_transforms(self.shoulder, A_parent, self.angles_u, scale)
        return A_u, hinge_transforms(self.elbow, A_u, self.angles_f, scale)


MIN_RUN = 3  # found frames come in runs at least this long: an island is more likely a look-alike


def without_short_runs(mask: np.ndarray, min_run: int) -> np.ndarray:
    """``mask`` (T,) bool with its runs of True shorter than ``min_run`` cleared."""
    out = mask.copy()
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start < min_run:
            out[start:stop] = False
    return out


def distinct_minimum_2d(
    cost: np.ndarray, u: np.ndarray, f: np.ndarray, near: int, contrast: float
) -> np.ndarray:
    """(T,) bool: cost[t, u_t, f_t] is at least ``contrast`` below the least cost on the square
    ring ``near`` to 3 x ``near`` grid steps away (both angles; circular). In a diagonal valley
    (the hidden link turning one way, the visible one the other, the visible pixels in place)
    a minimum along each angle alone is not one in both."""
    T, U, F = cost.shape
    d = np.arange(-3 * near, 3 * near + 1)
    ring = np.maximum(np.abs(d)[:, None], np.abs(d)[None, :]) >= near
    rows = np.arange(T)[:, None, None]
    window = cost[rows, (u[:, None, None] + d[None, :, None]) % U, (f[:, None, None] + d) % F]
    around = np.where(ring[None] & np.isfinite(window), window, np.inf).min(axis=(1, 2))
    here = cost[np.arange(T), u, f]
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(around - here, nan=-1.0, posinf=-1.0) >= contrast


def _vertex(a: float, b: float, c: float) -> float:
    """Offset in steps (-0.5..0.5) of a parabola's vertex through three costs (0 if not convex)."""
    den = a - 2 * b + c
    if np.isfinite(den) and den > 1e-9:
        return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return 0.0


def _frame_costs(chain: Chain, frame, A_parent_t: np.ndarray, samples, grid_u, grid_f, params):
    """Mean cost, visible fraction and mean visible cost (each (U, F)) on one prepared frame
    (grey, what may hide the child, what may hide the hidden link) of the child's ``samples``
    (two_link_costs) together with the hidden link's own samples, if it has any: those turn with
    the hidden link's angle alone and pin it where the child's pixels leave a valley."""
    grey, hidden, hidden_link = frame
    pts, vals = samples
    scale = float(transform_scales(A_parent_t[None])[0])
    shoulder_t = A_parent_t[:, :2] @ chain.shoulder + A_parent_t[:, 2]
    cost, visible, seen = two_link_costs(
        grey,
        hidden,
        pts - chain.elbow,
        vals,
        shoulder_t,
        chain.elbow - chain.shoulder,
        scale,
        grid_u,
        grid_f,
        params.truncate,
        params.hidden_cost,
    )
    own = chain.hidden_samples
    if own is None or not len(own[0]):
        return cost, visible, seen
    cost_u, visible_u, seen_u = angle_costs(
        grey,
        hidden_link,
        own[0] - chain.shoulder,
        own[1],
        shoulder_t,
        scale,
        grid_u,
        params.truncate,
        params.hidden_cost,
    )
    n, m = len(pts), len(own[0])
    shown = visible * n + (visible_u * m)[:, None]
    seen_sum = np.nan_to_num(seen * visible * n) + np.nan_to_num(seen_u * visible_u * m)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        seen = np.where(shown > 0, seen_sum / shown, np.nan)
    return (cost * n + (cost_u * m)[:, None]) / (n + m), shown / (n + m), seen


def coarse_pass(prepared, chain: Chain, A_parent: np.ndarray, samples, grid: np.ndarray, params):
    """Cost, visible cost and visible fraction tables (T, G, G) over the grid of both angles."""
    T, G = len(A_parent), len(grid)
    cost = np.full((T, G, G), np.nan, np.float32)
    seen = np.full((T, G, G), np.nan, np.float32)
    visible = np.zeros((T, G, G), np.float32)

    def measure(t: int, frame) -> None:
        if frame is not None:
            cost[t], visible[t], seen[t] = _frame_costs(
                chain, frame, A_parent[t], samples, grid, grid, params
            )

    each_frame(prepared(), T, measure)
    return cost, seen, visible


def local_pass(
    prepared, chain: Chain, A_parent: np.ndarray, samples, window: np.ndarray, frames, params
) -> np.ndarray:
    """Visible costs (T, W, W) about the chain's current angles (offsets ``window``, rad) on
    ``frames``; NaN elsewhere."""
    T, W = len(A_parent), len(window)
    out = np.full((T, W, W), np.nan)

    def measure(t: int, frame) -> None:
        if frame is not None and frames[t]:
            _, _, out[t] = _frame_costs(
                chain,
                frame,
                A_parent[t],
                samples,
                chain.angles_u[t] + window,
                chain.angles_f[t] + window,
                params,
            )

    each_frame(prepared(), T, measure)
    return out


def solve_chain(
    prepared,
    chain: Chain,
    A_parent: np.ndarray,
    samples: tuple[np.ndarray, np.ndarray],
    anchor_angles: np.ndarray,
    anchored: np.ndarray,
    params,
    limit: float,
) -> None:
    """The chain's angle paths, found frames and score.

    ``prepared()`` yields per frame (blurred float grey, bool images of what may cover the child
    and the hidden link) or None where the parent is not known; the hidden link's own samples,
    if any, count with the child's (``_frame_costs``). A coarse pass (grid 3 x
    ``angle_step_deg``) and a two-dimensional Viterbi path (the child anchored at
    ``anchor_angles`` on ``anchored`` frames, as track.hinged anchors a tracked part); the angles
    refined on a window of +-3 ``angle_step_deg``. The joints are not moved here: the images pin
    the shoulder across the hidden link, not along it (``shoulder_at_length`` moves it with a
    length given). A frame is found where the child is measured (``min_visible``,
    ``min_points``), its visible cost is within ``limit`` (grey levels) and within
    ``footage_cost`` x the chain's median, the minimum is distinct in both angles
    (``distinct_minimum_2d``) and the frame is in a run of at least MIN_RUN such frames."""
    T = len(A_parent)
    coarse = np.radians(3 * params.angle_step_deg)
    grid = np.arange(-np.pi, np.pi, coarse)
    cost, seen, visible = coarse_pass(prepared, chain, A_parent, samples, grid, params)
    anchor = None
    if anchored.any():
        d = np.abs((grid[None, :] - anchor_angles[anchored, None] + np.pi) % (2 * np.pi) - np.pi)
        anchor = np.zeros_like(cost)
        anchor[anchored] = (np.minimum(np.degrees(d), 10.0) * 0.5)[:, None, :]
    u, f = smooth_path_2d(
        cost,
        max(1, int(round(params.max_step_deg / np.degrees(coarse)))),
        params.smoothness * np.degrees(coarse),
        anchor,
    )
    chain.angles_u, chain.angles_f = refine_2d(cost, u, f, grid, grid)
    points = len(samples[0]) + (len(chain.hidden_samples[0]) if chain.hidden_samples else 0)
    enough = (visible >= params.min_visible) & (visible * points >= params.min_points)
    measured = enough[np.arange(T), u, f]
    window = np.radians(params.angle_step_deg) * np.arange(-3, 4)
    table = local_pass(prepared, chain, A_parent, samples, window, measured, params)
    for t in np.flatnonzero(np.isfinite(table).any(axis=(1, 2))):
        i, j = np.unravel_index(int(np.nanargmin(table[t])), table[t].shape)
        p = np.pad(table[t], 1, constant_values=np.nan)
        du = _vertex(p[i, j + 1], p[i + 1, j + 1], p[i + 2, j + 1])
        df = _vertex(p[i + 1, j], p[i + 1, j + 1], p[i + 1, j + 2])
        chain.angles_u[t] += window[i] + du * (window[1] - window[0])
        chain.angles_f[t] += window[j] + df * (window[1] - window[0])
    best = np.where(np.isfinite(table), table, np.inf).min(axis=(1, 2))
    chain.path_cost = np.where(np.isfinite(best) & measured, best, np.nan)
    ok = np.isfinite(chain.path_cost)
    chain.score = float(np.median(chain.path_cost[ok])) if ok.any() else np.inf
    near = max(1, int(round(params.contrast_deg / np.degrees(coarse))))
    distinct = distinct_minimum_2d(cost, u, f, near, params.contrast)
    # a frame costing well above the chain's own median fits worse than the chain does elsewhere:
    # on the bvh far arm those are the frames at the ends of runs, 3-6 deg off (docs/hinge.md)
    frame_limit = min(limit, params.footage_cost * chain.score)
    chain.extra["frame_limit"] = frame_limit
    found = ok & (chain.path_cost <= frame_limit) & distinct
    chain.found = without_short_runs(found, MIN_RUN)
    chain.extra["measured"] = int(ok.sum())


def shoulder_at_length(
    prepared, chain: Chain, A_parent: np.ndarray, samples, params, length: float
) -> tuple[np.ndarray, float, float] | None:
    """Where on the circle of radius ``length`` (px) about the elbow the shoulder fits the images
    best: (shoulder, cost there, cost at the circle's point nearest the current shoulder), or
    None when the chain measured no frame.

    The visible link's pixels pin the shoulder across the hidden link but hardly along it (a
    hidden elbow slides along the visible link at little cost; docs/hinge.md "Chains"), so the
    distance comes from elsewhere (a twin's: the near upper arm for the far one) and only the
    direction is searched: +-SHOULDER_SPAN_DEG about the current one, every 2 deg, then 0.5 deg
    about the best. The cost is the mean visible cost over the chain's measured frames, each
    frame's angles re-centred on a +-3 ``angle_step_deg`` window three times."""
    frames = np.isfinite(chain.path_cost)
    if not frames.any():
        return None
    cache = [f if (f is not None and frames[t]) else None for t, f in enumerate(prepared())]
    window = np.radians(params.angle_step_deg) * np.arange(-3, 4)
    base = np.arctan2(*(chain.shoulder - chain.elbow)[::-1])

    def point(phi: float) -> np.ndarray:
        return chain.elbow + length * np.array([np.cos(base + phi), np.sin(base + phi)])

    def cost_at(phi: float) -> float:
        trial = Chain(
            chain.hidden,
            chain.parent,
            chain.child,
            point(phi),
            chain.elbow,
            chain.source,
            chain.angles_u.copy(),
            chain.angles_f.copy(),
            hidden_samples=chain.hidden_samples,
        )
        for _ in range(3):
            table = local_pass(
                lambda: iter(cache), trial, A_parent, samples, window, frames, params
            )
            best = []
            for t in np.flatnonzero(frames):
                i, j = np.unravel_index(int(np.nanargmin(table[t])), table[t].shape)
                trial.angles_u[t] += window[i]
                trial.angles_f[t] += window[j]
                best.append(table[t, i, j])
        return float(np.mean(best))

    coarse = np.radians(np.arange(-SHOULDER_SPAN_DEG, SHOULDER_SPAN_DEG + 1e-9, 2.0))
    costs = {float(phi): cost_at(phi) for phi in coarse}
    centre = min(costs, key=costs.get)
    for phi in centre + np.radians([-1.5, -1.0, -0.5, 0.5, 1.0, 1.5]):
        costs[float(phi)] = cost_at(phi)
    best = min(costs, key=costs.get)
    return point(best), costs[best], costs[0.0]


SHOULDER_SPAN_DEG = 12.0  # searched either side of the shoulder's direction from the elbow
