"""cue.exaggerate: constrained motion caricature (paper §3.2, eq. 12-14 as corrected)."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

from nodes.caricature import ExaggerateParams, exaggerate, hold_weight, run_exaggerate
from nodes.gait import GaitParams, gait_phases
from nodes.kinematics import forward_kinematics
from nodes.types import Events

DATA = Path("/work/shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh")
CTX = types.SimpleNamespace(node_id="x", progress=lambda *a, **k: None, log=lambda m: None)


def correlated_motion(n: int = 150, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Three angle-like columns (rad) moving together along one main direction, plus a second."""
    t = np.arange(n) / 30.0
    main = 0.4 * np.sin(2 * np.pi * t / 1.1)
    second = 0.1 * np.sin(2 * np.pi * t / 0.55 + 0.7)
    values = np.column_stack(
        [0.8 * main + 0.2 * second, 0.5 * main - 0.6 * second, -0.3 * main + 0.1 * second]
    )
    values += 0.2  # a non-zero mean
    if noise:
        values += np.random.default_rng(seed).normal(0, noise, values.shape)
    return values


def test_identity_gains_return_the_input() -> None:
    values = correlated_motion(noise=0.01)
    held = np.zeros(values.shape, bool)
    held[40:60, 1] = True
    out = exaggerate(values, held, ExaggerateParams(exaggeration=1.0, detail_gain=1.0))
    assert np.array_equal(out, values)


def test_variance_on_principal_axis_grows_by_gain_squared() -> None:
    values = correlated_motion()
    mu = values.mean(0)
    axis = np.linalg.eigh(np.cov((values - mu).T))[1][:, -1]
    for gain in (1.5, 2.0, 0.5):
        params = ExaggerateParams(exaggeration=gain, detail_gain=1.0, taper_frames=0)
        out = exaggerate(values, None, params)
        ratio = np.var((out - mu) @ axis) / np.var((values - mu) @ axis)
        assert ratio == pytest.approx(gain**2, rel=0.05), (gain, ratio)
        # with the detail gain equal to the main gain the whole signal scales exactly
        exact = exaggerate(values, None, params.model_copy(update={"detail_gain": gain}))
        assert np.allclose(exact - mu, gain * (values - mu), atol=1e-12)


def test_held_dimensions_exactly_unchanged_and_no_jumps() -> None:
    values = correlated_motion(noise=0.002)
    held = np.zeros(values.shape, bool)
    held[30:55, 0] = True
    held[90:120, 2] = True
    params = ExaggerateParams(exaggeration=1.8, detail_gain=1.3, start=10, end=140)
    out = exaggerate(values, held, params)
    assert np.array_equal(out[held], values[held])
    assert np.array_equal(out[:10], values[:10]) and np.array_equal(out[140:], values[140:])
    assert np.max(np.abs(out - values)) > 0.1  # it did exaggerate
    # first difference bounded by the input's, scaled as the change is (1 + |A - 1| + |B - 1|):
    # no jump at the window edges or the hold boundaries (a jump would be the whole change, 0.3)
    gain = 1 + abs(params.exaggeration - 1) + abs(params.detail_gain - 1)
    bound = gain * np.max(np.abs(np.diff(values, axis=0)))
    diff = np.abs(np.diff(out, axis=0))
    for edge in (9, 10, 139, 140, 29, 30, 54, 55, 89, 90, 119, 120):
        assert diff[edge - 1 : edge + 1].max() <= bound, (edge, diff[edge - 1 : edge + 1], bound)
    assert diff.max() <= bound


def test_hold_weight_ramps() -> None:
    held = np.zeros((30, 1), bool)
    held[10:15] = True
    w = hold_weight(held, 4)[:, 0]
    assert np.all(w[10:15] == 0) and np.all(w[:6] == 1) and np.all(w[19:] == 1)
    assert np.all(np.diff(w[14:19]) > 0) and np.all(np.diff(w[6:11]) < 0)


def plant_check(doll, pose, exaggeration: float, plant: str = "chain") -> tuple[float, float]:
    """Largest move (px) of a planted foot's FK polygon against the input, while planted; and the
    largest swing-foot change (to show the caricature did something)."""
    states, records, _ = gait_phases(doll, pose, GaitParams())
    out = run_exaggerate(
        CTX,
        ExaggerateParams(exaggeration=exaggeration, plant=plant),
        pose,
        Events(records),
        doll,
    )["pose"]
    fk0, fk1 = forward_kinematics(doll, pose), forward_kinematics(doll, out)
    planted_move, swing_change = 0.0, 0.0
    for foot, on in states.items():
        dev = np.linalg.norm(fk1[foot] - fk0[foot], axis=2).max(1)
        planted_move = max(planted_move, float(dev[on].max()))
        swing_change = max(swing_change, float(dev[~on].max()))
    return planted_move, swing_change


