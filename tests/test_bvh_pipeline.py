"""pipelines/bvh-walker.yaml's chain on the mocap walker (tests/bvh_pipeline.py), measured
against the truth: the doll through snake.fit (parents, found frames, bounds, depth) and the
snake outlines' IoU on each part's outline frame, seeds 0-2. Each seed's run is shared by the
module's tests; bench/bvh_pipeline.py measures seeds 0-4."""

from __future__ import annotations

import numpy as np
import pytest

from tests.bvh_pipeline import once_per_seed, outline_ious, run_bvh_pipeline
from tests.test_hinge import assert_far_arm_depth, far_joint_errors
from tests.test_snake import IOU_BOUND
from tests.test_track import SYNTH_BOUNDS, motion_errors, rms


@pytest.fixture(scope="module")
def bvh_runs(shared_data, tmp_path_factory):
    """seed -> run_bvh_pipeline's run, each seed run once for the module (the doll tests and
    the snake IoU tests below share them)."""
    bvh = shared_data / "mocap_bandai" / "dataset-1_walk_normal_001.bvh"
    if not bvh.exists():
        pytest.skip(f"{bvh} not present")
    return once_per_seed(
        tmp_path_factory,
        "bvh_pipeline_",
        lambda path, seed: run_bvh_pipeline(shared_data, path, seed),
    )


@pytest.fixture(scope="module")
def bvh_through_snake(bvh_runs):
    """seed -> (truth, hinged tracks, hinge report, doll, pose, doll report)."""

    def run(seed: int):
        r = bvh_runs(seed)
        return r.truth, r.hinged, r.hinge_report, r.doll, r.pose, r.doll_report

    return run


def motion_bound_misses(truth, hinged) -> dict[str, tuple[int, float, float]]:
    """Parts over the walker bounds on their found frames: (frames, deg RMS, px RMS)."""
    _frames, angle_bound, vertex_bound = SYNTH_BOUNDS["walker"]
    out = {}
    for name, (verr, aerr) in motion_errors(hinged, truth.world_polygons).items():
        if rms(aerr) > angle_bound or rms(verr) > vertex_bound:
            out[name] = (len(aerr), round(rms(aerr), 2), round(rms(verr), 2))
    return out


@pytest.mark.slow
def test_bvh_walker_doll_through_snake_has_the_true_parents(bvh_through_snake) -> None:
    """Seed 0 through snake.fit (run_bvh_pipeline): all 11 parts in the doll, each from its
    true parent. The far upper arm is too hidden to match and is hinged as a chain with the far
    forearm. Without the far arm's later outlines (all on frame 0) it is dropped: its outline
    there covers only torso texture, so it moved with the torso, and pivot.detect refuses a
    rider's joints (measured before: hung from the near upper arm).

    Every part within the walker bounds where found, the far links on >= 30 frames (measured
    20 Dec, track.hinged v13: upper arm 34, 0.50 deg, 0.50 px; forearm 34, 0.77 deg, 0.43 px;
    v9: 14 and 18 frames: the forearm's snake outline is ~5.5 px wide and kept 22 samples 3 px
    inside it, so any frame with a tenth of it hidden went unmeasured; snake.fit v5's fit, with
    the torso carried to frame 8, keeps 13 3 px in and 152 2 px in, which v12 did not take: both
    far links dropped), and every overlapping pair in the true depth order but the far links',
    reported open (assert_far_arm_depth; v9:
    the far thigh / far forearm wrong, their doll poses never overlapping). Every joint within
    the issue's bound: the far ankle since track.hinged v16 moves it to where the far foot's
    re-fitted motion and the far shin's fix it (2.24 -> 0.54 px; pivot.detect's, from the 15
    frames track.parts found both on, stayed 2.24 px off)."""
    truth, hinged, hinge_report, doll, pose, report = bvh_through_snake(0)
    assert report["dropped"] == []
    assert {p.name: p.parent for p in doll.parts} == {p.name: p.parent for p in truth.doll.parts}
    text = "\n".join(hinge_report["messages"])
    assert "parts 'upper_arm_L' and 'forearm_L': hinged as a chain" in text
    # the far shoulder at the near upper arm's length (measured 0.42 px from the true one; 4.08
    # while the twin also had to match the far upper arm's outline area, 41% off through the snake)
    assert "px from the elbow as 'upper_arm_R' is from its joint with 'forearm_R'" in text
    assert joints_over_the_bound(truth, hinged, doll, pose) == {}
    assert "part 'foot_L': joint on 'shin_L' moved" in text
    assert motion_bound_misses(truth, hinged) == {}
    for name in ("upper_arm_L", "forearm_L"):
        assert (~hinged.lost[name]).sum() >= 30, name
    assert_far_arm_depth(truth, report)
    assert_near_ankle_where_the_motions_put_it(truth, hinged, doll, pose)


