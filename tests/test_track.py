"""track.parts and the rigid fits: accuracy against exact truth, drift, depth votes, bad input.

Tracking alone is measured: the tracker is fed the TRUE frame-0 polygons, so snake error is not in
these numbers. Vertex error = RMS distance of the tracked polygon's vertices to the true ones; angle
error = tracked rotation since frame 0 minus the true rotation since frame 0.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.registry import NodeError
from nodes.depth_cues import first_frame_depth
from nodes.kalman import PoseKalman
from nodes.rigid import apply, fit_similarity, ransac_similarity, rotation_angle
from nodes.synth import SynthParams, synthesize
from nodes.track import TrackParams, run_track_parts, track_parts
from nodes.types import Contours
from tests.track_clips import (
    ClipPart,
    metronome_parts,
    rect,
    render_clip,
    rotation_about,
    transformed_polygons,
)


def true_motions(truth_polygon: np.ndarray, row: int) -> list[np.ndarray]:
    """(2, 3) rigid motion of a part's true polygon (T, K, 2) from ``row`` to every frame."""
    return [fit_similarity(truth_polygon[row], p, allow_scale=False) for p in truth_polygon]


def angle_errors(tracks, name: str, motions: list[np.ndarray]) -> np.ndarray:
    """(T,) tracked minus true rotation (deg) since the part's appearance row (its outline's
    row, where the tracked transform is exact); ``motions`` from ``true_motions`` at that row."""
    row = tracks.appearance_row(name)
    ang = np.unwrap([rotation_angle(A) for A in tracks.transforms[name]])
    true = np.unwrap([rotation_angle(A) for A in motions])
    return np.rad2deg((ang - ang[row]) - true)


def errors(tracks, truth_polygons: dict[str, np.ndarray], use: str = "found"):
    """Per part: (vertex error per frame px, angle error per frame deg), over frames not lost."""
    out = {}
    for name in tracks.names:
        tp = np.asarray(truth_polygons[name])
        verr = np.sqrt(np.mean(np.sum((tracks.polygons(name) - tp) ** 2, -1), -1))
        aerr = angle_errors(tracks, name, true_motions(tp, tracks.appearance_row(name)))
        keep = ~tracks.lost[name] if use == "found" else np.ones(len(verr), bool)
        out[name] = (verr[keep], aerr[keep])
    return out


def motion_errors(tracks, truth_polygons: dict[str, np.ndarray]):
    """Per part: (vertex error per frame px, angle error per frame deg) over frames not lost, for
    tracks of fitted outlines (whose vertices are not the truth's): the tracked polygon against
    its polygon on the appearance row carried by the true motion from that row."""
    out = {}
    for name in tracks.names:
        poly = tracks.polygons(name)
        row = tracks.appearance_row(name)
        motions = true_motions(np.asarray(truth_polygons[name]), row)
        carried = np.stack([apply(A, poly[row]) for A in motions])
        verr = np.sqrt(np.mean(np.sum((poly - carried) ** 2, -1), -1))
        keep = ~tracks.lost[name]
        out[name] = (verr[keep], angle_errors(tracks, name, motions)[keep])
    return out


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# --- rigid fits --------------------------------------------------------------------------------
def test_fit_similarity_recovers_three_point_motion_exactly():
    rng = np.random.default_rng(1)
    src = rng.uniform(0, 100, (3, 2))
    A = rotation_about(np.array([40.0, 30.0]), 0.7, (5.0, -3.0))
    A[:, :2] *= 1.1
    fit = fit_similarity(src, apply(A, src))
    assert np.abs(fit - A).max() < 1e-9
    rigid = fit_similarity(src, apply(rotation_about([0, 0], -0.3, (2, 2)), src), allow_scale=False)
    assert abs(rotation_angle(rigid) + 0.3) < 1e-9


def test_ransac_similarity_ignores_outliers():
    rng = np.random.default_rng(2)
    src = rng.uniform(0, 200, (60, 2))
    A = rotation_about(np.array([100.0, 100.0]), 0.2, (3.0, 1.0))
    dst = apply(A, src) + rng.normal(0, 0.2, src.shape)
    dst[:20] += rng.uniform(-40, 40, (20, 2))  # a third are wrong matches
    fit, inliers = ransac_similarity(src, dst, 1.0)
    assert inliers[20:].mean() > 0.95 and inliers[:20].mean() < 0.2
    assert np.abs(apply(fit, src) - apply(A, src)).max() < 0.3
    # the rigid model, from points given as a strided view (the complex view needs a copy)
    rigid, rigid_inliers = ransac_similarity(src.T.copy().T, dst[:, ::-1][:, ::-1], 1.0, False)
    assert rigid_inliers[20:].mean() > 0.95 and rigid_inliers[:20].mean() < 0.2
    assert abs(rotation_angle(rigid) - 0.2) < 0.01


