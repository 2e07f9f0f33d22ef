"""`cuegraph schema` validates toy pipelines with jsonschema; `cuegraph nodes --json`."""

from __future__ import annotations

import json

import jsonschema
import pytest
import yaml

from engine.schema import nodes_json, pipeline_schema

GOOD = [
    """\
    pipeline: one
    nodes:
      a: {type: toy.const, params: {value: 3}}
      b: {type: toy.scale, inputs: {x: a}, params: {factor: 2, label: y}}
      s: {type: toy.split, inputs: {x: b}}
      t: {type: toy.sum, inputs: {xs: [s.int, s.frac]}}
      c: {type: toy.add, inputs: {a: t}}
    """,
    """\
    nodes:
      r: {type: toy.read, params: {path: in.txt}}
      w: {type: toy.read, preset: mine}
    """,
]
BAD = [
    ("nodes:\n  a: {type: toy.cnst}\n", "toy.cnst"),
    ("nodes:\n  a: {type: toy.const, params: {valu: 3}}\n", "valu"),
    ("nodes:\n  a: {type: toy.const, params: {value: lots}}\n", "lots"),
    ("nodes:\n  a: {type: toy.const, params: {value: 5000}}\n", "5000"),
    ("nodes:\n  b: {type: toy.scale, inputs: {y: a}}\n", "y"),
    ("nodes:\n  b: {type: toy.scale}\n", "inputs"),
    ("nodes:\n  r: {type: toy.read}\n", "params"),
    ("nodes:\n  a: {type: toy.const, parms: {}}\n", "parms"),
    ("nodez: {}\n", "nodez"),
    ("nodes:\n  a.b: {type: toy.const}\n", "a.b"),
]


@pytest.fixture
def validator(ws):
    schema = pipeline_schema(ws.registry)
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


@pytest.mark.parametrize("text", GOOD)
def test_good_pipelines_validate(validator, text):
    import textwrap

    errors = list(validator.iter_errors(yaml.safe_load(textwrap.dedent(text))))
    assert errors == []


@pytest.mark.parametrize("text, culprit", BAD)
def test_wrong_pipelines_are_rejected(validator, text, culprit):
    errors = list(validator.iter_errors(yaml.safe_load(text)))
    assert errors, text


def test_cli_schema_and_nodes_json(cli_main, capsys, tmp_path):
    assert cli_main("schema", "-o", "schema.json") == 0
    schema = json.loads((tmp_path / "schema.json").read_text())
    jsonschema.Draft7Validator.check_schema(schema)
    assert "toy.const" in schema["definitions"]["node"]["properties"]["type"]["enum"]
    capsys.readouterr()
    assert cli_main("nodes", "--json") == 0
    data = json.loads(capsys.readouterr().out)
    scale = data["toy.scale"]
    assert scale["version"] == 1
    assert scale["inputs"] == {"x": "Number"} and scale["outputs"] == {"out": "Number"}
    assert scale["params"]["properties"]["factor"]["maximum"] == 100
    assert scale["params"]["properties"]["factor"]["description"] == "multiplier"
    assert cli_main("nodes") == 0
    out = capsys.readouterr().out
    assert "toy.scale v1  (x: Number) -> (out: Number)" in out
    assert "toy.add v1  (a: Number, b: Number?) -> (out: Number)" in out


def test_nodes_json_from_registry(ws):
    data = nodes_json(ws.registry)
    assert set(data) == set(ws.registry.ids())
    assert data["toy.const"]["params"]["properties"]["value"]["unit"] == "1"