@pytest.mark.slow
def test_bvh_walker_doll_through_snake_seed_2(bvh_through_snake) -> None:
    """Seed 2 through snake.fit: the true parents, the far links found on >= 30 frames (measured
    34 / 34) and the depth order as on seed 0. Before track.hinged v10 the far forearm (52
    samples 3 px inside its outline) was hinged on the torso and the far upper arm dropped.
    Every part within the walker bounds: the far foot, hinged on the far shin (itself hinged),
    re-fits its hinged frames with the ankle free within 1.5 px of where the shin carries it
    (track.hinged v15): 2.25 -> 1.43 deg (v10: 2.75). Every joint within the issue's bound:
    the far ankle, moved to where the far foot's re-fitted motion and the far shin's fix it
    (v16), 2.04 -> 1.13 px."""
    truth, hinged, hinge_report, doll, pose, report = bvh_through_snake(2)
    assert report["dropped"] == []
    assert {p.name: p.parent for p in doll.parts} == {p.name: p.parent for p in truth.doll.parts}
    for name in ("upper_arm_L", "forearm_L"):
        assert (~hinged.lost[name]).sum() >= 30, name
    assert motion_bound_misses(truth, hinged) == {}
    text = "\n".join(hinge_report["messages"])
    assert "hinged frames re-fitted with the joint free within 1.5 px of where 'shin_L'" in text
    assert joints_over_the_bound(truth, hinged, doll, pose) == {}
    assert_far_arm_depth(truth, report)
    assert_near_ankle_where_the_motions_put_it(truth, hinged, doll, pose)


def joints_over_the_bound(truth, hinged, doll, pose) -> dict[str, float]:
    """The doll's joints further from the truth than the issue's bound (far_joint_errors): child
    -> median px."""
    return {
        n: round(e, 2) for n, (e, b) in far_joint_errors(truth, hinged, doll, pose).items() if e > b
    }


def assert_near_ankle_where_the_motions_put_it(truth, hinged, doll, pose) -> None:
    """The near foot, lost by track.parts on 2 frames (seeds 0 and 2) and hinged there, keeps the
    ankle pivot.detect fitted to the tracked motions of 58 frames (0.06 / 0.12 px from the true
    one): the doll's near ankle within the issue's bound (measured 0.23 / 0.35 px). track.hinged
    before v14 moved it to where those 2 frames' images fit best, 1.9 / 2.1 px off, and the doll's
    ankle came out 1.86 / 2.09 px off (track.hinged MOTION_OVER_IMAGES)."""
    error, bound = far_joint_errors(truth, hinged, doll, pose)["foot_R"]
    assert error <= 0.5 * bound, error


