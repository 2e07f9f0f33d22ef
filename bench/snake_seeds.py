"""snake.fit IoU over seeds: the worst part per synth figure x texture x seed.

synth.figure 640x480, noise sigma 3, h264, rough outlines from ``rough_outlines`` (6-15 px loose),
frame 0, seeds 0-4; IoU of each fitted polygon against the true part polygon (visible + hidden).
The bound of issue 4 is 0.90 per part. Prints a table (worst part and IoU per case, per seed) and
writes bench/results/snake_seeds.json. Decoded frames are cached in bench/results/snake_cache/
(delete it when synth changes).

    .venv/bin/python bench/snake_seeds.py [--seeds 0 1 2 3 4] [--figures walker ...]
        [--method snake] [--out bench/results/snake_seeds.json]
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

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.snake import SnakeParams, fit_contours, polygon_iou  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.types import Contours  # noqa: E402

FIGURES = ("metronome", "pendulum", "contraption", "lamp", "walker")
TEXTURES = ("rich", "sparse", "flat")
BOUND = 0.90
CACHE = REPO / "bench" / "results" / "snake_cache"


def load_case(figure: str, texture: str, seed: int) -> dict:
    """Frame 0 (decoded h264), outlines and truth polygons of one synth case (cached npz)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"{figure}_{texture}_{seed}.npz"
    if not path.exists():
        params = SynthParams(
            figure=figure,
            frames=1,
            noise_sigma=3.0,
            texture=texture,
            compression="h264",
            seed=seed,
        )
        with tempfile.TemporaryDirectory() as tmp:
            video, contours, truth = synthesize(params, Path(tmp))
            frame = video.frame(0)
        arrays = {"frame": frame}
        for name, outline in contours.parts.items():
            arrays[f"outline:{name}"] = outline
            arrays[f"truth:{name}"] = truth.world_polygons[name][0]
        np.savez_compressed(path, **arrays)
    data = np.load(path)
    names = [k.split(":", 1)[1] for k in data.files if k.startswith("outline:")]
    return {
        "frame": data["frame"],
        "outlines": {n: data[f"outline:{n}"] for n in names},
        "truth": {n: data[f"truth:{n}"] for n in names},
    }


def run_case(case: dict, params: SnakeParams) -> tuple[dict[str, float], float]:
    """IoU per part and the fit's wall time (s)."""
    frame = case["frame"]
    h, w = frame.shape[:2]
    contours = Contours(parts=case["outlines"], frame=0, size=(w, h))
    start = time.perf_counter()
    polygons = fit_contours(frame, contours, params)
    elapsed = time.perf_counter() - start
    ious = {n: polygon_iou(p, case["truth"][n], (w, h)) for n, p in polygons.items()}
    return ious, elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--figures", nargs="+", default=list(FIGURES))
    parser.add_argument("--textures", nargs="+", default=list(TEXTURES))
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "method": args.method,
                "bound": BOUND,
                "machine": platform.platform(),
                "cases": rows,
            },
            indent=1,
        )
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
