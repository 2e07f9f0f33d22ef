"""cue.anticipation: the anticipation filter of paper §3.1, as ALGORITHMS.md settles it.

Per pose column theta(t) (frames t = 0..N-1, values in the column's units, radians for angles):
1. Savitzky-Golay derivatives theta', theta'', theta''' (per second; cubic fit over
   ``derivative_window`` frames).
2. Windows: runs of at least ``min_frames`` frames with |theta''| > ``accel_threshold``.
3. Per window: case 1 (theta' changes sign inside) tau = argmin |theta'|; case 2
   tau = argmax |theta'''|. Working interval [tau, tau + omega]: to the window's end, extended to
   ``min_working_frames``, never into the next window or past the clip (the frames just outside
   must exist).
4. d = -sign(theta''(tau)); E = emphasis * |theta''(tau)|. ``emphasis`` is in s^2, so E is in the
   column's own units (rad): the paper's E = epsilon |theta''(tau)| with the time scale carried by
   epsilon's unit, no hidden constant.
5. Landmarks, with rho, s, r fractions of the working interval (0 <= rho < s < r < 1):
   L1 (tau, theta(tau)), L2 (tau + rho omega, theta(tau)), L3 (tau + s omega, theta(tau) + d E),
   L4 (tau + r omega, theta(tau)), L5 (tau + omega, theta(tau + omega)); rho = 0 drops L2.
6. The new signal over the working interval is a non-uniform Catmull-Rom spline through the
   landmarks (tangent (v[i+1] - v[i-1]) / (t[i+1] - t[i-1])). At the joins L1 and L5 the
   neighbours are the input's own samples on either side, so the tangent there is the input's
   central difference; the two end segments are quintic Hermite that also match the input's second
   difference, so the joins are C2 (inner segments are the Catmull-Rom cubics exactly). Where a
   Catmull-Rom tangent beside the dip would make the curve overshoot L3 (the Fritsch-Carlson
   condition), it is limited, so L3 is the dip's extreme and the depth is exactly E.
Outside working intervals the output is the input, bit for bit. docs/cues.md has the measurements.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, Field, model_validator

from engine.registry import NodeError, node


class AnticipationParams(BaseModel):
    accel_threshold: float = Field(
        10.0,
        ge=0.0,
        le=1e6,
        description="a window is where |theta''| exceeds this",
        json_schema_extra={"unit": "rad/s^2"},
    )
    min_frames: int = Field(
        3,
        ge=1,
        le=10000,
        description="a window needs at least this many consecutive frames above the threshold",
        json_schema_extra={"unit": "frames"},
    )
    pause: float = Field(
        0.1,
        ge=0.0,
        lt=1.0,
        description="rho: the pose freezes until L2 at tau + rho*omega (0 drops L2)",
        json_schema_extra={"unit": "fraction of the working interval"},
    )
    skew: float = Field(
        0.5,
        gt=0.0,
        lt=1.0,
        description="s: the dip is deepest (L3) at tau + s*omega; s > 0.5 = long draw-back",
        json_schema_extra={"unit": "fraction of the working interval"},
    )
    release: float = Field(
        0.7,
        gt=0.0,
        lt=1.0,
        description="r: the curve is back at theta(tau) (L4) at tau + r*omega, then catches up",
        json_schema_extra={"unit": "fraction of the working interval"},
    )
    emphasis: float = Field(
        0.005,
        ge=0.0,
        le=10.0,
        description="epsilon: depth E = emphasis * |theta''(tau)| (s^2 x rad/s^2 = rad)",
        json_schema_extra={"unit": "s^2"},
    )
    derivative_window: int = Field(
        9,
        ge=5,
        le=501,
        description="Savitzky-Golay window (odd; cubic fit) for theta', theta'', theta'''",
        json_schema_extra={"unit": "frames"},
    )
    min_working_frames: int = Field(
        14,
        ge=3,
        le=10000,
        description="the working interval is extended to at least this many frames",
        json_schema_extra={"unit": "frames"},
    )
    columns: list[str] = Field(
        default_factory=list,
        description="pose columns to anticipate; empty = every angle column",
        json_schema_extra={"unit": "column names"},
    )

    @model_validator(mode="after")
    def _check(self) -> AnticipationParams:
        if self.derivative_window % 2 == 0:
            raise ValueError(f"derivative_window must be odd, got {self.derivative_window}")
        if not (self.pause < self.skew < self.release):
            raise ValueError(
                f"need pause < skew < release, got {self.pause}, {self.skew}, {self.release}"
            )
        return self


@dataclass
class Window:
    """One anticipation window. Frames are trajectory rows; start/end: the |theta''| run (end
    exclusive); tau, working_end: the working interval [tau, working_end]; landmarks (5, 2) of
    (frame, value) with L2 = L1 when pause = 0; knots: the spline's (frame, value, tangent) rows."""

    start: int
    end: int
    tau: int
    case: int
    working_end: int
    direction: float
    depth: float
    accel: float
    landmarks: np.ndarray
    knots: np.ndarray = field(repr=False)
    skipped: str = ""

    def curve(self, t: np.ndarray) -> np.ndarray:
        """The anticipated signal at (fractional) frames t inside [tau, working_end]."""
        k = self.knots
        return hermite(k[:, 0], k[:, 1], k[:, 2], k[:, 3], k[:, 4], t)


