"""snake.fit IoU over seeds: the worst part per synth figure x texture x seed.

synth.figure 640x480, noise sigma 3, h264, rough outlines from ``rough_outlines`` (6-15 px loose),
frame 0, seeds 0-4; IoU of each fitted polygon against the true part polygon (visible + hidden).
The bound of issue 4 is 0.90 per part. Prints a table (worst part and IoU per case, per seed) and
writes bench/results/snake_seeds.json. Decoded frames are cached in bench/results/snake_cache/,
keyed by the synth parameters and the code hash of nodes/synth.py and the modules it imports.

The mocap walker (figure ``bvh``, dataset-1_walk_normal_001.bvh, 60 frames: the figure is placed
relative to the clip's middle, so frame 0 depends on the clip length) is measured too, seeds
``--bvh-seeds`` (0-2), per part with its visibility on frame 0 (the part's truth polygon minus the
polygons of nearer parts, ``Part.depth``); the bound counts the parts at least half visible.
Every part is outlined and fitted on frame 0 here, the far arm too (hidden there); the pipeline
(pipelines/bvh-walker.yaml) outlines the far arm on frame 8, and bench/bvh_pipeline.py measures
the outlines as it fits and refines them.

    .venv/bin/python bench/snake_seeds.py [--seeds 0 1 2 3 4] [--figures walker ...]
        [--bvh-seeds 0 1 2] [--method snake] [--out bench/results/snake_seeds.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from engine.codehash import code_hash  # noqa: E402
from nodes.geometry import polygon_iou  # noqa: E402
from nodes.snake import fit_contours  # noqa: E402
from nodes.snake_geometry import visible_fractions  # noqa: E402
from nodes.snake_params import SnakeParams  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.types import Contours  # noqa: E402

FIGURES = ("metronome", "pendulum", "contraption", "lamp", "walker")
TEXTURES = ("rich", "sparse", "flat")
BOUND = 0.90
CACHE = REPO / "bench" / "results" / "snake_cache"


def load_frame0(params: SynthParams) -> dict:
    """Frame 0 (decoded h264), rough outlines, truth polygons and depth ranks of a synth clip,
    cached as npz under a key of the parameters and synth.figure's code hash (so a synth change
    re-renders)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha1(
        params.model_dump_json().encode() + code_hash("nodes.synth").encode()
    ).hexdigest()[:16]
    path = CACHE / f"{params.figure}_{params.texture}_{params.seed}_{key}.npz"
    if not path.exists():
        with tempfile.TemporaryDirectory() as tmp:
            video, contours, truth = synthesize(params, Path(tmp))
            frame = video.frame(0)
        arrays = {"frame": frame}
        for part in truth.doll.parts:
            arrays[f"outline:{part.name}"] = contours.parts[part.name]
            arrays[f"truth:{part.name}"] = truth.world_polygons[part.name][0]
            arrays[f"depth:{part.name}"] = np.array(part.depth)
        np.savez_compressed(path, **arrays)
    data = np.load(path)
    names = [k.split(":", 1)[1] for k in data.files if k.startswith("outline:")]
    return {
        "frame": data["frame"],
        "outlines": {n: data[f"outline:{n}"] for n in names},
        "truth": {n: data[f"truth:{n}"] for n in names},
        "depth": {n: int(data[f"depth:{n}"]) for n in names},
    }


def load_case(figure: str, texture: str, seed: int) -> dict:
    """One case of the grid: 640x480, noise 3, h264, a 1-frame clip."""
    return load_frame0(
        SynthParams(
            figure=figure, frames=1, noise_sigma=3.0, texture=texture, compression="h264", seed=seed
        )
    )


BVH_PATH = REPO.parent / "shared" / "data" / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"
BVH_FRAMES = 60
MIN_VISIBLE = 0.5  # parts less visible than this on frame 0 are reported, not bounded


def load_bvh_case(seed: int, bvh: Path = BVH_PATH) -> dict:
    """Frame 0 of the mocap walker (640x480, noise 3, h264, 60 frames), outlines, truth, depth."""
    return load_frame0(
        SynthParams(
            figure="bvh",
            width=640,
            height=480,
            frames=BVH_FRAMES,
            noise_sigma=3.0,
            compression="h264",
            bvh_path=str(bvh),
            seed=seed,
        )
    )


