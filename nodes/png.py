"""Writing a still as PNG to a user's path: encoded first, then written atomically (a temp file
beside it, then a rename), so a failure leaves no half-written file and an old one in place."""

from __future__ import annotations

import numpy as np

from engine.registry import NodeError


def write_png(path: str, pixels: np.ndarray, what: str) -> None:
    """Write ``pixels`` (uint8 BGR or BGRA) to ``path``; a NodeError naming ``what`` (the node
    or parameter) and the path if it cannot be encoded."""
    import cv2

    from engine.fsutil import atomic_output

    ok, buf = cv2.imencode(".png", pixels)
    if not ok:
        raise NodeError(f"{what}: cannot encode a PNG for {path}")
    with atomic_output(path) as tmp:
        tmp.write_bytes(buf.tobytes())
