"""Presets: merge order, extends, lookup order, errors with locations, list/show/save."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from engine.presets import preset_roots, shipped_root
from engine.spec import UserError

PIPE = """\
nodes:
  a: {type: toy.const, params: {value: 2}}
  s: {type: toy.scale, preset: snappy, inputs: {x: a}, params: {factor: 6}}
"""


def params_of(ws, sets=(), pipeline="p.yaml"):
    return ws.graph(pipeline, sets).nodes["s"].display_params


def test_merge_order_preset_then_params_then_set(ws):
    ws.write("presets/toy.scale/snappy.yaml", "description: d\nparams: {factor: 5, label: p}\n")
    ws.write("p.yaml", PIPE)
    assert params_of(ws) == {"factor": 6.0, "label": "p"}
    assert params_of(ws, ("s.label=cli",)) == {"factor": 6.0, "label": "cli"}
    ws.write("p.yaml", PIPE.replace(", params: {factor: 6}", ""))
    assert params_of(ws) == {"factor": 5.0, "label": "p"}


def test_extends_chain(ws):
    ws.write("presets/toy.scale/base.yaml", "params: {factor: 2, label: base}\n")
    ws.write("presets/toy.scale/snappy.yaml", "extends: base\nparams: {label: child}\n")
    ws.write("p.yaml", PIPE.replace(", params: {factor: 6}", ""))
    assert params_of(ws) == {"factor": 2.0, "label": "child"}


def _error(ws, pipeline="p.yaml") -> str:
    with pytest.raises(UserError) as info:
        ws.graph(pipeline)
    return str(info.value)


def test_extends_cycle(ws):
    ws.write("presets/toy.scale/snappy.yaml", "extends: other\nparams: {}\n")
    ws.write("presets/toy.scale/other.yaml", "params: {}\nextends: snappy\n")
    ws.write("p.yaml", PIPE)
    err = _error(ws)
    assert "preset extends cycle" in err and "snappy.yaml -> " in err
    assert "other.yaml:2:10: " in err


def test_unknown_preset_with_did_you_mean(ws):
    ws.write("presets/toy.scale/snappy.yaml", "params: {}\n")
    ws.write("p.yaml", PIPE.replace("preset: snappy", "preset: snapy"))
    assert (
        _error(ws)
        == "p.yaml:3:32: no preset 'snapy' for node type 'toy.scale' (did you mean 'snappy'?)"
    )


def test_unknown_param_in_preset_names_the_preset_file(ws):
    ws.write("presets/toy.scale/snappy.yaml", "description: x\nparams:\n  factr: 2\n")
    ws.write("p.yaml", PIPE)
    err = _error(ws)
    assert err.endswith(
        "snappy.yaml:3:3: unknown param 'factr' for node type 'toy.scale' (did you mean 'factor'?)"
    )


def test_bad_value_in_preset_points_at_the_preset_line(ws):
    ws.write("presets/toy.scale/snappy.yaml", "params:\n  label: ok\n  factor: -3\n")
    ws.write("p.yaml", PIPE.replace(", params: {factor: 6}", ""))
    err = _error(ws)
    assert (
        "snappy.yaml:3:11: node 's': param 'factor': Input should be greater than or equal to 0"
        in err
    )
    ws.write("p.yaml", PIPE)  # overridden by the node's own value: fine
    assert params_of(ws)["factor"] == 6.0


def test_bad_preset_file_keys(ws):
    ws.write("presets/toy.scale/snappy.yaml", "descripton: x\nparams: {}\n")
    ws.write("p.yaml", PIPE)
    assert "snappy.yaml:1:1: unknown key 'descripton' (did you mean 'description'?)" in _error(ws)


def test_lookup_order_pipeline_folder_then_env_then_shipped(ws, tmp_path, monkeypatch):
    env_root = tmp_path / "shared-presets"
    (env_root / "toy.scale").mkdir(parents=True)
    (env_root / "toy.scale" / "snappy.yaml").write_text("params: {label: env}\n")
    (env_root / "toy.scale" / "only_env.yaml").write_text("params: {label: only-env}\n")
    monkeypatch.setenv("CUEGRAPH_PRESETS", str(env_root))
    ws.write("p.yaml", PIPE)
    assert params_of(ws)["label"] == "env"
    ws.write("presets/toy.scale/snappy.yaml", "params: {label: local}\n")
    assert params_of(ws)["label"] == "local"
    ws.write("p.yaml", PIPE.replace("snappy", "only_env"))
    assert params_of(ws)["label"] == "only-env"
    roots = preset_roots(ws.root)
    assert roots[0] == ws.root / "presets" and roots[1] == env_root and roots[-1] == shipped_root()
    assert shipped_root() == Path(__file__).resolve().parents[2] / "pipelines" / "presets"


def test_editing_a_preset_reruns_the_node(ws):
    ws.write("presets/toy.scale/snappy.yaml", "params: {label: one}\n")
    ws.write("p.yaml", PIPE)
    assert ws.ran() == {"a", "s"}
    ws.write("presets/toy.scale/snappy.yaml", "params: {label: two}\n")
    plan = ws.plan()
    assert plan["s"].reason == "params changed: label: one -> two"


def test_cli_presets_save_list_show(cli_main, capsys, tmp_path):
    (tmp_path / "presets" / "toy.scale").mkdir(parents=True)
    (tmp_path / "presets" / "toy.scale" / "snappy.yaml").write_text(
        "description: quick\nparams: {label: p}\n"
    )
    (tmp_path / "p.yaml").write_text(PIPE)
    assert cli_main("run", "p.yaml") == 0
    assert (
        cli_main(
            "presets",
            "save",
            "p.yaml",
            "s",
            "mine",
            "--description",
            "my scale",
            "--set",
            "s.factor=7",
        )
        == 0
    )
    saved = tmp_path / "presets" / "toy.scale" / "mine.yaml"
    data = yaml.safe_load(saved.read_text())
    assert data == {"description": "my scale", "params": {"label": "p", "factor": 7.0}}
    assert cli_main("presets", "save", "p.yaml", "s", "mine") == 2
    assert "exists (use --force" in capsys.readouterr().err
    assert cli_main("presets", "save", "p.yaml", "s", "mine", "--force") == 0
    assert yaml.safe_load(saved.read_text())["params"]["factor"] == 6.0
    capsys.readouterr()
    assert cli_main("presets", "list", "toy.scale", "--pipeline", "p.yaml") == 0
    out = capsys.readouterr().out
    assert "toy.scale/snappy  quick" in out and "toy.scale/mine" in out
    assert cli_main("presets", "show", "toy.scale/snappy", "--pipeline", "p.yaml") == 0
    assert "label: p" in capsys.readouterr().out
    # a node using the saved preset instead of its params has the same key: cached
    (tmp_path / "p.yaml").write_text(
        PIPE.replace("preset: snappy", "preset: mine").replace(", params: {factor: 6}", "")
    )
    assert cli_main("run", "p.yaml", "--json", "r.json") == 0
    import json

    assert json.loads((tmp_path / "r.json").read_text())["nodes"]["s"]["status"] == "cached"
