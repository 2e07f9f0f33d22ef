"""video.read and contours.load: decoding of each file type, frame ranges, and every error."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest

from engine.registry import NodeError
from nodes.io import (
    ContoursLoadParams,
    VideoReadParams,
    load_contours,
    read_video,
    run_contours_load,
    run_video_read,
    self_intersection,
)
from nodes.video import VideoWriter

W, H, N = 96, 64, 24


def frame_of(i: int, noise: bool = False) -> np.ndarray:
    """A frame whose bright square sits at x = 4 + 2i: its position identifies the frame.

    ``noise`` adds a random background (many bytes per frame, so a cut file keeps whole frames)."""
    img = np.full((H, W, 3), 40, np.uint8)
    if noise:
        img = np.random.default_rng(i).integers(0, 80, (H, W, 3), dtype=np.uint8)
    x = 4 + 2 * i
    img[20:36, x : x + 16] = (200, 220, 240)
    return img


def square_x(frame: np.ndarray) -> float:
    cols = np.flatnonzero(frame[22:34, :, 2].mean(axis=0) > 120)
    return float(cols[0])


def write_with_pyav(
    path: Path,
    fmt: str,
    codec: str,
    options: dict | None = None,
    n: int = N,
    container_options: dict | None = None,
    noise: bool = False,
) -> None:
    import av

    with av.open(str(path), "w", format=fmt, options=container_options or {}) as out:
        stream = out.add_stream(codec, rate=Fraction(24))
        stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
        stream.options = options or {}
        for i in range(n):
            for packet in stream.encode(
                av.VideoFrame.from_ndarray(frame_of(i, noise), format="bgr24")
            ):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


@pytest.fixture
def mp4(tmp_path: Path) -> Path:
    path = tmp_path / "clip.mp4"
    with VideoWriter(path, 24, W, H) as writer:
        for i in range(N):
            writer.write(frame_of(i))
    return path


def test_mp4_fps_count_and_frames(mp4: Path, ctx) -> None:
    video = run_video_read(ctx, VideoReadParams(path=str(mp4)))["video"]
    assert (video.width, video.height, video.frame_count) == (W, H, N)
    assert abs(video.fps - 24) < 1e-6
    assert video.owned is False and len(video.content_hash) == 64
    xs = [square_x(f) for f in video.frames()]
    assert len(xs) == N
    assert max(abs(x - (4 + 2 * i)) for i, x in enumerate(xs)) <= 1


def test_frame_range(mp4: Path, ctx) -> None:
    video = run_video_read(ctx, VideoReadParams(path=str(mp4), start=5, stop=15))["video"]
    assert video.frame_count == 10
    xs = [square_x(f) for f in video.frames()]
    assert len(xs) == 10 and abs(xs[0] - (4 + 2 * 5)) <= 1 and abs(xs[-1] - (4 + 2 * 14)) <= 1
    assert abs(square_x(video.frame(3)) - (4 + 2 * 8)) <= 1
    clipped = run_video_read(ctx, VideoReadParams(path=str(mp4), start=20, stop=999))["video"]
    assert clipped.frame_count == N - 20
    assert any("past the end" in line for line in ctx.logs)
    with pytest.raises(NodeError, match=r"clip\.mp4.*start=30.*24 frames"):
        read_video(mp4, start=30)
    with pytest.raises(NodeError, match="stop=3 must be greater than start=5"):
        read_video(mp4, start=5, stop=3)


def test_avi_mpeg4(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    write_with_pyav(path, "avi", "mpeg4", {"qscale": "2"})
    video, _ = read_video(path)
    assert (video.width, video.height, video.frame_count) == (W, H, N)
    assert abs(video.fps - 24) < 0.01
    xs = [square_x(f) for f in video.frames()]
    assert max(abs(x - (4 + 2 * i)) for i, x in enumerate(xs)) <= 1


def test_image_folder(tmp_path: Path) -> None:
    folder = tmp_path / "seq"
    folder.mkdir()
    for i in range(10):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), frame_of(i))
    (folder / "notes.txt").write_text("not a frame")
    video, _ = read_video(folder, start=2, image_fps=12.5)
    assert (video.width, video.height, video.frame_count, video.fps) == (W, H, 8, 12.5)
    xs = [square_x(f) for f in video.frames()]
    assert xs == [4 + 2 * i for i in range(2, 10)]  # PNG is lossless: exact positions
    other = tmp_path / "seq2"
    other.mkdir()
    for i in range(10):
        cv2.imwrite(str(other / f"f{i:03d}.png"), frame_of(i if i != 7 else 8))
    assert read_video(other)[0].content_hash != read_video(folder)[0].content_hash


def test_truncated_fast_start_mp4_reads_decodable_part(tmp_path: Path, ctx) -> None:
    full = tmp_path / "full.mp4"
    write_with_pyav(
        full,
        "mp4",
        "libx264",
        {"crf": "18", "g": "10"},
        n=60,
        container_options={"movflags": "faststart"},
        noise=True,
    )
    data = full.read_bytes()
    assert data.find(b"moov") < data.find(b"mdat")  # header first: a half file keeps its index
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    video = run_video_read(ctx, VideoReadParams(path=str(cut)))["video"]
    assert 10 <= video.frame_count < 60
    frames = list(video.frames())
    assert len(frames) == video.frame_count
    assert abs(square_x(frames[5]) - 14) <= 1
    assert any("truncated" in line and "cut.mp4" in line for line in ctx.logs)


def test_real_mp4_cut_in_half(shared_data: Path, tmp_path: Path) -> None:
    source = shared_data / "pendulum_bauble" / "pendulum_bauble.mp4"  # moov before mdat
    cut = tmp_path / "half.mp4"
    data = source.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    video, notes = read_video(cut)
    assert 50 <= video.frame_count < 305 and (video.width, video.height) == (640, 352)
    assert sum(1 for _ in video.frames(step=10)) == len(range(0, video.frame_count, 10))
    assert any("truncated" in n for n in notes)
    # moov at the end (film1_vga): half the file has no index -> a clear error naming the file
    globe = shared_data / "pendulum_globe" / "film1_vga.mp4"
    cut2 = tmp_path / "half_globe.mp4"
    data = globe.read_bytes()
    cut2.write_bytes(data[: len(data) // 2])
    with pytest.raises(NodeError, match=r"half_globe\.mp4: not a video FFmpeg can open"):
        read_video(cut2)


def test_real_clip_counts_decoded_frames(shared_data: Path) -> None:
    video, _ = read_video(shared_data / "walk_side_markers" / "walk_side_markers.mp4")
    assert (video.width, video.height, video.frame_count) == (640, 352, 145)
    assert abs(video.fps - 29.758) < 0.01


def decoded_as_players_do(path: Path) -> np.ndarray:
    """Every frame of ``path``, BGR, converted by swscale with accurate rounding and full chroma
    interpolation (as players convert; the reader's own conversion is swscale's fast one)."""
    import av
    from av.video.reformatter import Interpolation as Flag

    exact = Flag.BICUBIC | Flag.ACCURATE_RND | Flag.FULL_CHR_H_INT | Flag.FULL_CHR_H_INP
    with av.open(str(path)) as container:
        return np.stack(
            [
                f.to_ndarray(format="bgr24", interpolation=exact)
                for f in container.decode(container.streams.video[0])
            ]
        )


def test_writer_keeps_the_colours(tmp_path: Path) -> None:
    """What VideoWriter writes holds flat colours within 1 grey level, and greys stay grey
    (swscale's default conversion wrote a grey 40 as (38, 41, 38): darker, greener). The file
    says how to read it: BT.601 (SMPTE 170M), limited range."""
    import av

    colours = [(40, 40, 40), (75, 100, 130), (200, 210, 220), (10, 200, 90)]
    path = tmp_path / "flat.mp4"
    with VideoWriter(path, 24, W, H, crf=12) as writer:
        for colour in colours:
            writer.write(np.full((H, W, 3), colour, np.uint8))
    for colour, frame in zip(colours, decoded_as_players_do(path), strict=True):
        got = frame[8:-8, 8:-8].reshape(-1, 3).mean(0)
        assert np.abs(got - colour).max() <= 1.0, (colour, got.round(1))
    with av.open(str(path)) as container:
        first = next(container.decode(container.streams.video[0]))
    assert (first.colorspace, first.color_range) == (6, 1)  # SMPTE170M, MPEG


def test_rewriting_a_real_clip_keeps_its_colours(shared_data: Path, tmp_path: Path) -> None:
    """Frames of a real clip, written again: the file differs from them by under 0.3 grey
    levels per channel on average (measured -0.05, 0.21, -0.24 in B, G, R; with swscale's
    default conversion -1.31, -0.16, -1.04), 0.69 mean absolute (1.13)."""
    source, _ = read_video(shared_data / "pendulum_globe" / "film1_vga.mp4", start=300, stop=330)
    frames = np.stack(list(source.frames()))
    path = tmp_path / "again.mp4"
    with VideoWriter(path, source.fps, source.width, source.height) as writer:
        for frame in frames:
            writer.write(frame)
    change = decoded_as_players_do(path).astype(int) - frames
    assert np.abs(change.reshape(-1, 3).mean(0)).max() <= 0.3, change.reshape(-1, 3).mean(0)
    assert np.abs(change).mean() <= 0.8, np.abs(change).mean()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p.write_bytes(b""), r"bad\.mp4: file is empty"),
        (lambda p: p.write_text("this is not a video\n"), r"bad\.mp4: not a video FFmpeg can open"),
        (None, r"bad\.mp4: no such file or folder"),
    ],
    ids=["empty", "text-named-mp4", "missing"],
)
def test_video_errors(tmp_path: Path, make, message) -> None:
    path = tmp_path / "bad.mp4"
    if make is not None:
        make(path)
    with pytest.raises(NodeError, match=message):
        read_video(path)


def test_header_cut_and_empty_folder(mp4: Path, tmp_path: Path) -> None:
    cut = tmp_path / "header.mp4"
    cut.write_bytes(mp4.read_bytes()[:40])
    with pytest.raises(NodeError, match=r"header\.mp4: not a video FFmpeg can open"):
        read_video(cut)
    (tmp_path / "empty_seq").mkdir()
    with pytest.raises(NodeError, match=r"empty_seq: folder has no image files"):
        read_video(tmp_path / "empty_seq")


def test_audio_only_file(tmp_path: Path) -> None:
    import av

    path = tmp_path / "sound.mp4"
    with av.open(str(path), "w", format="mp4") as out:
        stream = out.add_stream("aac", rate=8000)
        frame = av.AudioFrame.from_ndarray(
            np.zeros((1, 1024), np.float32), format="fltp", layout="mono"
        )
        frame.sample_rate = 8000
        for packet in stream.encode(frame):
            out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    with pytest.raises(NodeError, match=r"sound\.mp4: has no video stream"):
        read_video(path)


# --- contours ----------------------------------------------------------------------------------
SQUARE = [[10, 10], [50, 10], [50, 40], [10, 40]]
TRIANGLE = [[60, 5], [90, 30], [60, 50]]


def write_json(path: Path, value) -> Path:
    path.write_text(json.dumps(value))
    return path


def test_our_json(tmp_path: Path, ctx) -> None:
    path = write_json(tmp_path / "c.json", {"frame": 3, "parts": {"base": SQUARE, "arm": TRIANGLE}})
    contours = run_contours_load(ctx, ContoursLoadParams(path=str(path), size=(W, H)))["contours"]
    assert list(contours.parts) == ["base", "arm"] and contours.frame == 3
    assert contours.size == (W, H)
    np.testing.assert_array_equal(contours.parts["base"], np.array(SQUARE, float))
    assert contours.parts["arm"].dtype == np.float64 and contours.parts["arm"].shape == (3, 2)
    # a closed ring (last point repeats the first) is the same polygon
    closed = write_json(tmp_path / "closed.json", {"parts": {"base": SQUARE + [SQUARE[0]]}})
    assert load_contours(closed).parts["base"].shape == (4, 2)
    assert load_contours(closed, frame=7).frame == 7


def test_our_json_part_outlined_on_a_later_frame(tmp_path: Path) -> None:
    """``part_frames``: a part hidden on the outlines' frame is outlined on a later one; a file
    frame override shifts it with the rest; bad entries name the file and the part."""
    data = {"frame": 3, "parts": {"base": SQUARE, "arm": TRIANGLE}, "part_frames": {"arm": 9}}
    contours = load_contours(write_json(tmp_path / "c.json", data))
    assert contours.part_frames == {"arm": 9}
    assert (contours.frame_of("base"), contours.frame_of("arm")) == (3, 9)
    assert load_contours(tmp_path / "c.json", frame=5).frame_of("arm") == 11
    for part_frames, message in (
        ({"leg": 9}, r"c\.json: part_frames names 'leg', which has no outline"),
        ({"arm": 2}, r"c\.json: part_frames\['arm'\] must be a frame number >= 'frame' \(3\)"),
        ({"arm": "9"}, r"part_frames\['arm'\] must be a frame number"),
        ([9], r"'part_frames' must map part names to frames"),
    ):
        write_json(tmp_path / "c.json", {**data, "part_frames": part_frames})
        with pytest.raises(NodeError, match=message):
            load_contours(tmp_path / "c.json")


def test_labelme_json(tmp_path: Path) -> None:
    data = {
        "version": "5.2.1",
        "imageWidth": W,
        "imageHeight": H,
        "imagePath": "f0.png",
        "shapes": [
            {"label": "base", "points": SQUARE, "shape_type": "polygon", "flags": {}},
            {"label": "arm", "points": TRIANGLE, "shape_type": "polygon", "flags": {}},
            {"label": "box", "points": [[70, 40], [90, 60]], "shape_type": "rectangle"},
        ],
    }
    contours = load_contours(write_json(tmp_path / "lm.json", data))
    assert list(contours.parts) == ["base", "arm", "box"] and contours.size == (W, H)
    np.testing.assert_array_equal(contours.parts["arm"], np.array(TRIANGLE, float))
    assert contours.parts["box"].tolist() == [[70, 40], [90, 40], [90, 60], [70, 60]]


def test_label_mask_png(tmp_path: Path) -> None:
    mask = np.zeros((H, W), np.uint8)
    cv2.fillPoly(mask, [np.array(SQUARE, np.int32)], 80)
    cv2.fillPoly(mask, [np.array(TRIANGLE, np.int32)], 160)
    mask[2:4, 2:4] = 80  # a stray speck of the base: the largest contour wins
    path = tmp_path / "mask.png"
    cv2.imwrite(str(path), mask)
    contours = load_contours(path, names={80: "base", 160: "arm"})
    assert set(contours.parts) == {"base", "arm"} and contours.size == (W, H)
    for name, truth in (("base", SQUARE), ("arm", TRIANGLE)):
        got = contours.parts[name]
        area = abs(cv2.contourArea(got.astype(np.float32)))
        true_area = abs(cv2.contourArea(np.array(truth, np.float32)))
        assert abs(area - true_area) / true_area < 0.08, (name, area, true_area)
        m = cv2.moments(got.astype(np.float32))
        true_m = cv2.moments(np.array(truth, np.float32))
        centre = np.array([m["m10"], m["m01"]]) / m["m00"]
        true_centre = np.array([true_m["m10"], true_m["m01"]]) / true_m["m00"]
        assert np.abs(centre - true_centre).max() < 1.5, (name, centre, true_centre)
    with pytest.raises(NodeError, match=r"mask\.png: mask level 160 is not in names"):
        load_contours(path, names={80: "base"})
    with pytest.raises(NodeError, match=r"mask\.png: part 'ghost': no pixel has mask level 7"):
        load_contours(path, names={80: "base", 160: "arm", 7: "ghost"})
    with pytest.raises(NodeError, match=r"mask\.png: a label mask needs names"):
        load_contours(path)
    with pytest.raises(
        NodeError, match=r"mask\.png: drawn on a 96x64 image, but size is set to 640x480"
    ):
        load_contours(path, names={80: "base", 160: "arm"}, size=(640, 480))


BOWTIE = [[10, 10], [50, 40], [50, 10], [10, 40]]


@pytest.mark.parametrize(
    "parts, size, message",
    [
        (
            {"arm": [[1, 2], [3, 4]]},
            None,
            r"part 'arm': an outline needs at least 3 distinct points, got 2",
        ),
        ({"arm": [[1, 2], [3, 4], [3, 4]]}, None, r"part 'arm': an outline needs at least 3"),
        (
            {"arm": [[0, 0], [10, 10], [20, 20]]},
            None,
            r"part 'arm': the outline has \(near\) zero area",
        ),
        (
            {"arm": [[10, 10], [500, 10], [10, 40]]},
            (W, H),
            r"part 'arm': point 1 \(500, 10\) is outside the 96x64 frame",
        ),
        ({"arm": [[10, -3], [50, 10], [10, 40]]}, (W, H), r"part 'arm': point 0 .* outside"),
        (
            {"tie": BOWTIE},
            None,
            r"part 'tie': the outline crosses itself \(edge 0-1 meets edge 2-3\)",
        ),
        (
            {"arm": [[1, "a"], [3, 4], [5, 6]]},
            None,
            r"part 'arm': points must be a list of \[x, y\] numbers",
        ),
        (
            {"arm": [[1, 2, 3], [3, 4, 5], [5, 6, 7]]},
            None,
            r"part 'arm': points must be a list of \[x, y\] pairs",
        ),
        ({"arm": [[1, float("nan")], [3, 4], [5, 6]]}, None, r"part 'arm': points contain NaN"),
        ({}, None, r"with at least one part"),
    ],
    ids=[
        "two-points",
        "repeated-point",
        "collinear",
        "outside",
        "negative",
        "self-intersecting",
        "not-numbers",
        "not-pairs",
        "nan",
        "no-parts",
    ],
)
def test_contour_shape_errors(tmp_path: Path, parts, size, message) -> None:
    path = tmp_path / "outl.json"
    path.write_text(json.dumps({"frame": 0, "parts": parts}))
    with pytest.raises(
        NodeError, match=r"outl\.json: " + message if "at least one" not in message else message
    ) as info:
        load_contours(path, size=size)
    assert "outl.json" in str(info.value)


def test_duplicate_names(tmp_path: Path) -> None:
    ours = tmp_path / "dup.json"
    ours.write_text(f'{{"frame": 0, "parts": {{"arm": {SQUARE}, "arm": {TRIANGLE}}}}}')
    with pytest.raises(NodeError, match=r"dup\.json: duplicate part name 'arm'"):
        load_contours(ours)
    labelme = write_json(
        tmp_path / "duplm.json",
        {
            "shapes": [
                {"label": "arm", "points": SQUARE, "shape_type": "polygon"},
                {"label": "arm", "points": TRIANGLE, "shape_type": "polygon"},
            ]
        },
    )
    with pytest.raises(NodeError, match=r"duplm\.json: duplicate part name 'arm'"):
        load_contours(labelme)
    mask = np.zeros((H, W), np.uint8)
    mask[5:20, 5:20], mask[30:50, 30:50] = 1, 2
    cv2.imwrite(str(tmp_path / "m.png"), mask)
    with pytest.raises(NodeError, match=r"m\.png: duplicate part name 'arm'"):
        load_contours(tmp_path / "m.png", names={1: "arm", 2: "arm"})


def test_labelme_errors(tmp_path: Path) -> None:
    base = {"imageWidth": W, "imageHeight": H}
    outside = write_json(
        tmp_path / "lm.json",
        {
            **base,
            "shapes": [
                {"label": "arm", "points": [[10, 10], [120, 10], [10, 40]], "shape_type": "polygon"}
            ],
        },
    )
    with pytest.raises(
        NodeError, match=r"lm\.json: part 'arm': point 1 \(120, 10\) is outside the 96x64"
    ):
        load_contours(outside)
    circle = write_json(
        tmp_path / "circ.json",
        {
            **base,
            "shapes": [{"label": "head", "points": [[10, 10], [20, 10]], "shape_type": "circle"}],
        },
    )
    with pytest.raises(NodeError, match=r"circ\.json: part 'head' is a LabelMe 'circle'"):
        load_contours(circle)
    with pytest.raises(
        NodeError, match=r"lm\.json: drawn on a 96x64 image, but size is set to 100x100"
    ):
        load_contours(outside, size=(100, 100))


def test_unreadable_contour_files(tmp_path: Path) -> None:
    with pytest.raises(NodeError, match=r"nope\.json: no such file"):
        load_contours(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"parts": {"arm": [[1, 2],')
    with pytest.raises(NodeError, match=r"bad\.json: invalid JSON at line 1"):
        load_contours(bad)
    other = write_json(tmp_path / "other.json", {"polygons": []})
    with pytest.raises(NodeError, match=r"other\.json: expected 'parts'"):
        load_contours(other)
    colour = np.zeros((H, W, 3), np.uint8)
    colour[10:20, 10:20] = (0, 0, 255)
    cv2.imwrite(str(tmp_path / "colour.png"), colour)
    with pytest.raises(NodeError, match=r"colour\.png: a label mask must be grey"):
        load_contours(tmp_path / "colour.png", names={1: "a"})


def test_self_intersection_helper() -> None:
    assert self_intersection(np.array(SQUARE, float)) is None
    assert self_intersection(np.array(BOWTIE, float)) == (0, 2)
    # a concave (non-convex) polygon is fine; an edge touching a far vertex is not
    concave = np.array([[0, 0], [40, 0], [40, 40], [20, 10], [0, 40]], float)
    assert self_intersection(concave) is None
    touching = np.array([[0, 0], [40, 0], [40, 40], [20, 0.0], [0, 40]], float)
    assert self_intersection(touching) is not None
