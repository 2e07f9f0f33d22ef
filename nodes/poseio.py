"""Pose exchange: read and write pose trajectories as CSV, JSON and BVH (nodes ``pose.load``,
``pose.save``).

Formats (DESIGN.md "Exchange formats"): CSV header ``time,root.x,root.y,<root>.theta,<part>.theta...``
(time in seconds, px, radians; the root's theta is its world orientation, others relative to the
parent); pose JSON ``{"fps", "start_frame", "columns", "values": [[...], ...]}``; doll JSON as
``Doll.to_exchange`` (image coordinates on the first frame). BVH through nodes/bvh.py: a 3D human
capture is projected onto a plane; a planar Z-rotation chain (what ``pose.save`` writes) is read back
exactly.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import InputFile, NodeError, OutputFile, node
from nodes.file_kinds import JsonFile
from nodes.kinematics import Doll, Part, PoseTrajectory, rotation


# --- CSV / JSON -------------------------------------------------------------------------------
def pose_to_csv(pose: PoseTrajectory) -> str:
    """CSV text: header ``time,<columns>``, one row per frame; time = (start_frame + row) / fps."""
    buf = io.StringIO()
    buf.write(",".join(["time", *pose.columns]) + "\n")
    data = np.column_stack([pose.times, pose.values])
    np.savetxt(buf, data, delimiter=",", fmt="%.10g")
    return buf.getvalue()


def pose_from_csv(text: str, source: str = "CSV") -> PoseTrajectory:
    """Parse pose CSV; fps from the time column (median step), start_frame = round(time[0] * fps)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise ValueError(f"{source}: empty file")
    header = [h.strip() for h in lines[0].split(",")]
    if header[:3] != ["time", "root.x", "root.y"] or len(header) < 4:
        raise ValueError(
            f"{source}: header must start 'time,root.x,root.y,<root>.theta', got {','.join(header[:4])!r}"
        )
    bad = [h for h in header[3:] if not h.endswith(".theta")]
    if bad:
        raise ValueError(f"{source}: column {bad[0]!r} is not '<part>.theta'")
    try:
        data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{source}: a value is not a number ({exc})") from None
    if data.ndim != 2 or data.shape[0] < 1 or data.shape[1] != len(header):
        raise ValueError(f"{source}: every row needs {len(header)} values")
    if data.shape[0] < 2:
        raise ValueError(f"{source}: need at least 2 rows to know the frame rate")
    step = float(np.median(np.diff(data[:, 0])))
    if step <= 0:
        raise ValueError(f"{source}: time column does not increase")
    fps = 1.0 / step
    if abs(round(fps) - fps) < 1e-3:
        fps = float(round(fps))
    return PoseTrajectory(header[1:], data[:, 1:], fps, int(round(data[0, 0] * fps)))


def pose_to_json(pose: PoseTrajectory) -> dict:
    return {
        "fps": float(pose.fps),
        "start_frame": int(pose.start_frame),
        "columns": list(pose.columns),
        "values": pose.values.tolist(),
    }


def pose_from_json(data: dict, source: str = "JSON") -> PoseTrajectory:
    for key in ("fps", "columns", "values"):
        if key not in data:
            raise ValueError(f"{source}: pose JSON has no {key!r}")
    return PoseTrajectory(
        list(data["columns"]),
        np.array(data["values"], float),
        float(data["fps"]),
        int(data.get("start_frame", 0)),
    )


def doll_from_exchange(data: dict, pose: PoseTrajectory, frame: int = 0) -> Doll:
    """Doll from the exchange JSON (image coordinates at pose row ``frame``) and the pose: the inverse
    of ``Doll.to_exchange``."""
    cols = {c: i for i, c in enumerate(pose.columns)}
    row = pose.values[frame]
    world: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    parts = []
    for d in data["parts"]:
        name, parent = d["name"], d["parent"]
        poly = np.asarray(d["polygon"], float)
        theta = row[cols[f"{name}.theta"]]
        if parent is None:
            R, t = rotation(theta), np.array([row[cols["root.x"]], row[cols["root.y"]]])
            pivot = None if d.get("pivot") is None else np.asarray(d["pivot"], float)
        else:
            Rp, tp = world[parent]
            t = np.asarray(d["pivot"], float)
            R = Rp @ rotation(theta)
            pivot = Rp.T @ (t - tp)
        world[name] = (R, t)
        parts.append(Part(name, parent, (poly - t) @ R, pivot, int(d.get("depth", 0))))
    return Doll(parts, float(data.get("fps", pose.fps)))


