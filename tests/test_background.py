"""background.plate and sprites.extract against the exact truth of a rendered two-part clip."""

from __future__ import annotations

import numpy as np
import pytest

from engine.registry import NodeError
from nodes.background import (
    choose_plate_rows,
    cover_mask,
    extract_sprites,
    fill_polygons,
    masked_median,
    plate_from_polygons,
    run_plate,
    run_sprites,
)
from nodes.kinematics import forward_kinematics, world_transforms
from nodes.types import PartTracks
from tests.render_clip import ARM, BODY, arm_texture, body_texture, make_clip


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return make_clip(tmp_path_factory.mktemp("clip"), frames=30)


def test_masked_median_is_the_median_of_valid_samples():
    rng = np.random.default_rng(0)
    samples = rng.integers(0, 256, (9, 7, 5, 3), dtype=np.uint8)
    valid = rng.random((9, 7, 5)) < 0.6
    valid[:, 0, 0] = False
    median, count = masked_median(samples, valid)
    assert (count == valid.sum(0)).all()
    for y in range(7):
        for x in range(5):
            vals = samples[valid[:, y, x], y, x]
            if len(vals) == 0:
                assert (median[y, x] == 0).all()
                continue
            expect = np.sort(vals, axis=0)[(len(vals) - 1) // 2]
            assert (median[y, x] == expect).all()


def test_overlapping_polygons_fill_as_a_union():
    a = np.array([[2, 2], [12, 2], [12, 12], [2, 12]], float)
    mask = fill_polygons((20, 20), [a, a + 4])
    assert mask[8, 8] == 255  # inside both: a single fillPoly call would leave a hole here
    assert (mask > 0).sum() == 11 * 11 * 2 - 7 * 7


def test_plate_matches_the_true_background_where_it_is_ever_seen(clip):
    video, doll, pose, bg = clip
    polygons = forward_kinematics(doll, pose)
    plate, info = plate_from_polygons(video, polygons, 0, margin_px=3)
    shape = bg.shape[:2]
    seen = np.zeros(shape, bool)
    for r in range(len(pose)):
        seen |= ~cover_mask(shape, polygons, r, 3)
    err = np.abs(plate.astype(float) - bg.astype(float)).max(2)
    # the codec alone (H.264, yuv420p) is this far from the true background on one frame
    free0 = ~cover_mask(shape, polygons, 0, 3)
    codec = np.abs(video.frame(0).astype(float) - bg.astype(float)).max(2)[free0].mean()
    assert err[seen].mean() < codec + 0.5, (err[seen].mean(), codec)
    assert np.percentile(err[seen], 99.5) < 12
    # and against the decoded pixels themselves the plate is nearly exact
    decoded = np.abs(plate.astype(float) - video.frame(0).astype(float)).max(2)
    assert decoded[free0].mean() < 1.0
    # the static body is never uncovered: that area (and only about that) is inpainted
    body_area = cv2_area(BODY)
    assert info["inpainted_fraction"] * bg.shape[0] * bg.shape[1] < 1.3 * body_area + 2000
    # inpainted pixels stay plausible: within the range of the background's colours
    never = ~seen
    assert never.any()
    lo, hi = bg.reshape(-1, 3).min(0), bg.reshape(-1, 3).max(0)
    assert ((plate[never] >= lo - 5) & (plate[never] <= hi + 5)).all()


def cv2_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def test_extra_plate_frames_uncover_what_the_even_sample_misses():
    # a part that sits still except for a brief excursion the even sample skips
    T = 50
    square = np.array([[40, 40], [80, 40], [80, 80], [40, 80]], float)
    poly = np.repeat(square[None], T, 0)
    poly[23] += 60
    rows = choose_plate_rows({"p": poly}, (120, 160), max_frames=5, extra_frames=3, margin_px=2)
    assert 23 in rows


def test_sprites_match_the_part_textures(clip):
    video, doll, pose, _ = clip
    sprites, info = extract_sprites(video, doll, pose)
    assert info["arm"]["coverage"] == 1.0
    assert info["body"]["coverage"] > 0.9  # the arm always hides the pivot area
    for name in ("arm", "body"):
        err, inner = texture_error(sprites[name], name)
        assert np.median(err[inner]) < 6, (name, np.median(err[inner]))
        rgba = sprites[name]["rgba"]
        assert rgba[..., 3][inner].min() == 255
        assert rgba[0, 0, 3] == 0  # outside the outline: transparent


def texture_error(sprite: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Per texel, the largest channel difference from the part's true texture (grey levels), and
    the texels to judge: 2 px inside the outline and, on the arm, 2 px from the checker's colour
    edges (compression blurs them; yuv420p halves chroma)."""
    from nodes.background import dilate

    poly, tex = {"arm": (ARM, lambda loc: arm_texture(loc, False)), "body": (BODY, body_texture)}[
        name
    ]
    rgba, origin = sprite["rgba"], np.array(sprite["origin"])
    h, w = rgba.shape[:2]
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    local = np.stack([uu - origin[0], vv - origin[1]], -1).astype(float)
    inner = fill_polygons((h, w), [poly + origin]) > 0
    inner &= ~(dilate((~inner).astype(np.uint8) * 255, 2) > 0)
    if name == "arm":
        inner &= np.minimum(local % 6, 6 - local % 6).min(-1) >= 2
    return np.abs(rgba[..., :3].astype(float) - tex(local)).max(2), inner


def test_sprites_skip_a_still_frame_whose_pose_is_off(clip):
    """The arm's least-moving row given a pose 9 deg off (as a tracker may be where a limb turns
    back): its texels disagree with the first row's, so the sprite comes from another frame and
    still matches the texture (the least-moving rule alone took that row)."""
    from nodes.background import part_speed

    video, doll, pose, _ = clip
    still = int(np.argmin(part_speed(forward_kinematics(doll, pose)["arm"])[1:-1])) + 1
    values = pose.values.copy()
    values[still, pose.columns.index("arm.theta")] += np.radians(9.0)
    off = pose.with_values(values)
    assert np.argmin(part_speed(forward_kinematics(doll, off)["arm"])[1:-1]) + 1 == still
    sprites, info = extract_sprites(video, doll, off)
    assert still not in info["arm"]["rows"], info["arm"]
    err, inner = texture_error(sprites["arm"], "arm")
    assert np.median(err[inner]) < 6, np.median(err[inner])


def test_plate_node_accepts_tracks_or_doll_and_pose(clip, ctx):
    video, doll, pose, _ = clip
    from nodes.background import PlateParams

    via_doll = run_plate(ctx, PlateParams(), video, doll=doll, pose=pose)["image"].pixels
    world = world_transforms(doll, pose.values, pose.columns)
    transforms = {}
    for part in doll.parts:
        R, t = world[part.name]
        R0inv = R[0].T
        A = np.zeros((len(pose), 2, 3))
        A[:, :, :2] = R @ R0inv
        A[:, :, 2] = t - np.einsum("tij,j->ti", R @ R0inv, t[0])
        transforms[part.name] = A
    polys = forward_kinematics(doll, pose)
    T = len(pose)
    tracks = PartTracks(
        names=doll.names,
        reference={n: polys[n][0] for n in doll.names},
        transforms=transforms,
        inliers={n: np.full(T, 50) for n in doll.names},
        confidence={n: np.ones(T) for n in doll.names},
        lost={n: np.zeros(T, bool) for n in doll.names},
        occlusion=np.array([[0, 0], [10, 0]]),
        fps=pose.fps,
        size=(video.width, video.height),
    )
    via_tracks = run_plate(ctx, PlateParams(), video, tracks=tracks)["image"].pixels
    assert np.abs(via_doll.astype(int) - via_tracks.astype(int)).max() <= 1
    with pytest.raises(NodeError, match="wire either"):
        run_plate(ctx, PlateParams(), video)


def test_sprite_node_rejects_a_pose_longer_than_the_clip(clip, ctx):
    video, doll, pose, _ = clip
    from nodes.background import SpriteParams

    longer = pose.with_values(np.vstack([pose.values, pose.values]))
    with pytest.raises(NodeError, match="has 30 frames"):
        run_sprites(ctx, SpriteParams(), video, doll, longer)
    out = run_sprites(ctx, SpriteParams(), video, doll, pose)["sprites"]
    assert set(out.parts) == {"body", "arm"}
    assert out.meta["parts"]["arm"]["coverage"] == 1.0


def test_a_too_wide_outline_is_matted_back_to_the_part(clip):
    """An outline 4 px too wide each side (as a rough tracker outline is): the rim it takes in
    shows whatever is behind, which changes as the part swings, so the sprite's alpha drops it."""
    video, doll, pose, _ = clip
    from nodes.kinematics import Doll, Part

    wide_arm = ARM + np.array([[-4, -4], [4, -4], [4, 4], [-4, 4]])
    wide = Doll(
        [doll.parts[0], Part("arm", "body", wide_arm, doll.parts[1].pivot, depth=0)], doll.fps
    )
    sprites, info = extract_sprites(video, wide, pose, matte_frames=12)
    s = sprites["arm"]
    rgba, origin = s["rgba"], np.array(s["origin"])
    h, w = rgba.shape[:2]
    true_inside = fill_polygons((h, w), [ARM + origin]) > 0
    wide_inside = fill_polygons((h, w), [wide_arm + origin]) > 0
    from nodes.background import dilate

    rim = wide_inside & ~(dilate(true_inside.astype(np.uint8) * 255, 1) > 0)
    # the pivot end barely moves (what is behind it hardly changes): judge the swinging half
    far = np.arange(h)[:, None] - origin[1] > 50
    matted = (rgba[..., 3][rim & far] < 128).mean()
    core = true_inside & ~(dilate((~true_inside).astype(np.uint8) * 255, 1) > 0)
    kept = (rgba[..., 3][core] == 255).mean()
    print(f"rim matted {matted:.3f}, core kept {kept:.3f}")
    assert matted > 0.4  # half the rim: a heuristic, off by default (matte_frames=0)
    assert kept > 0.95
    assert 0.1 < info["arm"]["matted_fraction"] < 0.5


def test_sprite_node_leaves_out_the_wall_a_wide_outline_holds(clip, ctx):
    """The arm outlined 4 px too wide each side, with the clean plate wired in: the rim texels
    that show the background on their frame (not the body behind the arm) are left out of the
    alpha, the arm's own texels kept; a plate of another size is refused, naming both. Measured
    25 Dec: 78% of the rim left out at the hand's end (it swings clear of the body), the core
    all kept; without the plate none."""
    from nodes.background import SpriteParams, dilate
    from nodes.kinematics import Doll, Part
    from nodes.types import Image

    video, doll, pose, bg = clip
    wide_arm = ARM + np.array([[-4, -4], [4, -4], [4, 4], [-4, 4]])
    wide = Doll(
        [doll.parts[0], Part("arm", "body", wide_arm, doll.parts[1].pivot, depth=0)], doll.fps
    )
    out = run_sprites(ctx, SpriteParams(), video, wide, pose, plate=Image(bg))["sprites"]
    plain = run_sprites(ctx, SpriteParams(), video, wide, pose)["sprites"]
    rgba, origin = out.parts["arm"]["rgba"], np.array(out.parts["arm"]["origin"])
    h, w = rgba.shape[:2]
    true_inside = fill_polygons((h, w), [ARM + origin]) > 0
    wide_inside = fill_polygons((h, w), [wide_arm + origin]) > 0
    rim = wide_inside & ~(dilate(true_inside.astype(np.uint8) * 255, 1) > 0)
    core = true_inside & ~(dilate((~true_inside).astype(np.uint8) * 255, 1) > 0)
    far = np.arange(h)[:, None] - origin[1] > 70  # the hand's end, clear of the body
    left_out = (rgba[..., 3][rim & far] < 128).mean()
    assert left_out > 0.6
    assert (rgba[..., 3][core] == 255).mean() > 0.98
    assert plain.meta["parts"]["arm"]["wall_fraction"] == 0.0
    assert (plain.parts["arm"]["rgba"][..., 3][rim] < 128).mean() < 0.05
    with pytest.raises(NodeError, match="plate is 160x120 but video"):
        run_sprites(ctx, SpriteParams(), video, wide, pose, plate=Image(bg[::2, ::2]))
