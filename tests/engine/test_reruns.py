"""What re-runs after each kind of edit, and the plan's reasons."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import textwrap
import time

from engine import codehash
from engine.registry import Registry

CHAIN = """\
pipeline: chain
nodes:
  text:   {type: toy.read, params: {path: data/in.txt}}
  length: {type: toy.length, inputs: {text: text}}
  scaled: {type: toy.scale, inputs: {x: length}, params: {factor: 2}}
  rounded: {type: toy.round, inputs: {x: scaled}}
  total:  {type: toy.add, inputs: {a: rounded, b: other}}
  other:  {type: toy.const, params: {value: 10}}
"""
ALL = {"text", "length", "scaled", "rounded", "total", "other"}


def setup(ws, text: str = CHAIN, extra: set[str] = frozenset()):
    ws.write("data/in.txt", "hello")
    ws.write("p.yaml", text)
    assert ws.ran() == ALL | extra


def test_noop_rerun_runs_nothing(ws):
    setup(ws)
    states = ws.run()
    assert {s.status for s in states.values()} == {"cached"}


def test_param_of_middle_node_and_set_back(ws):
    setup(ws)
    ws.write("p.yaml", CHAIN.replace("factor: 2", "factor: 3"))
    plan = ws.plan()
    assert plan["scaled"].status == "run"
    assert plan["scaled"].reason == "params changed: factor: 2.0 -> 3.0"
    assert plan["rounded"].reason == "input `x` from `scaled` re-runs"
    assert plan["other"].status == "cached" and plan["text"].status == "cached"
    assert ws.ran() == {"scaled", "rounded", "total"}
    ws.write("p.yaml", CHAIN)  # set back: the old entries are still in the cache
    assert {n for n, s in ws.plan().items() if s.status == "run"} == set()
    assert ws.ran() == set()


def test_set_flag_is_a_param_change(ws):
    setup(ws)
    assert ws.ran(sets=("scaled.factor=3",)) == {"scaled", "rounded", "total"}
    assert ws.ran(sets=("scaled.factor=3",)) == set()
    assert ws.ran() == set()


def test_touched_file_reruns_nothing(ws):
    setup(ws)
    path = ws.root / "data" / "in.txt"
    later = time.time() + 5
    os.utime(path, (later, later))
    assert ws.ran() == set()


def test_changed_file_reruns_its_dependants(ws):
    setup(ws)
    ws.write("data/in.txt", "hello world")
    plan = ws.plan()
    assert plan["text"].reason == "input file data/in.txt changed"
    assert ws.ran() == {"text", "length", "scaled", "rounded", "total"}


def test_early_cutoff_same_output_keeps_descendants_cached(ws):
    setup(ws)
    ws.write("data/in.txt", "HELLO")  # same length: `length` re-runs and yields the same bytes
    assert ws.ran() == {"text", "length"}
    ws.write("p.yaml", CHAIN.replace("factor: 2", "factor: 2.01"))  # 10.05 rounds to 10
    assert ws.ran() == {"scaled", "rounded"}
    states = ws.run()
    assert all(s.status == "cached" for s in states.values())


def test_input_changed_reason_after_partial_run(ws):
    setup(ws)
    ws.write("p.yaml", CHAIN.replace("factor: 2", "factor: 4"))
    assert ws.ran(until="scaled") == {"scaled"}
    plan = ws.plan()
    assert plan["scaled"].status == "cached"
    assert plan["rounded"].status == "run" and plan["rounded"].reason == "input `x` changed"


def test_version_bump_reruns_that_node_only_when_output_is_the_same(ws):
    setup(ws)
    old = ws.registry.get("toy.scale")
    ws.registry.add(dataclasses.replace(old, version=2))
    plan = ws.plan()
    assert plan["scaled"].reason == "version changed: 1 -> 2"
    assert ws.ran() == {"scaled"}  # same bytes out: early cut-off below


def _toy_package(root, helper_body: str):
    pkg = root / "toypkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("from toypkg import other  # noqa\n")
    (pkg / "helper.py").write_text(textwrap.dedent(helper_body))
    (pkg / "other.py").write_text("X = 1\n")
    (pkg / "unused.py").write_text("Y = 1\n")
    (pkg / "mynode.py").write_text(
        textwrap.dedent("""\
        from pydantic import BaseModel

        from engine.registry import node
        from toypkg.helper import twice


        class P(BaseModel):
            pass


        def register(registry):
            @node("toypkg.twice", version=1, params=P, inputs={"x": "Number"},
                  outputs={"out": "Number"}, registry=registry)
            def run(ctx, params, x):
                from . import other  # a relative import inside a function counts too

                return {"out": twice(x) + other.X - 1}
        """)
    )
    return pkg


def test_code_change_in_module_or_shared_helper_reruns(ws, tmp_path, monkeypatch):
    code_root = tmp_path / "code"
    code_root.mkdir()
    _toy_package(code_root, "def twice(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(code_root))
    for name in [m for m in sys.modules if m.startswith("toypkg")]:
        monkeypatch.delitem(sys.modules, name)
    import toypkg.mynode

    codehash.clear_cache()
    toypkg.mynode.register(ws.registry)
    files = {os.path.basename(f) for f in codehash.source_files("toypkg.mynode")}
    assert files == {"mynode.py", "helper.py", "other.py"}  # not unused.py, not __init__.py
    pipeline = (
        CHAIN
        + "  twice: {type: toypkg.twice, inputs: {x: other}}\n"
        + "  after: {type: toy.scale, inputs: {x: twice}}\n"
    )
    setup(ws, pipeline, {"twice", "after"})
    assert ws.ran() == set()

    (code_root / "toypkg" / "unused.py").write_text("Y = 2\n")  # not imported: nothing re-runs
    codehash.clear_cache()
    assert ws.ran() == set()

    (code_root / "toypkg" / "helper.py").write_text("def twice(x):\n    return x + x\n")
    codehash.clear_cache()
    plan = ws.plan()
    assert plan["twice"].reason == "code changed"
    assert plan["after"].reason == "input `x` from `twice` re-runs"
    assert ws.ran() == {"twice"}  # same result: `after` stays cached

    (code_root / "toypkg" / "mynode.py").write_text(
        (code_root / "toypkg" / "mynode.py").read_text() + "\n# edited\n"
    )
    codehash.clear_cache()
    assert ws.ran() == {"twice"}


def test_source_scans_are_kept_across_runs(tmp_path, monkeypatch):
    """With the scan memo a later process hashes a node module without parsing its sources; a
    file edited since (a new stamp) is parsed again, and the hash follows the edit."""
    import ast

    code_root = tmp_path / "code"
    code_root.mkdir()
    pkg = _toy_package(code_root, "def twice(x):\n    return 2 * x\n")
    old = time.time() - 10  # older than the 2 s in which a file's stamp cannot vouch for it
    for f in pkg.iterdir():
        os.utime(f, (old, old))
    monkeypatch.syspath_prepend(str(code_root))
    for name in [m for m in sys.modules if m.startswith("toypkg")]:
        monkeypatch.delitem(sys.modules, name)
    import toypkg.mynode  # noqa: F401

    memo = tmp_path / "codescan.json"
    codehash.clear_cache()
    codehash.use_scan_memo(memo)
    first = codehash.code_hash("toypkg.mynode")
    codehash.save_scan_memo()
    assert len(json.loads(memo.read_text())) == 3  # mynode, helper, other

    parsed: list[str] = []
    real_parse = ast.parse
    monkeypatch.setattr(
        ast,
        "parse",
        lambda src, filename="", **k: parsed.append(filename) or real_parse(src, filename, **k),
    )
    codehash.clear_cache()  # as a new process
    codehash.use_scan_memo(memo)
    assert codehash.code_hash("toypkg.mynode") == first and parsed == []
    codehash.save_scan_memo()

    (pkg / "helper.py").write_text("def twice(x):\n    return x + x\n")
    codehash.clear_cache()
    codehash.use_scan_memo(memo)
    assert codehash.code_hash("toypkg.mynode") != first
    assert [os.path.basename(f) for f in parsed] == ["helper.py"]
    codehash.save_scan_memo()
    codehash.clear_cache()


def test_never_run_and_forced_reasons(ws):
    ws.write("data/in.txt", "hello")
    ws.write("p.yaml", CHAIN)
    plan = ws.plan()
    assert plan["text"].reason == "never run" and plan["other"].reason == "never run"
    ws.run()
    plan = ws.plan(force=("scaled",))
    assert plan["scaled"].reason == "forced (--force scaled)"
    assert plan["rounded"].reason == "input `x` from `scaled` re-runs"


def test_renamed_node_id_is_still_cached(ws):
    setup(ws)
    ws.write("p.yaml", CHAIN.replace("other:  {", "ten: {").replace("b: other", "b: ten"))
    assert ws.ran() == set()


def test_registry_injection_keeps_default_registry_clean(ws):
    from engine.registry import REGISTRY

    assert isinstance(ws.registry, Registry) and ws.registry is not REGISTRY