def test_walker_planted_foot_stays_put() -> None:
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="walker", frames=100, width=320, height=240))
    moved, swing = plant_check(truth.doll, truth.pose, 2.0)
    assert moved < 1.0
    assert swing > 5.0
    # holding the foot's own angle only is not enough: hip and knee still change under it
    moved_foot_only, _ = plant_check(truth.doll, truth.pose, 2.0, plant="foot")
    assert moved_foot_only > 5.0
    moved_root, _ = plant_check(truth.doll, truth.pose, 2.0, plant="root")
    assert moved_root < 1.0
    # the walker's camera is still, so the planted foot is still in the image too
    states, records, _ = gait_phases(truth.doll, truth.pose, GaitParams())
    out = run_exaggerate(
        CTX, ExaggerateParams(exaggeration=2.0), truth.pose, Events(records), truth.doll
    )["pose"]
    fk = forward_kinematics(truth.doll, out)
    for foot, on in truth.contact.items():
        step = np.linalg.norm(np.diff(fk[foot], axis=0), axis=2).max(1)
        both = on[1:] & on[:-1]
        assert step[both].max() < 1.0


@pytest.mark.skipif(not DATA.is_file(), reason=f"real mocap clip {DATA} is not available")
def test_mocap_walk_planted_foot_stays_put() -> None:
    from nodes.poseio import PoseLoadParams, load_pose_file

    doll, pose, _ = load_pose_file(PoseLoadParams(path=str(DATA)))
    moved, swing = plant_check(doll, pose, 2.0)
    assert moved < 1.0
    assert swing > 10.0
    moved_root, _ = plant_check(doll, pose, 2.0, plant="root")
    assert moved_root < 1.0


@pytest.mark.skipif(not DATA.is_file(), reason=f"real mocap clip {DATA} is not available")
def test_mocap_walk_root_plant_turns_the_torso_without_jumps() -> None:
    from nodes.poseio import PoseLoadParams, load_pose_file

    doll, pose, _ = load_pose_file(PoseLoadParams(path=str(DATA)))
    _, records, _ = gait_phases(doll, pose, GaitParams())
    params = ExaggerateParams(exaggeration=2.0, plant="root")
    out = run_exaggerate(CTX, params, pose, Events(records), doll)["pose"]
    torso_in, torso_out = pose.column("torso.theta"), out.column("torso.theta")
    assert np.ptp(torso_out) > 1.5 * np.ptp(torso_in)  # the root is exaggerated too
    gain = 1 + abs(params.exaggeration - 1)
    for column in pose.columns:  # root.x/root.y move with the plant, without jumps
        step_in = np.max(np.abs(np.diff(pose.column(column))))
        assert np.max(np.abs(np.diff(out.column(column)))) <= gain * step_in + 1e-9, column


def test_root_plant_needs_a_doll_rooted_at_its_trunk() -> None:
    """plant: root turns the root and counter-turns the planted legs at the hip: on a doll rooted
    at the near shin (as walk-futurist roots the real walk) it would counter-turn the foot, so it
    is refused, naming the root and the trunk; plant: chain keeps the planted feet put on it
    (as on the torso-rooted doll, test_walker_planted_foot_stays_put)."""
    from doll_truth import truth_and_tracks

    from engine.registry import NodeError
    from nodes.doll import DollParams, build_doll
    from nodes.pivot_params import PivotParams
    from nodes.pivots import detect_pivots

    _truth, tracks = truth_and_tracks("walker", frames=60, noise_px=0.3)
    doll, pose, _ = build_doll(
        tracks, detect_pivots(tracks, PivotParams()), DollParams(root="shin_near")
    )
    _, records, _ = gait_phases(doll, pose, GaitParams())
    with pytest.raises(NodeError, match="rooted at 'shin_near', not at its trunk 'torso'"):
        run_exaggerate(CTX, ExaggerateParams(plant="root"), pose, Events(records), doll)
    moved, swing = plant_check(doll, pose, 2.0, plant="chain")
    assert moved < 1.0, moved  # measured 0.0
    assert swing > 5.0, swing  # measured 37.6 px (25.9 on the torso-rooted doll)
