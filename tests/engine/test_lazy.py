"""A no-op re-run loads no artifacts and imports no heavy library."""

from __future__ import annotations

import json
import subprocess

from enginetest import PYTHON, subprocess_env

DRIVER = """
import json, sys
from engine.cli import main
rc = main(sys.argv[1:])
heavy = sorted(m for m in ("cv2", "scipy", "av", "matplotlib", "networkx") if m in sys.modules)
light = sorted(m for m in ("pydantic", "yaml", "toy_nodes") if m in sys.modules)
print(json.dumps({"rc": rc, "heavy": heavy, "light": light}))
"""


def _run(tmp_path, *args, **env):
    proc = subprocess.run(
        [PYTHON, "-c", DRIVER, *args],
        cwd=tmp_path,
        env=subprocess_env(**env),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_noop_rerun_imports_no_heavy_library(tmp_path):
    (tmp_path / "p.yaml").write_text(
        "nodes:\n  h: {type: toy.heavy, params: {value: 4}}\n  s: "
        "{type: toy.scale, inputs: {x: h}}\n"
    )
    first = _run(tmp_path, "run", "-q", "p.yaml")
    assert first["rc"] == 0 and {"cv2", "scipy"} <= set(first["heavy"])
    # the full no-op path: node modules imported, nothing loaded, no heavy import
    again = _run(tmp_path, "run", "-q", "p.yaml", "--json", "r.json", CUEGRAPH_NO_FASTPATH="1")
    assert again == {"rc": 0, "heavy": [], "light": ["pydantic", "toy_nodes", "yaml"]}
    report = json.loads((tmp_path / "r.json").read_text())
    assert {v["status"] for v in report["nodes"].values()} == {"cached"}
    # the memoised no-op path does not even import the node modules
    fast = _run(tmp_path, "run", "-q", "p.yaml", "--json", "r2.json")
    assert fast == {"rc": 0, "heavy": [], "light": []}
    report2 = json.loads((tmp_path / "r2.json").read_text())
    assert {n: v["key"] for n, v in report2["nodes"].items()} == {
        n: v["key"] for n, v in report["nodes"].items()
    }
    # a downstream change loads the cached upstream artifact, still without running `h`
    third = _run(tmp_path, "run", "-q", "p.yaml", "--set", "s.factor=3")
    assert third["rc"] == 0 and third["heavy"] == []


def test_noop_run_loads_no_artifact(ws, monkeypatch):
    ws.write("p.yaml", "nodes:\n  a: {type: toy.const}\n  b: {type: toy.scale, inputs: {x: a}}\n")
    ws.run()
    loads = []
    number = ws.types.get("Number")
    import dataclasses

    ws.types._types["Number"] = dataclasses.replace(
        number, load=lambda d: loads.append(d) or number.load(d)
    )
    assert {s.status for s in ws.run().values()} == {"cached"}
    assert loads == []
    ws.run(sets=("b.factor=5",))
    assert len(loads) == 1  # `a`'s output, loaded once for `b`
    ws.write(
        "p.yaml",
        "nodes:\n  a: {type: toy.const}\n"
        + "".join(
            f"  b{i}: {{type: toy.scale, inputs: {{x: a}}, params: {{factor: {10 + i}}}}}\n"
            for i in range(3)
        ),
    )
    loads.clear()
    states = ws.run()
    assert [states[f"b{i}"].status for i in range(3)] == ["ran"] * 3
    assert len(loads) == 1  # three consumers, one load
