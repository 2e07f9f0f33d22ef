"""Real waving arms (wave_arms_frontal, ../shared/data; local testing only): a man faces the camera
and swings both bare arms from his sides to crossed overhead. track.parts follows the torso but
not the thin, untextured arms; track.hinged, told so (``untracked``) and that the arms pass in
front of the torso (``in_front``), follows each arm as a chain on the torso.

Measured against the arms' dark pixels found in each frame, with nothing shared with the
trackers (``arm_mask``, ``hand_errors``). Skipped where ../shared/data is absent.
"""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from nodes.transforms import apply_transforms
from tests.test_real_footage import WALKER, recover

ARMS = [f"{link}_{side}" for side in "RL" for link in ("upper_arm", "forearm")]
# the torso (drawn with the head and the sleeves) loses its corners while the arms go overhead and
# the shoulders lift: measured lost on 93 of 243 frames with WALKER alone, 1 with the silhouette
# fallback (its pose right there)
WAVE = dict(WALKER, silhouette="fallback")
# the arms swing ~10 deg per frame (median), 15-30 at the 99th percentile: a path step of 25 deg
# (the default 15 finds the right arm on 147 frames instead of 208); no distinct-minimum test
# (contrast 0: the short upper arm turns against the forearm at little cost, and with the default
# 2.0 the arms are found on 94 and 148 frames, the doll's right hand 13.5 px off, median)
WAVE_HINGE = dict(
    untracked=ARMS,
    in_front=[(arm, "torso") for arm in ARMS],
    max_step_deg=25.0,
    contrast=0.0,
)


@functools.cache
def recover_wave(shared_data: Path):
    """snake.fit -> track.parts (WAVE) -> pivot.detect on the whole clip, then track.hinged with
    WAVE_HINGE: (video, track.parts' tracks, hinged tracks, hinged pivot graph, report)."""
    from nodes.hinge import HingeParams, hinge_parts

    video, _, tracks, graph = recover(
        shared_data, "wave_arms_frontal", "wave_arms_frontal/waving.avi", **WAVE
    )
    hinged, hinged_graph, report = hinge_parts(
        lambda a, b: video.frames(a, b), tracks, graph, HingeParams(**WAVE_HINGE)
    )
    return video, tracks, hinged, hinged_graph, report


def arm_mask(frame: np.ndarray, torso: np.ndarray) -> np.ndarray:
    """The arms' pixels: dark (grey < 120: skin and sleeves on bright sand) outside the torso
    polygon ``torso`` (K, 2) px, in components that touch it (grown 4 px, its lowest 15 px rows
    left out, where the shorts meet it); below its bottom edge, its width is cut out (the red
    shorts and the legs are dark too)."""
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    dark = (grey < 120).astype(np.uint8)
    inside = np.zeros_like(dark)
    cv2.fillPoly(inside, [np.round(torso).astype(np.int32)], 1)
    dark[inside > 0] = 0
    bottom = torso[:, 1].max()
    low = torso[torso[:, 1] > bottom - 20, 0]
    dark[int(bottom) - 10 :, int(low.min()) : int(np.ceil(low.max())) + 1] = 0
    seed = cv2.dilate(inside, np.ones((9, 9), np.uint8))
    seed[int(bottom) - 15 :] = 0
    _, labels = cv2.connectedComponents(dark)
    touching = np.unique(labels[(seed > 0) & (dark > 0)])
    return np.isin(labels, touching[touching > 0])


def two_hands(mask: np.ndarray, centre: np.ndarray, apart: float = 25.0) -> list[np.ndarray]:
    """The arm pixels farthest from ``centre`` (the torso's, px): the farthest, then the farthest
    more than ``apart`` px from it (crossed overhead, both hands are in one component)."""
    ys, xs = np.nonzero(mask)
    if len(xs) < 20:
        return []
    reach = np.hypot(xs - centre[0], ys - centre[1])
    first = np.argmax(reach)
    away = np.flatnonzero(np.hypot(xs - xs[first], ys - ys[first]) > apart)
    picked = [first] + ([away[np.argmax(reach[away])]] if len(away) else [])
    return [np.array([xs[i], ys[i]], float) for i in picked]


def found_hands(video, torso: np.ndarray) -> list[list[np.ndarray]]:
    """Per frame, ``two_hands`` of its ``arm_mask`` about the torso polygon ``torso`` (T, K, 2)."""
    return [
        two_hands(arm_mask(frame, torso[t]), torso[t].mean(0))
        for t, frame in enumerate(video.frames())
    ]


def start_hands(hands: list[list[np.ndarray]]) -> dict[str, np.ndarray]:
    """The frame-0 hands by side: R the person's right (the image's left)."""
    return {"R": min(hands[0], key=lambda p: p[0]), "L": max(hands[0], key=lambda p: p[0])}


