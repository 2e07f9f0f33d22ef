"""cue.cartoon_filter: the Cartoon Animation Filter (Wang et al. 2006), the peer method."""

from __future__ import annotations

import types

import numpy as np
import pytest

from nodes.cartoon import (
    CartoonParams,
    automatic_sigma,
    cartoon_filter,
    log_kernel,
    run_cartoon_filter,
)
from nodes.kinematics import PoseTrajectory


def rest_move_rest(n: int = 120, t0: int = 40, t1: int = 80, v: float = 0.02) -> np.ndarray:
    """At rest, then a step in velocity to v (per frame) at t0, back to rest at t1."""
    t = np.arange(n)
    return v * np.clip(t - t0, 0, t1 - t0)


def test_kernel_sums_to_zero_and_is_symmetric() -> None:
    for sigma in (1.0, 2.5, 7.3):
        k = log_kernel(sigma)
        assert abs(k.sum()) < 1e-15
        assert np.allclose(k, k[::-1], atol=1e-17)


@pytest.mark.parametrize("sigma", [2.0, 4.0])
def test_velocity_step_anticipates_and_overshoots(sigma: float) -> None:
    x = rest_move_rest()
    y = cartoon_filter(x, sigma, amplitude=1.0)
    before = y[:40]
    assert before.min() < -1e-3  # moves back before it starts: anticipation
    assert np.argmin(y[:60]) <= 40 and y[39] < 0
    after = y[80:]
    assert after.max() > x[-1] + 1e-3  # goes past where it stops: overshoot (follow-through)
    assert np.argmax(y) >= 80 and y[81] > x[-1]
    # expected size of both (continuous time): amplitude v sigma^2 G(0) = v sigma / sqrt(2 pi);
    # sampling a Gaussian of 2 frames costs about 10 %
    expected = 0.02 * sigma / np.sqrt(2 * np.pi)
    assert -before.min() == pytest.approx(expected, rel=0.15)
    assert after.max() - x[-1] == pytest.approx(expected, rel=0.15)
    # far from the changes it does nothing
    assert np.max(np.abs(y[: 40 - int(5 * sigma)] - x[: 40 - int(5 * sigma)])) < 1e-9
    calm = slice(40 + int(4 * sigma) + 1, 80 - int(4 * sigma) - 1)  # beyond the kernel's reach
    assert np.max(np.abs(y[calm] - x[calm])) < 1e-9


def test_constant_velocity_is_unchanged() -> None:
    x = 0.3 + 0.017 * np.arange(90)
    for sigma in (1.5, 6.0, 40.0):  # also a kernel longer than the signal
        assert np.max(np.abs(cartoon_filter(x, sigma, 2.0) - x)) < 1e-12


def test_automatic_width_follows_the_dominant_frequency() -> None:
    for period in (24.0, 48.0):
        t = np.arange(240)
        sigma = automatic_sigma(np.sin(2 * np.pi * t / period))
        assert sigma == pytest.approx(np.sqrt(2) * period / (2 * np.pi), rel=0.1)


def test_node_filters_chosen_columns_only() -> None:
    x = rest_move_rest()
    values = np.column_stack([np.zeros(120), np.zeros(120), x, x])
    pose = PoseTrajectory(["root.x", "root.y", "a.theta", "b.theta"], values, 30.0)
    ctx = types.SimpleNamespace(node_id="c", progress=lambda *a, **k: None, log=lambda m: None)
    params = CartoonParams(width_s=0.1, columns=["a.theta"])
    out = run_cartoon_filter(ctx, params, pose)["pose"]
    assert np.array_equal(out.column("b.theta"), x)
    assert np.allclose(out.column("a.theta"), cartoon_filter(x, 3.0, 1.0))
