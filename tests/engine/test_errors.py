"""Every user error: file:line:column, one-line cause, exit 2, no traceback, cache untouched."""

from __future__ import annotations

import textwrap

import pytest

GOOD = """\
pipeline: errors
nodes:
  a: {type: toy.const, params: {value: 3}}
  b: {type: toy.scale, inputs: {x: a}, params: {factor: 2}}
  c: {type: toy.add, inputs: {a: b, b: a}}
"""


def at(text: str, token: str, nth: int = 1) -> str:
    """line:column (1-based) of the nth occurrence of token in the dedented text."""
    text = textwrap.dedent(text)
    pos = -1
    for _ in range(nth):
        pos = text.index(token, pos + 1)
    line = text.count("\n", 0, pos) + 1
    col = pos - (text.rfind("\n", 0, pos) + 1) + 1
    return f"{line}:{col}"


def check(cli_main, capsys, tmp_path, text, expected_loc, *fragments, args=()):
    (tmp_path / "p.yaml").write_text(textwrap.dedent(text))
    rc = cli_main("run", "p.yaml", *args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    if expected_loc is not None:
        lines = [ln for ln in err.splitlines() if ln.startswith(f"p.yaml:{expected_loc}: error: ")]
        assert lines, err
        for fragment in fragments:
            assert any(fragment in ln for ln in lines), err
    for fragment in fragments:
        assert fragment in err, err
    assert not (tmp_path / ".cuegraph").exists(), "the cache must stay untouched"
    return err


def test_good_pipeline_runs(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(GOOD)
    assert cli_main("run", "p.yaml") == 0
    assert (tmp_path / ".cuegraph" / "cache").is_dir()


@pytest.mark.parametrize(
    "text, loc, cause",
    [
        ("nodes:\n  a: [1, 2\n  b: 3\n", "3:4", "YAML syntax: expected ',' or ']'"),
        ("nodes:\n  a: {type: toy.const\n", "3:1", "YAML syntax"),
        ("nodes:\n\ta: 1\n", "2:1", "YAML syntax: found character '\\t'"),
    ],
)
def test_yaml_syntax(cli_main, capsys, tmp_path, text, loc, cause):
    check(cli_main, capsys, tmp_path, text, loc, cause)


def test_unknown_node_type(cli_main, capsys, tmp_path):
    text = GOOD.replace("type: toy.scale", "type: toy.scael")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "toy.scael"),
        "unknown node type 'toy.scael'",
        "did you mean 'toy.scale'?",
    )


def test_unknown_param(cli_main, capsys, tmp_path):
    text = GOOD.replace("factor: 2", "factr: 2")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "factr"),
        "unknown param 'factr'",
        "did you mean 'factor'?",
    )


def test_wrong_value_type(cli_main, capsys, tmp_path):
    text = GOOD.replace("factor: 2", "factor: lots")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "lots"),
        "param 'factor'",
        "valid number",
        "'lots'",
    )


def test_value_out_of_bounds_block_style(cli_main, capsys, tmp_path):
    text = """\
    nodes:
      a:
        type: toy.const
        params:
          value: 5000
    """
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "5000"),
        "param 'value'",
        "less than or equal to 1000",
        "5000",
    )


def test_unknown_upstream_node(cli_main, capsys, tmp_path):
    text = GOOD.replace("inputs: {x: a}", "inputs: {x: aa}")
    check(cli_main, capsys, tmp_path, text, at(text, "aa}"), "no node 'aa'", "did you mean 'a'?")


def test_unknown_upstream_port(cli_main, capsys, tmp_path):
    text = GOOD.replace("inputs: {x: a}", "inputs: {x: a.outt}")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "a.outt"),
        "has no output port 'outt'",
        "did you mean 'out'?",
    )


def test_unknown_input_port(cli_main, capsys, tmp_path):
    text = GOOD.replace("inputs: {x: a}", "inputs: {y: a}")
    check(
        cli_main, capsys, tmp_path, text, at(text, "y: a"), "has no input port 'y'", "its inputs: x"
    )


def test_port_of_multi_output_node_must_be_named(cli_main, capsys, tmp_path):
    text = GOOD + "  s: {type: toy.split, inputs: {x: c}}\n  d: {type: toy.scale, inputs: {x: s}}\n"
    check(
        cli_main, capsys, tmp_path, text, at(text, "s}}"), "'s' has outputs int, frac", "s.<port>"
    )


def test_port_type_mismatch(cli_main, capsys, tmp_path):
    text = GOOD + "  n: {type: toy.length, inputs: {text: c}}\n"
    err = check(cli_main, capsys, tmp_path, text, at(text, "c}}"), "port type mismatch")
    assert "c.out (toy.add) gives Number" in err and "n.text (toy.length) takes Text" in err


