"""nodes/bvh.py: parsing, FK, the 2D-doll BVH writer against the independent PyPI reader, and the
sagittal projection of real capture (gait measured)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nodes import bvh as B
from nodes.synth import SynthParams, figure_truth

WALK = "mocap_bandai/dataset-1_walk_normal_001.bvh"
WAVE = "mocap_bandai/dataset-1_byebye_normal_001.bvh"

TINY = """HIERARCHY
ROOT hip
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 0 0 0 0 0 0
1 2 3 90 0 0 90 0 0
"""


def test_parse_and_fk_of_a_tiny_chain() -> None:
    m = B.parse_bvh(TINY)
    assert [j.name for j in m.joints] == ["hip", "knee"] and m.fps == 25
    pos, ends = B.joint_positions(m)
    assert np.allclose(pos[0, 1], [1, -8, 3]) and np.allclose(ends[0, 1], [1, -18, 3])
    # Z rotation by 90 deg maps -Y to +X: knee at hip + (10, 0, 0), end 10 further after 180 deg
    assert np.allclose(pos[1, 1], [11, 2, 3]) and np.allclose(ends[1, 1], [11, 12, 3])


@pytest.mark.parametrize(
    "text, words",
    [
        ("nothing here", "unexpected"),
        (TINY.replace("Frames: 2", "Frames: 3"), "3 frames"),
        (TINY.replace("OFFSET 0 -10 0\n    CHANNELS", "OFFSET 0 x 0\n    CHANNELS"), "line 8"),
        (TINY.replace("Frame Time: 0.04", ""), "Frame Time"),
    ],
)
def test_parse_errors_name_the_problem(text: str, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        B.parse_bvh(text)


def test_2d_doll_bvh_loads_in_the_independent_reader() -> None:
    import bvh as pypi_bvh

    truth = figure_truth(SynthParams(figure="walker", frames=40))
    doll, pose = truth.doll, truth.pose
    text = B.doll_to_bvh(doll, pose)
    mocap = pypi_bvh.Bvh(text)
    assert mocap.get_joints_names() == doll.names
    assert mocap.nframes == 40 and abs(mocap.frame_time - 1 / 30) < 1e-7
    worst = 0.0
    for part in doll.parts:
        z = np.array(mocap.frames_joint_channels(part.name, ["Zrotation"]), float)[:, 0]
        theta = -np.radians(z)
        worst = max(worst, float(np.abs(theta - pose.column(f"{part.name}.theta")).max()))
        if part.parent is not None:
            off = np.array(mocap.joint_offset(part.name), float)
            assert np.allclose([off[0], -off[1]], part.pivot, atol=1e-5) and off[2] == 0
            assert mocap.joint_parent(part.name).name == part.parent
    assert worst < 1e-4, f"angles round-trip to {worst:.2e} rad"
    xyz = np.array(mocap.frames_joint_channels("torso", ["Xposition", "Yposition"]), float)
    assert np.allclose(xyz[:, 0], pose.column("root.x"), atol=1e-5)
    assert np.allclose(-xyz[:, 1], pose.column("root.y"), atol=1e-5)


def test_planar_chain_reads_back_exactly() -> None:
    truth = figure_truth(SynthParams(figure="contraption", frames=30))
    motion = B.parse_bvh(B.doll_to_bvh(truth.doll, truth.pose))
    assert B.is_planar_chain(motion)
    doll, pose = B.planar_bvh_to_doll(motion)
    assert doll.names == truth.doll.names
    assert np.abs(pose.values - truth.pose.values).max() < 1e-5
    for a, b in zip(doll.parts[1:], truth.doll.parts[1:], strict=True):
        assert np.abs(a.pivot - b.pivot).max() < 1e-5


def _dominant_period(x: np.ndarray) -> float:
    """Period (frames) of the strongest autocorrelation peak after lag 0."""
    x = x - x.mean()
    ac = np.correlate(x, x, "full")[len(x) - 1 :]
    ac /= ac[0]
    lag = int(np.argmax(ac < 0))  # first zero crossing, then the highest peak after it
    return float(lag + np.argmax(ac[lag : len(x) // 2]))


def test_real_walk_projects_to_a_gait(shared_data) -> None:
    motion = B.read_bvh(shared_data / WALK)
    assert len(motion.joints) == 22 and motion.values.shape[0] == 195 and round(motion.fps) == 30
    pos, _ = B.joint_positions(motion)
    thigh = np.linalg.norm(
        pos[:, motion.index("UpperLeg_L")] - pos[:, motion.index("LowerLeg_L")], axis=1
    )
    assert np.ptp(thigh) < 1e-3  # rigid bones: position channels replace offsets consistently
    doll, pose, meta = B.bvh_to_doll(motion, plane="auto", scale=2.0, origin=(320, 450))
    assert meta["plane"] == "travel"
    assert abs(meta["e_x"][2]) > 0.99  # the walk goes along Z
    assert meta["fit_rms_px"] < 3.0
    # independent truth: stride period from the 3D height of the left ankle
    ankle_y = pos[:, motion.index("Foot_L"), 1]
    stride = _dominant_period(ankle_y)
    assert 25 < stride < 45, stride
    thigh_l = pose.column("thigh_L.theta") + pose.column("torso.theta")  # world thigh angle
    thigh_r = pose.column("thigh_R.theta") + pose.column("torso.theta")
    assert abs(_dominant_period(thigh_l) - stride) <= 0.1 * stride
    swing = math.degrees(np.ptp(thigh_l[20:-20]))
    assert 30 < swing < 80, swing
    assert np.corrcoef(thigh_l, thigh_r)[0, 1] < -0.6  # legs alternate
    on_l, on_r = meta["contact"]["foot_L"], meta["contact"]["foot_R"]
    assert 0.35 < on_l.mean() < 0.8 and 0.35 < on_r.mean() < 0.8
    assert np.mean(~on_l & ~on_r) < 0.05  # walking: never both feet off
    # hips travel about 8 m at 2 px per unit
    assert 1400 < np.ptp(pose.column("root.x")) < 1800
    depth = {p.name: p.depth for p in doll.parts}
    near = "L" if depth["thigh_L"] < depth["torso"] else "R"
    far = "R" if near == "L" else "L"
    assert depth[f"thigh_{near}"] < depth["torso"] < depth[f"thigh_{far}"]


def test_in_place_wave_falls_back_to_the_frontal_plane(shared_data) -> None:
    motion = B.read_bvh(shared_data / WAVE)
    doll, pose, meta = B.bvh_to_doll(motion, plane="auto", scale=2.0, origin=(320, 450))
    assert meta["plane"] == "frontal"
    # arms wave: the forearms' world angle swings widely, the torso hardly moves
    fore = (
        pose.column("forearm_L.theta")
        + pose.column("upper_arm_L.theta")
        + pose.column("torso.theta")
    )
    assert math.degrees(np.ptp(fore)) > 60
    assert np.ptp(pose.column("root.x")) < 60  # ~20 cm of sway, against ~1600 px for the walk
    named = B.bvh_to_doll(motion, plane="xy", scale=2.0, origin=(320, 450))[2]
    assert named["plane"] == "xy"
