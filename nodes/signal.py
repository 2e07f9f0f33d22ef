"""signal.turning_points: the stability sieve (paper §3.3, eq. 15; ALGORITHMS.md).

s(t, tau) = 1 where z(t) is the maximum of z over [t - tau, t + tau] (window clipped at the ends),
r(t, tau) likewise for minima, tau = 1 .. floor(N/2). The tau axis is cut into classes over which
the selected maxima do not change, likewise for minima; the two partitions are intersected (every
cut of either is a cut) and one class is chosen; its extrema are the turning points. No linear
filter is applied: a turning point is always a sample of z itself, never moved.

Computed without the (N, N/2) tables: z(t) stays a maximum for exactly the taus below the distance
d(t) to the nearest sample that beats it, so the selection changes between tau and tau + 1 exactly
where some d(t) = tau + 1.

Where ALGORITHMS.md leaves room (measured on noisy sinusoids, docs/cues.md):
- Ties go to the earlier sample (an equal sample to the left beats z(t), to the right it must be
  greater): a plateau or exactly periodic equal peaks give one turning point each, and exactly
  periodic peaks stop being stable at tau = one period, as they should.
- The end samples never select or cut (a turning point needs a sample on each side), and a class's
  turning points are those at least ``lo`` (its smallest tau) from either end: closer than that the
  sieve cannot tell a turning point from the clip's edge. The chosen class reports only those at
  least max(lo, tau0 / 2) from the ends (``edge_guard``).
- Admissible classes have >= 2 maxima and >= 2 minima that interleave (a surviving noise satellite
  leaves two maxima with no minimum between them). ALGORITHMS.md's "longest interval" favours
  the sparse, large-tau classes where few extrema remain; we choose the admissible class that
  holds the most turning points stable for the most taus: (hi - lo + 1) x (number of turning
  points), preferring regular classes (no gap between consecutive turning points longer than 3x
  their median gap: a noise pair that outlives its neighbours at large tau leaves one); ties: the
  larger tau.
- tau0 is the mean spacing of consecutive turning points of the class (frames). The class's
  smallest tau is where the last noise satellite died (1 on a clean signal), not the half cycle
  the paper finds empirically; the spacing is.
Times are trajectory rows (frames); values in the column's own units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node


@dataclass
class TurningPoints:
    """Result of the sieve on one signal: tau0 (frames) and frame indices of maxima and minima."""

    tau0: float
    maxima: np.ndarray
    minima: np.ndarray
    interval: tuple[int, int]  # the selected stable tau interval, inclusive
    edge_guard: int = 1  # no turning point is reported closer than this to either end (frames)


def survival_distance(z: np.ndarray) -> np.ndarray:
    """Per sample: distance (frames) to the nearest strictly greater sample; inf when none exists.

    z(t) is the maximum of its clipped window of half-width tau exactly when tau < distance.
    """
    z = np.asarray(z, dtype=np.float64)
    n = len(z)
    left = np.full(n, np.inf)
    right = np.full(n, np.inf)
    stack: list[int] = []
    for t in range(n):  # nearest greater-or-equal to the left: ties go to the earlier sample
        while stack and z[stack[-1]] < z[t]:
            stack.pop()
        if stack:
            left[t] = t - stack[-1]
        stack.append(t)
    stack = []
    for t in range(n - 1, -1, -1):
        while stack and z[stack[-1]] <= z[t]:
            stack.pop()
        if stack:
            right[t] = stack[-1] - t
        stack.append(t)
    return np.minimum(left, right)


def _selected(distance: np.ndarray, tau: int) -> np.ndarray:
    return np.flatnonzero(distance > tau)


def _merge_ties(z: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Collapse runs of adjacent selected frames with equal values to the run's first frame."""
    if len(frames) == 0:
        return frames
    keep = [frames[0]]
    for f in frames[1:]:
        if f == keep[-1] + 1 and z[f] == z[keep[-1]]:
            continue
        keep.append(f)
    return np.asarray(keep, dtype=np.int64)


def _inside(frames: np.ndarray, guard: int, n: int) -> np.ndarray:
    return frames[(frames >= guard) & (frames < n - guard)]


def _alternate(maxima: np.ndarray, minima: np.ndarray) -> bool:
    """True when maxima and minima interleave (never two maxima without a minimum between)."""
    frames = np.concatenate([maxima, minima])
    kinds = np.concatenate([np.ones(len(maxima)), -np.ones(len(minima))])[
        np.argsort(frames, kind="stable")
    ]
    return bool(np.all(kinds[1:] != kinds[:-1]))


