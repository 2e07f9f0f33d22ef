"""gait.phases: on/off-floor intervals per foot on the synthetic walker and the real mocap walk."""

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
