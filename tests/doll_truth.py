"""PartTracks built from synth.figure's exact truth, with noise: isolates pivot.detect and
doll.build from the tracker. Each frame's transform is the least-squares similarity from the
jittered first-frame polygon to the jittered frame-t polygon (vertex jitter ``noise_px``);
occlusion votes come from the truth depth wherever two parts' true polygons overlap.
"""

from __future__ import annotations

import numpy as np

from nodes.pivots import signed_distance
from nodes.rigid import fit_similarity
from nodes.synth import SynthParams, figure_truth
from nodes.types import GroundTruth, PartTracks


def _overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Do two polygons' areas overlap? (vertex inside the other, or edge midpoint inside)."""
    dense_p = np.concatenate([p, (p + np.roll(p, -1, 0)) / 2])
    dense_q = np.concatenate([q, (q + np.roll(q, -1, 0)) / 2])
    a = signed_distance(np.broadcast_to(q, (len(dense_p),) + q.shape), dense_p) < -0.5
    b = signed_distance(np.broadcast_to(p, (len(dense_q),) + p.shape), dense_q) < -0.5
    return bool(a.any() or b.any())


def overlapping_pairs(truth: GroundTruth, step: int = 5) -> list[tuple[str, str]]:
    names = truth.doll.names
    T = len(truth.pose)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            pa, pb = truth.world_polygons[a], truth.world_polygons[b]
            if any(_overlap(pa[t], pb[t]) for t in range(0, T, step)):
                out.append((a, b))
    return out


def tracks_from_truth(
    truth: GroundTruth, noise_px: float = 0.5, seed: int = 0, size: tuple[int, int] = (640, 480)
) -> PartTracks:
    rng = np.random.default_rng(seed)
    names = truth.doll.names
    T = len(truth.pose)
    reference, transforms = {}, {}
    for n in names:
        poly = truth.world_polygons[n]
        ref = poly[0] + rng.normal(0, noise_px, poly[0].shape)
        A = np.stack(
            [
                fit_similarity(ref, poly[t] + rng.normal(0, noise_px, poly[t].shape))
                for t in range(T)
            ]
        )
        A[0] = [[1, 0, 0], [0, 1, 0]]
        reference[n], transforms[n] = ref, A
    depth = {p.name: p.depth for p in truth.doll.parts}
    occ = np.zeros((len(names), len(names)))
    for a, b in overlapping_pairs(truth):
        i, j = names.index(a), names.index(b)
        front, back = (i, j) if depth[a] < depth[b] else (j, i)
        occ[front, back] += T
    return confident_tracks(reference, transforms, occ, truth.pose.fps, size)


def confident_tracks(
    reference: dict,
    transforms: dict,
    occlusion: np.ndarray,
    fps: float,
    size: tuple[int, int],
    lost: dict | None = None,
) -> PartTracks:
    """PartTracks of given poses, every part found (50 inliers, confidence 1) unless ``lost``."""
    names = list(reference)
    T = len(next(iter(transforms.values())))
    return PartTracks(
        names=names,
        reference=reference,
        transforms=transforms,
        inliers={n: np.full(T, 50) for n in names},
        confidence={n: np.ones(T) for n in names},
        lost=lost or {n: np.zeros(T, bool) for n in names},
        occlusion=occlusion,
        fps=fps,
        size=size,
    )


def truth_and_tracks(figure: str, frames: int = 120, noise_px: float = 0.5, seed: int = 0, **kw):
    params = SynthParams(figure=figure, frames=frames, seed=seed, **kw)
    truth = figure_truth(params)
    return truth, tracks_from_truth(truth, noise_px, seed, (params.width, params.height))


def child_length(truth: GroundTruth, name: str) -> float:
    """Largest distance from a part's joint to its polygon's vertices (px), frame 0."""
    poly = truth.world_polygons[name][0]
    pivot = truth.world_pivots[name][0]
    return float(np.linalg.norm(poly - pivot, axis=1).max())
