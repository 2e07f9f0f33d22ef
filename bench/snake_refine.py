"""snake.refine: IoU of each part's frame-0 polygon before and after the motion refinement.

synth.figure 640x480, 60 frames, noise sigma 3, h264 (the texture and seed as given; the bvh
walker from ../shared/data when present); snake.fit on frame 0, track.parts, snake.refine (its
defaults). IoU by exact areas against the true part polygon (visible + hidden). Prints one line
per clip (every part, before -> after; a clip with a part too plain to track is skipped and
says so) and writes bench/results/snake_refine_<texture>.json.

    .venv/bin/python bench/snake_refine.py [--figures walker lamp ...] [--seeds 0 1]
        [--bvh-seeds 0 1 2] [--texture rich]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from engine.registry import NodeError  # noqa: E402
from nodes.geometry import polygon_iou  # noqa: E402
from nodes.outline_motion import RefineParams, refine_outlines  # noqa: E402
from nodes.snake import fit_contours  # noqa: E402
from nodes.snake_geometry import visible_fractions  # noqa: E402
from nodes.snake_params import SnakeParams  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.track import TrackParams, track_parts  # noqa: E402

BVH = REPO.parent / "shared" / "data" / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"


def measure(figure: str, seed: int, texture: str, workdir: Path) -> dict:
    extra = {"bvh_path": str(BVH)} if figure == "bvh" else {"texture": texture}
    params = SynthParams(
        figure=figure,
        width=640,
        height=480,
        frames=60,
        noise_sigma=3.0,
        compression="h264",
        seed=seed,
        **extra,
    )
    video, contours, truth = synthesize(params, workdir / f"{figure}{seed}")
    polygons = fit_contours(video.frame(0), contours, SnakeParams())
    try:
        tracks = track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)
    except NodeError as error:  # sparse and flat textures: a part may have nothing to track
        return {"figure": figure, "seed": seed, "untracked": str(error)}
    t0 = time.perf_counter()
    refined, report = refine_outlines(video.frames(), tracks, RefineParams())
    seconds = time.perf_counter() - t0
    world = {n: truth.world_polygons[n][0] for n in polygons}
    depth = {p.name: p.depth for p in truth.doll.parts}
    shown = visible_fractions(world, depth, video.size)
    parts = {
        n: {
            "visible": round(float(shown[n]), 3),
            "snake": round(polygon_iou(p, world[n]), 4),
            "refined": round(polygon_iou(refined.get(n, p), world[n]), 4),
            "report": report[n],
        }
        for n, p in polygons.items()
    }
    return {"figure": figure, "seed": seed, "seconds": round(seconds, 2), "parts": parts}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument(
        "--figures", nargs="*", default=["metronome", "pendulum", "contraption", "lamp", "walker"]
    )
    parser.add_argument("--seeds", nargs="*", type=int, default=[0, 1])
    parser.add_argument("--bvh-seeds", nargs="*", type=int, default=[0, 1, 2])
    parser.add_argument("--texture", default="rich")
    args = parser.parse_args()
    cases = [(f, s) for f in args.figures for s in args.seeds]
    if BVH.exists():
        cases += [("bvh", s) for s in args.bvh_seeds]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for figure, seed in cases:
            r = measure(figure, seed, args.texture, Path(tmp))
            results.append(r)
            if "untracked" in r:
                print(f"{figure} seed {seed}: not tracked: {r['untracked'][:90]}")
                continue
            gains = [p["refined"] - p["snake"] for p in r["parts"].values()]
            print(
                f"{figure} seed {seed} ({r['seconds']:.1f} s, mean {np.mean(gains):+.4f}): "
                + "; ".join(
                    f"{n} {p['snake']:.3f}->{p['refined']:.3f}" for n, p in r["parts"].items()
                )
            )
    path = REPO / "bench" / "results" / f"snake_refine_{args.texture}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"bench": "snake.refine", "results": results}, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
