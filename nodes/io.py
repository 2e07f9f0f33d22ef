"""Reading user material: clips (``video.read``) and rough part outlines (``contours.load``).

Frames are counted by decoding (containers lie about their length), a truncated file yields its
decodable part, and every failure names the file. Outlines come from our Contours JSON
(``{"frame": 0, "parts": {"name": [[x, y], ...]}}``, optionally ``"part_frames": {"name": k}``
for a part outlined on a later frame k, where it shows), LabelMe JSON (polygon shapes, label = part
name) or a label-mask image (one grey level per part); each polygon is checked (>= 3 points, finite,
non-zero area, not self-intersecting, inside the frame when the frame size is known).
Coordinates are image pixels, x right, y down.
"""

from __future__ import annotations

import hashlib
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import InputFile, NodeError, node
from engine.types import hash_file
from nodes.geometry import polygon_area
from nodes.types import Contours
from nodes.video import Video, image_files

FRAME = {"unit": "frame"}


# --- video -------------------------------------------------------------------------------------
def count_decodable_frames(path: Path, limit: int | None = None) -> tuple[int, str | None]:
    """Number of frames FFmpeg decodes from ``path`` (stopping at ``limit``), and the decode error
    that ended the count early (None when the stream ended cleanly)."""
    import av

    count = 0
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        try:
            for packet in container.demux(stream):
                for _ in packet.decode():
                    count += 1
                    if limit is not None and count >= limit:
                        return count, None
        except av.error.FFmpegError as exc:
            return count, str(exc)
    return count, None


def hash_image_folder(folder: Path) -> str:
    """sha256 over the names and bytes of the image files in ``folder`` (sorted by name)."""
    digest = hashlib.sha256()
    for file in image_files(folder):
        digest.update(file.name.encode() + b"\0")
        digest.update(hash_file(file).encode())
    return digest.hexdigest()


def _frame_range(path: Path, start: int, stop: int | None, count: int) -> tuple[int, int]:
    stop = count if stop is None else stop
    if start >= count:
        raise NodeError(
            f"{path}: start={start} is past the last frame (the clip has {count} frames)"
        )
    if stop <= start:
        raise NodeError(f"{path}: stop={stop} must be greater than start={start}")
    return start, min(stop, count)


def read_image_folder(folder: Path, start: int, stop: int | None, fps: float) -> Video:
    """A Video over the images in ``folder`` (sorted by name), frames [start, stop)."""
    import cv2

    files = image_files(folder)
    if not files:
        raise NodeError(f"{folder}: folder has no image files (.png, .jpg, .bmp, .tif)")
    start, stop = _frame_range(folder, start, stop, len(files))
    first = cv2.imread(str(files[start]), cv2.IMREAD_COLOR)
    if first is None:
        raise NodeError(f"{files[start]}: cannot decode this image (frame {start} of {folder})")
    height, width = first.shape[:2]
    last = cv2.imread(str(files[stop - 1]), cv2.IMREAD_COLOR)
    if last is None:
        raise NodeError(
            f"{files[stop - 1]}: cannot decode this image (frame {stop - 1} of {folder})"
        )
    if last.shape[:2] != (height, width):
        raise NodeError(
            f"{folder}: images differ in size ({files[start].name} is {width}x{height}, "
            f"{files[stop - 1].name} is {last.shape[1]}x{last.shape[0]})"
        )
    return Video(
        path=folder,
        fps=float(fps),
        width=width,
        height=height,
        frame_count=stop - start,
        start=start,
        content_hash=hash_image_folder(folder),
        owned=False,
    )


