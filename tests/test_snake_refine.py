"""snake.refine: outlines moved to where the pixels stop moving with the part.

The synthetic scenes here are rendered 4x supersampled (exact coverage to 1/16 px^2), noise
sigma 3, no codec; the tracks are the true motions, so what is measured is the boundary rule
alone. The figures through synth.figure and track.parts are in tests/test_snake.py.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from doll_truth import confident_tracks

from engine.registry import NodeError
from nodes.geometry import polygon_iou, resample_closed
from nodes.outline_motion import RefineParams, nearer_parts, refine_outlines, run_snake_refine
from nodes.rigid import apply
from nodes.types import PartTracks
from nodes.video import Video

SIZE = (200, 160)  # (width, height) px
SUPER = 4
# a 60 x 24 px bar, first-frame image px
BAR = np.array([[70.0, 68.0], [130.0, 68.0], [130.0, 92.0], [70.0, 92.0]])
# a block over the bar's right end (its left edge 1.2 px inside the bar's), riding on the bar
# in front of it and sliding up and down across it
BLOCK = np.array([[128.8, 60.0], [150.0, 60.0], [150.0, 100.0], [128.8, 100.0]])


def texture(rng: np.random.Generator, shape: tuple[int, int], base: float) -> np.ndarray:
    """Grey blotches, 2-7 px (at 1x) discs of random level on a ``base`` level."""
    h, w = shape
    img = np.full((h, w), base, np.float32)
    for _ in range(h * w // (SUPER * SUPER * 40)):
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        cv2.circle(img, c, int(rng.integers(2, 7)) * SUPER, float(rng.uniform(30, 230)), -1)
    return img


def motion(t: int, turn: float, shift: tuple[float, float]) -> np.ndarray:
    """Frame 0 -> t: a turn about the bar's centre (deg per frame) and a shift (px per frame)."""
    theta = np.deg2rad(turn * t)
    c, s = np.cos(theta), np.sin(theta)
    centre = BAR.mean(0)
    A = np.empty((2, 3))
    A[:, :2] = [[c, -s], [s, c]]
    A[:, 2] = centre - A[:, :2] @ centre + np.array(shift) * t
    return A


