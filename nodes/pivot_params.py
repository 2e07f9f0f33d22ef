"""Parameters of pivot.detect (nodes/pivots.py)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class PivotParams(BaseModel):
    """Parameters of pivot.detect."""

    method: Literal["global", "svd"] = Field(
        "global",
        description="global: least-squares joint over all frames (better conditioned, default); "
        "svd: the paper's per-instant SVD over both roles (eq. 9-10)",
        json_schema_extra={"unit": ""},
    )
    dt: int = Field(
        3,
        ge=1,
        le=120,
        description="svd: frame interval of each instant's motion",
        json_schema_extra={"unit": "frames"},
    )
    min_rotation: float = Field(
        2.0,
        ge=0.01,
        le=90,
        description="rotation below which there is no pivot to see: per instant "
        "(svd, over dt frames) and over the whole clip (both methods)",
        json_schema_extra={"unit": "deg"},
    )
    tolerance_px: float = Field(
        5.0,
        ge=0.1,
        le=200,
        description="roles must agree, and the joint must hold the parts "
        "together (median separation), within this",
        json_schema_extra={"unit": "px"},
    )
    margin_px: float = Field(
        8.0,
        ge=0,
        le=200,
        description="parts' polygons are grown by this for the inside test (a frontal shoulder "
        "lies up to 4.2 px outside the torso's outline, a fitted outline adds 1-2)",
        json_schema_extra={"unit": "px"},
    )
    min_inside: float = Field(
        0.9,
        ge=0,
        le=1,
        description="fraction of frames the joint must lie inside both grown polygons",
        json_schema_extra={"unit": "1"},
    )
    world: bool = Field(
        True,
        description="also test each part against the world (a pivot fixed in the image)",
        json_schema_extra={"unit": ""},
    )
    circle_tolerance: float = Field(
        0.03,
        ge=0.001,
        le=0.5,
        description="world pivots: the part's centroid keeps its distance to "
        "the pivot within this fraction (std / mean)",
        json_schema_extra={"unit": "1"},
    )
    arc: bool = Field(
        True,
        description="world pivots: also fit a circle to the part's centroid path, and use its "
        "centre when the part's own rotation is not the swing (a spinning or smooth bob)",
        json_schema_extra={"unit": ""},
    )
    min_arc: float = Field(
        5.0,
        ge=0.1,
        le=360,
        description="world pivots from the arc: the centroid must sweep at least this angle "
        "about the circle's centre (a shorter arc does not determine the centre)",
        json_schema_extra={"unit": "deg"},
    )
    arc_agreement: float = Field(
        0.2,
        ge=0,
        le=10,
        description="the part's rotation agrees with the arc's angle when their RMS difference "
        "is at most this fraction of the swept arc; otherwise the arc's centre is preferred",
        json_schema_extra={"unit": "1"},
    )
    min_frames: int = Field(
        5,
        ge=2,
        le=10000,
        description="fewest frames (svd: instants) a pair needs for a pivot",
        json_schema_extra={"unit": "frames"},
    )
    ride_px: float = Field(
        2.0,
        ge=0,
        le=50,
        description="a part lying mostly inside another's outline whose polygon stays within "
        "this of where that part carries it (80% of shared frames) moves as that part: its "
        "joints with third parts are that part's and are not claimed (0 = off)",
        json_schema_extra={"unit": "px"},
    )