# --- load -------------------------------------------------------------------------------------
class PoseLoadParams(BaseModel):
    path: InputFile = Field(
        "", description="pose file: .bvh, .csv or .json (ours)", json_schema_extra={"unit": ""}
    )
    format: Literal["auto", "bvh", "csv", "json"] = Field(
        "auto", description="file format (auto: by extension)", json_schema_extra={"unit": ""}
    )
    doll_path: InputFile | None = Field(
        None,
        description="doll JSON (exchange format) for a CSV/JSON pose; default: <stem>.doll.json beside it",
        json_schema_extra={"unit": ""},
    )
    plane: Literal["auto", "travel", "sagittal", "frontal", "xy", "zy"] = Field(
        "auto",
        description="BVH projection plane: auto = the root's travel (PCA of its ground path), or frontal "
        "when it stays in place",
        json_schema_extra={"unit": ""},
    )
    scale: float = Field(
        2.0,
        gt=0,
        le=1000,
        description="BVH: pixels per BVH unit (cm for the Bandai captures)",
        json_schema_extra={"unit": "px/unit"},
    )
    origin_x: float = Field(
        320.0,
        ge=-1e5,
        le=1e5,
        description="BVH: image x of the hips at the first frame",
        json_schema_extra={"unit": "px"},
    )
    floor_y: float = Field(
        450.0,
        ge=-1e5,
        le=1e5,
        description="BVH: image y of the floor (the feet's lowest points)",
        json_schema_extra={"unit": "px"},
    )
    follow: bool = Field(
        False,
        description="BVH: remove the root's mean horizontal velocity (a panning camera)",
        json_schema_extra={"unit": ""},
    )


def _detect_format(path: Path, fmt: str) -> str:
    if fmt != "auto":
        return fmt
    suffix = path.suffix.lower()
    if suffix in (".bvh", ".csv", ".json"):
        return suffix[1:]
    raise NodeError(f"pose.load: {path}: cannot tell the format from the extension; set format")


def load_pose_file(params: PoseLoadParams) -> tuple[Doll, PoseTrajectory, dict]:
    """(doll, pose, meta) from a BVH, CSV or JSON file (see the module doc)."""
    from nodes import bvh as bvhmod

    path = Path(params.path)
    if not params.path or not path.is_file():
        raise NodeError(f"pose.load: path {params.path!r}: no such file")
    fmt = _detect_format(path, params.format)
    try:
        if fmt == "bvh":
            motion = bvhmod.read_bvh(path)
            if bvhmod.is_planar_chain(motion):
                doll, pose = bvhmod.planar_bvh_to_doll(motion)
                return doll, pose, {"source": "planar bvh"}
            doll, pose, meta = bvhmod.bvh_to_doll(
                motion,
                plane=params.plane,
                scale=params.scale,
                follow=params.follow,
                origin=(params.origin_x, params.floor_y),
            )
            return doll, pose, meta
        if fmt == "csv":
            pose = pose_from_csv(path.read_text(), str(path))
            doll_data = None
        else:
            data = json.loads(path.read_text())
            pose = pose_from_json(data, str(path))
            doll_data = data.get("doll")
        if doll_data is None:
            dpath = (
                Path(params.doll_path)
                if params.doll_path
                else path.with_name(path.stem + ".doll.json")
            )
            if not dpath.is_file():
                raise NodeError(
                    f"pose.load: {path}: a {fmt.upper()} pose holds no doll; name its doll JSON with "
                    f"doll_path (looked for {dpath})"
                )
            doll_data = json.loads(dpath.read_text())
        doll = doll_from_exchange(doll_data, pose)
        missing = [c for c in doll.pose_columns() if c not in pose.columns]
        if missing:
            raise NodeError(
                f"pose.load: {path}: the doll's column {missing[0]!r} is not in the pose"
            )
        pose = PoseTrajectory(
            doll.pose_columns(),
            np.stack([pose.column(c) for c in doll.pose_columns()], 1),
            pose.fps,
            pose.start_frame,
        )
        return doll, pose, {"source": fmt}
    except (ValueError, KeyError) as exc:
        raise NodeError(f"pose.load: {path}: {exc}") from None


