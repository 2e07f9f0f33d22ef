"""Accuracy of track.parts against synth.figure truth: the figures behind docs/tracking.md.

Per figure (640x480, noise sigma 3, H.264; the tracker is fed the TRUE frame-0 polygons): per part
RMS vertex error (px) and angle error (deg), over all frames and over the frames reported found,
the fraction found, and whether every decided depth vote matches truth. Plus the drift ratio (error
over the last 50 frames / the first 50) of a 600-frame metronome. Writes
bench/results/track_accuracy.json.

    .venv/bin/python bench/track_accuracy.py [--frames 150]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.rigid import fit_similarity, rotation_angle  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.track import TrackParams, track_parts  # noqa: E402

BVH = REPO.parent / "shared" / "data" / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def measure(figure: str, frames: int, workdir: Path, width: int = 640, height: int = 480) -> dict:
    extra = {"bvh_path": str(BVH)} if figure == "bvh" else {}
    params = SynthParams(
        figure=figure,
        width=width,
        height=height,
        frames=frames,
        noise_sigma=3.0,
        compression="h264",
        **extra,
    )
    video, _rough, truth = synthesize(params, workdir / f"{figure}_{frames}_{width}")
    polygons = {n: p[0] for n, p in truth.world_polygons.items()}
    tracks = track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)
    parts = {}
    for name in tracks.names:
        tp = truth.world_polygons[name]
        verr = np.sqrt(np.mean(np.sum((tracks.polygons(name) - tp) ** 2, -1), -1))
        ang = np.unwrap([rotation_angle(A) for A in tracks.transforms[name]])
        true = np.unwrap(
            [
                rotation_angle(fit_similarity(tp[0], tp[t], allow_scale=False))
                for t in range(len(tp))
            ]
        )
        aerr = np.rad2deg(ang - true)
        found = ~tracks.lost[name]
        parts[name] = {
            "vertex_rms_px": rms(verr),
            "angle_rms_deg": rms(aerr),
            "vertex_rms_found_px": rms(verr[found]),
            "angle_rms_found_deg": rms(aerr[found]),
            "found_fraction": float(found.mean()),
            "vertex_first50_px": rms(verr[1:51]),
            "vertex_last50_px": rms(verr[-50:]),
        }
    depth = {p.name: p.depth for p in truth.doll.parts}
    occ = tracks.occlusion
    right, wrong = 0, []
    for i, a in enumerate(tracks.names):
        for j, b in enumerate(tracks.names):
            if i < j and occ[i, j] + occ[j, i] > 0:
                front = a if occ[i, j] > occ[j, i] else b
                if occ[i, j] != occ[j, i] and depth[front] == min(depth[a], depth[b]):
                    right += 1
                else:
                    wrong.append([a, b, int(occ[i, j]), int(occ[j, i])])
    return {
        "figure": figure,
        "size": [width, height],
        "frames": frames,
        "parts": parts,
        "depth_pairs_right": right,
        "depth_pairs_wrong_or_tied": wrong,
        "events": tracks.meta["events"],
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=150)
    args = parser.parse_args()
    out = {"figures": [], "drift": None}
    with tempfile.TemporaryDirectory() as tmp:
        for figure in ["metronome", "contraption", "lamp", "walker", "bvh"]:
            # the walkers cross the frame: longer clips start with them outside it
            frames = 90 if figure in ("walker", "bvh") else args.frames
            if figure == "bvh" and not BVH.exists():
                continue
            r = measure(figure, frames, Path(tmp))
            out["figures"].append(r)
            worst_v = max(p["vertex_rms_found_px"] for p in r["parts"].values())
            worst_a = max(p["angle_rms_found_deg"] for p in r["parts"].values())
            least = min(p["found_fraction"] for p in r["parts"].values())
            print(
                f"{figure:12s} worst part where found: {worst_v:.2f} px, {worst_a:.2f} deg; "
                f"least found {least:.2f}; depth pairs right {r['depth_pairs_right']}, "
                f"wrong/tied {len(r['depth_pairs_wrong_or_tied'])}"
            )
        drift = measure("metronome", 600, Path(tmp))
        ratios = {
            n: p["vertex_last50_px"] / p["vertex_first50_px"] for n, p in drift["parts"].items()
        }
        out["drift"] = {
            "figure": "metronome 640x480, 600 frames",
            "ratio_last50_first50": ratios,
            "parts": drift["parts"],
        }
        print(f"drift (600-frame metronome), last 50 / first 50 vertex RMS: {ratios}")
    path = REPO / "bench" / "results" / "track_accuracy.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
