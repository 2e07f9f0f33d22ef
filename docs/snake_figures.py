"""docs/snake_fits.png: snake.fit on frame 0 of four synth figures (rough outline red, truth
polygon green, snake cyan), with each panel's worst part and its IoU.

    .venv/bin/python docs/snake_figures.py

The bvh panel is rendered from the Bandai Namco Research motion dataset (CC BY-NC 4.0,
../shared/data/mocap_bandai); it is skipped when that file is absent.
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
from nodes.snake import fit_contours  # noqa: E402
from nodes.snake_params import SnakeParams  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402

DOCS = REPO / "docs"
BVH = REPO.parent / "shared" / "data" / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"
SCALE = 2  # panels drawn at 2x, polylines at sub-pixel precision


def panel(params: SynthParams, label: str) -> np.ndarray:
    """Frame 0 with the three outlines, cropped to the figure, and a title line."""
    with tempfile.TemporaryDirectory() as tmp:
        video, rough, truth = synthesize(params, Path(tmp))
        frame = video.frame(0)
    fits = fit_contours(frame, rough, SnakeParams())
    iou = {n: polygon_iou(p, truth.world_polygons[n][0], video.size) for n, p in fits.items()}
    worst = min(iou, key=iou.get)
    img = cv2.resize(frame, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_CUBIC)
    for name in fits:
        for poly, colour in (
            (np.asarray(rough.parts[name], float), (40, 40, 230)),
            (truth.world_polygons[name][0], (60, 200, 60)),
            (fits[name], (230, 230, 40)),
        ):
            pts = np.round(poly * SCALE * 4).astype(np.int32)
            cv2.polylines(img, [pts], True, colour, 1, cv2.LINE_AA, 2)
    every = np.concatenate([np.asarray(p, float) for p in rough.parts.values()]) * SCALE
    x0, y0 = np.maximum(every.min(0) - 12, 0).astype(int)
    x1, y1 = np.minimum(every.max(0) + 12, img.shape[1::-1]).astype(int)
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
    title = f"{label}: worst {worst} {iou[worst]:.3f}"
    (text_w, _), _ = cv2.getTextSize(title, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    if text_w + 8 > crop.shape[1]:  # a narrow figure: widen the panel for its title
        crop = np.pad(crop, ((0, 0), (0, text_w + 8 - crop.shape[1]), (0, 0)), constant_values=255)
    strip = np.full((28, crop.shape[1], 3), 255, np.uint8)
    cv2.putText(strip, title, (4, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    crop = np.concatenate([strip, crop], 0)
    print(title)
    return crop


def main() -> None:
    cases = [
        (
            SynthParams(figure="contraption", frames=1, noise_sigma=3.0, texture="rich"),
            "contraption rich",
        ),
        (SynthParams(figure="lamp", frames=1, noise_sigma=3.0, texture="flat"), "lamp flat"),
        (SynthParams(figure="walker", frames=1, noise_sigma=3.0, texture="flat"), "walker flat"),
    ]
    if BVH.is_file():
        cases.append(
            (
                SynthParams(figure="bvh", frames=60, noise_sigma=3.0, bvh_path=str(BVH)),
                "bvh (CC BY-NC)",
            )
        )
    panels = [panel(p, label) for p, label in cases]
    height = max(p.shape[0] for p in panels)
    padded = [
        np.pad(p, ((0, height - p.shape[0]), (0, 8), (0, 0)), constant_values=255) for p in panels
    ]
    cv2.imwrite(str(DOCS / "snake_fits.png"), np.concatenate(padded, 1))
    print(f"wrote {DOCS / 'snake_fits.png'}")


if __name__ == "__main__":
    main()