def read_video_file(path: Path, start: int, stop: int | None) -> tuple[Video, list[str]]:
    """A Video over the decodable frames [start, stop) of a file, and notes for the user's log."""
    import av

    if path.stat().st_size == 0:
        raise NodeError(f"{path}: file is empty (0 bytes)")
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise NodeError(
                    f"{path}: has no video stream (streams: "
                    f"{[s.type for s in container.streams] or 'none'})"
                )
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
            width, height = stream.codec_context.width, stream.codec_context.height
            claimed = int(stream.frames or 0)
    except av.error.FFmpegError as exc:
        raise NodeError(
            f"{path}: not a video FFmpeg can open (truncated header, or not a video file): {exc}"
        ) from None
    notes: list[str] = []
    if not rate:
        rate = Fraction(25)
        notes.append(f"{path}: the stream states no frame rate; assuming 25 fps")
    if width <= 0 or height <= 0:
        raise NodeError(f"{path}: the video stream has no frame size ({width}x{height})")
    try:
        count, error = count_decodable_frames(path, limit=stop)
    except av.error.FFmpegError as exc:
        raise NodeError(f"{path}: cannot decode the video stream: {exc}") from None
    if count == 0:
        raise NodeError(f"{path}: no frame could be decoded" + (f" ({error})" if error else ""))
    if error is not None:
        notes.append(
            f"{path}: decoding stopped after {count} frames ({error}); the file looks truncated"
            + (f" (the container claims {claimed})" if claimed else "")
            + f"; using the {count} decodable frames"
        )
    elif stop is None and claimed and claimed != count:
        notes.append(
            f"{path}: the container claims {claimed} frames, {count} decode; using {count}"
        )
    if stop is not None and count < stop and error is None:
        notes.append(f"{path}: stop={stop} is past the end; the clip has {count} frames")
    start, stop = _frame_range(path, start, stop, count)
    video = Video(
        path=path,
        fps=float(rate),
        width=int(width),
        height=int(height),
        frame_count=stop - start,
        start=start,
        content_hash=hash_file(path),
        owned=False,
    )
    return video, notes


def read_video(
    path: str | Path, start: int = 0, stop: int | None = None, image_fps: float = 25.0
) -> tuple[Video, list[str]]:
    """Open a clip (any FFmpeg container, or a folder of images) for frames [start, stop).

    Returns the Video handle (owned=False: the user's file, referenced by path) and notes to log.
    """
    path = Path(path)
    if not path.exists():
        raise NodeError(f"{path}: no such file or folder")
    if stop is not None and stop <= start:
        raise NodeError(f"{path}: stop={stop} must be greater than start={start}")
    if path.is_dir():
        return read_image_folder(path, start, stop, image_fps), []
    return read_video_file(path, start, stop)


class VideoReadParams(BaseModel):
    path: InputFile = Field(
        ...,
        description="the clip: a video file (mp4, avi, mov, mkv...) or a folder of images "
        "(frames in name order)",
        json_schema_extra={"unit": "path"},
    )
    start: int = Field(
        0,
        ge=0,
        le=10_000_000,
        description="first frame of the clip (0-based)",
        json_schema_extra=FRAME,
    )
    stop: int | None = Field(
        None,
        ge=1,
        le=10_000_000,
        description="one past the last frame; null = to the end",
        json_schema_extra=FRAME,
    )
    image_fps: float = Field(
        25.0,
        gt=0,
        le=1000,
        description="frame rate of an image folder (files carry their own)",
        json_schema_extra={"unit": "1/s"},
    )


@node("video.read", version=1, params=VideoReadParams, inputs={}, outputs={"video": "Video"})
def run_video_read(ctx, params: VideoReadParams):
    """Open a clip (video file or image folder) for a frame range; frames are streamed."""
    video, notes = read_video(params.path, params.start, params.stop, params.image_fps)
    for note in notes:
        ctx.log(note)
    return {"video": video}


# --- contours ----------------------------------------------------------------------------------
MASK_SUFFIXES = {".png", ".bmp", ".tif", ".tiff"}


