"""docs/hinge_bvh.png: the mocap walker's far leg, track.parts alone (top) and after track.hinged
(bottom), every 8th frame; docs/hinge_chain_bvh.png: its far arm outlined on frame 8, after
track.hinged (the upper arm and forearm hinged as a chain). Red: truth; green: found; magenta:
flagged lost (the hinge's guess).

    .venv/bin/python docs/hinge_figures.py

Rendered from the Bandai Namco Research motion dataset (CC BY-NC 4.0, ../shared/data/mocap_bandai).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nodes.hinge import HingeParams, hinge_parts  # noqa: E402
from nodes.pivot_params import PivotParams  # noqa: E402
from nodes.pivots import detect_pivots  # noqa: E402
from nodes.synth import SynthParams, synthesize  # noqa: E402
from nodes.track import TrackParams, track_parts  # noqa: E402
from nodes.transforms import apply_transforms  # noqa: E402

DOCS = REPO / "docs"
BVH = REPO.parent / "shared" / "data" / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"
FAR_LEG = ("thigh_L", "shin_L", "foot_L")
FRAMES = range(8, 60, 8)


def row(
    frames: list[np.ndarray], tracks, truth, title: str, parts=FAR_LEG, rows=FRAMES, height=640
) -> np.ndarray:
    tiles = []
    for t in rows:
        img = cv2.resize(frames[t], None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
        for name in parts:
            poly = apply_transforms(
                tracks.transforms[name][t : t + 1], np.asarray(tracks.reference[name], float)
            )[0]
            for p, colour in (
                (truth.world_polygons[name][t], (40, 40, 230)),
                (poly, (230, 40, 230) if tracks.lost[name][t] else (40, 230, 40)),
            ):
                pts = np.round(p * 2 * 4).astype(np.int32)
                cv2.polylines(img, [pts], True, colour, 2, cv2.LINE_AA, 2)
        shown = np.concatenate([truth.world_polygons[n][t] for n in parts]) * 2
        cx = int(shown[:, 0].mean())
        y0 = max(0, int(shown[:, 1].max()) + 40 - height)  # from the lowest part up
        tile = np.ascontiguousarray(img[y0 : y0 + height, max(0, cx - 200) : cx + 200])
        cv2.putText(tile, str(t), (8, 34), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (40, 230, 230), 3)
        tiles.append(np.pad(tile, ((0, height - tile.shape[0]), (0, 400 - tile.shape[1]), (0, 0))))
    strip = np.full((44, 400 * len(tiles), 3), 255, np.uint8)
    cv2.putText(strip, title, (8, 32), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (0, 0, 0), 2, cv2.LINE_AA)
    return np.concatenate([strip, np.concatenate(tiles, 1)], 0)


def far_arm_chain(frames: list[np.ndarray], truth, fps: float) -> None:
    """The far arm outlined (true polygons) on frame 8, the rest on frame 0."""
    late = ("upper_arm_L", "forearm_L")
    polygons = {n: p[8 if n in late else 0] for n, p in truth.world_polygons.items()}
    tracks = track_parts(
        iter(frames), polygons, TrackParams(), fps=fps, part_rows=dict.fromkeys(late, 8)
    )
    graph = detect_pivots(tracks, PivotParams())
    hinged, _, _ = hinge_parts(lambda a, b: iter(frames[a:b]), tracks, graph, HingeParams())
    print("far arm found after track.hinged", {n: int((~hinged.lost[n]).sum()) for n in late})
    sheet = np.concatenate(
        [
            row(frames, hinged, truth, "far arm outlined on 8: + track.hinged", late, r, 400)
            for r in ((4, 8, 12, 20), (26, 40, 44, 47))
        ],
        0,
    )
    cv2.imwrite(str(DOCS / "hinge_chain_bvh.png"), cv2.resize(sheet, None, fx=0.5, fy=0.5))
    print(f"wrote {DOCS / 'hinge_chain_bvh.png'}")


def main() -> None:
    params = SynthParams(
        figure="bvh", width=640, height=480, frames=60, noise_sigma=3.0, bvh_path=str(BVH)
    )
    with tempfile.TemporaryDirectory() as tmp:
        video, _rough, truth = synthesize(params, Path(tmp))
        frames = list(video.frames())
        polygons = {n: p[0] for n, p in truth.world_polygons.items()}
        tracks = track_parts(iter(frames), polygons, TrackParams(), fps=video.fps)
        graph = detect_pivots(tracks, PivotParams())
        hinged, _, _ = hinge_parts(lambda a, b: iter(frames[a:b]), tracks, graph, HingeParams())
    found = {n: int((~tracks.lost[n]).sum()) for n in FAR_LEG}
    after = {n: int((~hinged.lost[n]).sum()) for n in FAR_LEG}
    print("found by track.parts", found, "after track.hinged", after)
    sheet = np.concatenate(
        [row(frames, tracks, truth, "track.parts"), row(frames, hinged, truth, "+ track.hinged")], 0
    )
    cv2.imwrite(str(DOCS / "hinge_bvh.png"), cv2.resize(sheet, None, fx=0.5, fy=0.5))
    print(f"wrote {DOCS / 'hinge_bvh.png'}")
    far_arm_chain(frames, truth, video.fps)


if __name__ == "__main__":
    main()
