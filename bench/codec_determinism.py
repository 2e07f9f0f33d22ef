"""Are H.264 encodes of the same frames the same bytes? Content hashes want them to be.

Encodes one rendered synth.figure clip (walker, 320x240, 10 frames, noise 3, ``--flicker``)
``--runs`` times through nodes/video.py's VideoWriter with ``--threads`` libx264 threads, and
reports how many encodes differ from the first and how many different outputs there were; also
the encoding speed at 640x480. Prints a line and writes
bench/results/codec_determinism_<threads>.json.

Measured here 20 Dec (PyAV 18.1.1, FFmpeg 8.1, x264 core 165; docs/architecture.md "Codecs"):
the answer changes within minutes. In calm periods about 1 encode in 300-800 differs (2 threads)
or none in 6000 (1 thread); in others most do, with 1 or 2 threads, even fed the very same
yuv420p buffers: this script gave 2518 of 3000 (1 thread) and 2998 of 3000 (2 threads) at one
time, 567 and 1527 of 2000 half an hour later, 0 of 60 in between.

    .venv/bin/python bench/codec_determinism.py [--runs 3000] [--threads 2] [--flicker 0]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from codec_noise import encoder_threads  # noqa: E402

import nodes.video as video  # noqa: E402
from nodes.synth import SynthParams, figure_truth, render_frames  # noqa: E402


def encode(frames: list, path: Path, fps: float, crf: int) -> bytes:
    h, w = frames[0].shape[:2]
    with video.VideoWriter(path, fps, w, h, crf=crf) as writer:
        for frame in frames:
            writer.write(frame)
    return path.read_bytes()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=3000)
    parser.add_argument("--threads", type=int, default=2, help="libx264 threads")
    parser.add_argument("--flicker", type=float, default=0.0, help="synth.figure flicker")
    args = parser.parse_args()
    encoder_threads(args.threads)
    small = SynthParams(
        figure="walker", width=320, height=240, frames=10, noise_sigma=3, flicker=args.flicker
    )
    frames = list(render_frames(small, figure_truth(small)))
    large = SynthParams(figure="walker", width=640, height=480, frames=60, noise_sigma=3)
    large_frames = list(render_frames(large, figure_truth(large)))
    with tempfile.TemporaryDirectory() as tmp:
        first = hashlib.sha256(encode(frames, Path(tmp) / "a.mp4", small.fps, small.crf)).digest()
        differ, outputs = [], {first}
        for k in range(1, args.runs):
            data = encode(frames, Path(tmp) / "b.mp4", small.fps, small.crf)
            digest = hashlib.sha256(data).digest()
            outputs.add(digest)
            if digest != first:
                differ.append(k)
        t0 = time.perf_counter()
        encode(large_frames, Path(tmp) / "c.mp4", large.fps, large.crf)
        fps = len(large_frames) / (time.perf_counter() - t0)
    out = {
        "bench": "codec_determinism",
        "threads": args.threads,
        "flicker": args.flicker,
        "runs": args.runs,
        "different_encodes": len(differ),
        "distinct_outputs": len(outputs),
        "runs_that_differ": differ,
        "encode_fps_640x480": round(fps, 1),
    }
    print(
        f"libx264 threads {args.threads}: {len(differ)} of {args.runs} encodes differ from the "
        f"first, {len(outputs)} distinct outputs; encoding 640x480 at {fps:.0f} fps"
    )
    path = REPO / "bench" / "results" / f"codec_determinism_{args.threads}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
