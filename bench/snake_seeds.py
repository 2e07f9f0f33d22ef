"""snake.fit IoU over seeds: the worst part per synth figure x texture x seed.

synth.figure 640x480, noise sigma 3, h264, rough outlines from ``rough_outlines`` (6-15 px loose),
frame 0, seeds 0-4; IoU of each fitted polygon against the true part polygon (visible + hidden).
The bound of issue 4 is 0.90 per part. Prints a table (worst part and IoU per case, per seed) and
writes bench/results/snake_seeds.json. Decoded frames are cached in bench/results/snake_cache/,
keyed by the synth parameters and nodes/synth.py's text.

The mocap walker (figure ``bvh``, dataset-1_walk_normal_001.bvh, 60 frames: the figure is placed
relative to the clip's middle, so frame 0 depends on the clip length) is measured too, seeds
``--bvh-seeds`` (0-2), per part with its visibility on frame 0 (the part's truth polygon minus the
polygons of nearer parts, ``Part.depth``); the bound counts the parts at least half visible.

The grid's clips have one frame, so snake.fit's motion check (``SnakeParams.motion_frames``:
frames 1-3) acts on the bvh walker only (``--motion-frames 0``: off). ``--motion K`` also measures
the motion cue of nodes/snake_motion.py on the bvh walker (frames 0..K) on the fit without the
check: per counted part, how often the motion step along the outline's normals is decisive and
how far it lies from the true boundary, against the fitted polygon's distance (docs/snake.md,
"Motion").

    .venv/bin/python bench/snake_seeds.py [--seeds 0 1 2 3 4] [--figures walker ...]
        [--bvh-seeds 0 1 2] [--method snake] [--motion 3] [--out bench/results/snake_seeds.json]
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

from nodes.snake import (  # noqa: E402
    PROFILE_FAR,
    PROFILE_NEAR,
    PROFILE_STEP,
    SnakeParams,
    colour_index,
    depth_order,
    fit_contours,
    polygon_iou,
    rasterise,
)
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.types import Contours  # noqa: E402

FIGURES = ("metronome", "pendulum", "contraption", "lamp", "walker")
TEXTURES = ("rich", "sparse", "flat")
BOUND = 0.90
CACHE = REPO / "bench" / "results" / "snake_cache"


def load_frame0(params: SynthParams, later: int = 0) -> dict:
    """Frame 0 (decoded h264), rough outlines, truth polygons and depth ranks of a synth clip,
    cached as npz under a key of the parameters and nodes/synth.py's text (so a synth change
    re-renders); ``later`` > 0 adds frames 1..later (``later_frames``)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha1(
        params.model_dump_json().encode() + (REPO / "nodes" / "synth.py").read_bytes()
    ).hexdigest()[:16]
    tag = f"_later{later}" if later else ""
    path = CACHE / f"{params.figure}_{params.texture}_{params.seed}_{key}{tag}.npz"
    if not path.exists():
        with tempfile.TemporaryDirectory() as tmp:
            video, contours, truth = synthesize(params, Path(tmp))
            frames = list(video.frames(0, 1 + later))
        arrays = {"frame": frames[0]}
        if later:
            arrays["later"] = np.stack(frames[1:])
        for part in truth.doll.parts:
            arrays[f"outline:{part.name}"] = contours.parts[part.name]
            arrays[f"truth:{part.name}"] = truth.world_polygons[part.name][0]
            arrays[f"depth:{part.name}"] = np.array(part.depth)
        np.savez_compressed(path, **arrays)
    data = np.load(path)
    names = [k.split(":", 1)[1] for k in data.files if k.startswith("outline:")]
    return {
        "frame": data["frame"],
        "later_frames": list(data["later"]) if "later" in data.files else [],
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


def load_bvh_case(seed: int, bvh: Path = BVH_PATH, later: int = 0) -> dict:
    """Frame 0 of the mocap walker (640x480, noise 3, h264, 60 frames), outlines, truth, depth;
    ``later`` > 0: frames 1..later too."""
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
        ),
        later,
    )


def visibility(truth: dict[str, np.ndarray], depth: dict[str, int], size: tuple[int, int]):
    """Per part: the fraction of its truth polygon's pixels that no nearer part's polygon covers."""
    masks = {n: rasterise(p, size) for n, p in truth.items()}
    out = {}
    for n, mask in masks.items():
        shown = mask.copy()
        for other, m in masks.items():
            if depth[other] < depth[n]:
                shown &= ~m
        out[n] = float(shown.sum() / max(mask.sum(), 1))
    return out


