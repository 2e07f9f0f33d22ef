"""docs/snake_refine.png: snake.refine on synth.figure walker (60 frames, seed 0, 640x480, noise 3,
h264): for three parts, frame 0 with the truth polygon (green), snake.fit's (cyan), the refined
one (red) and the one snake.refine v1 gave (orange: no inward shift over 1.5 px, reach 4 px), and
beside it the spread the refinement measures (per pixel, the median
|frame - median| of the part's found frames carried back into first-frame coordinates; black:
still in the part's frame, white: moving; grey hatching: left out under nearer parts).

    .venv/bin/python docs/snake_refine_figure.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.geometry import polygon_iou  # noqa: E402
from nodes.outline_motion import RefineParams, part_spreads, refine_outlines  # noqa: E402
from nodes.snake import fit_contours  # noqa: E402
from nodes.snake_params import SnakeParams  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.track import TrackParams, track_parts  # noqa: E402

SCALE = 6
PARTS = ("foot_near", "shin_near", "forearm")


def draw(img: np.ndarray, polygon: np.ndarray, origin: np.ndarray, colour) -> None:
    pts = np.round((polygon - origin + 0.5) * SCALE * 16).astype(np.int32)
    cv2.polylines(img, [pts], True, colour, 1, cv2.LINE_AA, 4)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        params = SynthParams(figure="walker", frames=60, noise_sigma=3.0, compression="h264")
        video, contours, truth = synthesize(params, Path(tmp))
        frames = list(video.frames())
    fitted = fit_contours(frames[0], contours, SnakeParams())
    tracks = track_parts(iter(frames), fitted, TrackParams(), fps=video.fps)
    refine = RefineParams()
    refined, _ = refine_outlines(iter(frames), tracks, refine)
    # v1 moved every shift half-way and used none over 1.5 px (smoothed shifts stay within
    # max_shift_out, so moved_share is the flat weight)
    v1, _ = refine_outlines(iter(frames), tracks, RefineParams(reach=4.0, max_shift_in=1.5))
    spreads, _ = part_spreads(iter(frames), tracks, refine)
    rows = []
    for name in PARTS:
        spread, origin, _n = spreads[name]
        h, w = spread.shape
        x0, y0 = int(origin[0]), int(origin[1])
        crop = np.zeros((h, w, 3), np.uint8)
        ys, xs = slice(max(y0, 0), y0 + h), slice(max(x0, 0), x0 + w)
        part = frames[0][ys, xs]
        crop[
            ys.start - y0 : ys.start - y0 + part.shape[0],
            xs.start - x0 : xs.start - x0 + part.shape[1],
        ] = part
        left = cv2.resize(crop, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)
        grey = np.clip(np.nan_to_num(spread, nan=0.0) * 8, 0, 255).astype(np.uint8)
        right = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
        hatch = np.isnan(spread) & ((np.add.outer(np.arange(h), np.arange(w)) % 4) < 2)
        right[hatch] = (90, 90, 90)
        right = cv2.resize(right, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)
        true = truth.world_polygons[name][0]
        for img in (left, right):
            draw(img, true, origin, (0, 255, 0))
            draw(img, fitted[name], origin, (255, 255, 0))
            draw(img, v1[name], origin, (0, 165, 255))
            draw(img, refined[name], origin, (0, 0, 255))
        label = (
            f"{name}: snake.fit {polygon_iou(fitted[name], true):.3f}, "
            f"refined {polygon_iou(refined[name], true):.3f} (v1 {polygon_iou(v1[name], true):.3f})"
        )
        row = np.hstack([left, np.full((left.shape[0], 6, 3), 255, np.uint8), right])
        bar = np.full((28, row.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, label, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(np.vstack([bar, row]))
    width = max(r.shape[1] for r in rows)
    sheet = np.vstack(
        [np.pad(r, ((0, 8), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    )
    out = REPO / "docs" / "snake_refine.png"
    cv2.imwrite(str(out), sheet)
    print(f"wrote {out} ({sheet.shape[1]}x{sheet.shape[0]})")


if __name__ == "__main__":
    main()
