"""The artifact types that flow between cuegraph's nodes, and their codecs.

Coordinates are image pixels (x right, y down) unless a field says "local" (a part's own frame, see
nodes/kinematics.py); angles in radians; times in frames with ``fps`` alongside.

Codecs are generic over dataclasses: arrays go to ``.npy`` files, Doll/PoseTrajectory to their own
forms, everything else to sorted JSON, so the same value always gives the same bytes (content hash).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from engine.types import register_type
from nodes.kinematics import Doll, PoseTrajectory, load_doll, load_pose, save_doll, save_pose
from nodes.video import load_video, save_video


@dataclass
class Contours:
    """Outlines of parts: name -> (K, 2) polygon, image coordinates of the clip frame it was drawn
    on: ``frame`` for every part, unless ``part_frames`` names a later frame for it (a part hidden
    on ``frame`` outlined where it shows)."""

    parts: dict[str, np.ndarray]
    frame: int = 0
    size: tuple[int, int] | None = None  # (width, height) of the frame they were drawn on
    part_frames: dict[str, int] = field(default_factory=dict)

    def frame_of(self, name: str) -> int:
        """The clip frame part ``name`` was outlined on."""
        return int(self.part_frames.get(name, self.frame))


@dataclass
class GroundTruth:
    """Exact truth of a synthetic clip.

    world_polygons: part -> (T, K, 2); world_pivots: part -> (T, 2) joint with its parent (a hung
    root's world pivot too); contact: foot part -> (T,) bool, on the floor; meta: figure name,
    floor_y (px), anything else the figure knows.
    """

    doll: Doll
    pose: PoseTrajectory
    world_polygons: dict[str, np.ndarray]
    world_pivots: dict[str, np.ndarray]
    contact: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)


@dataclass
class PartTracks:
    """Per-part tracking over a clip of T frames (rows = clip frames start_frame ...).

    reference: part -> (K, 2) polygon on the first frame. transforms: part -> (T, 2, 3) similarity
    mapping first-frame image coordinates to frame t (polygon_t = A @ [x, y, 1]). inliers (T,) int,
    confidence (T,) float in [0, 1], lost (T,) bool. occlusion[i, j] = number of frames where part
    names[i] was seen in front of names[j] where they overlap. size = (width, height).
    reference_frame: part -> the row whose pixels are the part's appearance (its outline's frame;
    parts not named: row 0). A part outlined on a later row k is lost on rows before k, and its
    first-frame polygon is a stand-in: its row-k pose carried back to row 0 by the part it was
    seen on at row k (``meta["carried_by"]``), so joints between them are one first-frame point.
    """

    names: list[str]
    reference: dict[str, np.ndarray]
    transforms: dict[str, np.ndarray]
    inliers: dict[str, np.ndarray]
    confidence: dict[str, np.ndarray]
    lost: dict[str, np.ndarray]
    occlusion: np.ndarray
    fps: float
    size: tuple[int, int]
    start_frame: int = 0
    meta: dict = field(default_factory=dict)
    reference_frame: dict[str, int] = field(default_factory=dict)

    def appearance_row(self, name: str) -> int:
        """The row whose pixels are part ``name``'s appearance (A there maps its outline)."""
        return int(self.reference_frame.get(name, 0))

    def polygons(self, name: str) -> np.ndarray:
        """(T, K, 2) tracked polygon of a part in image coordinates."""
        A = self.transforms[name]
        ref = self.reference[name]
        return np.einsum("tij,kj->tki", A[:, :, :2], ref) + A[:, None, :, 2]

    def __len__(self) -> int:
        return next(iter(self.transforms.values())).shape[0]


WORLD = "world"  # the pseudo-part in PivotGraph edges: a pivot fixed in the image


@dataclass
class PivotGraph:
    """Candidate joints between parts (and the pseudo-part ``world``), one edge per pair.

    edges: list of dicts {"a", "b" (part names; a may be "world"; no direction until doll.build
    picks the root), "pivot" [x, y] (first-frame image px, mean of the two estimates), "pivot_in":
    {a: [x, y], b: [x, y]} (the joint as each part carries it, first-frame image px: the estimate
    with that part held still), "method", "frames_used", "frames_total", "rotation_range_deg",
    "residual_px", "agreement_px", "spread_px" (svd), "inside_fraction" (part pairs), "radius_px",
    "radius_spread", "outside_frame", "source" ("rotation" | "arc"), "arc" (circle fit to the
    centroid path: centre, radius, swept_deg, rotation_vs_arc_deg ...), "rotation_pivot" (arc
    only) (world edges), "score", "accepted": bool, "why": str, "barely_rotate": bool}.
    messages: human-readable notes (e.g. why no pivot).
    """

    names: list[str]
    edges: list[dict]
    messages: list[str] = field(default_factory=list)


