"""The recovery chain on real footage: video.read -> contours.load -> snake.fit -> track.parts ->
pivot.detect, with outlines drawn by eye on frame 0 (tests/data/<clip>.contours.json).

Skipped with a reason where ../shared/data is absent (conftest ``shared_data``). Measured figures
that miss the issue's bound are kept as strict xfails whose reason gives the figure (see the
report in docs/snake.md, "Real footage").
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from nodes.geometry import polygon_iou
from nodes.io import load_contours, read_video
from nodes.snake import fit_contours
from nodes.snake_params import SnakeParams

DATA = Path(__file__).parent / "data"
# smooth, fast bobs: a wider LK window, one more pyramid level, laxer correlation while tracking and
# when recovering (FAST_BOB without the two correlation settings loses the bauble in 276 of 305
# frames), rigid motions, and the colour silhouette where the appearance fails. Measured 25 Dec
# against the red pixels' centroid (which leaves out the metal cap; offset by frame 0's): lost 0,
# centroid within 0.53 px median, 2.6 px max (the silhouette takes the 192 frames where the blurred
# ball's 13 corners no longer match rigidly). With similarities instead (the setting until 25 Dec):
# lost 0, but the polygon shrank to 0.81-1.06 of its size with the blur, centroid 2.5 px median,
# 6.1 px max, and the world pivot came out 212 px (13% of the pendulum) from the red arc's centre.
FAST_BOB = dict(
    window=21,
    pyramid_levels=4,
    track_correlation=0.1,
    recover_correlation=0.4,
    max_photometric=6.0,
    allow_scale=False,
    silhouette="fallback",
)
# a ball that spins on its string: its texture never looks like the reference frame again, so no
# correlation floor while tracking, and rigid motions (similarities shrink the polygon to a point:
# measured scale 0.11 by frame 300). Its position comes from its colour silhouette wherever that
# matches (track.parts silhouette "prefer", v4: the back-projection's edges matched): measured,
# frames 122-721, lost 0 of 600, world pivot (282, -173) px from the arc, radius 297 px, distance
# spread 1.4% (blur sigma 1-3 px: 1.3-1.9%; v3, which matched the back-projection itself and was
# pulled by the spinning beads' colours: pivot (283, -117), radius 242 px, spread 2.6%). With
# "fallback" (silhouette only where the appearance fails) the drifting appearance fits win: lost
# 27 (v3: 41), no arc accepted. Without it: lost 269-411 of 600.
SPINNING_BOB = dict(
    FAST_BOB,
    track_correlation=-1.0,
    recover_correlation=0.2,
    allow_scale=False,
    silhouette="prefer",
)


def recover(
    shared_data: Path,
    clip: str,
    path: str,
    frames: int | None = None,
    snake: SnakeParams | None = None,
    pivots: dict | None = None,
    outlines: str = "contours",
    fit: bool = True,
    **track,
):
    """The chain from the outlines' frame (the contours JSON's "frame") for ``frames`` frames;
    ``fit`` False: the outlines are used as the polygons, without snake.fit."""
    from nodes.pivot_params import PivotParams
    from nodes.pivots import detect_pivots
    from nodes.track import TrackParams, track_parts

    contours = load_contours(DATA / f"{clip}.{outlines}.json")
    start = contours.frame
    video, _ = read_video(
        shared_data / path, start=start, stop=None if frames is None else start + frames
    )
    contours.frame, contours.size = 0, video.size  # frame relative to the clip's range
    if fit:
        polygons = fit_contours(video.frame(0), contours, snake or SnakeParams())
    else:
        polygons = {k: np.asarray(v, float) for k, v in contours.parts.items()}
    tracks = track_parts(video.frames(), polygons, TrackParams(**track), fps=video.fps)
    return video, polygons, tracks, detect_pivots(tracks, PivotParams(**(pivots or {})))


@functools.cache
def recover_bauble(shared_data: Path, outlines: str = "polygons", **track):
    """``recover`` on pendulum_bauble from its polygon drawn along the bob, or (``outlines``
    "contours") through snake.fit from its rough outline; cached, as several tests read one run."""
    clip = ("pendulum_bauble", "pendulum_bauble/pendulum_bauble.mp4")
    return recover(shared_data, *clip, outlines=outlines, fit=outlines == "contours", **track)


def red_mask(frame: np.ndarray, threshold: float = 50) -> np.ndarray:
    """Pixels of the red bauble: red above green and blue (BGR) by more than ``threshold``."""
    b, g, r = (frame[..., i].astype(int) for i in range(3))
    return (r - np.maximum(g, b)) > threshold


def test_bauble_tracked_with_similarities_is_told_of_rigid_motions(shared_data: Path) -> None:
    """The bauble's former settings (FAST_BOB with similarities, no silhouette): found on every
    frame but shrunk by the blur, and track.parts says so, naming the setting; with FAST_BOB
    (rigid) it does not. Measured 25 Dec: scale 0.81-1.06."""
    _, _, tracks, _ = recover_bauble(
        shared_data, **dict(FAST_BOB, allow_scale=True, silhouette="off")
    )
    told = [e for e in tracks.meta["events"] if "tracked size varies" in e]
    assert len(told) == 1 and "allow_scale: false" in told[0], tracks.meta["events"]
    _, _, rigid, _ = recover_bauble(shared_data, **FAST_BOB)
    assert not [e for e in rigid.meta["events"] if "tracked size varies" in e]


def bauble_and_cap(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """bool masks (H, W) of the bauble with its cap, and of the cap alone: the body is its red
    pixels at half the body's red contrast (a blurred edge's true position); the cap, the pixels
    more than 40 grey levels (largest channel) from the wall's median within 12 px of the body's
    centre column, from 20 px above the body's top to 4 px below it; with the body, the
    connected piece."""
    import cv2

    b, g, r = (frame[..., i].astype(int) for i in range(3))
    contrast = r - np.maximum(g, b)
    body = red_mask(frame, 0.5 * float(np.median(contrast[red_mask(frame)])))
    ys, xs = np.nonzero(body)
    wall = np.median(frame[~body].reshape(-1, 3), axis=0)
    rows = np.arange(frame.shape[0])[:, None]
    cap = np.abs(frame.astype(int) - wall).max(axis=2) > 40
    cap &= (rows > ys.min() - 20) & (rows < ys.min() + 4)
    cap &= np.abs(np.arange(frame.shape[1])[None] - xs.mean()) < 12
    _, labels = cv2.connectedComponents((body | cap).astype(np.uint8))
    both = labels == labels[int(ys.mean()), int(xs.mean())]
    return both, cap & both & ~body


def test_snake_wraps_the_real_bauble(shared_data: Path) -> None:
    """The fitted outline against the bauble with its metal cap (``bauble_and_cap``), from the
    outline drawn ~10 px outside both (tests/data/pendulum_bauble.contours.json): the issue's
    IoU bound, and the cap inside the fit (re-rendered at a new pose, a cap left out stays
    behind). Measured 25 Dec: IoU 0.916, 91% of the cap's pixels inside; from the circle drawn
    before, which did not follow the cap, 0.878 and 51% (its foot only)."""
    from nodes.background import fill_polygons

    video, _ = read_video(shared_data / "pendulum_bauble" / "pendulum_bauble.mp4", stop=1)
    contours = load_contours(DATA / "pendulum_bauble.contours.json", size=video.size)
    frame = video.frame(0)
    fitted = fit_contours(frame, contours, SnakeParams())["bob"]
    both, cap = bauble_and_cap(frame)
    iou = polygon_iou(fitted, pixel_outline(both))
    assert iou >= 0.90, f"snake vs bauble and cap IoU {iou:.3f}"
    inside = fill_polygons(both.shape, [fitted]) > 0
    assert (inside & cap).sum() >= 0.7 * cap.sum(), f"{(inside & cap).sum()} of {cap.sum()} cap px"


def test_snake_wraps_the_real_waving_arms(shared_data: Path) -> None:
    """wave_arms_frontal frame 0, outlines drawn as polygons with sharp corners: every fit is a
    simple polygon (snake.fit v6 cuts the swallowtails the offset makes at the corners), and each
    arm's fit (upper arm and forearm, outside the torso's outline) against the arm's dark skin
    and sleeve there, its edge at half the contrast between skin and ground (the 5th and 50th
    percentile greys inside the arm's outlines). The arms are ~7 px wide; their split at the
    elbow and the sleeve's edge cost IoU."""
    import cv2
    import shapely

    from nodes.io import self_intersection

    video, _ = read_video(shared_data / "wave_arms_frontal" / "waving.avi", stop=1)
    contours = load_contours(DATA / "wave_arms_frontal.contours.json", size=video.size)
    frame = video.frame(0)
    fitted = fit_contours(frame, contours, SnakeParams())
    assert {n: self_intersection(p) for n, p in fitted.items()} == dict.fromkeys(fitted)
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(float)
    torso = shapely.Polygon(contours.parts["torso"])
    for side in "RL":
        drawn = [contours.parts[f"{link}_{side}"] for link in ("upper_arm", "forearm")]
        region = np.zeros(grey.shape, np.uint8)
        for outline in drawn:
            cv2.fillPoly(region, [np.round(outline).astype(np.int32)], 1)
        cv2.fillPoly(region, [np.round(contours.parts["torso"]).astype(np.int32)], 0)
        inside = region > 0
        skin, ground = np.percentile(grey[inside], [5, 50])
        arm = shapely.Polygon(pixel_outline(inside & (grey < 0.5 * (skin + ground))))
        fit = shapely.union_all(
            [shapely.Polygon(fitted[f"{link}_{side}"]) for link in ("upper_arm", "forearm")]
        ).difference(torso)
        iou = fit.intersection(arm).area / fit.union(arm).area
        # measured 0.709 (R) and 0.668 (L); snake.fit v5's fits crossed themselves and, made
        # valid, scored 0.614 and 0.599
        assert iou >= 0.65, f"snake vs the {side} arm's dark pixels IoU {iou:.3f}"


def pixel_outline(mask: np.ndarray) -> np.ndarray:
    """(K, 2) outline (image px) of the largest connected region of a bool mask, as the union of
    its pixels' unit squares (pixel (i, j) covers x j-0.5..j+0.5, y i-0.5..i+0.5); holes filled."""
    import cv2
    import shapely

    _, labels = cv2.connectedComponents(mask.astype(np.uint8))
    largest = 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    ys, xs = np.nonzero(labels == largest)
    squares = shapely.union_all(shapely.box(xs - 0.5, ys - 0.5, xs + 0.5, ys + 0.5))
    return np.asarray(squares.exterior.coords)[:-1]


def world_edge(graph) -> dict:
    return next(e for e in graph.edges if e["a"] == "world")


def pivot_distance_spread(tracks, pivot: np.ndarray) -> float:
    """(max - min) / mean of the tracked bob centroid's distance to the pivot, tracked frames."""
    centre = tracks.polygons("bob").mean(axis=1)[~tracks.lost["bob"]]
    distance = np.hypot(*(centre - pivot).T)
    return float((distance.max() - distance.min()) / distance.mean())


PENDULUMS = [
    pytest.param(
        "pendulum_bauble", "pendulum_bauble/pendulum_bauble.mp4", None, FAST_BOB, id="bauble"
    ),
    pytest.param(
        "pendulum_globe",
        "pendulum_globe/film1_vga.mp4",
        600,
        SPINNING_BOB,
        id="globe",
    ),
]


@pytest.mark.parametrize("clip, path, frames, track", PENDULUMS)
def test_pendulum_world_pivot_above_frame(
    shared_data: Path, clip: str, path: str, frames, track: dict
) -> None:
    from nodes.doll import DollParams, build_doll

    """Polygons drawn along the bob (tests/data/<clip>.polygons.json), without snake.fit: measured,
    the snake under development (working tree of 14 Dec) leaves the bauble's cap out, the only
    texture besides the highlight, and track.parts then loses it in 302 of 305 frames; through
    the committed snake (276e660) the chain passes too (lost 5, spread 0.7%)."""
    video, _, tracks, graph = recover(
        shared_data, clip, path, frames, outlines="polygons", fit=False, **track
    )
    lost = int(tracks.lost["bob"].sum())
    edge = world_edge(graph)
    assert edge["accepted"], "; ".join(graph.messages)
    pivot = np.asarray(edge["pivot"], float)
    spread = pivot_distance_spread(tracks, pivot)
    # the bounds: one world pivot above the frame, the bob's distance to it within 3%
    assert lost <= 0.05 * len(tracks), f"bob lost in {lost} of {len(tracks)} frames"
    assert pivot[1] < 0, f"world pivot at {pivot}: not above the frame"
    assert spread <= 0.03, f"bob-pivot distance varies by {100 * spread:.1f}%"
    # the bob's own rotation is not the swing: the pivot comes from the arc, and the doll hangs from
    # it with the arc's angle, so FK swings the centroid along the tracked path
    assert edge["source"] == "arc", edge["why"]
    doll, pose, report = build_doll(tracks, graph, DollParams())
    assert doll.hung_from_world() and report["root_angle"] == "arc"
    assert np.allclose(doll.root.pivot, pivot)
    centroid_rms = report["fk_residual_px"]["root_centroid_rms"]
    assert centroid_rms <= 0.01 * edge["radius_px"], f"FK centroid off by {centroid_rms:.1f} px"


def test_globe_ghosts_pipeline_chain(shared_data: Path) -> None:
    """pipelines/globe-ghosts.yaml's recovery, with its own track.parts settings: the rough outline
    through snake.fit, 600 frames from frame 122. The issue's bounds for the real pendulums: one
    world pivot above the frame, the bob's distance to it within 3%. Measured 25 Dec: pivot
    (283.0, -163.8) px from the arc, radius 288 px, spread 0.16%, lost 0 of 600 (from the polygon
    drawn along the bob, the test above: (282, -173), radius 297 px, 1.4%)."""
    import yaml

    pipeline = yaml.safe_load(
        (Path(__file__).parents[1] / "pipelines/globe-ghosts.yaml").read_text()
    )
    track = pipeline["nodes"]["track"]["params"]
    _video, _, tracks, graph = recover(
        shared_data, "pendulum_globe", "pendulum_globe/film1_vga.mp4", 600, **track
    )
    edge = world_edge(graph)
    assert edge["accepted"], "; ".join(graph.messages)
    pivot = np.asarray(edge["pivot"], float)
    assert int(tracks.lost["bob"].sum()) <= 0.05 * len(tracks)
    assert pivot[1] < 0 and edge["source"] == "arc", (pivot, edge["why"])
    assert pivot_distance_spread(tracks, pivot) <= 0.03


def red_centroids(video) -> np.ndarray:
    """(T, 2) image px: per frame, the centroid of the bauble's red pixels (``red_mask``)."""
    centres = []
    for frame in video.frames():
        ys, xs = np.nonzero(red_mask(frame))
        centres.append([xs.mean(), ys.mean()])
    return np.array(centres)


def circle_through(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic least-squares circle (centre px, radius px) through (N, 2) points: the truth's
    own few lines, not nodes/world_pivot.fit_circle, which pivot.detect uses."""
    x, y = points.T
    cx, cy, k = np.linalg.lstsq(np.c_[2 * x, 2 * y, np.ones(len(x))], x * x + y * y, rcond=None)[0]
    return np.array([cx, cy]), float(np.sqrt(k + cx * cx + cy * cy))


@pytest.mark.parametrize("outlines", ["polygons", "contours"])
def test_bauble_pivot_on_the_red_arc(shared_data: Path, outlines: str) -> None:
    """The bauble's world pivot against the centre of the circle through its red pixels'
    centroids (a truth from colour alone, independent of track.parts): within 3% of the
    pendulum's length (the issue's synthetic bound), and the tracked centroid on the red one;
    from the polygon drawn along the bob, and through snake.fit from the rough outline (as
    pipelines/metronome.yaml). Measured 25 Dec: pivot 8.6 / 12.0 px from the red arc's centre
    (0.55 / 0.76% of its 1570 px radius), centroid 0.53 / 0.66 px median; with similarity
    tracking (before; the drawn polygon): 212 px (13%), 2.5 px."""
    video, _, tracks, graph = recover_bauble(shared_data, outlines, **FAST_BOB)
    red = red_centroids(video)
    centre, radius = circle_through(red)
    edge = world_edge(graph)
    assert edge["accepted"], "; ".join(graph.messages)
    off = float(np.hypot(*(np.asarray(edge["pivot"], float) - centre)))
    assert off <= 0.03 * radius, f"pivot {off:.0f} px from the red arc's centre (r {radius:.0f})"
    tracked = tracks.polygons("bob").mean(axis=1)
    found = ~tracks.lost["bob"]
    error = np.hypot(*(tracked - (tracked[0] - red[0]) - red).T)[found]
    assert np.median(error) <= 1.0, f"centroid {np.median(error):.2f} px median from the red one"
    assert error.max() <= 4.0, f"centroid up to {error.max():.1f} px from the red one"


def test_toy_robot_no_pivot_after_snake(shared_data: Path) -> None:
    """Through snake.fit first (the outlines of tests/data/toy_robot_lego.contours.json).

    Edge-only balloon (colour=False): the toy's parts touch parts of the same red and yellow, so
    the colour balloon eats the foot (measured: it keeps 10% of the outline's area).
    """
    _, polygons, tracks, graph = recover(
        shared_data,
        "toy_robot_lego",
        "toy_robot_lego/small_robot.mp4",
        None,
        SnakeParams(colour=False),
    )
    # its rotor spins on its shaft, out of the image plane: the tracker says so (measured 25 Dec:
    # scale 0.22-1.16), and that no pivot is to be read from it
    told = [e for e in tracks.meta["events"] if "tracked size varies" in e]
    assert [e.split(":")[0] for e in told] == ["part 'propeller'"], tracks.meta["events"]
    assert "out of the image plane" in told[0]
    assert set(polygons) == {"propeller", "arm", "foot", "body"}
    accepted = [(e["a"], e["b"]) for e in graph.edges if e["accepted"]]
    assert accepted == [], f"pivots claimed on a still toy: {accepted}"
    text = "\n".join(graph.messages)
    assert "no pivot claimed anywhere in the clip" in text
    for name in polygons:  # every part is named with the reason it has no pivot
        assert f"part {name!r}: no pivot" in text, text


# --- walk_side_markers: knee and ankle pivots against the tape markers ----------------------------
# Polygons drawn along the parts on frame 48 (tests/data/walk_side_markers.polygons.json), used
# without snake.fit: measured, the snake under development (working tree of 14 Dec) folds the leg
# outlines into self-crossing shapes (shin_far: 147 px^2 left of 1400) and the tracker then finds no
# corners; through the committed snake (276e660) the chain gave knee 94%, ankle 99% within 12 px.
# dark jeans carry few corners (shin_near: 4 on frame 48), and the walker translates without
# changing size: a low corner floor, rigid motions, laxer correlation (measured with the defaults:
# knee within 12 px in 91% of frames, but the run is fragile; these: 94%)
WALKER = dict(
    min_corners=3,
    corner_quality=0.001,
    min_corner_strength=1e-4,
    allow_scale=False,
    track_correlation=0.3,
    recover_correlation=0.5,
)
# thigh and shin meet across the knee: grow the polygons by 12 px for the inside test (measured
# through snake.fit: with 6 px the knee lies inside both in 16% of frames)
WALK_PIVOTS = dict(margin_px=12.0)
# HSV boxes (OpenCV: H 0..179) of the tape and the image rows it can occupy (the pink belt at
# y ~210 has nearly the tape's hue: the rows keep it out)
MARKERS = {
    "yellow": ((22, 120, 80), (34, 255, 255), (230, 352)),
    "pink": ((160, 70, 120), (171, 200, 255), (285, 352)),
}


def marker_centre(frame: np.ndarray, kind: str, min_area: int = 12) -> np.ndarray | None:
    """Image position (px) of the largest blob of a tape colour, or None where it is not seen."""
    import cv2

    lo, hi, (r0, r1) = MARKERS[kind]
    mask = cv2.inRange(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV), np.array(lo), np.array(hi))
    mask[:r0] = 0
    mask[r1:] = 0
    n, _, stats, centres = cv2.connectedComponentsWithStats(mask)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return centres[k] if stats[k, cv2.CC_STAT_AREA] >= min_area else None


@functools.cache
def walk_markers(shared_data: Path) -> dict[str, np.ndarray]:
    """Per tape colour ("yellow" at the near knee, "pink" at the near ankle): its centre (T, 2)
    px on each frame of recover_walk's clip, NaN where it is not seen. Decoded once."""
    video = recover_walk(shared_data)[0]
    seen = {"yellow": [], "pink": []}
    for frame in video.frames():
        for kind in seen:
            c = marker_centre(frame, kind)
            seen[kind].append(np.full(2, np.nan) if c is None else c)
    return {kind: np.asarray(v) for kind, v in seen.items()}


def doll_joint(doll, pose, a: str, b: str) -> np.ndarray:
    """World position (T, 2) px of the joint between doll parts a and b (either is the child)."""
    from nodes.kinematics import world_pivots

    child = b if doll.part(b).parent == a else a
    assert doll.part(child).parent in (a, b), f"{a} and {b} are not joined in the doll"
    return world_pivots(doll, pose)[child]


@functools.cache
def recover_walk(shared_data: Path):
    """The chain on walk_side_markers, frames 48-144 (the outlines' frame to the end), once."""
    return recover(
        shared_data,
        "walk_side_markers",
        "walk_side_markers/walk_side_markers.mp4",
        pivots=WALK_PIVOTS,
        outlines="polygons",
        fit=False,
        **WALKER,
    )


def test_walk_knee_and_ankle_pivots_on_the_tape(shared_data: Path) -> None:
    """Markers visible in frames 48-124; the doll is the near leg's group (see the next test).
    Beyond the issue's 12 px: the knee's median distance (3.86 px since track.parts v7's refresh
    rule; 6.48 with v6) and the ankle's (1.67; 1.88)."""
    from nodes.doll import DollParams, build_doll

    _video, _, tracks, graph = recover_walk(shared_data)
    # the near leg's joints are found at all: the tape is on the near leg
    for a, b in (("thigh_near", "shin_near"), ("shin_near", "foot_near")):
        edge = next(e for e in graph.edges if {e["a"], e["b"]} == {a, b})
        assert edge["accepted"], edge["why"]
    doll, pose, report = build_doll(tracks, graph, DollParams(root="shin_near", unjoined="drop"))
    knee = doll_joint(doll, pose, "thigh_near", "shin_near")
    ankle = doll_joint(doll, pose, "shin_near", "foot_near")
    seen = walk_markers(shared_data)
    for name, joint, kind in (("knee", knee, "yellow"), ("ankle", ankle, "pink")):
        marker = seen[kind]
        visible = np.isfinite(marker[:, 0])
        assert visible.sum() >= 60, f"{kind} tape seen in only {visible.sum()} frames"
        d = np.linalg.norm(joint[visible] - marker[visible], axis=1)
        within = float((d <= 12).mean())
        assert within >= 0.9, (
            f"{name}: within 12 px of the {kind} tape in {100 * within:.0f}% of "
            f"{visible.sum()} frames (median {np.median(d):.1f} px)"
        )
        assert np.median(d) <= {"knee": 5.0, "ankle": 2.5}[name], (name, float(np.median(d)))


def shirt_flow_path(video, polygon: np.ndarray, rows: tuple[int, int], window: int = 15):
    """Displacement (T, 2) px since frame 0 of the pixels of ``polygon`` between image rows
    ``rows`` (eroded by 3 px), followed frame to frame by the median of OpenCV's dense Farneback
    flow over them (the region carried by its own accumulated flow): a measure that shares nothing
    with track.parts. NaN once a tenth of the region is off the frame."""
    import cv2

    from nodes.crops import raster

    w, h = video.size
    mask = raster([polygon], (0, 0, w, h))
    mask[: rows[0]], mask[rows[1] :] = 0, 0
    ys, xs = np.nonzero(cv2.erode(mask, np.ones((7, 7), np.uint8)))
    pos, path, prev = np.zeros(2), [np.zeros(2)], None
    for frame in video.frames():
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        if prev is not None:
            flow = cv2.calcOpticalFlowFarneback(prev, grey, None, 0.5, 4, window, 3, 7, 1.5, 0)
            q = np.round(np.stack([xs, ys], 1) + pos).astype(int)
            ok = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
            if ok.mean() < 0.9:
                path.append(np.full(2, np.nan))
            else:
                pos = pos + np.median(flow[q[ok, 1], q[ok, 0]], 0)
                path.append(pos.copy())
        prev = grey
    return np.asarray(path), np.array([xs.mean(), ys.mean()])


def test_walk_torso_follows_its_shirt(shared_data: Path) -> None:
    """No silent slip of the torso (checked shirt, arms folded): where found, the tracked torso
    carries its shirt's pixels (rows 142-200 of frame 48: chest and folded arms) where dense optical
    flow takes them, within 3 px on every frame.

    Measured: 2.1 px at worst over the 79 of its 82 found frames the flow can follow (Farneback
    window 15 px; 3.0 px with 21 px).
    The torso is not one rigid body in this clip, though: by the same measure its belt falls
    behind the tracked pose by 4.7 px at frame 40 and 10.6 px at frame 70, its head by 4.3 and
    15.3 px (window 21; 2.7-5.1 and 9.7-10.7 px for the belt over windows 15-31). They move more
    slowly than the shirt and folded arms, a steady 2.5-3% of the distance walked for the belt,
    as parts nearer the camera would (the shirt's side and the arms are nearer than the belt's
    visible edges and the head), and the silhouette widens at the back as the walker passes the
    camera (the back edge 20 px behind the tracked back edge by frame 75, the front edge within
    2.5 px). The "slip" of the earlier report is this, not a jump by a period of the checks."""
    video, polygons, tracks, _graph = recover_walk(shared_data)
    found = ~tracks.lost["torso"]
    # the walker leaves the frame from frame ~80 of 97 (measured: found on 82)
    assert found.sum() >= 78, f"torso found on {found.sum()} of {len(tracks)} frames"
    path, centre = shirt_flow_path(video, polygons["torso"], (142, 200))
    tracked = np.array([apply_one(A, centre) - centre for A in tracks.transforms["torso"]])
    d = np.linalg.norm(tracked - path, axis=1)
    measured = found & np.isfinite(d)
    assert measured.sum() >= 75, f"shirt followed on {measured.sum()} found frames"
    worst = int(np.argmax(np.where(measured, d, -1)))
    assert d[worst] <= 3.0, f"torso {d[worst]:.1f} px off its shirt's flow at frame {worst}"


def apply_one(A: np.ndarray, point: np.ndarray) -> np.ndarray:
    return A[:, :2] @ point + A[:, 2]


# track.hinged on real cloth: the frame-0 pixels of a part at the poses track.parts finds for it
# cost far more than on synth (median over the walk's parts 7.8 grey levels, the near thigh 8.7;
# synth 1.4-1.9), so the synth-tuned part_cost 0.35 (7 grey levels) alone hinges nothing here.
# track.hinged v5 raises its limit to footage_cost (1.75) x that median: 13.7 (measured: thigh_far
# hinged at 9.7, shin_far at 12.2 on thigh_far, foot_far 16.9 on shin_far: not hinged; the near leg
# re-fitted on the frames where track.parts' pose fits worse, knee and ankle still on the tape).


@functools.cache
def recover_walk_hinged(shared_data: Path):
    """recover_walk, then track.hinged with its defaults (as pipelines/walk-futurist.yaml)."""
    from nodes.hinge import HingeParams, hinge_parts

    video, polygons, tracks, graph = recover_walk(shared_data)
    hinged, hinged_graph, report = hinge_parts(
        lambda a, b: video.frames(a, b), tracks, graph, HingeParams()
    )
    return video, hinged, hinged_graph, report


def test_walk_near_foot_phases_against_the_ankle_marker(shared_data: Path) -> None:
    """gait.phases on the walk's doll (as pipelines/walk-futurist.yaml: track.hinged, rooted at
    the near shin) against the pink ankle marker: the near foot is on the floor where the marker
    moves less than 2.5 px a frame. Asserted: FK contact (``source: fk``, the foot's lowest point
    at rest) agrees on >= 80% of the 77 frames the marker shows (measured 90.9% on 22 Dec with
    track.parts v7's refresh rule, the combined 90.9%, the quadrature 92.2%; 84.4% with v6,
    doll.build v5's pose fit and track.hinged v18, the combined 83.1%; 84% on 19 Dec). Not
    asserted: the default (``combined``, the quadrature's boundaries), whose
    figure does not reproduce across machines with the same code and packages: 87% on the
    machine of 19-20 Dec (quadrature 90%), 51.9% on 21 Dec's (quadrature 48.1%; a fresh clone of
    51865ae, which had passed CI with the combined >= 0.8). The quadrature reads the turning
    points of the foot's and shin's angles, and on this clip those move with which of the near
    foot's tracked frames track.hinged keeps: 37 of them flagged lost on 21 Dec's machine (31
    when track.hinged v7 was measured), 12 of them at hinge costs within 0.5 of the cost limit
    (13.4). gait.phases says so itself: 17 disagreement records for the near foot. Before 19 Dec
    the tolerances' leg was measured from the doll's root down (36 px of 159) and FK gave 57%."""
    from nodes.doll import DollParams, build_doll
    from nodes.gait import GaitParams, gait_phases

    _video, tracks, graph, _report = recover_walk_hinged(shared_data)
    doll, pose, _ = build_doll(tracks, graph, DollParams(root="shin_near", unjoined="drop"))
    states, _records, _info = gait_phases(doll, pose, GaitParams(source="fk"))
    centres = walk_markers(shared_data)["pink"][: len(pose)]
    speed = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    seen = np.isfinite(speed)
    on_floor = speed < 2.5
    agreement = float((states["foot_near"][:-1][seen] == on_floor[seen]).mean())
    assert seen.sum() >= 70
    assert agreement >= 0.8, agreement


def test_walk_far_thigh_joined_by_the_hinge(shared_data: Path) -> None:
    """With track.hinged the walk's doll, rooted at the torso, holds the far thigh on its true
    parent (before: torso + near leg only), and its near knee and ankle land on the tape (within
    12 px on >= 90% of the frames the tape shows; measured 98.7% and 98.7%; the same doll without
    the hinge, rooted at the torso: 67% and 74%). The far hip is the near one (a side view: the
    thighs share it). All with track.hinged's defaults: its cost limit comes from what the
    footage's parts cost at their tracked poses (7.0 x 1.75 = 12.3). The far shin and foot are
    tracked together (their ankle holds) but no knee joins them to the far thigh: the strict
    xfail below; track.parts v6 slid the far shin 15 px into the shoe and the doll held it,
    re-fitted about the far thigh's knee, 11.7 px above the ankle the far foot puts on the shoe
    (docs/tracking.md "A refresh kept a slide")."""
    from nodes.doll import DollParams, build_doll
    from nodes.kinematics import forward_kinematics
    from nodes.transforms import apply_transforms

    _video, tracks, graph, report = recover_walk_hinged(shared_data)
    # the limit from the footage: 12.3 (7.0 x 1.75) with track.parts v7, 13.7 with v6
    assert 11.0 <= report["cost_limit"]["limit"] <= 15.0, report["cost_limit"]
    # no frame of a hinged part left where its pose breaks the joint (track.hinged v7: the far
    # thigh's tracked frames 9-11 put the hip 35-39 px off, lying on the near leg): 4 px
    # (joint_tolerance_px) from where the parent carries it, or, where the parent's pose is the
    # hinge's own (v18), a quarter of the part's size (the near foot's tracked frames, its
    # ankle 1.4 px from the tape, are 4-9 px off the re-fitted near shin's)
    _, _, tracked, _ = recover_walk(shared_data)
    for part, hinge in report["hinged"].items():
        joint = np.asarray(hinge["joint"])
        parent = hinge["parent"]
        size = np.linalg.norm(np.ptp(np.asarray(tracks.reference[part], float), axis=0))
        guessed = tracked.lost[parent] | np.any(
            tracked.transforms[parent] != tracks.transforms[parent], axis=(1, 2)
        )
        bound = np.where(guessed, max(4.0, size / 4), 4.0)
        kept = ~tracks.lost[part] & ~tracks.lost[parent]
        kept[tracks.appearance_row(part)] = False
        gap = np.linalg.norm(
            apply_transforms(tracks.transforms[part], joint)
            - apply_transforms(tracks.transforms[parent], joint),
            axis=-1,
        ).reshape(-1)
        assert (gap <= bound)[kept].all(), (part, np.flatnonzero(kept & (gap > bound)))
    # ... nor a jump: between consecutive frames a part is found on, its centroid moves at most
    # 25 px (the feet swing up to 18.4 px a frame; track.hinged v16 kept the far shin's false
    # recoveries at the hip on frames 77-78 and 81, 50.8 px from its fitted pose beside them)
    for part in tracks.names:
        found = ~tracks.lost[part]
        centre = np.asarray(tracks.reference[part], float).mean(0)
        path = apply_transforms(tracks.transforms[part], centre[None])[:, 0]
        step = np.linalg.norm(np.diff(path, axis=0), axis=1)[found[1:] & found[:-1]]
        assert step.max() <= 25.0, (part, float(step.max()))
    doll, pose, doll_report = build_doll(tracks, graph, DollParams(unjoined="drop"))
    parents = {p.name: p.parent for p in doll.parts}
    assert parents == {
        "torso": None,
        "thigh_near": "torso",
        "shin_near": "thigh_near",
        "foot_near": "shin_near",
        "thigh_far": "torso",
    }, parents
    assert doll_report["dropped"] == ["shin_far", "foot_far"]
    # the far shin and foot as tracked meet at the ankle pivot.detect finds between them (median
    # 1.9 px; track.parts v6: no pivot, the two roles 17.2 px apart, the slid shin 15.2 px off
    # the foot at their outlines' overlap)
    ankle = next(e for e in graph.edges if {e["a"], e["b"]} == {"shin_far", "foot_far"})
    assert ankle["accepted"], ankle["why"]
    both = ~tracks.lost["shin_far"] & ~tracks.lost["foot_far"]
    gap = np.linalg.norm(
        apply_transforms(tracks.transforms["shin_far"], np.asarray(ankle["pivot_in"]["shin_far"]))
        - apply_transforms(
            tracks.transforms["foot_far"], np.asarray(ankle["pivot_in"]["foot_far"])
        ),
        axis=-1,
    ).reshape(-1)[both]
    assert both.sum() >= 60 and np.median(gap) <= 3.0, (int(both.sum()), float(np.median(gap)))
    assert report["hinged"]["thigh_far"]["source"] == "shared with 'thigh_near'"
    hips = doll_joint(doll, pose, "torso", "thigh_far") - doll_joint(
        doll, pose, "torso", "thigh_near"
    )
    assert np.abs(hips).max() < 1.0
    seen = walk_markers(shared_data)
    for name, (a, b), kind in (
        ("knee", ("thigh_near", "shin_near"), "yellow"),
        ("ankle", ("shin_near", "foot_near"), "pink"),
    ):
        marker = seen[kind]
        visible = np.isfinite(marker[:, 0])
        d = np.linalg.norm(doll_joint(doll, pose, a, b)[visible] - marker[visible], axis=1)
        assert (d <= 12).mean() >= 0.9, (name, float((d <= 12).mean()), float(np.median(d)))
        # where the tape is, not only within 12 px of it (median: knee 3.67 px, ankle 2.52 with
        # track.parts v7; 5.33 / 2.63 with v6; the ankle 3.44 with track.hinged v17, 5.64 with
        # doll.build v4, the tracked angles chained down from the torso)
        assert np.median(d) <= {"knee": 4.5, "ankle": 3.5}[name], (name, float(np.median(d)))
    # the near foot keeps its tracked frames (76 of 97; track.hinged v17: 45, 30 flagged lost
    # 4-9 px off the ankle the re-fitted near shin carries)
    assert (~tracks.lost["foot_near"]).sum() >= 65, int((~tracks.lost["foot_near"]).sum())
    # the pose fitted to the tracked polygons reproduces them to 1.69 px RMS (2.14 with
    # track.parts v6; doll.build v4: 3.73 over the frames then kept) ...
    assert doll_report["fk_residual_px"]["rms"] <= 2.5, doll_report["fk_residual_px"]["rms"]
    # ... and is the same whichever part is the root, where every part is found (42 frames:
    # 0.003 px apart; v4, rooted at the near shin, 4.1 px from the torso-rooted doll)
    other, other_pose, _ = build_doll(tracks, graph, DollParams(root="shin_near", unjoined="drop"))
    here, there = forward_kinematics(doll, pose), forward_kinematics(other, other_pose)
    every = np.logical_and.reduce([~tracks.lost[n] for n in here])
    gap = max(np.linalg.norm(here[n][every] - there[n][every], axis=-1).max() for n in here)
    assert every.sum() >= 30 and gap <= 0.1, (int(every.sum()), gap)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "measured 22 Dec (drawn polygons, track.parts v7, track.hinged v18): shin_far and "
        "foot_far, tracked on 81 and 75 of 97 frames and held together at their ankle, are not "
        "joined to thigh_far: the far shin's best hinge on it (the outlines' overlap) costs 12.9 "
        "grey levels (the limit from the footage, 12.3), their least-squares knee holds them "
        "4.4 px apart (median; joint_tolerance_px 4) and its two roles lie 9.5 px apart; "
        "doll.build drops both. track.parts v6 joined the far shin (slid 15 px into the shoe, "
        "re-fitted about the far thigh's knee) but not the foot (16.9 against 13.7). Without "
        "track.hinged the whole far leg is dropped (docs/hinge.md, 'Real walk')"
    ),
)
def test_walk_doll_joins_every_outlined_part(shared_data: Path) -> None:
    from nodes.doll import DollParams, build_doll

    _, tracks, graph, _ = recover_walk_hinged(shared_data)
    _, _, report = build_doll(tracks, graph, DollParams(unjoined="drop"))
    assert report["dropped"] == [], f"parts not joined into the doll: {report['dropped']}"
