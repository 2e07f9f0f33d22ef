"""The recovery chain on real footage: video.read -> contours.load -> snake.fit -> track.parts ->
pivot.detect, with outlines drawn by eye on frame 0 (tests/data/<clip>.contours.json).

Skipped with a reason where ../shared/data is absent (conftest ``shared_data``). Measured figures
that miss the issue's bound are kept as strict xfails whose reason gives the figure (see the
report in docs/snake.md, "Real footage").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nodes.io import load_contours, read_video
from nodes.snake import SnakeParams, fit_contours, polygon_iou

DATA = Path(__file__).parent / "data"
# smooth, fast bobs: a wider LK window, one more pyramid level, laxer correlation while tracking and
# when recovering (measured with the current track.parts: FAST_BOB without the two correlation
# settings loses the bauble in 276 of 305 frames; with them in 0, centroid within 4.4 px median,
# 9.9 px max, of the red pixels' centroid, which leaves out the metal cap)
FAST_BOB = dict(
    window=21,
    pyramid_levels=4,
    track_correlation=0.1,
    recover_correlation=0.5,
    max_photometric=6.0,
)
# a ball that spins on its string: its texture never looks like the reference frame again, so no
# correlation floor while tracking, and rigid motions (similarities shrink the polygon to a point:
# measured scale 0.11 by frame 300)
SPINNING_BOB = dict(FAST_BOB, track_correlation=-1.0, recover_correlation=0.2, allow_scale=False)


def recover(
    shared_data: Path,
    clip: str,
    path: str,
    frames: int | None = None,
    snake: SnakeParams | None = None,
    **track,
):
    """The chain from the outlines' frame (the contours JSON's "frame") for ``frames`` frames."""
    from nodes.pivots import PivotParams, detect_pivots
    from nodes.track import TrackParams, track_parts

    contours = load_contours(DATA / f"{clip}.contours.json")
    start = contours.frame
    video, _ = read_video(
        shared_data / path, start=start, stop=None if frames is None else start + frames
    )
    contours.frame, contours.size = 0, video.size  # frame relative to the clip's range
    polygons = fit_contours(video.frame(0), contours, snake or SnakeParams())
    tracks = track_parts(video.frames(), polygons, TrackParams(**track), fps=video.fps)
    return video, polygons, tracks, detect_pivots(tracks, PivotParams())


def red_mask(frame: np.ndarray) -> np.ndarray:
    """Pixels of the red bauble: red well above green and blue (BGR)."""
    b, g, r = (frame[..., i].astype(int) for i in range(3))
    return (r - np.maximum(g, b)) > 50


def test_snake_wraps_the_real_bauble(shared_data: Path) -> None:
    import cv2

    video, _ = read_video(shared_data / "pendulum_bauble" / "pendulum_bauble.mp4", stop=1)
    contours = load_contours(DATA / "pendulum_bauble.contours.json", size=video.size)
    frame = video.frame(0)
    fitted = fit_contours(frame, contours, SnakeParams())["bob"]
    mask = red_mask(frame).astype(np.uint8)
    found, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    truth = max(found, key=cv2.contourArea).reshape(-1, 2).astype(float)
    iou = polygon_iou(fitted, truth, video.size)
    # truth is the red body only: the snake also wraps the metal cap (about 4% of the area)
    # measured 0.864
    assert iou >= 0.85, f"snake vs red bauble IoU {iou:.3f}"


def world_edge(graph) -> dict:
    return next(e for e in graph.edges if e["a"] == "world")


def pivot_distance_spread(tracks, pivot: np.ndarray) -> float:
    """(max - min) / mean of the tracked bob centroid's distance to the pivot, tracked frames."""
    centre = tracks.polygons("bob").mean(axis=1)[~tracks.lost["bob"]]
    distance = np.hypot(*(centre - pivot).T)
    return float((distance.max() - distance.min()) / distance.mean())


PENDULUMS = [
    pytest.param(
        "pendulum_bauble", "pendulum_bauble/pendulum_bauble.mp4", None, FAST_BOB, id="bauble"
    ),
    pytest.param(
        "pendulum_globe",
        "pendulum_globe/film1_vga.mp4",
        600,
        SPINNING_BOB,
        marks=pytest.mark.xfail(
            strict=True,
            reason=(
                "measured (frames 122-721): track.parts loses the spinning ball in 306 of 600 "
                "frames (its texture never matches frame 122 again; looser settings hold it but "
                "drift: centroid-distance spread 180-226%); on the tracked frames the arc gives a "
                "world pivot at (281, -130) px, radius 254 px, distance spread 2.6% (max-min)/mean"
            ),
        ),
        id="globe",
    ),
]


@pytest.mark.parametrize("clip, path, frames, track", PENDULUMS)
def test_pendulum_world_pivot_above_frame(
    shared_data: Path, clip: str, path: str, frames, track: dict
) -> None:
    from nodes.doll import DollParams, build_doll

    video, _, tracks, graph = recover(shared_data, clip, path, frames, **track)
    lost = int(tracks.lost["bob"].sum())
    edge = world_edge(graph)
    assert edge["accepted"], "; ".join(graph.messages)
    pivot = np.asarray(edge["pivot"], float)
    spread = pivot_distance_spread(tracks, pivot)
    # the bounds: one world pivot above the frame, the bob's distance to it within 3%
    assert lost <= 0.05 * len(tracks), f"bob lost in {lost} of {len(tracks)} frames"
    assert pivot[1] < 0, f"world pivot at {pivot}: not above the frame"
    assert spread <= 0.03, f"bob-pivot distance varies by {100 * spread:.1f}%"
    # the bob's own rotation is not the swing: the pivot comes from the arc, and the doll hangs from
    # it with the arc's angle, so FK swings the centroid along the tracked path
    assert edge["source"] == "arc", edge["why"]
    doll, pose, report = build_doll(tracks, graph, DollParams())
    assert doll.hung_from_world() and report["root_angle"] == "arc"
    assert np.allclose(doll.root.pivot, pivot)
    centroid_rms = report["fk_residual_px"]["root_centroid_rms"]
    assert centroid_rms <= 0.01 * edge["radius_px"], f"FK centroid off by {centroid_rms:.1f} px"


def test_toy_robot_no_pivot_after_snake(shared_data: Path) -> None:
    """Through snake.fit first (the outlines of tests/data/toy_robot_lego.contours.json).

    Edge-only balloon (colour=False): the toy's parts touch parts of the same red and yellow, so
    the colour balloon eats the foot (measured: it keeps 10% of the outline's area).
    """
    _, polygons, _, graph = recover(
        shared_data,
        "toy_robot_lego",
        "toy_robot_lego/small_robot.mp4",
        None,
        SnakeParams(colour=False),
    )
    assert set(polygons) == {"propeller", "arm", "foot", "body"}
    accepted = [(e["a"], e["b"]) for e in graph.edges if e["accepted"]]
    assert accepted == [], f"pivots claimed on a still toy: {accepted}"
    text = "\n".join(graph.messages)
    assert "no pivot claimed anywhere in the clip" in text
    for name in polygons:  # every part is named with the reason it has no pivot
        assert f"part {name!r}: no pivot" in text, text
