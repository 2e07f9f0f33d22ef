"""Throughput of track.parts: frames per second, decode included, and decode alone.

Clips: synth.figure metronome (2 parts) and walker (9 parts) at 640x480, metronome at 1280x720;
noise sigma 3, H.264. Goals on a 2-core machine: >= 60 fps metronome, >= 30 fps walker at 640x480.
Each case is tracked ``--repeat`` times (3) and the median run reported, with every run's fps:
on a shared machine one run can be 40% off (the share of CPU time stolen by the host during
each run is reported, from /proc/stat). Prints a table and writes bench/results/track.json.

    .venv/bin/python bench/track.py [--frames 90] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.track import TrackParams, track_parts  # noqa: E402

CASES = [
    ("metronome", 640, 480),
    ("walker", 640, 480),
    ("metronome", 1280, 720),
    ("walker", 1280, 720),
]


def cpu_jiffies() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs from /proc/stat; (0, 0) where there is none."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def bench_case(
    figure: str, width: int, height: int, frames: int, repeat: int, workdir: Path
) -> dict:
    params = SynthParams(
        figure=figure,
        width=width,
        height=height,
        frames=frames,
        noise_sigma=3.0,
        compression="h264",
    )
    video, _rough, truth = synthesize(params, workdir / f"{figure}_{width}")
    polygons = {n: p[0] for n, p in truth.world_polygons.items()}
    t0 = time.perf_counter()
    for _ in video.frames():
        pass
    decode = time.perf_counter() - t0
    runs = []  # (wall s, CPU s, steal fraction) per run: the host is shared, one run can be off
    for _ in range(repeat):
        t0, c0, (s0, j0) = time.perf_counter(), time.process_time(), cpu_jiffies()
        tracks = track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)
        s1, j1 = cpu_jiffies()
        steal = (s1 - s0) / (j1 - j0) if j1 > j0 else 0.0
        runs.append((time.perf_counter() - t0, time.process_time() - c0, steal))
    total, cpu, _steal = sorted(runs)[len(runs) // 2]
    n = len(tracks)
    lost = {k: int(v.sum()) for k, v in tracks.lost.items() if v.any()}
    return {
        "figure": figure,
        "size": [width, height],
        "parts": len(polygons),
        "frames": n,
        "runs": repeat,
        "fps_with_decode": n / total,
        "fps_with_decode_per_run": [round(n / w, 1) for w, _, _ in runs],
        # CPU time the hypervisor gave to other guests during each run, of all CPUs' time
        "steal_fraction_per_run": [round(s, 3) for _, _, s in runs],
        "fps_tracking_only": n / max(total - decode, 1e-9),
        "fps_decode_only": n / decode,
        "seconds": total,
        "cpu_ms_per_frame_with_decode": 1000 * cpu / n,
        "load_average_1min": os.getloadavg()[0],
        "lost_frames": lost,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the median is kept")
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for figure, w, h in CASES:
            r = bench_case(figure, w, h, args.frames, args.repeat, Path(tmp))
            results.append(r)
            print(
                f"{figure:10s} {w}x{h} {r['parts']} parts: "
                f"{r['fps_with_decode']:6.1f} fps with decode (median of "
                f"{', '.join(f'{v:.1f}' for v in r['fps_with_decode_per_run'])}), "
                f"{r['fps_tracking_only']:6.1f} tracking only, "
                f"decode alone {r['fps_decode_only']:6.1f}; "
                f"CPU {r['cpu_ms_per_frame_with_decode']:.1f} ms/frame "
                f"(load {r['load_average_1min']:.1f}, stolen "
                f"{', '.join(f'{v:.0%}' for v in r['steal_fraction_per_run'])})"
            )
    goals = {"metronome_640x480": 60.0, "walker_640x480": 30.0}
    out = {
        "bench": "track.parts",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "note": "wall-clock fps depend on what else runs: see load_average_1min and the CPU time",
        "goals_fps_with_decode": goals,
        "results": results,
    }
    path = REPO / "bench" / "results" / "track.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