def derivatives(theta: np.ndarray, fps: float, window: int) -> tuple[np.ndarray, ...]:
    """theta', theta'', theta''' per second by a cubic Savitzky-Golay fit over ``window`` frames."""
    from nodes.savgol import savgol_filter

    n = len(theta)
    window = min(window, n if n % 2 else n - 1)
    if window < 5:
        raise ValueError(f"signal of {n} frames is too short for derivatives (need 5)")
    dt = 1.0 / fps
    return tuple(savgol_filter(theta, window, 3, deriv=k, delta=dt) for k in (1, 2, 3))


def acceleration_windows(accel: np.ndarray, threshold: float, min_frames: int) -> list[tuple]:
    """Runs [start, end) of at least ``min_frames`` frames with |accel| > threshold."""
    above = np.abs(accel) > threshold
    edges = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True) if b - a >= min_frames]


def window_threshold(theta: np.ndarray, fps: float, params: AnticipationParams) -> float:
    """The highest ``accel_threshold`` (rad/s^2 for angles) at which ``theta`` has a window:
    the largest |theta''| held for ``min_frames`` consecutive frames; 0 for a clip too short."""
    if len(theta) < 5:
        return 0.0
    accel = np.abs(derivatives(np.asarray(theta, np.float64), fps, params.derivative_window)[1])
    k = min(params.min_frames, len(accel))
    held = np.lib.stride_tricks.sliding_window_view(accel, k).min(axis=1)
    return float(held.max())


def hermite(
    t_knots: np.ndarray,
    v: np.ndarray,
    m: np.ndarray,
    a_out: np.ndarray,
    a_in: np.ndarray,
    t: np.ndarray,
) -> np.ndarray:
    """Piecewise quintic Hermite through (t_knots, v) with first derivatives m (value per frame) at
    the knots; segment i starts with second derivative a_out[i] and ends with a_in[i + 1] (value per
    frame^2), so a segment may be an exact cubic. Evaluated at t (frames)."""
    t = np.asarray(t, dtype=np.float64)
    i = np.clip(np.searchsorted(t_knots, t, side="right") - 1, 0, len(t_knots) - 2)
    h = t_knots[i + 1] - t_knots[i]
    u = (t - t_knots[i]) / h
    u2, u3, u4, u5 = u**2, u**3, u**4, u**5
    return (
        (1 - 10 * u3 + 15 * u4 - 6 * u5) * v[i]
        + (u - 6 * u3 + 8 * u4 - 3 * u5) * h * m[i]
        + (0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5) * h**2 * a_out[i]
        + (0.5 * u3 - u4 + 0.5 * u5) * h**2 * a_in[i + 1]
        + (-4 * u3 + 7 * u4 - 3 * u5) * h * m[i + 1]
        + (10 * u3 - 15 * u4 + 6 * u5) * v[i + 1]
    )


