"""cue.anticipation (paper §3.1 as ALGORITHMS.md settles it) and its peer, cue.cartoon_filter."""

from __future__ import annotations

import types

import numpy as np
import pytest

from nodes.anticipation import AnticipationParams, anticipate, derivatives, run_anticipation
from nodes.kinematics import PoseTrajectory

FPS = 30.0


def turnarounds(n: int = 150, period_s: float = 1.2, amplitude: float = 0.5) -> np.ndarray:
    """A metronome-like swing: sin, so every extreme is a turn-around."""
    t = np.arange(n) / FPS
    return amplitude * np.sin(2 * np.pi * t / period_s)


def thrust_change(n: int = 90, t0: int = 40, v: float = 1.0, a: float = 30.0) -> np.ndarray:
    """Constant velocity v (rad/s), then from frame t0 on a constant acceleration a (rad/s^2):
    a thrust change; theta' never changes sign."""
    t = np.arange(n) / FPS
    return v * t + 0.5 * a * np.maximum(t - t0 / FPS, 0) ** 2


def worked(theta: np.ndarray, params: AnticipationParams):
    out, windows = anticipate(theta, FPS, params)
    active = [w for w in windows if not w.skipped]
    assert active, "expected at least one anticipation window"
    return out, active


def inside_mask(n: int, windows) -> np.ndarray:
    mask = np.zeros(n, bool)
    for w in windows:
        mask[w.tau + 1 : w.working_end] = True
    return mask


@pytest.mark.parametrize("signal", ["turnarounds", "thrust"])
def test_unchanged_outside_working_intervals(signal: str) -> None:
    theta = turnarounds() if signal == "turnarounds" else thrust_change()
    out, windows = worked(theta, AnticipationParams(accel_threshold=5.0))
    outside = ~inside_mask(len(theta), windows)
    assert np.array_equal(out[outside], theta[outside])  # bit for bit
    assert np.any(out[~outside] != theta[~outside])


@pytest.mark.parametrize("pause", [0.0, 0.15])
def test_passes_through_landmarks(pause: float) -> None:
    theta = turnarounds()
    params = AnticipationParams(accel_threshold=5.0, pause=pause, skew=0.55, release=0.8)
    out, windows = worked(theta, params)
    for w in windows:
        lm = w.landmarks
        keep = [0, 2, 3, 4] if pause == 0.0 else [0, 1, 2, 3, 4]
        assert np.max(np.abs(w.curve(lm[keep, 0]) - lm[keep, 1])) < 1e-9
        assert out[w.tau] == theta[w.tau] and out[w.working_end] == theta[w.working_end]
        omega = w.working_end - w.tau
        expected_t = w.tau + np.array([0, pause, 0.55, 0.8, 1.0]) * omega
        assert np.allclose(lm[:, 0], expected_t, atol=1e-12)
        assert lm[1, 1] == lm[0, 1] == lm[3, 1] == theta[w.tau]


@pytest.mark.parametrize("signal", ["turnarounds", "thrust"])
def test_dip_against_acceleration_with_depth_e(signal: str) -> None:
    theta = turnarounds() if signal == "turnarounds" else thrust_change()
    params = AnticipationParams(accel_threshold=5.0, emphasis=0.004)
    out, windows = worked(theta, params)
    _, accel, _ = derivatives(theta, FPS, params.derivative_window)
    for w in windows:
        E = params.emphasis * abs(accel[w.tau])  # the documented formula: s^2 x rad/s^2 = rad
        d = -np.sign(accel[w.tau])
        t = np.linspace(w.tau, w.working_end, 4001)
        excursion = d * (w.curve(t) - theta[w.tau])
        assert excursion.max() == pytest.approx(E, rel=0.01)
        assert np.sign(w.curve(w.landmarks[2, 0]) - theta[w.tau]) == d
        # on the sampled output too, the deepest sample goes against the acceleration
        seg = out[w.tau : w.working_end + 1] - theta[w.tau]
        assert (d * seg).max() > 0.5 * E


