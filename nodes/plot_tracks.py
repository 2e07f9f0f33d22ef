"""plot.tracks: a contact sheet of the tracked parts over the clip, to look at before tuning cues.

Tiles evenly spaced over the tracked frames (the first and the last included): each part's
polygon at its pose, green where it was found and red where it was lost (the coasting
prediction, or track.hinged's guess left lost), its name on the first tile; the accepted pivots
(``pivots``, optional) as white crosses where the parts carry them; the outlines (``contours``,
optional, e.g. the rough outlines before snake.fit) in yellow on the tile of the frame each was
drawn on (a tile is added for it). Tiles are cropped to the box the parts span on the frames they
were found on, and scaled to ``tile_width_px``. Coordinates: image px of the tracks' clip (x right, y down).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.file_kinds import PngFile
from nodes.png import write_png
from nodes.render import contact_sheet
from nodes.transforms import apply_transforms
from nodes.types import WORLD, Contours, PartTracks, PivotGraph

FOUND, LOST, PIVOT, OUTLINE = (0, 220, 0), (0, 0, 255), (255, 255, 255), (0, 230, 255)  # BGR
SHIFT = 4  # sub-pixel bits of the drawn lines


class TrackPlotParams(BaseModel):
    """Parameters of plot.tracks."""

    frames: int = Field(
        12,
        ge=1,
        le=200,
        description="tiles, evenly spaced over the tracked frames (the first and the last too)",
        json_schema_extra={"unit": "frames"},
    )
    columns: int = Field(
        4, ge=1, le=20, description="tiles per row", json_schema_extra={"unit": "1"}
    )
    crop: bool = Field(
        True,
        description="crop every tile to the box the parts span over the clip (plus margin_px); "
        "false: whole frames",
        json_schema_extra={"unit": ""},
    )
    margin_px: int = Field(
        20, ge=0, le=1000, description="margin of the crop", json_schema_extra={"unit": "px"}
    )
    tile_width_px: int = Field(
        320, ge=64, le=4000, description="width of a tile", json_schema_extra={"unit": "px"}
    )
    path: PngFile = Field(
        "",
        description="also write the PNG here (empty = only the Image output)",
        json_schema_extra={"unit": ""},
    )


def tile_rows(count: int, frames: int) -> list[int]:
    """``frames`` rows evenly spaced over ``count`` (0 and count - 1 included, no repeats)."""
    return sorted({int(round(r)) for r in np.linspace(0, count - 1, min(frames, count))})


def crop_box(tracks: PartTracks, margin: int, crop: bool) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) px: the frame, or the box every part's polygon spans over the frames it
    was found on (a lost part's coasting prediction may fly off) plus ``margin``, clipped to the
    frame."""
    w, h = tracks.size
    if not crop:
        return 0, 0, w, h
    found = [tracks.polygons(n)[~tracks.lost[n]].reshape(-1, 2) for n in tracks.names]
    if not sum(len(f) for f in found):
        return 0, 0, w, h
    points = np.concatenate(found)
    points = points[np.isfinite(points).all(1)]
    lo = np.floor(points.min(0) - margin).astype(int)
    hi = np.ceil(points.max(0) + margin).astype(int)
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), w), min(int(hi[1]), h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return 0, 0, w, h
    return x0, y0, x1, y1


def draw_tile(
    frame: np.ndarray,
    row: int,
    tracks: PartTracks,
    box: tuple[int, int, int, int],
    width: int,
    pivots: PivotGraph | None = None,
    outlines: dict[str, np.ndarray] | None = None,
    names: bool = False,
) -> np.ndarray:
    """One tile (BGR uint8): ``frame`` (the clip's frame at tracks row ``row``) cropped to
    ``box``, scaled to ``width`` px, with the parts, pivots and ``outlines`` drawn on it."""
    import cv2

    x0, y0, x1, y1 = box
    scale = width / (x1 - x0)
    tile = cv2.resize(
        frame[y0:y1, x0:x1], (width, max(1, int(round((y1 - y0) * scale)))), cv2.INTER_AREA
    )

    def to_tile(points: np.ndarray) -> np.ndarray:
        return np.round((np.asarray(points, float) - (x0, y0)) * scale * (1 << SHIFT)).astype(
            np.int32
        )

    for poly in (outlines or {}).values():
        cv2.polylines(tile, [to_tile(poly)], True, OUTLINE, 1, cv2.LINE_AA, SHIFT)
    for name in tracks.names:
        poly = apply_transforms(tracks.transforms[name][row : row + 1], tracks.reference[name])[0]
        colour = LOST if tracks.lost[name][row] else FOUND
        cv2.polylines(tile, [to_tile(poly)], True, colour, 1, cv2.LINE_AA, SHIFT)
        if names:  # white on a dark rim: legible over any texture
            at = tuple(int(v) for v in (poly.mean(0) - (x0, y0)) * scale)
            for ink, weight in (((0, 0, 0), 3), ((255, 255, 255), 1)):
                cv2.putText(tile, name, at, cv2.FONT_HERSHEY_SIMPLEX, 0.4, ink, weight, cv2.LINE_AA)
    for e in pivots.edges if pivots else []:
        if not e.get("accepted"):
            continue
        carrier = e["b"] if e["a"] == WORLD else e["a"]
        if e["a"] == WORLD:
            at = np.asarray(e["pivot"], float)
        else:
            A = tracks.transforms[carrier][row : row + 1]
            at = apply_transforms(A, np.asarray(e["pivot_in"][carrier], float))[0, 0]
        c = to_tile(at)
        d = 4 << SHIFT
        for a, b in (((-d, 0), (d, 0)), ((0, -d), (0, d))):
            cv2.line(tile, tuple(c + a), tuple(c + b), PIVOT, 1, cv2.LINE_AA, SHIFT)
    return tile


def tracks_sheet(
    video,
    tracks: PartTracks,
    params: TrackPlotParams,
    pivots: PivotGraph | None = None,
    contours: Contours | None = None,
) -> np.ndarray:
    """The contact sheet (BGR uint8) of ``tracks`` over ``video``'s frames (module doc)."""
    rows = tile_rows(len(tracks), params.frames)
    box = crop_box(tracks, params.margin_px, params.crop)
    # each outline on the row of the frame it was drawn on (a part outlined later: its own)
    outlines: dict[int, dict[str, np.ndarray]] = {}
    for name, polygon in contours.parts.items() if contours is not None else ():
        row = contours.frame_of(name) - tracks.start_frame
        if 0 <= row < len(tracks):
            outlines.setdefault(row, {})[name] = np.asarray(polygon, float)
    rows = sorted(set(rows) | set(outlines))
    tiles = []
    for i, row in enumerate(rows):
        frame = video.frame(tracks.start_frame + row)
        tile = draw_tile(
            frame, row, tracks, box, params.tile_width_px, pivots, outlines.get(row), names=i == 0
        )
        tiles.append((tracks.start_frame + row, tile))
    return contact_sheet(tiles, params.columns)


@node(
    "plot.tracks",
    version=1,
    params=TrackPlotParams,
    inputs={
        "video": "Video",
        "tracks": "PartTracks",
        "pivots": "PivotGraph",
        "contours": "Contours",
    },
    outputs={"image": "Image"},
    optional_inputs=("pivots", "contours"),
)
def run_plot_tracks(
    ctx, params: TrackPlotParams, video, tracks: PartTracks, pivots=None, contours=None
):
    """Contact sheet of the tracked polygons (found / lost), the pivots and the outlines."""

    from nodes.types import Image

    if tracks.start_frame + len(tracks) > video.frame_count:
        raise NodeError(
            f"plot.tracks: the tracks cover frames {tracks.start_frame}.."
            f"{tracks.start_frame + len(tracks) - 1} but the video has {video.frame_count}"
        )
    if tuple(tracks.size) != (video.width, video.height):
        raise NodeError(
            f"plot.tracks: the tracks are of a {tracks.size[0]}x{tracks.size[1]} clip, the video "
            f"is {video.width}x{video.height}"
        )
    pixels = tracks_sheet(video, tracks, params, pivots, contours)
    if params.path:
        write_png(params.path, pixels, "plot.tracks")
        ctx.log(f"wrote {params.path}")
    return {"image": Image(pixels)}
