"""pivot.detect on real footage (../shared/data; skipped with a reason where it is absent).

toy_robot_lego barely moves: no pivot may be claimed, and the messages must say why. The outlines
are rough polygons drawn by eye on frame 0 (tests/data/toy_robot_lego.contours.json).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nodes.pivot_params import PivotParams
from nodes.pivots import detect_pivots

DATA = Path(__file__).parent / "data"


def test_toy_robot_claims_no_pivot_and_says_why(shared_data):
    from nodes.track import TrackParams, track_parts
    from nodes.video import Video, probe

    path = shared_data / "toy_robot_lego" / "small_robot.mp4"
    fps, w, h, n = probe(path)
    outlines = json.loads((DATA / "toy_robot_lego.contours.json").read_text())["parts"]
    polygons = {k: np.array(v, float) for k, v in outlines.items()}
    tracks = track_parts(Video(path, fps, w, h, n).frames(), polygons, TrackParams(), fps=fps)
    graph = detect_pivots(tracks, PivotParams())
    accepted = [(e["a"], e["b"], e["why"]) for e in graph.edges if e["accepted"]]
    assert accepted == []
    text = "\n".join(graph.messages)
    assert "no pivot claimed anywhere in the clip" in text
    # the still parts are named with how little they turn
    for name in ("arm", "foot", "body"):
        assert f"part {name!r}: no pivot" in text
    assert "rotate by at most" in text and "(min_rotation 2 deg)" in text
