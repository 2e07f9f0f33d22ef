"""track.parts: per-part rigid tracking over a clip, drift-free against each part's first frame.

Per part and frame (ALGORITHMS.md "track.parts"; docs/tracking.md):
1. a Kalman filter (state: position, velocity, acceleration of the part's centroid, angle and log
   scale; paper eq. 2) predicts the part's similarity transform;
2. Harris corners inside the part's previous polygon (minus what nearer parts cover) are followed into
   this frame with pyramidal Lucas-Kanade, seeded by the prediction; a RANSAC similarity of those
   matches is the inter-frame estimate;
3. refinement against the reference: the part's frame-0 appearance is warped by the estimate into the
   current frame, its frame-0 Harris corners are aligned to the current frame by LK, and a RANSAC
   similarity frame-0 -> frame t is refit (twice). Errors do not accumulate: frame 600 is measured
   against frame 0 exactly as frame 10 is.
Depth: where two tracked polygons overlap, the current pixels are compared with both parts' warped
reference appearance; the one that matches is in front (votes in ``PartTracks.occlusion``); the
current majority decides what each part masks out.

Coordinates: image pixels (x right, y down); transforms are 2x3 similarities mapping frame-0 image
coordinates to frame t. Frames are streamed; only frame 0 (the reference) and the previous frame are
kept, as grey images.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.rigid import (
    apply,
    compose,
    invert,
    ransac_similarity,
    similarity_from_params,
    similarity_params,
)
from nodes.types import Contours, PartTracks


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
    corner_spacing: float = Field(
        4.0,
        ge=1,
        le=50,
        description="minimum distance between corners",
        json_schema_extra={"unit": "px"},
    )
    min_corners: int = Field(
        8,
        ge=3,
        le=500,
        description="a part needs at least this many corners on frame 0 (else: no texture to track)",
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
        description="fit similarities (rotation, uniform scale, translation); false fits rigid motions",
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
        0.25,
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
    same_part_iou: float = Field(
        0.85,
        ge=0.3,
        le=1.0,
        description="two outlines overlapping more than this (IoU) are the same part: an error",
        json_schema_extra={"unit": "1"},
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
    threads: int = Field(
        2,
        ge=0,
        le=64,
        description="OpenCV threads (0: OpenCV's default)",
        json_schema_extra={"unit": "1"},
    )


# --- small geometry helpers -------------------------------------------------------------------
def polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def bbox(points: np.ndarray, margin: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer box (x0, y0, x1, y1), exclusive end, around points grown by margin, clipped to size."""
    w, h = size
    x0 = int(np.clip(np.floor(points[:, 0].min() - margin), 0, w))
    y0 = int(np.clip(np.floor(points[:, 1].min() - margin), 0, h))
    x1 = int(np.clip(np.ceil(points[:, 0].max() + margin) + 1, 0, w))
    y1 = int(np.clip(np.ceil(points[:, 1].max() + margin) + 1, 0, h))
    return x0, y0, x1, y1


def raster(polys: list[np.ndarray], box: tuple[int, int, int, int]) -> np.ndarray:
    """uint8 mask (255 inside any of the polygons) over the box."""
    import cv2

    x0, y0, x1, y1 = box
    mask = np.zeros((max(y1 - y0, 1), max(x1 - x0, 1)), np.uint8)
    shift = 4
    pts = [np.round((p - [x0, y0]) * (1 << shift)).astype(np.int32) for p in polys]
    if pts:
        cv2.fillPoly(mask, pts, 255, lineType=cv2.LINE_8, shift=shift)
    return mask


def polygon_iou(a: np.ndarray, b: np.ndarray, size: tuple[int, int]) -> float:
    box = bbox(np.vstack([a, b]), 1, (10**6, 10**6))
    ma, mb = raster([a], box) > 0, raster([b], box) > 0
    union = np.count_nonzero(ma | mb)
    return np.count_nonzero(ma & mb) / union if union else 0.0