def ray_distance(points: np.ndarray, normals: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Per point: the distance (px) along its normal to the first crossing of ``polygon``'s
    boundary (NaN when the ray misses it within 25 px)."""
    a, e = polygon, np.roll(polygon, -1, axis=0) - polygon
    den = normals[:, None, 0] * e[None, :, 1] - normals[:, None, 1] * e[None, :, 0]
    ap = a[None] - points[:, None]
    safe = np.where(np.abs(den) > 1e-9, den, 1.0)
    t = (ap[..., 0] * e[None, :, 1] - ap[..., 1] * e[None, :, 0]) / safe
    u = (ap[..., 0] * normals[:, None, 1] - ap[..., 1] * normals[:, None, 0]) / safe
    hit = (np.abs(den) > 1e-9) & (u >= 0) & (u <= 1) & (t >= 0) & (t <= 25)
    t = np.where(hit, t, np.inf).min(axis=1)
    return np.where(np.isfinite(t), t, np.nan)


def motion_report(case: dict, params: SnakeParams, min_score: float = 10.0) -> dict:
    """The motion cue on one bvh case (nodes/snake_motion.motion_measurements on the frame-0 fit
    with the motion check off):
    per part, the fraction of outline points whose true boundary is seen (no nearer part's truth
    within 1 px) with a decisive step (score >= ``min_score`` grey levels), the median signed
    error of the step (px, + = inside the part), its median absolute deviation from that median,
    and the median absolute error of the fitted polygon on the same points."""
    import cv2

    from nodes.snake_motion import motion_measurements

    frame = case["frame"]
    h, w = frame.shape[:2]
    contours = Contours(parts=case["outlines"], frame=0, size=(w, h))
    polygons = fit_contours(frame, contours, params.model_copy(update={"motion_frames": 0}))
    masks = {n: rasterise(p, (w, h)) for n, p in polygons.items()}
    front = depth_order(masks, colour_index(cv2.GaussianBlur(frame, (0, 0), 1.0)))
    offsets = np.arange(PROFILE_NEAR, PROFILE_FAR + PROFILE_STEP / 2, PROFILE_STEP)
    frames = [frame, *case["later_frames"]]
    measured = motion_measurements(frames, polygons, case["outlines"], front, offsets)
    depth = case["depth"]
    report = {}
    for n, m in measured.items():
        truth = ray_distance(m["points"], m["normals"], case["truth"][n])
        fit = ray_distance(m["points"], m["normals"], polygons[n])
        foot = m["points"] + np.nan_to_num(truth)[:, None] * m["normals"]
        col = np.clip(np.round(foot[:, 0]).astype(int), 0, w - 1)
        row = np.clip(np.round(foot[:, 1]).astype(int), 0, h - 1)
        seen = np.isfinite(truth) & np.isfinite(fit)
        for q, poly in case["truth"].items():
            if depth[q] < depth[n]:
                near = cv2.dilate(rasterise(poly, (w, h)).astype(np.uint8), np.ones((3, 3)))
                seen &= near[row, col] == 0
        decisive = seen & (m["score"] >= min_score)
        err = m["step"] - truth
        bias = float(np.median(err[decisive])) if decisive.sum() >= 5 else float("nan")
        report[n] = dict(
            decisive=round(float(decisive.mean()), 3),
            step_error=round(bias, 2),
            step_spread=round(float(np.median(np.abs(err[decisive] - bias))), 2)
            if decisive.sum() >= 5
            else None,
            fit_error=round(float(np.median(np.abs(fit - truth)[decisive])), 2)
            if decisive.sum() >= 5
            else None,
        )
    return report


def run_case(case: dict, params: SnakeParams) -> tuple[dict[str, float], float]:
    """IoU per part and the fit's wall time (s); the case's later frames (bvh) feed the motion
    check (``SnakeParams.motion_frames``)."""
    frame = case["frame"]
    h, w = frame.shape[:2]
    contours = Contours(parts=case["outlines"], frame=0, size=(w, h))
    start = time.perf_counter()
    polygons = fit_contours(frame, contours, params, case["later_frames"])
    elapsed = time.perf_counter() - start
    ious = {n: polygon_iou(p, case["truth"][n], (w, h)) for n, p in polygons.items()}
    return ious, elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--figures", nargs="+", default=list(FIGURES))
    parser.add_argument("--textures", nargs="+", default=list(TEXTURES))
    parser.add_argument("--bvh-seeds", type=int, nargs="*", default=[0, 1, 2])
    parser.add_argument("--method", default="snake")
    parser.add_argument(
        "--motion-frames", type=int, default=None, help="SnakeParams.motion_frames (default 3)"
    )
    parser.add_argument(
        "--motion", type=int, default=0, help="bvh: measure the motion cue over frames 0..K"
    )
    parser.add_argument("--out", type=Path, default=REPO / "bench/results/snake_seeds.json")
    args = parser.parse_args()
    params = SnakeParams(method=args.method)
    if args.motion_frames is not None:
        params = params.model_copy(update={"motion_frames": args.motion_frames})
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
            case = load_bvh_case(seed, later=max(args.motion, params.motion_frames))
            ious, elapsed = run_case(case, params)
            shown = visibility(case["truth"], case["depth"], case["frame"].shape[1::-1])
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
            if args.motion:
                report = motion_report(case, params)
                bvh_rows[-1]["motion"] = report
                print(f"  motion cue, frames 0-{args.motion} (decisive: score >= 10 grey levels):")
                for n in counted:
                    r = report[n]
                    print(
                        f"    {n:<12} decisive {r['decisive']:.2f}  step - truth median "
                        f"{r['step_error']:+.2f} px, spread {r['step_spread']} px; fit |error| "
                        f"{r['fit_error']} px"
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
