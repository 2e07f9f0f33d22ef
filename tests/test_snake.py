"""snake.fit: IoU of the fitted polygon against the true part polygon (visible + occluded)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from engine.registry import NodeError
from nodes.geometry import polygon_iou, resample_closed
from nodes.snake import fit_contours, fit_part, internal_row, run_snake_fit, solve_circulant
from nodes.snake_geometry import cut_reversed_loops, rasterise, remove_loops
from nodes.snake_offset import circular_interp, colour_index, depth_order, fit_outlines_jointly
from nodes.snake_params import SnakeParams
from nodes.types import Contours

IOU_BOUND = 0.90


def offset_outline(polygon: np.ndarray, offset: float, wobble: float, seed: int) -> np.ndarray:
    """An outline offset +- wobble px outside a convex polygon (radially from its centre)."""
    rng = np.random.default_rng(seed)
    dense = resample_closed(polygon, 2.0)
    centre = polygon.mean(axis=0)
    radial = dense - centre
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    phase = np.linspace(0, 2 * np.pi, len(dense), endpoint=False)
    amount = offset + wobble * np.sin(3 * phase + rng.uniform(0, 6.3))
    return dense + radial * amount[:, None]


def cluttered_wall(rng: np.random.Generator) -> np.ndarray:
    """A 240x180 grey wall (float32 BGR) with 25 rectangles of other greys on it."""
    img = np.full((180, 240, 3), 150, np.float32)
    for _ in range(25):
        x, y = rng.integers(0, 240), rng.integers(0, 180)
        cv2.rectangle(
            img, (int(x), int(y)), (int(x + 12), int(y + 8)), float(rng.uniform(100, 190)), -1
        )
    return img


def textured_scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 240x180 frame: a textured hexagon over a cluttered grey wall; (image, hexagon)."""
    rng = np.random.default_rng(seed)
    img = cluttered_wall(rng)
    angles = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    hexagon = np.stack([120 + 55 * np.cos(angles), 90 + 45 * np.sin(angles)], 1)
    part = np.zeros_like(img)
    part[:] = (40, 90, 200)
    for _ in range(60):
        c = (int(rng.uniform(60, 180)), int(rng.uniform(40, 140)))
        cv2.circle(part, c, int(rng.uniform(2, 5)), rng.uniform(20, 240, 3).tolist(), -1)
    mask = np.zeros((180, 240), np.uint8)
    cv2.fillPoly(mask, [np.round(hexagon * 16).astype(np.int32)], 1, cv2.LINE_AA, shift=4)
    img = np.where(mask[..., None] > 0, part, img)
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), hexagon


@pytest.mark.parametrize("method", ["snake", "balloon", "grabcut"])
@pytest.mark.parametrize("offset", [6.0, 10.0, 14.0])
def test_drawn_textured_polygon(method: str, offset: float) -> None:
    image, hexagon = textured_scene()
    outline = offset_outline(hexagon, offset, 1.0, seed=int(offset))
    polygon = fit_part(image, outline, SnakeParams(method=method))
    iou = polygon_iou(polygon, hexagon)
    assert iou >= IOU_BOUND, f"{method}, outline {offset} px loose: IoU {iou:.3f}"


def test_collapse_on_featureless_outline_names_the_part() -> None:
    image = np.full((120, 160, 3), 128, np.uint8)
    image = np.clip(image + np.random.default_rng(1).normal(0, 2, image.shape), 0, 255).astype(
        np.uint8
    )
    square = np.array([[40, 30], [120, 30], [120, 90], [40, 90]], float)
    contours = Contours(parts={"ghost": square}, frame=0, size=(160, 120))
    with pytest.raises(NodeError, match=r"part 'ghost', frame 0: the snake fit collapsed"):
        fit_contours(image, contours, SnakeParams())


def test_circulant_solve_matches_dense() -> None:
    row = internal_row(40, 0.3, 0.1)
    row[0] += 1.0
    dense = np.stack([np.roll(row, k) for k in range(40)])
    rhs = np.random.default_rng(0).normal(size=(40, 2))
    np.testing.assert_allclose(dense @ solve_circulant(row, rhs), rhs, atol=1e-9)


