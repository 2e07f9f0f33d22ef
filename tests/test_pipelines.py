"""Every shipped pipeline validates: against `cuegraph schema` (jsonschema) and the engine's checks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
PIPELINES = sorted((REPO / "pipelines").glob("*.yaml"))
CLI = [sys.executable, "-m", "engine.cli"]


@pytest.fixture(scope="module")
def schema() -> dict:
    out = subprocess.run([*CLI, "schema"], capture_output=True, text=True, cwd=REPO, check=True)
    return json.loads(out.stdout)


def test_there_are_shipped_pipelines():
    names = {p.name for p in PIPELINES}
    assert {"demo.yaml", "duchamp.yaml"} <= names, names


@pytest.mark.parametrize("path", PIPELINES, ids=lambda p: p.name)
def test_pipeline_matches_schema(schema: dict, path: Path):
    jsonschema.validate(yaml.safe_load(path.read_text()), schema)


def test_schema_rejects_a_wrong_pipeline(schema: dict):
    bad = yaml.safe_load((REPO / "pipelines" / "demo.yaml").read_text())
    bad["nodes"]["snap"]["params"] = {"emphasiss": 2}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


@pytest.mark.parametrize("path", PIPELINES, ids=lambda p: p.name)
def test_pipeline_plans(path: Path, tmp_path: Path, shared_data: Path):
    """The engine accepts the file (types, ports, presets, input files) without running anything."""
    out = subprocess.run(
        [*CLI, "plan", str(path), "--cache", str(tmp_path / "cache")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    assert not (tmp_path / "cache" / "objects").exists() or not any(
        (tmp_path / "cache" / "objects").iterdir()
    )
