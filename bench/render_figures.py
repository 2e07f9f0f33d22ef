"""Figures for docs/render.md: the demo's contact sheet, a close-up, the plate and sprites.

Runs the demo chain through the node functions (synthetic metronome -> snake.fit -> track.parts ->
pivot.detect -> doll.build -> anticipation + drag bending + streak-lines -> render.video) and
writes docs/render-contact.png, docs/render-closeup.png, docs/render-plate-sprites.png.

    .venv/bin/python bench/render_figures.py [--skip-demo]   (--skip-demo: only the truth-doll
    figures, render-ghosts.png and render-walker.png)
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
    from nodes.pivot_params import PivotParams
    from nodes.pivots import run_pivot_detect
    from nodes.render import contact_sheet, render_clip
    from nodes.snake import run_snake_fit
    from nodes.snake_params import SnakeParams
    from nodes.synth import SynthParams, synthesize
    from nodes.track import TrackParams, run_track_parts
    from nodes.video import Video, probe

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ctx = types.SimpleNamespace(
            node_id="fig", workdir=tmp, progress=lambda *a, **k: None, log=lambda m: None
        )
        if "--skip-demo" in sys.argv:
            _extra_figures(ctx, tmp)
            return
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
        _extra_figures(ctx, tmp)
    print(
        "wrote docs/render-contact.png, render-closeup.png, render-plate-sprites.png, "
        "render-ghosts.png, render-walker.png"
    )


def _extra_figures(ctx, tmp: Path) -> None:
    """Ghosting on the metronome and the exaggerated walker (truth dolls: no tracking needed)."""
    if True:
        # ghosting (silhouette echoes) on the truth doll, source | rendered
        from nodes.augment import GhostParams, run_ghosts

        truth_doll, truth_pose = _truth("metronome", tmp / "metro")
        ghosts = run_ghosts(ctx, GhostParams(mode="silhouette"), truth_doll, truth_pose)["overlay"]
        metro = _video(tmp / "metro")
        _pair_still(
            metro,
            truth_doll,
            truth_pose,
            truth_pose,
            [ghosts],
            tmp,
            DOCS / "render-ghosts.png",
            row=40,
            box=(140, 120, 500, 470),
            labels=("source", "ghosts (silhouette echoes)"),
        )

        # the walker, joint angles exaggerated 1.5x about their means (truth doll)
        walker_doll, walker_pose = _truth("walker", tmp / "walker")
        values = walker_pose.values.copy()
        for col in walker_pose.angle_columns()[1:]:
            i = walker_pose.columns.index(col)
            mean = values[:, i].mean()
            values[:, i] = mean + 1.5 * (values[:, i] - mean)
        _pair_still(
            _video(tmp / "walker"),
            walker_doll,
            walker_pose.with_values(values),
            walker_pose,
            [],
            tmp,
            DOCS / "render-walker.png",
            row=17,
            box=(140, 80, 380, 470),
            labels=("source", "angles x1.5"),
        )


def _truth(figure: str, out_dir: Path):
    from nodes.synth import SynthParams, synthesize

    _, _, truth = synthesize(SynthParams(figure=figure, frames=60), out_dir)
    return truth.doll, truth.pose


def _video(out_dir: Path):
    from nodes.video import Video, probe

    fps, w, h, n = probe(out_dir / "clip.mp4")
    return Video(out_dir / "clip.mp4", fps, w, h, n)


def _pair_still(video, doll, pose, source_pose, overlays, tmp, path, row, box, labels) -> None:
    """Render ``pose`` and write source | rendered of one frame, cropped to box, at 2x."""
    import cv2

    from nodes.render import render_clip

    render_clip(video, doll, pose, source_pose, tmp / "pair.mp4", overlays=overlays)
    from nodes.video import Video, probe

    fps, w, h, n = probe(tmp / "pair.mp4")
    rendered = Video(tmp / "pair.mp4", fps, w, h, n).frame(row)
    source = video.frame(row)
    x0, y0, x1, y1 = box
    gap = np.full((y1 - y0, 8, 3), 32, np.uint8)
    still = np.hstack([source[y0:y1, x0:x1], gap, rendered[y0:y1, x0:x1]])
    still = cv2.resize(still, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
    for text, x in ((f"{labels[0]}, frame {row}", 10), (labels[1], 2 * (x1 - x0 + 8) + 10)):
        cv2.putText(
            still, text, (x, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA
        )
    cv2.imwrite(str(path), still)


if __name__ == "__main__":
    main()
