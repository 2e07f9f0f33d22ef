"""The example cue pipelines run end to end through the engine CLI (presets, typed ports)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MOCAP = Path("/work/shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh")


def run_pipeline(name: str, plots: list[str], tmp_path: Path) -> dict:
    report = tmp_path / "report.json"
    args = [
        sys.executable,
        "-m",
        "engine.cli",
        "run",
        str(ROOT / "pipelines" / name),
        "--cache",
        str(tmp_path / "cache"),
        "--json",
        str(report),
        "--quiet",
    ]
    for plot in plots:
        args += ["--set", f"{plot}.path={tmp_path / (plot + '.png')}"]
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr + done.stdout
    return json.loads(report.read_text())


@pytest.mark.slow
def test_cues_metronome_pipeline(tmp_path: Path) -> None:
    plots = ["plot_snappy", "plot_windup", "plot_subtle", "plot_cartoon"]
    report = run_pipeline("cues-metronome.yaml", plots, tmp_path)
    assert report["ok"]
    assert all(node["status"] == "ran" for node in report["nodes"].values())
    for plot in plots:
        assert (tmp_path / f"{plot}.png").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.skipif(not MOCAP.is_file(), reason=f"real mocap clip {MOCAP} is not available")
def test_walk_caricature_pipeline(tmp_path: Path) -> None:
    plots = ["mocap_plot", "mocap_plot_subtle", "walker_plot"]
    report = run_pipeline("walk-caricature.yaml", plots, tmp_path)
    assert report["ok"]
    for plot in plots:
        assert (tmp_path / f"{plot}.png").stat().st_size > 10_000
