"""gait.phases: on/off-floor intervals per foot on the synthetic walker, the synthetic staircase
descent and the real mocap walk."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

from nodes.gait import GaitParams, gait_phases, run_gait_phases, transitions

DATA = Path("/work/shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh")


def boundary_errors(truth: dict, states: dict) -> list[int]:
    """Frames between each true lift-off/touch-down and the nearest found one, and the reverse."""
    errors = []
    for foot, contact in truth.items():
        true_lift, true_down = transitions(contact)
        found_lift, found_down = transitions(states[foot])
        for true, found in ((true_lift, found_lift), (true_down, found_down)):
            assert len(true) == len(found), (foot, true, found)
            for a, b in ((true, found), (found, true)):
                errors += [int(np.min(np.abs(b - f))) for f in a]
    return errors


def off_intervals(records: list, foot: str) -> list[tuple[int, int]]:
    return [
        (r["start"], r["end"])
        for r in records
        if r["kind"] == "phase" and r["foot"] == foot and r["state"] == "off"
    ]


def test_walker_phases_match_truth_contact() -> None:
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="walker", frames=120, width=320, height=240))
    states, records, _ = gait_phases(truth.doll, truth.pose, GaitParams())
    errors = boundary_errors(truth.contact, states)
    assert len(errors) >= 12 and max(errors) <= 2, errors
    for foot, contact in truth.contact.items():
        assert len(off_intervals(records, foot)) == len(transitions(contact)[0]) + (not contact[0])


@pytest.mark.skipif(not DATA.is_file(), reason=f"real mocap clip {DATA} is not available")
def test_mocap_walk_phases_match_truth_contact() -> None:
    from nodes.poseio import PoseLoadParams, load_pose_file

    doll, pose, meta = load_pose_file(PoseLoadParams(path=str(DATA)))
    states, records, info = gait_phases(doll, pose, GaitParams())
    errors = boundary_errors(meta["contact"], states)
    assert len(errors) >= 20 and max(errors) <= 2, errors
    # the quadrature estimate is checked against FK and disagreements are reported per boundary
    quad = [r for r in records if r["kind"] == "quadrature_phase"]
    assert quad
    for r in records:
        if r["kind"] == "disagreement":
            assert r["boundary"] in ("liftoff", "touchdown")
            assert r["fk"] is not None or r["quadrature"] is not None


@pytest.mark.skipif(not DATA.is_file(), reason=f"real mocap clip {DATA} is not available")
def test_synth_bvh_walk_with_panning_camera() -> None:
    """synth.figure 'bvh' follows the walker with the camera: the floor slides in the image."""
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(
        SynthParams(figure="bvh", bvh_path=str(DATA), frames=195, width=320, height=240)
    )
    states, _, _ = gait_phases(truth.doll, truth.pose, GaitParams())
    errors = boundary_errors(truth.contact, states)
    assert len(errors) >= 20 and max(errors) <= 2, errors


def interior_errors(truth: dict, quad: dict, n: int, edge: int = 20) -> list[int]:
    errors = []
    for foot, contact in truth.items():
        for true, found in zip(transitions(contact), transitions(quad[foot]), strict=True):
            inner = true[(true > edge) & (true < n - edge)]
            assert len(inner) >= 3
            errors += [int(np.min(np.abs(found - f))) for f in inner]
    return errors


def test_phases_do_not_depend_on_the_dolls_root() -> None:
    """The tolerances are in leg lengths, the hip-to-foot limb's whatever part the doll is rooted
    at: the walker's doll rooted at the near shin (as pipelines/walk-futurist.yaml roots the real
    walk's), or at its near foot, gives the torso-rooted doll's legs and phases. Before, the leg
    was measured from the root down, so rooted at the shin the near leg was the foot alone (47 px
    of 227) and the far one ran through the near thigh (319 px): 6 and 4 frames differed; rooted
    at the foot gait.phases refused it (the foot's shin was taken to be its parent)."""
    from doll_truth import truth_and_tracks

    from nodes.doll import DollParams, build_doll
    from nodes.gait import leg_length
    from nodes.pivot_params import PivotParams
    from nodes.pivots import detect_pivots

    _truth, tracks = truth_and_tracks("walker", frames=120, noise_px=0.3)
    graph = detect_pivots(tracks, PivotParams())
    roots = ("torso", "shin_near", "foot_near")
    dolls = {r: build_doll(tracks, graph, DollParams(root=r))[:2] for r in roots}
    states = {r: gait_phases(doll, pose, GaitParams())[0] for r, (doll, pose) in dolls.items()}
    for foot in ("foot_near", "foot_far"):
        legs = [leg_length(doll, foot) for doll, _pose in dolls.values()]
        assert legs == pytest.approx([legs[0]] * len(roots), abs=1.0), (foot, legs)
        assert 200 < legs[0] < 250, legs
        for root in roots[1:]:
            # measured: 0 frames differ, but 1 for the far foot rooted at the foot (FK through
            # the other chain differs in the last digits, which moves one FK change by a frame)
            differ = int((states["torso"][foot] != states[root][foot]).sum())
            assert differ <= 1, (foot, root, differ)


def test_quadrature_alone_on_interior_boundaries() -> None:
    """The turning-point estimate alone, away from the clip's ends (where the sieve reports no
    turning point), on the synthetic walker: within 2 frames of truth contact."""
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="walker", frames=150, width=320, height=240))
    quad, _, _ = gait_phases(truth.doll, truth.pose, GaitParams(source="quadrature"))
    assert max(interior_errors(truth.contact, quad, len(truth.pose))) <= 2