def test_kalman_predicts_constant_acceleration():
    kalman = PoseKalman(np.full(4, 0.01), np.full(4, 0.01))
    kalman.reset(np.zeros(4))
    for t in range(1, 30):
        kalman.predict()
        kalman.update(np.array([0.5 * 0.2 * t * t, 3.0 * t, 0.01 * t, 0.0]))
    predicted = kalman.predict()
    t = 30
    assert abs(predicted[0] - 0.5 * 0.2 * t * t) < 0.05
    assert abs(predicted[1] - 3.0 * t) < 0.05


# --- accuracy on our own clip (independent of synth.figure) ------------------------------------
def test_metronome_clip_accuracy_and_depth(tmp_path):
    parts = metronome_parts()
    video, contours, truth = render_clip(tmp_path / "m.mp4", parts, 90)
    tracks = track_parts(video.frames(), contours.parts, TrackParams(), fps=video.fps)
    truth_polys = {p.name: transformed_polygons(p.polygon, truth[p.name]) for p in parts}
    err = errors(tracks, truth_polys, use="all")
    for name, (verr, aerr) in err.items():
        assert rms(verr) <= 1.0, (name, rms(verr))
        assert rms(aerr) <= 0.5, (name, rms(aerr))
        assert not tracks.lost[name].any()
    b, f = tracks.names.index("beater"), tracks.names.index("base")
    assert tracks.occlusion[b, f] > 10 * max(tracks.occlusion[f, b], 1)
    assert tracks.transforms["beater"].shape == (90, 2, 3)


# --- accuracy on synth.figure: 640x480, noise sigma 3, h264 -------------------------------------
SYNTH_BOUNDS = {  # figure: (frames, angle RMS deg, vertex RMS px)
    "metronome": (90, 0.5, 1.0),
    "contraption": (90, 0.5, 1.0),
    "lamp": (90, 0.5, 1.0),
    "walker": (90, 1.5, 2.5),
}


@pytest.fixture(scope="module")
def synth_tracks(tmp_path_factory):
    cache: dict[str, tuple] = {}

    def get(figure: str):
        if figure not in cache:
            frames = SYNTH_BOUNDS[figure][0]
            params = SynthParams(
                figure=figure,
                width=640,
                height=480,
                frames=frames,
                noise_sigma=3.0,
                compression="h264",
            )
            video, _rough, truth = synthesize(params, tmp_path_factory.mktemp(figure))
            polygons = {n: p[0] for n, p in truth.world_polygons.items()}
            tracks = track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)
            cache[figure] = (tracks, truth)
        return cache[figure]

    return get


@pytest.mark.parametrize("figure", ["metronome", "contraption", "lamp"])
def test_synth_rigid_figures_accuracy(synth_tracks, figure):
    tracks, truth = synth_tracks(figure)
    _frames, angle_bound, vertex_bound = SYNTH_BOUNDS[figure]
    err = errors(tracks, truth.world_polygons, use="all")
    for name, (verr, aerr) in err.items():
        assert not tracks.lost[name].any(), name
        assert rms(aerr) <= angle_bound, (figure, name, rms(aerr))
        assert rms(verr) <= vertex_bound, (figure, name, rms(verr))


def test_synth_walker_accuracy_where_found(synth_tracks):
    """The walker's far leg is half hidden behind the near one: it may be flagged lost while hidden
    (never tracked wrongly); wherever it is reported found, the walker bounds hold."""
    tracks, truth = synth_tracks("walker")
    _frames, angle_bound, vertex_bound = SYNTH_BOUNDS["walker"]
    err = errors(tracks, truth.world_polygons, use="found")
    for name, (verr, aerr) in err.items():
        assert rms(aerr) <= angle_bound, (name, rms(aerr))
        assert rms(verr) <= vertex_bound, (name, rms(verr))
        assert verr.max() <= 3 * vertex_bound, (name, verr.max())
        found = 1 - tracks.lost[name].mean()
        assert found >= (0.99 if not name.endswith("_far") else 0.6), (name, found)