@pytest.mark.slow
def test_bvh_walker_doll_through_snake_seed_1_far_leg(bvh_through_snake) -> None:
    """Seed 1 through snake.fit: the far thigh keeps 18 samples of its own (too few to match
    alone) and is hinged as a chain's link with the far shin. Since track.hinged v11 its own
    samples count in the chain's cost with the shin's: the far thigh and shin found on >= 25
    frames (measured 29 / 31; v10, the shin's pixels alone: 17 / 19), the true parents, and the
    far hip, knee and ankle within the issue's bound (measured 0.80 / 1.78 / 1.38 px; v10: 2.05 /
    2.50 / 3.50), the far thigh and shin within the walker bounds where found (v12: track.parts'
    far shin on frame 34, 14.4 px off, which the chain anchored at it fits at 5.6 grey levels
    against its median 2.0, is flagged lost; the shin's vertex RMS 2.84 -> 1.17 px). The far
    forearm (78 samples 3 px inside its outline) is a thin part since THIN_SAMPLES is 4: both far
    arm links found on >= 30 frames (measured 38 / 38; with 3: 14 / 17), the forearm within the
    bounds (0.78 deg). Since snake.fit v5 fits the far arm (outlined on frame 8) with the torso
    carried there, the far upper arm is within the bounds too (0.58 deg; v4: 2.66) and the far
    shoulder within 2 px (0.49; v4: 2.22). Every part within the walker bounds: the far foot
    since track.hinged v15's joint slack (1.63 -> 1.20 deg). Not yet: the far elbow (2.13 px;
    v4: 4.72): test_bvh_walker_through_snake_issue_bounds."""
    truth, hinged, _hinge_report, doll, pose, report = bvh_through_snake(1)
    assert {p.name: p.parent for p in doll.parts} == {p.name: p.parent for p in truth.doll.parts}
    for name in ("thigh_L", "shin_L"):
        assert (~hinged.lost[name]).sum() >= 25, name
    joints = far_joint_errors(truth, hinged, doll, pose)
    for name in ("thigh_L", "shin_L", "foot_L", "upper_arm_L"):
        assert joints[name][0] <= joints[name][1], (name, joints[name])
    assert motion_bound_misses(truth, hinged) == {}
    for name in ("upper_arm_L", "forearm_L"):
        assert (~hinged.lost[name]).sum() >= 30, name


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured 22 Dec (snake.fit v6, track.hinged v18, doll.build v5's pose fit): seed 1's "
    "far elbow 2.16 px (bound 2 px; 2.13 before the fit, 2.07 of it along the upper arm; seeds 0 "
    "and 2: every joint within it since track.hinged v16, seed 2's far elbow 1.94); every part "
    "within the walker bounds (the far foot 0.91 / 1.20 / 1.43 deg since v15's joint slack)",
)
def test_bvh_walker_through_snake_issue_bounds(bvh_through_snake) -> None:
    """The issue's bounds on the doll through snake.fit, seeds 0-2: every part within the walker
    bounds where found, every joint within 2 px or 2% of its child's length."""
    missed = {}
    for seed in (0, 1, 2):
        truth, hinged, _hinge_report, doll, pose, _report = bvh_through_snake(seed)
        missed.update({(seed, n): v for n, v in motion_bound_misses(truth, hinged).items()})
        joints = joints_over_the_bound(truth, hinged, doll, pose)
        missed.update({(seed, n): e for n, e in joints.items()})
    assert not missed, missed


# --- snake outlines on the pipeline's frames ------------------------------------------------------
BVH_SEEDS = (0, 1, 2)
MIN_VISIBLE = 0.5  # parts less visible on their outline's frame are measured, not bounded


@pytest.fixture(scope="module")
def bvh_walker_fits(bvh_runs) -> dict[int, tuple[dict, dict, dict]]:
    """Per seed: (IoU per part of snake.fit, of snake.fit + snake.refine, visibility per part on
    the frame it is outlined on) on the bvh walker as pipelines/bvh-walker.yaml renders, outlines
    and refines it (tests/bvh_pipeline.py: 640x480, noise 3, h264, 60 frames, the far arm
    outlined on FAR_ARM_ROW; snake.refine on track.hinged's tracks), each part against the truth
    on its own outline's frame."""
    return {seed: outline_ious(bvh_runs(seed)) for seed in BVH_SEEDS}