def render_scene(frames: int, with_block: bool, seed: int = 0) -> tuple[list, dict]:
    """BGR frames of the textured bar (turning 1 deg and moving 1.5 px a frame) over a textured
    still wall, and, optionally, the block riding on its right end while sliding +-3 px along
    it; true motions per part."""
    rng = np.random.default_rng(seed)
    W, H = SIZE[0] * SUPER, SIZE[1] * SUPER
    wall = texture(rng, (H, W), 140.0)
    skin = texture(rng, (H, W), 90.0)
    block_skin = texture(rng, (H, W), 200.0)
    transforms = {"bar": [], "block": []}
    out = []
    for t in range(frames):
        A = motion(t, 1.0, (1.5, 0.5))
        B = A.copy()
        B[:, 2] += A[:, :2] @ np.array([0.0, 3.0 * np.sin(0.7 * t)])
        transforms["bar"].append(A)
        transforms["block"].append(B)
        img = wall.copy()
        for poly, tex, M in ((BAR, skin, A), (BLOCK, block_skin, B)):
            if poly is BLOCK and not with_block:
                continue
            # the texture rides with its part: warp it by M (in supersampled px)
            Ms = M.copy()
            Ms[:, 2] = SUPER * M[:, 2] + (SUPER - 1) / 2 * (1 - M[:, :2].sum(1))
            moved = cv2.warpAffine(tex, Ms, (W, H), flags=cv2.INTER_LINEAR)
            mask = np.zeros((H, W), np.uint8)
            corners = (apply(M, poly) + 0.5) * SUPER - 0.5
            cv2.fillPoly(mask, [np.round(corners * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
            img = np.where(mask > 0, moved, img)
        small = cv2.resize(img, SIZE, interpolation=cv2.INTER_AREA)
        small = small + rng.normal(0, 3.0, small.shape)
        grey = np.clip(np.round(small), 0, 255).astype(np.uint8)
        out.append(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    return out, {k: np.array(v) for k, v in transforms.items()}


def tracks_of(reference: dict, transforms: dict, lost: dict | None = None) -> PartTracks:
    names = list(reference)
    T = len(next(iter(transforms.values())))
    occlusion = np.zeros((len(names), len(names)), int)
    if "block" in names:
        occlusion[names.index("block"), names.index("bar")] = T  # the block is in front
    return confident_tracks(reference, transforms, occlusion, 30.0, SIZE, lost)


def side_offsets(polygon: np.ndarray) -> dict[str, float]:
    """How far (px) the polygon's straight stretches lie outside the bar's sides (median)."""
    x, y = polygon[:, 0], polygon[:, 1]
    mid_x = (x > 80) & (x < 110)
    mid_y = (y > 74) & (y < 86)
    return {
        "top": float(np.median(68 - y[mid_x & (y < 80)])),
        "bottom": float(np.median(y[mid_x & (y > 80)] - 92)),
        "left": float(np.median(70 - x[mid_y & (x < 100)])),
        "right": float(np.median(x[mid_y & (x > 100)] - 130)),
    }


def dense(polygon: np.ndarray) -> np.ndarray:
    """The polygon's outline resampled 0.5 px apart."""
    return resample_closed(polygon, 0.5)


@pytest.fixture(scope="module")
def bar_clip():
    return render_scene(30, with_block=False)


def test_a_fit_off_by_a_pixel_moves_onto_the_moving_bars_edge(bar_clip) -> None:
    """The bar's outline given 1.2 px too wide at the top and 0.8 px too narrow at the bottom:
    with weight 1 every side lands within 0.25 px of the truth; with the default weight 0.5 the
    outline moves half way (the other half is the fit's own measurement)."""
    frames, transforms = bar_clip
    given = BAR + np.array([[0, -1.2], [0, -1.2], [0, -0.8], [0, -0.8]])
    before = side_offsets(dense(given))
    assert before["top"] == pytest.approx(1.2, abs=0.01)
    assert before["bottom"] == pytest.approx(-0.8, abs=0.01)
    tracks = tracks_of({"bar": given}, {"bar": transforms["bar"]})
    full, report = refine_outlines(frames, tracks, RefineParams(weight=1.0))
    after = side_offsets(dense(full["bar"]))
    assert report["bar"]["refined"] and report["bar"]["frames"] == 30
    assert report["bar"]["measured_fraction"] > 0.8, report
    for side, off in after.items():
        assert abs(off) <= 0.25, f"{side}: {off:+.2f} px from the true edge ({after})"
    # measured 0.979 (0.980 with reach 4 px, snake.refine v1): short excursions, 3-7 px^2 each
    assert polygon_iou(full["bar"], BAR) > 0.975
    half, _ = refine_outlines(frames, tracks, RefineParams())
    midway = side_offsets(dense(half["bar"]))
    assert midway["top"] == pytest.approx(0.6, abs=0.2), midway
    assert midway["bottom"] == pytest.approx(-0.4, abs=0.2), midway


def test_pixels_inside_the_outline_that_do_not_move_with_the_part_are_cut_off(bar_clip) -> None:
    """The bar's outline given 3 px too wide at the top and 3 px too narrow at the bottom, with the
    default weight 0.5: the top, where the pixels between the outline and the bar move with the
    wall, moves the whole way (within 0.25 px; measured +0.08; snake.refine v1, which used no
    shift over 1.5 px, left it 2.77 px out); the bottom stays where it was given (measured -2.79
    px): pixels outside an outline that move with the part need not be the part (a neighbour
    near their joint, the floor under a planted foot), so an outward shift over max_shift_out
    is not used."""
    frames, transforms = bar_clip
    given = BAR + np.array([[0, -3.0], [0, -3.0], [0, -3.0], [0, -3.0]])
    tracks = tracks_of({"bar": given}, {"bar": transforms["bar"]})
    refined, _ = refine_outlines(frames, tracks, RefineParams())
    after = side_offsets(dense(refined["bar"]))
    assert abs(after["top"]) <= 0.25, after
    assert after["bottom"] == pytest.approx(-3.0, abs=0.3), after
    assert abs(after["left"]) <= 0.25 and abs(after["right"]) <= 0.25, after


def test_refine_params_need_full_shift_beyond_the_outward_limit() -> None:
    with pytest.raises(ValueError, match="need full_shift_in > max_shift_out, got 1.0 and 1.5"):
        RefineParams(full_shift_in=1.0)


def test_a_nearer_parts_pixels_are_not_taken_for_the_parts_edge() -> None:
    """The block, in front of the bar's right end and sliding across it, makes the pixels there
    unstable in the bar's frame. Left out (the occlusion votes say it is nearer), the hidden
    end is not measured and stays where the fit put it; taken in, the outline is pulled in to
    the block's edge, 1.2 px inside the bar's."""
    frames, transforms = render_scene(30, with_block=True, seed=1)
    given = BAR.copy()
    tracks = tracks_of({"bar": given, "block": BLOCK.copy()}, transforms)
    refined, report = refine_outlines(frames, tracks, RefineParams(weight=1.0))
    pts = dense(refined["bar"])
    right_end = pts[(pts[:, 0] > 125) & (pts[:, 1] > 74) & (pts[:, 1] < 86)]
    assert np.all(np.abs(right_end[:, 0] - 130) < 0.3), right_end[:, 0]
    assert side_offsets(pts)["left"] == pytest.approx(0.0, abs=0.25)
    # the same with no depth order: the block's pixels count as the bar's surroundings
    blind = tracks_of({"bar": given, "block": BLOCK.copy()}, transforms)
    blind.occlusion[:] = 0
    pulled, _ = refine_outlines(frames, blind, RefineParams(weight=1.0))
    q = dense(pulled["bar"])
    pulled_end = q[(q[:, 0] > 125) & (q[:, 1] > 74) & (q[:, 1] < 86)]
    assert np.median(pulled_end[:, 0]) == pytest.approx(128.8, abs=0.3), pulled_end[:, 0]


def test_nearer_parts_follow_the_depth_order_not_each_pair_alone() -> None:
    """snake.refine leaves out what doll.build puts in front: a in front of b (9 to 0), b of c
    (9 to 0), and a weak 'c in front of a' (2 to 1) that the order breaks (bvh far upper arm:
    5 to 2 'in front of' the near one, against the order through the torso): c's nearer parts
    are a and b; each pair's majority alone (snake.refine v1-v2) gave b only, and made c nearer
    than a."""
    names = ["a", "b", "c"]
    occ = np.zeros((3, 3))
    occ[0, 1] = occ[1, 2] = 9
    occ[2, 0], occ[0, 2] = 2, 1
    nearer = nearer_parts(names, occ)
    assert nearer == {"a": [], "b": ["a"], "c": ["a", "b"]}


def test_a_part_found_on_few_frames_is_left_as_fitted(bar_clip, ctx) -> None:
    frames, transforms = bar_clip
    lost = np.ones(30, bool)
    lost[:12] = False  # found on 12 of 30 frames: below min_found 0.5
    given = BAR + 1.0
    tracks = tracks_of({"bar": given}, {"bar": transforms["bar"]}, {"bar": lost})
    refined, report = refine_outlines(frames, tracks, RefineParams())
    assert "bar" not in refined
    assert report["bar"] == {
        "refined": False,
        "frames": 12,
        "why": "found on 12 of 30 frames (needs 50% and at least 8)",
    }


def test_node_keeps_the_motions_and_rejects_tracks_of_another_clip(tmp_path, ctx) -> None:
    frames, transforms = render_scene(12, with_block=False, seed=2)
    folder = tmp_path / "bar"
    folder.mkdir()
    for t, f in enumerate(frames):
        cv2.imwrite(str(folder / f"{t:04d}.png"), f)
    video = Video(path=folder, fps=30.0, width=SIZE[0], height=SIZE[1], frame_count=12)
    tracks = tracks_of({"bar": BAR + 0.7}, {"bar": transforms["bar"]})
    out = run_snake_refine(ctx, RefineParams(), video=video, tracks=tracks)["tracks"]
    assert np.array_equal(out.transforms["bar"], tracks.transforms["bar"])
    assert out.meta["snake_refine"]["bar"]["refined"]
    assert polygon_iou(out.reference["bar"], BAR) > polygon_iou(tracks.reference["bar"], BAR)
    assert any("part 'bar': 12 frames" in line for line in ctx.logs), ctx.logs
    longer = tracks_of({"bar": BAR}, {"bar": np.concatenate([transforms["bar"]] * 2)})
    with pytest.raises(NodeError, match="the tracks cover frames 0..23, the video has 12"):
        run_snake_refine(ctx, RefineParams(), video=video, tracks=longer)
    other = tracks_of({"bar": BAR}, {"bar": transforms["bar"]})
    other.size = (320, 240)
    with pytest.raises(NodeError, match="made on a 320x240 clip, the video is 200x160"):
        run_snake_refine(ctx, RefineParams(), video=video, tracks=other)


FIGURES_60 = ("metronome", "pendulum", "contraption", "lamp", "walker")
# measured 20 Dec, snake.refine v2 (bench/snake_refine.py, seed 0): mean gain per figure
MEAN_GAIN = {
    "metronome": 0.004,
    "pendulum": 0.008,
    "contraption": 0.010,
    "lamp": 0.003,
    "walker": 0.014,
}


@pytest.fixture(scope="module")
def refined_synth(tmp_path_factory) -> dict[str, tuple[dict, dict]]:
    """Per figure: (IoU per part of snake.fit, of snake.fit + snake.refine) against the true
    frame-0 polygons; synth.figure 60 frames, 640x480, noise 3, h264, seed 0, as the pipelines
    run them (snake.fit, track.parts, snake.refine)."""
    from nodes import synth
    from nodes.snake import fit_contours
    from nodes.snake_params import SnakeParams
    from nodes.track import TrackParams, track_parts

    out = {}
    for figure in FIGURES_60:
        params = synth.SynthParams(figure=figure, frames=60, noise_sigma=3.0, compression="h264")
        video, contours, truth = synth.synthesize(params, tmp_path_factory.mktemp(figure))
        polygons = fit_contours(video.frame(0), contours, SnakeParams())
        tracks = track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)
        refined, report = refine_outlines(video.frames(), tracks, RefineParams())
        assert set(refined) == set(polygons), report  # every part found on most frames
        world = {n: truth.world_polygons[n][0] for n in polygons}
        out[figure] = (
            {n: polygon_iou(p, world[n]) for n, p in polygons.items()},
            {n: polygon_iou(refined[n], world[n]) for n in polygons},
        )
    return out


@pytest.mark.slow
@pytest.mark.parametrize("figure", FIGURES_60)
def test_synth_figures_refined_by_motion(refined_synth, figure: str) -> None:
    """Every part's IoU rises or falls by at most 0.01, and the mean rises by at least 0.6 x the
    measured gain (MEAN_GAIN; three parts fall: the walker's upper arm -0.005 and far shin
    -0.002, the lamp's link2 -0.003; docs/snake.md "Refined by motion")."""
    fitted, refined = refined_synth[figure]
    gains = {n: refined[n] - fitted[n] for n in fitted}
    assert min(gains.values()) >= -0.01, gains
    assert np.mean(list(gains.values())) >= 0.6 * MEAN_GAIN[figure], gains


@pytest.mark.slow
def test_synth_figures_on_60_frame_clips_meet_the_bound(refined_synth) -> None:
    """The issue's bound (IoU >= 0.90 per part) on the pipelines' outlines of 60-frame clips,
    every part of the five figures: measured 0.904 (the walker's forearm, 0.857 fitted: snake.fit
    takes edges 3-6 px outside both its ends, which snake.refine v2 cuts off; v1, which used no
    shift over 1.5 px, left it at 0.871) to 0.992. On seeds 1-4 (bench/snake_refine.py) the
    least is 0.910 (lamp seed 3 link2)."""
    for figure, (_fitted, refined) in refined_synth.items():
        for name, iou in refined.items():
            assert iou >= 0.90, (figure, name, iou)
