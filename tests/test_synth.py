"""synth.figure: determinism, exact FK truth, loose outlines, planted feet, figure design checks."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from nodes.synth import (
    SynthParams,
    figure_truth,
    render_frames,
    rough_outlines,
    run_synth_figure,
    synthesize,
)

PROCEDURAL = ["metronome", "pendulum", "contraption", "lamp", "walker", "stairs"]
WALK_BVH = "mocap_bandai/dataset-1_walk_normal_001.bvh"


def _rot(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def _independent_fk(truth, frame: int) -> dict[str, np.ndarray]:
    """World polygons by composing 3x3 homogeneous matrices per part, one frame, plain loops."""
    cols = truth.pose.columns
    row = truth.pose.values[frame]
    mats: dict[str, np.ndarray] = {}
    out = {}
    for part in truth.doll.parts:
        rot = np.eye(3)
        rot[:2, :2] = _rot(row[cols.index(f"{part.name}.theta")])
        if part.parent is None:
            trans = np.eye(3)
            trans[:2, 2] = [row[cols.index("root.x")], row[cols.index("root.y")]]
            m = trans @ rot
        else:
            trans = np.eye(3)
            trans[:2, 2] = part.pivot
            m = mats[part.parent] @ trans @ rot
        mats[part.name] = m
        homo = np.column_stack([part.polygon, np.ones(len(part.polygon))])
        out[part.name] = (homo @ m.T)[:, :2]
    return out


@pytest.mark.parametrize("figure", PROCEDURAL)
def test_truth_is_deterministic_and_fk_exact(figure: str) -> None:
    params = SynthParams(figure=figure, frames=60, seed=3)
    a, b = figure_truth(params), figure_truth(params)
    assert np.array_equal(a.pose.values, b.pose.values)
    for name in a.world_polygons:
        assert np.array_equal(a.world_polygons[name], b.world_polygons[name])
    worst = 0.0
    for frame in (0, 17, 59):
        ref = _independent_fk(a, frame)
        for name, poly in ref.items():
            worst = max(worst, float(np.abs(a.world_polygons[name][frame] - poly).max()))
    assert worst < 1e-6, f"{figure}: FK truth differs from independent FK by {worst} px"
    # pivots: the child's joint seen from the parent and from the child coincide
    for part in a.doll.parts:
        if part.parent is None:
            continue
        assert np.abs(a.world_pivots[part.name][0] - ref_pivot(a, part, 0)).max() < 1e-6


def ref_pivot(truth, part, frame: int) -> np.ndarray:
    """World position of part's pivot via its parent's world polygon transform (independent)."""
    cols = truth.pose.columns
    row = truth.pose.values[frame]
    chain = []
    p = part
    while p.parent is not None:
        chain.append(p)
        p = truth.doll.part(p.parent)
    m = np.eye(3)
    m[:2, :2] = _rot(row[cols.index(f"{p.name}.theta")])
    m[:2, 2] = [row[cols.index("root.x")], row[cols.index("root.y")]]
    for q in reversed(chain[1:]):
        step = np.eye(3)
        step[:2, :2] = _rot(row[cols.index(f"{q.name}.theta")])
        step[:2, 2] = q.pivot
        m = m @ step
    return (m @ np.array([*part.pivot, 1.0]))[:2]


@pytest.mark.parametrize("figure", PROCEDURAL)
def test_parts_sized_and_inside_the_frame(figure: str) -> None:
    truth = figure_truth(SynthParams(figure=figure, frames=90))
    for part in truth.doll.parts:
        extent = float(np.ptp(part.polygon, axis=0).max())
        assert 40 <= extent <= 200, f"{figure}/{part.name}: {extent:.0f} px long"
        poly = truth.world_polygons[part.name]
        assert poly[..., 0].min() >= 0 and poly[..., 0].max() <= 639, (
            f"{figure}/{part.name} leaves x"
        )
        assert poly[..., 1].min() >= 0 and poly[..., 1].max() <= 479, (
            f"{figure}/{part.name} leaves y"
        )
    depths = sorted(p.depth for p in truth.doll.parts)
    assert depths == list(range(len(depths)))


def test_pendulum_hangs_from_a_pivot_above_the_frame() -> None:
    truth = figure_truth(SynthParams(figure="pendulum", frames=60))
    root = truth.doll.root
    assert root.pivot is not None and root.pivot[1] < 0
    assert np.allclose(truth.pose.column("root.x"), root.pivot[0])
    assert np.allclose(truth.world_pivots["bob"], root.pivot)
    swing = np.degrees(np.ptp(truth.pose.column("bob.theta")))
    assert swing > 25


def test_metronome_turns_around_sharply() -> None:
    truth = figure_truth(SynthParams(figure="metronome", frames=120))
    assert np.ptp(truth.world_polygons["base"], axis=0).max() == 0  # fixed base
    omega = np.gradient(truth.pose.column("beater.theta")) * 30
    fast = np.mean(np.abs(omega) > 0.7 * np.abs(omega).max())
    # a sine spends 51% of its time above 0.7 of its peak speed; a triangle-ish swing much more
    assert fast > 0.7, fast


@pytest.mark.parametrize("figure", ["walker", "stairs"])
def test_feet_planted_during_contact(figure: str) -> None:
    truth = figure_truth(SynthParams(figure=figure, frames=90))
    assert set(truth.contact) == {"foot_near", "foot_far"}
    for foot, on in truth.contact.items():
        assert 0.45 < on.mean() < 0.8, f"{foot} on the floor {on.mean():.2f} of the time"
        poly = truth.world_polygons[foot]
        lowest = poly[:, :, 1].max(1)
        moved = np.abs(np.diff(poly, axis=0)).max(axis=(1, 2))
        still = on[1:] & on[:-1]
        assert moved[still].max() < 1e-6, f"{foot} slides by {moved[still].max()} px in stance"
        if figure == "walker":
            floor = truth.meta["floor_y"]
            assert np.abs(lowest[on] - floor).max() < 0.5
            assert (floor - lowest[~on]).min() > -0.5  # never below the floor
            assert (floor - lowest[~on]).max() > 10  # lifted in swing
        else:
            g = truth.meta["stairs"]
            heel_x = poly[on][:, :, 0].min(1)
            toe_x = poly[on][:, :, 0].max(1)
            tread = np.floor((0.5 * (heel_x + toe_x) - g["x0"]) / g["tread_depth"])
            tread_y = g["top_y"] + tread * g["rise"]
            assert np.abs(lowest[on] - tread_y).max() < 0.5, "stance foot not on a tread"
            assert (heel_x >= g["x0"] + tread * g["tread_depth"] - 0.5).all()
            assert (toe_x <= g["x0"] + (tread + 1) * g["tread_depth"] + 0.5).all()
    both_off = ~truth.contact["foot_near"] & ~truth.contact["foot_far"]
    assert not both_off.any(), "a walker never flies"
    if figure == "stairs":
        drop = truth.world_pivots["thigh_near"][-1, 1] - truth.world_pivots["thigh_near"][0, 1]
        assert drop > 3 * truth.meta["stairs"]["rise"]


def _distance_to_polyline(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    ap = points[:, None] - a[None]
    t = np.clip((ap * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * ab[None]), axis=-1).min(1)


def _dense(poly: np.ndarray, step: float = 1.0) -> np.ndarray:
    pts = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        n = max(1, int(np.linalg.norm(b - a) / step))
        pts.append(a + (b - a) * np.arange(n)[:, None] / n)
    return np.concatenate(pts)


@pytest.mark.parametrize("figure", PROCEDURAL)
def test_rough_outlines_are_6_to_15_px_outside(figure: str) -> None:
    import cv2

    params = SynthParams(figure=figure, frames=2, seed=5)
    truth = figure_truth(params)
    outlines = rough_outlines(params, truth)
    assert set(outlines.parts) == set(truth.doll.names)
    for name, outline in outlines.parts.items():
        true = truth.world_polygons[name][0]
        d_out = _distance_to_polyline(_dense(outline, 0.5), true)
        assert d_out.min() >= 6 and d_out.max() <= 15, (
            f"{name}: {d_out.min():.1f}..{d_out.max():.1f}"
        )
        contour = outline.astype(np.float32).reshape(-1, 1, 2)
        signed = [
            cv2.pointPolygonTest(contour, (float(x), float(y)), True) for x, y in _dense(true)
        ]
        assert min(signed) >= 6, f"{name}: true boundary {min(signed):.1f} px inside the outline"
        assert np.std(d_out) > 0.8, f"{name}: outline too regular"


def test_rendered_frames_deterministic_and_codec_paths(tmp_path) -> None:
    """The render is deterministic (the same frames twice; another seed, other frames); the
    lossless clip decodes to it bit for bit; the H.264 clip decodes within a few grey levels of it
    and its content hash is that of its bytes. Two H.264 encodes of the same frames are not
    asserted to be the same bytes: here libx264 (PyAV 18.1.1) gives other bytes for about 1 encode
    in 300 of the same input, and at times for most of them (bench/codec_determinism.py;
    docs/architecture.md "Codecs"). This test asserted it until 20 Dec and failed about once in 15
    suites."""
    params = SynthParams(
        figure="walker", width=320, height=240, frames=10, noise_sigma=3, flicker=0.1
    )
    rendered = list(render_frames(params, figure_truth(params)))
    assert all(
        np.array_equal(a, b)
        for a, b in zip(rendered, render_frames(params, figure_truth(params)), strict=True)
    )
    video, _contours, _truth = synthesize(params, tmp_path / "a")
    decoded = list(video.frames())
    assert len(decoded) == 10 and decoded[0].shape == (240, 320, 3) and video.owned
    assert video.content_hash == hashlib.sha256(video.path.read_bytes()).hexdigest()
    err = np.mean(
        [np.abs(a.astype(float) - b).mean() for a, b in zip(decoded, rendered, strict=True)]
    )
    assert 0 < err < 6, f"H.264 decode differs from the render by {err:.2f} grey levels"
    lossless = params.model_copy(update={"compression": "none"})
    v3, _, _ = synthesize(lossless, tmp_path / "c")
    assert all(np.array_equal(a, b) for a, b in zip(v3.frames(), rendered, strict=True))
    other = params.model_copy(update={"seed": 1})
    assert not np.array_equal(next(render_frames(other, figure_truth(other))), rendered[0])


def test_texture_levels_give_decreasing_corners() -> None:
    """Harris corners on the body (away from its edges and from the arm over it), counted above
    one absolute threshold (2% of the rich body's strongest response) for every texture."""
    import cv2

    responses = {}
    for texture in ("rich", "sparse", "flat"):
        params = SynthParams(figure="contraption", frames=1, texture=texture, noise_sigma=0, blur=0)
        truth = figure_truth(params)
        frame = next(render_frames(params, truth))
        mask = np.zeros(frame.shape[:2], np.uint8)
        cv2.fillPoly(mask, [np.round(truth.world_polygons["body"][0]).astype(np.int32)], 255)
        mask = cv2.erode(mask, np.ones((9, 9), np.uint8))
        for name in ("arm1", "arm2"):  # nearer parts over the body: their corners are no texture
            near = np.zeros_like(mask)
            cv2.fillPoly(near, [np.round(truth.world_polygons[name][0]).astype(np.int32)], 255)
            mask[cv2.dilate(near, np.ones((9, 9), np.uint8)) > 0] = 0
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
        harris = cv2.cornerHarris(grey, 3, 3, 0.04)
        peaks = (harris == cv2.dilate(harris, np.ones((5, 5), np.uint8))) & (mask > 0)
        responses[texture] = harris[peaks]
    threshold = 0.02 * responses["rich"].max()
    counts = {k: int((v > threshold).sum()) for k, v in responses.items()}
    assert counts["rich"] > 40 and counts["rich"] > 2 * counts["sparse"] > 2 * counts["flat"], (
        counts
    )


def test_background_is_textured() -> None:
    params = SynthParams(figure="pendulum", frames=1, noise_sigma=0, blur=0)
    frame = next(render_frames(params, figure_truth(params)))
    corner = frame[300:470, 10:150].astype(float)  # nothing but background there
    assert corner.std() > 8


def test_frame_range_and_scaling() -> None:
    full = figure_truth(SynthParams(figure="contraption", frames=40))
    part = figure_truth(SynthParams(figure="contraption", frames=10, start=30))
    assert np.allclose(part.pose.values[:, 2:], full.pose.values[30:40, 2:])
    small = figure_truth(SynthParams(figure="contraption", frames=5, width=320, height=240))
    assert np.allclose(small.world_polygons["arm1"], full.world_polygons["arm1"][:5] / 2, atol=1e-9)


def test_node_wrapper(ctx) -> None:
    params = SynthParams(figure="lamp", width=320, height=240, frames=6)
    out = run_synth_figure(ctx, params)
    assert set(out) == {"video", "contours", "truth", "doll", "pose"}
    assert out["video"].frame_count == 6 and out["video"].path.is_file()
    assert out["doll"].names == ["base", "link1", "link2", "shade"]
    assert out["pose"].columns[:2] == ["root.x", "root.y"]


def test_bvh_figure_walks(shared_data) -> None:
    params = SynthParams(
        figure="bvh", bvh_path=str(shared_data / WALK_BVH), frames=120, width=320, height=240
    )
    truth = figure_truth(params)
    assert len(truth.pose) == 120
    assert {"torso", "thigh_L", "shin_R", "foot_L", "forearm_R"} <= set(truth.doll.names)
    on_l, on_r = truth.contact["foot_L"], truth.contact["foot_R"]
    assert 0.3 < on_l.mean() < 0.8 and 0.3 < on_r.mean() < 0.8
    assert np.mean(~on_l & ~on_r) < 0.05
    feet_x = truth.world_polygons["torso"][..., 0]
    assert feet_x.min() >= 0 and feet_x.max() <= 319  # the following camera keeps it in frame
    frame = next(render_frames(params, truth))
    assert frame.shape == (240, 320, 3)


@pytest.mark.parametrize("figure", ["metronome", "walker", "lamp"])
def test_rendered_alpha_is_the_truth_polygon(figure: str) -> None:
    """Each part's alpha (pixel (i, j) = unit square centred on (x, y) = (j, i)) sums to its truth
    polygon's area within 0.05 px x perimeter and has the polygon's centroid within 0.1 px
    (the old anti-aliased fill: +0.6 px x perimeter, centroid 0.24 px off on the beater)."""
    from nodes.geometry import polygon_centroid
    from nodes.synth_render import coverage

    truth = figure_truth(SynthParams(figure=figure, frames=1))
    for name, polys in truth.world_polygons.items():
        poly = polys[0]
        x0, y0 = np.floor(poly.min(0)).astype(int) - 3
        x1, y1 = np.ceil(poly.max(0)).astype(int) + 3
        alpha = coverage(poly - [x0, y0], (x1 - x0, y1 - y0)).astype(np.float64)
        x, y = poly[:, 0], poly[:, 1]
        area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        perimeter = np.hypot(*np.diff(np.vstack([poly, poly[:1]]), axis=0).T).sum()
        excess = (alpha.sum() - area) / perimeter
        assert abs(excess) < 0.05, f"{figure}/{name}: alpha exceeds the area by {excess:.3f} px"
        yy, xx = np.mgrid[y0:y1, x0:x1]
        centre = np.array([(xx * alpha).sum(), (yy * alpha).sum()]) / alpha.sum()
        shift = np.abs(centre - polygon_centroid(poly)).max()
        assert shift < 0.1, f"{figure}/{name}: alpha centroid {shift:.3f} px off"


def test_stairs_one_frame_and_upright_gait() -> None:
    """A 1-frame stairs clip renders; over two strides the knees bend like a descent (median
    flexion < 80 deg, the old constant-hip walker crouched at 106) and the hip height varies."""
    one = figure_truth(SynthParams(figure="stairs", frames=1))
    assert len(one.pose) == 1
    truth = figure_truth(SynthParams(figure="stairs", frames=132))
    cols = truth.pose.columns
    knees = np.concatenate(
        [truth.pose.values[:, cols.index(f"shin_{s}.theta")] for s in ("near", "far")]
    )
    flexion = np.degrees(np.abs(knees))
    assert np.median(flexion) < 80, f"median knee flexion {np.median(flexion):.1f} deg"
    hip_y = truth.world_pivots["thigh_near"][:, 1]
    frames = np.arange(len(hip_y))
    detrended = hip_y - np.polyval(np.polyfit(frames, hip_y, 1), frames)
    assert np.ptp(detrended) > 10, f"hip height varies by {np.ptp(detrended):.1f} px only"


@pytest.mark.parametrize("frames", [90, 150, 300, 600])
def test_walker_stays_in_the_frame_on_long_clips(frames):
    """The walk crosses the frame once over the clip; a longer walk is drawn smaller, so every part
    is inside the 640x480 frame on every frame (before: from 150 frames on, the walker started half
    outside the frame, measured leftmost x -37.6 px at 150 frames, -319 px at 300)."""
    truth = figure_truth(SynthParams(figure="walker", frames=frames))
    pts = np.concatenate(list(truth.world_polygons.values()), 1)  # (T, N, 2)
    assert pts[..., 0].min() >= 0 and pts[..., 0].max() <= 640, (
        pts[..., 0].min(),
        pts[..., 0].max(),
    )
    assert pts[..., 1].min() >= 0 and pts[..., 1].max() <= 480
    if frames <= 120:  # short clips keep the full-size figure
        assert truth.meta.get("step_px") == pytest.approx(62.0)
