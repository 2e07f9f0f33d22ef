"""The bvh-walker chain on a frontal wave (tests/bvh_pipeline.py ``run_frontal_wave``): the mocap
figure driven by byebye_normal, both arms raised and waved, the legs still, seen from the front.
Every part outlined on frame 0, through snake.fit, measured against the truth, seeds 0-2."""

from __future__ import annotations

import pytest

from nodes.doll import DollParams, build_doll
from tests.bvh_pipeline import once_per_seed, run_frontal_wave
from tests.test_bvh_pipeline import motion_bound_misses
from tests.test_hinge import far_joint_errors


@pytest.fixture(scope="module")
def wave_runs(shared_data, tmp_path_factory):
    """seed -> run_frontal_wave's run, each seed run once for the module."""
    return once_per_seed(
        tmp_path_factory,
        "bvh_wave_",
        lambda path, seed: run_frontal_wave(shared_data, path, seed),
    )


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frontal_wave_doll_through_snake(wave_runs, seed) -> None:
    """Seeds 0-2: all 11 parts in the doll, each on its true parent, the FK residual within 1 px
    RMS (measured 22 Dec: 0.57 / 0.49 / 0.35). The torso turns about its hips, not about one
    world point: pivot.detect accepts a world pivot for it 80 px above the hips, but at a score of
    0.16 (a pendulum's: 0.85-0.93), so since doll.build v6 it is not hung there; hung, its FK
    residual was 2.9 px RMS (8.7 max) and the doll's 2.1.

    The frontal shoulders lie outside the torso's outline (the true joint up to 4.2 px beyond the
    true polygon; 6.1 px beyond snake.fit's on seed 0): with pivot.detect's margin_px at 6 the
    near shoulder was refused ("inside both parts in 0% of frames") and the near arm dropped on
    seed 0; 8 since pivot.detect v4 (docs/pivots.md, step 5). On seed 2 the near upper arm, lost
    on frame 27, came back onto the near thigh (frame 37, 120 px off) and the far upper arm
    (frame 51; true outlines), the shoulder then lay inside both parts on 86% of frames and the
    near arm was dropped; track.parts v8 refuses such recoveries (docs/tracking.md "Recoveries
    onto another part") and lists them in its events."""
    run = wave_runs(seed)
    assert run.doll_report["dropped"] == []
    assert {p.name: p.parent for p in run.doll.parts} == {
        p.name: p.parent for p in run.truth.doll.parts
    }
    if seed == 2:  # track.parts says so (measured: frames 29 and 30, onto the near thigh)
        refused = [e for e in run.tracks.meta["events"] if "recoveries refused" in e]
        assert any("'upper_arm_R'" in e and "'thigh_R'" in e for e in refused), refused
    assert not run.doll.hung_from_world()
    assert run.doll_report["weak_world_pivot"] < 0.5, run.doll_report["weak_world_pivot"]
    assert run.doll_report["fk_residual_px"]["rms"] <= 1.0, run.doll_report["fk_residual_px"]


@pytest.mark.slow
def test_frontal_wave_root_auto_says_to_set_the_torso(wave_runs) -> None:
    """root auto roots the standing figure at a planted foot (it turns least: measured 22 Dec on
    seed 0, 0.9 deg RMS against the torso's 5.2) and says what to set: the torso, which joins 4
    parts."""
    run = wave_runs(0)
    _doll, _pose, report = build_doll(run.hinged, run.hinged_graph, DollParams(unjoined="drop"))
    assert report["root"] in ("foot_L", "foot_R"), report["root"]
    assert report["parents"]["torso"] is not None
    assert "set root: torso" in report["root_advice"], report["root_advice"]
    assert run.doll_report["root_advice"] is None  # the run's own doll: root torso, requested


def joints_over_the_bound(run) -> dict[str, float]:
    """The doll's joints further from the truth than the issue's bound: child -> median px."""
    joints = far_joint_errors(run.truth, run.hinged, run.doll, run.pose)
    return {n: round(e, 2) for n, (e, bound) in joints.items() if e > bound}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_frontal_wave_joints_within_the_bound(wave_runs, seed) -> None:
    """Seeds 0 and 1: every joint within the issue's bound (2 px or 2% of the child's length;
    measured 22 Dec, worst: seed 0 1.71 px, the far shoulder; seed 1 1.79, the far knee)."""
    assert joints_over_the_bound(wave_runs(seed)) == {}


@pytest.mark.slow
def test_frontal_wave_motions_within_the_walker_bounds(wave_runs) -> None:
    """Every part within the walker bounds (1.5 deg, 2.5 px RMS) where track.hinged finds it, on
    seed 0; on seed 1 all but the far forearm, which swings through 170 deg in 20 frames, is lost
    by track.parts on 52 frames and hinged on its elbow: 3.0 deg over 50 frames (measured 22
    Dec; bound asserted: 4)."""
    assert motion_bound_misses(wave_runs(0).truth, wave_runs(0).hinged) == {}
    misses = motion_bound_misses(wave_runs(1).truth, wave_runs(1).hinged)
    assert set(misses) <= {"forearm_L"}, misses
    if misses:
        _frames, degrees, _px = misses["forearm_L"]
        assert degrees <= 4.0, misses


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured 22 Dec (track.parts v8, pivot.detect v4, doll.build v6): seed 2's joints, "
    "median px over found frames: far elbow 3.66, far knee 3.57, near shoulder 2.93 (bound 2). "
    "The legs barely turn (4-19 deg at the knees), track.parts loses the near upper arm on 40 "
    "frames (10 px wide, its points under the near forearm folded over it: 32 -> 6 by frame 26; "
    "track.hinged finds it on all but 1) and the far forearm on 54 (so does track.hinged), so "
    "their motions pin the joints loosely (docs/pivots.md 'The frontal wave')",
)
def test_frontal_wave_seed_2_joints_within_the_bound(wave_runs) -> None:
    assert joints_over_the_bound(wave_runs(2)) == {}