def mocap_figure_params(shared_data, motion: str, seed: int = 0, **extra) -> SynthParams:
    """synth.figure's mocap figure driven by ``motion`` (a BVH file of ../shared/data's
    mocap_bandai) as the bvh tests render it: 60 frames, 640x480, noise 3."""
    return SynthParams(
        figure="bvh",
        width=640,
        height=480,
        frames=60,
        noise_sigma=3.0,
        bvh_path=str(shared_data / "mocap_bandai" / motion),
        seed=seed,
        **extra,
    )


def bvh_walker_params(shared_data, seed: int = 0, **extra) -> SynthParams:
    """synth.figure's mocap walker (the Bandai normal walk) as the bvh tests render it."""
    return mocap_figure_params(shared_data, "dataset-1_walk_normal_001.bvh", seed, **extra)


def bvh_walker_tracks(shared_data, tmp_path, seed: int = 0):
    """track.parts on the mocap walker (60 frames, 640x480, noise 3), fed the true polygons."""
    video, _rough, truth = synthesize(bvh_walker_params(shared_data, seed), tmp_path)
    polygons = {n: p[0] for n, p in truth.world_polygons.items()}
    return video, truth, track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)


def over_bounds(tracks, truth) -> dict[str, tuple[int, float, float]]:
    """Parts whose found frames miss the walker bounds: (frames found, angle RMS, vertex RMS)."""
    _frames, angle_bound, vertex_bound = SYNTH_BOUNDS["walker"]
    out = {}
    for name, (verr, aerr) in errors(tracks, truth.world_polygons, use="found").items():
        if rms(aerr) > angle_bound or rms(verr) > vertex_bound:
            out[name] = (len(aerr), round(rms(aerr), 2), round(rms(verr), 2))
    return out


@pytest.mark.slow
def test_synth_bvh_walker(shared_data, tmp_path):
    """Mocap-driven walker (real BVH). Torso and near side: found on every frame, within the walker
    bounds; every decided depth order right. The far side (mostly hidden behind the near leg, the
    far arm behind the torso) is flagged lost on most frames, and where track.parts reports it
    found it is not reliably within the bounds (tests/test_hinge.py
    test_bvh_far_side_where_found_by_track_parts);
    the chain with track.hinged is measured in tests/test_hinge.py."""
    _video, truth, tracks = bvh_walker_tracks(shared_data, tmp_path)
    _frames, angle_bound, vertex_bound = SYNTH_BOUNDS["walker"]
    for name, (verr, aerr) in errors(tracks, truth.world_polygons, use="found").items():
        if name == "torso" or name.endswith("_R"):
            assert not tracks.lost[name].any(), name
            assert rms(aerr) <= angle_bound, (name, rms(aerr))
            assert rms(verr) <= vertex_bound, (name, rms(verr))
    depth = {p.name: p.depth for p in truth.doll.parts}
    occ = tracks.occlusion
    for i, a in enumerate(tracks.names):
        for j, b in enumerate(tracks.names):
            if i < j and occ[i, j] + occ[j, i] >= 5:
                front = a if occ[i, j] > occ[j, i] else b
                assert depth[front] == min(depth[a], depth[b]), (a, b, occ[i, j], occ[j, i])


@pytest.mark.slow
def test_bvh_far_forearm_outlined_where_it_shows(shared_data, tmp_path):
    """The far forearm shows 109 of 532 px on frame 0 and ~400 on frame 8 (truth). Outlined on
    frame 8 (``part_rows``), it is lost before it, its first-frame stand-in carried by the part
    under it (the torso), and found from frame 8 within the walker bounds until it passes behind
    the torso (measured: frames 8-15, 0.83 deg / 0.64 px RMS); the other parts keep theirs."""
    video, _rough, truth = synthesize(bvh_walker_params(shared_data), tmp_path)
    row = 8
    polygons = {n: p[row if n == "forearm_L" else 0] for n, p in truth.world_polygons.items()}
    tracks = track_parts(video.frames(), polygons, TrackParams(), part_rows={"forearm_L": row})
    assert tracks.appearance_row("forearm_L") == row and tracks.appearance_row("torso") == 0
    assert tracks.meta["carried_by"] == {"forearm_L": "torso"}
    lost = tracks.lost["forearm_L"]
    assert lost[:row].all() and not lost[row : row + 8].any()
    np.testing.assert_allclose(
        tracks.transforms["forearm_L"][:row], tracks.transforms["torso"][:row]
    )
    np.testing.assert_allclose(tracks.polygons("forearm_L")[row], polygons["forearm_L"], atol=1e-9)
    _frames, angle_bound, vertex_bound = SYNTH_BOUNDS["walker"]
    err = errors(tracks, truth.world_polygons, use="found")
    for name in ["forearm_L", "torso"] + [n for n in tracks.names if n.endswith("_R")]:
        verr, aerr = err[name]
        assert rms(aerr) <= angle_bound, (name, rms(aerr))
        assert rms(verr) <= vertex_bound, (name, rms(verr))
    assert any("'forearm_L': outlined on frame 8" in e for e in tracks.meta["events"])


