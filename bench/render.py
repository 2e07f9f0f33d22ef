"""Benchmark render.video: fps at 640x480 on the demo metronome, and peak memory vs clip length.

The demo's cues (anticipation on the beater, drag bending, streak-lines) are computed with their
own nodes; then render.video's compositor runs over the clip (decode + composite + H.264 encode).
Each measurement runs in a fresh child process so that peak RSS (ru_maxrss) belongs to it alone.
Prints a table and writes bench/results/render.json.

    .venv/bin/python bench/render.py [--frames 150 600] [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def rss_mb() -> float:
    """Current resident set size, MB (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def ctx_stub(workdir: Path):
    return types.SimpleNamespace(
        node_id="bench", workdir=workdir, progress=lambda *a, **k: None, log=lambda m: None
    )


def demo_cues(doll, pose, workdir: Path):
    """The demo's cues via their nodes: anticipation (beater), drag bending, streak-lines."""
    from nodes.anticipation import AnticipationParams, run_anticipation
    from nodes.augment import StreakParams, run_streaks
    from nodes.deform import DeformParams, run_deform

    ctx = ctx_stub(workdir)
    new = run_anticipation(ctx, AnticipationParams(), pose)["pose"]
    deformation = run_deform(ctx, DeformParams(), doll, new)["deformation"]
    streaks = run_streaks(ctx, StreakParams(), doll, new)["overlay"]
    return new, deformation, streaks


def child(frames: int, clip_dir: Path, side_by_side: bool) -> dict:
    """Render one clip (already synthesised in clip_dir); returns timings and memory."""
    from nodes.background import extract_sprites, plate_from_polygons
    from nodes.kinematics import forward_kinematics
    from nodes.render import render_clip
    from nodes.synth import SynthParams, figure_truth
    from nodes.video import Video, probe

    params = SynthParams(figure="metronome", width=640, height=480, frames=frames)
    truth = figure_truth(params)
    path = clip_dir / "clip.mp4"
    fps, w, h, n = probe(path)
    video = Video(path, fps, w, h, n)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        new, deformation, streaks = demo_cues(truth.doll, truth.pose, tmp)
        t0 = time.perf_counter()
        plate, _ = plate_from_polygons(video, forward_kinematics(truth.doll, truth.pose), 0)
        t_plate = time.perf_counter() - t0
        # with the plate, as render.video extracts them itself: the sprites' wall matte is timed
        sprites, _ = extract_sprites(video, truth.doll, truth.pose, plate=plate)
        t_prep = time.perf_counter() - t0
        rss_before = rss_mb()
        t0 = time.perf_counter()
        stats = render_clip(
            video,
            truth.doll,
            new,
            truth.pose,
            tmp / "out.mp4",
            plate=plate,
            sprites=sprites,
            overlays=[streaks],
            deformation=deformation,
            side_by_side_path=tmp / "sbs.mp4" if side_by_side else None,
        )
        t_render = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in video.frames():
            pass
        t_decode = time.perf_counter() - t0
    return {
        "frames": frames,
        "size": [w, h],
        "side_by_side": side_by_side,
        "plate_s": round(t_plate, 3),
        "plate_and_sprites_s": round(t_prep, 3),
        "render_s": round(t_render, 3),
        "render_fps": round(frames / t_render, 1),
        "decode_only_fps": round(frames / t_decode, 1),
        "rerendered_frames": stats["rerendered_frames"],
        "composite_ms_per_frame": round(1000 * stats["composite_s"] / frames, 2),
        "mean_roi_fraction": round(stats["mean_roi_fraction"], 4),
        "rss_before_render_mb": round(rss_before, 1),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "render_rss_growth_mb": round(peak_rss_mb() - rss_before, 1),
    }


def make_clip(frames: int, out_dir: Path) -> None:
    from nodes.synth import SynthParams, synthesize

    synthesize(SynthParams(figure="metronome", width=640, height=480, frames=frames), out_dir)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[150, 600])
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--clip", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--sbs", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.clip, args.sbs)))
        return
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for frames in args.frames:
            clip_dir = Path(tmp) / f"m{frames}"
            make_clip(frames, clip_dir)
            for sbs in (False, True):
                cmd = [sys.executable, __file__, "--child", str(frames), "--clip", str(clip_dir)]
                out = subprocess.run(
                    cmd + (["--sbs"] if sbs else []),
                    check=True,
                    capture_output=True,
                    text=True,
                    cwd=REPO,
                )
                runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
                r = runs[-1]
                print(
                    f"{frames:4d} frames {'+sbs' if sbs else '    '}: {r['render_fps']:6.1f} fps "
                    f"(decode alone {r['decode_only_fps']:.0f}, compositing "
                    f"{r['composite_ms_per_frame']:.1f} ms/frame), "
                    f"ROI {100 * r['mean_roi_fraction']:.1f}% of frame, "
                    f"peak RSS {r['peak_rss_mb']:.0f} MB "
                    f"(+{r['render_rss_growth_mb']:.1f} MB while rendering); plate "
                    f"{r['plate_s']:.2f} s, + sprites {r['plate_and_sprites_s']:.2f} s"
                )
    plain = [r for r in runs if not r["side_by_side"]]
    growth = None
    if len(plain) >= 2:
        growth = round(plain[-1]["peak_rss_mb"] - plain[0]["peak_rss_mb"], 1)
        print(f"peak RSS {plain[-1]['frames']} vs {plain[0]['frames']} frames: {growth:+.1f} MB")
    result = {
        "benchmark": "render.video on the demo metronome (anticipation + drag bending + streaks)",
        "goal_fps": 60,
        "machine": {
            "python": platform.python_version(),
            "cpu": platform.processor(),
            "cores": __import__("os").cpu_count(),
        },
        "runs": runs,
        "peak_rss_growth_longest_vs_shortest_mb": growth,
    }
    out_dir = REPO / "bench" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "render.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out_dir / 'render.json'}")


if __name__ == "__main__":
    main()
