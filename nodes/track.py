"""track.parts: per-part rigid tracking over a clip, drift-free against each part's first frame.

Per part and frame (ALGORITHMS.md "track.parts"; docs/tracking.md):
1. a Kalman filter (state: position, velocity, acceleration of the part's centroid, angle and log
   scale; paper eq. 2) predicts the part's similarity transform;
2. the part's corners in the previous frame (inside its polygon, minus what nearer parts cover)
   are followed into this frame with pyramidal Lucas-Kanade, seeded by the prediction; a RANSAC
   similarity of those matches is the inter-frame estimate;
3. refinement against the reference: the part's frame-0 appearance is warped by the estimate into
   the current frame, its frame-0 Harris corners (plus a grid of textured points) are aligned to
   the current frame by LK, and a RANSAC similarity frame 0 -> frame t is refit (twice). Errors
   do not accumulate: frame 600 is measured against frame 0 exactly as frame 10 is.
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

from engine.registry import NodeError, node
from nodes.crops import bbox, inside, raster
from nodes.depth_cues import (
    MIN_VOTE_MARGIN,
    PRIOR_WEIGHT,
    SMALL_OVERLAP_PX,
    first_frame_depth,
    front_by_error,
    overlap_errors,
)
from nodes.features import harris_corners, lucas_kanade, reference_points
from nodes.geometry import polygon_area, polygon_iou
from nodes.kalman import PoseKalman
from nodes.parallel import prefetch
from nodes.redetect import redetect
from nodes.rigid import (
    apply,
    compose,
    invert,
    ransac_similarity,
    similarity_from_params,
    similarity_params,
)
from nodes.silhouette import ColourModel, colour_model, silhouette_match
from nodes.track_params import TrackParams
from nodes.types import Contours, PartTracks

# silhouette tracking (TrackParams.silhouette): a silhouette fit's centroid is noisier than an
# appearance fit's; its Kalman update uses this x the measurement noise (measured on
# pendulum_globe: 5 and 10 give the same track; 1 lost the ball at its turning points with an
# earlier mean-shift variant)
SILHOUETTE_NOISE = 5.0
# a lost part coming back onto pixels another found part explains better: refused when that part
# covers this share of the recovered polygon (docs/tracking.md "Recoveries onto another part")
RECOVERY_OVERLAP = 0.6
# ... when it comes back more than this many of its radii from where it was predicted
FAR_RECOVERY = 3.0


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
    # the part's appearance in frame-0 coordinates: frame 0's grey, or, for a part outlined on a
    # later frame, that frame's grey brought back by its carrier's transform (``Tracker._start``)
    ref_image: np.ndarray | None = None
    cover: dict = field(default_factory=dict)  # other parts' polygons in the same coordinates
    lost: bool = False
    lost_since: int = -1
    prev_points: np.ndarray | None = None  # the part's points found in the previous frame
    noise: float = 4.0  # typical |current - warped reference| over the part (grey levels)
    correlation: float | None = None  # typical ZNCC of the warped reference with the pixels
    inlier_fraction: float = 1.0  # typical inliers / usable points
    first_fraction: float | None = None  # inlier fraction of the first frames (frame-0 reference)
    key_image: np.ndarray | None = None  # refreshed reference appearance (grey frame), if any
    key_A: np.ndarray | None = None  # that frame's transform (frame 0 -> key frame)
    key_frame: int = -1000  # frame index of the last refresh
    mask_cache: dict = field(default_factory=dict)
    colour: ColourModel | None = None  # silhouette: the colour model of its first frame
    silhouette_frames: int = 0  # frames followed by the silhouette
    refused: list = field(default_factory=list)  # (frame, part) recoveries onto that part refused

    @property
    def radius(self) -> float:
        """RMS distance of the frame-0 polygon's vertices from its centroid (px)."""
        return float(np.sqrt(np.mean(np.sum((self.polygon - self.centre) ** 2, 1))))

    events: list[str] = field(default_factory=list)


@dataclass
class Fit:
    """One alignment of a part's frame-0 appearance to the current frame."""

    A: np.ndarray  # 2x3 frame 0 -> frame t
    inliers: int = 0
    used: int = 0  # reference points usable (in frame, not under nearer parts)
    residual: float = 99.0  # RMS of the inlier matches (px)
    photometric: float = 255.0  # 40th percentile of |pixels - warped reference| (grey levels)
    visible: float = 0.0  # usable / reference points
    correlation: float = 0.0  # ZNCC of the warped reference with the pixels
    points: np.ndarray | None = None  # inlier matches' positions in this frame (image coords)
    spread: float = 0.0  # RMS distance of the inliers (frame-0 positions) from their centroid (px)