def test_part_outlined_later_errors(tmp_path):
    """Every part on a later frame, or a later outline that repeats a tracked part: the message
    names the parts and the frame."""
    video, contours, _truth = synthesize(SynthParams(figure="lamp", frames=6), tmp_path)
    frames = list(video.frames())
    rows = dict.fromkeys(contours.parts, 2)
    with pytest.raises(NodeError, match="every part is outlined on a later frame"):
        track_parts(frames, contours.parts, TrackParams(), part_rows=rows)
    tracks = track_parts(frames, contours.parts, TrackParams())
    twice = {**contours.parts, "again": tracks.polygons("link1")[3]}
    with pytest.raises(NodeError, match=r"parts 'link1' and 'again', frame 3: the two outlines"):
        track_parts(frames, twice, TrackParams(), part_rows={"again": 3})


@pytest.mark.parametrize("figure", ["metronome", "contraption", "lamp", "walker"])
def test_synth_depth_votes_match_truth(synth_tracks, figure):
    """Every order the votes decide (5 or more votes, one side ahead: doll.build orders a pair by
    any lead) is the true one. A tie decides nothing (the walker's torso / thigh_far pair is 3-3
    with OpenCV 5.1; doll.build breaks it by the parts' votes with all others)."""
    tracks, truth = synth_tracks(figure)
    depth = {p.name: p.depth for p in truth.doll.parts}
    occ = tracks.occlusion
    decided = 0
    for i, a in enumerate(tracks.names):
        for j, b in enumerate(tracks.names):
            lead = abs(int(occ[i, j]) - int(occ[j, i]))
            if i < j and occ[i, j] + occ[j, i] >= 5 and lead >= 1:
                decided += 1
                front = a if occ[i, j] > occ[j, i] else b
                assert depth[front] == min(depth[a], depth[b]), (figure, a, b, occ[i, j], occ[j, i])
    assert decided >= 1


def test_first_frame_depth_cue():
    """The frame-0 outline-visibility cue, alone, on the first frames of every figure and 2 seeds:
    it decides most overlapping pairs and gets >= 90% of its decisions right (votes while tracking
    correct the rest)."""
    from nodes.synth import figure_truth, render_frames

    decided, right = 0, 0
    for figure in ["metronome", "contraption", "lamp", "walker"]:
        for seed in (0, 1):
            params = SynthParams(figure=figure, frames=2, noise_sigma=3.0, seed=seed)
            truth = figure_truth(params)
            frame = next(iter(render_frames(params, truth)))
            polys = {n: p[0] for n, p in truth.world_polygons.items()}
            names = list(polys)
            depth = {p.name: p.depth for p in truth.doll.parts}
            prior = first_frame_depth(frame, polys, names)
            for i, j in zip(*np.nonzero(prior), strict=True):
                decided += 1
                right += depth[names[i]] < depth[names[j]]
    assert decided >= 16, decided
    assert right >= 0.9 * decided, (right, decided)


# --- drift over 600 frames ------------------------------------------------------------------------
def test_no_drift_over_600_frames(tmp_path):
    """Error over the last 50 frames <= 1.5x the first 50 (320x240 metronome to keep it quick)."""
    params = SynthParams(
        figure="metronome", width=320, height=240, frames=600, noise_sigma=3.0, compression="h264"
    )
    video, _rough, truth = synthesize(params, tmp_path)
    polygons = {n: p[0] for n, p in truth.world_polygons.items()}
    tracks = track_parts(video.frames(), polygons, TrackParams(), fps=video.fps)
    err = errors(tracks, truth.world_polygons, use="all")
    for name, (verr, aerr) in err.items():
        first, last = rms(verr[1:51]), rms(verr[-50:])
        assert last <= 1.5 * first, (name, first, last)
        assert rms(aerr[-50:]) <= 0.5, name