def catmull_rom_tangents(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Non-uniform Catmull-Rom tangents (v[i+1] - v[i-1]) / (t[i+1] - t[i-1]) at interior points."""
    m = np.zeros_like(v)
    m[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])
    return m


def _limit_overshoot(t: np.ndarray, v: np.ndarray, m: np.ndarray, dip: int, other: int) -> None:
    """Clamp m[other] so the cubic between the dip (tangent 0) and ``other`` never passes the dip.

    With a zero tangent at one end the segment stays on its side of the dip's value iff the other
    end's tangent is at most 3x the chord slope in the chord's direction (Fritsch-Carlson).
    """
    delta = (v[other] - v[dip]) / (t[other] - t[dip])
    if delta != 0.0 and m[other] / delta > 3.0:
        m[other] = 3.0 * delta


def anticipation_knots(
    theta: np.ndarray, tau: int, end: int, direction: float, depth: float, p: AnticipationParams
) -> tuple[np.ndarray, np.ndarray]:
    """Landmarks (5, 2) and spline knots (k, 5: frame, value, tangent, second derivative leaving
    and arriving) of one working interval."""
    omega = end - tau
    base = theta[tau]
    landmarks = np.array(
        [
            [tau, base],
            [tau + p.pause * omega, base],
            [tau + p.skew * omega, base + direction * depth],
            [tau + p.release * omega, base],
            [end, theta[end]],
        ]
    )
    keep = [0, 2, 3, 4] if p.pause == 0.0 else [0, 1, 2, 3, 4]
    kt, kv = landmarks[keep, 0], landmarks[keep, 1]
    # outer control points: the input's own samples beside each join
    tt = np.concatenate([[tau - 1], kt, [end + 1]])
    vv = np.concatenate([[theta[tau - 1]], kv, [theta[end + 1]]])
    m = catmull_rom_tangents(tt, vv)[1:-1]
    m[0] = 0.5 * (theta[tau + 1] - theta[tau - 1])  # join tangents: the input's own
    m[-1] = 0.5 * (theta[end + 1] - theta[end - 1])
    dip = keep.index(2)
    m[dip] = 0.0  # L2 and L4 share theta(tau): the Catmull-Rom tangent at L3 is 0 already
    for other in (dip - 1, dip + 1):
        if 0 < other < len(m) - 1:  # never touch the join tangents (C1)
            _limit_overshoot(kt, kv, m, dip, other)
    # second derivatives: every segment is the Catmull-Rom cubic (its own curvature at both ends),
    # except at the two joins, where the input's own second difference makes the result C2
    h = np.diff(kt)
    chord = np.diff(kv) / h
    a_out = np.zeros_like(m)
    a_in = np.zeros_like(m)
    a_out[:-1] = (6 * chord - 4 * m[:-1] - 2 * m[1:]) / h
    a_in[1:] = (-6 * chord + 2 * m[:-1] + 4 * m[1:]) / h
    a_out[0] = theta[tau + 1] - 2 * theta[tau] + theta[tau - 1]
    a_in[-1] = theta[end + 1] - 2 * theta[end] + theta[end - 1]
    return landmarks, np.column_stack([kt, kv, m, a_out, a_in])


def anticipate(
    theta: np.ndarray, fps: float, params: AnticipationParams
) -> tuple[np.ndarray, list[Window]]:
    """Anticipated copy of a 1D signal (frames at ``fps``) and the windows it acted on."""
    theta = np.asarray(theta, dtype=np.float64)
    n = len(theta)
    out = theta.copy()
    if n < 5:
        return out, []
    d1, d2, d3 = derivatives(theta, fps, params.derivative_window)
    runs = acceleration_windows(d2, params.accel_threshold, params.min_frames)
    windows: list[Window] = []
    for k, (a, b) in enumerate(runs):
        seg = slice(a, b)
        v = d1[seg]
        turns = bool(np.any(np.sign(v[1:]) * np.sign(v[:-1]) < 0) or np.any(v == 0.0))
        if turns:
            case, tau = 1, a + int(np.argmin(np.abs(v)))
        else:
            case, tau = 2, a + int(np.argmax(np.abs(d3[seg])))
        limit = (runs[k + 1][0] if k + 1 < len(runs) else n) - 1  # keep one frame to the next
        limit = min(limit, n - 2)  # the sample after the interval must exist
        end = min(max(b - 1, tau + params.min_working_frames - 1), limit)
        direction = -float(np.sign(d2[tau])) or 1.0
        depth = params.emphasis * abs(float(d2[tau]))
        skipped = ""
        if tau < 1:
            skipped = "tau is the first frame: no input sample before the join"
        elif end - tau < 3:
            skipped = (
                f"working interval of {end - tau} frames is too short (next window or clip end)"
            )
        if skipped:
            empty = np.zeros((0, 5))
            windows.append(
                Window(
                    a,
                    b,
                    tau,
                    case,
                    end,
                    direction,
                    depth,
                    float(d2[tau]),
                    np.zeros((5, 2)),
                    empty,
                    skipped,
                )
            )
            continue
        landmarks, knots = anticipation_knots(theta, tau, end, direction, depth, params)
        w = Window(a, b, tau, case, end, direction, depth, float(d2[tau]), landmarks, knots)
        inside = np.arange(tau + 1, end)
        out[inside] = w.curve(inside.astype(np.float64))
        windows.append(w)
    return out, windows


# --- node -------------------------------------------------------------------------------------
def window_record(column: str, w: Window) -> dict:
    """An Events record for one window (conventions in nodes/types.py)."""
    record = {
        "kind": "window",
        "column": column,
        "start": w.start,
        "end": w.end,
        "tau": w.tau,
        "case": w.case,
        "working_end": w.working_end,
        "direction": w.direction,
        "depth": w.depth,
        "accel": w.accel,
        "landmarks": [[float(f), float(x)] for f, x in w.landmarks],
    }
    if w.skipped:
        record["skipped"] = w.skipped
    return record


def selected_columns(pose, columns: list[str], param: str = "columns") -> list[str]:
    """The chosen columns (default: every angle column), each checked to exist."""
    chosen = columns or pose.angle_columns()
    for name in chosen:
        if name not in pose.columns:
            raise NodeError(
                f"parameter '{param}': no pose column {name!r} (columns: {pose.columns})"
            )
    return chosen


@node(
    "cue.anticipation",
    version=1,
    params=AnticipationParams,
    inputs={"pose": "PoseTrajectory"},
    outputs={"pose": "PoseTrajectory", "events": "Events"},
)
def run_anticipation(ctx, params: AnticipationParams, pose):
    """Anticipation (paper §3.1) on each chosen column; windows, tau, case, landmarks as events."""
    from nodes.types import Events

    columns = selected_columns(pose, params.columns)
    values = pose.values.copy()
    items = []
    for i, name in enumerate(columns):
        j = pose.columns.index(name)
        if len(pose) < 5:
            raise NodeError(f"column {name!r}: {len(pose)} frames, anticipation needs at least 5")
        values[:, j], windows = anticipate(pose.values[:, j], pose.fps, params)
        items.extend(window_record(name, w) for w in windows)
        if not windows:
            highest = window_threshold(pose.values[:, j], pose.fps, params)
            ctx.log(
                f"column {name!r}: no anticipation window: |acceleration| stays above "
                f"{highest:.3g} for {params.min_frames} frames at most, under accel_threshold "
                f"{params.accel_threshold:g}; a threshold below {highest:.3g} finds its sharpest "
                "change of motion"
            )
        ctx.progress(i + 1, len(columns), name)
    ctx.log(
        f"{sum('skipped' not in e for e in items)} anticipation windows on {len(columns)} columns"
    )
    return {
        "pose": pose.with_values(values),
        "events": Events(items, meta={"fps": float(pose.fps)}),
    }
