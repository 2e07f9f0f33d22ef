"""Re-detection of a lost part (track.parts): its first-frame pixels matched around a predicted
pose at five rotations. Image px (x right, y down); poses are 2x3 similarities first frame ->
this frame."""

from __future__ import annotations

import numpy as np

from nodes.crops import bbox
from nodes.rigid import apply, compose


def redetect(
    gray: np.ndarray,
    ref_image: np.ndarray,
    ref_mask: np.ndarray,
    box0: tuple[int, int, int, int],
    polygon: np.ndarray,
    centre: np.ndarray,
    A_pred: np.ndarray,
    radius: float,
    size: tuple[int, int],
) -> list[np.ndarray]:
    """The two best placements (2x3) of a part near ``A_pred``: its first-frame appearance
    (``ref_image``, grey, where ``ref_mask`` over ``box0`` says it is its own), at the predicted
    rotation and +-12, +-24 degrees from it, matched (masked mean squared difference, on a reduced
    image for a large part) within ``radius`` px of the predicted outline in ``gray``.
    ``polygon``, ``centre``: the part on its first frame."""
    import cv2

    centre_now = apply(A_pred, centre)
    scored = []
    for degrees in (0.0, 12.0, -12.0, 24.0, -24.0):
        theta = np.deg2rad(degrees)
        c, sn = np.cos(theta), np.sin(theta)
        turn = np.array([[c, -sn, 0.0], [sn, c, 0.0]])
        turn[:, 2] = centre_now - turn[:, :2] @ centre_now
        A = compose(turn, A_pred)
        poly = apply(A, polygon)
        lo = np.floor(poly.min(0))
        tw, th = (np.ceil(poly.max(0) - lo).astype(int) + 1).tolist()
        if tw < 8 or th < 8:
            continue
        x0, y0, x1, y1 = bbox(poly, radius, size)
        if x1 - x0 <= tw or y1 - y0 <= th:
            continue
        scale = 1.0 if min(tw, th) < 24 else 0.5 if min(tw, th) < 48 else 0.25
        A_t = A.copy()
        A_t[:, 2] -= lo
        templ = cv2.warpAffine(ref_image, A_t, (tw, th))
        A_m = A_t.copy()
        A_m[:, 2] += A[:, :2] @ np.array(box0[:2], np.float64)
        tmask = cv2.warpAffine(ref_mask, A_m, (tw, th), flags=cv2.INTER_NEAREST)
        if scale != 1.0:
            templ, tmask = (
                cv2.resize(im, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
                for im in (templ, tmask)
            )
            area = cv2.resize(
                gray[y0:y1, x0:x1], None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA
            )
        else:
            area = gray[y0:y1, x0:x1]
        n_mask = np.count_nonzero(tmask)
        if templ.shape[0] >= area.shape[0] or templ.shape[1] >= area.shape[1] or n_mask < 9:
            continue
        res = cv2.matchTemplate(area, templ, cv2.TM_SQDIFF, mask=tmask)
        min_val, _maxv, min_loc, _maxloc = cv2.minMaxLoc(res)
        found = A.copy()
        found[:, 2] += np.array(min_loc, float) / scale + [x0, y0] - lo
        scored.append((min_val / n_mask, found))
    scored.sort(key=lambda item: item[0])
    return [A for _score, A in scored[:2]]
