"""signal.turning_points: the stability sieve (ALGORITHMS.md, paper eq. 15)."""

from __future__ import annotations

import types

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nodes.signal import TurningPointsParams, run_turning_points, stability_sieve, survival_distance


def clean_extrema(period: float, phase: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time maxima and minima of sin(2 pi t / period + phase), a little beyond [0, n)."""
    k = np.arange(-2, n / period + 3)
    maxima = ((np.pi / 2 - phase) / (2 * np.pi) + k) * period
    minima = ((3 * np.pi / 2 - phase) / (2 * np.pi) + k) * period
    return maxima, minima


def sample_extremum(z: np.ndarray, x: float, period: float, sign: int) -> int:
    """The noisy signal's own extremum within a quarter period of the true one at x."""
    lo, hi = int(max(0, np.ceil(x - period / 4))), int(min(len(z), np.floor(x + period / 4) + 1))
    return lo + int(np.argmax(sign * z[lo:hi]))


def check_found(true: np.ndarray, found: np.ndarray, n: int, guard: int) -> tuple[list, list]:
    """(true extrema inside the clip with no found one within 2 frames, found ones with no true one
    within 2 frames). Truth within ``guard`` + 2 frames of an end is not required (the sieve reports
    no turning point within ``guard`` of an end: it cannot tell one from the clip's edge there), but
    every found one must be real."""
    inner = true[(true >= guard + 2) & (true <= n - 3 - guard)]
    missed = [float(x) for x in inner if len(found) == 0 or np.min(np.abs(found - x)) > 2]
    near = true[(true >= -2.5) & (true <= n + 1.5)]
    spurious = [int(f) for f in found if np.min(np.abs(near - f)) > 2]
    return missed, spurious


@settings(
    max_examples=30,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    period=st.floats(8.0, 16.0),
    cycles=st.floats(3.0, 8.0),
    phase=st.floats(0.0, 2 * np.pi),
    seed=st.integers(0, 2**16),
)
def test_noisy_sinusoids_10db(period: float, cycles: float, phase: float, seed: int) -> None:
    n = int(round(period * cycles))
    t = np.arange(n)
    amplitude = 1.0
    clean = amplitude * np.sin(2 * np.pi * t / period + phase)
    noise_sigma = amplitude / np.sqrt(2 * 10.0)  # SNR = (A^2 / 2) / sigma^2 = 10 dB
    z = clean + np.random.default_rng(seed).normal(0.0, noise_sigma, n)
    true_max, true_min = clean_extrema(period, phase, n)
    # No method that keeps turning points on samples can beat the data: where the noise itself puts
    # the sample extremum more than 2 frames from the true one (about 9% of draws at these
    # periods), the bound is unattainable and the example is not used (docs/cues.md).
    for true, sign in ((true_max, 1), (true_min, -1)):
        for x in true[(true >= 0) & (true <= n - 1)]:
            assume(abs(sample_extremum(z, x, period, sign) - x) <= 2)
    tp = stability_sieve(z)
    assert abs(tp.tau0 - period / 2) <= 0.25 * period / 2, (tp.tau0, period / 2)
    guard = tp.edge_guard
    for true, found in ((true_max, tp.maxima), (true_min, tp.minima)):
        missed, spurious = check_found(true, found, n, guard)
        assert not missed, f"missed true extrema {missed}"
        assert not spurious, f"spurious extrema {spurious}"


def test_clean_signal_turning_points_never_move() -> None:
    """On clean signals every reported turning point is the exact sample extremum of the signal."""
    for period, phase, n in ((20.0, 0.3, 130), (33.0, 1.9, 200), (12.5, 4.0, 90)):
        t = np.arange(n)
        z = np.sin(2 * np.pi * t / period + phase) + 0.3 * np.sin(2 * np.pi * t / (3 * period))
        tp = stability_sieve(z)
        for f in tp.maxima:
            assert z[f] >= z[f - 1] and z[f] >= z[f + 1]
        for f in tp.minima:
            assert z[f] <= z[f - 1] and z[f] <= z[f + 1]
        # every interior local extremum of the clean signal away from the ends is reported unmoved
        local_max = [i for i in range(1, n - 1) if z[i] > z[i - 1] and z[i] >= z[i + 1]]
        local_min = [i for i in range(1, n - 1) if z[i] < z[i - 1] and z[i] <= z[i + 1]]
        g = tp.edge_guard
        assert set(i for i in local_max if g <= i < n - g) <= set(tp.maxima.tolist())
        assert set(i for i in local_min if g <= i < n - g) <= set(tp.minima.tolist())


def test_equal_peaks_give_half_period() -> None:
    """Exactly periodic peaks (ties) do not make every tau stable: ties go to the earlier sample."""
    period = 36
    t = np.arange(144)
    z = np.abs(((t + 9) % period) - period / 2)  # triangle: peaks at 27 + 36k, troughs at 9 + 36k
    tp = stability_sieve(z)
    assert abs(tp.tau0 - period / 2) <= 0.25 * period / 2
    assert tp.edge_guard == 9  # tau0 / 2: the peak at 135, 8 frames from the end, is not reported
    assert tp.maxima.tolist() == [27, 63, 99]
    assert tp.minima.tolist() == [9, 45, 81, 117]


def test_survival_distance_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    z = np.round(rng.normal(size=60), 1)  # with ties
    d = survival_distance(z)
    for t in range(len(z)):
        expected = np.inf
        for tau in range(1, len(z)):
            lo, hi = max(0, t - tau), min(len(z), t + tau + 1)
            window = z[lo:hi]
            earlier_tie = np.any(z[lo:t] >= z[t])
            if window.max() > z[t] or earlier_tie:
                expected = tau
                break
        assert d[t] == expected, (t, d[t], expected)


def test_node_outputs_events_per_column() -> None:
    from nodes.kinematics import PoseTrajectory

    t = np.arange(120)
    values = np.stack(
        [np.zeros(120), np.zeros(120), np.sin(2 * np.pi * t / 30), np.cos(2 * np.pi * t / 24)], 1
    )
    pose = PoseTrajectory(["root.x", "root.y", "a.theta", "b.theta"], values, 30.0)
    ctx = types.SimpleNamespace(node_id="tp", progress=lambda *a, **k: None, log=lambda m: None)
    events = run_turning_points(ctx, TurningPointsParams(), pose)["events"]
    records = events.of_kind("turning_points")
    assert [r["column"] for r in records] == ["a.theta", "b.theta"]
    assert abs(records[0]["tau0"] - 15) <= 0.25 * 15
    assert abs(records[1]["tau0"] - 12) <= 0.25 * 12
    for record, z in zip(records, (values[:, 2], values[:, 3]), strict=True):
        guard = int(round(record["tau0"] / 2))
        local_max = [i for i in range(guard, 120 - guard) if z[i] >= z[i - 1] and z[i] > z[i + 1]]
        local_min = [i for i in range(guard, 120 - guard) if z[i] <= z[i - 1] and z[i] < z[i + 1]]
        assert record["maxima"] == local_max and record["minima"] == local_min
        assert len(local_max) >= 3 and len(local_min) >= 3