@pytest.mark.skipif(not DATA.is_file(), reason=f"real mocap clip {DATA} is not available")
def test_quadrature_alone_on_the_mocap_walk() -> None:
    from nodes.poseio import PoseLoadParams, load_pose_file

    doll, pose, meta = load_pose_file(PoseLoadParams(path=str(DATA)))
    quad, _, info = gait_phases(doll, pose, GaitParams(source="quadrature"))
    assert max(interior_errors(meta["contact"], quad, len(pose))) <= 2
    assert all(abs(lag) <= 5 for lags in info["lags"].values() for lag in lags)


def tread_contact(truth, tolerance: float = 1.0) -> dict[str, np.ndarray]:
    """True contact on the staircase from the true foot polygons: the sole's lowest point within
    ``tolerance`` px of the tread under it (tread j spans x0 + j d .. x0 + (j + 1) d at
    y = top_y + j rise, synth meta["stairs"]); the tread is the one under the sole's middle."""
    g = truth.meta["stairs"]
    contact = {}
    for foot in truth.contact:
        poly = truth.world_polygons[foot]
        low = poly[:, :, 1].max(axis=1)
        sole = poly[:, :, 1] >= low[:, None] - 0.5
        x = (poly[:, :, 0] * sole).sum(axis=1) / sole.sum(axis=1)
        j = np.clip(np.floor((x - g["x0"]) / g["tread_depth"]), 0, g["count"] - 1)
        contact[foot] = np.abs(low - (g["top_y"] + j * g["rise"])) <= tolerance
    return contact


def interval_errors(true: list, found: list) -> list[int]:
    """Frames between the ends of paired off-floor intervals (same count, in order)."""
    assert len(true) == len(found), (true, found)
    return [abs(e - f) for t, u in zip(true, found, strict=True) for e, f in zip(t, u, strict=True)]


@pytest.mark.parametrize("frames", [70, 80, 120])
def test_stairs_off_floor_intervals_match_the_treads(frames: int) -> None:
    """synth.figure 'stairs' (the duchamp pipeline's figure): no single floor line, a tread per
    step. Each foot's off-floor intervals are within 2 frames of the true ones (measured: 0), and
    none covers the clip (the old floor-line contact reported one off interval over the clip)."""
    from nodes.futurist import quarter_cycles, runs_of
    from nodes.kinematics import forward_kinematics
    from nodes.synth import SynthParams, figure_truth
    from nodes.types import Events

    truth = figure_truth(SynthParams(figure="stairs", frames=frames, width=320, height=240))
    true = tread_contact(truth)
    for foot, on in true.items():  # the polygons agree with the synth's stance flag (1 frame)
        assert np.sum(on != truth.contact[foot]) <= frames // 30 + 1
    _, records, info = gait_phases(truth.doll, truth.pose, GaitParams())
    errors = []
    for foot, on in true.items():
        found = off_intervals(records, foot)
        errors += interval_errors(runs_of(~on), found)
        assert all(b - a < frames // 4 for a, b in found), found
    assert len(errors) >= 8 and max(errors) <= 2, errors
    # one support level per tread the feet rest on, at the tread's height (px)
    g = truth.meta["stairs"]
    treads = g["top_y"] + g["rise"] * np.arange(g["count"])
    levels = np.array(info["levels"])
    assert len(levels) >= 4
    assert np.min(np.abs(levels[:, None] - treads[None, :]), axis=1).max() < 0.5
    # the quadrature gives the boundaries more than 20 frames from the clip's ends (nearer, the
    # sieve sees no turning point), and FK contact confirms every one of them
    edge = 20
    inner = [
        (r[key], r[f"confirmed_{key}"])
        for r in records
        if r["kind"] == "phase" and r["state"] == "off"
        for key in ("start", "end")
        if edge < r[key] < frames - edge
    ]
    assert len(inner) >= 3 and all(ok for _, ok in inner), inner
    # futurist.still now takes these phases as quarter cycles (it fell back to the feet's motion)
    polygons = forward_kinematics(truth.doll, truth.pose)
    cycles = quarter_cycles(truth.doll, truth.pose, polygons, Events(records))
    assert cycles.source == "events: gait phases"


def test_node_events_and_errors() -> None:
    from engine.registry import NodeError
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="walker", frames=80, width=320, height=240))
    ctx = types.SimpleNamespace(node_id="g", progress=lambda *a, **k: None, log=lambda m: None)
    events = run_gait_phases(ctx, GaitParams(), truth.pose, truth.doll)["events"]
    phases = events.of_kind("phase")
    assert {r["foot"] for r in phases} == {"foot_near", "foot_far"}
    for foot in ("foot_near", "foot_far"):
        runs = sorted((r["start"], r["end"]) for r in phases if r["foot"] == foot)
        assert runs[0][0] == 0 and runs[-1][1] == 80
        assert all(a[1] == b[0] for a, b in zip(runs[:-1], runs[1:], strict=True))
    with pytest.raises(NodeError, match="toe"):
        run_gait_phases(ctx, GaitParams(feet=["toe"]), truth.pose, truth.doll)
