"""Parameters of render.video (nodes/render.py)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from nodes.file_kinds import Mp4File, PngFile


class RenderParams(BaseModel):
    path: Mp4File | None = Field(
        None,
        description="where to write the rendered MP4 (H.264, yuv420p); none: cache only",
        json_schema_extra={"unit": "path"},
    )
    side_by_side: Mp4File | None = Field(
        None,
        description="also write original | rendered side by side to this MP4",
        json_schema_extra={"unit": "path"},
    )
    contact_sheet: PngFile | None = Field(
        None,
        description="also write a PNG grid of evenly spaced rendered frames",
        json_schema_extra={"unit": "path"},
    )
    contact_frames: int = Field(
        12,
        ge=1,
        le=64,
        description="frames on the contact sheet",
        json_schema_extra={"unit": "frames"},
    )
    crf: int = Field(
        18,
        ge=0,
        le=51,
        description="H.264 quality (constant rate factor; lower is better)",
        json_schema_extra={"unit": "1"},
    )
    still_tolerance_px: float = Field(
        0.25,
        ge=0,
        le=5,
        description="a part that moves less than this from its source pose keeps its own pixels",
        json_schema_extra={"unit": "px"},
    )
    erase_margin_px: float = Field(
        3.0,
        ge=0,
        le=30,
        description="a moved part's old outline is dilated by this before the plate replaces it",
        json_schema_extra={"unit": "px"},
    )
    feather_px: float = Field(
        1.0,
        ge=0,
        le=10,
        description="softness of the seam between plate and source pixels",
        json_schema_extra={"unit": "px"},
    )
    live_texture: bool = Field(
        True,
        description="a moved part keeps the source frame's own pixels where the source shows it "
        "(same lighting, blur and grain as the footage); the sprite fills only what is hidden",
        json_schema_extra={"unit": ""},
    )
    full_redraw: bool = Field(
        False,
        description="draw every part from its sprite on every frame, even where the pose "
        "is unchanged (to check sprites; slower)",
        json_schema_extra={"unit": ""},
    )
