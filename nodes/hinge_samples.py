"""What track.hinged compares: grey frames (blurred, decoded once where they fit in memory), the
parts' coverage masks per frame, and each part's reference samples (points inside its outline on
the row it is outlined on, and their grey values).

Coordinates: image px of the tracks' first frame (x right, y down).
"""

from __future__ import annotations

import numpy as np

from nodes.hinge_types import HingeParams
from nodes.transforms import apply_transforms, invert_transforms
from nodes.types import PartTracks


def reference_samples(
    grey0: np.ndarray, polygon: np.ndarray, hidden0: np.ndarray, max_points: int, inset: int
) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 2) on a grid inside ``polygon`` (at least ``inset`` px from its edge and from
    any part that may cover it on frame 0, ``hidden0`` bool image), and their grey values (K,)."""
    import cv2

    h, w = grey0.shape
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(polygon).astype(np.int32)], 1)
    mask &= ~hidden0.astype(np.uint8) & 1
    if inset > 0:
        mask = cv2.erode(mask, np.ones((2 * inset + 1, 2 * inset + 1), np.uint8))
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    step = max(1, int(np.ceil(np.sqrt(len(xs) / max_points))))
    keep = (xs % step == 0) & (ys % step == 0)
    pts = np.stack([xs[keep], ys[keep]], 1).astype(np.float64)
    return pts, grey0[ys[keep], xs[keep]].astype(np.float64)


def coverage_bits(polygons: dict[int, np.ndarray], size: tuple[int, int]) -> np.ndarray:
    """(h, w) int64: bit i set where polygon i covers the pixel."""
    import cv2

    w, h = size
    out = np.zeros((h, w), np.int64)
    for i, poly in polygons.items():
        pts = np.round(poly).astype(np.int32)
        x0, y0 = np.maximum(pts.min(0), 0)
        x1, y1 = np.minimum(pts.max(0) + 1, (w, h))
        if x1 <= x0 or y1 <= y0:
            continue
        layer = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(layer, [pts - (x0, y0)], 1)
        out[y0:y1, x0:x1] |= layer.astype(np.int64) << i
    return out


def possibly_nearer(names: list[str], occlusion: np.ndarray, lead: float = 2.0) -> dict[str, int]:
    """Per part, the bit mask of the parts that may be in front of it: all others except those
    it is seen in front of by at least ``lead`` votes (track.parts' belief rule)."""
    occ = np.asarray(occlusion, float)
    out = {}
    for i, n in enumerate(names):
        bits = 0
        for j in range(len(names)):
            if j != i and occ[i, j] - occ[j, i] < lead:
                bits |= 1 << j
        out[n] = bits
    return out


def grey_of(frame: np.ndarray) -> np.ndarray:
    """A frame as uint8 grey (BGR or grey in)."""
    import cv2

    return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame


FRAME_CACHE_BYTES = 256 * 2**20  # grey frames kept between hinge_parts' passes over the clip


def cached_greys(video_frames, budget: int = FRAME_CACHE_BYTES):
    """``video_frames(start, stop)`` whose frames come back as uint8 grey, each decoded once while
    they fit in ``budget`` bytes; the rest are decoded again on every pass. hinge_parts passes
    over the clip once per candidate set and chain evaluation (39 times on the bvh walker)."""
    store: dict[int, np.ndarray] = {}
    used = 0

    def frames(start: int, stop: int):
        nonlocal used
        source = None
        for t in range(start, stop):
            if source is None and t in store:
                yield store[t]
                continue
            if source is None:
                source = iter(video_frames(t, stop))  # decoding from here on
            frame = next(source, None)
            if frame is None:
                return
            grey = grey_of(frame)
            if t not in store and used + grey.nbytes <= budget:
                store[t] = grey
                used += grey.nbytes
            yield grey

    return frames


def blurred_grey(frame: np.ndarray, params: HingeParams) -> np.ndarray:
    """A frame as float32 grey, blurred by ``blur_sigma``: what the costs compare."""
    import cv2

    grey = grey_of(frame).astype(np.float32)
    return cv2.GaussianBlur(grey, (0, 0), params.blur_sigma) if params.blur_sigma > 0 else grey


def covered(
    tracks: PartTracks,
    transforms: dict[str, np.ndarray],
    known: dict[str, np.ndarray],
    t: int,
    skip: tuple[str, ...] = (),
) -> np.ndarray:
    """``coverage_bits`` of frame t: bit i set where part names[i] (known there, not in ``skip``)
    lies at its pose."""
    names = list(tracks.names)
    polys = {
        names.index(n): apply_transforms(transforms[n][t : t + 1], tracks.reference[n])[0]
        for n in names
        if known[n][t] and n not in skip
    }
    return coverage_bits(polys, tracks.size)


def appearance_greys(video_frames, tracks: PartTracks) -> dict[int, np.ndarray]:
    """Row -> uint8 grey of every row a part takes its appearance from (row 0 always)."""
    rows = {0} | {tracks.appearance_row(n) for n in tracks.names}
    out = {}
    for row in sorted(rows):
        frame = next(iter(video_frames(tracks.start_frame + row, tracks.start_frame + row + 1)))
        out[row] = grey_of(frame)
    return out


def part_appearance(
    tracks: PartTracks, transforms: dict[str, np.ndarray], name: str, greys: dict[int, np.ndarray]
) -> np.ndarray:
    """Part ``name``'s appearance in first-frame coordinates: row 0's grey, or, for a part
    outlined on a later row k, row k's grey brought back by the part's transform there."""
    import cv2

    row = tracks.appearance_row(name)
    if row == 0:
        return greys[0]
    w, h = tracks.size
    A = transforms[name][row]
    return cv2.warpAffine(greys[row], A, (w, h), flags=cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR)


THIN_SAMPLES = 4  # a part with fewer than this x min_points samples takes them 1 px nearer its edge


def part_samples(
    part: str,
    tracks: PartTracks,
    known: dict[str, np.ndarray],
    transforms: dict[str, np.ndarray],
    greys: dict[int, np.ndarray],
    nearer: dict[str, int],
    params: HingeParams,
) -> tuple[np.ndarray, np.ndarray]:
    """``reference_samples`` of a part on its appearance row (first-frame coordinates)."""
    import cv2

    names = list(tracks.names)
    row = tracks.appearance_row(part)
    grey = greys[row].astype(np.float32)
    if params.blur_sigma > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), params.blur_sigma)
    polys = {
        n: apply_transforms(transforms[n][row : row + 1], np.asarray(tracks.reference[n], float))[0]
        for n in names
        if known[n][row]
    }
    bits = coverage_bits({names.index(n): q for n, q in polys.items()}, tracks.size)
    A = transforms[part][row : row + 1]
    polygon = apply_transforms(A, np.asarray(tracks.reference[part], float))[0]
    hidden = (bits & nearer[part]) != 0
    pts, vals = reference_samples(grey, polygon, hidden, params.max_points, params.inset_px)
    few = THIN_SAMPLES * params.min_points
    if len(pts) < few and params.inset_px > 1:
        # a thin part that shows (the bvh far forearm through snake.fit, ~5.5 px wide: 13-22
        # samples 3 px in) would go unmeasured on any frame a tenth of it is hidden; 1 px nearer
        # its edge it has 152-161. A part with fewer than min_points 3 px in and few 2 px in is
        # too hidden to match, as it was (the far upper arm: 0 and 0-3).
        thin = reference_samples(grey, polygon, hidden, params.max_points, params.inset_px - 1)
        if len(pts) >= params.min_points or len(thin[0]) >= few:
            pts, vals = thin
    if row and len(pts):
        pts = apply_transforms(invert_transforms(A), pts)[0]
    return pts, vals