def segments_cross(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Whether segments p-q and r-s properly cross or touch (arrays of shape (..., 2))."""

    def orient(a, b, c):
        return np.sign(
            (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
            - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
        )

    def on_segment(a, b, c):  # c collinear with a-b: is it within the box of a-b?
        return (
            (np.minimum(a[..., 0], b[..., 0]) <= c[..., 0])
            & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]))
            & (np.minimum(a[..., 1], b[..., 1]) <= c[..., 1])
            & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1]))
        )

    o1, o2, o3, o4 = orient(p, q, r), orient(p, q, s), orient(r, s, p), orient(r, s, q)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & on_segment(p, q, r))
        | ((o2 == 0) & on_segment(p, q, s))
        | ((o3 == 0) & on_segment(r, s, p))
        | ((o4 == 0) & on_segment(r, s, q))
    )
    return proper | touch


def self_intersection(polygon: np.ndarray) -> tuple[int, int] | None:
    """Indices (i, j) of two non-adjacent edges of a closed polygon that cross, or None.

    Edge i runs from vertex i to vertex i+1 (mod K).
    """
    k = len(polygon)
    if k < 4:
        return None
    start, end = polygon, np.roll(polygon, -1, axis=0)
    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))  # first and last edges share vertex 0
    i, j = i[keep], j[keep]
    hits = np.flatnonzero(segments_cross(start[i], end[i], start[j], end[j]))
    return (int(i[hits[0]]), int(j[hits[0]])) if hits.size else None


def check_polygon(name: str, points, source: Path, size: tuple[int, int] | None) -> np.ndarray:
    """Validate one outline; return it as (K, 2) float64 (consecutive repeats dropped)."""
    where = f"{source}: part {name!r}"
    try:
        polygon = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise NodeError(f"{where}: points must be a list of [x, y] numbers") from None
    if polygon.ndim != 2 or polygon.shape[1] != 2:
        raise NodeError(
            f"{where}: points must be a list of [x, y] pairs, got shape {polygon.shape}"
        )
    if not np.isfinite(polygon).all():
        raise NodeError(f"{where}: points contain NaN or infinity")
    if len(polygon) > 1 and np.array_equal(polygon[0], polygon[-1]):
        polygon = polygon[:-1]  # an explicitly closed ring
    if len(polygon):
        repeat = np.all(polygon == np.roll(polygon, 1, axis=0), axis=1)
        polygon = polygon[~repeat] if not repeat.all() else polygon[:1]
    if len(polygon) < 3:
        raise NodeError(f"{where}: an outline needs at least 3 distinct points, got {len(polygon)}")
    if size is not None:
        width, height = size
        outside = (
            (polygon[:, 0] < 0)
            | (polygon[:, 0] > width)
            | (polygon[:, 1] < 0)
            | (polygon[:, 1] > height)
        )
        if outside.any():
            k = int(np.flatnonzero(outside)[0])
            raise NodeError(
                f"{where}: point {k} ({polygon[k, 0]:g}, {polygon[k, 1]:g}) is outside the "
                f"{width}x{height} frame ({int(outside.sum())} of {len(polygon)} points outside)"
            )
    crossing = self_intersection(polygon)
    if crossing is not None:
        i, j = crossing
        raise NodeError(
            f"{where}: the outline crosses itself (edge {i}-{(i + 1) % len(polygon)} "
            f"meets edge {j}-{(j + 1) % len(polygon)})"
        )
    if abs(polygon_area(polygon)) < 1.0:
        raise NodeError(f"{where}: the outline has (near) zero area; its points are collinear")
    return polygon


def _pairs_without_duplicates(source: Path):
    def hook(pairs):
        keys = [k for k, _ in pairs]
        dupes = sorted({k for k in keys if keys.count(k) > 1})
        if dupes:
            raise NodeError(f"{source}: duplicate part name {dupes[0]!r}")
        return dict(pairs)

    return hook


def _merge_size(source: Path, file_size, param_size) -> tuple[int, int] | None:
    if file_size is not None and param_size is not None and tuple(file_size) != tuple(param_size):
        raise NodeError(
            f"{source}: drawn on a {file_size[0]}x{file_size[1]} image, "
            f"but size is set to {param_size[0]}x{param_size[1]}"
        )
    size = file_size if file_size is not None else param_size
    return None if size is None else (int(size[0]), int(size[1]))


def parse_contours_json(
    data: dict, source: Path, size=None
) -> tuple[dict[str, np.ndarray], int, tuple | None, dict[str, int]]:
    """Our Contours JSON -> (parts, frame, size, part_frames). ``size`` (w, h) from the file or
    the caller; ``part_frames`` {name: frame} for parts outlined on a later frame than ``frame``."""
    parts = data.get("parts")
    if not isinstance(parts, dict) or not parts:
        raise NodeError(
            f'{source}: expected {{"frame": 0, "parts": {{"name": [[x, y], ...]}}}}'
            " with at least one part"
        )
    file_size = data.get("size")
    size = _merge_size(source, file_size, size)
    frame = data.get("frame", 0)
    if not isinstance(frame, int) or frame < 0:
        raise NodeError(f"{source}: 'frame' must be a non-negative integer, got {frame!r}")
    checked = {
        str(name): check_polygon(str(name), pts, source, size) for name, pts in parts.items()
    }
    part_frames = data.get("part_frames", {})
    if not isinstance(part_frames, dict):
        raise NodeError(
            f"{source}: 'part_frames' must map part names to frames, got {part_frames!r}"
        )
    for name, k in part_frames.items():
        if name not in checked:
            raise NodeError(
                f"{source}: part_frames names {name!r}, which has no outline in 'parts' "
                f"(parts: {', '.join(checked)})"
            )
        if not isinstance(k, int) or isinstance(k, bool) or k < frame:
            raise NodeError(
                f"{source}: part_frames[{name!r}] must be a frame number >= 'frame' ({frame}), "
                f"got {k!r}"
            )
    return checked, frame, size, {str(n): int(k) for n, k in part_frames.items()}


def parse_labelme(
    data: dict, source: Path, size=None
) -> tuple[dict[str, np.ndarray], tuple | None]:
    """LabelMe JSON (``shapes`` with ``label``, ``points``, ``shape_type``) -> (parts, size)."""
    file_size = None
    if data.get("imageWidth") and data.get("imageHeight"):
        file_size = (int(data["imageWidth"]), int(data["imageHeight"]))
    size = _merge_size(source, file_size, size)
    parts: dict[str, np.ndarray] = {}
    for index, shape in enumerate(data.get("shapes") or []):
        label = str(shape.get("label", "")).strip()
        if not label:
            raise NodeError(f"{source}: shape {index} has no label (the label is the part name)")
        kind = shape.get("shape_type") or "polygon"
        points = shape.get("points") or []
        if kind == "rectangle" and len(points) == 2:
            (x0, y0), (x1, y1) = points
            points = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
        elif kind != "polygon":
            raise NodeError(f"{source}: part {label!r} is a LabelMe {kind!r}; draw it as a polygon")
        if label in parts:
            raise NodeError(
                f"{source}: duplicate part name {label!r} (shapes {index} and an earlier one)"
            )
        parts[label] = check_polygon(label, points, source, size)
    if not parts:
        raise NodeError(f"{source}: LabelMe file has no polygon shapes")
    return parts, size


def mask_polygons(
    mask: np.ndarray, names: dict[int, str], source: Path, background: int = 0
) -> dict[str, np.ndarray]:
    """Label mask (H, W) -> part name -> polygon: the largest external contour of each level."""
    import cv2

    levels = [int(v) for v in np.unique(mask) if int(v) != background]
    unknown = [v for v in levels if v not in names]
    if unknown:
        raise NodeError(
            f"{source}: mask level {unknown[0]} is not in names "
            f"(levels present: {levels}; names: {dict(sorted(names.items()))})"
        )
    dupes = sorted({n for n in names.values() if list(names.values()).count(n) > 1})
    if dupes:
        raise NodeError(f"{source}: duplicate part name {dupes[0]!r} in names")
    parts: dict[str, np.ndarray] = {}
    for level, name in sorted(names.items()):
        binary = (mask == level).astype(np.uint8)
        if not binary.any():
            raise NodeError(f"{source}: part {name!r}: no pixel has mask level {level}")
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        largest = max(contours, key=cv2.contourArea)
        polygon = largest.reshape(-1, 2).astype(np.float64)
        parts[name] = check_polygon(name, polygon, source, (mask.shape[1], mask.shape[0]))
    return parts


def load_contours(
    path: str | Path,
    names: dict[int, str] | None = None,
    frame: int | None = None,
    size: tuple[int, int] | None = None,
    background: int = 0,
) -> Contours:
    """Read outlines from our JSON, LabelMe JSON or a label-mask image; see the module docstring."""
    path = Path(path)
    if not path.exists():
        raise NodeError(f"{path}: no such file")
    if path.is_dir():
        raise NodeError(
            f"{path}: is a folder; expected a contours JSON, LabelMe JSON or mask image"
        )
    if path.stat().st_size == 0:
        raise NodeError(f"{path}: file is empty (0 bytes)")
    size = None if size is None else (int(size[0]), int(size[1]))
    file_frame = 0
    part_frames: dict[str, int] = {}
    if path.suffix.lower() in MASK_SUFFIXES:
        import cv2

        mask = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if mask is None:
            raise NodeError(f"{path}: cannot decode this image as a label mask")
        if mask.ndim == 3:
            if not all(
                np.array_equal(mask[..., 0], mask[..., c]) for c in range(1, min(3, mask.shape[2]))
            ):
                raise NodeError(
                    f"{path}: a label mask must be grey (one level per part), this image has colour"
                )
            mask = mask[..., 0]
        if not names:
            raise NodeError(
                f"{path}: a label mask needs names (mask level -> part name), e.g. "
                f"{{1: torso, 2: arm}}; levels present: "
                f"{[int(v) for v in np.unique(mask) if int(v) != background]}"
            )
        mask_size = (mask.shape[1], mask.shape[0])
        size = _merge_size(path, mask_size, size)
        parts = mask_polygons(mask, names, path, background)
    else:
        try:
            data = json.loads(path.read_text(), object_pairs_hook=_pairs_without_duplicates(path))
        except UnicodeDecodeError:
            raise NodeError(f"{path}: not a text file; expected JSON or a mask image") from None
        except json.JSONDecodeError as exc:
            raise NodeError(
                f"{path}: invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
            ) from None
        if not isinstance(data, dict):
            raise NodeError(f"{path}: expected a JSON object with 'parts' or LabelMe 'shapes'")
        if "shapes" in data:
            parts, size = parse_labelme(data, path, size)
        elif "parts" in data:
            parts, file_frame, size, part_frames = parse_contours_json(data, path, size)
        else:
            raise NodeError(
                f"{path}: expected 'parts' (cuegraph contours) or 'shapes' (LabelMe); "
                f"found keys {sorted(data)}"
            )
    frame = file_frame if frame is None else frame
    if part_frames and frame != file_frame:
        shift = frame - file_frame  # the file's frames are numbered from its own 'frame'
        part_frames = {n: k + shift for n, k in part_frames.items()}
    return Contours(parts=parts, frame=frame, size=size, part_frames=part_frames)


class ContoursLoadParams(BaseModel):
    path: InputFile = Field(
        ...,
        description="outline file: cuegraph contours JSON, LabelMe JSON, or label-mask PNG",
        json_schema_extra={"unit": "path"},
    )
    names: dict[int, str] = Field(
        default_factory=dict,
        description="label mask only: grey level -> part name",
        json_schema_extra={"unit": "level"},
    )
    background: int = Field(
        0,
        ge=0,
        le=65535,
        description="label mask only: the level that is no part",
        json_schema_extra={"unit": "level"},
    )
    frame: int | None = Field(
        None,
        ge=0,
        le=10_000_000,
        description="frame the outlines were drawn on; null = the file's "
        "'frame' (0 for LabelMe and masks)",
        json_schema_extra=FRAME,
    )
    size: tuple[int, int] | None = Field(
        None,
        description="[width, height] of the frame, to check the outlines against (files that "
        "know their size are checked against it too)",
        json_schema_extra={"unit": "px"},
    )


@node(
    "contours.load",
    version=1,
    params=ContoursLoadParams,
    inputs={},
    outputs={"contours": "Contours"},
)
def run_contours_load(ctx, params: ContoursLoadParams):
    """Read rough part outlines (our JSON, LabelMe JSON or a label mask), checking every polygon."""
    contours = load_contours(
        params.path, params.names or None, params.frame, params.size, params.background
    )
    ctx.log(f"{params.path}: {len(contours.parts)} parts: {', '.join(contours.parts)}")
    return {"contours": contours}
