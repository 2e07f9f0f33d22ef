"""Motion evidence for snake.fit: which pixels along an outline's normals move with the part.

A thin limb over a textured torso may show several gradient peaks along a normal on one frame;
over the next few frames the limb moves differently from what lies around it, so a pixel of the
limb is explained by the limb's motion (frame_k(A_P x) ~ frame_0(x)) and a pixel beside it by the
motion of its neighbour or of the background. Pure functions on numpy arrays:

- ``part_motions``: each region's rigid motion (rotation + translation: a 2x3 matrix A mapping
  frame-0 image px to frame-k image px) over the core of its frame-0 polygon (eroded, what
  nearer parts cover removed), from dense optical flow and a direct colour-residual refinement
  (``refine_direct``).
- ``motion_evidence``: per outline normal sample, how much better the part's own motion explains
  the pixel than the best other motion (other parts', the background's), per frame, in grey
  levels (colour distance of the 1 px blurred frames).
- ``motion_step``: along each normal, the offset (px, inward from the outline) where the
  evidence turns from "another motion" (outside the part) to "this part's motion" (inside), and
  how decisive that step is.
- ``stabilised_image``: frame 0 averaged with the later frames warped back by a part's motion.
- ``motion_measurements``: the above, end to end, for fitted polygons (what snake.fit's motion
  check uses and bench/snake_seeds.py ``--motion`` measures).

**Status: measured; snake.fit uses it only with ``motion_frames`` > 0 (default 0)**
(``_Outline.check_by_motion``; docs/snake.md, "The mocap walker", "Motion"). On
the bvh walker the motions are right to 0.1-0.3 px and the evidence separates a limb from the
torso clearly, but the step's median offset from the true boundary is -2.1..+0.2 px per part
(negative: outside; the blurred occluding edge moves with the nearer part) and it scatters by
0.2-1.2 px about that, where the gradient fit is 0.1-0.8 px off on the same points. It corrects gross peak
errors (a torso blotch taken for a limb's edge) but not the sub-pixel ones that cost thin parts
their IoU: used as a tie-break among gradient peaks, to drop contradicted peaks, as a
motion-compensated edge profile or a stabilised frame, it moved the parts below the issue's
bound by -0.05..+0.08 without meeting it.

Coordinates: image px, x right, y down, pixel (i, j) centred on (x, y) = (j, i), on the frame the
outlines were drawn on (frame 0 here) and, for the warped positions, on frame k.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

BACKGROUND = "__background__"


def _grey(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def _apply(affine: np.ndarray, points: np.ndarray) -> np.ndarray:
    """2x3 affine applied to (..., 2) points."""
    return points @ affine[:, :2].T + affine[:, 2]


def part_motions(
    frames: Sequence[np.ndarray],
    cores: dict[str, np.ndarray],
    min_pixels: int = 40,
    blur: float = 1.0,
) -> tuple[dict[str, list[np.ndarray | None]], dict[str, list[float]]]:
    """Each region's rigid motion from frame 0 to every later frame of ``frames``.

    ``cores``: name -> (h, w) bool mask on frame 0 of the pixels that surely belong to it (a
    part's polygon eroded, nearer parts removed; the background's pixels around the outlines).
    Starting points: the RANSAC similarity (cv2.estimateAffinePartial2D, 1 px) of the core's
    pixels moved by dense optical flow frame 0 -> k (cv2 DIS), made rigid; the previous frame's
    motion continued at constant velocity; no motion. Each is refined by ``refine_direct`` on
    the frames blurred by ``blur`` px and the one of least residual is kept. Returns
    (name -> [A_1, ..., A_K], 2x3 float arrays mapping frame-0 px to frame-k px, None where the
    core has fewer than ``min_pixels`` pixels; name -> [median colour residual of each, grey
    levels]: a motion that explains its core leaves about the noise).
    """
    import cv2

    greys = [_grey(f) for f in frames]
    smooth = [cv2.GaussianBlur(f.astype(np.float32), (0, 0), blur) for f in frames]
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    flows = [dis.calc(greys[0], g, None) for g in greys[1:]]
    rng = np.random.default_rng(0)
    out: dict[str, list[np.ndarray | None]] = {}
    costs: dict[str, list[float]] = {}
    identity = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    for name, core in cores.items():
        motions: list[np.ndarray | None] = [None] * (len(frames) - 1)
        residuals = [np.inf] * (len(frames) - 1)
        out[name], costs[name] = motions, residuals
        ys, xs = np.nonzero(core)
        if len(xs) < min_pixels:
            continue
        if len(xs) > 600:
            pick = rng.choice(len(xs), 600, replace=False)
            ys, xs = ys[pick], xs[pick]
        pts = np.stack([xs, ys], axis=1).astype(np.float64)
        for k, flow in enumerate(flows):
            guesses = [identity]
            moved = pts + flow[ys, xs].astype(np.float64)
            affine, inliers = cv2.estimateAffinePartial2D(
                pts.astype(np.float32),
                moved.astype(np.float32),
                method=cv2.RANSAC,
                ransacReprojThreshold=1.0,
            )
            if affine is not None and inliers is not None and inliers.sum() >= 10:
                guesses.append(_rigid(affine, pts[inliers.ravel() > 0].mean(axis=0)))
            if k >= 1 and motions[k - 1] is not None:
                last = motions[k - 1]
                before = identity if k == 1 else motions[k - 2]
                if before is not None:
                    step = _compose(last, _invert(before))
                    guesses.append(_compose(step, last))
                guesses.append(last)
            guess = min(guesses, key=lambda g: _start_cost(smooth[0], smooth[k + 1], pts, g))
            motions[k], residuals[k] = refine_direct(smooth[0], smooth[k + 1], pts, guess)
    return out, costs


def _start_cost(
    image0: np.ndarray, image_k: np.ndarray, pts: np.ndarray, guess: np.ndarray
) -> float:
    """Mean truncated squared colour residual (grey levels^2, capped at 30) of a motion guess."""
    base, _ = _sample(image0, pts)
    value, inside = _sample(image_k, _apply(guess, pts))
    r = np.where(inside, np.linalg.norm(value - base, axis=1), 30.0)
    return float(np.mean(np.minimum(r, 30.0) ** 2))


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2x3 affine of x -> a(b(x))."""
    return np.hstack([a[:, :2] @ b[:, :2], (a[:, :2] @ b[:, 2] + a[:, 2])[:, None]])