def test_missing_required_input(cli_main, capsys, tmp_path):
    text = GOOD.replace("inputs: {a: b, b: a}", "inputs: {b: a}")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "c: {"),
        "node 'c' (toy.add): missing required input 'a' (Number)",
    )


def test_optional_input_may_be_left_out(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(GOOD.replace("inputs: {a: b, b: a}", "inputs: {a: b}"))
    assert cli_main("run", "p.yaml") == 0


def test_missing_required_param(cli_main, capsys, tmp_path):
    text = "nodes:\n  r: {type: toy.read}\n"
    check(cli_main, capsys, tmp_path, text, at(text, "r: {"), "missing required param 'path'")


def test_cycle(cli_main, capsys, tmp_path):
    text = """\
    nodes:
      a: {type: toy.const}
      b: {type: toy.add, inputs: {a: a, b: d}}
      c: {type: toy.scale, inputs: {x: b}}
      d: {type: toy.scale, inputs: {x: c}}
    """
    check(cli_main, capsys, tmp_path, text, at(text, "b: {"), "cycle: b -> c -> d -> b")


def test_missing_input_file(cli_main, capsys, tmp_path):
    text = "nodes:\n  r: {type: toy.read, params: {path: data/nothere.txt}}\n"
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "data/nothere"),
        "missing input file data/nothere.txt",
    )


def test_output_path_that_cannot_be_a_file(cli_main, capsys, tmp_path):
    """An output that is a folder, or under a file, is refused before anything runs (it used to
    fail at the end, when the node's finished file was renamed into place)."""
    (tmp_path / "out" / "shot").mkdir(parents=True)
    (tmp_path / "out" / "sheet.png").write_text("not a folder")
    text = (
        "nodes:\n  a: {type: toy.const}\n"
        "  w: {type: toy.write, inputs: {x: a}, params: {path: out/shot}}\n"
    )
    check(cli_main, capsys, tmp_path, text, at(text, "out/shot"), "output out/shot is a folder")
    text = text.replace("out/shot", "out/sheet.png/w.txt")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        at(text, "out/sheet.png"),
        "output out/sheet.png/w.txt cannot be made",
        "sheet.png is a file, not a folder",
    )
    text = text.replace("out/sheet.png/w.txt", "out/w.txt")
    check(
        cli_main,
        capsys,
        tmp_path,
        text,
        None,
        "--set w.path=out/shot: output out/shot is a folder",
        args=("--set", "w.path=out/shot"),
    )
    assert (tmp_path / "out" / "sheet.png").read_text() == "not a folder"


def test_empty_paths(cli_main, capsys, tmp_path):
    """An empty output path means no file (plot.pose, plot.tracks and futurist.still default to
    it): the node runs. Before, it resolved to the pipeline's folder and the node failed writing
    its PNG there. An empty input path is an error: it would hash the whole folder."""
    (tmp_path / "p.yaml").write_text(
        "nodes:\n  a: {type: toy.const}\n  w: {type: toy.write, inputs: {x: a}, params: {path: ''}}\n"
    )
    assert cli_main("run", "p.yaml", "--json", "r.json") == 0, capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == [".cuegraph", "p.yaml", "r.json"]
    text = "nodes:\n  r: {type: toy.read, params: {path: ''}}\n"
    (tmp_path / "p.yaml").write_text(text)
    assert cli_main("run", "p.yaml") == 2
    err = capsys.readouterr().err
    where = at(text, "''")
    assert f"p.yaml:{where}: error: node 'r': param 'path': empty path" in err, err


def test_bad_node_id_and_unknown_keys(cli_main, capsys, tmp_path):
    text = "pipelin: x\nnodes:\n  a.b: {type: toy.const}\n  c: {type: toy.const, param: {}}\n"
    err = check(
        cli_main, capsys, tmp_path, text, "1:1", "unknown key 'pipelin'", "did you mean 'pipeline'?"
    )
    assert f"p.yaml:{at(text, 'a.b')}: error: bad node id 'a.b'" in err
    assert (
        f"p.yaml:{at(text, 'param:')}: error: node 'c': unknown key 'param' (did you mean "
        "'params'?)" in err
    )


def test_several_errors_are_all_reported_in_file_order(cli_main, capsys, tmp_path):
    text = GOOD.replace("factor: 2", "factr: 2").replace("type: toy.add", "type: toy.ad")
    err = check(cli_main, capsys, tmp_path, text, at(text, "factr"), "unknown param 'factr'")
    assert (
        f"p.yaml:{at(text, 'toy.ad,')}: error: node 'c': unknown node type 'toy.ad' (did you "
        "mean 'toy.add'?)" in err
    )