@dataclass
class Events:
    """Things found in a trajectory: a list of records, each with at least "kind".

    Conventions: windows {"kind": "window", "column", "start", "end", "tau", "case", "landmarks":
    [[frame, value] x5]}; turning points {"kind": "turning_points", "column", "tau0", "maxima": [...],
    "minima": [...]}; phases {"kind": "phase", "foot", "state": "on"|"off", "start", "end"}
    (end exclusive; frames are trajectory rows); gait.phases also gives the quadrature estimate alone
    ({"kind": "quadrature_phase", ...} as "phase") and {"kind": "disagreement", "foot", "boundary",
    "fk", "quadrature", "frames"} where it and the FK contact disagree. Records may carry more keys
    (see docs/cues.md).
    """

    items: list[dict]
    meta: dict = field(default_factory=dict)

    def of_kind(self, kind: str) -> list[dict]:
        return [e for e in self.items if e.get("kind") == kind]


@dataclass
class Image:
    """A still: uint8 (H, W, 3) BGR or (H, W, 4) BGRA. Stored as PNG."""

    pixels: np.ndarray


@dataclass
class Sprites:
    """Part textures in their local frames.

    parts: name -> {"rgba": (h, w, 4) uint8 BGRA, "origin": [u, v] sprite pixel of local (0, 0)}.
    """

    parts: dict[str, dict]
    meta: dict = field(default_factory=dict)


@dataclass
class Overlay:
    """Marks drawn over the frames: S strokes (polylines) over N points in all.

    points (N, 2) image coords; offsets (S + 1,) stroke s = points[offsets[s]:offsets[s+1]];
    frame (S,) the output frame it is drawn on; depth (S,) depth rank of the part it belongs to (drawn
    just before that part, so nearer parts hide it); width (N,) px and alpha (N,) in [0, 1] per point;
    color (S, 3) BGR 0..255; filled (S,) bool (a closed filled polygon instead of a polyline).
    """

    kind: str
    points: np.ndarray
    offsets: np.ndarray
    frame: np.ndarray
    depth: np.ndarray
    width: np.ndarray
    alpha: np.ndarray
    color: np.ndarray
    filled: np.ndarray
    meta: dict = field(default_factory=dict)


@dataclass
class Deformation:
    """Per-part, per-frame deformation in the part's local frame (see nodes/deform.py).

    parts: name -> {"axis": (2,) unit vector from the pivot along the part (local), "length": px,
    "bend": (T,) lateral displacement in px at distance ``length`` along the axis (bending grows as
    (s / length)^2), "affine": (T, 2, 3) applied after bending, in local coordinates}.
    """

    parts: dict[str, dict]
    meta: dict = field(default_factory=dict)


# --- generic codec ----------------------------------------------------------------------------
class _Writer:
    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.count = 0

    def encode(self, value: Any) -> Any:
        if isinstance(value, np.ndarray):
            name = f"a{self.count:04d}.npy"
            self.count += 1
            np.save(self.directory / name, np.ascontiguousarray(value))
            return {"__npy__": name}
        if isinstance(value, Doll):
            return {"__doll__": value.to_json()}
        if isinstance(value, PoseTrajectory):
            sub = self.directory / f"p{self.count:04d}"
            self.count += 1
            sub.mkdir()
            save_pose(value, sub)
            return {"__pose__": sub.name}
        if isinstance(value, dict):
            return {"__dict__": [[str(k), self.encode(value[k])] for k in value]}
        if isinstance(value, list | tuple):
            return [self.encode(v) for v in value]
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, Path):
            return str(value)
        return value


def _decode(value: Any, directory: Path) -> Any:
    if isinstance(value, dict):
        if "__npy__" in value:
            return np.load(directory / value["__npy__"])
        if "__doll__" in value:
            return Doll.from_json(value["__doll__"])
        if "__pose__" in value:
            return load_pose(directory / value["__pose__"])
        if "__dict__" in value:
            return {k: _decode(v, directory) for k, v in value["__dict__"]}
        return {k: _decode(v, directory) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v, directory) for v in value]
    return value


def save_dataclass(value: Any, directory: Path) -> None:
    writer = _Writer(directory)
    fields = {f.name: writer.encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    (directory / "fields.json").write_text(json.dumps(fields, sort_keys=True, indent=1) + "\n")


def dataclass_loader(cls: type) -> Any:
    def load(directory: Path) -> Any:
        fields = json.loads((directory / "fields.json").read_text())
        return cls(**{k: _decode(v, directory) for k, v in fields.items()})

    return load


def save_image(image: Image, directory: Path) -> None:
    import cv2

    ok, buf = cv2.imencode(".png", image.pixels)
    if not ok:
        raise ValueError("cannot encode image as PNG")
    (directory / "image.png").write_bytes(buf.tobytes())


def load_image(directory: Path) -> Image:
    import cv2

    return Image(cv2.imread(str(directory / "image.png"), cv2.IMREAD_UNCHANGED))


def register_types() -> None:
    register_type("Video", save_video, load_video, "a clip: frames streamed from a file")
    register_type("Doll", save_doll, load_doll, "parts, parents, local polygons, pivots, depth")
    register_type(
        "PoseTrajectory", save_pose, load_pose, "p(t): root position and angles per frame"
    )
    register_type("Image", save_image, load_image, "a still, PNG")
    for cls in (
        Contours,
        GroundTruth,
        PartTracks,
        PivotGraph,
        Events,
        Sprites,
        Overlay,
        Deformation,
    ):
        register_type(cls.__name__, save_dataclass, dataclass_loader(cls), (cls.__doc__ or "")[:80])
