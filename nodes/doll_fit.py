"""The doll's pose fitted to its parts' tracked polygons: per frame, the root's position and every
joint angle that put the doll's polygons (forward kinematics) nearest the tracked ones.

Coordinates: image px, radians; pose columns as nodes/kinematics.py's (``root.x``, ``root.y``,
``<part>.theta``, each angle relative to the parent's). Each part's tracked pose carries its own
error to its joints, so a pose that takes every part's world angle from its own track and places
it at its parent's joint adds its ancestors' errors to its position (the real walk's near foot, at
the end of torso -> thigh -> shin); the least-squares pose spreads them over the chain.
"""

from __future__ import annotations

import numpy as np

from nodes.geometry import bbox_diagonal
from nodes.kinematics import Doll, world_transforms

MAX_ITERATIONS = 50  # Levenberg-Marquardt steps (Huber re-weighted), at most ...
CONVERGED_PX = 0.01  # ... until no vertex-scaled step is larger (px; angles x the part's size)
HUBER_PX = 3.0  # a vertex further than this from its tracked place counts linearly, not squared
PRIOR_WEIGHT = 0.01  # pull to the start pose, per px (angles: x the part's size)


def _perp(v: np.ndarray) -> np.ndarray:
    """The derivative of a point at offset ``v`` (..., 2) from a rotation's centre: (-y, x)."""
    return np.stack([-v[..., 1], v[..., 0]], -1)


def fit_pose(
    doll: Doll,
    values: np.ndarray,
    columns: list[str],
    tracked: dict[str, np.ndarray],
    valid: dict[str, np.ndarray],
    fixed: frozenset[str] | set[str] = frozenset(),
) -> np.ndarray:
    """Pose values (T, D) minimising, frame by frame, the distance of each tracked part's doll
    polygon from its tracked polygon (``tracked``: name -> (T, K, 2) px, used where ``valid``);
    every part weighs the same (its vertices 1/K each), Huber beyond HUBER_PX, and a weak pull
    (PRIOR_WEIGHT) to ``values``, the start, keeps the columns no tracked part pins (a lost part
    with no tracked part below it) where they were. ``fixed``: columns left as they are (the
    root's position when it hangs from the world)."""
    values = np.asarray(values, float)
    T = len(values)
    free = [i for i, c in enumerate(columns) if c not in fixed]
    parts = [p for p in doll.parts if np.asarray(valid[p.name], bool).any()]
    if not free or not parts:
        return values.copy()
    below = {p.name: {p.name} for p in doll.parts}  # each part's subtree
    for p in reversed(doll.parts):
        if p.parent is not None:
            below[p.parent] |= below[p.name]
    size = {p.name: max(bbox_diagonal(p.polygon), 1.0) for p in doll.parts}
    # per free column: the part whose angle it is (None: root.x / root.y)
    turns = [columns[i][: -len(".theta")] if columns[i].endswith(".theta") else None for i in free]
    scale = np.array([1.0 if q is None else size[q] for q in turns])
    prior = PRIOR_WEIGHT**2 * scale**2

    def residuals(x: np.ndarray):
        """Per fitted part: (vertices (T, K, 2), their offsets from the tracked ones, weights
        (T, K): 1/K where tracked), and the world transforms."""
        world = world_transforms(doll, x, columns)
        out = []
        for p in parts:
            on = np.asarray(valid[p.name], bool)
            R, t = world[p.name]
            pts = np.einsum("tij,kj->tki", R, p.polygon) + t[:, None]
            r = pts - np.where(on[:, None, None], tracked[p.name], pts)
            out.append((p, pts, r, np.repeat(on[:, None] / len(p.polygon), len(p.polygon), 1)))
        return out, world

    def evaluate(x: np.ndarray):
        """(T,) Huber cost of each frame, with the pull to the start; and ``residuals(x)``."""
        terms, world = residuals(x)
        cost = 0.5 * np.sum(prior * (x[:, free] - values[:, free]) ** 2, 1)
        for _, _, r, w in terms:
            e = np.linalg.norm(r, axis=-1)
            huber = np.where(e <= HUBER_PX, 0.5 * e**2, HUBER_PX * (e - 0.5 * HUBER_PX))
            cost += np.sum(w * huber, 1)
        return cost, terms, world

    x = values.copy()
    damping = np.full(T, 1e-3)  # Levenberg-Marquardt, per frame
    cost, terms, world = evaluate(x)
    for _ in range(MAX_ITERATIONS):
        H = np.zeros((T, len(free), len(free)))
        g = np.zeros((T, len(free)))
        for p, pts, r, w in terms:
            e = np.linalg.norm(r, axis=-1)
            w = w * np.minimum(1.0, HUBER_PX / np.maximum(e, 1e-9))  # Huber as re-weighting
            J = np.zeros(pts.shape + (len(free),))  # (T, K, 2, F)
            for k, q in enumerate(turns):
                if q is None:  # root.x moves every vertex along x, root.y along y
                    J[..., 0 if columns[free[k]] == "root.x" else 1, k] = 1.0
                elif p.name in below[q]:
                    J[..., k] = _perp(pts - world[q][1][:, None])
            H += np.einsum("tk,tkdi,tkdj->tij", w, J, J)
            g += np.einsum("tk,tkdi,tkd->ti", w, J, r)
        H += np.eye(len(free)) * prior
        g += prior * (x[:, free] - values[:, free])
        lm = H + damping[:, None, None] * (
            np.eye(len(free)) * np.diagonal(H, axis1=1, axis2=2)[:, None]
        )
        step = np.linalg.solve(lm, g[..., None])[..., 0]
        trial = x.copy()
        trial[:, free] -= step
        trial_cost, trial_terms, trial_world = evaluate(trial)
        better = trial_cost <= cost
        x[better] = trial[better]
        cost = np.where(better, trial_cost, cost)
        # the accepted frames' FK is the trial's: kept, not computed again next step
        on = better[:, None, None]
        terms = [
            (p, np.where(on, tp, pts), np.where(on, tr, r), w)
            for (p, pts, r, w), (_, tp, tr, _) in zip(terms, trial_terms, strict=True)
        ]
        world = {
            n: (np.where(on, trial_world[n][0], R), np.where(better[:, None], trial_world[n][1], t))
            for n, (R, t) in world.items()
        }
        damping = np.where(better, damping / 3, damping * 4)
        # a frame whose step was refused takes a shorter one next time (more damping)
        if np.all(np.abs(step * scale).max(1) < CONVERGED_PX):
            break
    return x