def tracked_hands(tracks, start: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The frame-0 hands carried by each side's forearm transform: side -> (T, 2) px."""
    return {s: apply_transforms(tracks.transforms[f"forearm_{s}"], start[s])[:, 0] for s in "RL"}


def doll_hands(doll, pose, start: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The frame-0 hands carried by the doll's forearms posed by ``pose``: side -> (T, 2) px."""
    from nodes.kinematics import world_points, world_transforms

    world = world_transforms(doll, pose.values[:1], pose.columns)
    out = {}
    for s in "RL":
        R, t = world[f"forearm_{s}"]
        local = R[0].T @ (start[s] - t[0])
        out[s] = world_points(doll, pose, f"forearm_{s}", local)[:, 0]
    return out


def hand_errors(hands: list[list[np.ndarray]], carried: dict[str, np.ndarray]):
    """Per side R / L, per frame: px from the hand found in the frame (the two found assigned to
    the sides by least total distance) to ``carried``'s; NaN where fewer than two are found.
    Where an arm lies along the torso or the mask misses it, the error counts against the
    carried hands."""
    errors = {s: np.full(len(hands), np.nan) for s in "RL"}
    for t, found in enumerate(hands):
        if len(found) < 2:
            continue
        distance = np.array([[np.hypot(*(carried[s][t] - h)) for h in found] for s in "RL"])
        for side, hand in zip(*linear_sum_assignment(distance), strict=True):
            errors["RL"[side]][t] = distance[side, hand]
    return errors


def summary(errors: np.ndarray) -> tuple[float, float]:
    """(median px, share within 20 px) over the measured frames."""
    e = errors[~np.isnan(errors)]
    return float(np.median(e)), float(np.mean(e <= 20))


def test_wave_torso_followed_while_the_arms_go_overhead(shared_data: Path) -> None:
    video, tracks, *_ = recover_wave(shared_data)
    lost = int(tracks.lost["torso"].sum())
    assert lost <= 5, f"torso lost on {lost} of {len(tracks)} frames (measured 1)"


@functools.cache
def wave_doll(shared_data: Path):
    """doll.build (rooted at the torso) on the hinged tracks: (doll, pose, report)."""
    from nodes.doll import DollParams, build_doll

    _, _, hinged, graph, _ = recover_wave(shared_data)
    return build_doll(hinged, graph, DollParams(root="torso"))


@functools.cache
def wave_hands(shared_data: Path) -> tuple[list[list[np.ndarray]], dict[str, np.ndarray]]:
    """The hands found in each frame about the hinged torso, and the frame-0 hands by side."""
    video, _, hinged, _, _ = recover_wave(shared_data)
    hands = found_hands(video, hinged.polygons("torso"))
    return hands, start_hands(hands)


def test_wave_hands_followed_by_the_hinged_chains(shared_data: Path) -> None:
    """Each arm hinged as a chain on the torso: its hand within a few px of the frame's hand.
    Measured (median px, share within 20 px): on the frames track.hinged finds (R 208, L 219 of
    243) R 4.3, 99%; L 3.0, 100%; on every frame R 5.8, 93%; L 3.2, 99.6% (without in_front
    L 3.4, 91%: hanging down, the arm was pulled across the torso). track.parts alone puts the
    hands ~200 px off (the loose fits hold sand, the tight ones slide onto the dark legs)."""
    _, tracks, hinged, _, _ = recover_wave(shared_data)
    hands, start = wave_hands(shared_data)
    alone = {s: summary(e) for s, e in hand_errors(hands, tracked_hands(tracks, start)).items()}
    assert all(median > 50 for median, _ in alone.values()), f"track.parts alone: {alone}"
    errors = hand_errors(hands, tracked_hands(hinged, start))
    found = {s: ~hinged.lost[f"forearm_{s}"] for s in "RL"}
    on_found = {s: summary(e[found[s]]) for s, e in errors.items()}
    every = {s: summary(e) for s, e in errors.items()}
    shares = {s: float(f.mean()) for s, f in found.items()}
    report = f"found share {shares}, on found frames {on_found}, on all {every}"
    # bounds: the measured figures with ~1.5 px and 3-10 points to spare
    for side, least_found, (most, least) in (("R", 0.75, (7.5, 0.9)), ("L", 0.8, (5.0, 0.97))):
        assert shares[side] >= least_found, report
        assert on_found[side][0] <= 6.0 and on_found[side][1] >= 0.95, report
        assert every[side][0] <= most and every[side][1] >= least, report


def test_wave_doll_hangs_each_arm_from_the_torso(shared_data: Path) -> None:
    """The doll: each arm on the torso, in front of it; its hands posed by the doll's pose (lost
    frames interpolated) measured R 6.5 px median, 93% within 20 px; L 3.4 px, 94%."""
    doll, pose, report = wave_doll(shared_data)
    parents = {p.name: p.parent for p in doll.parts}
    assert parents == {
        "torso": None,
        "upper_arm_R": "torso",
        "forearm_R": "upper_arm_R",
        "upper_arm_L": "torso",
        "forearm_L": "upper_arm_L",
    }, report
    depth = {p.name: p.depth for p in doll.parts}
    assert all(depth[arm] < depth["torso"] for arm in ARMS), depth
    hands, start = wave_hands(shared_data)
    posed = {s: summary(e) for s, e in hand_errors(hands, doll_hands(doll, pose, start)).items()}
    assert posed["R"][0] <= 8.5 and posed["R"][1] >= 0.88, posed
    assert posed["L"][0] <= 5.0 and posed["L"][1] >= 0.88, posed


def test_wave_arm_sprites_hold_the_arm(shared_data: Path) -> None:
    """The render's sprites of the arms come from frames whose texels look as on the outlines'
    frame: dark skin (grey < 120) on 68-85% of each arm sprite's opaque texels (from the
    least-moving frames alone, as before 25 Dec, 15-36% for three of the four: the arms hang along
    the torso or cross overhead there, and a few px of pose error leave sand)."""
    from nodes.background import extract_sprites

    video, *_ = recover_wave(shared_data)
    doll, pose, _ = wave_doll(shared_data)
    sprites, info = extract_sprites(video, doll, pose)
    dark = {}
    for arm in ARMS:
        rgba = sprites[arm]["rgba"]
        grey = cv2.cvtColor(np.ascontiguousarray(rgba[..., :3]), cv2.COLOR_BGR2GRAY)
        dark[arm] = float(np.mean(grey[rgba[..., 3] > 128] < 120))
    assert all(share >= 0.55 for share in dark.values()), (dark, info)