def test_remove_loops_cuts_a_fold() -> None:
    square = resample_closed(np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float), 2.0)
    loop = np.array([[20, -2], [24, -8], [18, -8], [22, -2]], float)  # a small figure-eight
    folded = np.concatenate([square[:10], loop, square[10:]])
    cleaned = remove_loops(folded)
    assert len(cleaned) < len(folded) and len(cleaned) >= len(square) - 2
    assert np.abs(cleaned[:, 1]).max() <= 40 and cleaned[:, 1].min() >= -2.5


def test_cut_reversed_loops_cuts_a_swallowtail_and_keeps_a_lobe() -> None:
    """An inward offset of a sharp corner folds back over itself (a loop wound against the
    outline): cut at its crossing. A lobe pinched off by a crossing, wound the outline's own way,
    stays."""
    from nodes.geometry import polygon_area
    from nodes.io import self_intersection

    square = resample_closed(np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float), 1.0)
    # along the top edge, the curve runs past x = 24 and comes back: a reversed loop of ~8 px^2
    tail = np.array([[20, 0], [26, 0], [28, -2], [27, -4], [25, -3], [22, 1], [24, 0]], float)
    top = square[:21], square[25:]
    folded = np.concatenate([top[0][:-1], tail, top[1]])
    assert self_intersection(folded) is not None
    cut = cut_reversed_loops(folded)
    assert self_intersection(cut) is None
    assert abs(abs(polygon_area(cut)) - 1600) < 3 and cut[:, 1].min() > -0.5
    # a curl into the square along its bottom edge, turning the square's own way: kept
    curl = np.array([[22, 40], [19, 36], [23, 33], [26, 36], [20, 41], [19, 40]], float)
    b = int(np.argmin(np.abs(square[:, 0] - 22) + np.abs(square[:, 1] - 40)))
    curled = np.concatenate([square[:b], curl, square[b + 3 :]])
    i, j = self_intersection(curled)
    assert polygon_area(curled[i + 1 : j + 1]) > 1.0  # wound as the square (1600 px^2) is
    np.testing.assert_array_equal(cut_reversed_loops(curled), curled)


def test_sharp_cornered_outline_fits_without_swallowtails() -> None:
    """A user's outline is often a polygon with sharp corners: its offset to the part's boundary
    folds back at every corner tighter than the looseness. The fit is a simple polygon, within
    the bound (before the cut: swallowtail spikes at the corners, the polygon crossing itself)."""
    from nodes.io import self_intersection

    image, hexagon = textured_scene()
    corners = hexagon + 12 * (hexagon - hexagon.mean(0)) / np.linalg.norm(
        hexagon - hexagon.mean(0), axis=1, keepdims=True
    )
    contours = Contours(parts={"hexagon": corners}, frame=0, size=(240, 180))
    polygon = fit_contours(image, contours, SnakeParams())["hexagon"]
    assert self_intersection(polygon) is None
    assert polygon_iou(polygon, hexagon) >= IOU_BOUND


# --- synth.figure: the bound, 640x480, noise sigma 3, h264 -----------------------------
synth = pytest.importorskip("nodes.synth")


def synth_case(figure: str, texture: str, tmp_path: Path, seed: int = 0):
    frames = 30 if figure == "stairs" else 1
    params = synth.SynthParams(
        figure=figure,
        frames=frames,
        noise_sigma=3.0,
        texture=texture,
        compression="h264",
        seed=seed,
    )
    video, contours, truth = synth.synthesize(params, tmp_path)
    return video, contours, truth


def assert_synth_iou(figure: str, texture: str, seed: int, tmp_path: Path, ctx) -> None:
    video, contours, truth = synth_case(figure, texture, tmp_path, seed)
    polygons = run_snake_fit(ctx, SnakeParams(), video=video, contours=contours)["polygons"]
    ious = {n: polygon_iou(p, truth.world_polygons[n][0]) for n, p in polygons.parts.items()}
    assert set(ious) == set(contours.parts)
    worst = min(ious, key=ious.get)
    assert ious[worst] >= IOU_BOUND, f"{figure}/{texture}/seed {seed}: IoU {ious}"


@pytest.mark.parametrize("texture", ["rich", "sparse", "flat"])
@pytest.mark.parametrize("figure", ["metronome", "pendulum", "contraption", "lamp", "walker"])
def test_synth_figure_iou(figure: str, texture: str, tmp_path: Path, ctx) -> None:
    """Every part, hidden boundary included, IoU >= 0.90 on seed 0 (measured worst: 0.915,
    walker/rich foot_near; docs/snake.md has the table)."""
    assert_synth_iou(figure, texture, 0, tmp_path, ctx)


