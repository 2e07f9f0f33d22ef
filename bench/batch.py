"""Benchmark: N shots one after another (`cuegraph run` each) vs at once (`cuegraph batch`).

Writes N pipeline files into a temp folder, one shot each: the synthetic metronome with its own
seed (so no work is shared) -> snake.fit -> track.parts -> pivot.detect -> doll.build ->
cue.anticipation -> render.video. Runs them one after another with `cuegraph run`, then with
`cuegraph batch --workers W` for each W, each on an empty cache, then the batch twice more.
Prints the wall times and writes bench/results/batch.json. On a 2-core machine the batch can at
best halve the serial time; each task pays an interpreter start-up and the cluster its own.

    .venv/bin/python bench/batch.py [--shots 4] [--frames 90] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CUEGRAPH = str(REPO / ".venv" / "bin" / "cuegraph")

SHOT = """\
pipeline: shot-{seed}
nodes:
  synth:  {{type: synth.figure, params: {{figure: metronome, frames: {frames}, seed: {seed}}}}}
  fit:    {{type: snake.fit, inputs: {{video: synth.video, contours: synth.contours}}}}
  track:  {{type: track.parts, inputs: {{video: synth.video, polygons: fit}}}}
  pivots: {{type: pivot.detect, inputs: {{tracks: track}}}}
  doll:   {{type: doll.build, inputs: {{tracks: track, pivots: pivots}}}}
  snap:   {{type: cue.anticipation, preset: snappy, inputs: {{pose: doll.pose}}}}
  out:
    type: render.video
    inputs: {{video: synth.video, doll: doll.doll, pose: snap.pose, source_pose: doll.pose}}
    params: {{path: out/shot-{seed}.mp4}}
"""


def timed(cmd: list[str], cwd: Path) -> float:
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shots", type=int, default=4)
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        shots = []
        for seed in range(args.shots):
            path = folder / f"shot-{seed}.yaml"
            path.write_text(SHOT.format(seed=seed, frames=args.frames))
            shots.append(path.name)
        serial = sum(
            timed([CUEGRAPH, "run", s, "--cache", "serial-cache", "-q"], folder) for s in shots
        )
        print(f"{args.shots} shots one after another: {serial:.1f} s")
        batch: dict[str, float] = {}
        first_noop: dict[str, float] = {}  # each run's no-op memo is written then (see docs)
        noop: dict[str, float] = {}
        for workers in args.workers:
            cache = f"cache-{workers}"
            cmd = [CUEGRAPH, "batch", *shots, "--workers", str(workers), "--cache", cache, "-q"]
            batch[str(workers)] = timed(cmd, folder)
            first_noop[str(workers)] = timed(cmd, folder)
            noop[str(workers)] = timed(cmd, folder)
            print(
                f"batch on {workers} worker(s): {batch[str(workers)]:.1f} s "
                f"({serial / batch[str(workers)]:.2f}x); again: {first_noop[str(workers)]:.1f} s, "
                f"and once more (no-op) {noop[str(workers)]:.1f} s"
            )
    result = {
        "benchmark": "N synthetic metronome shots: serial cuegraph run vs cuegraph batch",
        "shots": args.shots,
        "frames": args.frames,
        "cores": os.cpu_count(),
        "serial_s": round(serial, 2),
        "batch_s": {w: round(s, 2) for w, s in batch.items()},
        "speedup": {w: round(serial / s, 2) for w, s in batch.items()},
        "first_rerun_s": {w: round(s, 2) for w, s in first_noop.items()},
        "noop_batch_s": {w: round(s, 2) for w, s in noop.items()},
        "load": os.getloadavg()[0],
    }
    out_dir = REPO / "bench" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "batch.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out_dir / 'batch.json'}")


if __name__ == "__main__":
    main()
