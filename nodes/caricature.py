"""cue.exaggerate: constrained motion caricature (paper §3.2, eq. 12-14 as ALGORITHMS.md
corrects them).

Within the window [start, end) of a pose trajectory, on the chosen columns q(t) (default: every
angle column):
  mu = mean of q over the window; R rotates the principal axes (PCA of q - mu) onto the coordinate
  axes, r(t) = R (q(t) - mu); s(t) = a least-squares cubic B-spline fit of r(t) with knots every
  ``smooth_frames`` frames (its stiffness); e(t) = r(t) - s(t);
  r'(t) = r(t) + w(t) [ (A - I) s(t) + (B - I) e(t) ],   q' = R^T r' + mu,
  A = diag(gain per principal axis: ``exaggeration`` on the first ``axes`` axes, optionally scaled
  by eigenvalue), B = ``detail_gain`` I, w(t) a raised-cosine taper, 0 at the window's edges and 1
  from ``taper_frames`` inside.
Holds (eq. 12-13, p' = p + M^T (q' - q)): M(t) drops the dimensions held at frame t. We use a soft
  M: each column's change is multiplied by m_j(t), 0 on held frames and rising by a raised cosine
  to 1 over ``hold_ramp_frames`` frames away from them, so a hold boundary has no jump.
The plant (a foot on the floor must not move): a foot's angle alone is not enough once the hip and
  knee angles change (``plant: foot`` does only that, and the foot slides). While a foot is on the
  floor (``phase`` events with state ``on`` from gait.phases):
  ``plant: chain`` (default) holds its whole kinematic chain: every selected column of the parts
  from the root down to the foot (the root's orientation, root.x/root.y if selected, hip, knee,
  ankle). Forward kinematics then puts the planted foot exactly where it was; what is exaggerated is
  everything free at that instant (the swing leg, arms, the root when no foot is down).
  ``plant: root`` lets the root's orientation be exaggerated too, and solves the plant by moving the
  root: the stance hip counter-turns by the root's change D (the leg keeps its world pose) and the
  root is translated so that the hip stays where it was (plant_by_moving_root). Exact in single
  support and when both hips share a pivot; otherwise off by |D| x the hips' distance.
Units: frames; every column in its own units (rad; px for root.x/root.y - mixing them in one PCA
weights px heavily, so select columns of one kind).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.kinematics import trunk_of


class ExaggerateParams(BaseModel):
    exaggeration: float = Field(
        1.5,
        ge=0.0,
        le=10.0,
        description="A: gain on the principal axes of the smooth motion (1 = unchanged)",
        json_schema_extra={"unit": "1"},
    )
    axes: int = Field(
        0,
        ge=0,
        le=1000,
        description="how many principal axes get the gain (0 = all)",
        json_schema_extra={"unit": "axes"},
    )
    eigen_weighted: bool = Field(
        False,
        description="scale each axis's extra gain by its eigenvalue / the largest eigenvalue",
        json_schema_extra={"unit": ""},
    )
    detail_gain: float = Field(
        1.0,
        ge=0.0,
        le=10.0,
        description="B: gain on the high-frequency residual e = r - s (1 = unchanged)",
        json_schema_extra={"unit": "1"},
    )
    smooth_frames: int = Field(
        8,
        ge=2,
        le=10000,
        description="stiffness of the smooth fit s(t): B-spline knot spacing",
        json_schema_extra={"unit": "frames"},
    )
    start: int = Field(
        0,
        ge=0,
        le=10_000_000,
        description="window start (row)",
        json_schema_extra={"unit": "frames"},
    )
    end: int = Field(
        -1,
        ge=-1,
        le=10_000_000,
        description="window end, exclusive (-1 = the clip's end)",
        json_schema_extra={"unit": "frames"},
    )
    taper_frames: int = Field(
        8,
        ge=0,
        le=10000,
        description="w(t) rises from 0 at the window's edges to 1 over this many frames",
        json_schema_extra={"unit": "frames"},
    )
    hold_ramp_frames: int = Field(
        4,
        ge=0,
        le=10000,
        description="a held column's change rises from 0 to full over these frames off a hold",
        json_schema_extra={"unit": "frames"},
    )
    plant: Literal["chain", "root", "foot"] = Field(
        "chain",
        description="how a planted foot stays put: chain = hold its chain from the root; root = "
        "the root turns freely, the stance hip counter-turns and the root moves; foot = hold the "
        "foot's own angle only (it slides)",
        json_schema_extra={"unit": ""},
    )
    columns: list[str] = Field(
        default_factory=list,
        description="pose columns to exaggerate; empty = every angle column",
        json_schema_extra={"unit": "column names"},
    )


def raised_cosine(x: np.ndarray) -> np.ndarray:
    """0 at x <= 0, 1 at x >= 1, C1 in between."""
    x = np.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def window_taper(n: int, taper_frames: int) -> np.ndarray:
    """w over n window frames: 0 at both edge frames, 1 from ``taper_frames`` inside."""
    if taper_frames <= 0 or n < 3:
        return np.ones(n)
    k = np.arange(n)
    return raised_cosine(np.minimum(k, n - 1 - k) / taper_frames)


def hold_weight(held: np.ndarray, ramp_frames: int) -> np.ndarray:
    """Soft M per column: (T, D) in [0, 1]; 0 where held, a raised cosine over ``ramp_frames``."""
    held = np.asarray(held, bool)
    T, D = held.shape
    out = np.ones((T, D))
    idx = np.arange(T)
    for j in range(D):
        frames = np.flatnonzero(held[:, j])
        if len(frames) == 0:
            continue
        pos = np.searchsorted(frames, idx)
        left = np.where(pos > 0, idx - frames[np.maximum(pos - 1, 0)], np.inf)
        right = np.where(pos < len(frames), frames[np.minimum(pos, len(frames) - 1)] - idx, np.inf)
        dist = np.minimum(np.abs(left), np.abs(right))
        out[:, j] = 0.0 if ramp_frames <= 0 else raised_cosine(dist / ramp_frames)
        out[held[:, j], j] = 0.0
    return out


def smooth_fit(r: np.ndarray, knot_spacing: int) -> np.ndarray:
    """Least-squares cubic B-spline fit of r (T, D) over frames, interior knots every k frames."""
    from scipy.interpolate import make_lsq_spline

    T = len(r)
    x = np.arange(T, dtype=np.float64)
    interior = np.arange(knot_spacing, T - 1, knot_spacing, dtype=np.float64)
    if T < 4 + len(interior):  # too short for a cubic with these knots: a line would do
        interior = np.zeros(0)
    if T < 4:
        return np.repeat(r.mean(0, keepdims=True), T, 0)
    knots = np.concatenate([[x[0]] * 4, interior, [x[-1]] * 4])
    return make_lsq_spline(x, r, knots, k=3)(x)


def principal_frame(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mu (D,), R (D, D) rows = principal axes, largest first, and eigenvalues (D,)."""
    mu = q.mean(0)
    cov = np.cov((q - mu).T) if len(q) > 1 else np.zeros((q.shape[1], q.shape[1]))
    cov = np.atleast_2d(cov)
    evals, evecs = np.linalg.eigh(cov)
    order = np.argsort(evals)[::-1]
    return mu, evecs[:, order].T, np.maximum(evals[order], 0.0)