def stability_sieve(z: np.ndarray) -> TurningPoints:
    """Turning points of a 1D signal by the stability sieve (eq. 15), see the module docstring."""
    z = np.asarray(z, dtype=np.float64)
    n = len(z)
    if n < 5 or not np.all(np.isfinite(z)):
        raise ValueError(f"the sieve needs at least 5 finite samples, got {n}")
    tau_max = n // 2
    # the end samples bound their neighbours' clipped windows but are never turning points
    # themselves (no sample beyond them), so they neither select nor cut
    d_max = survival_distance(z)
    d_min = survival_distance(-z)
    d_max[[0, -1]] = 0
    d_min[[0, -1]] = 0
    # class boundaries: the selection changes between tau and tau + 1 where some d = tau + 1
    cuts = set((d_max[np.isfinite(d_max)] - 1).astype(int)) | set(
        (d_min[np.isfinite(d_min)] - 1).astype(int)
    )
    cuts = sorted(c for c in cuts if 1 <= c < tau_max)
    starts = [1] + [c + 1 for c in cuts]
    ends = cuts + [tau_max]
    # admissible classes: >= 2 maxima and >= 2 minima survive, and they interleave (a surviving
    # noise satellite leaves two maxima with no minimum between, or the reverse)
    best, best_key = (1, 1), None
    for lo, hi in zip(starts, ends, strict=True):
        if lo > hi:
            continue
        # the selection is constant over [lo, hi]; what would be reported (>= lo from the ends)
        maxima = _inside(_selected(d_max, lo), lo, n)
        minima = _inside(_selected(d_min, lo), lo, n)
        if len(maxima) < 2 or len(minima) < 2 or not _alternate(maxima, minima):
            continue
        score = (hi - lo + 1) * (len(maxima) + len(minima))  # taus x turning points held stable
        gaps = np.diff(np.sort(np.concatenate([maxima, minima])))
        regular = gaps.max() <= 3.0 * np.median(gaps)
        key = (regular, score)
        if best_key is None or key >= best_key:  # ties: the larger tau
            best, best_key = (int(lo), int(hi)), key
    guard = max(1, best[0])
    maxima = _merge_ties(z, _inside(_selected(d_max, guard), guard, n))
    minima = _merge_ties(-z, _inside(_selected(d_min, guard), guard, n))
    # tau0: the half-width the turning points command: their mean spacing (noise makes consecutive
    # spacings alternate short/long, so a median would pick the short ones)
    frames = np.sort(np.concatenate([maxima, minima]))
    tau0 = (frames[-1] - frames[0]) / (len(frames) - 1) if len(frames) > 1 else float(best[0])
    tau0 = float(tau0)
    # near an end the window is clipped on one side: there, report only what lies at least half
    # of tau0 inside (a noise sample next to the end otherwise passes for a turning point)
    guard = max(guard, int(round(tau0 / 2)))
    maxima, minima = _inside(maxima, guard, n), _inside(minima, guard, n)
    return TurningPoints(tau0, maxima, minima, best, guard)


# --- node -------------------------------------------------------------------------------------
class TurningPointsParams(BaseModel):
    columns: list[str] = Field(
        default_factory=list,
        description="pose columns to sieve; empty = every angle column",
        json_schema_extra={"unit": "column names"},
    )


@node(
    "signal.turning_points",
    version=1,
    params=TurningPointsParams,
    inputs={"pose": "PoseTrajectory"},
    outputs={"events": "Events"},
)
def run_turning_points(ctx, params: TurningPointsParams, pose):
    """Turning points (maxima, minima) and the stable half-width tau0 of each chosen pose column."""
    from nodes.types import Events

    columns = params.columns or pose.angle_columns()
    items = []
    for i, name in enumerate(columns):
        try:
            z = pose.column(name)
        except KeyError as exc:
            raise NodeError(f"parameter 'columns': {exc.args[0]}") from None
        try:
            tp = stability_sieve(z)
        except ValueError as exc:
            raise NodeError(f"column {name!r}: {exc}") from None
        items.append(
            {
                "kind": "turning_points",
                "column": name,
                "tau0": int(tp.tau0),
                "stable_interval": [int(tp.interval[0]), int(tp.interval[1])],
                "edge_guard": int(tp.edge_guard),
                "maxima": [int(f) for f in tp.maxima],
                "minima": [int(f) for f in tp.minima],
            }
        )
        ctx.progress(i + 1, len(columns), name)
    return {"events": Events(items, meta={"fps": float(pose.fps)})}
