"""Savitzky-Golay smoothing and derivatives along axis 0, as ``scipy.signal.savgol_filter`` with
``mode="interp"`` (the same numbers to rounding: tests/test_savgol.py).

Written out in numpy because importing ``scipy.signal`` takes ~1.1 s (it pulls in scipy.stats),
which every run of cue.anticipation or cue.deform paid for a few dozen multiply-adds.
"""

from __future__ import annotations

from math import factorial

import numpy as np


def savgol_weights(window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    """(window,) weights w: sum_k w[k] x[i - window // 2 + k] is the ``deriv``-th derivative (per
    unit of ``delta``) at sample i of the degree-``order`` least-squares polynomial through the
    window centred on i."""
    if deriv > order:
        return np.zeros(window)
    offsets = np.arange(window, dtype=np.float64) - window // 2
    design = offsets ** np.arange(order + 1, dtype=np.float64).reshape(-1, 1)
    unit = np.zeros(order + 1)
    unit[deriv] = factorial(deriv) / delta**deriv
    return np.linalg.lstsq(design, unit, rcond=None)[0]


def _edge_polynomial(block: np.ndarray, order: int, deriv: int, at: np.ndarray) -> np.ndarray:
    """The ``deriv``-th derivative, at sample positions ``at``, of the degree-``order`` polynomial
    fitted to ``block`` (window, N) column by column (per sample)."""
    coeffs = np.polyfit(np.arange(block.shape[0], dtype=np.float64), block, order)  # highest first
    for _ in range(deriv):
        powers = np.arange(coeffs.shape[0] - 1, 0, -1, dtype=np.float64).reshape(-1, 1)
        coeffs = coeffs[:-1] * powers
    if coeffs.shape[0] == 0:
        return np.zeros((len(at), block.shape[1]))
    return np.stack([np.polyval(c, at) for c in coeffs.T], axis=1)


def savgol_filter(
    values: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0
) -> np.ndarray:
    """Savitzky-Golay filter of ``values`` (T, ...) along axis 0: the ``deriv``-th derivative
    (per unit of ``delta``, e.g. seconds per frame) of a degree-``order`` polynomial fitted over
    an odd ``window`` of samples around each one; the first and last ``window // 2`` samples from
    one polynomial fitted to the first and last ``window`` samples."""
    x = np.asarray(values, dtype=np.float64)
    n = x.shape[0]
    if window % 2 == 0 or not order < window <= n:
        raise ValueError(f"need an odd window with order < window <= {n}: {window}, {order}")
    flat = x.reshape(n, -1)
    half = window // 2
    out = np.empty_like(flat)
    w = savgol_weights(window, order, deriv, delta)
    out[half : n - half] = np.lib.stride_tricks.sliding_window_view(flat, window, axis=0) @ w
    at = np.arange(half, dtype=np.float64)
    scale = delta**deriv
    out[:half] = _edge_polynomial(flat[:window], order, deriv, at) / scale
    out[n - half :] = _edge_polynomial(flat[n - window :], order, deriv, at + window - half) / scale
    return out.reshape(x.shape)
