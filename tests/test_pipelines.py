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


def test_an_output_named_for_another_format_is_refused(tmp_path: Path):
    """render.video writes MP4 and PNG: given shot.avi and sheet.jpg it used to write them under
    those names all the same. Now the check names both, with file:line:col, before any work."""
    text = (REPO / "pipelines" / "demo.yaml").read_text()
    text = text.replace("../out/demo/demo.mp4", "shot.avi").replace("demo-contact.png", "s.JPG")
    (tmp_path / "p.yaml").write_text(text)
    out = subprocess.run(
        [*CLI, "run", "p.yaml", "--cache", "cache"], capture_output=True, text=True, cwd=tmp_path
    )
    assert out.returncode == 2, out.stderr
    lines = text.splitlines()
    row = next(i for i, line in enumerate(lines) if "shot.avi" in line)
    col = lines[row].index("shot.avi") + 1
    assert (
        f"p.yaml:{row + 1}:{col}: error: node 'render': param 'path': output shot.avi has '.avi';"
        " this param writes .mp4"
    ) in out.stderr, out.stderr
    assert "param 'contact_sheet': output ../out/demo/s.JPG has '.JPG'; this param writes .png" in (
        out.stderr
    )
    assert "Traceback" not in out.stderr and not (tmp_path / "cache").exists()


def test_schema_knows_what_each_output_writes(schema: dict):
    """Editors flag an output named for another format (the schema's pattern), in any case."""
    pipeline = yaml.safe_load((REPO / "pipelines" / "demo.yaml").read_text())
    params = pipeline["nodes"]["render"]["params"]
    for good in ("a.mp4", "A.MP4", "out/x.Mp4"):
        params["path"] = good
        jsonschema.validate(pipeline, schema)
    for bad in ("a.avi", "a.mp4.txt", "a"):
        params["path"] = bad
        with pytest.raises(jsonschema.ValidationError, match="does not match"):
            jsonschema.validate(pipeline, schema)


SHIPPED_PRESETS = sorted((REPO / "pipelines" / "presets").glob("*/*.yaml"))


@pytest.mark.parametrize("path", SHIPPED_PRESETS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_shipped_preset_validates(path: Path, capsys):
    """Every shipped preset loads (with what it extends) and its values pass its node's params
    model, as `cuegraph presets show` checks them."""
    from engine import cli

    assert cli.main(["presets", "show", f"{path.parent.name}/{path.stem}"]) == 0
    assert "params:" in capsys.readouterr().out


def test_a_bad_preset_value_is_refused(tmp_path: Path, capsys):
    """The check above can fail: a preset beside a pipeline with a value its model refuses."""
    from engine import cli

    (tmp_path / "presets" / "cue.ghosts").mkdir(parents=True)
    (tmp_path / "presets" / "cue.ghosts" / "bad.yaml").write_text("params: {mode: sparkle}\n")
    (tmp_path / "p.yaml").write_text("nodes: {}\n")
    args = ["presets", "show", "cue.ghosts/bad", "--pipeline", str(tmp_path / "p.yaml")]
    assert cli.main(args) == 2
    assert "bad.yaml:1:16: error: param 'mode'" in capsys.readouterr().err
