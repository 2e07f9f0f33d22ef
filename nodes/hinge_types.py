"""track.hinged's parameters, a joint candidate and the re-fit's working state.

Coordinates: image px of the tracks' first frame (x right, y down); angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class HingeParams(BaseModel):
    """Parameters of track.hinged."""

    model_config = ConfigDict(extra="forbid")

    margin_px: float = Field(
        12.0, ge=0, description="neighbours: frame-0 polygons within this distance (px)"
    )
    angle_step_deg: float = Field(1.0, gt=0, le=5, description="angle grid step (deg)")
    max_step_deg: float = Field(
        15.0, gt=0, le=90, description="largest change of a part's angle between frames (deg)"
    )
    smoothness: float = Field(
        0.05, ge=0, description="path cost per degree of change between frames (grey levels)"
    )
    truncate: float = Field(
        40.0, gt=0, description="grey differences above this count as this much (grey levels)"
    )
    hidden_cost: float = Field(
        20.0, ge=0, description="cost of a point that a nearer part covers (grey levels)"
    )
    inset_px: int = Field(
        3, ge=0, le=10, description="reference points keep this far inside the outline (px)"
    )
    max_points: int = Field(400, ge=20, le=10000, description="reference points per part, at most")
    min_visible: float = Field(
        0.15, gt=0, le=1, description="a frame is measured when this fraction of points shows"
    )
    min_points: int = Field(20, ge=3, description="... and at least this many points show")
    part_cost: float = Field(
        0.35,
        gt=0,
        le=1,
        description="a hinge is taken when the median cost of its visible points over measured "
        "frames is at most this fraction of hidden_cost (and a frame when its own is)",
    )
    footage_cost: float = Field(
        1.75,
        ge=0,
        description="... or, if more, this multiple of what the footage's parts cost at their "
        "own tracked poses (median over the parts' tracked frames; real cloth folds and the "
        "light changes, synth barely does), at most hidden_cost; a chain's frame is found "
        "only within this multiple of the chain's own median cost",
    )
    contrast: float = Field(
        2.0,
        ge=0,
        description="a hinged frame is found when turning the part by contrast_deg or more "
        "costs at least this many grey levels more",
    )
    contrast_deg: float = Field(8.0, gt=0, description="see contrast (deg)")
    min_frames: int = Field(
        8, ge=3, description="least-squares joint candidates need this many frames of both"
    )
    min_rotation_deg: float = Field(
        10.0, ge=0, description="... and this range of relative rotation (deg)"
    )
    joint_tolerance_px: float = Field(
        4.0, gt=0, description="... and a median separation within this (px)"
    )
    blur_sigma: float = Field(1.0, ge=0, description="Gaussian blur of the grey frames (px)")
    chain_gain: float = Field(
        0.2,
        ge=0,
        le=1,
        description="a chain (a too-hidden part between a known one and one that shows) replaces "
        "the shown part's own hinge only when it lowers that part's cost by this fraction",
    )
    refine_joint_px: float = Field(
        1.5,
        ge=0,
        description="after choosing a joint, fit the images with it moved on a 3x3 grid of this "
        "step (px) and move it to the quadratic's minimum (0 = off)",
    )
    joint_slack_px: float = Field(
        1.5,
        ge=0,
        description="an end part (no other joint) hinged on a part that is itself hinged "
        "re-fits its hinged frames with the joint free within this distance (px) of where the "
        "parent carries it: the parent's pose is a hinge's guess too (0 = off)",
    )
    untracked: list[str] = Field(
        default_factory=list,
        description="parts whose track.parts poses are no evidence (bare, thin limbs it loses "
        "onto look-alikes): only their outline's frame is kept; they are hinged on every other "
        "frame, pivot.detect's joints with them and their occlusion votes are dropped",
    )
    in_front: list[tuple[str, str]] = Field(
        default_factory=list,
        description="pairs [a, b] ordered by hand, a in front of b where they overlap, whatever "
        "track.parts' occlusion votes (a's pixels over b are matched, b's under a are hidden); "
        "written into the output's votes, so doll.build orders them the same way",
        json_schema_extra={"unit": "part names"},
    )


@dataclass
class Candidate:
    """A hinge of ``part`` on ``parent`` at ``joint`` (first-frame image px)."""

    part: str
    parent: str
    joint: np.ndarray
    source: str
    cost: np.ndarray | None = None  # (T, A) mean cost per frame and angle, NaN where unmeasured
    visible: np.ndarray | None = None  # (T, A) fraction of points visible
    seen_cost: np.ndarray | None = None  # (T, A) mean cost of the visible points
    angles: np.ndarray | None = None  # (T,) chosen world angle since frame 0 (rad)
    path_cost: np.ndarray | None = None  # (T,) cost at the chosen angle
    score: float = np.inf
    extra: dict = field(default_factory=dict)


@dataclass
class Refit:
    """What hinge_parts changes as it goes (the arrays are updated in place)."""

    T: int
    transforms: dict[str, np.ndarray]
    known: dict[str, np.ndarray]
    lost: dict[str, np.ndarray]
    confidence: dict[str, np.ndarray]
    hinged_frames: dict[str, np.ndarray]
    report: dict
    edges: list[dict]
    todo: set[str]
    done: set[str]
    limit: float  # grey levels: the visible cost a hinge (and a hinged frame) may have
    # parts whose track.parts poses are no evidence (riders; a chain's hidden link), so neither
    # are the occlusion votes track.parts cast at them: {part: why}
    untracked: dict[str, str] = field(default_factory=dict)
    chained: list[tuple[str, str]] = field(default_factory=list)  # (hidden link, child) per chain