def _invert(a: np.ndarray) -> np.ndarray:
    """2x3 affine inverse."""
    inv = np.linalg.inv(a[:, :2])
    return np.hstack([inv, (-inv @ a[:, 2])[:, None]])


def _rigid(affine: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The rotation + translation nearest a similarity: its angle, and its motion of ``centre``."""
    angle = np.arctan2(affine[1, 0], affine[0, 0])
    c, s = np.cos(angle), np.sin(angle)
    rigid = np.array([[c, -s, 0.0], [s, c, 0.0]])
    rigid[:, 2] = _apply(affine, centre) - rigid[:, :2] @ centre
    return rigid


def _rotation(angle: float, shift: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """2x3 rigid motion: rotation by ``angle`` (rad) about ``centre``, then ``shift`` (px)."""
    c, s = np.cos(angle), np.sin(angle)
    rigid = np.array([[c, -s, 0.0], [s, c, 0.0]])
    rigid[:, 2] = centre + shift - rigid[:, :2] @ centre
    return rigid


def refine_direct(
    image0: np.ndarray,
    image_k: np.ndarray,
    pts: np.ndarray,
    guess: np.ndarray,
    reach: float = 4.0,
    cap: float = 30.0,
) -> tuple[np.ndarray, float]:
    """The rigid motion of frame-0 points ``pts`` (N, 2, px) minimising the truncated squared
    colour residual sum |image_k(A x) - image0(x)|^2 (capped at ``cap`` grey levels), near
    ``guess``: a grid over translations +-``reach`` px (1 px steps) and rotations +-0.06 rad,
    then Powell (scipy). Images: float colour, already blurred. Returns (A, the median
    residual in grey levels)."""
    from scipy.optimize import minimize

    base, _ = _sample(image0, pts)
    centre = pts.mean(axis=0)
    angle0 = float(np.arctan2(guess[1, 0], guess[0, 0]))
    shift0 = _apply(guess, centre) - centre

    def residual(x: np.ndarray) -> np.ndarray:
        value, inside = _sample(image_k, _apply(_rotation(x[0], x[1:], centre), pts))
        r = np.linalg.norm(value - base, axis=1)
        return np.where(inside, r, cap)

    def cost(x: np.ndarray) -> float:
        return float(np.mean(np.minimum(residual(x), cap) ** 2))

    steps = np.arange(-reach, reach + 0.5, 1.0)
    best, best_cost = np.array([angle0, *shift0]), np.inf
    for da in (-0.04, 0.0, 0.04):
        for dx in steps:
            for dy in steps:
                x = np.array([angle0 + da, shift0[0] + dx, shift0[1] + dy])
                c = cost(x)
                if c < best_cost:
                    best, best_cost = x, c
    result = minimize(cost, best, method="Powell", options={"xtol": 1e-3, "ftol": 1e-4})
    x = result.x if result.fun <= best_cost else best
    return _rotation(x[0], x[1:], centre), float(np.median(residual(x)))


def _sample(image: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear colour samples (N, c) at float (x, y) points and a bool (N,) of those inside."""
    h, w = image.shape[:2]
    inside = (
        (points[:, 0] >= 0)
        & (points[:, 0] <= w - 1)
        & (points[:, 1] >= 0)
        & (points[:, 1] <= h - 1)
    )
    x = np.clip(points[:, 0], 0, w - 1.001)
    y = np.clip(points[:, 1], 0, h - 1.001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    img = image if image.ndim == 3 else image[..., None]
    top = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
    bottom = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy, inside


def motion_evidence(
    frames: Sequence[np.ndarray],
    samples: np.ndarray,
    own: str,
    motions: dict[str, list[np.ndarray | None]],
    covers: dict[str, list[np.ndarray]],
    nearer: dict[str, set[str]],
    clip: float = 40.0,
    blur: float = 1.0,
    separation: float = 1.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame-0 sample point: (evidence, weight), each of ``samples.shape[:-1]``.

    ``samples`` (..., 2): frame-0 image px (an outline's normal samples). For every later frame
    k, each motion M maps a sample x to A_M x on frame k, and its residual is the colour distance
    |frame_k(A_M x) - frame_0(x)| (grey levels, frames blurred by ``blur`` px). The evidence is
    (least residual of the other motions) - (residual of ``own``'s), clipped at +-``clip``:
    positive where the part's own motion explains the pixel better (the pixel is the part's),
    negative where another does. A motion is not used at a sample whose A_M x falls, on frame k,
    on a region nearer than M (``covers[q][k]``: region q's frame-0 polygon moved by its motion,
    (h, w) bool; ``nearer[m]``: the regions in front of m; the background is behind all). Nor
    is a frame used at a sample that some other motion (usable there or not) moves to within
    ``separation`` px of where its own motion does: regions that move alike there (two parts
    near their joint) give no information. The weight is the number of frames where both sides
    had a usable motion (0: no information).
    """
    import cv2

    def smooth(image: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(image.astype(np.float32), (0, 0), blur)

    shape = samples.shape[:-1]
    flat = samples.reshape(-1, 2)
    base, _ = _sample(smooth(frames[0]), flat)
    evidence = np.zeros(len(flat))
    weight = np.zeros(len(flat))
    h, w = frames[0].shape[:2]
    for k in range(1, len(frames)):
        if motions.get(own, [None] * k)[k - 1] is None:
            continue
        image = smooth(frames[k])
        residual: dict[str, np.ndarray] = {}
        own_moved = _apply(motions[own][k - 1], flat)
        apart = np.ones(len(flat), bool)
        for name, per_frame in motions.items():
            affine = per_frame[k - 1]
            if affine is None:
                continue
            moved = _apply(affine, flat)
            if name != own:
                apart &= np.linalg.norm(moved - own_moved, axis=1) >= separation
            value, inside = _sample(image, moved)
            r = np.linalg.norm(value - base, axis=1)
            col = np.clip(np.round(moved[:, 0]).astype(int), 0, w - 1)
            row = np.clip(np.round(moved[:, 1]).astype(int), 0, h - 1)
            usable = inside.copy()
            for q in nearer.get(name, ()):
                if q in covers and covers[q][k - 1] is not None:
                    usable &= ~covers[q][k - 1][row, col]
            residual[name] = np.where(usable, r, np.nan)
        if own not in residual or len(residual) < 2:
            continue
        others = np.stack([r for n, r in residual.items() if n != own])
        best_other = np.nanmin(np.where(np.isnan(others), np.inf, others), axis=0)
        ok = ~np.isnan(residual[own]) & np.isfinite(best_other) & apart
        e = np.clip(best_other - residual[own], -clip, clip)
        evidence += np.where(ok, e, 0.0)
        weight += ok
    return evidence.reshape(shape), weight.reshape(shape)


def motion_step(
    evidence: np.ndarray, weight: np.ndarray, offsets: np.ndarray, limit: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where each normal's evidence turns from another motion to the part's own: (d, score).

    ``evidence``, ``weight`` (N, K) along N normals at ``offsets`` (K, px inward from the
    outline). Over the offsets below ``limit`` (N,: px, e.g. where the normal leaves the part on
    its far side), d maximises sum over t of (evidence(t) x sign(t - d)) (a step: outside the part
    other motions explain the pixels, inside its own does). ``score`` (grey levels) is the mean
    evidence on the inner side minus that on the outer side, the lesser of each side's agreement:
    min(mean inside, -mean outside); 0 or below: no motion information (d is then meaningless).
    """
    n, k = evidence.shape
    usable = (offsets[None, :] < limit[:, None]) & (weight > 0)
    e = np.where(usable, evidence / np.maximum(weight, 1), 0.0)
    count = usable.astype(float)
    # step between index j-1 and j: outer side offsets[:j], inner side offsets[j:]
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(e, axis=1)], axis=1)
    cnt = np.concatenate([np.zeros((n, 1)), np.cumsum(count, axis=1)], axis=1)
    total, total_cnt = cum[:, -1:], cnt[:, -1:]
    score_all = (total - cum) - cum  # inner sum - outer sum, for j = 0..k
    j = np.clip(score_all[:, 1:-1].argmax(axis=1) + 1, 1, k - 1)
    rows = np.arange(n)
    outer = cum[rows, j] / np.maximum(cnt[rows, j], 1)
    inner = (total[:, 0] - cum[rows, j]) / np.maximum(total_cnt[:, 0] - cnt[rows, j], 1)
    enough = (cnt[rows, j] >= 4) & (total_cnt[:, 0] - cnt[rows, j] >= 4)
    score = np.where(enough, np.minimum(inner, -outer), 0.0)
    d = 0.5 * (offsets[j - 1] + offsets[j])
    return d, score


def stabilised_image(
    frames: Sequence[np.ndarray],
    motions: Sequence[np.ndarray | None],
    hidden: Sequence[np.ndarray | None] | None = None,
) -> np.ndarray:
    """Frame 0 averaged with the later frames warped back by a part's motion (float32 BGR, frame-0
    px): pixel x is the mean of frame_k(A_k x) over k = 0 (A_0 = identity) and the frames with a
    motion. The part's own pixels (and its occluding boundary) stay put and lose noise; what moves
    otherwise (background, other parts) is smeared. ``hidden[k-1]`` (h, w) bool, frame-k px: where
    nearer parts cover the part on frame k; those samples are left out."""
    import cv2

    h, w = frames[0].shape[:2]
    total = frames[0].astype(np.float32).copy()
    count = np.ones((h, w), np.float32)
    for k, affine in enumerate(motions):
        if affine is None:
            continue
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        warped = cv2.warpAffine(
            frames[k + 1].astype(np.float32),
            affine,
            (w, h),
            flags=flags,
            borderMode=cv2.BORDER_REPLICATE,
        )
        ok = np.ones((h, w), np.float32)
        if hidden is not None and hidden[k] is not None:
            ok = 1.0 - cv2.warpAffine(hidden[k].astype(np.float32), affine, (w, h), flags=flags)
            ok = (ok > 0.99).astype(np.float32)
        total += warped * ok[..., None]
        count += ok
    return total / count[..., None]


def motion_measurements(
    frames: Sequence[np.ndarray],
    polygons: dict[str, np.ndarray],
    outlines: dict[str, np.ndarray],
    front: dict[tuple[str, str], bool | None],
    offsets: np.ndarray,
    max_residual: float = 8.0,
) -> dict[str, dict[str, np.ndarray]]:
    """The motion step along every outline's normals, from fitted frame-0 polygons.

    ``frames``: frame 0 (the outlines' frame) and the next K frames, BGR uint8. ``polygons``:
    the fitted parts (frame-0 px); ``outlines``: the rough outlines; ``front[p, q]`` True when p
    is nearer than q (snake.depth_order). Cores: each polygon minus nearer parts, eroded 2 px;
    the background: pixels within 15 px of the outlines and 3 px clear of every polygon. A
    motion leaving a median colour residual above ``max_residual`` grey levels over its core is
    not used. Per part: ``points``, ``normals`` (the outline resampled 1 px apart and its inward
    normals, as snake.fit measures), ``step`` (px inward from the outline, ``motion_step``'s d),
    ``score`` (grey levels; <= 0: no information) at ``offsets`` (px along the normals).
    """
    import cv2

    from nodes.snake import polygon_area, rasterise, resample_closed, smooth_normals

    h, w = frames[0].shape[:2]
    names = list(polygons)
    masks = {n: rasterise(p, (w, h)) for n, p in polygons.items()}
    nearer = {n: {q for q in names if q != n and front.get((q, n))} for n in names}
    nearer[BACKGROUND] = set(names)
    cores = {}
    for n in names:
        own = masks[n].copy()
        for q in nearer[n]:
            own &= ~masks[q]
        cores[n] = cv2.erode(own.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    drawn = np.zeros((h, w), np.uint8)
    covered = np.zeros((h, w), np.uint8)
    for n in names:
        drawn |= rasterise(outlines[n], (w, h)).astype(np.uint8)
        covered |= masks[n].astype(np.uint8)
    around = cv2.dilate(drawn, np.ones((31, 31), np.uint8)) > 0
    cores[BACKGROUND] = around & ~(cv2.dilate(covered, np.ones((7, 7), np.uint8)) > 0)
    motions, residuals = part_motions(frames, cores)
    motions = {
        n: [a if r <= max_residual else None for a, r in zip(m, residuals[n], strict=True)]
        for n, m in motions.items()
    }
    covers = {
        n: [None if a is None else rasterise(_apply(a, polygons[n]), (w, h)) for a in motions[n]]
        for n in names
    }
    out = {}
    for n in names:
        points = resample_closed(outlines[n], 1.0)
        normals = smooth_normals(points, np.sign(polygon_area(points)))
        samples = points[:, None, :] + offsets[None, :, None] * normals[:, None, :]
        evidence, weight = motion_evidence(frames, samples, n, motions, covers, nearer)
        # the window ends 1 px before the normal leaves the fitted part on its far side
        inside = masks[n][
            np.clip(np.round(samples[..., 1]).astype(int), 0, h - 1),
            np.clip(np.round(samples[..., 0]).astype(int), 0, w - 1),
        ]
        entered = np.maximum.accumulate(inside, axis=1)
        left = entered & ~inside
        limit = np.where(left.any(axis=1), offsets[left.argmax(axis=1)] - 1.0, offsets[-1] + 1)
        step, score = motion_step(evidence, weight, offsets, limit)
        out[n] = dict(points=points, normals=normals, step=step, score=score)
    return out
