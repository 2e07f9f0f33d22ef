"""Contact sheets of every synth.figure (docs/figures-<name>.png), speed (bench/results/synth.json).

Run: .venv/bin/python bench/synth_contact_sheets.py [figure ...]. The 'bvh' figure needs
../shared/data/mocap_bandai. Frame 0 shows the rough outlines (red); white dots are the true pivots.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.synth import SynthParams, figure_truth, render_frames, rough_outlines  # noqa: E402

WALK = REPO.parent / "shared" / "data" / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"


def contact_sheet(params: SynthParams, out: Path, tiles: int = 6) -> dict:
    import cv2

    t0 = time.perf_counter()
    truth = figure_truth(params)
    frames = list(render_frames(params, truth))
    seconds = time.perf_counter() - t0
    outlines = rough_outlines(params, truth)
    idx = np.linspace(0, min(len(frames) - 1, 50), tiles).round().astype(int)
    images = []
    for k, i in enumerate(idx):
        f = frames[i].copy()
        if k == 0:
            for poly in outlines.parts.values():
                cv2.polylines(
                    f, [np.round(poly).astype(np.int32)], True, (0, 0, 255), 1, cv2.LINE_AA
                )
        for piv in truth.world_pivots.values():
            x, y = piv[i]
            if 0 <= x < params.width and 0 <= y < params.height:
                cv2.circle(f, (int(round(x)), int(round(y))), 3, (255, 255, 255), -1, cv2.LINE_AA)
        cv2.putText(
            f,
            f"{params.figure} frame {i}",
            (8, 22),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.6,
            (255, 255, 255),
            2,
            cv2.LINE_AA,
        )
        images.append(f)
    rows = [np.concatenate(images[r * 3 : r * 3 + 3], 1) for r in range(tiles // 3)]
    cv2.imwrite(str(out), np.concatenate(rows, 0))
    return {
        "figure": params.figure,
        "frames": len(frames),
        "seconds": seconds,
        "fps_rendered": len(frames) / seconds,
        "size": [params.width, params.height],
    }


def main() -> None:
    names = sys.argv[1:] or [
        "metronome",
        "pendulum",
        "contraption",
        "lamp",
        "walker",
        "stairs",
        "bvh",
    ]
    results = []
    for name in names:
        extra = {"bvh_path": str(WALK)} if name == "bvh" else {}
        if name == "bvh" and not WALK.is_file():
            print(f"skip bvh: {WALK} not present")
            continue
        r = contact_sheet(
            SynthParams(figure=name, frames=90, **extra), REPO / "docs" / f"figures-{name}.png"
        )
        print(json.dumps(r))
        results.append(r)
    (REPO / "bench" / "results").mkdir(exist_ok=True)
    (REPO / "bench" / "results" / "synth.json").write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
