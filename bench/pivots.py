"""Benchmark pivot.detect's two methods (the paper's SVD, the global least squares): accuracy and
time.

Tracks come from synth.figure's truth with vertex jitter (tests/doll_truth.py) at several noise
levels, so the pivot stage is measured alone. Per figure, method and noise: the worst joint's
median pivot error (px) over frames, the bound max(2 px, 2% of the child's length), whether
doll.build recovers the hierarchy exactly, and the seconds per pivot.detect call. Prints a table;
writes bench/results/pivots.json.

    .venv/bin/python bench/pivots.py [--frames 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from doll_truth import child_length, truth_and_tracks  # noqa: E402

from nodes.doll import DollParams, build_doll  # noqa: E402
from nodes.kinematics import world_pivots  # noqa: E402
from nodes.pivot_params import PivotParams  # noqa: E402
from nodes.pivots import detect_pivots  # noqa: E402

FIGURES = ["metronome", "pendulum", "contraption", "lamp", "walker"]


def measure(figure: str, method: str, noise: float, frames: int, repeats: int, seed: int) -> dict:
    truth, tracks = truth_and_tracks(figure, frames=frames, noise_px=noise, seed=seed)
    params = PivotParams(method=method)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        graph = detect_pivots(tracks, params)
        times.append(time.perf_counter() - t0)
    row = {
        "figure": figure,
        "method": method,
        "noise_px": noise,
        "frames": frames,
        "seconds": float(np.median(times)),
        "parts": len(tracks.names),
    }
    try:
        doll, pose, report = build_doll(tracks, graph, DollParams())
    except Exception as exc:  # a failed build is a result here, not a crash
        row.update(hierarchy_ok=False, error=str(exc)[:200])
        return row
    true_parent = {p.name: p.parent for p in truth.doll.parts}
    est = world_pivots(doll, pose)
    errors, ratios = {}, []
    for name, true in truth.world_pivots.items():
        err = float(np.median(np.linalg.norm(est[name] - true, axis=1))) if name in est else np.inf
        bound = max(2.0, 0.02 * child_length(truth, name))
        errors[name] = round(err, 3)
        ratios.append(err / bound)
    row.update(
        hierarchy_ok=report["parents"] == true_parent,
        pivot_err_px=errors,
        worst_err_px=max(errors.values()),
        worst_err_over_bound=float(max(ratios)),
        fk_rms_px=report["fk_residual_px"]["rms"],
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    args = ap.parse_args()
    rows = []
    print(
        f"{'figure':12s} {'method':7s} {'noise':>5s} {'worst px':>9s} {'/bound':>7s} "
        f"{'tree':>5s} {'ms':>8s}"
    )
    for figure in FIGURES:
        for noise in args.noise:
            for method in ("svd", "global"):
                r = measure(figure, method, noise, args.frames, args.repeats, seed=11)
                rows.append(r)
                print(
                    f"{figure:12s} {method:7s} {noise:5.1f} {r.get('worst_err_px', np.inf):9.2f} "
                    f"{r.get('worst_err_over_bound', np.inf):7.2f} "
                    f"{'ok' if r['hierarchy_ok'] else 'WRONG':>5s} {1000 * r['seconds']:8.1f}"
                )
    summary = {}
    for method in ("svd", "global"):
        mine = [r for r in rows if r["method"] == method]
        summary[method] = {
            "median_worst_err_px": float(np.median([r.get("worst_err_px", np.inf) for r in mine])),
            "max_err_over_bound": float(max(r.get("worst_err_over_bound", np.inf) for r in mine)),
            "hierarchy_ok": int(sum(r["hierarchy_ok"] for r in mine)),
            "cases": len(mine),
            "median_ms": float(1000 * np.median([r["seconds"] for r in mine])),
        }
    print(json.dumps(summary, indent=1))
    out = ROOT / "bench" / "results" / "pivots.json"
    out.parent.mkdir(parents=True, exist_ok=True)

    def finite(v):
        return None if isinstance(v, float) and not np.isfinite(v) else v

    rows = [{k: finite(v) for k, v in r.items()} for r in rows]
    summary = {m: {k: finite(v) for k, v in d.items()} for m, d in summary.items()}
    out.write_text(
        json.dumps(
            {"frames": args.frames, "rows": rows, "summary": summary}, indent=1, sort_keys=True
        )
        + "\n"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