def test_case_1_at_turnarounds_case_2_at_thrust_change() -> None:
    params = AnticipationParams(accel_threshold=5.0)
    _, windows = worked(turnarounds(), params)
    assert {w.case for w in windows} == {1}
    theta = turnarounds()
    vel, _, _ = derivatives(theta, FPS, params.derivative_window)
    for w in windows:  # tau is the turn-around: the sample extreme of theta
        assert abs(vel[w.tau]) == np.min(np.abs(vel[w.start : w.end]))
        assert np.argmax(np.abs(theta[w.start : w.end] - theta.mean())) + w.start == w.tau
    _, windows = worked(thrust_change(t0=40), params)
    assert [w.case for w in windows] == [2]
    assert abs(windows[0].tau - 40) <= 1  # the jump in acceleration: argmax |theta'''|


@pytest.mark.parametrize("signal", ["turnarounds", "thrust"])
def test_c1_at_both_joins(signal: str) -> None:
    """The curve leaves and rejoins the input with the input's own slope and curvature (central
    differences), and on the frame grid the first difference steps at a join by less than the
    input's own largest first difference (one frame of its own motion). The input's own largest
    step in first difference (its second difference) is not a bound the paper's landmarks allow:
    L4 sits at theta(tau) late in the interval, so the catch-up to L5 is steeper than the input by
    design (docs/cues.md gives the numbers)."""
    theta = turnarounds() if signal == "turnarounds" else thrust_change()
    out, windows = worked(theta, AnticipationParams(accel_threshold=5.0, emphasis=0.004))
    largest_step = np.max(np.abs(np.diff(theta)))
    step_out = np.abs(np.diff(out, 2))  # step_out[k] = change of the first difference at k + 1
    eps = 1e-4
    for w in windows:
        for join, inside in ((w.tau, eps), (w.working_end, -eps)):
            slope_in = 0.5 * (theta[join + 1] - theta[join - 1])
            curv_in = theta[join + 1] - 2 * theta[join] + theta[join - 1]
            c = w.curve(np.array([join, join + inside, join + 2 * inside]))
            slope = (c[1] - c[0]) / inside
            curv = (c[2] - 2 * c[1] + c[0]) / inside**2
            assert slope == pytest.approx(slope_in, abs=1e-3 * abs(slope_in) + 1e-6)
            assert curv == pytest.approx(curv_in, abs=0.05 * abs(curv_in) + 1e-3)
            assert step_out[join - 1] < largest_step, (join, step_out[join - 1], largest_step)


def test_calm_signal_is_unchanged() -> None:
    t = np.arange(200) / FPS
    theta = 0.05 * np.sin(2 * np.pi * t / 2.0)  # |theta''| <= 0.5 rad/s^2
    out, windows = anticipate(theta, FPS, AnticipationParams(accel_threshold=5.0))
    assert windows == []
    assert np.array_equal(out, theta)


def test_calm_column_says_which_threshold_finds_a_window() -> None:
    """A swing too calm for the threshold: the node says the highest threshold that gives a
    window (window_threshold), and just below it anticipation finds one, just above none."""
    from nodes.anticipation import window_threshold

    t = np.arange(200) / FPS
    theta = 0.05 * np.sin(2 * np.pi * t / 2.0)  # |theta''| <= 0.49 rad/s^2
    pose = PoseTrajectory(["root.x", "root.y", "bob.theta"], np.c_[0 * t, 0 * t, theta], FPS)
    logs: list[str] = []
    ctx = types.SimpleNamespace(node_id="a", progress=lambda *a, **k: None, log=logs.append)
    params = AnticipationParams()
    run_anticipation(ctx, params, pose)
    highest = window_threshold(theta, FPS, params)
    assert 0.4 < highest < 0.5, highest
    said = [m for m in logs if m.startswith("column 'bob.theta': no anticipation window")]
    assert len(said) == 1 and f"{highest:.3g}" in said[0], logs
    below = anticipate(theta, FPS, params.model_copy(update={"accel_threshold": 0.99 * highest}))
    above = anticipate(theta, FPS, params.model_copy(update={"accel_threshold": 1.01 * highest}))
    assert len(below[1]) >= 1 and above[1] == []


