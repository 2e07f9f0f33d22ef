"""Futurist stills (nodes/futurist.py): welded hulls, quarter cycles, depth-ordered painting,
presets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from nodes.augment import points_in_polygon
from nodes.futurist import (
    FuturistParams,
    figure_polygons,
    near_and_rear_limbs,
    paint_still,
    quarter_cycles,
    run_futurist,
    runs_of,
    weld,
    welded_hulls,
)
from nodes.kinematics import forward_kinematics
from nodes.synth import SynthParams, figure_truth
from nodes.types import Events

PRESETS = Path(__file__).resolve().parents[1] / "pipelines" / "presets" / "futurist.still"
PLAIN = dict(grain=0, vignette=0, supersample=1, output_width=0, background_opacity=0)


@pytest.fixture(scope="module")
def walker():
    return figure_truth(SynthParams(figure="walker", frames=70, width=320, height=240))


@pytest.fixture(scope="module")
def stairs():
    return figure_truth(SynthParams(figure="stairs", frames=70, width=320, height=240))


def phase_events(truth) -> Events:
    items = []
    for foot, on in truth.contact.items():
        for a, b in runs_of(~on):
            items.append({"kind": "phase", "foot": foot, "state": "off", "start": a, "end": b})
        for a, b in runs_of(on):
            items.append({"kind": "phase", "foot": foot, "state": "on", "start": a, "end": b})
    return Events(items)


def interval_iou(a: list, b: list, T: int) -> float:
    ma, mb = np.zeros(T, bool), np.zeros(T, bool)
    for s, e in a:
        ma[s:e] = True
    for s, e in b:
        mb[s:e] = True
    return float((ma & mb).sum() / max((ma | mb).sum(), 1))


def test_weld_contains_every_polygon_of_the_interval(stairs):
    polys = forward_kinematics(stairs.doll, stairs.pose)["shin_near"][10:25]
    hull = weld(polys)
    # every vertex inside (or on, within 0.01 px) the hull: nudge each vertex towards the centroid
    centre = hull.mean(axis=0)
    pts = polys.reshape(-1, 2)
    nudged = pts + 0.01 * (centre - pts) / np.linalg.norm(centre - pts, axis=1, keepdims=True)
    assert points_in_polygon(nudged, hull).all()
    assert len(hull) >= 4


def test_quarter_cycles_from_events_and_from_motion_agree_with_contact(walker):
    polys = forward_kinematics(walker.doll, walker.pose)
    from_events = quarter_cycles(walker.doll, walker.pose, polys, phase_events(walker))
    assert from_events.source.startswith("events")
    assert (from_events.near_foot, from_events.rear_foot) == ("foot_near", "foot_far")
    fallback = quarter_cycles(walker.doll, walker.pose, polys, None)
    assert fallback.source.startswith("fallback: feet")
    T = len(walker.pose)
    for foot in ("foot_near", "foot_far"):
        truth = runs_of(~walker.contact[foot])
        assert from_events.intervals[foot] == truth
        assert interval_iou(fallback.intervals[foot], truth, T) > 0.8
    near, rear = near_and_rear_limbs(walker.doll, from_events)
    assert near == ["foot_near", "shin_near", "thigh_near"]
    assert rear == ["foot_far", "shin_far", "thigh_far"]


def test_limbs_do_not_depend_on_the_dolls_root() -> None:
    """The walker's doll rooted at its near shin (as pipelines/walk-futurist.yaml roots the real
    walk's; doll.build hangs the far thigh on the near thigh, at the hip the torso hangs from):
    the same legs as rooted at the torso, with or without the other foot. Before, a limb ran from
    the foot up to the root, less the other foot's: the near leg was the foot alone (the real
    walk's still ghosted only the near foot)."""
    from doll_truth import truth_and_tracks

    from nodes.doll import DollParams, build_doll
    from nodes.futurist import limb_chain
    from nodes.pivot_params import PivotParams
    from nodes.pivots import detect_pivots

    _truth, tracks = truth_and_tracks("walker", frames=60, noise_px=0.3)
    graph = detect_pivots(tracks, PivotParams())
    doll, _pose, _ = build_doll(tracks, graph, DollParams(root="shin_near"))
    assert doll.part("thigh_far").parent == "thigh_near"
    near, far = ["foot_near", "shin_near", "thigh_near"], ["foot_far", "shin_far", "thigh_far"]
    assert limb_chain(doll, "foot_near", "foot_far") == near
    assert limb_chain(doll, "foot_far", "foot_near") == far
    assert limb_chain(doll, "foot_near", None) == near


