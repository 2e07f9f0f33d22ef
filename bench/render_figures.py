"""Figures for docs/render.md: the demo's contact sheet, a close-up, the plate and sprites.

Runs the demo chain through the node functions (synthetic metronome -> snake.fit -> track.parts ->
pivot.detect -> doll.build -> anticipation + drag bending + streak-lines -> render.video) and
writes docs/render-contact.png, docs/render-closeup.png, docs/render-plate-sprites.png.

    .venv/bin/python bench/render_figures.py
"""

from __future__ import annotations

import sys
import tempfile
import types
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DOCS = REPO / "docs"


def main() -> None:
    import cv2

    from nodes.anticipation import AnticipationParams, run_anticipation
    from nodes.augment import StreakParams, run_streaks
    from nodes.background import extract_sprites, plate_from_polygons
    from nodes.deform import DeformParams, run_deform
    from nodes.doll import DollParams, run_doll_build
    from nodes.kinematics import forward_kinematics
    from nodes.pivots import PivotParams, run_pivot_detect
    from nodes.render import contact_sheet, render_clip
    from nodes.snake import SnakeParams, run_snake_fit
    from nodes.synth import SynthParams, synthesize
    from nodes.track import TrackParams, run_track_parts
    from nodes.video import Video, probe

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ctx = types.SimpleNamespace(
            node_id="fig", workdir=tmp, progress=lambda *a, **k: None, log=lambda m: None
        )
        video, contours, _ = synthesize(
            SynthParams(figure="metronome", frames=150, seed=1, noise_sigma=3), tmp / "clip"
        )
        fit = run_snake_fit(ctx, SnakeParams(), video, contours)["polygons"]
        tracks = run_track_parts(ctx, TrackParams(), video, fit)["tracks"]
        pivots = run_pivot_detect(ctx, PivotParams(), tracks)["pivots"]
        built = run_doll_build(ctx, DollParams(), tracks, pivots)
        doll, pose = built["doll"], built["pose"]
        snap = run_anticipation(ctx, AnticipationParams(), pose)["pose"]
        bend = run_deform(ctx, DeformParams(), doll, snap)["deformation"]
        streaks = run_streaks(ctx, StreakParams(), doll, snap)["overlay"]
        plate, _ = plate_from_polygons(video, forward_kinematics(doll, pose), 0)
        sprites, _ = extract_sprites(video, doll, pose)
        stats = render_clip(
            video,
            doll,
            snap,
            pose,
            tmp / "out.mp4",
            plate=plate,
            sprites=sprites,
            overlays=[streaks],
            deformation=bend,
            side_by_side_path=tmp / "sbs.mp4",
            contact_frames=12,
        )
        DOCS.mkdir(exist_ok=True)
        cv2.imwrite(str(DOCS / "render-contact.png"), contact_sheet(stats["thumbs"]))

        # close-up: the frame where the new pose is farthest from the source pose
        col = pose.columns.index(f"{doll.parts[-1].name}.theta")
        row = int(np.argmax(np.abs(snap.values[:, col] - pose.values[:, col])))
        fps, w, h, n = probe(tmp / "sbs.mp4")
        pair = Video(tmp / "sbs.mp4", fps, w, h, n).frame(row)
        W = video.width
        ys, xs = slice(150, 470), slice(160, 480)
        crop = np.hstack([pair[ys, xs], np.full((320, 8, 3), 32, np.uint8), pair[ys, W:][:, xs]])
        crop = cv2.resize(crop, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
        for text, x in ((f"source, frame {row}", 10), ("rendered", 2 * 328 + 10)):
            cv2.putText(
                crop, text, (x, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA
            )
        cv2.imwrite(str(DOCS / "render-closeup.png"), crop)

        # plate and sprites (sprites over a grey checker so alpha shows)
        tiles = [cv2.resize(plate, (320, 240), interpolation=cv2.INTER_AREA)]
        for name in doll.names:
            rgba = sprites[name]["rgba"]
            sh, sw = rgba.shape[:2]
            yy, xx = np.mgrid[0:sh, 0:sw]
            checker = np.where(((yy // 8 + xx // 8) % 2)[..., None] == 0, 200, 150).astype(float)
            a = rgba[..., 3:4] / 255.0
            comp = (rgba[..., :3] * a + checker * (1 - a)).astype(np.uint8)
            scale = min(240 / sh, 200 / sw)
            comp = cv2.resize(comp, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
            canvas = np.full((240, comp.shape[1] + 20, 3), 32, np.uint8)
            canvas[
                (240 - comp.shape[0]) // 2 : (240 - comp.shape[0]) // 2 + comp.shape[0],
                10 : 10 + comp.shape[1],
            ] = comp
            tiles.append(canvas)
        cv2.imwrite(str(DOCS / "render-plate-sprites.png"), np.hstack(tiles))
    print("wrote docs/render-contact.png, docs/render-closeup.png, docs/render-plate-sprites.png")


if __name__ == "__main__":
    main()