@pytest.mark.parametrize(
    "figure,texture,seed",
    [
        ("contraption", "rich", 1),  # flap, 46% hidden: 0.888 before v3, now 0.913
        ("contraption", "rich", 2),  # flap: 0.893 before v3, now 0.931
        ("walker", "rich", 1),  # shin_near / thigh_near: 0.895 before v3, now 0.909
        ("walker", "rich", 2),  # foot_near 0.898 before v3, now 0.910 (shin_far)
        ("walker", "flat", 1),  # shin_far: 0.910, now 0.913
    ],
)
def test_synth_figure_iou_other_seeds(
    figure: str, texture: str, seed: int, tmp_path: Path, ctx
) -> None:
    """The cases that were worst on seeds 1 and 2 (bench/snake_seeds.py measures seeds 0-4)."""
    assert_synth_iou(figure, texture, seed, tmp_path, ctx)


def test_circular_interp_fills_gaps_across_the_seam() -> None:
    values = np.arange(10, dtype=float)
    valid = np.ones(10, bool)
    valid[[0, 1, 9]] = False  # a gap across the seam, between 8 (index 8) and 2 (index 2)
    filled = circular_interp(values, valid)
    np.testing.assert_allclose(filled[[9, 0, 1]], [6.5, 5.0, 3.5])
    np.testing.assert_allclose(filled[2:9], values[2:9])


@pytest.mark.parametrize("figure", ["contraption", "walker"])
def test_depth_order_from_colour_matches_truth(figure: str) -> None:
    """Every overlapping pair of truth polygons on a rendered frame: the nearer part is found."""
    params = synth.SynthParams(figure=figure, frames=1, noise_sigma=3.0, texture="rich")
    truth = synth.figure_truth(params)
    image = next(synth.render_frames(params, truth))
    masks = {n: rasterise(p[0], (640, 480)) for n, p in truth.world_polygons.items()}
    depth = {p.name: p.depth for p in truth.doll.parts}
    front = depth_order(masks, colour_index(cv2.GaussianBlur(image, (0, 0), 1.0)))
    judged = {(p, q): f for (p, q), f in front.items() if f is not None}
    wrong = [(p, q) for (p, q), f in judged.items() if f != (depth[p] < depth[q])]
    assert len(judged) >= 6 and not wrong, f"{figure}: {len(judged)} judged, wrong {wrong}"


