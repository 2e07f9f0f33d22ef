"""cue.cartoon_filter: the Cartoon Animation Filter of Wang et al. (SIGGRAPH 2006), the peer
method.

x*(t) = x(t) - amplitude * (x conv LoG_sigma)(t), LoG_sigma = d^2/dt^2 of a Gaussian of width
sigma (the issue's x + x conv -LoG): where x accelerates, the output first moves against the
acceleration (anticipation) and after a stop it overshoots (follow-through). The kernel is in
frames; ``width_s`` is given in seconds and converted with the trajectory's fps.
Width: given, or automatic (``width_s`` = 0): the LoG's frequency response
-w^2 exp(-sigma^2 w^2 / 2) peaks at w = sqrt(2) / sigma, so sigma = sqrt(2) / w_d with w_d the
dominant angular frequency of the signal's velocity (the largest peak of the first difference's
power spectrum).
Ends: the signal is extended by point reflection (x(-k) = 2 x(0) - x(k)), which keeps a line a line,
so a constant velocity is returned unchanged (the kernel sums to zero and is symmetric).
The amplitude is dimensionless: the kernel is sigma^2 G'', so amplitude 1 moves a velocity step by
the same fraction of v sigma at any width.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node


class CartoonParams(BaseModel):
    amplitude: float = Field(
        1.0,
        ge=0.0,
        le=20.0,
        description="strength of the filter (x sigma^2 LoG)",
        json_schema_extra={"unit": "1"},
    )
    width_s: float = Field(
        0.0,
        ge=0.0,
        le=100.0,
        description="Gaussian width sigma of the LoG; 0 = automatic from the dominant frequency",
        json_schema_extra={"unit": "s"},
    )
    columns: list[str] = Field(
        default_factory=list,
        description="pose columns to filter; empty = every angle column",
        json_schema_extra={"unit": "column names"},
    )


def log_kernel(sigma: float) -> np.ndarray:
    """sigma^2 * d^2/dt^2 of a unit-area Gaussian, sampled over +-4 sigma (frames); sums to 0."""
    half = max(1, int(np.ceil(4 * sigma)))
    t = np.arange(-half, half + 1, dtype=np.float64)
    g = np.exp(-0.5 * (t / sigma) ** 2)
    g /= g.sum()
    k = g * ((t / sigma) ** 2 - 1.0)  # sigma^2 G''
    k -= g * k.sum()  # exact zero sum, still symmetric (zero first moment)
    return k


def automatic_sigma(x: np.ndarray) -> float:
    """sigma (frames) tuned to the dominant frequency of the velocity (module doc)."""
    v = np.diff(np.asarray(x, dtype=np.float64))
    if len(v) < 4 or not np.any(v != v[0]):
        return 2.0
    power = np.abs(np.fft.rfft(v - v.mean())) ** 2
    freqs = np.fft.rfftfreq(len(v))  # cycles per frame
    k = 1 + int(np.argmax(power[1:]))
    omega = 2 * np.pi * freqs[k]
    return float(np.clip(np.sqrt(2.0) / omega, 1.0, len(x) / 4))


def _reflected(x: np.ndarray, t: int) -> float:
    """x at frame t, extended by point reflection about the end samples, repeatedly if needed
    (every composition of point reflections maps a line onto itself)."""
    n = len(x)
    sign, offset = 1.0, 0.0  # value = offset + sign * x[t]
    while t < 0 or t > n - 1:
        if t < 0:
            offset, sign, t = offset + sign * 2 * x[0], -sign, -t
        else:
            offset, sign, t = offset + sign * 2 * x[-1], -sign, 2 * (n - 1) - t
    return offset + sign * x[t]


def cartoon_filter(x: np.ndarray, sigma_frames: float, amplitude: float) -> np.ndarray:
    """x* = x - amplitude (x conv sigma^2 LoG), point-reflected ends; x (T,), sigma in frames."""
    x = np.asarray(x, dtype=np.float64)
    k = log_kernel(sigma_frames)
    half = len(k) // 2
    n = len(x)
    if n < 2:
        return x.copy()
    ext = np.array([_reflected(x, int(t)) for t in range(-half, n + half)])
    response = np.convolve(ext, k[::-1], mode="valid")
    return x - amplitude * response


@node(
    "cue.cartoon_filter",
    version=1,
    params=CartoonParams,
    inputs={"pose": "PoseTrajectory"},
    outputs={"pose": "PoseTrajectory"},
)
def run_cartoon_filter(ctx, params: CartoonParams, pose):
    """The Cartoon Animation Filter (Wang et al. 2006) on each chosen column, for comparison."""
    from nodes.anticipation import selected_columns

    columns = selected_columns(pose, params.columns)
    if len(pose) < 2:
        raise NodeError(f"cue.cartoon_filter: {len(pose)} frames, need at least 2")
    values = pose.values.copy()
    for i, name in enumerate(columns):
        j = pose.columns.index(name)
        sigma = params.width_s * pose.fps if params.width_s > 0 else automatic_sigma(values[:, j])
        values[:, j] = cartoon_filter(pose.values[:, j], sigma, params.amplitude)
        ctx.log(f"cue.cartoon_filter: column {name!r}, sigma {sigma:.2f} frames")
        ctx.progress(i + 1, len(columns), name)
    return {"pose": pose.with_values(values)}
