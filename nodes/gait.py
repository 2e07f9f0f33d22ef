"""gait.phases: on/off-floor intervals per foot (paper §3.3, ALGORITHMS.md "gait.phases").

Two independent estimates per foot, compared:
- quadrature: the foot's angle (its own pose column, relative to the shin) and the shin's world
  angle are roughly in quadrature, so their turning points (stability sieve, nodes/signal.py)
  alternate every quarter cycle; the off-floor interval runs from a turning point of one kind (say
  a foot maximum) to the next turning point of another kind (say a shin minimum). Which kinds open
  and close it depends on the walking direction and the doll's angle conventions, so it is chosen
  as the pair of kinds nearest (median frames) to the FK lift-offs and touch-downs.
- FK contact: the foot is planted where its lowest polygon vertex stays slower than
  ``speed_tolerance`` legs per second (relative to the ground) for ``rest_frames`` frames or more,
  within ``height_tolerance`` legs of a support level: the heights at which the feet rest, grouped
  (one floor; one level per tread on a staircase), or the one floor line ``floor_y`` (image y, down).
The turning points sit a steady few frames from the contact changes (toe-off and heel-strike are
not exactly the angle extremes), so each kind is shifted by its median lag to the FK changes.
The phase records come from ``source``: ``combined`` (default) takes the quadrature's boundaries and
FK's where the quadrature cannot see (the sieve reports no turning point within about a quarter
cycle of the clip's ends); ``quadrature`` or ``fk`` take one estimate alone. Each boundary says
whether the other estimate confirms it within ``agree_frames``; every boundary where they differ by
more is reported as a ``disagreement`` record, and the quadrature's own intervals are output as
``quadrature_phase`` records. Measured agreement: docs/cues.md.
Frames are trajectory rows; intervals are [start, end) (nodes/types.py Events conventions).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from engine.registry import NodeError, node
from nodes.kinematics import (
    Doll,
    PoseTrajectory,
    joint_in,
    limb_path,
    limb_spans,
    world_transforms,
)


class GaitParams(BaseModel):
    feet: list[str] = Field(
        default_factory=list,
        description="foot parts; empty = every part whose name starts with 'foot'",
        json_schema_extra={"unit": "part names"},
    )
    floor_y: float | None = Field(
        None,
        ge=-1e6,
        le=1e6,
        description="image y of the one floor line; empty = support levels found where the feet "
        "rest (a floor, or each tread of a staircase)",
        json_schema_extra={"unit": "px"},
    )
    height_tolerance: float = Field(
        0.03,
        ge=0.0,
        le=1.0,
        description="on the floor when the foot's lowest point is this close to a support level",
        json_schema_extra={"unit": "leg lengths"},
    )
    speed_tolerance: float = Field(
        0.5,
        ge=0.0,
        le=100.0,
        description="... and that point moves slower than this",
        json_schema_extra={"unit": "leg lengths/s"},
    )
    rest_frames: int = Field(
        3,
        ge=1,
        le=1000,
        description="a foot rests where its lowest point stays still this many frames or more",
        json_schema_extra={"unit": "frames"},
    )
    agree_frames: int = Field(
        2,
        ge=0,
        le=1000,
        description="boundaries further apart than this are reported as disagreements",
        json_schema_extra={"unit": "frames"},
    )
    source: Literal["combined", "quadrature", "fk"] = Field(
        "combined",
        description="phases from: the quadrature, with FK where it cannot see (the clip's ends); "
        "the quadrature only; or FK contact only",
        json_schema_extra={"unit": ""},
    )


def leg_length(doll: Doll, foot: str) -> float:
    """Joint-to-joint length (px) of the limb from the hip (its joint with the trunk) to the
    foot, plus the foot's reach from its joint; the same whichever part the doll is rooted at."""
    path = limb_path(doll, foot)
    length = sum(limb_spans(doll, path))
    ankle = joint_in(doll, foot, path[-2]) if len(path) > 1 else np.zeros(2)
    reach = float(np.max(np.linalg.norm(doll.part(foot).polygon - ankle, axis=1)))
    return max(length + reach, 1e-9)


