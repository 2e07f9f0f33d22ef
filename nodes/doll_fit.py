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

from nodes.kinematics import Doll, world_transforms

FIT_ITERATIONS = 6  # Gauss-Newton steps (re-weighted): the start (the tracked angles) is close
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
    T, D = values.shape
    free = [i for i, c in enumerate(columns) if c not in fixed]
    parts = doll.parts
    below = {p.name: {p.name} for p in parts}  # each part's subtree
    for p in reversed(parts):
        if p.parent is not None:
            below[p.parent] |= below[p.name]
    size = {p.name: max(float(np.linalg.norm(np.ptp(p.polygon, axis=0))), 1.0) for p in parts}
    scale = np.array([size[c[: -len(".theta")]] if c.endswith(".theta") else 1.0 for c in columns])[
        free
    ]
    prior = PRIOR_WEIGHT**2 * scale**2
    x = values.copy()
    for _ in range(FIT_ITERATIONS):
        world = world_transforms(doll, x, columns)
        H = np.zeros((T, len(free), len(free)))
        g = np.zeros((T, len(free)))
        for p in parts:
            on = np.asarray(valid[p.name], bool)
            if not on.any():
                continue
            R, t = world[p.name]
            pts = np.einsum("tij,kj->tki", R, p.polygon) + t[:, None]  # (T, K, 2)
            goal = np.where(on[:, None, None], tracked[p.name], pts)
            r = pts - goal
            dist = np.linalg.norm(r, axis=-1)
            w = on[:, None] / len(p.polygon) * np.minimum(1.0, HUBER_PX / np.maximum(dist, 1e-9))
            J = np.zeros(pts.shape + (len(free),))  # (T, K, 2, F)
            for k, col in enumerate(free):
                name = columns[col]
                if name == "root.x":
                    J[..., 0, k] = 1.0
                elif name == "root.y":
                    J[..., 1, k] = 1.0
                else:
                    q = name[: -len(".theta")]
                    if p.name in below[q]:
                        J[..., k] = _perp(pts - world[q][1][:, None])
            H += np.einsum("tk,tkdi,tkdj->tij", w, J, J)
            g += np.einsum("tk,tkdi,tkd->ti", w, J, r)
        H += np.eye(len(free)) * prior
        g += prior * (x[:, free] - values[:, free])
        x[:, free] -= np.linalg.solve(H, g[..., None])[..., 0]
    return x
