"""A world pivot from the arc of a part's centroid (pivot.detect's ``arc``): a circle fitted to
the centroid path (Kasa, then Gauss-Newton) and the world edge it gives, for a bob that spins on
its string or is too smooth to show its rotation. First-frame image px; angles in radians."""

from __future__ import annotations

import numpy as np

from nodes.geometry import polygon_centroid
from nodes.pivot_params import PivotParams
from nodes.transforms import (
    apply_transforms,
    transform_angles,
)
from nodes.types import WORLD


def fit_circle(points: np.ndarray, iterations: int = 20) -> dict:
    """Least-squares circle through points (N, 2) px: Kasa's algebraic fit, then Gauss-Newton on the
    geometric residuals |p - c| - r.

    Returns {"centre" (2,) px, "radius" px, "rms_px" (geometric residual), "radius_se" (standard
    error of the radius, px), "ok" (finite and well posed)}. Points are centred and scaled first.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    out = {"centre": np.full(2, np.nan), "radius": np.nan, "rms_px": np.inf, "radius_se": np.inf}
    out["ok"] = False
    if len(p) < 4:
        return out
    m = p.mean(0)
    s = float(np.sqrt(((p - m) ** 2).sum(1).mean()))
    if s < 1e-9:
        return out
    q = (p - m) / s
    M = np.c_[q, np.ones(len(q))]
    D, E, F = np.linalg.lstsq(M, -(q**2).sum(1), rcond=None)[0]
    c = np.array([-D / 2, -E / 2])
    r = float(np.sqrt(max(c @ c - F, 1e-12)))
    J = np.zeros((len(q), 3))
    for _ in range(iterations):
        d = q - c
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        res = dist - r
        J[:, :2] = -d / dist[:, None]
        J[:, 2] = -1.0
        step = np.linalg.lstsq(J, -res, rcond=None)[0]
        c, r = c + step[:2], r + float(step[2])
        if np.abs(step).max() < 1e-10 * max(r, 1.0):
            break
    d = q - c
    dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    res = dist - r
    J[:, :2], J[:, 2] = -d / dist[:, None], -1.0
    dof = max(len(q) - 3, 1)
    sigma2 = float(res @ res) / dof
    try:
        cov = np.linalg.inv(J.T @ J) * sigma2
        se = float(np.sqrt(max(cov[2, 2], 0.0))) * s
    except np.linalg.LinAlgError:
        se = np.inf
    centre, radius = c * s + m, abs(r) * s
    ok = bool(np.isfinite(centre).all() and np.isfinite(radius) and radius > 0)
    out.update(
        centre=centre,
        radius=radius,
        rms_px=float(np.sqrt(np.mean(res**2))) * s,
        radius_se=se,
        ok=ok,
    )
    return out


def arc_angles(path: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Angle (rad, unwrapped, relative to the first sample) of each path point (T, 2) about centre,
    in the image's sense of rotation (kinematics.rotation: positive turns x towards y)."""
    d = np.asarray(path, dtype=np.float64) - centre
    psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return psi - psi[0]