class Tracker:
    """Tracks every part frame by frame. Feed frames in order with :meth:`step`."""

    def __init__(
        self,
        polygons: dict[str, np.ndarray],
        first: np.ndarray,
        params: TrackParams,
        start_frame: int = 0,
        part_rows: dict[str, int] | None = None,
    ) -> None:
        import cv2

        self.params = params
        self.names = list(polygons)
        self.size = (first.shape[1], first.shape[0])
        self.ref_gray = cv2.cvtColor(first, cv2.COLOR_BGR2GRAY)
        self.prev_gray = self.ref_gray
        n = len(self.names)
        self.votes = np.zeros((n, n), np.int64)
        # small overlaps (a joint's): per pair, summed |error| of a's and b's reference, pixels,
        # frames; decided once pooled over the clip (``pooled_votes``)
        self.small = np.zeros((n, n, 4), np.float64)
        self.frame = 0  # index in the clip from start_frame
        self.start = int(start_frame)  # clip frame of index 0, for messages
        rows = {k: int(v) for k, v in (part_rows or {}).items() if int(v) > 0}
        first_polygons = {
            k: np.asarray(v, np.float64).reshape(-1, 2)
            for k, v in polygons.items()
            if k not in rows
        }
        if not first_polygons:
            raise NodeError(
                f"polygons: every part is outlined on a later frame; outline at least one part "
                f"on frame {self.start}, the first tracked frame"
            )
        # parts outlined on a later row: started there (``_start_late``), lost before
        self.pending = {
            k: (rows[k], np.asarray(polygons[k], np.float64).reshape(-1, 2)) for k in rows
        }
        self.reference_row = dict.fromkeys(self.names, 0) | {
            k: r for k, (r, _) in self.pending.items()
        }
        self.carried_by: dict[str, str | None] = {}
        self._check_outlines(first_polygons, self.start)
        self.prior = np.zeros((n, n), np.int64)
        self._add_prior(first, first_polygons)
        self.parts: dict[str, PartState] = {}
        A0 = np.array([[1.0, 0, 0], [0, 1.0, 0]])
        for name, poly in first_polygons.items():
            cover = {o: q for o, q in first_polygons.items() if o != name}
            self.parts[name] = self._new_state(name, poly, A0, self.ref_gray, first, cover)
        self.transforms = {k: [A0.copy()] for k in self.names}
        self.inliers = {
            k: [len(self.parts[k].ref_points) if k in self.parts else 0] for k in self.names
        }
        self.confidence = {k: [1.0 if k in self.parts else 0.0] for k in self.names}
        self.lost = {k: [k not in self.parts] for k in self.names}

    def _new_state(
        self,
        name: str,
        poly: np.ndarray,
        A: np.ndarray,
        ref_image: np.ndarray,
        colour_frame: np.ndarray,
        cover: dict[str, np.ndarray],
    ) -> PartState:
        """A part's tracking state from its frame-0 polygon, its current pose A (frame 0 -> now)
        and its appearance in frame-0 coordinates (grey, and BGR for the colour model)."""
        params = self.params
        frame = self.start + self.reference_row[name]
        box = bbox(poly, 0, self.size)
        mask = raster([poly], box)
        pts = harris_corners(ref_image, mask, box, params)
        ref_points = reference_points(ref_image, mask, box, params, pts)
        if len(ref_points) < params.min_corners:
            raise NodeError(
                f"part {name!r}, frame {frame}: only {len(ref_points)} corners or "
                f"textured points inside the outline (need at least {params.min_corners}); "
                "the outline covers no texture to track (a flat or blank region?) - check the "
                "outline, or lower min_corners / min_corner_strength"
            )
        centre = poly.mean(0)
        diag = float(np.hypot(*(poly.max(0) - poly.min(0)))) / 2 or 1.0
        jerk = np.array([params.kalman_jerk] * 2 + [params.kalman_jerk / diag] * 2)
        meas = np.array([params.kalman_measurement] * 2 + [params.kalman_measurement / diag] * 2)
        kalman = PoseKalman(jerk, meas)
        kalman.reset(similarity_params(A, centre))
        state = PartState(name, poly, centre, ref_points, kalman, A.copy(), A.copy())
        state.ref_image, state.cover = ref_image, cover
        state.prev_points = apply(A, pts.astype(np.float64)).astype(np.float32)
        if params.silhouette != "off":
            state.colour = colour_model(
                colour_frame, state.polygon, state.centre, state.radius, self.size
            )
        return state

    def _add_prior(self, frame: np.ndarray, polygons: dict[str, np.ndarray]) -> None:
        """Frame-0 style depth guesses among ``polygons`` (all on ``frame``), for pairs not guessed
        yet."""
        names = list(polygons)
        guess = first_frame_depth(frame, polygons, names)
        for i, a in enumerate(names):
            for j, b in enumerate(names):
                ia, ib = self.names.index(a), self.names.index(b)
                if guess[i, j] and not (self.prior[ia, ib] or self.prior[ib, ia]):
                    self.prior[ia, ib] = 1

    def _start_late(
        self, frame: np.ndarray, gray: np.ndarray, current: dict[str, np.ndarray]
    ) -> None:
        """Start the parts outlined on this row. Their frame-0 polygon is a stand-in: the outline
        carried back to frame 0 by the part that overlaps this row's late outlines most (its
        carrier), so a joint between the two is one frame-0 point; without a carrier, the outline
        itself. Their appearance is this row's pixels brought into those coordinates."""
        import cv2

        here = {k: poly for k, (row, poly) in self.pending.items() if row == self.frame}
        if not here:
            return
        for k in here:
            del self.pending[k]
        self._check_outlines(here, self.start + self.frame, current)
        union = raster(list(here.values()), (0, 0, *self.size)) > 0
        overlap = {
            o: int((raster([q], (0, 0, *self.size)) > 0)[union].sum()) for o, q in current.items()
        }
        carrier = max(overlap, key=overlap.get) if overlap and max(overlap.values()) > 0 else None
        C = self.parts[carrier].A.copy() if carrier else np.array([[1.0, 0, 0], [0, 1.0, 0]])
        w, h = self.size
        back = cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR
        ref_image = cv2.warpAffine(gray, C, (w, h), flags=back)
        colour_frame = cv2.warpAffine(frame, C, (w, h), flags=back)
        C_inv = invert(C)
        # what may cover it there: the parts found on this row (a lost part's coasting pose is
        # no place to mask by)
        seen = {o: apply(C_inv, q) for o, q in current.items() if not self.parts[o].lost}
        self._add_prior(frame, {**current, **here})
        for name, outline in here.items():
            poly = apply(C_inv, outline)
            cover = seen | {o: apply(C_inv, q) for o, q in here.items() if o != name}
            state = self._new_state(name, poly, C, ref_image, colour_frame, cover)
            self.parts[name] = state
            self.carried_by[name] = carrier
            # rows before its outline: lost, carried with its carrier (the stand-in's motion)
            for row in range(self.frame):
                self.transforms[name][row] = (
                    self.transforms[carrier][row].copy() if carrier else C.copy()
                )
            self.transforms[name][-1] = C.copy()
            self.inliers[name][-1] = len(state.ref_points)
            self.confidence[name][-1] = 1.0
            self.lost[name][-1] = False
            state.events.append(
                f"part {name!r}: outlined on frame {self.start + self.frame}, lost before it; "
                + (
                    f"its frame-0 stand-in moves with {carrier!r}"
                    if carrier
                    else "no part under it"
                )
            )

    # --- frame 0 checks and masks ----------------------------------------------------------------
    def _check_outlines(
        self,
        polygons: dict[str, np.ndarray],
        frame: int,
        placed: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Outlines drawn on clip frame ``frame``: each with area and in the frame, no two (nor one
        and a part ``placed`` there already) the same part."""
        w, h = self.size
        for name, poly in polygons.items():
            poly = np.asarray(poly, float).reshape(-1, 2)
            if len(poly) < 3 or abs(polygon_area(poly)) < 16:
                raise NodeError(
                    f"part {name!r}, frame {frame}: the outline has no area ({len(poly)} points)"
                )
            inside_frame = (poly[:, 0] >= -0.5) & (poly[:, 0] <= w - 0.5) & (poly[:, 1] >= -0.5)
            inside_frame &= poly[:, 1] <= h - 0.5
            if not inside_frame.any():
                raise NodeError(
                    f"part {name!r}, frame {frame}: the outline lies outside the {w}x{h} frame"
                )
        names = list(polygons)
        everything = {**(placed or {}), **polygons}
        for a in names:
            for b in everything:
                if b == a or (b in polygons and names.index(b) < names.index(a)):
                    continue
                iou = polygon_iou(polygons[a], everything[b])
                if iou > self.params.same_part_iou:
                    first, second = (b, a) if b not in polygons else (a, b)
                    raise NodeError(
                        f"parts {first!r} and {second!r}, frame {frame}: the two outlines are the "
                        f"same part (overlap IoU {iou:.2f} > same_part_iou "
                        f"{self.params.same_part_iou}); remove one of them"
                    )

    # --- depth belief -----------------------------------------------------------------------------
    def in_front(self, a: str, b: str) -> bool:
        i, j = self.names.index(a), self.names.index(b)
        belief = self.votes + PRIOR_WEIGHT * self.prior
        return belief[i, j] >= belief[j, i] + MIN_VOTE_MARGIN

    def order(self) -> list[str]:
        """Parts nearest first by the current majority of votes."""
        belief = self.votes + PRIOR_WEIGHT * self.prior
        wins = (belief >= belief.T + MIN_VOTE_MARGIN).sum(1)
        return [self.names[i] for i in sorted(range(len(self.names)), key=lambda i: (-wins[i], i))]

    # --- per frame --------------------------------------------------------------------------------
    def step(self, frame: np.ndarray) -> None:
        import cv2

        self.frame += 1
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        current: dict[str, np.ndarray] = {}  # polygons of parts done this frame (nearer first)
        for name in self.order():
            state = self.parts.get(name)
            if state is None:  # outlined on a later frame: not started yet
                self.transforms[name].append(np.array([[1.0, 0, 0], [0, 1.0, 0]]))
                self.inliers[name].append(0)
                self.confidence[name].append(0.0)
                self.lost[name].append(True)
                continue
            nearer = [
                current[o] for o in current if self.in_front(o, name) and not self.parts[o].lost
            ]
            found, fit, conf = self._track_part(state, gray, nearer, current)
            by_silhouette = False
            mode = self.params.silhouette
            if state.colour is not None and (not found or mode == "prefer"):
                A_pred = similarity_from_params(state.kalman.x[:, 0], state.centre)
                A_sil, conf_sil = self._silhouette(state, frame, A_pred, nearer)
                if A_sil is not None:
                    found, fit, conf, by_silhouette = True, Fit(A_sil), conf_sil, True
                    state.silhouette_frames += 1
            A, n_inl = fit.A, fit.inliers
            if found:
                if state.lost:
                    state.events.append(
                        f"part {name!r}: lost at frame {self.start + state.lost_since}, "
                        f"recovered at frame {self.start + self.frame}"
                    )
                    state.kalman.reset(similarity_params(A, state.centre))
                    state.lost = False
                else:
                    z = similarity_params(A, state.centre)
                    pred = state.kalman.x[:, 0]
                    z[2] = pred[2] + (z[2] - pred[2] + np.pi) % (2 * np.pi) - np.pi
                    measurement = state.kalman.measurement
                    if by_silhouette:  # a coarser measurement: the filter leans on its model
                        state.kalman.measurement = measurement * SILHOUETTE_NOISE
                    state.kalman.update(z)
                    state.kalman.measurement = measurement
                state.A = A
                state.last_good = A
                if not by_silhouette:
                    self._maybe_refresh(state, gray, fit)
            else:
                if not state.lost:
                    state.lost = True
                    state.lost_since = self.frame
                # report the coasting prediction, flagged lost: never a silent jump
                A = similarity_from_params(state.kalman.x[:, 0], state.centre)
                state.A = A
            current[name] = apply(state.A, state.polygon)
            self.transforms[name].append(A.copy())
            self.inliers[name].append(int(n_inl))
            self.confidence[name].append(float(conf) if found else 0.0)
            self.lost[name].append(not found)
            # the part's points as found in this frame seed the next frame's inter-frame step;
            # few of them (a small or half-hidden part): Harris corners of this frame instead
            state.prev_points = None
            if found:
                state.prev_points = fit.points
                if fit.points is None or len(fit.points) < 30:
                    state.prev_points = self._corners_now(gray, current[name], nearer)
        self._start_late(frame, gray, current)
        self._vote_depth(gray, current)
        self.prev_gray = gray

    # --- silhouette: where the appearance does not match (docs/tracking.md "Real footage") ------
    def _silhouette(
        self, state: PartState, frame: np.ndarray, A_pred: np.ndarray, nearer: list[np.ndarray]
    ) -> tuple[np.ndarray | None, float]:
        """``silhouette_match`` within ``silhouette_jump_px`` of the prediction (while lost: plus
        ``search_px_per_frame`` per frame lost, at most 3 radii: a look-alike elsewhere is no
        recovery)."""
        p = self.params
        reach = p.silhouette_jump_px
        if state.lost:
            frames_lost = self.frame - state.lost_since + 1
            reach += min(p.search_px_per_frame * frames_lost, 3 * max(state.radius, 8.0))
        return silhouette_match(
            state.colour,
            frame,
            state.polygon,
            state.centre,
            state.last_good,
            A_pred,
            nearer,
            reach,
            p.silhouette_score,
            self.size,
        )

    def _maybe_refresh(self, state: PartState, gray: np.ndarray, fit: Fit) -> None:
        """Re-anchor the part's reference appearance on this frame when it still clearly matches
        (correlation >= 0.75) but ever fewer points fit the rigid model: real parts change their
        look (3-D turns, cloth, light). Never triggered on rigid footage, so no drift there; each
        refresh carries this frame's alignment error into every later frame, so the fit must be
        held by twice the inliers a found frame needs (the real walk's far shin, slid 15 px down
        its own axis into the shoe, was re-anchored there on 9)."""
        frac = fit.inliers / max(fit.used, 1)
        if state.first_fraction is None:
            state.first_fraction = frac
            return
        p = self.params
        if (
            p.refresh_below > 0
            and frac < p.refresh_below * state.first_fraction
            and fit.correlation >= 0.75
            and fit.visible >= 0.9
            and fit.inliers >= 2 * p.min_inliers
            and self.frame - state.key_frame >= 10
        ):
            state.key_image = gray.copy()
            state.key_A = fit.A.copy()
            state.key_frame = self.frame
            state.inlier_fraction = state.first_fraction
            state.events.append(
                f"part {state.name!r}: reference appearance refreshed at frame "
                f"{self.start + self.frame} (inliers {frac:.0%} of its points)"
            )

    def _corners_now(
        self, gray: np.ndarray, poly: np.ndarray, nearer: list[np.ndarray]
    ) -> np.ndarray:
        """Harris corners of this frame inside a polygon, minus what nearer parts cover."""
        box = bbox(poly, 0, self.size)
        mask = raster([poly], box)
        if nearer:
            mask[raster(nearer, box) > 0] = 0
        return harris_corners(gray, mask, box, self.params)

    def _judge(self, state: PartState, fit: Fit | None, strict: bool) -> tuple[bool, float, tuple]:
        """(found, confidence, ranking key) of a fit; ``strict`` for a part coming back."""
        p = self.params
        if fit is None:
            return False, 0.0, (False, -1.0)
        frac = fit.inliers / max(fit.used, 1)
        found = fit.inliers >= p.min_inliers and frac >= p.min_inlier_fraction
        found = found and fit.visible >= p.min_visible
        # inliers bunched in a small patch pin the rotation poorly: the far end would swing
        found = found and fit.spread >= p.min_spread * state.radius
        # the warped reference must look like the pixels (to within the part's usual error);
        # a part coming back must match clearly: no recovery onto a look-alike
        if strict:
            # a small or mostly hidden part has few usable points: then nearly all must agree
            few = fit.inliers >= p.min_inliers + 2 and frac >= 0.85
            found = found and frac >= 0.4 and (fit.inliers >= p.min_inliers + 3 or few)
            found = found and fit.photometric <= 0.5 * p.max_photometric * state.noise + 2.0
            found = found and fit.correlation >= p.recover_correlation
        else:
            found = found and fit.photometric <= p.max_photometric * state.noise + 4.0
            found = found and fit.correlation >= p.track_correlation
            # a sudden fall from the part's usual fit quality: more likely a false match
            if state.correlation is not None:
                found = found and fit.correlation >= 0.6 * state.correlation
                found = found and frac >= 0.4 * state.inlier_fraction
        conf = float(np.clip(frac * min(1.0, fit.visible / 0.5) * np.exp(-(fit.residual**2)), 0, 1))
        return found, conf, (found, fit.correlation if found else fit.inliers / 1e4)

    def _track_part(
        self,
        state: PartState,
        gray: np.ndarray,
        nearer: list[np.ndarray],
        placed: dict[str, np.ndarray],
    ) -> tuple[bool, Fit, float]:
        """Find the part in this frame: (found, best fit, confidence in [0, 1]).

        ``placed``: polygons of the parts already tracked in this frame.
        """
        p = self.params
        if state.lost:
            # coast: no acceleration, decaying velocity, so the prediction never runs away; and
            # no change of scale (a rigid part's; the last fits before a loss, on few points, are
            # the likeliest to have "measured" one: the bvh far forearm's grew 4.5x in 5 frames)
            state.kalman.x[:, 2] = 0.0
            state.kalman.x[:, 1] *= 0.8
            state.kalman.x[3, 1] = 0.0
        A_pred = similarity_from_params(state.kalman.predict(), state.centre)
        if state.lost:
            candidates = [A_pred, state.last_good] + self._search(state, gray, A_pred)
        else:
            A_ff = self._interframe(state, gray, A_pred)
            candidates = [A_ff if A_ff is not None else A_pred]
        best: tuple | None = None
        tried = 0
        while tried < len(candidates):
            fit = self._refine(state, gray, candidates[tried], nearer)
            tried += 1
            found, conf, key = self._judge(state, fit, strict=state.lost)
            if fit is not None and (best is None or key > best[0]):
                best = (key, found, fit, conf)
            if tried == 1 and not state.lost:
                # a jump away from the prediction, or a poor photometric fit, may be a false match
                # (periodic texture, a passing part): also try the prediction and the last pose
                suspicious = best is None or not best[1]
                if not suspicious:
                    fit = best[2]
                    jump = np.abs(apply(fit.A, state.polygon) - apply(A_pred, state.polygon)).max()
                    suspicious = jump > p.jump_px or fit.photometric > 1.5 * state.noise + 2.0
                if suspicious:
                    candidates += [A_pred, state.A]
        # not found, or found only by a fit that jumped from the prediction or matches poorly
        # (a nearer part whose depth is not believed yet spoils the true pose, a look-alike wins):
        # try the depth hypotheses; their fits are judged strictly, so a clean one is preferred
        poor = best is None or not best[1]
        if not poor and not state.lost:
            fit = best[2]
            jump = np.abs(apply(fit.A, state.polygon) - apply(A_pred, state.polygon)).max()
            poor = jump > p.jump_px and fit.photometric > 1.5 * state.noise + 2.0
        if poor:
            starts = candidates if state.lost else [candidates[0], A_pred]
            options = 0
            for A_start in starts[:3]:
                hypothesis, n_options = self._depth_hypotheses(state, gray, nearer, placed, A_start)
                options += n_options
                if hypothesis is not None:
                    best = hypothesis
                    break
            else:
                if best is not None and best[1] and options:
                    # a jump onto a poor match beside a part of undecided depth, and no clean fit
                    # under any depth hypothesis: more likely that part's pixels pulled the fit onto
                    # a look-alike; flag it lost rather than jump silently
                    best = (best[0], False, best[2], best[3])
        if best is not None and best[1] and state.lost:
            # a recovery far from the prediction onto another found part's pixels: a look-alike
            jump = np.linalg.norm(apply(best[2].A - A_pred, state.centre[None]))
            far = jump > FAR_RECOVERY * state.radius
            taken = far and self._pixels_of_another_part(state, gray, best[2].A, placed)
            if taken:
                state.refused.append((self.start + self.frame, taken))
                best = (best[0], False, best[2], best[3])
        if best is None:
            return False, Fit(state.A), 0.0
        _key, found, fit, conf = best
        if found:
            state.noise = 0.9 * state.noise + 0.1 * fit.photometric
            frac = fit.inliers / max(fit.used, 1)
            if state.correlation is None:
                state.correlation, state.inlier_fraction = fit.correlation, frac
            state.correlation = 0.9 * state.correlation + 0.1 * fit.correlation
            state.inlier_fraction = 0.9 * state.inlier_fraction + 0.1 * frac
        return found, fit, conf

    def _pixels_of_another_part(
        self, state: PartState, gray: np.ndarray, A: np.ndarray, placed: dict[str, np.ndarray]
    ) -> str | None:
        """The found part whose pixels a lost part's recovery at A would take, or None: one not
        believed in front of it that covers at least RECOVERY_OVERLAP of the recovered polygon,
        where its own frame-0 appearance matches the pixels clearly better (``front_by_error``).
        A look-alike (the other arm; a limb of the same checker) can pass the recovery's
        correlation test, but those pixels are explained by a part found there on its own."""
        poly = apply(A, state.polygon)
        area = polygon_area(poly)
        for o, other in self.parts.items():
            if o == state.name or other.lost or self.confidence[o][-1] < 0.5:
                continue
            if self.in_front(o, state.name):  # it hides the part there: the fit masked it out
                continue
            poly_o = placed.get(o)
            A_o = other.A
            if poly_o is None:
                poly_o = apply(A_o, other.polygon)
            found = overlap_errors(gray, state.ref_image, other.ref_image, poly, poly_o, A, A_o)
            if found is None:
                continue
            n_overlap, n_info, e_me, e_other = found
            if n_overlap < RECOVERY_OVERLAP * area or n_info < SMALL_OVERLAP_PX:
                continue
            if front_by_error(e_me, e_other) < 0:
                return o
        return None

    def _depth_hypotheses(
        self,
        state: PartState,
        gray: np.ndarray,
        nearer: list[np.ndarray],
        placed: dict[str, np.ndarray],
        A_start: np.ndarray,
    ) -> tuple[tuple | None, int]:
        """The part cannot be found as things are masked: try each overlapping part whose depth
        order with it is undecided as the nearer one. A clean fit under that hypothesis is found,
        and counts as seeing that part in front (MIN_VOTE_MARGIN votes, so the belief follows).

        Returns (the best clean fit's (key, found, fit, confidence) or None, hypotheses tried)."""
        me = self.names.index(state.name)
        poly_now = apply(A_start, state.polygon)
        lo, hi = poly_now.min(0), poly_now.max(0)
        lo0, hi0 = state.polygon.min(0), state.polygon.max(0)
        options = []
        for o in self.names:
            if o == state.name or self.in_front(o, state.name) or self.in_front(state.name, o):
                continue
            other = self.parts.get(o)
            if other is None:
                continue
            poly_o = placed.get(o)
            if poly_o is None:
                poly_o = apply(other.A, other.polygon)
            overlap_now = np.all(np.minimum(hi, poly_o.max(0)) > np.maximum(lo, poly_o.min(0)))
            p0 = other.polygon
            overlap0 = np.all(np.minimum(hi0, p0.max(0)) > np.maximum(lo0, p0.min(0)))
            if overlap_now or overlap0:
                options.append((o, poly_o))
        best = None
        for o, poly_o in options[:4]:
            fit = self._refine(state, gray, A_start, nearer + [poly_o], extra_front=(o,))
            found, conf, key = self._judge(state, fit, strict=True)
            if found and (best is None or key > best[0][0]):
                best = ((key, found, fit, conf), o)
        if best is None:
            return None, len(options[:4])
        self.votes[self.names.index(best[1]), me] += MIN_VOTE_MARGIN
        return best[0], len(options[:4])

    def _interframe(
        self, state: PartState, gray: np.ndarray, A_pred: np.ndarray
    ) -> np.ndarray | None:
        """Previous -> this frame similarity (Harris corners, LK, RANSAC), composed onto A."""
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

    def _reference_mask(
        self, state: PartState, extra_front: tuple[str, ...] = ()
    ) -> tuple[np.ndarray, tuple, np.ndarray]:
        """The part's own frame-0 pixels (outline minus parts now believed in front of it).

        Returns (uint8 mask over box0, box0, (N, 2) Harris corners of frame 0 inside that mask).
        Cached per set of parts in front.
        """
        import cv2

        front = tuple(o for o in state.cover if self.in_front(o, state.name) or o in extra_front)
        cached = state.mask_cache.get(front)
        if cached is not None:
            return cached
        box0 = bbox(state.polygon, 2, self.size)
        mask = raster([state.polygon], box0)
        points = state.ref_points
        if front:
            cover = raster([state.cover[o] for o in front], box0)
            mask[cover > 0] = 0
            eroded = cv2.erode(mask, np.ones((5, 5), np.uint8))
            corners = harris_corners(state.ref_image, eroded, box0, self.params)
            points = reference_points(state.ref_image, eroded, box0, self.params, corners)
        state.mask_cache[front] = (mask, box0, points)
        return mask, box0, points

    def _warp_reference(
        self,
        A: np.ndarray,
        box: tuple,
        ref_mask: np.ndarray,
        box0: tuple,
        state: PartState | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The part's reference grey (frame 0, or its refreshed key frame) and its frame-0 own-mask
        warped by A into ``box`` of this frame; and A in box coords."""
        import cv2

        x0, y0, x1, y1 = box
        A_box = A.copy()
        A_box[:, 2] -= [x0, y0]
        image, A_img = (self.ref_gray if state is None else state.ref_image), A_box
        if state is not None and state.key_image is not None:
            # key frame k: its pixels sit at A_k(x0); warp them by A_t A_k^-1
            image, A_img = state.key_image, compose(A_box, invert(state.key_A))
        warped = cv2.warpAffine(image, A_img, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR)
        A_mask = A_box.copy()
        A_mask[:, 2] += A[:, :2] @ np.array(box0[:2], np.float64)
        own = cv2.warpAffine(ref_mask, A_mask, (x1 - x0, y1 - y0), flags=cv2.INTER_NEAREST)
        return warped, own, A_box

    def _refine(
        self,
        state: PartState,
        gray: np.ndarray,
        A: np.ndarray,
        nearer: list[np.ndarray],
        extra_front: tuple[str, ...] = (),
    ) -> Fit | None:
        """Align the part's frame-0 appearance, warped by A, to this frame; refit frame 0 -> t.

        Returns the fit, or None when the part's region is outside the frame.
        """
        import cv2

        p = self.params
        ref_mask, box0, ref_pts = self._reference_mask(state, extra_front)
        n_keep = max(len(ref_pts), 1)
        keep = np.ones(len(ref_pts), bool)
        passes = max(p.refine_passes, 1) + (2 if state.lost else 0)
        for npass in range(passes):
            box = bbox(apply(A, state.polygon), p.margin, self.size)
            x0, y0, x1, y1 = box
            bw, bh = x1 - x0, y1 - y0
            if bw < p.window or bh < p.window:
                return None
            cur = gray[y0:y1, x0:x1]
            warped, own, A_box = self._warp_reference(A, box, ref_mask, box0, state)
            occl = raster(nearer, box) if nearer else None
            if occl is not None:
                own[occl > 0] = 0
            # outside the part (and where nearer parts cover it now) the template shows the current
            # frame itself, so LK windows straddling the outline are not pulled by stale background
            template = np.where(own > 0, warped, cur)
            q = apply(A_box, ref_pts)
            usable = keep & (q[:, 0] >= 2) & (q[:, 1] >= 2) & (q[:, 0] < bw - 3)
            usable &= q[:, 1] < bh - 3
            if occl is not None:
                usable &= ~inside(q + [x0, y0], cv2.dilate(occl, np.ones((5, 5), np.uint8)), box)
            visible = float(usable.sum()) / n_keep
            n_used = int(usable.sum())
            if n_used < 3:
                return Fit(A, 0, n_used, visible=visible)
            levels = (p.pyramid_levels if state.lost else 1) if npass == 0 else 0
            q1, ok = lucas_kanade(template, cur, q[usable], q[usable], p, levels)
            src = ref_pts[usable][ok]
            dst = q1[ok] + [x0, y0]
            if len(src) < 3:
                return Fit(A, 0, n_used, visible=visible)
            A_new, inl = ransac_similarity(src, dst, p.refine_px, p.allow_scale, iterations=48)
            if A_new is None:
                return Fit(A, 0, n_used, visible=visible)
            A = A_new
        # the last pass's fit: its inliers, their residual and spread (px)
        n_inl = int(np.count_nonzero(inl))
        src_in, tracked = src[inl], dst[inl]
        resid = float(np.sqrt(np.mean(np.sum((apply(A, src_in) - tracked) ** 2, 1))))
        spread = float(np.sqrt(np.mean(np.sum((src_in - src_in.mean(0)) ** 2, 1))))
        # photometric error of the final pose over the visible part (every second pixel)
        box = bbox(apply(A, state.polygon), 0, self.size)
        x0, y0, x1, y1 = box
        if x1 - x0 < 2 or y1 - y0 < 2:
            return Fit(A, n_inl, n_used, resid, visible=visible)
        warped, own, _ = self._warp_reference(A, box, ref_mask, box0, state)
        if nearer:
            own[raster(nearer, box) > 0] = 0
        # away from the outline: its blurred ring mixes in what lies behind, which moves otherwise
        inner = cv2.erode(own, np.ones((5, 5), np.uint8))
        if np.count_nonzero(inner[::2, ::2]) > 8:
            own = inner
        m = own[::2, ::2] > 0
        cur = gray[y0:y1:2, x0:x1:2]
        photo, zncc = 255.0, 0.0
        if np.count_nonzero(m) > 8:
            # a low percentile, not the mean: robust to a nearer part whose depth is not known yet
            diff = np.abs(cur[m].astype(np.int16) - warped[::2, ::2][m])
            k = int(0.4 * (diff.size - 1))
            photo = float(np.partition(diff, k)[k])
            a_, b_ = cur[m].astype(np.float32), warped[::2, ::2][m].astype(np.float32)
            a_ -= a_.mean()
            b_ -= b_.mean()
            zncc = float((a_ @ b_) / (np.sqrt((a_ @ a_) * (b_ @ b_)) + 1e-6))
        return Fit(A, n_inl, n_used, resid, photo, visible, zncc, tracked, spread)

    def _search(self, state: PartState, gray: np.ndarray, A_pred: np.ndarray) -> list[np.ndarray]:
        """Re-detection of a lost part around its predicted position (``redetect``), over a
        window that grows with the time it has been lost."""
        ref_mask, box0, _pts = self._reference_mask(state)
        frames_lost = self.frame - state.lost_since + 1
        radius = self.params.margin + self.params.search_px_per_frame * frames_lost
        return redetect(
            gray,
            state.ref_image,
            ref_mask,
            box0,
            state.polygon,
            state.centre,
            A_pred,
            radius,
            self.size,
        )

    def _vote_depth(self, gray: np.ndarray, current: dict[str, np.ndarray]) -> None:
        """Where two found parts overlap, the one whose warped reference matches is in front
        (``overlap_errors``, ``front_by_error``); overlaps with fewer than ``min_overlap``
        informative pixels are pooled (``pooled_votes``)."""
        # only parts found with a clean fit vote: a mis-tracked part would vote for nonsense
        names = [n for n in current if not self.parts[n].lost and self.confidence[n][-1] >= 0.5]
        names.sort(key=self.names.index)
        # each polygon's box once: most pairs do not overlap (overlap_errors' own first test)
        boxes = {n: (current[n].min(0).tolist(), current[n].max(0).tolist()) for n in names}
        for ia, a in enumerate(names):
            (ax0, ay0), (ax1, ay1) = boxes[a]
            for b in names[ia + 1 :]:
                (bx0, by0), (bx1, by1) = boxes[b]
                if min(ax1, bx1) - max(ax0, bx0) < 2 or min(ay1, by1) - max(ay0, by0) < 2:
                    continue
                pa, pb = self.parts[a], self.parts[b]
                found = overlap_errors(
                    gray, pa.ref_image, pb.ref_image, current[a], current[b], pa.A, pb.A
                )
                if found is None:
                    continue
                n_overlap, n_info, ea, eb = found
                if n_overlap < self.params.min_overlap or n_info < SMALL_OVERLAP_PX:
                    continue
                i, j = self.names.index(a), self.names.index(b)
                if n_info < self.params.min_overlap:
                    self.small[i, j] += (ea * n_info, eb * n_info, n_info, 1)
                elif front_by_error(ea, eb) > 0:
                    self.votes[i, j] += 1
                elif front_by_error(ea, eb) < 0:
                    self.votes[j, i] += 1

    def pooled_votes(self) -> np.ndarray:
        """Votes (n, n) for pairs whose overlap stays below ``min_overlap`` on every frame (two
        limbs meeting at a joint): their small overlaps' errors pooled over the clip decide, as
        one frame's would (max(1.5, 20%) grey levels), once they hold ``min_overlap`` pixels; the
        winner gets a vote per frame pooled. Pairs with votes of their own are left as voted."""
        out = np.zeros_like(self.votes)
        n = len(self.names)
        for i in range(n):
            for j in range(i + 1, n):
                sa, sb, pixels, frames = self.small[i, j]
                if self.votes[i, j] + self.votes[j, i] > 0 or pixels < self.params.min_overlap:
                    continue
                front = front_by_error(sa / pixels, sb / pixels)
                if front:
                    out[(i, j) if front > 0 else (j, i)] = int(frames)
        return out

    def result(self, fps: float, start_frame: int) -> PartTracks:
        if self.pending:
            name, (row, _) = next(iter(self.pending.items()))
            raise NodeError(
                f"part {name!r}: outlined on frame {self.start + row}, but the clip ends at "
                f"frame {self.start + self.frame}"
            )
        events = [e for s in self.parts.values() for e in s.events]
        for s in self.parts.values():
            if s.silhouette_frames:
                events.append(
                    f"part {s.name!r}: followed by its colour silhouette (translation only; "
                    f"silhouette {self.params.silhouette!r}) in {s.silhouette_frames} of "
                    f"{self.frame + 1} frames"
                )
        for s in self.parts.values():
            if s.refused:
                events.append(
                    f"part {s.name!r}: {len(s.refused)} recoveries refused, onto another part "
                    "whose appearance explains those pixels better (frame, part): "
                    + ", ".join(f"{f} {o!r}" for f, o in s.refused[:5])
                    + (" ..." if len(s.refused) > 5 else "")
                )
        for s in self.parts.values():
            if s.lost:
                events.append(
                    f"part {s.name!r}: lost at frame {self.start + s.lost_since} and not found "
                    "again by the clip's end"
                )
        for s in self.parts.values():
            since = self.lost[s.name][self.reference_row[s.name] :]
            lost, total = int(np.sum(since)), len(since)
            advice = lost_part_advice(s.name, lost, total, len(s.ref_points), self.params)
            if advice:
                events.append(advice)
            found = ~np.asarray(self.lost[s.name], bool)
            scales = np.sqrt(np.abs(np.linalg.det(np.stack(self.transforms[s.name])[:, :, :2])))
            advice = scale_drift_advice(s.name, scales[found], self.params)
            if advice:
                events.append(advice)
        return PartTracks(
            names=list(self.names),
            reference={k: self.parts[k].polygon.copy() for k in self.names},
            transforms={k: np.stack(v) for k, v in self.transforms.items()},
            inliers={k: np.asarray(v, np.int64) for k, v in self.inliers.items()},
            confidence={k: np.asarray(v, np.float64) for k, v in self.confidence.items()},
            lost={k: np.asarray(v, bool) for k, v in self.lost.items()},
            occlusion=self.votes + self.pooled_votes() + self.prior,
            fps=float(fps),
            size=self.size,
            start_frame=int(start_frame),
            meta={"events": events, "carried_by": dict(self.carried_by)},
            reference_frame={k: r for k, r in self.reference_row.items() if r},
        )


FEW_POINTS = 30  # a part with fewer textured points than this on its first frame has little texture

# a tracked part whose size varies more than this (largest / smallest scale where found) is told
# about rigid motions: on the synthetic figures' parts in view the similarity fits stay within
# 0.95-1.01 (the bvh walker's far side, mis-tracked behind the near one, shrinks to 0.62-0.89 and
# is told); on the real bauble they shrank the blurred ball to 0.81 (its world pivot 13% off)
SCALE_DRIFT = 1.15


def scale_drift_advice(name: str, scales: np.ndarray, params: TrackParams) -> str | None:
    """For a part tracked with similarities (``allow_scale``) whose ``scales`` (where found,
    relative to its outline) vary by more than SCALE_DRIFT: what it means and what to set."""
    if not params.allow_scale or len(scales) < 2 or scales.max() <= SCALE_DRIFT * scales.min():
        return None
    return (
        f"part {name!r}: its tracked size varies from {scales.min():.2f} to {scales.max():.2f} of "
        "its outline's. Unless it comes nearer or goes away, that is the tracker giving way to "
        "blur or a changing look (the doll's parts are rigid): allow_scale: false holds its size, "
        'with silhouette: fallback for a part that has few corners (docs/tracking.md, "Real '
        'footage"). A part that turns out of the image plane (a rotor spinning on its shaft) '
        "fits no 2-D motion: read no pivot from it"
    )


def lost_part_advice(
    name: str, lost: int, total: int, points: int, params: TrackParams
) -> str | None:
    """What to try for a part lost on more than half of its ``total`` frames (None otherwise):
    the settings the real clips needed (docs/tracking.md "Real footage"), with their values now.
    ``points``: its textured points on the frame it is outlined on."""
    if total < 2 or lost <= total / 2:
        return None
    p = params
    texture = (
        f"it has {points} textured points: lower min_corners ({p.min_corners}), corner_quality "
        f"({p.corner_quality:g}) and min_corner_strength ({p.min_corner_strength:g}) to find "
        "more; "
        if points < FEW_POINTS
        else ""
    )
    return (
        f"part {name!r}: lost on {lost} of {total} frames. What helps depends on the part "
        f'(docs/tracking.md, "Real footage"): {texture}if it moves fast, a larger window '
        f"({p.window}) and more pyramid_levels ({p.pyramid_levels}); if its look changes as it "
        f"moves (it spins, cloth folds, the light changes), lower track_correlation "
        f"({p.track_correlation:g}) and recover_correlation ({p.recover_correlation:g}); a part "
        f"whose colour stands out from the scene can follow its silhouette (silhouette: prefer; "
        f"now {p.silhouette!r}); one hidden behind others may be brought back by track.hinged"
    )


def track_parts(
    frames,
    polygons: dict[str, np.ndarray],
    params: TrackParams,
    fps: float = 30.0,
    start_frame: int = 0,
    progress=None,
    total: int | None = None,
    part_rows: dict[str, int] | None = None,
) -> PartTracks:
    """Track every part through an iterable of BGR frames. The first carries the outlines, except
    for parts in ``part_rows`` (name -> row k > 0 of ``frames``), outlined on row k."""
    import cv2

    threads = cv2.getNumThreads()
    if params.threads:
        # the crops are small: a second OpenCV thread gains no wall time and spins idle (19 Dec,
        # walker: the same 3.3 s either way, 5.5 s of CPU with 2 threads, 3.4 s with 1)
        cv2.setNumThreads(params.threads)
    try:
        it = prefetch(frames)
        first = next(it, None)
        if first is None:
            raise NodeError("video: the clip has no frames to track")
        if not polygons:
            raise NodeError("polygons: no part outlines given")
        tracker = Tracker(polygons, first, params, start_frame, part_rows)
        count = 1
        for frame in it:
            tracker.step(frame)
            count += 1
            if progress is not None and count % 10 == 0:
                progress(count, total, "tracking")
    finally:
        cv2.setNumThreads(threads)
    if count < 2:
        raise NodeError(
            f"video: the clip has {count} frame from frame {start_frame}; tracking needs at least 2"
        )
    return tracker.result(fps, start_frame)


@node(
    "track.parts",
    version=9,
    params=TrackParams,
    inputs={"video": "Video", "polygons": "Contours"},
    outputs={"tracks": "PartTracks"},
)
def run_track_parts(ctx, params: TrackParams, video, polygons: Contours) -> dict:
    """Track each outlined part through the clip (Kalman, Harris/LK/RANSAC, refined on frame 0)."""
    start = int(polygons.frame)
    if start >= video.frame_count:
        raise NodeError(
            f"polygons: drawn on frame {start}, but the clip has {video.frame_count} frames"
        )
    if video.frame_count - start < 2:
        raise NodeError(
            f"video: the clip has {video.frame_count - start} frame from frame {start}; "
            "tracking needs at least 2"
        )
    if polygons.size is not None and tuple(polygons.size) != (video.width, video.height):
        raise NodeError(
            f"polygons: drawn on a {polygons.size[0]}x{polygons.size[1]} frame, the clip is "
            f"{video.width}x{video.height}"
        )
    rows = {n: polygons.frame_of(n) - start for n in polygons.parts}
    for name, row in rows.items():
        if not 0 <= start + row < video.frame_count:
            raise NodeError(
                f"polygons: part {name!r} is outlined on frame {start + row}, the clip has "
                f"frames 0..{video.frame_count - 1}"
            )
    tracks = track_parts(
        video.frames(start),
        polygons.parts,
        params,
        fps=video.fps,
        start_frame=start,
        progress=ctx.progress,
        total=video.frame_count - start,
        part_rows={n: r for n, r in rows.items() if r > 0},
    )
    for message in tracks.meta["events"]:
        ctx.log(message)
    return {"tracks": tracks}