# --- lost and recovered ---------------------------------------------------------------------------
def test_part_leaving_the_frame_is_flagged_lost_and_recovers(tmp_path):
    """A block slides out past the right edge and comes back: lost while out, found again after."""
    w, h = 320, 240
    block = rect(200, 90, 260, 150)
    frames = 80

    def slide(t: int):
        # right 0 -> 160 px by frame 40 (out of the frame from about frame 26 to 54), then back
        x = 160.0 * np.sin(np.pi * t / frames) ** 2
        return rotation_about([230, 120], 0.0, (x, 0.0))

    parts = [
        ClipPart("block", block, slide),
        ClipPart("post", rect(40, 40, 100, 200), lambda t: slide(0)),
    ]
    video, contours, truth = render_clip(tmp_path / "out.mp4", parts, frames, (w, h))
    tracks = track_parts(video.frames(), contours.parts, TrackParams(), fps=video.fps)
    true_poly = transformed_polygons(block, truth["block"])
    visible = (
        np.clip(np.minimum(true_poly[:, :, 0].max(1), w) - true_poly[:, :, 0].min(1), 0, None) / 60
    )
    lost = tracks.lost["block"]
    assert (visible < 0.05).sum() > 10 and lost[visible < 0.2].all(), (
        "a part out of the frame must be flagged lost"
    )
    assert not lost[visible > 0.9].any(), "a part fully in view must be found"
    verr = np.sqrt(np.mean(np.sum((tracks.polygons("block") - true_poly) ** 2, -1), -1))
    assert rms(verr[~lost]) <= 1.0
    assert any("recovered" in e for e in tracks.meta["events"])
    assert not tracks.lost["post"].any()


def test_lost_part_advice_names_the_settings_and_their_values():
    from nodes.track import lost_part_advice

    params = TrackParams()
    advice = lost_part_advice("bob", 303, 305, 6, params)
    assert advice.startswith("part 'bob': lost on 303 of 305 frames"), advice
    for said in (
        "6 textured points",
        f"min_corners ({params.min_corners})",
        f"window ({params.window})",
        f"pyramid_levels ({params.pyramid_levels})",
        f"track_correlation ({params.track_correlation:g})",
        f"recover_correlation ({params.recover_correlation:g})",
        "silhouette: prefer; now 'off'",
    ):
        assert said in advice, (said, advice)
    # texture is not what it lacks with many points; found on half the frames or more: nothing
    assert "textured points" not in lost_part_advice("bob", 303, 305, 200, params)
    assert lost_part_advice("bob", 150, 300, 6, params) is None


def test_scale_drift_advice_names_the_range_and_the_setting():
    """A part tracked with similarities whose size varies as the real bauble's did (0.81-1.06)
    is told of rigid motions; the synthetic walker's worst part in view (0.949-1.007), rigid
    tracking, or a single frame: nothing."""
    from nodes.track import scale_drift_advice

    params = TrackParams()
    advice = scale_drift_advice("bob", np.array([1.0, 0.86, 0.81, 1.06]), params)
    assert advice.startswith("part 'bob': its tracked size varies from 0.81 to 1.06"), advice
    assert "allow_scale: false" in advice and "silhouette: fallback" in advice, advice
    assert "out of the image plane" in advice, advice
    assert scale_drift_advice("foot_far", np.array([0.949, 1.0, 1.007]), params) is None
    rigid = TrackParams(allow_scale=False)
    assert scale_drift_advice("bob", np.array([1.0, 0.81]), rigid) is None
    assert scale_drift_advice("bob", np.array([0.5]), params) is None


def test_part_lost_on_most_frames_gets_advice(tmp_path):
    """A block slides out of the frame by frame ~12 and stays out: lost on most of the 40 frames,
    and the tracker's events say what to try; the post it passes, found throughout, gets none."""
    w, h = 320, 240

    def slide(t: int):
        return rotation_about([230, 120], 0.0, (min(160.0, 14.0 * t), 0.0))

    parts = [
        ClipPart("block", rect(200, 90, 260, 150), slide),
        ClipPart("post", rect(40, 40, 100, 200), lambda t: slide(0)),
    ]
    video, contours, _truth = render_clip(tmp_path / "out.mp4", parts, 40, (w, h))
    tracks = track_parts(video.frames(), contours.parts, TrackParams(), fps=video.fps)
    lost = int(tracks.lost["block"].sum())
    assert lost > 20, lost
    advice = [e for e in tracks.meta["events"] if "What helps" in e]
    assert len(advice) == 1 and advice[0].startswith(f"part 'block': lost on {lost} of 40"), advice