def inside(points: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """(N,) bool: points (image coords) falling on nonzero pixels of a mask over ``box``."""
    x0, y0, x1, y1 = box
    ix = np.floor(points[:, 0] + 0.5).astype(int) - x0
    iy = np.floor(points[:, 1] + 0.5).astype(int) - y0
    ok = (ix >= 0) & (iy >= 0) & (ix < mask.shape[1]) & (iy < mask.shape[0])
    out = np.zeros(len(points), bool)
    out[ok] = mask[iy[ok], ix[ok]] > 0
    return out


# --- Kalman filter: constant acceleration per pose parameter (paper eq. 2) ----------------------
@dataclass
class PoseKalman:
    """Independent constant-acceleration filters on (x, y, theta, log_scale) of a part, 1 frame steps.

    Units: px, rad, log scale; per frame. ``scale`` converts the px noises to each parameter.
    """

    jerk: np.ndarray  # (4,) process std per parameter
    measurement: np.ndarray  # (4,) measurement std per parameter
    x: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    P: np.ndarray = field(default_factory=lambda: np.tile(np.eye(3) * 1e3, (4, 1, 1)))

    F = np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    Q1 = np.array([[1 / 20, 1 / 8, 1 / 6], [1 / 8, 1 / 3, 1 / 2], [1 / 6, 1 / 2, 1.0]])

    def reset(self, z: np.ndarray) -> None:
        self.x = np.zeros((4, 3))
        self.x[:, 0] = z
        self.P = np.zeros((4, 3, 3))
        self.P[:, 0, 0] = self.measurement**2
        self.P[:, 1, 1] = (10 * self.jerk) ** 2
        self.P[:, 2, 2] = (10 * self.jerk) ** 2

    def predict(self) -> np.ndarray:
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T + self.Q1[None] * (self.jerk**2)[:, None, None]
        return self.x[:, 0].copy()

    def update(self, z: np.ndarray) -> None:
        S = self.P[:, 0, 0] + self.measurement**2  # (4,)
        K = self.P[:, :, 0] / S[:, None]  # (4, 3)
        innovation = z - self.x[:, 0]
        self.x = self.x + K * innovation[:, None]
        self.P = self.P - K[:, :, None] * self.P[:, None, 0, :]


# --- per-part state -------------------------------------------------------------------------------
@dataclass
class PartState:
    name: str
    polygon: np.ndarray  # frame-0 polygon
    centre: np.ndarray  # frame-0 centroid
    ref_points: np.ndarray  # (N, 2) frame-0 Harris corners inside the polygon
    kalman: PoseKalman
    A: np.ndarray  # current transform frame 0 -> frame t
    last_good: np.ndarray
    lost: bool = False
    lost_since: int = -1
    prev_points: np.ndarray | None = None  # Harris corners of the previous frame (image coords)
    noise: float = 4.0  # typical |current - warped reference| over the part (grey levels)
    events: list[str] = field(default_factory=list)


def harris_corners(
    gray: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int], params: TrackParams
) -> np.ndarray:
    """Harris corners (image coords, (N, 2) float32) of ``gray`` inside ``mask`` over ``box``."""
    import cv2

    x0, y0, x1, y1 = box
    pts = cv2.goodFeaturesToTrack(
        gray[y0:y1, x0:x1],
        maxCorners=params.max_corners,
        qualityLevel=params.corner_quality,
        minDistance=params.corner_spacing,
        mask=mask,
        blockSize=5,
        useHarrisDetector=True,
        k=0.04,
    )
    if pts is None:
        return np.zeros((0, 2), np.float32)
    return pts.reshape(-1, 2) + np.array([x0, y0], np.float32)