def axis_gains(evals: np.ndarray, p: ExaggerateParams) -> np.ndarray:
    """Diagonal of A: the gain on each principal axis (largest first)."""
    gains = np.ones(len(evals))
    count = len(evals) if p.axes == 0 else min(p.axes, len(evals))
    extra = np.full(count, p.exaggeration - 1.0)
    if p.eigen_weighted and evals[0] > 0:
        extra = extra * evals[:count] / evals[0]
    gains[:count] += extra
    return gains


def exaggerate(values: np.ndarray, held: np.ndarray | None, p: ExaggerateParams) -> np.ndarray:
    """Caricature of values (T, D) (the chosen columns) with held (T, D) bool; see module doc."""
    values = np.asarray(values, dtype=np.float64)
    T, D = values.shape
    end = T if p.end < 0 else min(p.end, T)
    start = min(p.start, end)
    out = values.copy()
    if end - start < 3 or D == 0:
        return out
    q = values[start:end]
    mu, R, evals = principal_frame(q)
    r = (q - mu) @ R.T
    s = smooth_fit(r, p.smooth_frames)
    e = r - s
    A = axis_gains(evals, p)
    w = window_taper(end - start, p.taper_frames)[:, None]
    change_r = w * ((A - 1.0) * s + (p.detail_gain - 1.0) * e)
    change = change_r @ R  # back to column space (R orthonormal: R^T applied to row vectors)
    if held is not None:
        change = change * hold_weight(held, p.hold_ramp_frames)[start:end]
    out[start:end] = q + change
    if held is not None:  # bit-exact on held frames (the product above leaves -0.0 + rounding)
        out[held] = values[held]
    return out


# --- holds from gait.phases -------------------------------------------------------------------
def leg_chain(doll, foot: str) -> list[str]:
    """Parts from the root down to ``foot`` (inclusive), root first."""
    if foot not in doll.names:
        raise NodeError(f"cue.exaggerate: phase event for foot {foot!r}, not a doll part")
    chain = []
    part = foot
    while part is not None:
        chain.append(part)
        part = doll.part(part).parent
    return chain[::-1]


def planted_frames(events, n: int) -> dict[str, np.ndarray]:
    """Foot -> (n,) bool, on the floor (``phase`` records with state ``on``)."""
    planted: dict[str, np.ndarray] = {}
    for rec in events.of_kind("phase") if events is not None else []:
        if rec.get("state") == "on":
            a, b = max(0, int(rec["start"])), min(n, int(rec["end"]))
            planted.setdefault(rec["foot"], np.zeros(n, bool))[a:b] = True
    return planted