# measured 20 Dec, snake.fit v5, synth.figure v4, snake.refine v3 on track.hinged v13's tracks,
# IoU by exact areas (nodes/geometry.py; docs/snake.md "The mocap walker"), seeds 0 / 1 / 2
BVH_MEET_BOUND = ("torso", "shin_L", "thigh_R", "shin_R", "foot_R", "forearm_R")
BVH_SHORT = {  # the parts >= 50% visible that miss 0.90: floor = worst measured - 0.03
    "foot_L": 0.84,  # 57% visible (the near shin hides its top): 0.885 / 0.900 / 0.870
    "upper_arm_R": 0.84,  # 83% visible, the forearm hides its lower end: 0.908 / 0.911 / 0.878
    "forearm_L": 0.81,  # 77% visible on FAR_ARM_ROW, ~5.5 px wide: 0.847 / 0.842 / 0.857
}


@pytest.mark.slow
def test_bvh_walker_snake_iou(bvh_walker_fits) -> None:
    """Mocap walker, seeds 0-2, the pipeline's outlines (snake.fit + snake.refine): which parts
    are >= 50% visible on the frame they are outlined on (shin_L 53%, foot_L 57%, torso 67%,
    thigh_R 74%, forearm_L 77% on FAR_ARM_ROW, upper_arm_R 83%, shin_R 88%, foot_R and forearm_R
    100%; thigh_L 26% and upper_arm_L 23% are reported only), the six that meet the issue's 0.90
    and floors under the three that do not (BVH_SHORT), so a change that makes them worse fails
    here. The full bound is test_bvh_walker_issue_bound."""
    for seed, (_fitted, ious, shown) in bvh_walker_fits.items():
        counted = {n for n, v in shown.items() if v >= MIN_VISIBLE}
        assert counted == set(BVH_MEET_BOUND) | set(BVH_SHORT), f"seed {seed}: visible {shown}"
        for name in BVH_MEET_BOUND:
            assert ious[name] >= IOU_BOUND, f"seed {seed} {name}: IoU {ious[name]:.3f}"
        for name, floor in BVH_SHORT.items():
            assert ious[name] >= floor, f"seed {seed} {name}: IoU {ious[name]:.3f} < {floor}"


@pytest.mark.slow
def test_bvh_walker_refined_by_motion(bvh_walker_fits) -> None:
    """snake.refine on the parts >= 50% visible, seeds 0-2 (27 part-seed pairs): IoU rises on
    at least 19 and falls by at most 0.025 on any; the mean rises by at least 0.009 (measured
    20 Dec: 23 rise, the worst change -0.020 (upper_arm_R seed 1), mean +0.013; docs/snake.md
    "Refined by motion"). Snake.fit alone leaves forearm_R below 0.90 on seed 0."""
    gains = []
    for seed, (fitted, after, shown) in bvh_walker_fits.items():
        for name, v in shown.items():
            if v >= MIN_VISIBLE:
                gains.append((after[name] - fitted[name], seed, name))
    assert len(gains) == 27
    assert sum(g > 0 for g, _, _ in gains) >= 19, sorted(gains)
    assert min(gains)[0] >= -0.025, sorted(gains)
    assert np.mean([g for g, _, _ in gains]) >= 0.009, sorted(gains)
    assert bvh_walker_fits[0][0]["forearm_R"] < IOU_BOUND <= bvh_walker_fits[0][1]["forearm_R"]


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured 20 Dec (snake.fit v5, snake.refine v3, track.hinged v13): foot_L (the near "
    "shin hides its top) on seeds 0 and 2 (0.885, 0.870), upper_arm_R (the near forearm hides "
    "its lower end) on seed 2 (0.878), the ~5.5 px wide far forearm on frame 8 on seeds 0-2 "
    "(0.847, 0.842, 0.857): hidden boundaries are a guess; docs/snake.md 'The mocap walker'",
)
def test_bvh_walker_issue_bound(bvh_walker_fits) -> None:
    """The issue's bound on the mocap walker: every part >= 50% visible on its outline's frame
    at IoU >= 0.90, seeds 0-2, on the pipeline's outlines. Not met; strict, so it reports when a
    change meets it."""
    below = {
        (seed, n): round(ious[n], 3)
        for seed, (_fitted, ious, shown) in bvh_walker_fits.items()
        for n in ious
        if shown[n] >= MIN_VISIBLE and ious[n] < IOU_BOUND
    }
    assert not below, f"below {IOU_BOUND}: {below}"