# --- bad input ------------------------------------------------------------------------------------
def test_outline_with_no_texture_is_an_error(tmp_path):
    parts = [
        ClipPart(
            "flat", rect(30, 30, 120, 120), lambda t: rotation_about([0, 0], 0.0), texture="flat"
        ),
        ClipPart("rich", rect(160, 40, 260, 200), lambda t: rotation_about([0, 0], 0.0)),
    ]
    video, contours, _ = render_clip(tmp_path / "flat.mp4", parts, 3)
    # the flat part sits on a flat patch: outline just inside its edges
    contours.parts["flat"] = rect(38, 38, 112, 112)
    with pytest.raises(NodeError, match=r"part 'flat', frame 0: .*no texture"):
        track_parts(video.frames(), contours.parts, TrackParams())


def test_one_frame_clip_is_an_error(tmp_path, ctx):
    video, contours, _ = render_clip(tmp_path / "one.mp4", metronome_parts(), 1)
    with pytest.raises(NodeError, match=r"1 frame"):
        run_track_parts(ctx, TrackParams(), video=video, polygons=contours)
    with pytest.raises(NodeError, match=r"1 frame"):
        track_parts(video.frames(), contours.parts, TrackParams())


def test_two_outlines_of_the_same_part_is_an_error(tmp_path):
    video, contours, _ = render_clip(tmp_path / "dup.mp4", metronome_parts(), 3)
    parts = dict(contours.parts)
    parts["beater_again"] = parts["beater"] + 0.7
    with pytest.raises(NodeError, match=r"'beater' and 'beater_again', frame 0: .*same part"):
        track_parts(video.frames(), parts, TrackParams())


# --- node wrapper -------------------------------------------------------------------------------
def test_node_wrapper_returns_part_tracks(tmp_path, ctx):
    video, contours, truth = render_clip(tmp_path / "n.mp4", metronome_parts(), 12)
    out = run_track_parts(ctx, TrackParams(), video=video, polygons=contours)
    tracks = out["tracks"]
    assert tracks.names == ["base", "beater"]
    assert len(tracks) == 12 and tracks.size == (320, 240) and tracks.fps == 30.0
    assert tracks.occlusion.shape == (2, 2)
    assert np.all((tracks.confidence["beater"] >= 0) & (tracks.confidence["beater"] <= 1))
    with pytest.raises(NodeError, match="drawn on a 640x480 frame"):
        bad = Contours(contours.parts, 0, (640, 480))
        run_track_parts(ctx, TrackParams(), video=video, polygons=bad)


# --- fed by snake.fit -----------------------------------------------------------------------------
@pytest.mark.parametrize("figure", ["metronome", "lamp"])
def test_tracking_from_snake_outlines(tmp_path, ctx, figure):
    """The whole front end: rough outlines -> snake.fit -> track.parts. The snake's polygons have
    their own vertices, so the tracked transforms are applied to the TRUE frame-0 polygons and
    compared with the truth (same bounds)."""
    from nodes.rigid import apply as apply_transform
    from nodes.snake import run_snake_fit
    from nodes.snake_params import SnakeParams

    params = SynthParams(
        figure=figure, width=640, height=480, frames=90, noise_sigma=3.0, compression="h264"
    )
    video, rough, truth = synthesize(params, tmp_path)
    fitted = run_snake_fit(ctx, SnakeParams(), video=video, contours=rough)["polygons"]
    tracks = track_parts(video.frames(), fitted.parts, TrackParams(), fps=video.fps)
    for name in tracks.names:
        tp = truth.world_polygons[name]
        moved = np.stack([apply_transform(A, tp[0]) for A in tracks.transforms[name]])
        verr = np.sqrt(np.mean(np.sum((moved - tp) ** 2, -1), -1))
        ang = np.unwrap([rotation_angle(A) for A in tracks.transforms[name]])
        true = np.unwrap(
            [
                rotation_angle(fit_similarity(tp[0], tp[t], allow_scale=False))
                for t in range(len(tp))
            ]
        )
        assert not tracks.lost[name].any(), name
        assert rms(np.rad2deg(ang - true)) <= 0.5, (figure, name)
        assert rms(verr) <= 1.0, (figure, name, rms(verr))
