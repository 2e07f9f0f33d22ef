"""How much do the bvh walker's far-side results move with the codec's noise alone?

Renders the mocap walker (tests' clips: 640x480, 60 frames, noise 3) on ``--seeds`` and encodes
each twice: with nodes/video.py's libx264 settings (2 threads) and with 1 thread, which gives
other valid bytes for the same frames (docs/architecture.md "Codecs"). On each: track.parts ->
pivot.detect -> track.hinged, then per far-side part the frames found, the angle RMS (deg) and
vertex RMS (px) over them, and the hinge's parent. Measured 20 Dec: the 1-thread encodes fail 9
tests (docs/hinge.md "Fragile to the codec"). Prints a table and writes
bench/results/codec_robustness.json. About 40 s a clip.

    .venv/bin/python bench/codec_robustness.py [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from codec_noise import encoder_threads  # noqa: E402
from test_track import bvh_walker_tracks, errors, rms  # noqa: E402

from nodes.hinge import HingeParams, hinge_parts  # noqa: E402
from nodes.pivot_params import PivotParams  # noqa: E402
from nodes.pivots import detect_pivots  # noqa: E402

FAR = ("thigh_L", "shin_L", "foot_L", "upper_arm_L", "forearm_L")


def far_side(seed: int, threads: int, workdir: Path) -> dict:
    encoder_threads(threads)
    clip, truth, tracks = bvh_walker_tracks(ROOT.parent / "shared" / "data", workdir, seed)
    graph = detect_pivots(tracks, PivotParams())
    hinged, _graph, report = hinge_parts(
        lambda a, b: clip.frames(a, b), tracks, graph, HingeParams()
    )
    err = errors(hinged, truth.world_polygons, use="found")
    return {
        name: {
            "found": round(float(1 - hinged.lost[name].mean()), 3),
            "angle_rms_deg": round(rms(err[name][1]), 2) if (~hinged.lost[name]).any() else None,
            "vertex_rms_px": round(rms(err[name][0]), 2) if (~hinged.lost[name]).any() else None,
            "hinged_on": report["hinged"].get(name, {}).get("parent"),
        }
        for name in FAR
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            for threads in (2, 1):
                parts = far_side(seed, threads, Path(tmp) / f"{seed}_{threads}")
                results.append({"seed": seed, "encoder_threads": threads, "parts": parts})
                cells = "  ".join(
                    f"{n} {p['found']:.0%} {p['angle_rms_deg']} deg on {p['hinged_on']}"
                    for n, p in parts.items()
                )
                print(f"seed {seed}, {threads} thread(s): {cells}", flush=True)
    encoder_threads(2)
    path = ROOT / "bench" / "results" / "codec_robustness.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"bench": "codec_robustness", "results": results}, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
