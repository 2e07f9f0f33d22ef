"""Render the figures of docs/augment.md: Futurist stills and cue frames on synthetic figures.

Run: .venv/bin/python docs/augment_figures.py   (writes docs/futurist-*.png, docs/cues-render-*.png)

Cue frames go through the compositor (nodes/render.py: render_clip) exactly as `render.video` does;
stills through nodes/futurist.py with the shipped presets. Phase events come from gait.phases on the
figure's truth pose (the same doll/pose a pipeline would feed it).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.augment import GhostParams, StreakParams, ghost_overlay, streak_overlay  # noqa: E402
from nodes.deform import DeformParams, deformation  # noqa: E402
from nodes.futurist import FuturistParams, paint_still, runs_of  # noqa: E402
from nodes.synth import SynthParams, figure_truth, render_frames, synthesize  # noqa: E402
from nodes.types import Events  # noqa: E402

DOCS = REPO / "docs"
PRESETS = REPO / "pipelines" / "presets" / "futurist.still"


def phase_events(truth) -> tuple[Events, str]:
    """gait.phases on the truth pose; the truth contact if that module is not usable."""
    try:
        from nodes.gait import GaitParams, gait_phases

        _, records, _ = gait_phases(truth.doll, truth.pose, GaitParams())
        off = [r for r in records if r.get("kind") == "phase" and r.get("state") == "off"]
        longest = max((r["end"] - r["start"] for r in off), default=len(truth.pose))
        if off and longest < 0.5 * len(truth.pose):
            return Events(records), "gait.phases"
        print(f"gait.phases gave off-floor intervals up to {longest} frames; using truth contact")
    except Exception as exc:  # the figures must still be made while gait.py evolves
        print(f"gait.phases unavailable ({exc}); using truth contact")
    items = []
    for foot, on in truth.contact.items():
        for a, b in runs_of(~on):
            items.append({"kind": "phase", "foot": foot, "state": "off", "start": a, "end": b})
    return Events(items), "truth contact"


def still(figure: str, frames: int, preset: str | None, out: Path, **extra) -> None:
    import cv2

    sp = SynthParams(figure=figure, frames=frames)
    truth = figure_truth(sp)
    events, source = phase_events(truth)
    params = {}
    if preset:
        params = yaml.safe_load((PRESETS / f"{preset}.yaml").read_text())["params"]
    params.update(extra)
    frame = next(iter(render_frames(sp, truth)))
    img, summary = paint_still(truth.doll, truth.pose, FuturistParams(**params), events, frame)
    cv2.imwrite(str(out), img)
    print(
        f"{out.name}: {summary['hulls']} hulls, {summary['streaks']} streaks, "
        f"{summary['ghosts']} ghosts; phases from {source}; {summary['intervals']}"
    )


def label(img: np.ndarray, text: str) -> np.ndarray:
    import cv2

    img = img.copy()
    cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 3, cv2.LINE_AA)
    cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA)
    return img


def cue_sheet(
    figure: str,
    frames: int,
    rows: list[int],
    out: Path,
    crop=None,
    streaks=None,
    ghosts=None,
    deform=None,
    cols: int = 3,
) -> None:
    import cv2

    from nodes.render import render_clip
    from nodes.video import Video

    sp = SynthParams(figure=figure, frames=frames)
    with tempfile.TemporaryDirectory() as tmp:
        video, _, truth = synthesize(sp, Path(tmp))
        doll, pose = truth.doll, truth.pose
        overlays = []
        if streaks is not None:
            overlays.append(streak_overlay(doll, pose, StreakParams(**streaks)))
        if ghosts is not None:
            overlays.append(ghost_overlay(doll, pose, GhostParams(**ghosts)))
        deform_out = deformation(doll, pose, DeformParams(**deform)) if deform is not None else None
        path = Path(tmp) / "out.mp4"
        render_clip(video, doll, pose, pose, path, overlays=overlays, deformation=deform_out)
        rendered = Video(path, video.fps, video.width, video.height, len(pose))
        picked = {i: f for i, f in enumerate(rendered.frames()) if i in rows}
    tiles = []
    for r in rows:
        f = picked[r]
        if crop is not None:
            x0, y0, x1, y1 = crop
            f = f[y0:y1, x0:x1]
        tiles.append(label(f, f"frame {r}"))
    while len(tiles) % cols:
        tiles.append(np.full_like(tiles[0], 255))
    sheet = np.vstack([np.hstack(tiles[i : i + cols]) for i in range(0, len(tiles), cols)])
    cv2.imwrite(str(out), sheet)
    print(f"{out.name}: frames {rows}")


def main() -> None:
    still("stairs", 80, "version-I", DOCS / "futurist-stairs-version-I.png", travel=0.6)
    still("stairs", 80, "version-II", DOCS / "futurist-stairs-version-II.png", travel=0.6)
    still("walker", 66, None, DOCS / "futurist-walker.png", travel=0.5)
    metronome_crop = (150, 120, 490, 470)
    cue_sheet(
        "metronome",
        60,
        [8, 14, 20, 26, 32, 38],
        DOCS / "cues-render-streaks-bend.png",
        crop=metronome_crop,
        streaks={},
        deform={},
    )
    cue_sheet(
        "metronome",
        60,
        [8, 20, 32],
        DOCS / "cues-render-ghosts.png",
        crop=metronome_crop,
        ghosts={"width": 3, "opacity": 0.7},
    )
    cue_sheet(
        "contraption",
        60,
        [10, 20, 30, 40],
        DOCS / "cues-render-squash-streaks.png",
        crop=(80, 40, 620, 440),
        cols=2,
        streaks={},
        deform={"max_stretch": 1.3, "stretch_gain": 0.0006},
    )


if __name__ == "__main__":
    main()