def lucas_kanade(
    img0: np.ndarray,
    img1: np.ndarray,
    p0: np.ndarray,
    p1_guess: np.ndarray,
    params: TrackParams,
    levels: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Pyramidal LK from img0 at p0 to img1, seeded at p1_guess (all in the images' coords)."""
    import cv2

    if len(p0) == 0:
        return p1_guess.astype(np.float32), np.zeros(0, bool)
    p1, status, _err = cv2.calcOpticalFlowPyrLK(
        img0,
        img1,
        p0.astype(np.float32).reshape(-1, 1, 2),
        p1_guess.astype(np.float32).reshape(-1, 1, 2).copy(),
        winSize=(params.window, params.window),
        maxLevel=levels,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    return p1.reshape(-1, 2), status.reshape(-1).astype(bool)


class Tracker:
    """Tracks every part frame by frame. Feed frames in order with :meth:`step`."""

    def __init__(
        self, polygons: dict[str, np.ndarray], first: np.ndarray, params: TrackParams
    ) -> None:
        import cv2

        self.params = params
        self.names = list(polygons)
        self.size = (first.shape[1], first.shape[0])
        self.ref_gray = cv2.cvtColor(first, cv2.COLOR_BGR2GRAY)
        self.prev_gray = self.ref_gray
        n = len(self.names)
        self.votes = np.zeros((n, n), np.int64)
        self.frame = 0
        self._check_outlines(polygons)
        self.exclusive = self._exclusive_masks(polygons)
        self.parts: dict[str, PartState] = {}
        for name in self.names:
            poly = np.asarray(polygons[name], np.float64).reshape(-1, 2)
            box = bbox(poly, 0, self.size)
            mask = raster([poly], box)
            pts = harris_corners(self.ref_gray, mask, box, params)
            if len(pts) < params.min_corners:
                raise NodeError(
                    f"part {name!r}, frame 0: only {len(pts)} corners inside the outline (need at least "
                    f"{params.min_corners}); the outline covers no texture to track (a flat or blank region?)"
                    " - check the outline, or lower min_corners / corner_quality"
                )
            centre = poly.mean(0)
            diag = float(np.hypot(*(poly.max(0) - poly.min(0)))) / 2 or 1.0
            jerk = np.array([params.kalman_jerk] * 2 + [params.kalman_jerk / diag] * 2)
            meas = np.array(
                [params.kalman_measurement] * 2 + [params.kalman_measurement / diag] * 2
            )
            kalman = PoseKalman(jerk, meas)
            kalman.reset(np.array([centre[0], centre[1], 0.0, 0.0]))
            A0 = np.array([[1.0, 0, 0], [0, 1.0, 0]])
            self.parts[name] = PartState(
                name, poly, centre, pts.astype(np.float64), kalman, A0, A0.copy()
            )
            self.parts[name].prev_points = pts
        self.transforms = {k: [np.array([[1.0, 0, 0], [0, 1.0, 0]])] for k in self.names}
        self.inliers = {k: [len(self.parts[k].ref_points)] for k in self.names}
        self.confidence = {k: [1.0] for k in self.names}
        self.lost = {k: [False] for k in self.names}

    # --- frame 0 checks and masks ----------------------------------------------------------------
    def _check_outlines(self, polygons: dict[str, np.ndarray]) -> None:
        w, h = self.size
        for name, poly in polygons.items():
            poly = np.asarray(poly, float).reshape(-1, 2)
            if len(poly) < 3 or polygon_area(poly) < 16:
                raise NodeError(
                    f"part {name!r}, frame 0: the outline has no area ({len(poly)} points)"
                )
            inside_frame = (poly[:, 0] >= -0.5) & (poly[:, 0] <= w - 0.5) & (poly[:, 1] >= -0.5)
            inside_frame &= poly[:, 1] <= h - 0.5
            if not inside_frame.any():
                raise NodeError(
                    f"part {name!r}, frame 0: the outline lies outside the {w}x{h} frame"
                )
        for i, a in enumerate(self.names):
            for b in self.names[i + 1 :]:
                iou = polygon_iou(
                    np.asarray(polygons[a], float), np.asarray(polygons[b], float), self.size
                )
                if iou > self.params.same_part_iou:
                    raise NodeError(
                        f"parts {a!r} and {b!r}, frame 0: the two outlines are the same part (overlap IoU "
                        f"{iou:.2f} > same_part_iou {self.params.same_part_iou}); remove one of them"
                    )

    def _exclusive_masks(self, polygons: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Frame-0 mask per part of the pixels no other outline covers (certainly its own), full frame."""
        import cv2

        w, h = self.size
        full = (0, 0, w, h)
        out = {}
        for name in self.names:
            own = raster([np.asarray(polygons[name], float)], full)
            others = [np.asarray(polygons[o], float) for o in self.names if o != name]
            if others:
                own[raster(others, full) > 0] = 0
            out[name] = cv2.erode(own, np.ones((3, 3), np.uint8))
        return out

    # --- depth belief ------------------------------------------------------------------------------
    def in_front(self, a: str, b: str) -> bool:
        i, j = self.names.index(a), self.names.index(b)
        return self.votes[i, j] > self.votes[j, i]

    def order(self) -> list[str]:
        """Parts nearest first by the current majority of votes."""
        wins = (self.votes > self.votes.T).sum(1)
        return [self.names[i] for i in sorted(range(len(self.names)), key=lambda i: (-wins[i], i))]

    # --- per frame ---------------------------------------------------------------------------------
    def step(self, frame: np.ndarray) -> None:
        import cv2

        self.frame += 1
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        current: dict[str, np.ndarray] = {}  # polygons of parts done this frame (nearer first)
        for name in self.order():
            state = self.parts[name]
            nearer = [
                current[o] for o in current if self.in_front(o, name) and not self.parts[o].lost
            ]
            found, A, n_inl, conf = self._track_part(state, gray, nearer)
            if found:
                if state.lost:
                    state.events.append(
                        f"part {name!r}: lost at frame {state.lost_since}, recovered at frame {self.frame}"
                    )
                    state.kalman.reset(similarity_params(A, state.centre))
                    state.lost = False
                else:
                    z = similarity_params(A, state.centre)
                    pred = state.kalman.x[:, 0]
                    z[2] = pred[2] + (z[2] - pred[2] + np.pi) % (2 * np.pi) - np.pi
                    state.kalman.update(z)
                state.A = A
                state.last_good = A
            else:
                if not state.lost:
                    state.lost = True
                    state.lost_since = self.frame
                A = state.last_good  # hold the last good pose: never a silent jump
            current[name] = apply(state.A, state.polygon)
            self.transforms[name].append(A.copy())
            self.inliers[name].append(int(n_inl))
            self.confidence[name].append(float(conf) if found else 0.0)
            self.lost[name].append(not found)
            # corners for the next frame's inter-frame step, masked by nearer parts
            if found:
                state.prev_points = self._corners_now(gray, current[name], nearer)
            else:
                state.prev_points = None
        self._vote_depth(gray, current)
        self.prev_gray = gray

    def _corners_now(
        self, gray: np.ndarray, poly: np.ndarray, nearer: list[np.ndarray]
    ) -> np.ndarray:
        box = bbox(poly, 0, self.size)
        mask = raster([poly], box)
        if nearer:
            mask[raster(nearer, box) > 0] = 0
        return harris_corners(gray, mask, box, self.params)

    def _track_part(
        self, state: PartState, gray: np.ndarray, nearer: list[np.ndarray]
    ) -> tuple[bool, np.ndarray, int, float]:
        p = self.params
        pred_params = state.kalman.predict()
        if state.lost:
            candidates = [state.last_good] + self._search(state, gray)
        else:
            A_pred = similarity_from_params(pred_params, state.centre)
            A_ff = self._interframe(state, gray, A_pred)
            candidates = [A_ff if A_ff is not None else A_pred]
        best = (False, state.A, 0, 0.0)
        for A in candidates:
            result = self._refine(state, gray, A, nearer)
            if result is None:
                continue
            A_ref, n_inl, n_used, resid, noise, visible = result
            frac = n_inl / max(n_used, 1)
            found = (
                n_inl >= p.min_inliers
                and frac >= p.min_inlier_fraction
                and visible >= p.min_visible
            )
            conf = float(
                np.clip(frac * min(1.0, visible / 0.5) * np.exp(-((resid / 1.0) ** 2)), 0, 1)
            )
            if found and (not best[0] or conf > best[3]):
                state.noise = 0.9 * state.noise + 0.1 * noise if noise > 0 else state.noise
                best = (True, A_ref, n_inl, conf)
            elif not best[0] and n_inl > best[2]:
                best = (False, state.A, n_inl, conf)
        return best

    def _interframe(
        self, state: PartState, gray: np.ndarray, A_pred: np.ndarray
    ) -> np.ndarray | None:
        """Previous frame -> this frame similarity from Harris corners + LK + RANSAC, composed onto A."""
        pts = state.prev_points
        if pts is None or len(pts) < 3:
            return None
        motion_pred = compose(A_pred, invert(state.A))
        guess = apply(motion_pred, pts)
        box = bbox(np.vstack([pts, guess]), self.params.margin + self.params.window, self.size)
        x0, y0, x1, y1 = box
        off = np.array([x0, y0], np.float64)
        p1, ok = lucas_kanade(
            self.prev_gray[y0:y1, x0:x1],
            gray[y0:y1, x0:x1],
            pts - off,
            guess - off,
            self.params,
            self.params.pyramid_levels,
        )
        if ok.sum() < 3:
            return None
        M, inl = ransac_similarity(
            pts[ok], p1[ok] + off, self.params.ransac_px, self.params.allow_scale
        )
        if M is None or inl.sum() < 3:
            return None
        return compose(M, state.A)

    def _refine(
        self, state: PartState, gray: np.ndarray, A: np.ndarray, nearer: list[np.ndarray]
    ) -> tuple[np.ndarray, int, int, float, float, float] | None:
        """Align the part's frame-0 appearance, warped by A, to this frame; refit frame 0 -> t."""
        import cv2

        p = self.params
        w, h = self.size
        ref_pts = state.ref_points
        n_total = len(ref_pts)
        # the part's own reference pixels: outline minus what parts believed in front covered on frame 0
        front0 = [
            self.parts[o].polygon
            for o in self.names
            if o != state.name and self.in_front(o, state.name)
        ]
        keep = np.ones(n_total, bool)
        if front0:
            box0 = bbox(state.polygon, 0, self.size)
            keep &= ~inside(
                ref_pts, cv2.dilate(raster(front0, box0), np.ones((5, 5), np.uint8)), box0
            )
        n_inl, n_used, resid, noise, visible = 0, 0, 99.0, 0.0, 0.0
        for _ in range(max(p.refine_passes, 1)):
            poly_now = apply(A, state.polygon)
            box = bbox(poly_now, p.margin, self.size)
            x0, y0, x1, y1 = box
            if x1 - x0 < p.window or y1 - y0 < p.window:
                return None
            bw, bh = x1 - x0, y1 - y0
            A_box = A.copy()
            A_box[:, 2] -= [x0, y0]
            cur = gray[y0:y1, x0:x1]
            warped = cv2.warpAffine(self.ref_gray, A_box, (bw, bh), flags=cv2.INTER_LINEAR)
            own = raster([poly_now], box)
            if front0:
                own[
                    cv2.warpAffine(
                        raster(front0, (0, 0, w, h)), A_box, (bw, bh), flags=cv2.INTER_NEAREST
                    )
                    > 0
                ] = 0
            occl = raster(nearer, box) if nearer else None
            if occl is not None:
                own[occl > 0] = 0
            # outside the part (and where nearer parts cover it now) the template shows the current
            # frame itself, so LK windows straddling the outline are not pulled by stale background
            template = np.where(own > 0, warped, cur)
            q = apply(A_box, ref_pts)
            usable = (
                keep & (q[:, 0] >= 2) & (q[:, 1] >= 2) & (q[:, 0] < bw - 3) & (q[:, 1] < bh - 3)
            )
            if occl is not None:
                usable &= ~inside(q + [x0, y0], cv2.dilate(occl, np.ones((5, 5), np.uint8)), box)
            visible = usable.sum() / max(keep.sum(), 1)
            n_used = int(usable.sum())
            if n_used < 3:
                return A, 0, n_used, 99.0, 0.0, visible
            q1, ok = lucas_kanade(template, cur, q[usable], q[usable], p, 1)
            src = ref_pts[usable][ok]
            dst = q1[ok] + [x0, y0]
            if len(src) < 3:
                return A, 0, n_used, 99.0, 0.0, visible
            A_new, inl = ransac_similarity(src, dst, p.refine_px, p.allow_scale)
            if A_new is None:
                return A, 0, n_used, 99.0, 0.0, visible
            A = A_new
            n_inl = int(inl.sum())
            resid = float(np.sqrt(np.mean(np.sum((apply(A, src[inl]) - dst[inl]) ** 2, 1))))
            m = own > 0
            noise = float(np.mean(np.abs(cur[m].astype(np.int16) - warped[m]))) if m.any() else 0.0
        return A, n_inl, n_used, resid, noise, float(visible)

    def _search(self, state: PartState, gray: np.ndarray) -> list[np.ndarray]:
        """Re-detection of a lost part: its reference, at the last pose's rotation, over the whole frame."""
        import cv2

        scale = 0.25
        A = state.last_good.copy()
        poly = apply(A, state.polygon)
        lo = poly.min(0)
        A_t = A.copy()
        A_t[:, 2] -= lo
        extent = np.ceil(poly.max(0) - lo).astype(int) + 1
        tw, th = int(extent[0]), int(extent[1])
        if tw < 8 or th < 8:
            return []
        templ = cv2.warpAffine(self.ref_gray, A_t, (tw, th))
        tmask = raster([poly - lo], (0, 0, tw, th))
        small = lambda im: cv2.resize(im, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)  # noqa: E731
        st, sm, sg = small(templ), small(tmask), small(gray)
        if (
            st.shape[0] >= sg.shape[0]
            or st.shape[1] >= sg.shape[1]
            or st.shape[0] < 3
            or st.shape[1] < 3
        ):
            return []
        res = cv2.matchTemplate(sg, st, cv2.TM_SQDIFF, mask=sm)
        _minv, _maxv, minloc, _maxloc = cv2.minMaxLoc(res)
        shift = np.array(minloc, float) / scale - lo
        found = A.copy()
        found[:, 2] += shift
        return [found]

    def _vote_depth(self, gray: np.ndarray, current: dict[str, np.ndarray]) -> None:
        """Where two found parts overlap, the one whose warped reference matches the pixels is in front."""
        import cv2

        names = [n for n in self.names if not self.parts[n].lost]
        for ia, a in enumerate(names):
            for b in names[ia + 1 :]:
                pa, pb = current[a], current[b]
                lo = np.maximum(pa.min(0), pb.min(0))
                hi = np.minimum(pa.max(0), pb.max(0))
                if np.any(hi - lo < 2):
                    continue
                box = bbox(np.array([lo, hi]), 1, self.size)
                x0, y0, x1, y1 = box
                bw, bh = x1 - x0, y1 - y0
                if bw < 2 or bh < 2:
                    continue
                overlap = (raster([pa], box) > 0) & (raster([pb], box) > 0)
                if np.count_nonzero(overlap) < self.params.min_overlap:
                    continue
                cur = gray[y0:y1, x0:x1].astype(np.float32)
                err, valid = {}, {}
                for name in (a, b):
                    A_box = self.parts[name].A.copy()
                    A_box[:, 2] -= [x0, y0]
                    warped = cv2.warpAffine(self.ref_gray, A_box, (bw, bh), flags=cv2.INTER_LINEAR)
                    vmask = cv2.warpAffine(
                        self.exclusive[name], A_box, (bw, bh), flags=cv2.INTER_NEAREST
                    )
                    err[name] = np.abs(cur - warped)
                    valid[name] = overlap & (vmask > 0)
                both = valid[a] & valid[b]
                winner = None
                if np.count_nonzero(both) >= self.params.min_overlap:
                    ea, eb = float(err[a][both].mean()), float(err[b][both].mean())
                    if abs(ea - eb) > max(2.0, 0.25 * max(ea, eb)):
                        winner = (a, b) if ea < eb else (b, a)
                else:
                    for name, other in ((a, b), (b, a)):
                        if np.count_nonzero(valid[name]) >= self.params.min_overlap:
                            e = float(err[name][valid[name]].mean())
                            noise = self.parts[name].noise
                            if e < 1.5 * noise + 2.0:
                                winner = (name, other)
                            elif e > 2.5 * noise + 6.0:
                                winner = (other, name)
                            break
                if winner is not None:
                    self.votes[self.names.index(winner[0]), self.names.index(winner[1])] += 1

    def result(self, fps: float, start_frame: int) -> PartTracks:
        events = [e for s in self.parts.values() for e in s.events]
        for s in self.parts.values():
            if s.lost:
                events.append(
                    f"part {s.name!r}: lost at frame {s.lost_since} and not found again by the clip's end"
                )
        return PartTracks(
            names=list(self.names),
            reference={k: self.parts[k].polygon.copy() for k in self.names},
            transforms={k: np.stack(v) for k, v in self.transforms.items()},
            inliers={k: np.asarray(v, np.int64) for k, v in self.inliers.items()},
            confidence={k: np.asarray(v, np.float64) for k, v in self.confidence.items()},
            lost={k: np.asarray(v, bool) for k, v in self.lost.items()},
            occlusion=self.votes.copy(),
            fps=float(fps),
            size=self.size,
            start_frame=int(start_frame),
            meta={"events": events},
        )


def track_parts(
    frames,
    polygons: dict[str, np.ndarray],
    params: TrackParams,
    fps: float = 30.0,
    start_frame: int = 0,
    progress=None,
    total: int | None = None,
) -> PartTracks:
    """Track every part through an iterable of BGR frames (the first carries the outlines)."""
    import cv2

    if params.threads:
        cv2.setNumThreads(params.threads)
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise NodeError("video: the clip has no frames to track")
    if not polygons:
        raise NodeError("polygons: no part outlines given")
    tracker = Tracker(polygons, first, params)
    count = 1
    for frame in it:
        tracker.step(frame)
        count += 1
        if progress is not None and count % 10 == 0:
            progress(count, total, "tracking")
    if count < 2:
        raise NodeError(
            f"video: the clip has {count} frame from frame {start_frame}; tracking needs at least 2"
        )
    return tracker.result(fps, start_frame)


@node(
    "track.parts",
    version=1,
    params=TrackParams,
    inputs={"video": "Video", "polygons": "Contours"},
    outputs={"tracks": "PartTracks"},
)
def run_track_parts(ctx, params: TrackParams, video, polygons: Contours) -> dict:
    """Track each outlined part through the clip: Kalman + Harris/LK/RANSAC, refined against frame 0."""
    start = int(polygons.frame)
    if start >= video.frame_count:
        raise NodeError(
            f"polygons: drawn on frame {start}, but the clip has {video.frame_count} frames"
        )
    if video.frame_count - start < 2:
        raise NodeError(
            f"video: the clip has {video.frame_count - start} frame from frame {start}; tracking needs at least 2"
        )
    if polygons.size is not None and tuple(polygons.size) != (video.width, video.height):
        raise NodeError(
            f"polygons: drawn on a {polygons.size[0]}x{polygons.size[1]} frame, the clip is "
            f"{video.width}x{video.height}"
        )
    tracks = track_parts(
        video.frames(start),
        polygons.parts,
        params,
        fps=video.fps,
        start_frame=start,
        progress=ctx.progress,
        total=video.frame_count - start,
    )
    for message in tracks.meta["events"]:
        ctx.log(message)
    return {"tracks": tracks}
