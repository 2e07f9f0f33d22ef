"""Video handles that stream frames, and an H.264 writer browsers play.

Frames are numpy arrays, BGR uint8 (H, W, 3), as OpenCV uses them. Nothing here holds a whole clip.
A ``Video`` is a file (any container PyAV/FFmpeg decodes) or a folder of images (sorted by name),
restricted to frames [start, stop).
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}
SMPTE170M, MPEG_RANGE = 6, 1  # AVColorSpace/primaries/transfer BT.601 (525), AVColorRange 16-235


@dataclass
class Video:
    """A clip: ``path`` (file or image folder), frame range [start, start + frame_count), size, fps.

    ``content_hash`` identifies the source bytes; ``owned`` says whether the file belongs to the
    artifact (rendered by a node: the codec copies it into the cache) or is the user's source file
    (referenced by path).
    """

    path: Path
    fps: float
    width: int
    height: int
    frame_count: int
    start: int = 0
    content_hash: str = ""
    owned: bool = False

    @property
    def size(self) -> tuple[int, int]:
        return (self.width, self.height)

    def frames(
        self, start: int = 0, stop: int | None = None, step: int = 1
    ) -> Iterator[np.ndarray]:
        """Yield frames start, start+step, ... < stop (indices relative to this clip's range)."""
        stop = self.frame_count if stop is None else min(stop, self.frame_count)
        if start >= stop:
            return
        if self.path.is_dir():
            files = image_files(self.path)[self.start :]
            import cv2

            for i in range(start, stop, step):
                frame = cv2.imread(str(files[i]), cv2.IMREAD_COLOR)
                if frame is None:
                    raise OSError(f"{files[i]}: cannot decode image")
                yield frame
            return
        yield from _decode_file(self.path, self.start + start, self.start + stop, step)

    def frame(self, index: int) -> np.ndarray:
        for f in self.frames(index, index + 1):
            return f
        raise IndexError(f"{self.path}: frame {index} outside 0..{self.frame_count - 1}")


def image_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _decode_file(path: Path, start: int, stop: int, step: int) -> Iterator[np.ndarray]:
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        index = 0
        for frame in container.decode(stream):
            if index >= stop:
                break
            if index >= start and (index - start) % step == 0:
                yield frame.to_ndarray(format="bgr24")
            index += 1


def probe(path: Path) -> tuple[float, int, int, int]:
    """(fps, width, height, decodable frame count) of a video file, by decoding it once."""
    import av

    with av.open(str(path)) as container:
        if not container.streams.video:
            raise ValueError("no video stream")
        stream = container.streams.video[0]
        rate = stream.average_rate or stream.guessed_rate or Fraction(30)
        count = 0
        for packet in container.demux(stream):
            for _ in packet.decode():
                count += 1
        return float(rate), stream.codec_context.width, stream.codec_context.height, count


class VideoWriter:
    """H.264 (yuv420p, BT.601 limited range, tagged so) MP4 writer; frames BGR uint8. Use as a
    context manager.

    Sizes are padded to even numbers (yuv420p needs them). ``crf`` 0..51, lower is better.
    BGR -> YUV goes through swscale with accurate rounding and area-averaged chroma: its default,
    as PyAV calls it, truncates, and wrote a grey 40 as (38, 41, 38), darker and
    greener (docs/render.md "Colour").
    """

    exact_colours = True  # False: swscale's default conversion (nodes.synth.CameraWriter says why)

    def __init__(self, path: Path, fps: float, width: int, height: int, crf: int = 18) -> None:
        import av

        self.path = Path(path)
        self.width, self.height = width, height
        self._container = av.open(str(self.path), "w", format="mp4")
        rate = Fraction(fps).limit_denominator(1001)
        self._stream = self._container.add_stream("libx264", rate=rate)
        self._stream.width = width + width % 2
        self._stream.height = height + height % 2
        self._stream.pix_fmt = "yuv420p"
        context = self._stream.codec_context
        context.colorspace = context.color_primaries = context.color_trc = SMPTE170M
        context.color_range = MPEG_RANGE
        self._stream.options = {"crf": str(crf), "preset": "veryfast"}
        self._stream.thread_count = 2
        self.frames_written = 0
        # area averaging of each 2x2 chroma block, rounded (None: swscale's default)
        from av.video.reformatter import Interpolation as Flag

        self._conversion = Flag.AREA | Flag.ACCURATE_RND if self.exact_colours else None

    def write(self, frame: np.ndarray) -> None:
        import av

        if frame.shape[:2] != (self.height, self.width):
            raise ValueError(
                f"frame of size {frame.shape[1]}x{frame.shape[0]} in a "
                f"{self.width}x{self.height} video"
            )
        if self.width % 2 or self.height % 2:
            frame = np.pad(frame, ((0, self.height % 2), (0, self.width % 2), (0, 0)), mode="edge")
        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="bgr24")
        if self._conversion is not None:
            vf = vf.reformat(format="yuv420p", interpolation=self._conversion)
        for packet in self._stream.encode(vf):
            self._container.mux(packet)
        self.frames_written += 1

    def close(self) -> None:
        if self._container is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
            self._container.close()
            self._container = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- codec ----------------------------------------------------------------------------------
def save_video(video: Video, directory: Path) -> None:
    from nodes.kinematics import write_json

    meta = {
        "fps": float(video.fps),
        "width": int(video.width),
        "height": int(video.height),
        "frame_count": int(video.frame_count),
        "start": int(video.start),
        "content_hash": video.content_hash,
        "owned": bool(video.owned),
    }
    if video.owned:
        name = "video" + video.path.suffix
        shutil.copyfile(video.path, directory / name)
        meta["file"] = name
    else:
        meta["path"] = str(Path(video.path).resolve())
    write_json(directory / "video.json", meta)


def load_video(directory: Path) -> Video:
    from nodes.kinematics import read_json

    meta = read_json(directory / "video.json")
    path = directory / meta["file"] if meta["owned"] else Path(meta["path"])
    return Video(
        path=path,
        fps=meta["fps"],
        width=meta["width"],
        height=meta["height"],
        frame_count=meta["frame_count"],
        start=meta["start"],
        content_hash=meta["content_hash"],
        owned=meta["owned"],
    )