def centroid_path(A: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The part's first-frame area centroid carried through every transform of A: (T, 2) px."""
    return apply_transforms(A, polygon_centroid(ref)[None])[:, 0]


def world_arc(A: np.ndarray, ref: np.ndarray, params: PivotParams) -> dict:
    """World pivot of a part as the centre of the circle its centroid travels (tracked frames only).

    A: (T, 2, 3) the part's transforms on its tracked frames; ref: its first-frame polygon.
    Accepted when the radius varies by at most ``circle_tolerance`` (std / mean), the arc sweeps at
    least ``min_arc`` deg, and the radius is determined within ``circle_tolerance`` (its
    standard error over the radius: the arc is long enough to condition the fit). Also compares
    the part's own tracked rotation phi(t) with the arc's angle psi(t): ``rotation_agrees`` when
    RMS(phi - psi) <= ``arc_agreement`` x the arc's swept angle (a rigid pendulum; a bob that
    spins on its string, or whose smooth surface gives no rotation to track, disagrees).
    """
    path = centroid_path(A, ref)
    fit = fit_circle(path)
    out = {"accepted": False, "why": "", "centre": None, "radius_px": None, "radius_spread": None}
    out.update(swept_deg=0.0, rms_px=None, rotation_vs_arc_deg=None, rotation_agrees=None)
    if not fit["ok"]:
        out["why"] = "its centroid's path fits no circle (it does not move)"
        return out
    centre, radius = fit["centre"], fit["radius"]
    r = np.linalg.norm(path - centre, axis=1)
    spread = float(r.std() / radius)
    psi = arc_angles(path, centre)
    phi = transform_angles(A)
    phi = phi - phi[0]
    swept = float(np.degrees(psi.max() - psi.min()))
    diff = float(np.degrees(np.sqrt(np.mean((phi - psi) ** 2))))
    out.update(
        centre=centre,
        radius_px=radius,
        radius_spread=spread,
        swept_deg=swept,
        rms_px=fit["rms_px"],
        radius_se_px=fit["radius_se"],
        rotation_vs_arc_deg=diff,
        rotation_agrees=bool(diff <= params.arc_agreement * max(swept, 1e-9)),
    )
    reasons = []
    if spread > params.circle_tolerance:
        reasons.append(
            f"its centroid's distance to the arc's centre varies by {100 * spread:.1f}% "
            f"(circle_tolerance {100 * params.circle_tolerance:g}%)"
        )
    if swept < params.min_arc:
        reasons.append(
            f"its centroid sweeps only {swept:.1f} deg of arc (min_arc {params.min_arc:g} deg)"
        )
    if fit["radius_se"] > params.circle_tolerance * radius:
        reasons.append(
            f"the arc's radius is ill-determined ({fit['radius_se']:.0f} px standard error of "
            f"{radius:.0f} px)"
        )
    if reasons:
        out["why"] = "circle fit to its centroid: " + "; ".join(reasons)
    else:
        out["accepted"] = True
        out["why"] = (
            f"from the arc of its centroid (radius {radius:.1f} px, spread {100 * spread:.2f}%, "
            f"swept {swept:.1f} deg)"
        )
    return out


def world_edge_from_arc(edge: dict, arc: dict, b: str, params: PivotParams) -> dict:
    """Replace a world edge's estimate by the arc's centre when the arc is accepted and the
    rotation-based estimate failed or the part's rotation disagrees with the arc's angle."""
    edge["arc"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in arc.items()}
    edge["source"] = "rotation"
    use = arc["accepted"] and (not edge["accepted"] or not arc["rotation_agrees"])
    if not use:
        if not edge["accepted"] and arc["why"]:
            edge["why"] += f"; {arc['why']}"
        return edge
    centre = np.asarray(arc["centre"], float)
    rotation_pivot = edge["pivot"]
    if edge["accepted"]:
        because = "its own rotation disagrees with the arc's angle"
    else:
        because = "the rotation-based estimate failed"
    because += (
        f" (RMS difference {arc['rotation_vs_arc_deg']:.1f} deg over a {arc['swept_deg']:.1f} deg "
        f"swing; it spins or slips as it swings)"
    )
    tol = max(params.tolerance_px, params.circle_tolerance * arc["radius_px"] / 3)
    quality = max(0.0, 1 - arc["radius_spread"] / params.circle_tolerance)
    edge.update(
        source="arc",
        pivot=centre.tolist(),
        pivot_in={WORLD: centre.tolist(), b: centre.tolist()},
        rotation_pivot=rotation_pivot,
        agreement_px=None,
        residual_px=arc["rms_px"],
        radius_px=arc["radius_px"],
        radius_spread=arc["radius_spread"],
        score=float(quality / (1 + arc["rms_px"] / tol)),
        accepted=True,
        barely_rotate=False,
        why=f"pivot at ({centre[0]:.1f}, {centre[1]:.1f}) px {arc['why']}; {because}",
    )
    if edge["frames_used"] < edge["frames_total"]:
        edge["why"] += (
            f" [used {edge['frames_used']} of {edge['frames_total']} frames where it is tracked]"
        )
    return edge
