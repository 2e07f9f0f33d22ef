"""pose.save / pose.load: CSV, JSON and BVH exchange, doll JSON, real capture in, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from engine.registry import NodeError
from nodes.kinematics import forward_kinematics
from nodes.poseio import (
    PoseLoadParams,
    PoseSaveParams,
    pose_from_csv,
    pose_to_csv,
    run_pose_load,
    run_pose_save,
)
from nodes.synth import SynthParams, figure_truth

WALK = "mocap_bandai/dataset-1_walk_normal_001.bvh"


@pytest.fixture(scope="module")
def walker():
    truth = figure_truth(SynthParams(figure="walker", frames=45, start=5))
    return truth.doll, truth.pose


def test_csv_header_and_rows(walker, tmp_path, ctx) -> None:
    doll, pose = walker
    path = tmp_path / "out" / "walk.csv"
    run_pose_save(ctx, PoseSaveParams(path=str(path)), pose=pose, doll=doll)
    lines = path.read_text().splitlines()
    assert lines[0] == "time,root.x,root.y,torso.theta," + ",".join(
        f"{n}.theta" for n in doll.names[1:]
    )
    assert len(lines) == 46
    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    assert np.allclose(rows[:, 0], np.arange(45) / 30.0)
    assert np.abs(rows[:, 1:] - pose.values).max() < 1e-6
    back = pose_from_csv(path.read_text())
    assert back.fps == 30 and back.columns == pose.columns
    exchange = json.loads((tmp_path / "out" / "walk.doll.json").read_text())
    assert [p["name"] for p in exchange["parts"]] == doll.names
    assert exchange["parts"][0]["parent"] is None and exchange["parts"][0]["pivot"] is None


@pytest.mark.parametrize("suffix", ["csv", "json"])
def test_save_then_load_reproduces_fk(walker, tmp_path, ctx, suffix: str) -> None:
    doll, pose = walker
    path = tmp_path / f"walk.{suffix}"
    run_pose_save(ctx, PoseSaveParams(path=str(path)), pose=pose, doll=doll)
    out = run_pose_load(ctx, PoseLoadParams(path=str(path)))
    assert out["doll"].names == doll.names
    assert [p.depth for p in out["doll"].parts] == [p.depth for p in doll.parts]
    a, b = forward_kinematics(doll, pose), forward_kinematics(out["doll"], out["pose"])
    worst = max(float(np.abs(a[n] - b[n]).max()) for n in doll.names)
    assert worst < 1e-3, f"FK after {suffix} round trip off by {worst} px"


def test_bvh_save_round_trips_through_the_independent_reader(walker, tmp_path, ctx) -> None:
    import bvh as pypi_bvh

    doll, pose = walker
    path = tmp_path / "walk.bvh"
    run_pose_save(ctx, PoseSaveParams(path=str(path)), pose=pose, doll=doll)
    mocap = pypi_bvh.Bvh(path.read_text())
    assert mocap.get_joints_names() == doll.names
    theta = np.stack(
        [
            -np.radians(np.array(mocap.frames_joint_channels(n, ["Zrotation"]), float)[:, 0])
            for n in doll.names
        ],
        1,
    )
    assert np.abs(theta - pose.values[:, 2:]).max() < 1e-4
    back = run_pose_load(ctx, PoseLoadParams(path=str(path)))["pose"]
    assert np.abs(back.values - pose.values).max() < 1e-4


def test_bvh_save_needs_a_doll(walker, tmp_path, ctx) -> None:
    with pytest.raises(NodeError, match="needs the doll"):
        run_pose_save(ctx, PoseSaveParams(path=str(tmp_path / "x.bvh")), pose=walker[1], doll=None)


def test_load_errors_name_the_file(tmp_path, ctx) -> None:
    with pytest.raises(NodeError, match="no such file"):
        run_pose_load(ctx, PoseLoadParams(path=str(tmp_path / "missing.csv")))
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,1,2\n")
    with pytest.raises(NodeError, match="bad.csv.*header"):
        run_pose_load(ctx, PoseLoadParams(path=str(bad)))
    lonely = tmp_path / "lonely.csv"
    lonely.write_text(pose_to_csv(figure_truth(SynthParams(figure="lamp", frames=3)).pose))
    with pytest.raises(NodeError, match="doll_path"):
        run_pose_load(ctx, PoseLoadParams(path=str(lonely)))
    junk = tmp_path / "junk.bvh"
    junk.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0\n")
    with pytest.raises(NodeError, match="junk.bvh"):
        run_pose_load(ctx, PoseLoadParams(path=str(junk)))


def test_pose_load_real_walk(shared_data, ctx) -> None:
    out = run_pose_load(ctx, PoseLoadParams(path=str(shared_data / WALK), scale=1.0, floor_y=400))
    doll, pose = out["doll"], out["pose"]
    expected = {"torso"} | {
        f"{p}_{s}" for p in ("thigh", "shin", "foot", "upper_arm", "forearm") for s in "LR"
    }
    assert set(doll.names) == expected and doll.root.name == "torso"
    assert len(pose) == 195 and pose.fps == 30
    # scale 1 px per cm: thigh (knee pivot) about 39 cm, hips ~90 cm above the floor at y = 400
    assert 35 < np.linalg.norm(doll.part("shin_L").pivot) < 43
    knee = out["pose"].column("shin_L.theta")
    assert math.degrees(np.ptp(knee)) > 40  # the knee flexes in swing
    assert 90 < 400 - pose.column("root.y").mean() < 150  # torso centre ~1.2 m above the floor
    assert any("px rms" in m for m in ctx.logs)
