"""A tiny textured two-part clip with exact truth, for the plate/sprite/render tests.

A static "body" (root, depth 1) with an "arm" (depth 0, nearer) swinging on a pivot near the body's
top. Textures are analytic functions of local coordinates, so every frame is rendered independently
of nodes/background.py and nodes/render.py. The background never contains the sentinel magenta.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nodes.kinematics import Doll, Part, PoseTrajectory, world_transforms
from nodes.video import Video, VideoWriter

SENTINEL_BGR = (255, 0, 255)

BODY = np.array([[-40.0, -60.0], [40.0, -60.0], [40.0, 60.0], [-40.0, 60.0]])
ARM = np.array([[-9.0, -8.0], [9.0, -8.0], [9.0, 105.0], [-9.0, 105.0]])


def two_part_doll(fps: float = 25.0, centre=(160.0, 110.0)) -> Doll:
    return Doll(
        [
            Part("body", None, BODY, None, depth=1),
            Part("arm", "body", ARM, np.array([0.0, -40.0]), depth=0),
        ],
        fps=fps,
        meta={"root_centre": list(centre)},
    )


def swing_pose(
    doll: Doll, frames: int, amplitude: float = 0.7, period: float = 24.0
) -> PoseTrajectory:
    cx, cy = doll.meta["root_centre"]
    t = np.arange(frames)
    values = np.stack(
        [
            np.full(frames, cx),
            np.full(frames, cy),
            np.zeros(frames),
            amplitude * np.sin(2 * np.pi * t / period),
        ],
        1,
    )
    return PoseTrajectory(doll.pose_columns(), values, doll.fps)


def background(width: int, height: int, seed: int = 3) -> np.ndarray:
    """Smooth coloured noise plus a gradient; green channel kept >= 90 (never the sentinel)."""
    import cv2

    rng = np.random.default_rng(seed)
    small = rng.uniform(0, 1, (height // 16 + 2, width // 16 + 2, 3)).astype(np.float32)
    smooth = cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    fine = rng.uniform(-12, 12, (height, width, 3)).astype(np.float32)
    fine = cv2.GaussianBlur(fine, (0, 0), 1.0)
    x = np.linspace(0, 1, width, dtype=np.float32)[None, :, None]
    img = 110 + 70 * smooth + 30 * x + fine
    img[..., 1] = np.maximum(img[..., 1], 90)
    return np.clip(img, 0, 255).astype(np.uint8)


def body_texture(local: np.ndarray) -> np.ndarray:
    u, v = local[..., 0], local[..., 1]
    stripes = 0.5 + 0.5 * np.sin(u / 3.0) * np.cos(v / 5.0)
    return np.stack([200 - 80 * stripes, 120 + 60 * stripes, 60 + 40 * stripes], -1)


def arm_texture(local: np.ndarray, sentinel: bool) -> np.ndarray:
    if sentinel:
        return np.broadcast_to(np.array(SENTINEL_BGR, np.float64), local.shape[:-1] + (3,))
    u, v = local[..., 0], local[..., 1]
    checker = ((np.floor(u / 6) + np.floor(v / 6)) % 2).astype(np.float64)
    return np.stack([40 + 50 * checker, 90 + 90 * checker, 230 - 40 * checker], -1)


def render_truth_frame(
    doll: Doll, pose: PoseTrajectory, row: int, bg: np.ndarray, sentinel: bool = False
) -> np.ndarray:
    """Composite background, body, arm at pose row ``row`` with anti-aliased edges."""
    import cv2

    H, W = bg.shape[:2]
    out = bg.astype(np.float64)
    world = world_transforms(doll, pose.values[row : row + 1], pose.columns)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    pix = np.stack([xx, yy], -1)
    for part in sorted(doll.parts, key=lambda p: -p.depth):
        R, t = world[part.name][0][0], world[part.name][1][0]
        poly = part.polygon @ R.T + t
        mask = np.zeros((H, W), np.uint8)
        cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 255, cv2.LINE_AA, 4)
        a = mask.astype(np.float64)[..., None] / 255.0
        local = (pix - t) @ R
        tex = body_texture(local) if part.name == "body" else arm_texture(local, sentinel)
        out = out * (1 - a) + tex * a
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def make_clip(
    out_dir: Path,
    frames: int = 30,
    width: int = 320,
    height: int = 240,
    sentinel: bool = False,
    crf: int = 10,
) -> tuple[Video, Doll, PoseTrajectory, np.ndarray]:
    """Write the clip as MP4; returns (video, doll, pose, background)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    doll = two_part_doll(centre=(width / 2, height * 0.42))
    pose = swing_pose(doll, frames)
    bg = background(width, height)
    path = out_dir / ("sentinel.mp4" if sentinel else "clip.mp4")
    with VideoWriter(path, doll.fps, width, height, crf=crf) as writer:
        for r in range(frames):
            writer.write(render_truth_frame(doll, pose, r, bg, sentinel))
    video = Video(path=path, fps=doll.fps, width=width, height=height, frame_count=frames)
    return video, doll, pose, bg
