"""Parameters of track.parts (nodes/track.py): corners, Lucas-Kanade, RANSAC, the Kalman filter,
the fit's acceptance, depth votes, the silhouette and reference refreshes."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class TrackParams(BaseModel):
    """Parameters of track.parts."""

    max_corners: int = Field(
        120,
        ge=8,
        le=2000,
        description="Harris corners kept per part",
        json_schema_extra={"unit": "1"},
    )
    corner_quality: float = Field(
        0.005,
        ge=1e-4,
        le=0.5,
        description="Harris response threshold, as a fraction of the part's strongest corner",
        json_schema_extra={"unit": "1"},
    )
    min_corner_strength: float = Field(
        5e-4,
        ge=0.0,
        le=1.0,
        description="absolute floor on a corner's Shi-Tomasi strength (cv2.cornerMinEigenVal, 5x5 "
        "block, grey scaled to [0, 1]); sensor noise on a flat region stays below 2e-4",
        json_schema_extra={"unit": "1"},
    )
    corner_spacing: float = Field(
        4.0,
        ge=1,
        le=50,
        description="minimum distance between corners",
        json_schema_extra={"unit": "px"},
    )
    grid_spacing: int = Field(
        6,
        ge=0,
        le=100,
        description="spacing of the textured grid points added to the corners for the refinement "
        "against frame 0 (0: corners only)",
        json_schema_extra={"unit": "px"},
    )
    max_points: int = Field(
        160,
        ge=8,
        le=5000,
        description="points per part aligned against frame 0",
        json_schema_extra={"unit": "1"},
    )
    min_corners: int = Field(
        5,
        ge=3,
        le=500,
        description="a part needs this many corners or textured points on its first frame "
        "(else: no texture to track)",
        json_schema_extra={"unit": "1"},
    )
    window: int = Field(
        13,
        ge=5,
        le=61,
        description="Lucas-Kanade window side (odd)",
        json_schema_extra={"unit": "px"},
    )
    pyramid_levels: int = Field(
        3,
        ge=0,
        le=6,
        description="Lucas-Kanade pyramid levels above full size",
        json_schema_extra={"unit": "1"},
    )
    ransac_px: float = Field(
        1.5,
        ge=0.1,
        le=20,
        description="RANSAC inlier distance of the inter-frame similarity",
        json_schema_extra={"unit": "px"},
    )
    refine_px: float = Field(
        0.8,
        ge=0.05,
        le=10,
        description="RANSAC inlier distance of the refinement against frame 0",
        json_schema_extra={"unit": "px"},
    )
    refine_passes: int = Field(
        2,
        ge=0,
        le=5,
        description="warp-and-align passes against frame 0 per frame",
        json_schema_extra={"unit": "1"},
    )
    allow_scale: bool = Field(
        True,
        description="fit similarities (rotation, uniform scale, shift); false: rigid motions",
        json_schema_extra={"unit": "bool"},
    )
    margin: float = Field(
        24.0,
        ge=4,
        le=400,
        description="region-of-interest margin around a part",
        json_schema_extra={"unit": "px"},
    )
    min_inliers: int = Field(
        6,
        ge=3,
        le=500,
        description="fewer inliers than this: the part is lost",
        json_schema_extra={"unit": "1"},
    )
    min_inlier_fraction: float = Field(
        0.15,
        ge=0.0,
        le=1.0,
        description="inliers / usable corners below this: the part is lost",
        json_schema_extra={"unit": "1"},
    )
    min_visible: float = Field(
        0.25,
        ge=0.0,
        le=1.0,
        description="fraction of the part's corners inside the frame and unoccluded; below: lost",
        json_schema_extra={"unit": "1"},
    )
    min_spread: float = Field(
        0.2,
        ge=0.0,
        le=1.0,
        description="the inliers must spread (RMS about their centroid) over at least this "
        "fraction of the part's RMS radius, or the rotation is too poorly pinned: lost",
        json_schema_extra={"unit": "1"},
    )
    same_part_iou: float = Field(
        0.85,
        ge=0.3,
        le=1.0,
        description="two outlines overlapping more than this (IoU) are the same part: an error",
        json_schema_extra={"unit": "1"},
    )
    max_photometric: float = Field(
        3.0,
        ge=1.0,
        le=100.0,
        description="a fit whose mean grey error exceeds this many times the part's usual error "
        "(plus 4 grey levels) is not the part: lost",
        json_schema_extra={"unit": "1"},
    )
    search_px_per_frame: float = Field(
        8.0,
        ge=0,
        le=500,
        description="a lost part is searched within margin + this x frames lost of its prediction",
        json_schema_extra={"unit": "px/frame"},
    )
    track_correlation: float = Field(
        0.5,
        ge=-1.0,
        le=1.0,
        description="below this correlation of warped reference and pixels the part is lost",
        json_schema_extra={"unit": "1"},
    )
    recover_correlation: float = Field(
        0.7,
        ge=0.0,
        le=1.0,
        description="a lost part is found again only where its warped reference correlates "
        "this well "
        "(zero-mean normalised cross-correlation) with the pixels",
        json_schema_extra={"unit": "1"},
    )
    refresh_below: float = Field(
        0.45,
        ge=0.0,
        le=1.0,
        description="re-anchor a part's reference appearance when its inlier fraction falls below "
        "this x its first-frames value while it still clearly matches, on at least 2 x "
        "min_inliers inliers (0: never)",
        json_schema_extra={"unit": "1"},
    )
    jump_px: float = Field(
        4.0,
        gt=0,
        le=500,
        description="a result this far from the Kalman prediction is cross-checked against it",
        json_schema_extra={"unit": "px"},
    )
    kalman_jerk: float = Field(
        2.0,
        gt=0,
        le=1000,
        description="Kalman process noise: std of the jerk of the centroid",
        json_schema_extra={"unit": "px/frame^3"},
    )
    kalman_measurement: float = Field(
        0.3,
        gt=0,
        le=100,
        description="Kalman measurement noise of the centroid",
        json_schema_extra={"unit": "px"},
    )
    min_overlap: int = Field(
        40,
        ge=1,
        le=100000,
        description="overlap between two parts needed before their depth order is voted on",
        json_schema_extra={"unit": "px^2"},
    )
    silhouette: Literal["off", "fallback", "prefer"] = Field(
        "off",
        description="follow a part by its colour silhouette (its frame-0 hue-saturation "
        "back-projection, against the scene's colours, template-matched near the prediction: a "
        "translation, rotation and scale carried; lost when that fails too): 'fallback' where its "
        "appearance does not match, 'prefer' wherever the silhouette matches (a part whose "
        "texture is unreliable, such as a ball spinning on its string)",
    )
    silhouette_score: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="a silhouette match needs this fraction of the part's frame-0 back-projection "
        "score inside its outline",
        json_schema_extra={"unit": "1"},
    )
    silhouette_jump_px: float = Field(
        10.0,
        gt=0,
        le=500,
        description="a silhouette match this far from the Kalman prediction is not taken: lost",
        json_schema_extra={"unit": "px"},
    )
    threads: int = Field(
        1,
        ge=0,
        le=64,
        description="OpenCV threads while tracking (0: OpenCV's default); restored afterwards",
        json_schema_extra={"unit": "1"},
    )
