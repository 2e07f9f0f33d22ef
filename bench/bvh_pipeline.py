"""The mocap walker through pipelines/bvh-walker.yaml's chain, measured against the truth per seed.

Runs tests/bvh_pipeline.py's ``run_bvh_pipeline`` (rough outlines, the far arm's on frame 8 ->
snake.fit -> track.parts -> pivot.detect -> track.hinged -> doll.build) and snake.refine on
``--seeds`` (default 0-4; the tests hold seeds 0-2), and reports per seed, against issue 4's
bounds (walkers: 1.5 deg and 2.5 px RMS over found frames, joints within 2 px or 2% of the
child's length, IoU >= 0.90 for parts at least half visible on their outline's frame):

- per part: frames found, angle and vertex RMS over them (the tracked polygon against its
  outline's-frame polygon carried by the true motion), the joint's median distance from the
  truth over the child's found frames;
- snake IoU, fitted and refined, on the part's outline frame, with its visible fraction there;
- the doll: parents right or not, its FK residual against the tracks it was built on,
  overlapping pairs (truth) in the wrong depth order and those doll.build reports open.

``--motion wave``: the frontal wave instead (``run_frontal_wave``: byebye_normal seen from the
front, every part outlined on frame 0, the doll rooted at the torso; tests/test_bvh_wave.py holds
seeds 0-2), written to bench/results/bvh_pipeline_wave.json.

Prints a summary per seed and writes bench/results/bvh_pipeline.json. About 40 s a seed.

    .venv/bin/python bench/bvh_pipeline.py [--seeds 0 1 2 3 4] [--motion walk|wave]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from doll_truth import overlapping_pairs  # noqa: E402
from test_hinge import far_joint_errors  # noqa: E402
from test_track import motion_errors, rms  # noqa: E402

from tests.bvh_pipeline import outline_ious, run_bvh_pipeline, run_frontal_wave  # noqa: E402
from tests.test_bvh_pipeline import motion_bound_misses  # noqa: E402

IOU_BOUND, MIN_VISIBLE = 0.90, 0.5
RUNS = {"walk": run_bvh_pipeline, "wave": run_frontal_wave}  # --motion


def measure(seed: int, workdir: Path, motion: str = "walk") -> dict:
    """The figures of one seed (see the module docstring)."""
    started = time.perf_counter()
    run = RUNS[motion](ROOT.parent / "shared" / "data", workdir, seed)
    fitted, refined, shown = outline_ious(run)
    joints = far_joint_errors(run.truth, run.hinged, run.doll, run.pose)
    parts = {}
    for name, (verr, aerr) in motion_errors(run.hinged, run.truth.world_polygons).items():
        joint = joints.get(name)
        parts[name] = {
            "found": int(len(aerr)),
            "angle_rms_deg": round(rms(aerr), 2) if len(aerr) else None,
            "vertex_rms_px": round(rms(verr), 2) if len(aerr) else None,
            "joint_px": round(joint[0], 2) if joint else None,
            "joint_bound_px": round(joint[1], 2) if joint else None,
            "iou_fitted": round(fitted[name], 3),
            "iou_refined": round(refined[name], 3),
            "visible": round(shown[name], 2),
        }
    true_depth = {p.name: p.depth for p in run.truth.doll.parts}
    depth = run.doll_report["depth"]
    pairs = [(a, b) for a, b in overlapping_pairs(run.truth) if a in depth and b in depth]
    wrong = [
        [a, b]
        for a, b in pairs
        if np.sign(depth[a] - depth[b]) != np.sign(true_depth[a] - true_depth[b])
    ]
    return {
        "seed": seed,
        "parts": parts,
        "parents_right": {p.name: p.parent for p in run.doll.parts}
        == {p.name: p.parent for p in run.truth.doll.parts},
        "dropped": run.doll_report["dropped"],
        "fk_residual_px": round(run.doll_report["fk_residual_px"]["rms"], 3),
        "overlapping_pairs": len(pairs),
        "depth_wrong": wrong,
        "depth_reported_open": [list(p) for p in run.doll_report["depth_unordered"]],
        "over_motion_bounds": list(motion_bound_misses(run.truth, run.hinged)),
        "joints_over_bound": [
            n for n, p in parts.items() if p["joint_px"] and p["joint_px"] > p["joint_bound_px"]
        ],
        "iou_below_bound": [
            n
            for n, p in parts.items()
            if p["visible"] >= MIN_VISIBLE and p["iou_refined"] < IOU_BOUND
        ],
        "seconds": round(time.perf_counter() - started, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--motion", choices=sorted(RUNS), default="walk")
    parser.add_argument("--out", type=Path, help="default bench/results/bvh_pipeline[_wave].json")
    args = parser.parse_args()
    suffix = "" if args.motion == "walk" else f"_{args.motion}"
    args.out = args.out or ROOT / "bench" / "results" / f"bvh_pipeline{suffix}.json"
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            r = measure(seed, Path(tmp) / str(seed), args.motion)
            results.append(r)
            print(
                f"seed {seed}: parents {'right' if r['parents_right'] else 'WRONG'}, dropped "
                f"{r['dropped']}; depth wrong {len(r['depth_wrong'])} of "
                f"{r['overlapping_pairs']} {r['depth_wrong']}, open {r['depth_reported_open']}; "
                f"over the motion bounds {r['over_motion_bounds']}; joints over "
                f"{r['joints_over_bound']}; IoU below 0.90 {r['iou_below_bound']}; doll FK "
                f"residual {r['fk_residual_px']} px RMS ({r['seconds']} s)"
            )
            far = {
                n: r["parts"][n]
                for n in ("thigh_L", "shin_L", "foot_L", "upper_arm_L", "forearm_L")
            }
            for name, p in far.items():
                print(
                    f"    {name:12s} found {p['found']:2d}  {p['angle_rms_deg']} deg  "
                    f"{p['vertex_rms_px']} px  joint {p['joint_px']} px  IoU {p['iou_fitted']} -> "
                    f"{p['iou_refined']} (visible {p['visible']})"
                )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {"machine": platform.platform(), "motion": args.motion, "seeds": results}, indent=1
        )
        + "\n"
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
