"""Per-frame work on the machine's cores: loops over a clip whose frames are independent
(``each_frame``), and decoding run ahead of a loop whose frames are not (``prefetch``)."""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def each_frame(
    frames: Iterable[np.ndarray],
    count: int,
    work: Callable[[int, np.ndarray], None],
    workers: int | None = None,
) -> None:
    """Call ``work(t, frame)`` for the first ``count`` frames, on ``workers`` threads (default:
    the CPUs, at most 4). Worth it where the work is large numpy arrays and OpenCV calls, which
    release the GIL. ``work`` must write only what belongs to frame t, so the results are those of
    a plain loop; frames are decoded on the calling thread, at most 2 x workers in flight. The
    first exception raised by ``work`` is re-raised."""
    workers = workers or min(os.cpu_count() or 1, 4)
    if workers == 1:
        for t, frame in zip(range(count), frames, strict=False):
            work(t, frame)
        return
    with ThreadPoolExecutor(workers, thread_name_prefix="frame") as pool:
        pending: deque = deque()
        for t, frame in zip(range(count), frames, strict=False):
            pending.append(pool.submit(work, t, frame))
            if len(pending) >= 2 * workers:
                pending.popleft().result()
        while pending:
            pending.popleft().result()


def prefetch(frames, depth: int = 4):
    """Iterate ``frames`` with decoding run ahead in a background thread (PyAV and OpenCV release
    the GIL), so decode overlaps tracking on a second core. Holds at most ``depth`` frames."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def produce() -> None:
        try:
            for frame in frames:
                while not stop.is_set():
                    try:
                        q.put(frame, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as exc:  # re-raised in the consumer
            q.put(exc)

    thread = threading.Thread(target=produce, name="track-decode", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        thread.join(timeout=5)