def test_duplicate_key(cli_main, capsys, tmp_path):
    text = GOOD + "  a: {type: toy.const}\n"
    check(cli_main, capsys, tmp_path, text, at(text, "a: {", 2), "duplicate key 'a'")


def test_not_a_mapping(cli_main, capsys, tmp_path):
    check(cli_main, capsys, tmp_path, "- a\n- b\n", "1:1", "a pipeline file is a mapping")


@pytest.mark.parametrize(
    "flag, fragment",
    [
        ("bb.factor=3", "--set bb.factor=3: no node 'bb' in p.yaml (did you mean 'b'?)"),
        (
            "b.factr=3",
            "--set b.factr=3: node 'b' (toy.scale) has no param 'factr' (did you mean 'factor'?)",
        ),
        ("b.factor=lots", "--set b.factor=lots: param 'factor': Input should be a valid number"),
        (
            "b.factor=-1",
            "--set b.factor=-1: param 'factor': Input should be greater than or equal to 0",
        ),
        ("bfactor", "--set bfactor: expected NODE.PARAM=VALUE"),
    ],
)
def test_set_errors_name_the_flag(cli_main, capsys, tmp_path, flag, fragment):
    err = check(cli_main, capsys, tmp_path, GOOD, None, fragment, args=("--set", flag))
    assert err.startswith("error: --set"), err


@pytest.mark.parametrize("flag", ["--until", "--from", "--force"])
def test_node_flags_must_name_nodes(cli_main, capsys, tmp_path, flag):
    check(
        cli_main,
        capsys,
        tmp_path,
        GOOD,
        None,
        f"{flag} bb: no node 'bb'",
        "did you mean 'b'?",
        args=(flag, "bb"),
    )


def test_missing_pipeline_file(cli_main, capsys, tmp_path):
    assert cli_main("run", "nope.yaml") == 2
    assert "nope.yaml: no such file" in capsys.readouterr().err


def test_debug_shows_traceback(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(GOOD.replace("type: toy.scale", "type: toy.scael"))
    assert cli_main("--debug", "run", "p.yaml") == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and f"p.yaml:{at(GOOD, 'toy.scale')}: error: " in err


def test_plan_reports_the_same_errors(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(GOOD.replace("factor: 2", "factor: 200"))
    assert cli_main("plan", "p.yaml") == 2
    want = at(GOOD, "2}}")
    assert f"p.yaml:{want}: error: node 'b': param 'factor'" in capsys.readouterr().err


def test_object_tags_are_refused(cli_main, capsys, tmp_path):
    text = "nodes:\n  a: !!python/object:os.system {type: toy.const}\n"
    check(cli_main, capsys, tmp_path, text, at(text, "!!python"), "tag", "not allowed")
    text = "nodes:\n  a: {type: !!python/name:os.system x}\n"
    check(cli_main, capsys, tmp_path, text, at(text, "!!python"), "YAML")


def test_plan_on_a_fresh_folder_leaves_no_cache(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(GOOD)
    assert cli_main("plan", "p.yaml") == 0
    assert "a  toy.const  run     never run" in capsys.readouterr().out
    assert not (tmp_path / ".cuegraph").exists()


def test_two_nodes_writing_one_file(cli_main, capsys, tmp_path):
    text = GOOD + (
        "  w1: {type: toy.write, inputs: {x: a}, params: {path: out/x.txt}}\n"
        "  w2: {type: toy.write, inputs: {x: b}, params: {path: out/../out/x.txt}}\n"
    )
    check(cli_main, capsys, tmp_path, text, at(text, "out/../"), "also written by node 'w1'")


def test_broken_plugin_is_a_warning_and_a_note(cli_main, capsys, tmp_path, monkeypatch):
    from engine import cli

    monkeypatch.setattr(cli, "_LOADED", False)
    monkeypatch.setattr(cli, "PLUGIN_ERRORS", [])
    monkeypatch.setenv("CUEGRAPH_NO_ENTRY_POINTS", "1")
    monkeypatch.setenv("CUEGRAPH_PLUGINS", "toy_nodes:register,no_such_plugin_module:register")
    (tmp_path / "p.yaml").write_text(GOOD)
    assert cli_main("plan", "p.yaml") == 0
    err = capsys.readouterr().err
    assert (
        "warning: plugin no_such_plugin_module:register failed to load: ModuleNotFoundError" in err
    )
    (tmp_path / "p.yaml").write_text(GOOD.replace("toy.scale", "other.scale"))
    assert cli_main("plan", "p.yaml") == 2
    assert "note: a plugin failed to load" in capsys.readouterr().err
