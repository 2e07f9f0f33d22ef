"""Parameters of synth.figure (nodes/synth.py)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from engine.registry import InputFile

FIGURES = ("metronome", "pendulum", "contraption", "lamp", "walker", "stairs", "bvh")


class SynthParams(BaseModel):
    """Parameters of ``synth.figure``."""

    figure: Literal["metronome", "pendulum", "contraption", "lamp", "walker", "stairs", "bvh"] = (
        Field(
            "metronome",
            description="which articulated figure to render",
            json_schema_extra={"unit": ""},
        )
    )
    width: int = Field(
        640, ge=64, le=3840, description="frame width", json_schema_extra={"unit": "px"}
    )
    height: int = Field(
        480, ge=48, le=2160, description="frame height", json_schema_extra={"unit": "px"}
    )
    fps: float = Field(
        30.0, gt=0, le=240, description="frame rate", json_schema_extra={"unit": "1/s"}
    )
    frames: int = Field(
        90,
        ge=1,
        le=20000,
        description="number of frames in the clip",
        json_schema_extra={"unit": "frames"},
    )
    start: int = Field(
        0,
        ge=0,
        le=1_000_000,
        description="first motion frame of the clip "
        "(the clip covers motion frames start .. start+frames-1)",
        json_schema_extra={"unit": "frames"},
    )
    seed: int = Field(
        0,
        ge=0,
        le=2**31 - 1,
        description="seed of textures, outlines and noise",
        json_schema_extra={"unit": ""},
    )
    amplitude: float = Field(
        1.0,
        ge=0.0,
        le=2.0,
        description="motion amplitude, x the figure's default",
        json_schema_extra={"unit": "1"},
    )
    speed: float = Field(
        1.0,
        gt=0.0,
        le=5.0,
        description="motion speed, x the figure's default",
        json_schema_extra={"unit": "1"},
    )
    texture: Literal["rich", "sparse", "flat"] = Field(
        "rich",
        description="part texture: rich (blotches, checks, noise), sparse (few features), "
        "flat (one colour, mild shading)",
        json_schema_extra={"unit": ""},
    )
    noise_sigma: float = Field(
        2.0,
        ge=0.0,
        le=50.0,
        description="Gaussian sensor noise",
        json_schema_extra={"unit": "grey levels"},
    )
    blur: float = Field(
        0.6,
        ge=0.0,
        le=10.0,
        description="Gaussian optical blur sigma (0 = none)",
        json_schema_extra={"unit": "px"},
    )
    flicker: float = Field(
        0.0,
        ge=0.0,
        le=0.5,
        description="lighting flicker: relative brightness amplitude",
        json_schema_extra={"unit": "1"},
    )
    compression: Literal["none", "h264"] = Field(
        "h264",
        description="h264: write an H.264 MP4 through a real codec; "
        "none: lossless FFV1 Matroska (clip.mkv)",
        json_schema_extra={"unit": ""},
    )
    crf: int = Field(
        18,
        ge=0,
        le=51,
        description="H.264 constant rate factor (lower is better)",
        json_schema_extra={"unit": ""},
    )
    bvh_path: InputFile | None = Field(
        None,
        description="BVH file driving figure 'bvh' "
        "(e.g. ../shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh)",
        json_schema_extra={"unit": ""},
    )
    bvh_plane: str = Field(
        "auto",
        description="projection plane for figure 'bvh': "
        "auto | travel | frontal | xy | zy (see nodes/bvh.py)",
        json_schema_extra={"unit": ""},
    )
    bvh_follow: bool = Field(
        True,
        description="figure 'bvh': camera pans with the root's mean velocity "
        "so the walker stays in frame",
        json_schema_extra={"unit": ""},
    )
    bvh_height: float = Field(
        0.62,
        ge=0.1,
        le=1.0,
        description="figure 'bvh': figure height / frame height",
        json_schema_extra={"unit": "1"},
    )
    outline_frames: dict[str, int] = Field(
        default_factory=dict,
        description="part -> frame its rough outline is drawn on (a part hidden on the first "
        "frame outlined where it shows); other parts on frame 0",
        json_schema_extra={"unit": "frame"},
    )