def world_angle(doll: Doll, pose: PoseTrajectory, part: str) -> np.ndarray:
    """World orientation (rad, unwrapped) of a part over the trajectory."""
    R = world_transforms(doll, pose.values, pose.columns)[part][0]
    return np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))


def lowest_points(doll: Doll, pose: PoseTrajectory, foot: str) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: image y of the foot's lowest vertex (px), and that vertex's velocities from the
    previous frame and to the next one (T, 2, 2) px/s (the clip's end frames repeat their one)."""
    R, t = world_transforms(doll, pose.values, pose.columns)[foot]
    poly = np.einsum("tij,kj->tki", R, doll.part(foot).polygon) + t[:, None]
    low_index = np.argmax(poly[:, :, 1], axis=1)
    rows = np.arange(len(poly))
    if len(poly) < 2:
        return poly[rows, low_index, 1], np.zeros((len(poly), 2, 2))
    step = np.diff(poly, axis=0) * pose.fps
    back = np.concatenate([step[:1], step])[rows, low_index]
    forward = np.concatenate([step, step[-1:]])[rows, low_index]
    return poly[rows, low_index, 1], np.stack([back, forward], axis=1)


def support_levels(heights: np.ndarray, tolerance: float) -> np.ndarray:
    """Heights (px) at which feet rest: the sorted rest heights split wherever consecutive ones
    differ by more than ``tolerance`` px; the median of each group (a floor, a tread)."""
    h = np.sort(np.asarray(heights, float))
    if len(h) == 0:
        return h
    groups = np.split(h, np.flatnonzero(np.diff(h) > tolerance) + 1)
    return np.array([float(np.median(g)) for g in groups])


def long_runs(state: np.ndarray, min_frames: int) -> np.ndarray:
    """``state`` (T,) bool with gaps shorter than ``min_frames`` between True runs filled, then
    True runs shorter than ``min_frames`` cleared, except at the clip's ends (a run cut off by the
    clip may be longer)."""
    out = np.asarray(state, bool).copy()
    n = len(out)
    for on, a, b in runs(out):
        if not on and 0 < a and b < n and b - a < min_frames:
            out[a:b] = True
    for on, a, b in runs(out):
        if on and b - a < min_frames and 0 < a and b < n:
            out[a:b] = False
    return out


def widen_runs(
    state: np.ndarray, slow_to_next: np.ndarray, slow_from_prev: np.ndarray
) -> np.ndarray:
    """``state`` (T,) bool with each True run grown by one frame on a side where that frame's step
    into the run is slow (the frame a foot lands on, and the last one before it lifts, move on one
    side only: the central difference calls them moving)."""
    out = np.asarray(state, bool).copy()
    for on, a, b in runs(state):
        if on and a > 0 and slow_to_next[a - 1]:
            out[a - 1] = True
        if on and b < len(out) and slow_from_prev[b]:
            out[b] = True
    return out


def fk_contact(
    doll: Doll, pose: PoseTrajectory, feet: list[str], p: GaitParams
) -> tuple[dict[str, np.ndarray], np.ndarray, dict]:
    """FK contact per foot (T,) bool, the support levels (image y, px) and diagnostics.

    A foot is planted where its lowest point is still (slower than ``speed_tolerance`` legs/s
    relative to the ground, central difference; gaps and runs shorter than ``rest_frames`` frames
    removed; each run grown by a frame where the step into it is slow) and within ``height_tolerance``
    legs of a support level. The levels are the heights at which the feet rest (the still frames'
    heights, grouped: one floor, or one per tread of a staircase), or ``floor_y`` alone.
    The ground may slide in the image (a panning camera): its velocity is the median velocity of
    the feet's lowest points over the frames where they touch the lowest floor (the 95th percentile
    of the lowest points, or ``floor_y``; planted feet are most of those); speeds are measured
    relative to it. The levels stay put in the image (a level camera, or a horizontal pan).
    """
    lows = {f: lowest_points(doll, pose, f) for f in feet}
    legs = {f: leg_length(doll, f) for f in feet}
    floor = p.floor_y
    if floor is None:
        floor = float(np.percentile(np.concatenate([v[0] for v in lows.values()]), 95))
    touching = np.concatenate(
        [v.mean(axis=1)[low > floor - p.height_tolerance * legs[f]] for f, (low, v) in lows.items()]
    )
    ground = np.median(touching, axis=0) if len(touching) else np.zeros(2)
    still = {}
    for f, (_, v) in lows.items():
        limit = p.speed_tolerance * legs[f]
        central = np.linalg.norm(v.mean(axis=1) - ground, axis=1) < limit
        slow = np.linalg.norm(v - ground, axis=2) < limit  # (T, 2): from the previous, to the next
        still[f] = widen_runs(long_runs(central, p.rest_frames), slow[:, 1], slow[:, 0])
    if p.floor_y is None:
        rest = np.concatenate([lows[f][0][still[f]] for f in feet])
        levels = support_levels(rest, p.height_tolerance * min(legs.values()))
    else:
        levels = np.array([float(p.floor_y)])
    contact = {}
    for f, (low, _) in lows.items():
        if len(levels) == 0:  # no foot ever rests
            contact[f] = np.zeros(len(pose), bool)
            continue
        near = (
            np.min(np.abs(low[:, None] - levels[None, :]), axis=1) <= p.height_tolerance * legs[f]
        )
        if p.floor_y is not None:  # one floor line: anything below it touches it
            near |= low > levels[0]
        contact[f] = still[f] & near
    info = {"ground_velocity": [float(v) for v in ground], "floor_y": floor}
    return contact, levels, info


def runs(state: np.ndarray) -> list[tuple[bool, int, int]]:
    """Runs (value, start, end) of a bool array, end exclusive."""
    state = np.asarray(state, bool)
    change = np.flatnonzero(state[1:] != state[:-1]) + 1
    bounds = np.concatenate([[0], change, [len(state)]])
    return [(bool(state[a]), int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def transitions(contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lift-off frames (first frame off the floor) and touch-down frames (first frame on it)."""
    c = np.asarray(contact, bool).astype(np.int8)
    d = np.diff(c)
    return np.flatnonzero(d == -1) + 1, np.flatnonzero(d == 1) + 1


def quadrature_events(doll: Doll, pose: PoseTrajectory, foot: str) -> dict[str, np.ndarray]:
    """Turning-point frames of the foot's own angle and the shin's world angle, by kind."""
    from nodes.signal import stability_sieve

    shin = limb_path(doll, foot)[-2]
    shin_angle = world_angle(doll, pose, shin)
    if doll.part(foot).parent == shin:
        foot_angle = pose.column(f"{foot}.theta")
    else:  # a doll rooted at the foot: the shin hangs from it
        foot_angle = world_angle(doll, pose, foot) - shin_angle
    events = {}
    for label, z in (("foot", foot_angle), ("shin", shin_angle)):
        tp = stability_sieve(z)
        events[f"{label}_max"] = tp.maxima
        events[f"{label}_min"] = tp.minima
    return events


def _nearest_distance(frames: np.ndarray, targets: np.ndarray) -> np.ndarray:
    if len(frames) == 0:
        return np.full(len(targets), np.inf)
    return np.min(np.abs(frames[None, :] - targets[:, None]), axis=1)


def choose_kinds(
    events: dict[str, np.ndarray], liftoffs: np.ndarray, touchdowns: np.ndarray
) -> tuple[str, str] | None:
    """The (opening, closing) turning-point kinds nearest (median frames) to the FK lift-offs and
    touch-downs; two different kinds."""
    if len(liftoffs) == 0 or len(touchdowns) == 0:
        return None
    kinds = sorted(events)
    best, best_score = None, np.inf
    for a in kinds:
        for b in kinds:
            if a == b:
                continue
            score = float(
                np.median(
                    np.concatenate(
                        [
                            _nearest_distance(events[a], liftoffs),
                            _nearest_distance(events[b], touchdowns),
                        ]
                    )
                )
            )
            if score < best_score:
                best, best_score = (a, b), score
    return best


def combined_contact(quad: np.ndarray, fk: np.ndarray, margin: int) -> np.ndarray:
    """The quadrature's boundaries, plus FK's outside the span the quadrature covers (the sieve
    reports no turning point near the clip's ends)."""
    lift_q, down_q = transitions(quad)
    lift_f, down_f = transitions(fk)
    marks = np.concatenate([lift_q, down_q])
    if len(marks) == 0:
        return fk.copy()
    lo, hi = marks.min() - margin, marks.max() + margin
    lift = np.concatenate([lift_q, lift_f[(lift_f < lo) | (lift_f > hi)]])
    down = np.concatenate([down_q, down_f[(down_f < lo) | (down_f > hi)]])
    return contact_from_boundaries(len(quad), np.sort(lift), np.sort(down))


def median_lag(frames: np.ndarray, targets: np.ndarray) -> int:
    """Median signed frames from event to target over the mutually nearest (event, target) pairs
    (0 if none). Mutual pairs only: the sieve misses turning points near the clip's ends and may
    report extra ones on short clips, and either would pair with a boundary a cycle away."""
    if len(frames) == 0 or len(targets) == 0:
        return 0
    d = np.abs(frames[:, None] - targets[None, :])
    to_target, to_frame = np.argmin(d, axis=1), np.argmin(d, axis=0)
    mutual = [i for i, j in enumerate(to_target) if to_frame[j] == i]
    lags = [targets[to_target[i]] - frames[i] for i in mutual]
    return int(np.round(np.median(lags))) if lags else 0


def contact_from_boundaries(n: int, liftoffs: np.ndarray, touchdowns: np.ndarray) -> np.ndarray:
    """On-floor state (n,) from lift-off/touch-down frames (state before the first one inferred)."""
    marks = sorted([(int(f), False) for f in liftoffs] + [(int(f), True) for f in touchdowns])
    state = np.zeros(n, bool)
    current = not marks[0][1] if marks else True
    last = 0
    for frame, on in marks:
        frame = min(max(frame, 0), n)
        state[last:frame] = current
        current, last = on, frame
    state[last:] = current
    return state


def quadrature_contact(
    n: int, events: dict[str, np.ndarray], start_kind: str, end_kind: str
) -> np.ndarray:
    """On-floor state from the quadrature: off from each opening event to the next closing one
    (an opening event with no closing one before the next opening is ignored)."""
    opens, closes = np.sort(events[start_kind]), np.sort(events[end_kind])
    lifts, downs = [], []
    for i, a in enumerate(opens):
        nxt = opens[i + 1] if i + 1 < len(opens) else n
        after = closes[(closes > a) & (closes <= nxt)]
        if len(after):
            lifts.append(a)
            downs.append(after[0])
    if len(closes) and (not len(opens) or closes[0] < opens[0]):
        downs.insert(0, closes[0])  # the clip starts off the floor
    return contact_from_boundaries(n, np.array(lifts, int), np.array(downs, int))


def disagreements(foot: str, boundary: str, quad: np.ndarray, fk: np.ndarray, limit: int) -> list:
    """Records of boundaries where quadrature and FK differ by more than ``limit`` frames."""
    out = []
    for f in fk:
        d = _nearest_distance(quad, np.array([f]))[0]
        if d > limit:
            q = None if not np.isfinite(d) else int(quad[np.argmin(np.abs(quad - f))])
            out.append(
                {
                    "kind": "disagreement",
                    "foot": foot,
                    "boundary": boundary,
                    "fk": int(f),
                    "quadrature": q,
                    "frames": None if q is None else q - int(f),
                }
            )
    for q in quad:
        if _nearest_distance(fk, np.array([q]))[0] > limit:
            if not any(r["quadrature"] == int(q) for r in out):
                out.append(
                    {
                        "kind": "disagreement",
                        "foot": foot,
                        "boundary": boundary,
                        "fk": None,
                        "quadrature": int(q),
                        "frames": None,
                    }
                )
    return out


def _confirmed(frame: int, other: np.ndarray, p: GaitParams, n: int = -1) -> bool | None:
    """None at the clip's edges (no boundary there); else whether ``other`` has one nearby."""
    if frame in (0, n):
        return None
    return bool(len(other)) and bool(
        _nearest_distance(other, np.array([frame]))[0] <= p.agree_frames
    )


def gait_phases(doll: Doll, pose: PoseTrajectory, p: GaitParams) -> tuple[dict, list[dict], dict]:
    """Per foot: on-floor state (T,) bool; the phase and disagreement records; diagnostics."""
    feet = p.feet or [q.name for q in doll.parts if q.name.startswith("foot")]
    if not feet:
        raise NodeError(f"gait.phases: no foot parts in the doll (parts: {doll.names}); set feet")
    for f in feet:
        if f not in doll.names:
            raise NodeError(f"gait.phases: parameter 'feet': no part {f!r} (parts: {doll.names})")
        if len(limb_path(doll, f)) < 2:
            raise NodeError(f"gait.phases: foot {f!r} is the trunk; it needs a shin above it")
    n = len(pose)
    fk, levels, fk_info = fk_contact(doll, pose, feet, p)
    states, records = {}, []
    info = {**fk_info, "levels": [float(v) for v in levels], "kinds": {}}
    for foot in feet:
        lift_fk, down_fk = transitions(fk[foot])
        events = quadrature_events(doll, pose, foot)
        kinds = choose_kinds(events, lift_fk, down_fk)
        info["kinds"][foot] = kinds
        if kinds is None:
            quad_state = fk[foot].copy()  # no step in the clip: nothing to calibrate against
        else:
            # the turning points sit a steady few frames from the contact changes (heel-strike and
            # toe-off are not exactly the extremes): shift each kind by its median lag
            lags = (median_lag(events[kinds[0]], lift_fk), median_lag(events[kinds[1]], down_fk))
            info.setdefault("lags", {})[foot] = list(lags)
            shifted = {kinds[0]: events[kinds[0]] + lags[0], kinds[1]: events[kinds[1]] + lags[1]}
            quad_state = quadrature_contact(n, shifted, *kinds)
        lift_q, down_q = transitions(quad_state)
        records += disagreements(foot, "liftoff", lift_q, lift_fk, p.agree_frames)
        records += disagreements(foot, "touchdown", down_q, down_fk, p.agree_frames)
        if p.source == "quadrature":
            state = quad_state
        elif p.source == "fk" or kinds is None:
            state = fk[foot]
        else:
            state = combined_contact(quad_state, fk[foot], p.agree_frames)
        states[foot] = state
        for on, a, b in runs(state):
            records.append(
                {
                    "kind": "phase",
                    "foot": foot,
                    "state": "on" if on else "off",
                    "start": a,
                    "end": b,
                    "source": p.source,
                    # does the other estimate have the same boundary (within agree_frames)?
                    "confirmed_start": _confirmed(a, lift_q if on is False else down_q, p),
                    "confirmed_end": _confirmed(b, down_q if on is False else lift_q, p, n),
                }
            )
        for on, a, b in runs(quad_state):
            records.append(
                {
                    "kind": "quadrature_phase",
                    "foot": foot,
                    "state": "on" if on else "off",
                    "start": a,
                    "end": b,
                }
            )
    return states, records, info


@node(
    "gait.phases",
    version=5,
    params=GaitParams,
    inputs={"pose": "PoseTrajectory", "doll": "Doll"},
    outputs={"events": "Events"},
)
def run_gait_phases(ctx, params: GaitParams, pose, doll):
    """On/off-floor phases per foot from foot/shin turning points, checked against FK contact."""
    from nodes.types import Events

    missing = [c for c in doll.pose_columns() if c not in pose.columns]
    if missing:
        raise NodeError(f"gait.phases: the pose has no column {missing[0]!r} that the doll needs")
    _, records, info = gait_phases(doll, pose, params)
    n_dis = sum(r["kind"] == "disagreement" for r in records)
    ctx.log(f"gait.phases: {n_dis} boundaries where quadrature and FK contact disagree")
    return {"events": Events(records, meta={"fps": float(pose.fps), **info})}
