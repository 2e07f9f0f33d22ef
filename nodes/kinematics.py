"""The articulated doll, its pose trajectory p(t), and forward kinematics.

Coordinates: image pixels, x right, y down; angles in radians; a rotation by theta maps (x, y) to
(x cos - y sin, x sin + y cos) in image coordinates (clockwise on screen for theta > 0).

Pose p(t) (ALGORITHMS.md, eq. 1): columns ``root.x, root.y, <root>.theta, <part>.theta...``.
(root.x, root.y) is the world position of the root's local origin, a fixed point of the root part: its
frame-0 polygon centroid, or, for a root hung from the world (a pendulum), its world pivot.
``<root>.theta`` is the root's world orientation; every other theta is relative to the parent.

A part's local frame has its origin at its pivot (the root: at c). World transform of a part:
  T_root(t)  = Trans(c(t)) Rot(theta_root(t))
  T_child(t) = T_parent(t) Trans(pivot_in_parent) Rot(theta_child(t))
world polygon = T(t) applied to the local polygon.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nodes.geometry import polygon_area


def rotation(theta: float | np.ndarray) -> np.ndarray:
    """2x2 rotation matrix (or (..., 2, 2) for an array of angles)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


@dataclass
class Part:
    """One rigid part of the doll.

    polygon: (K, 2) vertices in the part's local frame (px). pivot: (2,) position of the joint with the
    parent, in the parent's local frame (px); for the root, None, or the world pivot (image coords) when
    the root hangs from the world. depth: 0 = nearest the camera.
    """

    name: str
    parent: str | None
    polygon: np.ndarray
    pivot: np.ndarray | None
    depth: int = 0

    def __post_init__(self) -> None:
        self.polygon = np.asarray(self.polygon, dtype=np.float64).reshape(-1, 2)
        if self.pivot is not None:
            self.pivot = np.asarray(self.pivot, dtype=np.float64).reshape(2)


