"""nodes/parallel.py: per-frame work on threads gives a plain loop's results."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from nodes.parallel import each_frame


def frames_counted(pulled: list[int]):
    for t in itertools.count():
        pulled.append(t)
        yield np.full((8, 8), t, np.float32)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_each_frame_writes_each_row_and_pulls_only_count_frames(workers: int) -> None:
    out = np.zeros((25, 8))
    pulled: list[int] = []
    each_frame(frames_counted(pulled), 25, lambda t, f: out.__setitem__(t, f.sum(0)), workers)
    assert np.array_equal(out, np.arange(25)[:, None] * 8.0 * np.ones((1, 8)))
    assert pulled == list(range(25))  # an endless clip: no frame decoded past the count


def test_each_frame_raises_the_works_error() -> None:
    def work(t: int, _frame) -> None:
        if t == 7:
            raise ValueError("frame 7 is bad")

    with pytest.raises(ValueError, match="frame 7 is bad"):
        each_frame(frames_counted([]), 20, work, 2)
