"""render.video's part sprites, prepared once (outline densified for warping), and a part's
deformation rows (squash/stretch and drag bending from cue.deform) per frame. Sprite px."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.registry import NodeError
from nodes.kinematics import Doll


@dataclass
class PreparedSprite:
    """A part's sprite as premultiplied float32 BGRA (alpha in [0, 1]), with its local geometry."""

    name: str
    depth: int
    order: int
    premul: np.ndarray
    origin: np.ndarray
    polygon: np.ndarray  # local
    outline: np.ndarray  # local polygon densified (for bounds under bending)


def densify(polygon: np.ndarray, step_px: float = 6.0) -> np.ndarray:
    """Closed polygon resampled so no edge is longer than ``step_px``."""
    out = []
    for a, b in zip(polygon, np.roll(polygon, -1, 0), strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_px)))
        out.append(a + (b - a) * (np.arange(n) / n)[:, None])
    return np.concatenate(out)


def prepare_sprites(doll: Doll, sprites: dict[str, dict]) -> dict[str, PreparedSprite]:
    out = {}
    for order, part in enumerate(doll.parts):
        if part.name not in sprites:
            raise NodeError(
                f"part {part.name!r}: no sprite (sprites has {sorted(sprites)}); wire "
                "sprites.extract from the same doll"
            )
        rgba = np.asarray(sprites[part.name]["rgba"])
        if rgba.ndim != 3 or rgba.shape[2] != 4:
            raise NodeError(f"part {part.name!r}: sprite must be (h, w, 4) BGRA, got {rgba.shape}")
        a = rgba[..., 3:4].astype(np.float32) / 255.0
        premul = np.concatenate([rgba[..., :3].astype(np.float32) * a, a], axis=2)
        out[part.name] = PreparedSprite(
            part.name,
            int(part.depth),
            order,
            np.ascontiguousarray(premul),
            np.asarray(sprites[part.name]["origin"], np.float64),
            part.polygon,
            densify(part.polygon),
        )
    return out


@dataclass
class PartDeformation:
    """One frame's deformation of one part (local coordinates)."""

    axis: np.ndarray
    length: float
    bend: float
    affine: np.ndarray  # (2, 3)

    @property
    def normal(self) -> np.ndarray:
        return np.array([-self.axis[1], self.axis[0]])

    def is_identity(self, extent_px: float, tol_px: float) -> bool:
        """True when no point within ``extent_px`` of the pivot moves by ``tol_px`` or more."""
        lin = self.affine[:, :2] - np.eye(2)
        moved = abs(self.bend) * (extent_px / self.length) ** 2
        moved += np.abs(lin).sum(1).max() * extent_px + np.abs(self.affine[:, 2]).max()
        return moved < tol_px

    def forward(self, local: np.ndarray) -> np.ndarray:
        """Undeformed local points (..., 2) -> deformed local points."""
        s = local @ self.axis
        bent = local + (self.bend * (s / self.length) ** 2)[..., None] * self.normal
        return bent @ self.affine[:, :2].T + self.affine[:, 2]

    def inverse(self, local: np.ndarray) -> np.ndarray:
        """Deformed local points (..., 2) -> undeformed (the exact inverse of ``forward``)."""
        A = self.affine[:, :2]
        bent = (local - self.affine[:, 2]) @ np.linalg.inv(A).T
        s = bent @ self.axis  # bending moves points along n only, so s is unchanged
        return bent - (self.bend * (s / self.length) ** 2)[..., None] * self.normal


def deformation_rows(deformation, part: str, rows: int) -> tuple[dict, int] | None:
    if deformation is None or part not in deformation.parts:
        return None
    d = deformation.parts[part]
    bend = np.asarray(d["bend"], np.float64).reshape(-1)
    affine = np.asarray(d["affine"], np.float64).reshape(-1, 2, 3)
    if len(bend) != len(affine):
        raise NodeError(
            f"part {part!r}: deformation has {len(bend)} bend rows but {len(affine)} affine rows"
        )
    axis = np.asarray(d["axis"], np.float64).reshape(2)
    norm = np.linalg.norm(axis)
    length = float(d["length"])
    if norm == 0:
        raise NodeError(f"part {part!r}: deformation axis must be non-zero")
    if length <= 0:  # a part with no extent along its axis cannot bend
        length, bend = 1.0, np.zeros_like(bend)
    return {"axis": axis / norm, "length": length, "bend": bend, "affine": affine}, len(bend)
