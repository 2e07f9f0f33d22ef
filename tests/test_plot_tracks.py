"""plot.tracks: the contact sheet of tracked polygons, found in green and lost in red, where the
tracks put them."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from engine.registry import NodeError
from nodes.pivots import PivotParams, detect_pivots
from nodes.plot_tracks import (
    FOUND,
    LOST,
    TrackPlotParams,
    crop_box,
    run_plot_tracks,
    tile_rows,
)
from nodes.track import TrackParams, track_parts
from tests.track_clips import metronome_parts, render_clip

GAP, LABEL = 6, 18  # nodes/render.py contact_sheet's layout


def test_tile_rows_spread_over_the_clip() -> None:
    assert tile_rows(10, 4) == [0, 3, 6, 9]
    assert tile_rows(5, 12) == [0, 1, 2, 3, 4]
    assert tile_rows(1, 3) == [0]


def line_colour_near(sheet: np.ndarray, x: float, y: float, colour: tuple) -> bool:
    """Whether a pixel within 1 px of (x, y) (sheet px) is mostly ``colour`` (BGR, one channel
    high): the drawn line is 1 px, anti-aliased."""
    i = int(np.argmax(colour))
    xi, yi = int(round(x)), int(round(y))
    patch = sheet[yi - 1 : yi + 2, xi - 1 : xi + 2].astype(int)
    others = np.delete(patch, i, axis=2).max(axis=2)
    return bool((patch[..., i] - others > 80).any())


def test_sheet_draws_each_part_where_tracked_found_green_lost_red(tmp_path, ctx) -> None:
    video, contours, _truth = render_clip(tmp_path / "m.mp4", metronome_parts(), 12)
    tracks = track_parts(video.frames(), contours.parts, TrackParams(), fps=video.fps)
    assert not any(tracks.lost[n].any() for n in tracks.names)
    # the beater flagged lost from row 6 on: red there, at the pose the tracks report
    lost = {n: v.copy() for n, v in tracks.lost.items()}
    lost["beater"][6:] = True
    tracks = dataclasses.replace(tracks, lost=lost)
    graph = detect_pivots(tracks, PivotParams(world=False))
    params = TrackPlotParams(frames=4, columns=2, tile_width_px=240, path=str(tmp_path / "t.png"))
    image = run_plot_tracks(ctx, params, video, tracks, pivots=graph)["image"].pixels
    assert cv2.imread(str(tmp_path / "t.png")).shape == image.shape
    rows = tile_rows(len(tracks), 4)
    x0, y0, x1, y1 = crop_box(tracks, params.margin_px, True)
    scale = params.tile_width_px / (x1 - x0)
    th = int(round((y1 - y0) * scale))
    checked = 0
    for k, row in enumerate(rows):
        r, c = divmod(k, params.columns)
        ox, oy = GAP + c * (params.tile_width_px + GAP), GAP + r * (th + LABEL + GAP)
        for name in tracks.names:
            poly = tracks.polygons(name)[row]
            colour = LOST if tracks.lost[name][row] else FOUND
            # the midpoints of the polygon's edges, in sheet px
            mids = 0.5 * (poly + np.roll(poly, -1, axis=0))
            for x, y in (mids - (x0, y0)) * scale + (ox, oy):
                assert line_colour_near(image, x, y, colour), (row, name, x, y)
                checked += 1
    assert checked >= 4 * 8
    # a red beater only where it is flagged lost
    assert [tracks.lost["beater"][r] for r in rows] == [False, False, True, True]


def test_each_outline_on_the_frame_it_was_drawn_on(tmp_path, ctx) -> None:
    """An outline drawn on a later frame (part_frames) gets a tile of its own frame, and is drawn
    in yellow there; the others on the outlines' frame."""
    from nodes.types import Contours

    video, contours, _truth = render_clip(tmp_path / "m.mp4", metronome_parts(), 12)
    tracks = track_parts(video.frames(), contours.parts, TrackParams(), fps=video.fps)
    drawn = {n: np.asarray(p, float) + 3.0 for n, p in contours.parts.items()}  # off the parts
    later = Contours(drawn, frame=0, part_frames={"beater": 5})
    params = TrackPlotParams(frames=2, columns=3, tile_width_px=240)
    image = run_plot_tracks(ctx, params, video, tracks, contours=later)["image"].pixels
    x0, y0, x1, y1 = crop_box(tracks, params.margin_px, True)
    scale = params.tile_width_px / (x1 - x0)
    # rows 0 and 11, and 5 for the beater: three tiles in one row
    assert image.shape[1] == GAP + 3 * (params.tile_width_px + GAP), image.shape
    for name, k in (("base", 0), ("beater", 1)):
        poly = drawn[name]
        mids = 0.5 * (poly + np.roll(poly, -1, axis=0))
        ox, oy = GAP + k * (params.tile_width_px + GAP), GAP
        hits = [image_is_yellow(image, x, y) for x, y in (mids - (x0, y0)) * scale + (ox, oy)]
        assert all(hits), (name, hits)


def image_is_yellow(sheet: np.ndarray, x: float, y: float) -> bool:
    """Whether a pixel within 1 px of (x, y) is yellow (BGR: green and red high, blue low)."""
    xi, yi = int(round(x)), int(round(y))
    patch = sheet[yi - 1 : yi + 2, xi - 1 : xi + 2].astype(int)
    return bool(((patch[..., 1] > 150) & (patch[..., 2] > 150) & (patch[..., 0] < 90)).any())


def test_tracks_of_another_clip_are_an_error(tmp_path, ctx) -> None:
    video, contours, _ = render_clip(tmp_path / "m.mp4", metronome_parts(), 6)
    tracks = track_parts(video.frames(), contours.parts, TrackParams(), fps=video.fps)
    short, _, _ = render_clip(tmp_path / "s.mp4", metronome_parts(), 4)
    with pytest.raises(NodeError, match="the video has 4"):
        run_plot_tracks(ctx, TrackPlotParams(), short, tracks)
