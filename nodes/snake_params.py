"""Parameters of snake.fit (nodes/snake.py)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class SnakeParams(BaseModel):
    """Parameters of snake.fit."""

    method: Literal["snake", "balloon", "grabcut"] = Field(
        "snake",
        description="snake: joint outline-offset snake over all parts (completes hidden "
        "boundaries); balloon: balloon snake per part; grabcut: colour-model graph cut",
        json_schema_extra={"unit": ""},
    )
    loose_min: float = Field(
        6.0,
        ge=0.0,
        le=100.0,
        description="snake: the least distance of a rough outline outside its part",
        json_schema_extra={"unit": "px"},
    )
    loose_max: float = Field(
        15.0,
        ge=0.5,
        le=200.0,
        description="snake: the largest distance of a rough outline outside its part",
        json_schema_extra={"unit": "px"},
    )
    window: int = Field(
        15,
        ge=1,
        le=200,
        description="snake: half-width of the running median of the looseness along "
        "the outline (outline points, 1 px apart)",
        json_schema_extra={"unit": "px"},
    )
    colour: bool = Field(
        True,
        description="snake: a boundary is an edge into the part's own colours; balloon: the "
        "balloon runs over colours seen along the outline and stalls on the part's own "
        "(off: edges only)",
        json_schema_extra={"unit": ""},
    )
    alpha: float = Field(
        0.05,
        ge=0.0,
        le=10.0,
        description="elasticity (resists stretching)",
        json_schema_extra={"unit": "1/px"},
    )
    beta: float = Field(
        0.02,
        ge=0.0,
        le=10.0,
        description="rigidity (resists bending)",
        json_schema_extra={"unit": "1/px^3"},
    )
    gamma: float = Field(
        1.0,
        gt=0.0,
        le=100.0,
        description="viscosity: 1 / time step",
        json_schema_extra={"unit": "1"},
    )
    sigma: float = Field(
        1.5,
        ge=0.0,
        le=10.0,
        description="balloon: Gaussian smoothing before the gradient",
        json_schema_extra={"unit": "px"},
    )
    profile_sigma: float = Field(
        1.0,
        ge=0.0,
        le=10.0,
        description="snake: Gaussian smoothing before the gradient sampled along the "
        "outline's normals (1.5: rich-texture thin parts lose 0.02-0.05 IoU)",
        json_schema_extra={"unit": "px"},
    )
    balloon: float = Field(
        0.5,
        ge=0.0,
        le=5.0,
        description="inward balloon speed away from edges (px per iteration x gamma)",
        json_schema_extra={"unit": "px"},
    )
    edge_weight: float = Field(
        2.0,
        ge=0.0,
        le=50.0,
        description="pull of the normalised edge map towards its ridges",
        json_schema_extra={"unit": "px"},
    )
    edge_threshold: float = Field(
        12.0,
        gt=0.0,
        le=255.0,
        description="balloon: edge strength at which the balloon is halved (stalls on "
        "stronger edges); snake: a third of it is the least edge of a boundary",
        json_schema_extra={"unit": "grey levels/px"},
    )
    iterations: int = Field(
        600, ge=1, le=20000, description="maximum snake iterations", json_schema_extra={"unit": "1"}
    )
    spacing: float = Field(
        1.5, ge=0.25, le=20.0, description="snake point spacing", json_schema_extra={"unit": "px"}
    )
    tolerance: float = Field(
        0.02,
        ge=0.0,
        le=5.0,
        description="converged when no point moves more than this per iteration",
        json_schema_extra={"unit": "px"},
    )
    snap: float = Field(
        2.0,
        ge=0.0,
        le=10.0,
        description="after the snake stops, move points to the edge ridge within "
        "this distance along the normal (0 = off)",
        json_schema_extra={"unit": "px"},
    )
    simplify: float | None = Field(
        None,
        ge=0.0,
        le=20.0,
        description="approxPolyDP tolerance of the output; None: 0.1 for the snake (its points "
        "are 1 px apart; 0.3 px already costs thin parts 0.01 IoU), 1.0 for balloon and grabcut",
        json_schema_extra={"unit": "px"},
    )
    hidden_length: float | None = Field(
        10.0,
        gt=0.0,
        le=1000.0,
        description="snake: a stretch without a boundary measurement (hidden, or no edge in "
        "range) is bridged from its ends, relaxing over this length towards the median "
        "looseness seen on all outlines (None: linear)",
        json_schema_extra={"unit": "px"},
    )
    min_area_fraction: float = Field(
        0.04,
        ge=0.0,
        le=1.0,
        description="a fit smaller than this fraction of its outline's area has collapsed (error)",
        json_schema_extra={"unit": "1"},
    )
    grabcut_iterations: int = Field(
        5, ge=1, le=50, description="cv2.grabCut iterations", json_schema_extra={"unit": "1"}
    )
    grabcut_band: float = Field(
        16.0,
        ge=0.0,
        le=200.0,
        description="grabcut: width of the outline's inner band marked "
        "probable background (the rest inside is probable foreground)",
        json_schema_extra={"unit": "px"},
    )
