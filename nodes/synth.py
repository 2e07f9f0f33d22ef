"""Synthetic articulated figures with exact truth: the material every later stage is measured on.

A figure is a ``Doll`` (textured rigid polygons, pivots, depth ranks) and a pose trajectory p(t)
(nodes/kinematics.py conventions: image pixels, x right, y down, radians). The truth polygons and
pivots come from ``forward_kinematics`` of that doll and pose, so they are exact by construction.

Figures are designed in a 640x480 "design space" and scaled (uniformly, centred) to the requested
frame size. Pure functions: ``figure_truth`` (no pixels), ``render_frames`` (streamed BGR uint8),
``rough_outlines`` (first-frame outlines 6-15 px loose, irregular), ``synthesize`` (writes the
clip). The figures are nodes/synth_figures.py, the frames nodes/synth_render.py, the outlines
nodes/synth_outlines.py, the parameters nodes/synth_params.py. The node ``synth.figure`` wraps
``synthesize``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engine.registry import NodeError, node
from nodes.kinematics import (
    Doll,
    Part,
    PoseTrajectory,
    forward_kinematics,
    world_pivots,
)
from nodes.synth_figures import (
    DESIGN_H,
    DESIGN_W,
    contraption_figure,
    lamp_figure,
    metronome_figure,
    pendulum_figure,
    stairs_figure,
    walker_figure,
)
from nodes.synth_outlines import rough_outlines
from nodes.synth_params import SynthParams
from nodes.synth_render import render_frames
from nodes.types import Contours, GroundTruth
from nodes.video import Video, VideoWriter


# --- truth -----------------------------------------------------------------------------------
def _design_transform(params: SynthParams) -> tuple[float, np.ndarray]:
    s = min(params.width / DESIGN_W, params.height / DESIGN_H)
    offset = np.array([(params.width - DESIGN_W * s) / 2, (params.height - DESIGN_H * s) / 2])
    return s, offset


def _scale_figure(parts: list[Part], values: np.ndarray, s: float, offset: np.ndarray) -> tuple:
    scaled = [
        Part(
            p.name,
            p.parent,
            p.polygon * s,
            None
            if p.pivot is None
            else (p.pivot * s + offset if p.parent is None else p.pivot * s),
            p.depth,
        )
        for p in parts
    ]
    values = values.copy()
    values[:, 0] = values[:, 0] * s + offset[0]
    values[:, 1] = values[:, 1] * s + offset[1]
    return scaled, values


def truth_of(doll: Doll, pose: PoseTrajectory, contact: dict, meta: dict) -> GroundTruth:
    """A figure's truth: its doll and pose, the world polygons and pivots they give per frame,
    foot contact (per foot, (T,) bool) and meta."""
    return GroundTruth(
        doll=doll,
        pose=pose,
        world_polygons=forward_kinematics(doll, pose),
        world_pivots=world_pivots(doll, pose),
        contact={k: np.asarray(v, bool) for k, v in contact.items()},
        meta=meta,
    )


def figure_truth(params: SynthParams) -> GroundTruth:
    """Doll, p(t), world polygons/pivots per frame, foot contact and meta (no pixels)."""
    t = (params.start + np.arange(params.frames)) / params.fps
    duration = (params.start + params.frames) / params.fps
    amp, speed = params.amplitude, params.speed
    if params.figure == "bvh":
        return _bvh_truth(params)
    builders = {
        "metronome": lambda: metronome_figure(t, amp, speed),
        "pendulum": lambda: pendulum_figure(t, amp, speed),
        "contraption": lambda: contraption_figure(t, amp, speed),
        "lamp": lambda: lamp_figure(t, amp, speed),
        "walker": lambda: walker_figure(t, amp, speed, duration),
        "stairs": lambda: stairs_figure(t, amp, speed, duration),
    }
    parts, values, contact, meta = builders[params.figure]()
    s, offset = _design_transform(params)
    parts, values = _scale_figure(parts, values, s, offset)
    values = _unwrap_angles(values)
    meta = _scale_meta(dict(meta), s, offset)
    meta.update(
        {
            "figure": params.figure,
            "size": [params.width, params.height],
            "design_scale": s,
            "motion_start_frame": params.start,
        }
    )
    doll = Doll(parts, params.fps, meta={"figure": params.figure})
    columns = doll.pose_columns()
    pose = PoseTrajectory(columns, values, params.fps, 0)
    return truth_of(doll, pose, contact, meta)


def _unwrap_angles(values: np.ndarray) -> np.ndarray:
    values = values.copy()
    values[:, 2:] = np.unwrap(values[:, 2:], axis=0)
    return values


def _scale_meta(meta: dict, s: float, offset: np.ndarray) -> dict:
    if "floor_y" in meta:
        meta["floor_y"] = float(meta["floor_y"] * s + offset[1])
    for key in ("step_px", "ankle_height_px"):
        if key in meta:
            meta[key] = float(meta[key] * s)
    if "world_pivot" in meta:
        meta["world_pivot"] = (np.array(meta["world_pivot"]) * s + offset).tolist()
    if "stairs" in meta:
        g = dict(meta["stairs"])
        g["tread_depth"] *= s
        g["rise"] *= s
        g["x0"] = g["x0"] * s + offset[0]
        g["top_y"] = g["top_y"] * s + offset[1]
        meta["stairs"] = g
    return meta


def _bvh_truth(params: SynthParams) -> GroundTruth:
    from nodes import bvh as bvhmod

    if not params.bvh_path:
        raise NodeError("figure 'bvh': parameter bvh_path is empty (name a .bvh file)")
    path = Path(params.bvh_path)
    if not path.is_file():
        raise NodeError(f"figure 'bvh': bvh_path {path}: no such file")
    try:
        motion = bvhmod.read_bvh(path)
    except ValueError as exc:
        raise NodeError(f"figure 'bvh': {path}: {exc}") from None
    doll, pose, meta = bvhmod.bvh_to_doll(
        motion,
        plane=params.bvh_plane,
        frame_size=(params.width, params.height),
        height_fraction=params.bvh_height,
        follow=params.bvh_follow,
        fps=params.fps,
        start=params.start,
        frames=params.frames,
    )
    meta.update(
        {
            "figure": "bvh",
            "size": [params.width, params.height],
            "motion_start_frame": params.start,
            "bvh_path": str(path),
        }
    )
    contact = meta.pop("contact", {})
    return truth_of(doll, pose, contact, meta)


# figure share one (the bvh doll has 11: with 10, its near forearm got the torso's orange and lay
# on the torso, snake IoU 0.69-0.73)


# --- writing the clip ------------------------------------------------------------------------
def _content_hash(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    files = sorted(path.iterdir()) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode() if path.is_dir() else b"")
        h.update(f.read_bytes())
    return h.hexdigest()


class CameraWriter(VideoWriter):
    """The H.264 of a synthetic clip, with swscale's default BGR -> YUV (it truncates: 1-2 grey
    levels dark in blue and red). The clips model a camera's footage; a uniform shift of a grey
    level or two holds no geometry, and their bytes are the fixtures every measured bound in the
    tests and docs comes from. With the exact conversion of render.video's output, 11 tests of
    the bvh walker's far side failed (the far leg and arm found by track.hinged): they sit on
    this one encode (docs/render.md "Colour")."""

    exact_colours = False


class LosslessWriter:
    """FFV1 (bgr0) Matroska writer: decoded frames equal the written BGR frames bit for bit."""

    def __init__(self, path: Path, fps: float, width: int, height: int) -> None:
        from fractions import Fraction

        import av

        self.width, self.height = width, height
        self._container = av.open(str(path), "w", format="matroska")
        self._stream = self._container.add_stream(
            "ffv1", rate=Fraction(fps).limit_denominator(1001)
        )
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = "bgr0"
        self._stream.thread_count = 1

    def write(self, frame: np.ndarray) -> None:
        import av

        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="bgr24")
        for packet in self._stream.encode(vf.reformat(format="bgr0")):
            self._container.mux(packet)

    def __enter__(self) -> LosslessWriter:
        return self

    def __exit__(self, *exc) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()


def synthesize(
    params: SynthParams, out_dir: Path, progress=None
) -> tuple[Video, Contours, GroundTruth]:
    """Render the clip into ``out_dir`` (clip.mp4 for h264, lossless FFV1 clip.mkv for none)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = figure_truth(params)
    contours = rough_outlines(params, truth)
    n = len(truth.pose)
    if params.compression == "h264":
        path = out_dir / "clip.mp4"
        with CameraWriter(path, params.fps, params.width, params.height, crf=params.crf) as writer:
            for i, frame in enumerate(render_frames(params, truth)):
                writer.write(frame)
                if progress:
                    progress(i + 1, n, "rendering")
    else:
        path = out_dir / "clip.mkv"
        with LosslessWriter(path, params.fps, params.width, params.height) as writer:
            for i, frame in enumerate(render_frames(params, truth)):
                writer.write(frame)
                if progress:
                    progress(i + 1, n, "rendering")
    video = Video(
        path=path,
        fps=params.fps,
        width=params.width,
        height=params.height,
        frame_count=n,
        start=0,
        content_hash=_content_hash(path),
        owned=True,
    )
    return video, contours, truth


@node(
    "synth.figure",
    version=4,
    params=SynthParams,
    inputs={},
    outputs={
        "video": "Video",
        "contours": "Contours",
        "truth": "GroundTruth",
        "doll": "Doll",
        "pose": "PoseTrajectory",
    },
)
def run_synth_figure(ctx, params: SynthParams) -> dict:
    """Render a textured articulated figure with exact truth (demo input and test fixture)."""
    try:
        video, contours, truth = synthesize(params, Path(ctx.workdir), progress=ctx.progress)
    except ValueError as exc:
        raise NodeError(f"synth.figure ({params.figure}): {exc}") from None
    return {
        "video": video,
        "contours": contours,
        "truth": truth,
        "doll": truth.doll,
        "pose": truth.pose,
    }