@dataclass
class Doll:
    """Parts in topological order (root first, every parent before its children)."""

    parts: list[Part]
    fps: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [p.name for p in self.parts]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate part names in doll: {names}")
        seen: set[str] = set()
        roots = [p.name for p in self.parts if p.parent is None]
        if len(roots) != 1:
            raise ValueError(f"a doll has exactly one root, got {roots}")
        for part in self.parts:
            if part.parent is not None and part.parent not in seen:
                raise ValueError(f"part {part.name!r}: parent {part.parent!r} must come before it")
            seen.add(part.name)

    @property
    def root(self) -> Part:
        return self.parts[0]

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parts]

    def part(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(f"no part {name!r} in doll (parts: {self.names})")

    def children(self, name: str) -> list[str]:
        return [p.name for p in self.parts if p.parent == name]

    def pose_columns(self) -> list[str]:
        return ["root.x", "root.y"] + [f"{p.name}.theta" for p in self.parts]

    def hung_from_world(self) -> bool:
        return self.root.pivot is not None

    # --- exchange format (DESIGN.md): image coordinates on the first frame -------------------
    def to_exchange(self, pose: PoseTrajectory, frame: int = 0) -> dict:
        world = world_transforms(self, pose.values[frame : frame + 1], pose.columns)
        parts = []
        for p in self.parts:
            R, t = world[p.name]
            poly = p.polygon @ R[0].T + t[0]
            if p.parent is None:
                pivot = None if p.pivot is None else p.pivot.tolist()
            else:
                Rp, tp = world[p.parent]
                pivot = (Rp[0] @ p.pivot + tp[0]).tolist()
            parts.append(
                {
                    "name": p.name,
                    "parent": p.parent,
                    "depth": int(p.depth),
                    "pivot": pivot,
                    "polygon": poly.round(4).tolist(),
                }
            )
        return {"parts": parts, "fps": float(self.fps)}

    def to_json(self) -> dict:
        """Lossless internal form (local frames)."""
        return {
            "fps": float(self.fps),
            "meta": self.meta,
            "parts": [
                {
                    "name": p.name,
                    "parent": p.parent,
                    "depth": int(p.depth),
                    "pivot": None if p.pivot is None else p.pivot.tolist(),
                    "polygon": p.polygon.tolist(),
                }
                for p in self.parts
            ],
        }

    @classmethod
    def from_json(cls, data: dict) -> Doll:
        return cls(
            parts=[
                Part(d["name"], d["parent"], np.array(d["polygon"]), d["pivot"], d["depth"])
                for d in data["parts"]
            ],
            fps=float(data["fps"]),
            meta=dict(data.get("meta", {})),
        )


@dataclass
class PoseTrajectory:
    """p(t): values (T, D) float64, one row per frame; columns named as in the module doc.

    fps travels with the trajectory; ``start_frame`` is the clip frame of row 0.
    """

    columns: list[str]
    values: np.ndarray
    fps: float
    start_frame: int = 0

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float64)
        if self.values.ndim != 2 or self.values.shape[1] != len(self.columns):
            raise ValueError(
                f"pose values of shape {self.values.shape} do not fit {len(self.columns)} columns"
            )

    def __len__(self) -> int:
        return self.values.shape[0]

    def column(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no pose column {name!r} (columns: {self.columns})") from None

    def angle_columns(self) -> list[str]:
        return [c for c in self.columns if c.endswith(".theta")]

    def with_values(self, values: np.ndarray) -> PoseTrajectory:
        return PoseTrajectory(list(self.columns), values, self.fps, self.start_frame)

    @property
    def times(self) -> np.ndarray:
        """Seconds from the clip's start."""
        return (np.arange(len(self)) + self.start_frame) / self.fps


def trunk_of(doll: Doll) -> str:
    """The doll's trunk: its largest part by area (the torso of a figure)."""
    return max(doll.parts, key=lambda p: abs(polygon_area(p.polygon))).name


def limb_path(doll: Doll, foot: str) -> list[str]:
    """Parts from the trunk (``trunk_of``) to ``foot``, both included, along the doll's joints
    whatever its root: a doll rooted at a shin holds the thigh as the shin's child and the torso
    as the thigh's."""
    trunk = trunk_of(doll)

    def up(part: str) -> list[str]:
        chain = [part]
        while doll.part(chain[-1]).parent is not None:
            chain.append(doll.part(chain[-1]).parent)
        return chain

    from_foot, from_trunk = up(foot), up(trunk)
    meet = next(p for p in from_foot if p in from_trunk)
    return from_trunk[: from_trunk.index(meet)] + from_foot[: from_foot.index(meet) + 1][::-1]


def joint_in(doll: Doll, part: str, neighbour: str) -> np.ndarray:
    """The joint of ``part`` with a neighbouring part (its parent or a child), in ``part``'s local
    frame (px): its own pivot is the frame's origin."""
    if doll.part(part).parent == neighbour:
        return np.zeros(2)
    return np.asarray(doll.part(neighbour).pivot, float)


def limb_spans(doll: Doll, path: list[str]) -> list[float]:
    """Per interior part of a ``limb_path`` (all but its two ends), the distance (px) between its
    joints with the parts before and after it on the path."""
    return [
        float(np.linalg.norm(joint_in(doll, x, path[i]) - joint_in(doll, x, path[i + 2])))
        for i, x in enumerate(path[1:-1])
    ]


def limb_parts(doll: Doll, foot: str) -> list[str]:
    """The parts of ``foot``'s limb, the foot first: its ``limb_path`` without the trunk and
    without parts the path only passes through at one joint (a doll rooted at the near shin
    hangs the far thigh on the near thigh at the hip the torso hangs from: the near thigh is no
    part of the far leg)."""
    path = limb_path(doll, foot)
    kept = [
        x
        for x, span in zip(path[1:-1], limb_spans(doll, path), strict=True)
        if span > PASS_THROUGH * np.ptp(doll.part(x).polygon, axis=0).max()
    ]
    return [foot] + kept[::-1]


PASS_THROUGH = 0.1  # a part whose two joints on a limb are closer than this x its size


def world_transforms(
    doll: Doll, values: np.ndarray, columns: list[str]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per part: (R (T, 2, 2), t (T, 2)) mapping local coordinates to image coordinates."""
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    index = {c: i for i, c in enumerate(columns)}
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for p in doll.parts:
        theta = values[:, index[f"{p.name}.theta"]]
        if p.parent is None:
            t = values[:, [index["root.x"], index["root.y"]]]
            R = rotation(theta)
        else:
            Rp, tp = out[p.parent]
            t = tp + np.einsum("tij,j->ti", Rp, p.pivot)
            R = Rp @ rotation(theta)
        out[p.name] = (R, t)
    return out


def forward_kinematics(doll: Doll, pose: PoseTrajectory) -> dict[str, np.ndarray]:
    """World polygons per part: name -> (T, K, 2) image coordinates."""
    world = world_transforms(doll, pose.values, pose.columns)
    return {
        p.name: np.einsum("tij,kj->tki", world[p.name][0], p.polygon) + world[p.name][1][:, None]
        for p in doll.parts
    }


def world_pivots(doll: Doll, pose: PoseTrajectory) -> dict[str, np.ndarray]:
    """World position of every non-root part's joint (and a world-hung root's): name -> (T, 2)."""
    world = world_transforms(doll, pose.values, pose.columns)
    out = {}
    for p in doll.parts:
        if p.parent is None:
            if p.pivot is not None:
                out[p.name] = world[p.name][1].copy()
        else:
            out[p.name] = world[p.name][1].copy()
    return out


def world_points(doll: Doll, pose: PoseTrajectory, part: str, local: np.ndarray) -> np.ndarray:
    """World positions (T, K, 2) of points given in ``part``'s local frame."""
    R, t = world_transforms(doll, pose.values, pose.columns)[part]
    return np.einsum("tij,kj->tki", R, np.asarray(local, float).reshape(-1, 2)) + t[:, None]


# --- codecs: JSON + .npy, deterministic bytes -------------------------------------------------
def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, sort_keys=True, indent=1) + "\n")


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def save_doll(doll: Doll, directory: Path) -> None:
    write_json(directory / "doll.json", doll.to_json())


def load_doll(directory: Path) -> Doll:
    return Doll.from_json(read_json(directory / "doll.json"))


def save_pose(pose: PoseTrajectory, directory: Path) -> None:
    write_json(
        directory / "pose.json",
        {"columns": pose.columns, "fps": float(pose.fps), "start_frame": int(pose.start_frame)},
    )
    np.save(directory / "values.npy", np.ascontiguousarray(pose.values, dtype=np.float64))


def load_pose(directory: Path) -> PoseTrajectory:
    meta = read_json(directory / "pose.json")
    return PoseTrajectory(
        meta["columns"], np.load(directory / "values.npy"), meta["fps"], meta["start_frame"]
    )
