"""Benchmark: changing a cue parameter re-renders without re-tracking.

Writes a demo-like pipeline (synthetic metronome -> snake.fit -> track.parts -> pivot.detect ->
doll.build -> cue.anticipation + cue.deform + cue.streaks -> background.plate + sprites.extract ->
render.video) into a temp folder, runs it with the CLI (`cuegraph run --json`) on an empty cache,
then again with `--set snap.emphasis=...`. The second run's report must show track, pivots and
doll cached, and it should take well under half the full run. Prints both and writes
bench/results/rerun.json.

    .venv/bin/python bench/rerun.py [--frames 90] [--size 640 480] [--emphasis 2.5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

PIPELINE = """\
pipeline: rerun-bench
nodes:
  synth:   {{type: synth.figure, params: {{figure: metronome, width: {width},
                                          height: {height}, frames: {frames}}}}}
  fit:     {{type: snake.fit, inputs: {{video: synth.video, contours: synth.contours}}}}
  track:   {{type: track.parts, inputs: {{video: synth.video, polygons: fit}}}}
  pivots:  {{type: pivot.detect, inputs: {{tracks: track}}}}
  doll:    {{type: doll.build, inputs: {{tracks: track, pivots: pivots}}}}
  snap:    {{type: cue.anticipation, params: {{emphasis: 1.5}}, inputs: {{pose: doll.pose}}}}
  bend:    {{type: cue.deform, inputs: {{doll: doll.doll, pose: snap.pose}}}}
  streaks: {{type: cue.streaks, inputs: {{doll: doll.doll, pose: snap.pose}}}}
  plate:   {{type: background.plate, inputs: {{video: synth.video, doll: doll.doll,
                                            pose: doll.pose}}}}
  sprites: {{type: sprites.extract, inputs: {{video: synth.video, doll: doll.doll,
                                           pose: doll.pose}}}}
  out:
    type: render.video
    inputs: {{video: synth.video, doll: doll.doll, pose: snap.pose, source_pose: doll.pose,
             plate: plate, sprites: sprites, streaks: streaks, deformation: bend}}
    params: {{path: out/rerun.mp4}}
"""

UPSTREAM = ("track", "pivots", "doll", "fit", "synth", "plate", "sprites")
DOWNSTREAM = ("snap", "bend", "streaks", "out")


def run(pipeline: Path, cache: Path, report: Path, extra: list[str]) -> tuple[dict, float]:
    cmd = [
        str(REPO / ".venv" / "bin" / "cuegraph"),
        "run",
        str(pipeline),
        "--cache",
        str(cache),
        "--json",
        str(report),
        "--quiet",
        *extra,
    ]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"cuegraph run failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return json.loads(report.read_text()), seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    ap.add_argument("--emphasis", type=float, default=2.5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        pipeline = tmp / "rerun.yaml"
        pipeline.write_text(
            PIPELINE.format(frames=args.frames, width=args.size[0], height=args.size[1])
        )
        full, full_s = run(pipeline, tmp / "cache", tmp / "full.json", [])
        again, again_s = run(
            pipeline, tmp / "cache", tmp / "again.json", ["--set", f"snap.emphasis={args.emphasis}"]
        )
    status = {n: again["nodes"][n]["status"] for n in again["nodes"]}
    cached_ok = all(status.get(n) == "cached" for n in ("track", "pivots", "doll"))
    reran_ok = all(status.get(n) == "ran" for n in ("snap", "out"))
    ratio = again_s / full_s
    result = {
        "benchmark": "re-run after changing cue.anticipation emphasis (CLI, own cache)",
        "frames": args.frames,
        "size": list(args.size),
        "full_run_s": round(full_s, 2),
        "rerun_s": round(again_s, 2),
        "rerun_over_full": round(ratio, 3),
        "goal": "rerun well under half the full run; track, pivots, doll cached",
        "track_pivots_doll_cached": cached_ok,
        "cues_and_render_reran": reran_ok,
        "full_nodes": {n: [v["status"], round(v["seconds"], 2)] for n, v in full["nodes"].items()},
        "rerun_nodes": {
            n: [v["status"], round(v["seconds"], 2)] for n, v in again["nodes"].items()
        },
    }
    for name in UPSTREAM + DOWNSTREAM:
        if name in full["nodes"]:
            f, a = full["nodes"][name], again["nodes"][name]
            print(
                f"  {name:8s} full: {f['status']:6s} {f['seconds']:6.2f} s   "
                f"re-run: {a['status']:6s} {a['seconds']:6.2f} s"
            )
    print(
        f"full run {full_s:.1f} s, re-run {again_s:.1f} s ({100 * ratio:.0f}% of the full run); "
        f"track/pivots/doll cached: {cached_ok}"
    )
    out_dir = REPO / "bench" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "rerun.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out_dir / 'rerun.json'}")
    if not (cached_ok and reran_ok):
        sys.exit("re-run did not reuse the upstream nodes as expected")


if __name__ == "__main__":
    main()