def bar_behind_block(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 240x180 frame: a blue textured bar (110 x 22 px) whose right end (30 px) an orange
    textured block hides, over a cluttered grey wall; (image, bar, block)."""
    rng = np.random.default_rng(seed)
    img = cluttered_wall(rng)
    bar = np.array([[60, 80], [170, 80], [170, 102], [60, 102]], float)
    block = np.array([[140, 55], [195, 55], [195, 130], [140, 130]], float)
    for polygon, colour in ((bar, (200, 90, 40)), (block, (40, 130, 220))):
        part = np.zeros_like(img)
        part[:] = colour
        lo, hi = polygon.min(0), polygon.max(0)
        for _ in range(40):
            centre = (int(rng.uniform(lo[0], hi[0])), int(rng.uniform(lo[1], hi[1])))
            spot = (np.array(colour) + rng.uniform(-40, 40, 3)).tolist()
            cv2.circle(part, centre, int(rng.uniform(2, 4)), spot, -1)
        mask = np.zeros((180, 240), np.uint8)
        cv2.fillPoly(mask, [np.round(polygon * 16).astype(np.int32)], 1, cv2.LINE_AA, shift=4)
        img = np.where(mask[..., None] > 0, part, img)
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), bar, block


@pytest.mark.parametrize("seed", range(4))
def test_placed_nearer_part_hides_the_boundary_it_covers(seed: int) -> None:
    """A part fitted alone on a frame (outlined on a later frame than the rest) with a nearer
    part's polygon ``placed`` there: the stretch the nearer part covers is bridged as hidden, not
    cut along the nearer part's texture (measured: IoU 0.962-0.972 against the whole bar with
    the block placed, 0.928-0.937 without, seeds 0-3)."""
    import shapely

    image, bar, block = bar_behind_block(seed)
    outline = np.asarray(shapely.Polygon(bar).buffer(8.0 + seed, quad_segs=4).exterior.coords)
    outlines = {"bar": outline[:-1]}
    alone, _ = fit_outlines_jointly(image, outlines, SnakeParams())
    placed, _ = fit_outlines_jointly(image, outlines, SnakeParams(), placed={"block": block})
    iou_alone = polygon_iou(alone["bar"], bar)
    iou_placed = polygon_iou(placed["bar"], bar)
    assert iou_placed >= 0.95 and iou_placed >= iou_alone + 0.02, (iou_alone, iou_placed)
    assert set(placed) == {"bar"}


def lamp_fitted_on_later_frames(tmp_path: Path, ctx, outline_frames: dict, **extra):
    """The 12-frame lamp (noise 3) with ``outline_frames``, through run_snake_fit: (contours,
    truth, fitted polygons)."""
    params = synth.SynthParams(
        figure="lamp", frames=12, noise_sigma=3.0, outline_frames=outline_frames, **extra
    )
    video, contours, truth = synth.synthesize(params, tmp_path)
    polygons = run_snake_fit(ctx, SnakeParams(), video=video, contours=contours)["polygons"]
    return contours, truth, polygons


def test_parts_outlined_on_two_later_frames(tmp_path: Path, ctx) -> None:
    """The shade outlined on frame 5 and link2 on frame 9: frame 5's fit has the frame-0 parts
    carried there, frame 9's those and the shade (track.parts starts it on its own row), and every
    part meets the bound on its own frame (measured 0.945-0.973)."""
    contours, truth, polygons = lamp_fitted_on_later_frames(tmp_path, ctx, {"link2": 9, "shade": 5})
    assert [m for m in ctx.logs if m.startswith("frame ")] == [
        "frame 5: base, link1 of the parts fitted before carried there by tracking",
        "frame 9: base, link1, shade of the parts fitted before carried there by tracking",
    ]
    for name, polygon in polygons.parts.items():
        frame = contours.frame_of(name)
        assert polygon_iou(polygon, truth.world_polygons[name][frame]) >= IOU_BOUND, name


def test_later_frame_fit_without_carried_parts_when_they_cannot_be_tracked(
    tmp_path: Path, ctx
) -> None:
    """Flat-coloured parts give the tracker no texture to carry them to the later frame: the
    part outlined there is fitted without them (measured 0.948 IoU for link2, flat lamp) and
    the log says why, with the tracker's message naming the part."""
    _contours, truth, polygons = lamp_fitted_on_later_frames(
        tmp_path, ctx, {"link2": 9}, texture="flat"
    )
    assert polygon_iou(polygons.parts["link2"], truth.world_polygons["link2"][9]) >= IOU_BOUND
    (line,) = [m for m in ctx.logs if m.startswith("frame 9: ")]
    assert line.startswith("frame 9: no part of the parts fitted before carried there")
    assert "not tracked: part 'base', frame 0" in line


# --- the mocap walker (figure "bvh"): thin limbs over a textured torso --------------------------
def test_part_outlined_on_a_later_frame_is_fitted_there(tmp_path: Path, ctx) -> None:
    """A part outlined on a later frame (``part_frames``) is shrink-wrapped on that frame, the
    others on the outlines' frame, each against its own frame's truth (IoU bound as above)."""
    contours, truth, polygons = lamp_fitted_on_later_frames(tmp_path, ctx, {"link2": 9})
    assert contours.part_frames == {"link2": 9}
    assert polygons.part_frames == {"link2": 9} and list(polygons.parts) == list(contours.parts)
    # the parts fitted on frame 0 are carried to frame 9 to hide what they cover of link2 there
    carried = [m for m in ctx.logs if m.startswith("frame 9: ")]
    assert carried == [
        "frame 9: base, link1, shade of the parts fitted before carried there by tracking"
    ]
    for name, polygon in polygons.parts.items():
        frame = contours.frame_of(name)
        iou = polygon_iou(polygon, truth.world_polygons[name][frame])
        assert iou >= IOU_BOUND, (name, frame, iou)
        # the part moved between the frames: fitted on frame 0 it would not match frame 9
        if name == "link2":
            assert polygon_iou(polygon, truth.world_polygons[name][0]) < 0.8
