"""The compositor: re-render a clip with its parts at a new pose, deformations and overlays.

Every output frame starts from the source frame. Parts whose pose (and deformation) differ from
the source pose are *changed*: where they were (outline dilated by ``erase_margin_px``, feathered)
the clean plate shows; then, inside one region of interest around everything that changed, every
part is drawn back to front (largest depth first) at the new pose, with overlay strokes drawn just
before the part of their depth so nearer parts hide them. Changed parts come from their sprites
(bent, then affine-deformed in local coordinates: the Deformation contract in nodes/types.py);
unchanged parts keep their own source pixels except where a changed nearer part hid them (there:
sprite). Outside the region of interest the source frame passes through untouched, so a pose equal
to the source pose reproduces the input exactly and the cost is proportional to what changed.

Deformation (local coordinates of the part, axis a from the pivot, lateral n = a turned by +90 deg
in the kinematics convention, n = (-a_y, a_x)): a point at s = x.a along the axis moves by
``bend * (s / length)^2`` along n, then ``affine`` (2x3) applies. Both are exactly invertible, so
sprites are sampled with an inverse map (cv2.remap); a rigid part uses cv2.warpAffine.

Coordinates: image pixels (x right, y down), pixel centres at integers. Pose row r shows clip frame
``pose.start_frame + r``; Overlay frame f is row f of the pose it was made from
(``overlay.meta["start_frame"]`` gives that pose's first clip frame, default the new pose's).
Frames are streamed one at a time: memory does not grow with clip length. One frame's compositing
is nodes/render_frame.py, the sprites and deformation rows nodes/render_sprites.py, the strokes
nodes/render_strokes.py, the parameters nodes/render_params.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engine.registry import NodeError, node
from nodes.kinematics import Doll, PoseTrajectory, world_transforms
from nodes.png import write_png
from nodes.render_frame import (
    CompositeSettings,
    PartFrame,
    composite_frame,
)
from nodes.render_params import RenderParams
from nodes.render_sprites import (
    PartDeformation,
    PreparedSprite,
    deformation_rows,
    prepare_sprites,
)
from nodes.render_strokes import strokes_by_frame


# --- a whole clip -----------------------------------------------------------------------------
def _rows_for(pose: PoseTrajectory, clip_frame: int, what: str) -> int:
    r = clip_frame - pose.start_frame
    if not 0 <= r < len(pose):
        raise NodeError(
            f"{what}: has no row for clip frame {clip_frame} (it covers frames "
            f"{pose.start_frame}..{pose.start_frame + len(pose) - 1})"
        )
    return r


def plan_parts(
    doll: Doll,
    sprites: dict[str, PreparedSprite],
    pose: PoseTrajectory,
    source_pose: PoseTrajectory,
    deformation=None,
    still_tolerance_px: float = 0.25,
    full_redraw: bool = False,
):
    """Per output row: {part: PartFrame}. A generator (one row at a time)."""
    for col in doll.pose_columns():
        for p, what in ((pose, "pose"), (source_pose, "source_pose")):
            if col not in p.columns:
                raise NodeError(f"{what}: no column {col!r} for the doll (has {p.columns})")
    new_w = world_transforms(doll, pose.values, pose.columns)
    src_w = world_transforms(doll, source_pose.values, source_pose.columns)
    deform = {}
    d_start = pose.start_frame
    if deformation is not None:
        d_start = int(deformation.meta.get("start_frame", pose.start_frame))
        for part in doll.parts:
            rows = deformation_rows(deformation, part.name, len(pose))
            if rows is not None:
                deform[part.name] = rows[0]
    for r in range(len(pose)):
        clip = pose.start_frame + r
        s = _rows_for(source_pose, clip, "source_pose")
        frame = {}
        for part in doll.parts:
            sp = sprites[part.name]
            Rn, tn = new_w[part.name][0][r], new_w[part.name][1][r]
            Rs, ts = src_w[part.name][0][s], src_w[part.name][1][s]
            pdef = None
            if part.name in deform:
                d = deform[part.name]
                k = clip - d_start
                if 0 <= k < len(d["bend"]):
                    pdef = PartDeformation(
                        d["axis"], d["length"], float(d["bend"][k]), d["affine"][k]
                    )
                    extent = float(np.linalg.norm(sp.polygon, axis=1).max())
                    if pdef.is_identity(extent, 0.05):
                        pdef = None
            moved = np.abs(sp.polygon @ (Rn - Rs).T + (tn - ts)).max()
            changed = full_redraw or pdef is not None or moved >= still_tolerance_px
            frame[part.name] = PartFrame(Rs, ts, Rn, tn, pdef, bool(changed))
        yield clip, frame


class ThreadedWriter:
    """A VideoWriter fed through a short queue by a worker thread, so H.264 encoding (which runs
    outside the GIL) overlaps decoding and compositing. At most ``depth`` frames wait in memory."""

    def __init__(self, path: Path, fps: float, width: int, height: int, crf: int, depth: int = 3):
        import queue
        import threading

        from nodes.video import VideoWriter

        self._writer = VideoWriter(path, fps, width, height, crf)
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            frame = self._queue.get()
            if frame is None:
                return
            if self._error is None:
                try:
                    self._writer.write(frame)
                except BaseException as exc:  # re-raised in the caller's thread
                    self._error = exc

    def write(self, frame: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(frame)

    @property
    def frames_written(self) -> int:
        return self._writer.frames_written

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._writer.close()
        if self._error is not None:
            raise self._error

    def __enter__(self) -> ThreadedWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def contact_sheet(thumbs: list[tuple[int, np.ndarray]], columns: int = 4) -> np.ndarray:
    """A grid of (frame number, BGR thumbnail) with the frame number under each, on dark grey."""
    import cv2

    th, tw = thumbs[0][1].shape[:2]
    label, gap = 18, 6
    rows = (len(thumbs) + columns - 1) // columns
    sheet = np.full((gap + rows * (th + label + gap), gap + columns * (tw + gap), 3), 32, np.uint8)
    for i, (frame_no, img) in enumerate(thumbs):
        r, c = divmod(i, columns)
        y, x = gap + r * (th + label + gap), gap + c * (tw + gap)
        sheet[y : y + th, x : x + tw] = img
        cv2.putText(
            sheet,
            f"frame {frame_no}",
            (x + 2, y + th + 13),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (220, 220, 220),
            1,
            cv2.LINE_AA,
        )
    return sheet


def render_clip(
    video,
    doll: Doll,
    pose: PoseTrajectory,
    source_pose: PoseTrajectory,
    out_path: Path,
    plate: np.ndarray | None = None,
    sprites: dict[str, dict] | None = None,
    overlays: list | None = None,
    deformation=None,
    side_by_side_path: Path | None = None,
    contact_frames: int = 0,
    crf: int = 18,
    still_tolerance_px: float = 0.25,
    settings: CompositeSettings | None = None,
    full_redraw: bool = False,
    progress=None,
) -> dict:
    """Render every row of ``pose`` to ``out_path`` (H.264 MP4); returns stats and thumbnails.

    ``plate``/``sprites`` are computed from ``video`` + ``source_pose`` when not given.
    """
    import time

    import cv2

    from nodes.background import extract_sprites, plate_from_polygons
    from nodes.kinematics import forward_kinematics

    settings = settings or CompositeSettings()
    if full_redraw:  # checking sprites: every part from its sprite, no live pixels
        settings = CompositeSettings(settings.erase_margin_px, settings.feather_px, False)
    if pose.start_frame + len(pose) > video.frame_count or pose.start_frame < 0:
        raise NodeError(
            f"pose: rows cover clip frames {pose.start_frame}..{pose.start_frame + len(pose) - 1}"
            f" but video {video.path} has {video.frame_count} frames"
        )
    if plate is not None and plate.shape[:2] != (video.height, video.width):
        raise NodeError(
            f"plate is {plate.shape[1]}x{plate.shape[0]} but video {video.path} is "
            f"{video.width}x{video.height}"
        )
    plate_f = None if plate is None else np.ascontiguousarray(plate[..., :3])

    def source_plate() -> np.ndarray:
        polygons = forward_kinematics(doll, source_pose)
        return plate_from_polygons(video, polygons, source_pose.start_frame)[0]

    if sprites is None:
        # with the plate, so that the sprites leave out the wall their outlines hold
        plate_f = source_plate() if plate_f is None else plate_f
        sprites, _ = extract_sprites(video, doll, source_pose, plate=plate_f)
    prepared = prepare_sprites(doll, sprites)
    strokes = strokes_by_frame(overlays or [], pose.start_frame)
    plan = list(
        plan_parts(doll, prepared, pose, source_pose, deformation, still_tolerance_px, full_redraw)
    )
    if plate_f is None and any(pf.changed for _, fr in plan for pf in fr.values()):
        plate_f = source_plate()

    T = len(pose)
    sheet_rows = set()
    if contact_frames > 0:
        sheet_rows = set(np.linspace(0, T - 1, min(contact_frames, T)).round().astype(int).tolist())
    thumb_w = min(320, video.width)
    thumb_h = max(1, int(round(video.height * thumb_w / video.width)))
    thumbs = []
    rerendered = 0
    roi_area = 0
    written = 0
    composite_s = 0.0
    W, H = video.width, video.height
    sbs = ThreadedWriter(side_by_side_path, video.fps, 2 * W, H, crf) if side_by_side_path else None
    try:
        with ThreadedWriter(out_path, video.fps, W, H, crf) as writer:
            frames = video.frames(pose.start_frame, pose.start_frame + T)
            for r, ((clip, parts), source) in enumerate(zip(plan, frames, strict=False)):
                t0 = time.perf_counter()
                frame, roi = composite_frame(
                    source, plate_f, prepared, parts, strokes.get(clip, []), settings
                )
                composite_s += time.perf_counter() - t0
                writer.write(frame)
                written += 1
                if sbs is not None:
                    sbs.write(np.hstack([source, frame]))
                if roi is not None:
                    rerendered += 1
                    roi_area += (roi[2] - roi[0]) * (roi[3] - roi[1])
                if r in sheet_rows:
                    thumbs.append(
                        (clip, cv2.resize(frame, (thumb_w, thumb_h), interpolation=cv2.INTER_AREA))
                    )
                if progress is not None:
                    progress(r + 1, T)
    finally:
        if sbs is not None:
            sbs.close()
    if written != T:
        raise NodeError(f"video {video.path}: decoded {written} of the {T} frames the pose needs")
    return {
        "frames": T,
        "rerendered_frames": rerendered,
        "composite_s": composite_s,
        "mean_roi_fraction": roi_area / max(1, T) / (W * H),
        "thumbs": thumbs,
    }


# --- node wrapper -----------------------------------------------------------------------------


@node(
    "render.video",
    version=3,
    params=RenderParams,
    inputs={
        "video": "Video",
        "doll": "Doll",
        "pose": "PoseTrajectory",
        "source_pose": "PoseTrajectory",
        "plate": "Image",
        "sprites": "Sprites",
        "streaks": "Overlay",
        "ghosts": "Overlay",
        "overlay": "Overlay",
        "deformation": "Deformation",
    },
    outputs={"video": "Video"},
    optional_inputs=("plate", "sprites", "streaks", "ghosts", "overlay", "deformation"),
)
def run_render(
    ctx,
    params: RenderParams,
    video,
    doll,
    pose,
    source_pose,
    plate=None,
    sprites=None,
    streaks=None,
    ghosts=None,
    overlay=None,
    deformation=None,
):
    """Re-render the clip with parts at `pose` (where they were: `source_pose`), plus cues.

    Wire `source_pose` to the pose the video shows (doll.pose). Plate and sprites are computed
    from the video when not wired. Writes an H.264 MP4 (and optionally a side-by-side MP4 and a
    contact-sheet PNG).
    """

    from engine.fsutil import atomic_output
    from engine.types import hash_file
    from nodes.video import Video

    out = Path(ctx.workdir) / "render.mp4"
    settings = CompositeSettings(params.erase_margin_px, params.feather_px, params.live_texture)
    sbs_tmp = Path(ctx.workdir) / "side_by_side.mp4" if params.side_by_side else None
    stats = render_clip(
        video,
        doll,
        pose,
        source_pose,
        out,
        plate=None if plate is None else plate.pixels,
        sprites=None if sprites is None else sprites.parts,
        overlays=[streaks, ghosts, overlay],
        deformation=deformation,
        side_by_side_path=sbs_tmp,
        contact_frames=params.contact_frames if params.contact_sheet else 0,
        crf=params.crf,
        still_tolerance_px=params.still_tolerance_px,
        settings=settings,
        full_redraw=params.full_redraw,
        progress=lambda done, total: ctx.progress(done, total, "rendering"),
    )
    if params.path:
        with atomic_output(params.path) as tmp:
            import shutil

            shutil.copyfile(out, tmp)
        ctx.log(f"wrote {params.path}")
    if sbs_tmp is not None:
        with atomic_output(params.side_by_side) as tmp:
            import shutil

            shutil.move(sbs_tmp, tmp)
        ctx.log(f"wrote {params.side_by_side}")
    if params.contact_sheet and stats["thumbs"]:
        write_png(
            params.contact_sheet, contact_sheet(stats["thumbs"]), "render.video contact_sheet"
        )
        ctx.log(f"wrote {params.contact_sheet}")
    ctx.log(
        f"rendered {stats['frames']} frames; {stats['rerendered_frames']} re-composited, "
        f"mean region {100 * stats['mean_roi_fraction']:.1f}% of the frame"
    )
    result = Video(
        path=out,
        fps=video.fps,
        width=video.width,
        height=video.height,
        frame_count=stats["frames"],
        content_hash=hash_file(out),
        owned=True,
    )
    return {"video": result}
