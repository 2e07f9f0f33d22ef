"""Augmentation cues: streak-lines and ghosting, as Overlay strokes (ALGORITHMS.md; paper §1, [11]).

Coordinates: image pixels (x right, y down); part-local frames as in nodes/kinematics.py;
velocities in px/s; times in trajectory rows (frame ``f`` of an Overlay is row ``f`` of the pose it
was made from).

Both cues start from the *trailing edge* of a part: a contour point is trailing when a small step
along its velocity lands inside the part (the part is moving away from it). Streak-lines are the
world paths of a few trailing points over the last ``length_frames``; ghosts are echoes of the
trailing edge (or the whole silhouette) at earlier frames. Every stroke carries the depth of its
part, so the compositor draws it just before that part and nearer parts hide it.

The pure functions work on numpy arrays; the node wrappers ``cue.streaks`` and ``cue.ghosts`` are
at the bottom. ``draw_strokes`` / ``preview_frame`` paint an Overlay over a frame (previews,
docs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.geometry import resample_closed
from nodes.kinematics import Doll, PoseTrajectory, world_transforms
from nodes.types import Overlay

# --- geometry --------------------------------------------------------------------------------


def resample_open(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` px of arc length along an open polyline (N, 2), ends kept."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0:
        return path[:1].copy()
    count = max(2, int(np.ceil(arc[-1] / max(spacing, 1e-6))) + 1)
    s = np.linspace(0.0, arc[-1], count)
    return np.stack([np.interp(s, arc, path[:, 0]), np.interp(s, arc, path[:, 1])], axis=1)


def polyline_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of points (N, 2) lie inside polygon (K, 2) -> (N,) bool."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    poly = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    x, y = pts[:, :1], pts[:, 1:]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (crosses & (x < x_at)).sum(axis=1) % 2 == 1


def smooth_open(path: np.ndarray, sigma_points: float, anchor_head: bool = True) -> np.ndarray:
    """Gaussian-smooth an open polyline (N, 2) along its length (first point kept if anchored)."""
    if sigma_points <= 0 or len(path) < 3:
        return path
    radius = int(np.ceil(3 * sigma_points))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma_points) ** 2)
    k /= k.sum()
    padded = np.pad(path, ((radius, radius), (0, 0)), mode="edge")
    out = np.stack([np.convolve(padded[:, i], k, mode="valid") for i in range(2)], axis=1)
    if anchor_head:
        out += path[0] - out[0]  # the head stays on the part's edge
    return out


def cut_at_reversal(path: np.ndarray, tolerance: float = 0.5) -> np.ndarray:
    """The head of a path up to where it turns back towards its first point (a swing's end):
    a speed line never folds back on itself."""
    dist = np.linalg.norm(path - path[0], axis=1)
    back = np.nonzero(dist < np.maximum.accumulate(dist) - tolerance)[0]
    if not len(back):
        return path
    return path[: int(np.argmax(dist[: back[0]])) + 1]  # up to the farthest point, not past it


def cyclic_runs(mask: np.ndarray) -> list[np.ndarray]:
    """Indices of each run of True in a cyclic boolean array (a run may wrap around the end)."""
    mask = np.asarray(mask, dtype=bool)
    n = len(mask)
    if not mask.any():
        return []
    if mask.all():
        return [np.arange(n)]
    start = int(np.argmin(mask))  # a False: unroll from there so no run wraps
    order = (np.arange(n) + start) % n
    rolled = mask[order]
    runs, current = [], []
    for i, m in zip(order, rolled, strict=True):
        if m:
            current.append(i)
        elif current:
            runs.append(np.array(current))
            current = []
    if current:
        runs.append(np.array(current))
    return runs


# --- motion of contour points ----------------------------------------------------------------


@dataclass
class FineMotion:
    """World transforms of every part, ``substeps`` samples per frame (pose interpolated linearly).

    R[name]: (F, 2, 2), t[name]: (F, 2), F = (T - 1) * substeps + 1; fine index i = row i/substeps.
    """

    R: dict[str, np.ndarray]
    t: dict[str, np.ndarray]
    substeps: int
    fps: float
    rows: int

    def points(self, part: str, local: np.ndarray, fine: np.ndarray | slice) -> np.ndarray:
        """World positions of local points (K, 2) at fine indices -> (len(fine), K, 2)."""
        R, t = self.R[part][fine], self.t[part][fine]
        return np.einsum("fij,kj->fki", R, local) + t[:, None]

    def velocity(self, part: str, local: np.ndarray, row: int) -> np.ndarray:
        """World velocity (K, 2) px/s of local points at ``row``: over the frame before it (the
        motion that led here), or the frame after it at row 0."""
        i = row * self.substeps
        j = (
            i - self.substeps
            if row > 0
            else min(i + self.substeps, (self.rows - 1) * self.substeps)
        )
        if i == j:
            return np.zeros((len(local), 2))
        p = self.points(part, local, np.array([j, i]))
        sign = 1.0 if j < i else -1.0
        return sign * (p[1] - p[0]) * self.fps


def fine_motion(doll: Doll, pose: PoseTrajectory, substeps: int = 4) -> FineMotion:
    """Interpolate the pose ``substeps`` times per frame and run forward kinematics on it."""
    values = pose.values
    rows = len(values)
    if rows == 1:
        fine_values = values.copy()
    else:
        u = np.arange((rows - 1) * substeps + 1) / substeps
        fine_values = np.stack(
            [np.interp(u, np.arange(rows), values[:, j]) for j in range(values.shape[1])], axis=1
        )
    world = world_transforms(doll, fine_values, pose.columns)
    return FineMotion(
        R={k: v[0] for k, v in world.items()},
        t={k: v[1] for k, v in world.items()},
        substeps=substeps,
        fps=float(pose.fps),
        rows=rows,
    )


def trailing_mask(
    local_points: np.ndarray,
    local_velocity: np.ndarray,
    local_polygon: np.ndarray,
    step: float,
) -> np.ndarray:
    """(K,) bool: a step of ``step`` px along each point's velocity lands inside the polygon.

    ``local_points`` are samples of the polygon's outline in order (``resample_closed``). Each is
    first nudged a hair outwards, so points on an edge parallel to the motion (neither leading nor
    trailing) do not count as trailing by the accident of sitting on the boundary.
    """
    speed = np.linalg.norm(local_velocity, axis=1)
    direction = local_velocity / np.maximum(speed, 1e-12)[:, None]
    nudged = local_points + 0.05 * step * outward_normals(local_points)
    inside = points_in_polygon(nudged + step * direction, local_polygon)
    return inside & (speed > 0)


def outward_normals(contour: np.ndarray) -> np.ndarray:
    """Unit outward normals (K, 2) of a closed contour sampled in order (either orientation)."""
    tangent = np.roll(contour, -1, axis=0) - np.roll(contour, 1, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    x, y = contour[:, 0], contour[:, 1]
    signed_area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if signed_area < 0:
        normal = -normal
    return normal / np.maximum(np.linalg.norm(normal, axis=1), 1e-12)[:, None]


# --- overlay assembly ------------------------------------------------------------------------


@dataclass
class StrokeList:
    """Accumulates strokes, then packs them into an Overlay."""

    kind: str
    points: list[np.ndarray] = field(default_factory=list)
    width: list[np.ndarray] = field(default_factory=list)
    alpha: list[np.ndarray] = field(default_factory=list)
    frame: list[int] = field(default_factory=list)
    depth: list[int] = field(default_factory=list)
    color: list[tuple[float, float, float]] = field(default_factory=list)
    filled: list[bool] = field(default_factory=list)

    def add(self, points, width, alpha, frame, depth, color, filled=False) -> None:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        n = len(points)
        self.points.append(points)
        self.width.append(np.broadcast_to(np.asarray(width, dtype=np.float64), (n,)).copy())
        self.alpha.append(np.clip(np.broadcast_to(np.asarray(alpha, float), (n,)), 0, 1).copy())
        self.frame.append(int(frame))
        self.depth.append(int(depth))
        self.color.append(tuple(float(c) for c in color))
        self.filled.append(bool(filled))

    def to_overlay(self, meta: dict | None = None) -> Overlay:
        counts = [len(p) for p in self.points]
        return Overlay(
            kind=self.kind,
            points=np.concatenate(self.points) if self.points else np.zeros((0, 2)),
            offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            frame=np.array(self.frame, dtype=np.int64),
            depth=np.array(self.depth, dtype=np.int64),
            width=np.concatenate(self.width) if self.width else np.zeros(0),
            alpha=np.concatenate(self.alpha) if self.alpha else np.zeros(0),
            color=np.array(self.color, dtype=np.float64).reshape(-1, 3),
            filled=np.array(self.filled, dtype=bool),
            meta=dict(meta or {}),
        )


def _selected_parts(doll: Doll, parts: list[str]) -> list[str]:
    if not parts:
        return doll.names
    unknown = [p for p in parts if p not in doll.names]
    if unknown:
        raise NodeError(f"parts {unknown}: not in the doll (its parts: {doll.names})")
    return list(parts)


# --- streak-lines ----------------------------------------------------------------------------


class StreakParams(BaseModel):
    length_frames: int = Field(
        8,
        ge=1,
        le=120,
        description="how far back each streak traces the path",
        json_schema_extra={"unit": "frames"},
    )
    count: int = Field(
        3,
        ge=1,
        le=16,
        description="streak-lines per moving part and frame",
        json_schema_extra={"unit": "1"},
    )
    spacing: float = Field(
        9.0,
        gt=1,
        le=200,
        description="distance between neighbouring streaks along the trailing edge",
        json_schema_extra={"unit": "px"},
    )
    width: float = Field(
        3.0,
        gt=0,
        le=40,
        description="stroke width at the head (next to the part)",
        json_schema_extra={"unit": "px"},
    )
    taper: float = Field(
        0.8,
        ge=0,
        le=1,
        description="width lost from head to tail (1 = tapers to a point)",
        json_schema_extra={"unit": "1"},
    )
    opacity: float = Field(
        0.85, ge=0, le=1, description="opacity at the head", json_schema_extra={"unit": "1"}
    )
    fade: float = Field(
        1.0,
        ge=0,
        le=1,
        description="opacity lost from head to tail (1 = fades out)",
        json_schema_extra={"unit": "1"},
    )
    color: tuple[float, float, float] = Field(
        (40.0, 40.0, 40.0),
        description="stroke colour, BGR 0..255",
        json_schema_extra={"unit": "BGR"},
    )
    min_speed: float = Field(
        60.0,
        ge=0,
        le=1e5,
        description="trailing points slower than this draw no streak",
        json_schema_extra={"unit": "px/s"},
    )
    gap: float = Field(
        3.0,
        ge=0,
        le=100,
        description="blank length between the part's edge and the streak's head",
        json_schema_extra={"unit": "px"},
    )
    stagger: float = Field(
        0.35,
        ge=0,
        le=0.9,
        description="outer streaks are shorter by up to this fraction (hand-drawn look)",
        json_schema_extra={"unit": "1"},
    )
    smoothing: float = Field(
        3.0,
        ge=0,
        le=50,
        description="Gaussian smoothing of each traced path (removes pose jitter)",
        json_schema_extra={"unit": "px"},
    )
    min_length: float = Field(
        8.0,
        ge=0,
        le=500,
        description="streaks shorter than this (after the gap) are dropped",
        json_schema_extra={"unit": "px"},
    )
    parts: list[str] = Field(
        default_factory=list,
        description="parts that get streaks (empty = every part)",
        json_schema_extra={"unit": "part names"},
    )


def _pick_streak_anchors(
    eligible: np.ndarray, score: np.ndarray, count: int, previous: int | None = None
) -> tuple[list[int], int | None]:
    """A contiguous run (cyclic) of up to ``count`` eligible contour samples around the best one.

    ``previous`` (last frame's seed) is kept while it stays eligible and nearly as good (hysteresis:
    streaks do not hop between samples of equal merit from frame to frame).
    """
    if not eligible.any():
        return [], None
    n = len(eligible)
    best = int(np.argmax(np.where(eligible, score, -np.inf)))
    if previous is not None and eligible[previous] and score[previous] >= 0.85 * score[best]:
        best = previous
    chosen = [best]
    lo, hi = best, best
    while len(chosen) < min(count, n):
        left, right = (lo - 1) % n, (hi + 1) % n
        candidates = [
            (score[i], i, side)
            for i, side in ((left, "l"), (right, "r"))
            if eligible[i] and i not in chosen
        ]
        if not candidates:
            break
        _, i, side = max(candidates)
        chosen.append(i)
        if side == "l":
            lo = i
        else:
            hi = i
    # order along the contour, so stagger is symmetric about the middle of the run
    offsets = [((i - lo) % n) for i in chosen]
    return [i for _, i in sorted(zip(offsets, chosen, strict=True))], best


def streak_overlay(doll: Doll, pose: PoseTrajectory, params: StreakParams) -> Overlay:
    """Streak-lines for every row of ``pose``: world paths of trailing points, tapering, fading."""
    motion = fine_motion(doll, pose, substeps=4)
    strokes = StrokeList("streaks")
    sub = motion.substeps
    for name in _selected_parts(doll, params.parts):
        part = doll.part(name)
        anchors_local = resample_closed(part.polygon, params.spacing)
        centre = part.polygon.mean(axis=0)
        radius = max(float(np.linalg.norm(part.polygon - centre, axis=1).max()), 1e-6)
        step = min(2.0, 0.25 * params.spacing)
        seed: int | None = None
        previous: list[int] = []
        for row in range(1, len(pose)):
            v_world = motion.velocity(name, anchors_local, row)
            R = motion.R[name][row * sub]
            v_local = v_world @ R  # R^T v for each row vector
            speed = np.linalg.norm(v_world, axis=1)
            trailing = trailing_mask(anchors_local, v_local, part.polygon, step)
            eligible = trailing & (speed >= max(params.min_speed, 1e-9))
            if not eligible.any():
                seed, previous = None, []
                continue
            # fastest first; among equals (a translating part) the most backward point
            direction = v_local / np.maximum(speed, 1e-12)[:, None]
            backness = -np.einsum("ij,ij->i", anchors_local - centre, direction) / radius
            score = speed / max(speed.max(), 1e-12) + 0.25 * backness
            kept = seed
            anchors, seed = _pick_streak_anchors(eligible, score, params.count, seed)
            if seed == kept and previous and all(eligible[i] for i in previous):
                anchors = previous  # same seed, same lines: no hopping between neighbours
            previous = anchors
            middle = (len(anchors) - 1) / 2
            for order, k in enumerate(anchors):
                rank = abs(order - middle) / max(middle, 1)
                frames_back = params.length_frames * (1 - params.stagger * rank)
                first = max(0, int(round((row - frames_back) * sub)))
                fine = np.arange(row * sub, first - 1, -1)  # head (now) to tail (past)
                if len(fine) < 2:
                    continue
                path = motion.points(name, anchors_local[k : k + 1], fine)[:, 0]
                path = resample_open(path, 1.5)
                path = smooth_open(path, params.smoothing / 1.5)
                path = cut_at_reversal(path)
                arc = np.concatenate(
                    [[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
                )
                if arc[-1] - params.gap < max(params.min_length, 1.0):
                    continue
                # drop the first `gap` px exactly: resample from arc = gap to the tail
                s_new = np.arange(params.gap, arc[-1] - 0.5, 1.5)
                s_new = np.append(s_new, arc[-1])
                path = np.stack([np.interp(s_new, arc, path[:, i]) for i in range(2)], axis=1)
                arc = s_new - params.gap
                u = arc / max(arc[-1], 1e-9)  # 0 at the head, 1 at the tail
                width = params.width * (1 - params.taper * u)
                # ease in over the first few px so the head does not start with a hard edge
                ease = np.clip(arc / max(2 * params.width, 1e-9), 0, 1)
                alpha = params.opacity * (1 - params.fade * u) * (0.4 + 0.6 * ease)
                strokes.add(path, np.maximum(width, 0.3), alpha, row, part.depth, params.color)
    return strokes.to_overlay({"cue": "streaks", "start_frame": int(pose.start_frame)})


# --- ghosting --------------------------------------------------------------------------------


class GhostParams(BaseModel):
    mode: Literal["trailing_edge", "silhouette", "outline"] = Field(
        "trailing_edge",
        description="echo the trailing edge (a stroke), the filled silhouette, or its outline",
        json_schema_extra={"unit": "choice"},
    )
    spacing: int = Field(
        2, ge=1, le=60, description="frames between echoes", json_schema_extra={"unit": "frames"}
    )
    count: int = Field(
        4, ge=1, le=30, description="echoes per part", json_schema_extra={"unit": "1"}
    )
    opacity: float = Field(
        0.6,
        ge=0,
        le=1,
        description="opacity of the first (newest) echo",
        json_schema_extra={"unit": "1"},
    )
    decay: float = Field(
        0.6,
        ge=0,
        le=1,
        description="each older echo keeps this fraction of the previous opacity",
        json_schema_extra={"unit": "1"},
    )
    width: float = Field(
        2.5,
        gt=0,
        le=40,
        description="stroke width of edge and outline echoes",
        json_schema_extra={"unit": "px"},
    )
    color: tuple[float, float, float] = Field(
        (200.0, 200.0, 200.0),
        description="echo colour, BGR 0..255",
        json_schema_extra={"unit": "BGR"},
    )
    min_speed: float = Field(
        60.0,
        ge=0,
        le=1e5,
        description="a part echoes only where some point moves this fast",
        json_schema_extra={"unit": "px/s"},
    )
    smoothing: float = Field(
        4.0,
        ge=0,
        le=50,
        description="Gaussian smoothing along a trailing-edge echo (softens outline steps)",
        json_schema_extra={"unit": "px"},
    )
    edge_fraction: float = Field(
        0.5,
        ge=0,
        le=1,
        description="trailing-edge echoes keep the points moving at least this fraction of the "
        "part's fastest point",
        json_schema_extra={"unit": "1"},
    )
    parts: list[str] = Field(
        default_factory=list,
        description="parts that get echoes (empty = every part)",
        json_schema_extra={"unit": "part names"},
    )


def trailing_edge(
    motion: FineMotion,
    name: str,
    dense_local: np.ndarray,
    polygon: np.ndarray,
    row: int,
    min_speed: float,
    edge_fraction: float = 0.0,
) -> np.ndarray | None:
    """Indices into dense_local of the longest trailing run at ``row``, in contour order."""
    v_world = motion.velocity(name, dense_local, row)
    v_local = v_world @ motion.R[name][row * motion.substeps]
    speed = np.linalg.norm(v_world, axis=1)
    if speed.max() < max(min_speed, 1e-9):
        return None
    # the fast part of the edge only: a swinging rod echoes near its tip, not all along
    fast = speed >= max(0.5 * min_speed, edge_fraction * float(speed.max()))
    mask = trailing_mask(dense_local, v_local, polygon, 2.0) & fast
    runs = cyclic_runs(mask)
    if not runs:
        return None
    run = max(runs, key=len)
    return run if len(run) >= 3 else None


def ghost_overlay(doll: Doll, pose: PoseTrajectory, params: GhostParams) -> Overlay:
    """Echoes of each moving part at rows t - k*spacing, k = 1..count, opacity decaying per echo."""
    motion = fine_motion(doll, pose, substeps=1)
    strokes = StrokeList("ghosts")
    for name in _selected_parts(doll, params.parts):
        part = doll.part(name)
        dense = resample_closed(part.polygon, 2.0)
        # the edge (or silhouette) at each row, computed once and reused by every later echo
        cache: dict[int, np.ndarray | None] = {}

        def echo_points(row: int, part=part, dense=dense, name=name, cache=cache):
            if row not in cache:
                run = trailing_edge(
                    motion, name, dense, part.polygon, row, params.min_speed, params.edge_fraction
                )
                if run is None:
                    cache[row] = None
                elif params.mode == "trailing_edge":
                    edge = motion.points(name, dense[run], np.array([row]))[0]
                    # dense samples are 2 px apart; soften the outline's steps into one stroke
                    cache[row] = smooth_open(edge, params.smoothing / 2.0, anchor_head=False)
                else:
                    cache[row] = motion.points(name, part.polygon, np.array([row]))[0]
            return cache[row]

        for row in range(len(pose)):
            for k in range(1, params.count + 1):
                past = row - k * params.spacing
                if past < 0:
                    break
                pts = echo_points(past)
                if pts is None:
                    continue
                alpha = params.opacity * params.decay ** (k - 1)
                if alpha < 1e-3:
                    break
                if params.mode == "trailing_edge":
                    u = np.linspace(0, 1, len(pts))
                    ends = np.clip(np.minimum(u, 1 - u) * 6, 0, 1)  # soft ends of the mark
                    strokes.add(
                        pts,
                        params.width * (0.5 + 0.5 * ends),
                        alpha * ends,
                        row,
                        part.depth,
                        params.color,
                    )
                elif params.mode == "outline":
                    closed = np.vstack([pts, pts[:1]])
                    strokes.add(closed, params.width, alpha, row, part.depth, params.color)
                else:
                    strokes.add(pts, params.width, alpha, row, part.depth, params.color, True)
    return strokes.to_overlay(
        {"cue": "ghosts", "mode": params.mode, "start_frame": int(pose.start_frame)}
    )


# --- preview drawing (docs, tests; the compositor in nodes/render.py does the real thing) -------


def draw_strokes(canvas: np.ndarray, overlay: Overlay, strokes: np.ndarray, scale: int = 4) -> None:
    """Alpha-blend the given stroke indices onto a BGR uint8 canvas in place (anti-aliased)."""
    import cv2

    h, w = canvas.shape[:2]
    shift = 2  # cv2 sub-pixel coordinates: 1/4 px
    for s in strokes:
        a, b = overlay.offsets[s], overlay.offsets[s + 1]
        pts, widths, alphas = overlay.points[a:b], overlay.width[a:b], overlay.alpha[a:b]
        if len(pts) == 0:
            continue
        pad = float(widths.max()) + 2
        x0, y0 = np.floor(pts.min(0) - pad).astype(int)
        x1, y1 = np.ceil(pts.max(0) + pad).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 <= x0 or y1 <= y0:
            continue
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        local = np.round((pts - [x0, y0]) * (1 << shift)).astype(np.int32)
        if overlay.filled[s]:
            cv2.fillPoly(mask, [local], int(round(255 * alphas.mean())), cv2.LINE_AA, shift)
        else:
            layer = np.zeros_like(mask)
            for i in range(len(pts) - 1):
                value = int(round(255 * 0.5 * (alphas[i] + alphas[i + 1])))
                thick = max(1, int(round(0.5 * (widths[i] + widths[i + 1]))))
                layer[:] = 0
                cv2.line(
                    layer, tuple(local[i]), tuple(local[i + 1]), value, thick, cv2.LINE_AA, shift
                )
                np.maximum(mask, layer, out=mask)
        a_map = (mask.astype(np.float32) / 255.0)[..., None]
        roi = canvas[y0:y1, x0:x1].astype(np.float32)
        color = np.asarray(overlay.color[s], np.float32)
        canvas[y0:y1, x0:x1] = np.clip(roi * (1 - a_map) + color * a_map, 0, 255).astype(np.uint8)


def preview_frame(
    frame: np.ndarray,
    row: int,
    doll: Doll,
    pose: PoseTrajectory,
    overlays: list[Overlay],
) -> np.ndarray:
    """Draw the overlays of ``row`` into a frame that already shows the parts at ``pose``.

    Back to front: the strokes of each depth go down, then the frame's own pixels of the parts at
    that depth are pasted back over them, so a part hides its marks and nearer parts hide farther
    marks (what the compositor does with re-rendered sprites).
    """
    import cv2

    canvas = frame.copy()
    world = world_transforms(doll, pose.values[row : row + 1], pose.columns)
    depths = sorted(
        {p.depth for p in doll.parts} | {int(d) for o in overlays for d in o.depth}, reverse=True
    )
    for depth in depths:
        for ov in overlays:
            idx = np.nonzero((ov.frame == row) & (ov.depth == depth))[0]
            draw_strokes(canvas, ov, idx)
        mask = np.zeros(frame.shape[:2], np.uint8)
        for p in doll.parts:
            if p.depth == depth:
                R, t = world[p.name]
                poly = p.polygon @ R[0].T + t[0]
                cv2.fillPoly(mask, [np.round(poly * 4).astype(np.int32)], 255, cv2.LINE_AA, 2)
        m = (mask.astype(np.float32) / 255)[..., None]
        canvas = (canvas * (1 - m) + frame * m).astype(np.uint8)
    return canvas


# --- node wrappers ---------------------------------------------------------------------------


def _check_pose(doll: Doll, pose: PoseTrajectory) -> None:
    missing = [c for c in doll.pose_columns() if c not in pose.columns]
    if missing:
        raise NodeError(f"pose has no columns {missing} for the doll's parts {doll.names}")
    if len(pose) < 2:
        raise NodeError(f"pose has {len(pose)} frame(s): motion cues need at least 2")


@node(
    "cue.streaks",
    version=1,
    params=StreakParams,
    inputs={"doll": "Doll", "pose": "PoseTrajectory"},
    outputs={"overlay": "Overlay"},
)
def run_streaks(ctx, params: StreakParams, doll: Doll, pose: PoseTrajectory) -> dict:
    """Streak-lines behind the trailing edge of every moving part (tapering, fading; by depth)."""
    _check_pose(doll, pose)
    overlay = streak_overlay(doll, pose, params)
    ctx.log(f"streaks: {len(overlay.frame)} strokes over {len(pose)} frames")
    return {"overlay": overlay}


@node(
    "cue.ghosts",
    version=1,
    params=GhostParams,
    inputs={"doll": "Doll", "pose": "PoseTrajectory"},
    outputs={"overlay": "Overlay"},
)
def run_ghosts(ctx, params: GhostParams, doll: Doll, pose: PoseTrajectory) -> dict:
    """Echoes of each moving part's trailing edge or silhouette at earlier frames, fading."""
    _check_pose(doll, pose)
    overlay = ghost_overlay(doll, pose, params)
    ctx.log(f"ghosts: {len(overlay.frame)} echoes over {len(pose)} frames")
    return {"overlay": overlay}