def run_case(case: dict, params: SnakeParams) -> tuple[dict[str, float], float]:
    """IoU per part and the fit's wall time (s)."""
    frame = case["frame"]
    h, w = frame.shape[:2]
    contours = Contours(parts=case["outlines"], frame=0, size=(w, h))
    start = time.perf_counter()
    polygons = fit_contours(frame, contours, params)
    elapsed = time.perf_counter() - start
    ious = {n: polygon_iou(p, case["truth"][n]) for n, p in polygons.items()}
    return ious, elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--figures", nargs="+", default=list(FIGURES))
    parser.add_argument("--textures", nargs="+", default=list(TEXTURES))
    parser.add_argument("--bvh-seeds", type=int, nargs="*", default=[0, 1, 2])
    parser.add_argument("--method", default="snake")
    parser.add_argument("--out", type=Path, default=REPO / "bench/results/snake_seeds.json")
    args = parser.parse_args()
    params = SnakeParams(method=args.method)
    rows = []
    for figure in args.figures:
        for texture in args.textures:
            for seed in args.seeds:
                case = load_case(figure, texture, seed)
                try:
                    ious, elapsed = run_case(case, params)
                except Exception as exc:  # a collapse is a result too
                    rows.append(
                        dict(figure=figure, texture=texture, seed=seed, error=str(exc)[:200])
                    )
                    continue
                worst = min(ious, key=ious.get)
                rows.append(
                    dict(
                        figure=figure,
                        texture=texture,
                        seed=seed,
                        worst_part=worst,
                        worst_iou=round(ious[worst], 4),
                        ious={n: round(v, 4) for n, v in ious.items()},
                        seconds=round(elapsed, 3),
                    )
                )
    header = f"{'figure':<12}{'texture':<8}" + "".join(f"seed {s:<14}" for s in args.seeds)
    print(header)
    for figure in args.figures:
        for texture in args.textures:
            cells = []
            for seed in args.seeds:
                r = next(
                    r
                    for r in rows
                    if (r["figure"], r["texture"], r["seed"]) == (figure, texture, seed)
                )
                if "error" in r:
                    cells.append(f"{'ERROR':<19}")
                else:
                    mark = "*" if r["worst_iou"] < BOUND else " "
                    cells.append(f"{r['worst_part'][:11]:<11}{r['worst_iou']:.3f}{mark}  ")
            print(f"{figure:<12}{texture:<8}" + "".join(cells))
    ok = [r for r in rows if "error" not in r]
    below = [r for r in rows if "error" in r or r["worst_iou"] < BOUND]
    worst = min(ok, key=lambda r: r["worst_iou"]) if ok else None
    print(
        f"\n{len(rows)} cases, {len(below)} below {BOUND} (* marks them); worst "
        + (
            f"{worst['worst_iou']:.3f} ({worst['figure']} {worst['texture']} seed {worst['seed']} "
            f"{worst['worst_part']}); fit time mean {np.mean([r['seconds'] for r in ok]):.3f} s, "
            f"max {max(r['seconds'] for r in ok):.3f} s"
            if worst
            else "-"
        )
    )
    bvh_rows = []
    if args.bvh_seeds and BVH_PATH.exists():
        print(f"\nbvh walker ({BVH_PATH.name}, {BVH_FRAMES} frames): IoU (visibility on frame 0)")
        for seed in args.bvh_seeds:
            case = load_bvh_case(seed)
            ious, elapsed = run_case(case, params)
            shown = visible_fractions(case["truth"], case["depth"], case["frame"].shape[1::-1])
            counted = {n: v for n, v in ious.items() if shown[n] >= MIN_VISIBLE}
            worst = min(counted, key=counted.get)
            bvh_rows.append(
                dict(
                    seed=seed,
                    ious={n: round(v, 4) for n, v in ious.items()},
                    visibility={n: round(v, 3) for n, v in shown.items()},
                    worst_counted=worst,
                    worst_counted_iou=round(counted[worst], 4),
                    below=[n for n, v in counted.items() if v < BOUND],
                    seconds=round(elapsed, 3),
                )
            )
            print(
                f"seed {seed}: "
                + " ".join(
                    f"{n} {v:.3f}{'*' if n in counted and v < BOUND else ''}({shown[n]:.2f})"
                    for n, v in ious.items()
                )
            )
            print(
                f"  parts >= {MIN_VISIBLE:.0%} visible: worst {worst} {counted[worst]:.3f}, "
                f"{len(bvh_rows[-1]['below'])} of {len(counted)} below {BOUND}"
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "method": args.method,
                "bound": BOUND,
                "machine": platform.platform(),
                "cases": rows,
                "bvh": bvh_rows,
            },
            indent=1,
        )
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