def test_hulls_are_back_to_front_one_per_limb_and_quarter_cycle(walker):
    polys = forward_kinematics(walker.doll, walker.pose)
    cycles = quarter_cycles(walker.doll, walker.pose, polys, phase_events(walker))
    hulls = welded_hulls(walker.doll, polys, cycles, walker.doll.names)
    spans = {iv for ivs in cycles.intervals.values() for iv in ivs}
    assert len(hulls) == len(spans) * len(walker.doll.parts)
    depths = [h.depth for h in hulls]
    assert depths == sorted(depths, reverse=True)


def _hull_union(truth, summary, names, spans, shape):
    import cv2

    polys = forward_kinematics(truth.doll, truth.pose)
    mask = np.zeros(shape, np.uint8)
    origin, zoom = np.array(summary["origin"]), summary["zoom"]
    for n in names:
        for a, b in spans:
            hull = (weld(polys[n][a:b]) - origin) * zoom
            cv2.fillPoly(mask, [np.round(hull).astype(np.int32)], 1)
    return mask.astype(bool)


def test_near_hulls_brighter_streaks_clipped_ghosts_on_near_limbs(stairs):
    import cv2

    events = phase_events(stairs)
    bare = FuturistParams(
        **PLAIN,
        edge_opacity=0,
        ghost_opacity=0,
        streak_opacity=0,
        hull_opacity=0.6,
        hull_opacity_far=0.6,
        far_brightness=0.5,
        hull_color_near=(200, 200, 200),
        hull_color_far=(200, 200, 200),
    )
    img, summary = paint_still(stairs.doll, stairs.pose, bare, events)
    shape = img.shape[:2]
    spans = sorted({tuple(iv) for ivs in summary["intervals"].values() for iv in ivs})
    near = _hull_union(stairs, summary, ["foot_near"], spans, shape)
    far = _hull_union(stairs, summary, ["foot_far"], spans, shape)
    others = _hull_union(
        stairs,
        summary,
        [n for n in stairs.doll.names if n not in ("foot_near", "foot_far")],
        spans,
        shape,
    )
    grey = img.mean(axis=2)
    near_only, far_only = near & ~far & ~others, far & ~near & ~others
    assert near_only.sum() > 100 and far_only.sum() > 100
    assert grey[near_only].mean() > grey[far_only].mean() + 15  # nearer is brighter

    # streak-lines (on top) only inside the rear limbs' welded hulls
    streaky = bare.model_copy(update={"streak_opacity": 1.0, "streak_color": (0, 0, 255)})
    with_streaks, s2 = paint_still(stairs.doll, stairs.pose, streaky, events)
    changed = np.abs(with_streaks.astype(int) - img).sum(axis=2) > 20
    assert s2["streaks"] > 0 and changed.sum() > 100
    rear_spans = [tuple(iv) for iv in s2["intervals"]["foot_far"]]
    rear = _hull_union(stairs, s2, s2["rear_limbs"], spans, shape)
    rear = cv2.dilate(rear.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (changed & ~rear).sum() <= 0.01 * changed.sum()
    assert rear_spans  # the rear foot's quarter cycles drive them

    # ghost marks only on the near limbs (outlines at instants of the near foot's quarter cycles)
    ghosty = bare.model_copy(
        update={"ghost_opacity": 1.0, "ghost_color": (255, 0, 0), "ghost_decay": 1.0}
    )
    with_ghosts, s3 = paint_still(stairs.doll, stairs.pose, ghosty, events)
    changed = np.abs(with_ghosts.astype(int) - img).sum(axis=2) > 20
    near_limbs = _hull_union(
        stairs, s3, s3["near_limbs"], [tuple(iv) for iv in s3["intervals"]["foot_near"]], shape
    )
    near_limbs = cv2.dilate(near_limbs.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert s3["ghosts"] > 0 and changed.sum() > 100
    assert (changed & ~near_limbs).sum() <= 0.01 * changed.sum()


def test_presets_differ_only_in_colour_opacity_and_line_and_paint_differently(stairs):
    presets = {p.stem: yaml.safe_load(p.read_text()) for p in PRESETS.glob("*.yaml")}
    assert set(presets) >= {"version-I", "version-II"}
    rendering = {"color", "opacity", "width", "dash", "brightness"}
    images = {}
    for name in ("version-I", "version-II"):
        params = presets[name]["params"]
        assert presets[name]["description"]
        for key in params:
            assert any(word in key for word in rendering), f"{name}: {key} is not a rendering param"
        model = FuturistParams(**params, output_width=240, supersample=1)
        images[name], _ = paint_still(stairs.doll, stairs.pose, model, phase_events(stairs))
    a, b = images["version-I"].astype(float), images["version-II"].astype(float)
    assert a.shape == b.shape
    assert np.abs(a - b).mean() > 20
    # version II is the warmer one (more red than blue), version I the cooler
    assert b[..., 2].mean() - b[..., 0].mean() > a[..., 2].mean() - a[..., 0].mean() + 10


def test_node_writes_png_without_video_or_events(ctx, tmp_path, walker):
    import cv2

    out = tmp_path / "stills" / "walker.png"
    params = FuturistParams(path=str(out), output_width=320, supersample=1)
    image = run_futurist(ctx, params, doll=walker.doll, pose=walker.pose)["image"]
    assert out.is_file()
    written = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(written, image.pixels)
    assert image.pixels.shape[1] == 320 and image.pixels.dtype == np.uint8
    assert any("fallback" in line for line in ctx.logs)
    # a figure without feet still paints (fixed intervals)
    metro = figure_truth(SynthParams(figure="metronome", frames=40, width=320, height=240))
    img2 = run_futurist(
        ctx, FuturistParams(output_width=200, supersample=1), doll=metro.doll, pose=metro.pose
    )["image"]
    assert img2.pixels.std() > 5


def test_events_that_are_not_quarter_cycles_fall_back_to_motion(stairs):
    polys = forward_kinematics(stairs.doll, stairs.pose)
    T = len(stairs.pose)
    blob = Events(
        [
            {"kind": "phase", "foot": f, "state": "off", "start": 0, "end": T}
            for f in ("foot_near", "foot_far")
        ]
    )
    cycles = quarter_cycles(stairs.doll, stairs.pose, polys, blob)
    assert cycles.source.startswith("events ignored")
    for foot in ("foot_near", "foot_far"):
        assert interval_iou(cycles.intervals[foot], runs_of(~stairs.contact[foot]), T) > 0.8
    trusting = quarter_cycles(stairs.doll, stairs.pose, polys, blob, max_interval_fraction=1.0)
    assert trusting.intervals["foot_near"] == [(0, T)]


def test_travel_pulls_the_repeats_together(walker):
    T = len(walker.pose)
    x = walker.pose.column("root.x")
    travelled = float(x[-1] - x[0])
    assert travelled > 50
    for travel in (1.0, 0.5, 0.0):
        torso = figure_polygons(walker.doll, walker.pose, travel)["torso"].mean(axis=1)
        assert float(torso[-1, 0] - torso[0, 0]) == pytest.approx(travel * travelled, abs=0.5)
    # the limbs still move relative to the body: on the spot, the foot sweeps back and forth
    on_spot = figure_polygons(walker.doll, walker.pose, 0.0)["foot_near"].mean(axis=1)
    assert np.ptp(on_spot[:, 0]) > 20
    assert T == 70


def test_still_of_real_mocap_walk(shared_data):
    bvh = shared_data / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"
    if not bvh.is_file():
        pytest.skip(f"{bvh} not present")
    sp = SynthParams(
        figure="bvh", bvh_path=str(bvh), bvh_follow=False, frames=70, width=320, height=240
    )
    truth = figure_truth(sp)
    assert set(truth.contact) == {"foot_L", "foot_R"}
    img, summary = paint_still(
        truth.doll, truth.pose, FuturistParams(output_width=320, supersample=1), phase_events(truth)
    )
    near = min(("foot_L", "foot_R"), key=lambda f: truth.doll.part(f).depth)
    assert summary["near_foot"] == near and summary["near_limbs"][0] == near
    spans = {tuple(iv) for ivs in summary["intervals"].values() for iv in ivs}
    assert len(spans) >= 4  # two gait cycles: about four quarter cycles with a foot off the floor
    assert summary["hulls"] == len(spans) * len(truth.doll.parts)
    assert summary["streaks"] > 0 and summary["ghosts"] > 0 and img.std() > 10
