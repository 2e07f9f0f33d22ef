"""render.video: identity fidelity, no gaps, strokes by depth, deformation, node outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.registry import NodeError
from nodes.background import dilate, extract_sprites, fill_polygons, plate_from_polygons
from nodes.kinematics import forward_kinematics, world_points
from nodes.render import render_clip, run_render
from nodes.render_params import RenderParams
from nodes.render_sprites import PartDeformation
from nodes.types import Deformation, Image, Overlay, Sprites
from nodes.video import Video, probe
from tests.render_clip import SENTINEL_BGR, make_clip


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / max(mse, 1e-12)))


def open_video(path: Path) -> Video:
    fps, w, h, n = probe(path)
    return Video(Path(path), fps, w, h, n)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return make_clip(tmp_path_factory.mktemp("clip"), frames=24)


@pytest.fixture(scope="module")
def sentinel_clip(tmp_path_factory):
    return make_clip(tmp_path_factory.mktemp("sentinel"), frames=24, sentinel=True)


def moved_pose(pose):
    """The arm swung the other way and further: it leaves every place it was in the source."""
    values = pose.values.copy()
    values[:, 3] = -1.3 * pose.values[:, 3] + 0.35
    return pose.with_values(values)


@pytest.mark.parametrize("full_redraw", [False, True])
def test_unchanged_pose_reproduces_the_input_on_every_frame(clip, tmp_path, full_redraw):
    video, doll, pose, _ = clip
    out = tmp_path / "same.mp4"
    stats = render_clip(video, doll, pose, pose, out, full_redraw=full_redraw)
    rendered = open_video(out)
    assert rendered.frame_count == video.frame_count
    scores = [psnr(a, b) for a, b in zip(video.frames(), rendered.frames(), strict=True)]
    assert min(scores) >= 30.0, scores
    if full_redraw:  # every part redrawn from its sprite over the plate
        assert stats["rerendered_frames"] == len(pose)
    else:
        assert stats["rerendered_frames"] == 0


def test_a_moved_part_leaves_no_gap_and_no_trace(sentinel_clip, tmp_path):
    video, doll, pose, bg = sentinel_clip
    new = moved_pose(pose)
    out = tmp_path / "moved.mp4"
    render_clip(video, doll, new, pose, out, crf=12)
    rendered = open_video(out)
    new_polys = forward_kinematics(doll, new)
    old_polys = forward_kinematics(doll, pose)
    shape = (video.height, video.width)
    worst_outside, worst_black, inside_fraction = 0, 0, []
    for r, frame in enumerate(rendered.frames()):
        f = frame.astype(int)
        magenta = (f[..., 0] > 180) & (f[..., 1] < 90) & (f[..., 2] > 180)
        arm_now = fill_polygons(shape, [new_polys["arm"][r]])
        outside = ~(dilate(arm_now, 2) > 0)
        worst_outside = max(worst_outside, int((magenta & outside).sum()))
        worst_black = max(worst_black, int((f.max(2) < 30).sum()))
        core = ~(dilate(255 - arm_now, 2) > 0)
        inside_fraction.append(magenta[core].mean())
        # where the arm was and is no longer, the plate / body shows (not the sentinel)
        was = fill_polygons(shape, [old_polys["arm"][r]]) > 0
        assert not (magenta & was & outside).any()
    assert worst_outside == 0, f"{worst_outside} sentinel pixels left outside the moved arm"
    assert worst_black == 0, f"{worst_black} black (hole) pixels"
    assert min(inside_fraction) > 0.97


def test_moved_part_pixels_match_truth_rendering(clip, tmp_path):
    """The arm drawn at the new pose matches the same clip rendered at that pose directly."""
    from tests.render_clip import render_truth_frame

    video, doll, pose, bg = clip
    new = moved_pose(pose)
    out = tmp_path / "moved.mp4"
    render_clip(video, doll, new, pose, out, crf=12)
    scores = [
        psnr(frame, render_truth_frame(doll, new, r, bg))
        for r, frame in enumerate(open_video(out).frames())
    ]
    # away from the parts the plate is the codec-level copy of the background; the body under
    # the old arm and the moved arm come from sprites
    assert min(scores) >= 28.0, scores


def stroke_overlay(points: np.ndarray, depth: int, frames: int, color=(0, 255, 0)) -> Overlay:
    n = len(points)
    return Overlay(
        kind="test",
        points=np.tile(points, (frames, 1)),
        offsets=np.arange(frames + 1) * n,
        frame=np.arange(frames),
        depth=np.full(frames, depth),
        width=np.full(frames * n, 5.0),
        alpha=np.ones(frames * n),
        color=np.tile(np.array(color, float), (frames, 1)),
        filled=np.zeros(frames, bool),
        meta={"start_frame": 0},
    )


def test_strokes_are_hidden_by_nearer_parts_only(clip, tmp_path):
    video, doll, pose, _ = clip
    polys = forward_kinematics(doll, pose)
    # a horizontal stroke across the body and arm at the arm's depth: drawn just before the arm
    # (so over the farther body, under the arm)
    y = float(world_points(doll, pose, "arm", np.array([[0.0, 40.0]]))[0, 0, 1])
    line = np.array([[20.0, y], [300.0, y]])
    out = tmp_path / "stroke.mp4"
    render_clip(video, doll, pose, pose, out, overlays=[stroke_overlay(line, 0, len(pose))], crf=12)
    shape = (video.height, video.width)
    for r, frame in enumerate(open_video(out).frames()):
        f = frame.astype(int)
        arm = fill_polygons(shape, [polys["arm"][r]])
        arm_core = ~(dilate(255 - arm, 2) > 0)
        row = np.zeros(shape, bool)
        row[int(round(y)) - 1 : int(round(y)) + 2, 25:295] = True
        green = (f[..., 1] > 200) & (f[..., 0] < 80) & (f[..., 2] < 80)
        assert green[row & ~(dilate(arm, 3) > 0)].mean() > 0.95  # drawn over background and body
        assert not green[row & arm_core].any()  # hidden behind the nearer arm
    # at the body's depth the body hides it too; in front of everything (depth -1) it crosses
    # the arm
    out1 = tmp_path / "behind.mp4"
    render_clip(video, doll, pose, pose, out1, overlays=[stroke_overlay(line, 1, len(pose))])
    f = open_video(out1).frame(5).astype(int)
    body = fill_polygons(shape, [polys["body"][5]])
    body_core = ~(dilate(255 - body, 2) > 0)
    row = np.zeros(shape, bool)
    row[int(round(y)), 25:295] = True
    green = (f[..., 1] > 200) & (f[..., 0] < 80) & (f[..., 2] < 80)
    assert not green[row & body_core].any()
    assert green[row & ~(dilate(body, 3) > 0)].mean() > 0.95
    out2 = tmp_path / "front.mp4"
    render_clip(video, doll, pose, pose, out2, overlays=[stroke_overlay(line, -1, len(pose))])
    f = open_video(out2).frame(5).astype(int)
    arm = fill_polygons(shape, [polys["arm"][5]])
    arm_core = ~(dilate(255 - arm, 2) > 0)
    row = np.zeros(shape, bool)
    row[int(round(y)), :] = True
    green = (f[..., 1] > 200) & (f[..., 0] < 80) & (f[..., 2] < 80)
    assert green[row & arm_core].mean() > 0.9


def test_stroke_width_and_alpha_follow_the_points(tmp_path):
    from nodes.render_strokes import Stroke, stroke_coverage

    pts = np.array([[10.0, 20.0], [110.0, 20.0]])
    s = Stroke(pts, np.array([2.0, 10.0]), np.array([1.0, 0.5]), np.zeros(3), False, 0)
    cov = stroke_coverage(s, 0, 0, 120, 40)
    near, far = cov[:, 15], cov[:, 105]
    assert 1.5 < near.sum() < 3.5  # ~2 px wide at full alpha
    assert near.max() > 0.95
    assert 8 * 0.45 < far.sum() < 10.5 * 0.6  # ~10 px wide at ~half alpha
    assert 0.45 < far.max() < 0.65


def test_bend_moves_the_tip_by_the_bend_amount(sentinel_clip, tmp_path):
    video, doll, pose, _ = sentinel_clip
    T = len(pose)
    bend = 12.0
    deformation = Deformation(
        parts={
            "arm": {
                "axis": np.array([0.0, 1.0]),
                "length": 100.0,
                "bend": np.full(T, bend),
                "affine": np.tile(np.array([[1.0, 0, 0], [0, 1.0, 0]]), (T, 1, 1)),
            }
        }
    )
    out = tmp_path / "bent.mp4"
    render_clip(video, doll, pose, pose, out, deformation=deformation, crf=12)
    r = 0  # arm hangs straight down at row 0: the normal (-a_y, a_x) = (-1, 0) points left
    frame = open_video(out).frame(r).astype(int)
    magenta = (frame[..., 0] > 180) & (frame[..., 1] < 90) & (frame[..., 2] > 180)
    tip = world_points(doll, pose, "arm", np.array([[0.0, 100.0]]))[r, 0]
    pivot = world_points(doll, pose, "arm", np.array([[0.0, 0.0]]))[r, 0]
    for s, expect in ((100.0, bend), (50.0, bend / 4)):
        y = int(round(pivot[1] + s))
        xs = np.nonzero(magenta[y])[0]
        centre = 0.5 * (xs.min() + xs.max())
        assert abs((tip[0] - centre) - expect) < 1.0, (s, tip[0] - centre, expect)
    d = PartDeformation(np.array([0.0, 1.0]), 100.0, bend, np.array([[1.1, 0.2, 3], [0, 0.9, -2]]))
    p = np.random.default_rng(1).uniform(-50, 50, (20, 2))
    assert np.abs(d.inverse(d.forward(p)) - p).max() < 1e-9


def test_render_node_writes_every_output(clip, ctx, tmp_path):
    video, doll, pose, _ = clip
    polys = forward_kinematics(doll, pose)
    plate, _ = plate_from_polygons(video, polys, 0)
    sprites, info = extract_sprites(video, doll, pose)
    params = RenderParams(
        path=str(tmp_path / "out" / "render.mp4"),
        side_by_side=str(tmp_path / "out" / "sbs.mp4"),
        contact_sheet=str(tmp_path / "out" / "sheet.png"),
        contact_frames=6,
    )
    result = run_render(
        ctx,
        params,
        video,
        doll,
        moved_pose(pose),
        pose,
        plate=Image(plate),
        sprites=Sprites(sprites, {"parts": info}),
    )["video"]
    assert result.owned and result.path.parent == ctx.workdir
    assert result.frame_count == len(pose)
    user = open_video(Path(params.path))
    assert (user.width, user.height, user.frame_count) == (video.width, video.height, len(pose))
    sbs = open_video(Path(params.side_by_side))
    assert (sbs.width, sbs.height) == (2 * video.width, video.height)
    import cv2

    sheet = cv2.imread(params.contact_sheet)
    assert sheet is not None and sheet.shape[1] > 4 * min(320, video.width)
    leftovers = [p.name for p in (tmp_path / "out").iterdir() if p.name.startswith(".cuegraph")]
    assert not leftovers


def test_render_rejects_poses_outside_the_clip(clip, tmp_path):
    video, doll, pose, _ = clip
    longer = pose.with_values(np.vstack([pose.values, pose.values]))
    with pytest.raises(NodeError, match="has 24 frames"):
        render_clip(video, doll, longer, pose, tmp_path / "x.mp4")
    short_source = pose.with_values(pose.values[:10])
    with pytest.raises(NodeError, match="source_pose"):
        render_clip(video, doll, moved_pose(pose), short_source, tmp_path / "y.mp4")
    assert SENTINEL_BGR == (255, 0, 255)


def test_bend_agrees_with_the_deform_modules_mapping():
    deform = pytest.importorskip("nodes.deform", reason="nodes/deform.py not landed")
    rng = np.random.default_rng(4)
    part = {
        "axis": np.array([0.6, 0.8]),
        "length": 80.0,
        "bend": np.array([0.0, 9.0]),
        "affine": np.array([np.eye(2, 3), [[1.2, 0.1, 2.0], [0.0, 0.8, -1.0]]]),
    }
    pts = rng.uniform(-40, 90, (30, 2))
    ours = PartDeformation(part["axis"], part["length"], 9.0, part["affine"][1]).forward(pts)
    assert np.abs(ours - deform.deform_points(pts, part, 1)).max() < 1e-9


def test_real_clip_bauble_moved_leaves_no_trace(shared_data, tmp_path):
    """Real footage (red bauble on a white wall): a one-part doll from colour segmentation, the
    bob rendered mirrored left-right; nothing red or dark may remain where it was."""
    from nodes.kinematics import Doll, Part, PoseTrajectory

    path = shared_data / "pendulum_bauble" / "pendulum_bauble.mp4"
    fps, w, h, _ = probe(path)
    video = Video(path, fps, w, h, 45)

    def red(frame):
        f = frame.astype(int)
        return (f[..., 2] > 110) & (f[..., 2] - f[..., 1] > 50) & (f[..., 2] - f[..., 0] > 50)

    def bob(frame):  # the bauble, its dark shading and its cap: whatever is not the pale wall
        f = frame.astype(int)
        return red(frame) | (f.mean(2) < 120) | (f[..., 2] - f[..., 1] > 40)

    centres, radii = [], []
    for frame in video.frames():
        ys, xs = np.nonzero(bob(frame))
        centres.append([xs.mean(), ys.mean()])
        radii.append(np.sqrt(len(xs) / np.pi))
    centres = np.array(centres)
    radius = float(np.max(radii)) + 6  # motion blur, the cap on top, compression
    angles = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    circle = np.stack([np.cos(angles), np.sin(angles)], 1) * radius + [0.0, -3.0]
    doll = Doll([Part("bob", None, circle, None, depth=0)], fps)
    source = PoseTrajectory(doll.pose_columns(), np.c_[centres, np.zeros(len(centres))], fps)
    mirrored = source.values.copy()
    mirrored[:, 0] = w - 1 - mirrored[:, 0]
    new = source.with_values(mirrored)
    out = tmp_path / "bauble.mp4"
    render_clip(video, doll, new, source, out, crf=16)
    new_polys = forward_kinematics(doll, new)["bob"]
    left_red, left_dark, kept = 0, 0, []
    rendered = open_video(out).frames()
    for r, (frame, original) in enumerate(zip(rendered, video.frames(), strict=True)):
        near_new = dilate(fill_polygons((h, w), [new_polys[r]]), 3) > 0
        grey = frame.astype(int).mean(2)
        left_red = max(left_red, int((red(frame) & ~near_new).sum()))
        left_dark = max(left_dark, int(((grey < 110) & ~near_new).sum()))
        # the source frame's own bauble (its blur, its light) carried to the new place
        kept.append(red(frame).sum() / red(original).sum())
    assert left_red <= 3, f"{left_red} red pixels left outside the moved bauble"
    assert left_dark <= 3, f"{left_dark} dark pixels left outside the moved bauble"
    # the whole bauble, at its new place; its reddish fringe mixes with the new place's wall
    # (measured 25 Dec: 0.900-0.984; 0.911-0.989 before the wall inside the circle was left out)
    assert 0.88 < min(kept) and max(kept) < 1.1, kept


def test_moved_part_keeps_the_footages_light_with_live_texture(tmp_path):
    """Flickering light: a moved part drawn from the current frame's own pixels follows the
    flicker; drawn from the sprite (one frame's light) it would not."""
    from nodes.kinematics import world_points
    from nodes.render_frame import CompositeSettings
    from nodes.video import VideoWriter
    from tests.render_clip import background, render_truth_frame, swing_pose, two_part_doll

    W, H, T = 320, 240, 16
    doll = two_part_doll(centre=(W / 2, H * 0.42))
    pose = swing_pose(doll, T)
    bg = background(W, H)
    gain = 1 + 0.2 * np.sin(np.arange(T) * 1.3)
    path = tmp_path / "flicker.mp4"
    with VideoWriter(path, doll.fps, W, H, crf=12) as writer:
        for r in range(T):
            f = render_truth_frame(doll, pose, r, bg).astype(float) * gain[r]
            writer.write(np.clip(f, 0, 255).astype(np.uint8))
    video = Video(path, doll.fps, W, H, T)
    new = moved_pose(pose)
    errors = {}
    for live in (True, False):
        out = tmp_path / f"live{live}.mp4"
        render_clip(video, doll, new, pose, out, settings=CompositeSettings(live_texture=live))
        err = []
        for r, frame in enumerate(open_video(out).frames()):
            expect = np.clip(render_truth_frame(doll, new, r, bg).astype(float) * gain[r], 0, 255)
            # a patch on the arm, 60-90 px from the pivot
            pts = world_points(
                doll, new, "arm", np.array([[x, y] for x in (-4, 0, 4) for y in range(60, 91, 5)])
            )[r]
            xy = np.round(pts).astype(int)
            got = frame[xy[:, 1], xy[:, 0]].astype(float)
            err.append(np.abs(got.mean(0) - expect[xy[:, 1], xy[:, 0]].mean(0)).max())
        errors[live] = float(np.mean(err))
    # resampling a rotated 6 px checker alone costs ~10 grey levels on these 21 points
    assert errors[True] < 14.0, errors
    assert errors[True] < 0.5 * errors[False], errors


def test_a_pose_starting_later_in_the_clip_renders_those_frames(clip, tmp_path):
    from nodes.kinematics import PoseTrajectory
    from tests.render_clip import render_truth_frame

    video, doll, pose, bg = clip
    part = PoseTrajectory(pose.columns, pose.values[6:18], pose.fps, start_frame=6)
    moved = moved_pose(part)
    moved.start_frame = 6
    out = tmp_path / "later.mp4"
    stats = render_clip(video, doll, part, part, out)
    assert stats["frames"] == 12
    scores = [
        psnr(a, b) for a, b in zip(video.frames(6, 18), open_video(out).frames(), strict=True)
    ]
    assert min(scores) >= 30.0
    out2 = tmp_path / "later-moved.mp4"
    render_clip(video, doll, moved, pose, out2)  # source pose covers the whole clip
    first = open_video(out2).frame(0).astype(float)
    arm = fill_polygons((video.height, video.width), [forward_kinematics(doll, moved)["arm"][0]])
    core = ~(dilate(255 - arm, 2) > 0)
    # output frame 0 is clip frame 6 with the arm where row 0 of the moved pose puts it
    right = np.abs(first[core] - render_truth_frame(doll, moved, 0, bg)[core].astype(float))
    wrong = np.abs(first[core] - render_truth_frame(doll, moved, 6, bg)[core].astype(float))
    assert right.mean() < 20  # a resampled, chroma-subsampled checker
    assert right.mean() < 0.6 * wrong.mean(), (right.mean(), wrong.mean())
    with pytest.raises(NodeError, match="source_pose"):
        render_clip(video, doll, pose, part, tmp_path / "bad.mp4")


def test_real_bauble_moved_keeps_no_outline_of_another_frame(shared_data, tmp_path):
    """Real footage, the doll metronome.yaml renders (drawn polygon, FAST_BOB, the arc's pivot)
    swung 0.04 rad further: the 1-4 px around the moved bauble's red body differ from the clean
    plate no more than around the source's own bauble. Its outline is drawn ~2 px loose, so the
    wall at the polygon's edge comes along; from the current frame it matches the wall nearby,
    from the sprite's frame (the far, darker side of the wall) it drew a dark ring. Measured 25
    Dec (per frame the 90th percentile of |frame - plate| over the ring): median 38-39 grey
    levels against the source's 35, 18-24 of 305 frames more than 15 worse (24 since the wall in
    the outline is left out, which this ring barely sees: the bauble moves 60 px along a gentle
    wall gradient); with the edge's outer px from the sprite (before): median 86, 233 frames."""
    from nodes.doll import DollParams, build_doll
    from nodes.kinematics import PoseTrajectory
    from tests.test_real_footage import FAST_BOB, recover_bauble, red_mask

    video, _, tracks, graph = recover_bauble(shared_data, **FAST_BOB)
    doll, source, _ = build_doll(tracks, graph, DollParams())
    values = source.values.copy()
    values[:, source.columns.index("bob.theta")] += 0.04  # ~60 px along the arc
    new = PoseTrajectory(source.columns, values, source.fps)
    plate, _ = plate_from_polygons(video, forward_kinematics(doll, source), 0)
    out = tmp_path / "swung.mp4"
    render_clip(video, doll, new, source, out, plate=plate, crf=16)

    def ring_difference(frame: np.ndarray) -> float:
        red = red_mask(frame).astype(np.uint8) * 255
        ring = (dilate(red, 4) > 0) & ~(dilate(red, 1) > 0)
        ring[: int(np.percentile(np.nonzero(red)[0], 5)) + 2] = False  # the cap is not red
        return float(np.percentile(np.abs(frame.astype(float) - plate).max(2)[ring], 90))

    rendered = np.array([ring_difference(f) for f in open_video(out).frames()])
    own = np.array([ring_difference(f) for f in video.frames()])
    assert len(rendered) == len(own) == len(source)
    assert np.median(rendered) <= np.median(own) + 8, (np.median(rendered), np.median(own))
    assert (rendered > own + 15).mean() <= 0.1, int((rendered > own + 15).sum())


@pytest.mark.parametrize("full_redraw", [False, True])
def test_loose_outline_rim_shows_the_new_places_background(tmp_path, full_redraw):
    """A disc outlined 5 px loose (as drawn by hand) over a wall that brightens 0.6 grey levels
    per px to the right, moved 60 px right: the band 2-5 px outside the disc, inside its outline,
    shows the new place's wall, as rendered directly, not the wall carried from the old place
    (36 grey levels darker); also when the disc is drawn from its sprite (``full_redraw``), whose
    rim holds the wall of the sprite's frame. Measured 25 Dec, mean |error| (largest channel)
    over the band per frame: 7.8-9.1 (live pixels) and 9.3-10.6 (sprite); carrying the wall
    (before): 43.9-45.3 and 44.4-50.4."""
    from nodes.background import erode
    from nodes.kinematics import Doll, Part, PoseTrajectory
    from nodes.video import VideoWriter

    W, H, T = 320, 160, 6
    x = np.arange(W, dtype=np.float64)[None, :, None]
    wall = np.broadcast_to(40 + 0.6 * x, (H, W, 3))
    disc_r, centre0 = 20.0, np.array([100.0, 80.0])

    def frame_at(cx: float) -> np.ndarray:
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
        inside = np.clip(disc_r + 0.5 - np.hypot(xx - cx, yy - centre0[1]), 0, 1)[..., None]
        red = np.array([40.0, 40.0, 220.0])
        return np.clip(np.round(wall * (1 - inside) + red * inside), 0, 255).astype(np.uint8)

    shifts = np.linspace(0, 10, T)  # the source moves a little, so the plate sees behind it
    path = tmp_path / "disc.mp4"
    with VideoWriter(path, 25.0, W, H, crf=12) as writer:
        for s in shifts:
            writer.write(frame_at(centre0[0] + s))
    video = Video(path, 25.0, W, H, T)
    angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    loose = np.stack([np.cos(angles), np.sin(angles)], 1) * (disc_r + 5)
    doll = Doll([Part("disc", None, loose, None, depth=0)], 25.0)
    source = PoseTrajectory(
        doll.pose_columns(), np.c_[centre0[0] + shifts, np.full(T, centre0[1]), np.zeros(T)], 25.0
    )
    values = source.values.copy()
    values[:, 0] += 60
    out = tmp_path / "moved.mp4"
    render_clip(
        video, doll, source.with_values(values), source, out, crf=12, full_redraw=full_redraw
    )
    errors = []
    for r, frame in enumerate(open_video(out).frames()):
        expect = frame_at(values[r, 0]).astype(float)
        outline = fill_polygons((H, W), [loose + values[r, :2]])
        disc = fill_polygons((H, W), [loose * (disc_r + 1) / (disc_r + 5) + values[r, :2]])
        rim = (erode(outline, 0.5) > 0) & ~(dilate(disc, 1.0) > 0)
        errors.append(np.abs(frame[rim].astype(float) - expect[rim]).max(1).mean())
    # the codec's own error on this wall is most of what is left
    assert max(errors) <= 15.0, np.round(errors, 1)


def test_plate_likeness_is_the_wall_reached_from_outside():
    """The wall matte's rule on a hand-made frame: inside the outline, the plate-like pixels that
    touch the outside through plate-like pixels count (soft, by grey difference), those walled
    in by the part's own pixels do not (a hole that shows the part's own wall-coloured paint),
    nor do any deeper than the band."""
    from nodes.background import PLATE_ALIKE, PLATE_UNLIKE, plate_likeness

    plate = np.full((60, 60, 3), 150, np.uint8)
    frame = plate.copy()
    frame[10:50, 10:50] = 20  # the part
    frame[12:16, 20:30] = 150  # wall-coloured paint within the band, walled in by the part
    frame[10:50, 44:50] = 150 + int((PLATE_ALIKE + PLATE_UNLIKE) / 2)  # a loose rim, half alike
    outline = np.zeros((60, 60), np.uint8)
    outline[10:50, 10:50] = 255
    alike = plate_likeness(frame, plate, outline, band_px=8.0)
    assert np.allclose(alike[20:40, 46:50], 0.5)  # the rim: half as like the wall
    assert np.all(alike[11:49, 11:44] == 0)  # the part, and the paint walled in by it
    assert np.all(alike[:5] == 1) and np.all(alike[55:] == 1)  # outside: the wall itself
    frame[10:50, 10:50] = 150  # all wall-like: only the outer 8 px count
    alike = plate_likeness(frame, plate, outline, band_px=8.0)
    assert np.all(alike[10:18, 10:50] == 1) and np.all(alike[19:41, 19:41] == 0)