def held_mask(columns: list[str], n: int, events, doll, plant: str) -> tuple[np.ndarray, list[str]]:
    """(n, len(columns)) bool: which chosen column is held at which frame; and notes for the log.

    chain: the planted foot's chain from the root (root.x, root.y and every theta); root: the same
    but the root's orientation stays free; foot (or no doll): the foot's own angle only."""
    held = np.zeros((n, len(columns)), bool)
    notes = []
    index = {c: j for j, c in enumerate(columns)}
    planted = planted_frames(events, n)
    for foot, on in planted.items():
        if doll is not None and plant != "foot":
            chain = leg_chain(doll, foot)
            if plant == "root":
                chain = chain[1:]
            names = [f"{p}.theta" for p in chain] + ["root.x", "root.y"]
        else:
            names = [f"{foot}.theta"]
        for name in names:
            if name in index:
                held[on, index[name]] = True
    if doll is None and plant != "foot" and planted:
        notes.append("no doll connected: holding each planted foot's own angle only")
    return held, notes


def plant_by_moving_root(
    doll, before: np.ndarray, after: np.ndarray, columns: list[str], planted: dict, ramp: int
) -> np.ndarray:
    """``plant: root``: the root's orientation changed by D(t); each planted leg's hip counter-turns
    by D (so the leg keeps its world pose) and the root moves so the stance hip stays where it was:
    c' = c + (R(theta) - R(theta')) h, h the hip's pivot in the root's frame (mean over planted
    legs). Both fade out by a raised cosine over ``ramp`` frames after lift-off (and in before
    touch-down), where the foot is in the air. before/after: (T, D) pose values."""
    from nodes.kinematics import rotation

    out = after.copy()
    root = doll.root.name
    j_theta = columns.index(f"{root}.theta")
    delta = after[:, j_theta] - before[:, j_theta]
    if not np.any(delta) or not planted:
        return out
    R0, R1 = rotation(before[:, j_theta]), rotation(after[:, j_theta])
    shift_sum = np.zeros((len(before), 2))
    weight_sum = np.zeros(len(before))
    planted_sum = np.zeros((len(before), 2))
    planted_count = np.zeros(len(before))
    for foot, on in planted.items():
        hip = leg_chain(doll, foot)[1]
        w = 1.0 - hold_weight(on[:, None], ramp)[:, 0]  # 1 on the floor, fading off it
        out[:, columns.index(f"{hip}.theta")] -= w * delta
        shift = np.einsum("tij,j->ti", R0 - R1, doll.part(hip).pivot)
        shift_sum += w[:, None] * shift
        weight_sum += w
        planted_sum[on] += shift[on]
        planted_count[on] += 1
    any_planted = planted_count > 0
    shift = shift_sum / np.maximum(weight_sum, 1.0)[:, None]
    shift[any_planted] = planted_sum[any_planted] / planted_count[any_planted, None]
    out[:, columns.index("root.x")] += shift[:, 0]
    out[:, columns.index("root.y")] += shift[:, 1]
    return out


@node(
    "cue.exaggerate",
    version=1,
    params=ExaggerateParams,
    inputs={"pose": "PoseTrajectory", "events": "Events", "doll": "Doll"},
    outputs={"pose": "PoseTrajectory"},
    optional_inputs=("events", "doll"),
)
def run_exaggerate(ctx, params: ExaggerateParams, pose, events=None, doll=None):
    """Motion caricature (paper §3.2) with feet held on the floor (phases from gait.phases)."""
    from nodes.anticipation import selected_columns

    columns = selected_columns(pose, params.columns)
    if params.end >= 0 and params.end <= params.start:
        raise NodeError(f"cue.exaggerate: window end {params.end} <= start {params.start}")
    if params.start >= len(pose):
        raise NodeError(
            f"cue.exaggerate: window start {params.start} is past the clip ({len(pose)})"
        )
    trunk = trunk_of(doll) if doll is not None else None
    if params.plant == "root" and doll is not None and doll.root.name != trunk:
        raise NodeError(
            f"cue.exaggerate: plant 'root' turns the trunk and counter-turns each planted leg at "
            f"the hip, but the doll is rooted at {doll.root.name!r}, not at its trunk "
            f"{trunk!r}: root it there (doll.build root: {trunk}) or use plant: chain"
        )
    idx = [pose.columns.index(c) for c in columns]
    held, notes = held_mask(columns, len(pose), events, doll, params.plant)
    for note in notes:
        ctx.log(note)
    values = pose.values.copy()
    values[:, idx] = exaggerate(pose.values[:, idx], held, params)
    if params.plant == "root" and doll is not None and f"{doll.root.name}.theta" in columns:
        planted = planted_frames(events, len(pose))
        values = plant_by_moving_root(
            doll, pose.values, values, pose.columns, planted, params.hold_ramp_frames
        )
    ctx.progress(1, 1, "exaggerated")
    return {"pose": pose.with_values(values)}