@node(
    "pose.load",
    version=1,
    params=PoseLoadParams,
    inputs={},
    outputs={"doll": "Doll", "pose": "PoseTrajectory"},
)
def run_pose_load(ctx, params: PoseLoadParams) -> dict:
    """Read a pose (BVH mocap projected to 2D, or our CSV/JSON) as a Doll and PoseTrajectory."""
    doll, pose, meta = load_pose_file(params)
    if "fit_rms_px" in meta:
        ctx.log(
            f"pose.load: {meta['plane']} plane, rigid 2D doll fits the projection to "
            f"{meta['fit_rms_px']:.2f} px rms"
        )
    return {"doll": doll, "pose": pose}


# --- save -------------------------------------------------------------------------------------
class PoseSaveParams(BaseModel):
    path: OutputFile = Field(
        "out/pose.csv",
        description="file to write (.csv, .json or .bvh)",
        json_schema_extra={"unit": ""},
    )
    format: Literal["auto", "csv", "json", "bvh"] = Field(
        "auto", description="format (auto: by extension)", json_schema_extra={"unit": ""}
    )
    doll_path: JsonFile | None = Field(
        None,
        description="doll JSON (exchange format) to write when a doll is connected; "
        "default <stem>.doll.json beside path",
        json_schema_extra={"unit": ""},
    )
    bvh_scale: float = Field(
        1.0, gt=0, le=1000, description="BVH units per pixel", json_schema_extra={"unit": "unit/px"}
    )


def _atomic_write(path: Path, text: str) -> None:
    from engine.fsutil import atomic_output

    with atomic_output(path) as tmp:
        Path(tmp).write_text(text)


def save_pose_file(params: PoseSaveParams, pose: PoseTrajectory, doll: Doll | None) -> list[Path]:
    """Write the pose (and the doll JSON when a doll is given); returns the files written."""
    from nodes import bvh as bvhmod

    path = Path(params.path)
    fmt = params.format if params.format != "auto" else path.suffix.lower().lstrip(".")
    if fmt not in ("csv", "json", "bvh"):
        raise NodeError(f"pose.save: path {path}: unknown format {fmt!r} (use .csv, .json or .bvh)")
    if fmt == "csv":
        text = pose_to_csv(pose)
    elif fmt == "json":
        text = json.dumps(pose_to_json(pose), indent=1) + "\n"
    else:
        if doll is None:
            raise NodeError(f"pose.save: {path}: BVH needs the doll (connect the doll input)")
        text = bvhmod.doll_to_bvh(doll, pose, params.bvh_scale)
    _atomic_write(path, text)
    written = [path]
    if doll is not None:
        dpath = (
            Path(params.doll_path) if params.doll_path else path.with_name(path.stem + ".doll.json")
        )
        _atomic_write(dpath, json.dumps(doll.to_exchange(pose), indent=1) + "\n")
        written.append(dpath)
    return written


@node(
    "pose.save",
    version=1,
    params=PoseSaveParams,
    inputs={"pose": "PoseTrajectory", "doll": "Doll"},
    outputs={},
    optional_inputs=("doll",),
)
def run_pose_save(
    ctx, params: PoseSaveParams, pose: PoseTrajectory, doll: Doll | None = None
) -> dict:
    """Write a pose as CSV, JSON or BVH (and the doll JSON when a doll is connected)."""
    for p in save_pose_file(params, pose, doll):
        ctx.log(f"pose.save: wrote {p}")
    return {}
