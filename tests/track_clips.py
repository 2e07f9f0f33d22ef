"""Small textured-rigid-polygon clips with exact per-frame transforms, for the tracker's tests.

Each part is a polygon with its own texture, moved by a known similarity per frame (frame-0 image
coordinates -> frame t), composited back to front over a textured background, with Gaussian noise,
written through H.264 (nodes.video.VideoWriter). Independent of nodes/synth.py on purpose: the
tracker is tested on motion it cannot have been tuned to by the figure generator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from nodes.rigid import apply
from nodes.types import Contours
from nodes.video import Video, VideoWriter


@dataclass
class ClipPart:
    name: str
    polygon: np.ndarray  # (K, 2) frame-0 image coordinates
    motion: Callable[[int], np.ndarray]  # frame -> 2x3 transform (frame-0 coords -> frame t)
    depth: int = 0  # 0 = nearest
    texture: str = "rich"  # rich | flat


def texture(rng: np.random.Generator, w: int, h: int, kind: str = "rich") -> np.ndarray:
    """BGR uint8 texture: multi-scale coloured noise (rich) or a flat colour (flat)."""
    base = rng.uniform(40, 215, 3)
    if kind == "flat":
        return np.broadcast_to(base, (h, w, 3)).astype(np.uint8).copy()
    img = np.zeros((h, w, 3), np.float32)
    for scale, amp in ((3, 35.0), (9, 45.0), (25, 40.0)):
        small = rng.normal(0, 1, (h // scale + 2, w // scale + 2, 3)).astype(np.float32)
        img += (
            amp * cv2.resize(small, (w + scale, h + scale), interpolation=cv2.INTER_CUBIC)[:h, :w]
        )
    return np.clip(img + base, 0, 255).astype(np.uint8)


def polygon_mask(poly: np.ndarray, w: int, h: int, supersample: int = 4) -> np.ndarray:
    """Anti-aliased coverage in [0, 1] of a polygon, float32 (h, w)."""
    big = np.zeros((h * supersample, w * supersample), np.uint8)
    pts = np.round((poly + 0.5) * supersample - 0.5).astype(np.int32)
    cv2.fillPoly(big, [pts], 255)
    return cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


def render_clip(
    path: Path,
    parts: list[ClipPart],
    frames: int,
    size: tuple[int, int] = (320, 240),
    noise_sigma: float = 3.0,
    fps: float = 30.0,
    seed: int = 0,
    crf: int = 18,
) -> tuple[Video, Contours, dict[str, np.ndarray]]:
    """Write the clip; return (Video, true frame-0 Contours, true transforms name -> (T, 2, 3))."""
    w, h = size
    rng = np.random.default_rng(seed)
    background = texture(rng, w, h).astype(np.float32)
    tex = {p.name: texture(rng, w, h, p.texture).astype(np.float32) for p in parts}
    masks = {p.name: polygon_mask(p.polygon, w, h) for p in parts}
    truth = {p.name: np.stack([p.motion(t) for t in range(frames)]) for p in parts}
    order = sorted(parts, key=lambda p: -p.depth)  # far first
    with VideoWriter(path, fps, w, h, crf=crf) as writer:
        for t in range(frames):
            img = background.copy()
            for p in order:
                A = truth[p.name][t]
                layer = cv2.warpAffine(
                    tex[p.name], A, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
                )
                alpha = cv2.warpAffine(masks[p.name], A, (w, h), flags=cv2.INTER_LINEAR)[..., None]
                img = img * (1 - alpha) + layer * alpha
            img += rng.normal(0, noise_sigma, img.shape).astype(np.float32)
            writer.write(np.clip(img, 0, 255).astype(np.uint8))
    video = Video(path=Path(path), fps=fps, width=w, height=h, frame_count=frames, owned=True)
    contours = Contours(parts={p.name: p.polygon.copy() for p in parts}, frame=0, size=(w, h))
    return video, contours, truth


def rotation_about(centre: np.ndarray, theta: float, shift=(0.0, 0.0)) -> np.ndarray:
    """2x3 rotation by theta (rad) about ``centre``, then a shift (px)."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, -s], [s, c]])
    A = np.empty((2, 3))
    A[:, :2] = R
    A[:, 2] = np.asarray(centre) - R @ np.asarray(centre) + np.asarray(shift)
    return A


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def metronome_parts(
    w: int = 320, h: int = 240, amplitude_deg: float = 28.0, period: float = 40.0
) -> list[ClipPart]:
    """A fixed trapezoid base and, in front, a beater swinging about a pivot near its bottom."""
    sx, sy = w / 320, h / 240
    base = np.array([[120, 60], [200, 60], [230, 225], [90, 225]], float) * [sx, sy]
    pivot = np.array([160 * sx, 190 * sy])
    beater = rect(153, 40, 167, 200) * [sx, sy]

    def swing(t: int) -> np.ndarray:
        phase = 2 * np.pi * t / period
        # a sharpened sine: quick sweeps, turn-arounds with high acceleration
        theta = np.deg2rad(amplitude_deg) * np.tanh(2.0 * np.sin(phase)) / np.tanh(2.0)
        return rotation_about(pivot, theta)

    return [
        ClipPart("base", base, lambda t: rotation_about(pivot, 0.0), depth=1),
        ClipPart("beater", beater, swing, depth=0),
    ]


def transformed_polygons(polygon: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """(T, K, 2) polygon under each frame's transform."""
    return np.stack([apply(A, polygon) for A in transforms])
