"""nodes.savgol against scipy.signal.savgol_filter (mode "interp") and against exact derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from nodes.savgol import savgol_filter


@pytest.mark.parametrize("shape", [(5,), (10,), (30, 3), (151, 2, 4)])
def test_same_numbers_as_scipy(shape: tuple[int, ...]) -> None:
    from scipy.signal import savgol_filter as scipy_savgol

    rng = np.random.default_rng(len(shape) * 100 + shape[0])
    x = np.cumsum(rng.normal(size=shape), axis=0)
    for window in (5, 7, 9, 21):
        for order in (1, 2, 3, 4):
            if window > shape[0] or order >= window:
                continue
            for deriv in range(5):
                want = scipy_savgol(x, window, order, deriv=deriv, delta=1 / 30, axis=0)
                got = savgol_filter(x, window, order, deriv=deriv, delta=1 / 30)
                assert got.shape == want.shape
                scale = max(1.0, float(np.abs(want).max()))
                assert np.abs(got - want).max() <= 1e-9 * scale, (window, order, deriv)


def test_a_cubic_is_differentiated_exactly_to_the_ends() -> None:
    """A cubic fit reproduces a cubic: its derivatives at every sample, the ends included."""
    fps = 25.0
    t = np.arange(40) / fps
    x = 2.0 * t**3 - t**2 + 0.5 * t + 3.0
    for deriv, exact in enumerate([x, 6 * t**2 - 2 * t + 0.5, 12 * t - 2, np.full_like(t, 12)]):
        got = savgol_filter(x, 9, 3, deriv=deriv, delta=1 / fps)
        assert np.abs(got - exact).max() <= 1e-8 * max(1.0, float(np.abs(exact).max())), deriv
    assert not savgol_filter(x, 9, 3, deriv=4, delta=1 / fps).any()


def test_bad_windows_say_what_is_wrong() -> None:
    with pytest.raises(ValueError, match="odd window"):
        savgol_filter(np.zeros(10), 6, 3)
    with pytest.raises(ValueError, match="odd window"):
        savgol_filter(np.zeros(4), 5, 3)