def test_metronome_truth_and_node_events() -> None:
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="metronome", frames=120, width=320, height=240))
    ctx = types.SimpleNamespace(node_id="a", progress=lambda *a, **k: None, log=lambda m: None)
    result = run_anticipation(ctx, AnticipationParams(), truth.pose)
    windows = [e for e in result["events"].of_kind("window") if "skipped" not in e]
    assert len(windows) >= 5  # a turn every 0.6 s over 4 s
    assert all(e["case"] == 1 and len(e["landmarks"]) == 5 for e in windows)
    assert {e["column"] for e in windows} == {"beater.theta"}  # the base does not move
    before, after = truth.pose.column("beater.theta"), result["pose"].column("beater.theta")
    assert np.array_equal(truth.pose.column("base.theta"), result["pose"].column("base.theta"))
    for e in windows:  # each dip goes past the turn-around by E
        seg = after[e["tau"] : e["working_end"] + 1] - before[e["tau"]]
        assert (e["direction"] * seg).max() > 0.5 * e["depth"] > 0


def test_params_validate_order() -> None:
    with pytest.raises(ValueError):
        AnticipationParams(pause=0.5, skew=0.4, release=0.8)
    with pytest.raises(ValueError):
        AnticipationParams(derivative_window=8)


def test_node_rejects_unknown_column() -> None:
    from engine.registry import NodeError

    pose = PoseTrajectory(["root.x", "root.y", "a.theta"], np.zeros((20, 3)), FPS)
    ctx = types.SimpleNamespace(node_id="a", progress=lambda *a, **k: None, log=lambda m: None)
    with pytest.raises(NodeError, match="nope.theta"):
        run_anticipation(ctx, AnticipationParams(columns=["nope.theta"]), pose)


def test_plot_node_writes_png(tmp_path) -> None:
    import cv2

    from nodes.plot import PlotParams, run_plot_pose

    theta = turnarounds()
    values = np.column_stack([np.zeros_like(theta), np.zeros_like(theta), theta])
    pose = PoseTrajectory(["root.x", "root.y", "beater.theta"], values, FPS)
    ctx = types.SimpleNamespace(node_id="p", progress=lambda *a, **k: None, log=lambda m: None)
    result = run_anticipation(ctx, AnticipationParams(accel_threshold=5.0), pose)
    path = tmp_path / "plots" / "a.png"
    image = run_plot_pose(
        ctx, PlotParams(path=str(path)), pose, after=result["pose"], events=result["events"]
    )["image"]
    assert image.pixels.shape == (260, 1400, 3) and image.pixels.dtype == np.uint8
    on_disk = cv2.imread(str(path))
    assert np.array_equal(on_disk, image.pixels)
    # the output curve (red) is drawn: many pixels differ from the white background
    assert np.mean(np.any(image.pixels < 200, axis=2)) > 0.02


def test_tracking_noise_does_not_add_windows() -> None:
    """1 deg of per-frame noise (worse than our tracker) on the metronome: one window per turn."""
    from nodes.synth import SynthParams, figure_truth

    truth = figure_truth(SynthParams(figure="metronome", frames=150, width=320, height=240))
    theta = truth.pose.column("beater.theta")
    _, clean = anticipate(theta, FPS, AnticipationParams())
    noisy = theta + np.random.default_rng(0).normal(0, np.radians(1.0), len(theta))
    _, windows = anticipate(noisy, FPS, AnticipationParams())
    taus = [w.tau for w in windows if not w.skipped]
    assert len(taus) == len([w for w in clean if not w.skipped]) >= 7
    turns = [
        i
        for i in range(1, len(theta) - 1)
        if (theta[i] - theta[i - 1]) * (theta[i + 1] - theta[i]) <= 0
    ]
    assert all(min(abs(t - u) for u in turns) <= 1 for t in taus)
