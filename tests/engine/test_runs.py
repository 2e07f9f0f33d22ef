"""Partial runs, failures, parallel runs, the JSON report and output files."""

from __future__ import annotations

import json

DIAMOND = """\
pipeline: diamond
nodes:
  a:    {type: toy.const, params: {value: 2}}
  left: {type: toy.scale, inputs: {x: a}, params: {factor: 3}}
  right: {type: toy.scale, inputs: {x: a}, params: {factor: 5}}
  join: {type: toy.add, inputs: {a: left, b: right}}
  tail: {type: toy.scale, inputs: {x: join}}
  solo: {type: toy.const, params: {value: 7}}
"""


def test_until_runs_only_what_the_node_needs(ws):
    ws.write("p.yaml", DIAMOND)
    states = ws.run(until="left")
    assert set(states) == {"a", "left"}
    assert {s.status for s in states.values()} == {"ran"}
    assert ws.ran() == {"right", "join", "tail", "solo"}


def test_from_forces_the_node_and_everything_below(ws):
    ws.write("p.yaml", DIAMOND)
    ws.run()
    plan = ws.plan(from_="left")
    assert {n for n, s in plan.items() if s.status == "run"} == {"left", "join", "tail"}
    assert plan["left"].reason == "forced (--from left)"
    assert ws.ran(from_="left") == {"left", "join", "tail"}


def test_force_reruns_one_node(ws):
    ws.write("p.yaml", DIAMOND)
    ws.run()
    states = ws.run(force=("right",))
    assert {n for n, s in states.items() if s.status == "ran"} == {"right"}  # same output: cut-off
    assert states["right"].reason == "forced (--force right)"


def test_failing_node_stops_only_its_descendants(ws):
    ws.write(
        "p.yaml",
        DIAMOND.replace(
            "type: toy.scale, inputs: {x: a}, params: {factor: 3}", "type: toy.fail, inputs: {x: a}"
        ),
    )
    states = ws.run()
    status = {n: s.status for n, s in states.items()}
    assert status == {
        "a": "ran",
        "left": "failed",
        "right": "ran",
        "join": "skipped",
        "tail": "skipped",
        "solo": "ran",
    }
    assert states["left"].error == "input 2.0 is not acceptable"
    assert "upstream `left`" in states["join"].reason
    assert ws.plan()["left"].reason == "failed last time: input 2.0 is not acceptable"
    # what succeeded stays cached
    states = ws.run()
    assert {n: s.status for n, s in states.items() if s.status == "cached"}.keys() == {
        "a",
        "right",
        "solo",
    }


def test_parallel_jobs_give_the_same_results(ws, tmp_path):
    text = DIAMOND + (
        "  slow1: {type: toy.sleep, inputs: {x: left}, params: {seconds: 0.3, tag: s1}}\n"
        "  slow2: {type: toy.sleep, inputs: {x: right}, params: {seconds: 0.3, tag: s2}}\n"
    )
    ws.write("p.yaml", text)
    import toy_nodes

    def overlap() -> bool:
        (_, s1, e1), (_, s2, e2) = toy_nodes.SLEEPS[-2:]
        return s1 < e2 and s2 < e1

    one = ws.run(jobs=1)
    assert not overlap()
    from engine.cache import Cache

    ws.cache = Cache(tmp_path / "cache2")
    two = ws.run(jobs=2)
    assert overlap()  # the two independent branches ran at the same time
    assert {n: (s.status, s.key, s.outputs) for n, s in one.items()} == {
        n: (s.status, s.key, s.outputs) for n, s in two.items()
    }
    assert {s.status for s in ws.run(jobs=2).values()} == {"cached"}


def test_parallel_failure_stops_only_descendants(ws):
    ws.write(
        "p.yaml",
        DIAMOND.replace(
            "type: toy.scale, inputs: {x: a}, params: {factor: 3}",
            "type: toy.fail, inputs: {x: a}, params: {crash: true}",
        ),
    )
    states = ws.run(jobs=3)
    assert {n: s.status for n, s in states.items()} == {
        "a": "ran",
        "left": "failed",
        "right": "ran",
        "join": "skipped",
        "tail": "skipped",
        "solo": "ran",
    }
    assert states["left"].error == "RuntimeError: boom"


def test_list_port_and_multi_output(ws):
    ws.write(
        "p.yaml",
        """\
    nodes:
      a: {type: toy.const, params: {value: 2.5}}
      s: {type: toy.split, inputs: {x: a}}
      t: {type: toy.sum, inputs: {xs: [s.int, s.frac, a]}}
      u: {type: toy.sum, inputs: {xs: a}}
    """,
    )
    states = ws.run()
    from engine.scheduler import Executor

    assert states["t"].status == "ran"
    graph = ws.graph()
    ex = Executor(graph, ws.cache, ws.registry, ws.types)
    assert ex._load("Number", states["t"].outputs["out"], verify=True) == 5.0
    assert ex._load("Number", states["u"].outputs["out"], verify=True) == 2.5


def test_output_file_missing_or_changed_reruns(ws):
    ws.write(
        "p.yaml",
        """\
    nodes:
      a: {type: toy.const, params: {value: 4}}
      w: {type: toy.write, inputs: {x: a}, params: {path: out/four.txt}}
    """,
    )
    assert ws.ran() == {"a", "w"}
    out = ws.root / "out" / "four.txt"
    assert out.read_text() == "4.0\n"
    assert ws.ran() == set()
    out.unlink()
    plan = ws.plan()
    assert plan["w"].reason == "output file out/four.txt missing"
    assert ws.ran() == {"w"}
    assert out.read_text() == "4.0\n"
    out.write_text("tampered\n")
    assert ws.plan()["w"].reason == "output file out/four.txt changed since it was written"
    assert ws.ran() == {"w"} and out.read_text() == "4.0\n"
    assert not [p for p in out.parent.iterdir() if p.name != "four.txt"]  # no temp leftovers


def test_cli_run_report_summary_and_resume_hint(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(
        DIAMOND.replace(
            "type: toy.scale, inputs: {x: a}, params: {factor: 3}", "type: toy.fail, inputs: {x: a}"
        )
    )
    rc = cli_main("run", "p.yaml", "--set", "solo.value=8", "--force", "a", "--json", "r.json")
    captured = capsys.readouterr()
    assert rc == 1
    report = json.loads((tmp_path / "r.json").read_text())
    assert set(report) >= {"pipeline", "ok", "seconds", "nodes"}
    assert report["ok"] is False and report["pipeline"] == "p.yaml"
    assert isinstance(report["seconds"], float)
    assert {n: v["status"] for n, v in report["nodes"].items()} == {
        "a": "ran",
        "left": "failed",
        "right": "ran",
        "join": "skipped",
        "tail": "skipped",
        "solo": "ran",
    }
    for entry in report["nodes"].values():
        assert set(entry) >= {"status", "seconds", "key", "reason"}
        assert isinstance(entry["seconds"], float)
    assert len(report["nodes"]["a"]["key"]) == 64
    assert report["nodes"]["join"]["key"] is None
    err = captured.err
    assert "node `left` (toy.fail) failed: input 2.0 is not acceptable" in err
    assert (
        "cuegraph run p.yaml --set solo.value=8" in err and "--force" not in err.split("resume")[-1]
    )
    lines = {line.split()[0]: line.split()[1] for line in captured.out.splitlines()}
    assert lines == {
        "a": "ran",
        "left": "failed",
        "right": "ran",
        "join": "skipped",
        "tail": "skipped",
        "solo": "ran",
    }
    # resume after fixing: only the failed part runs
    (tmp_path / "p.yaml").write_text(DIAMOND)
    assert cli_main("run", "p.yaml", "--set", "solo.value=8", "--json", "r.json") == 0
    report = json.loads((tmp_path / "r.json").read_text())
    assert {n for n, v in report["nodes"].items() if v["status"] == "ran"} == {
        "left",
        "join",
        "tail",
    }
    assert report["ok"] is True


def test_cli_plan_and_graph(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(DIAMOND)
    assert cli_main("run", "p.yaml", "--until", "join") == 0
    capsys.readouterr()
    assert cli_main("plan", "p.yaml", "--set", "right.factor=6") == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split(None, 3)[2:] for line in out.splitlines()[:-1]}
    assert rows["a"] == ["cached"]
    assert rows["right"] == ["run", "params changed: factor: 5.0 -> 6.0"]
    assert rows["join"] == ["run", "input `b` from `right` re-runs"]
    assert rows["tail"] == ["run", "input `x` from `join` re-runs"]
    assert rows["solo"] == ["run", "never run"]
    assert cli_main("graph", "p.yaml", "--format", "mermaid") == 0
    text = capsys.readouterr().out
    assert text.startswith("flowchart LR") and "n_a -->|out → x| n_left" in text
    assert cli_main("graph", "p.yaml", "--format", "dot") == 0
    text = capsys.readouterr().out
    assert text.startswith('digraph "diamond"') and '"left" -> "join" [label="out -> a"];' in text


def test_to_networkx(ws):
    ws.write("p.yaml", DIAMOND)
    g = ws.graph().to_networkx()
    assert set(g.predecessors("join")) == {"left", "right"}


def test_progress_bar_on_a_terminal_and_plain_lines_otherwise(monkeypatch):
    import io

    from engine import scheduler

    clock = [100.0]
    monkeypatch.setattr(scheduler.time, "monotonic", lambda: clock[0])
    tty, log = io.StringIO(), io.StringIO()
    bar = scheduler.Progress(tty, tty=True)
    plain = scheduler.Progress(log, tty=False)
    for p in (bar, plain):
        p.start("track")
    for i in range(1, 101):
        clock[0] += 0.05  # 5 s in all
        bar.update("track", i, 100, "frames")
        plain.update("track", i, 100, "frames")
    bar.done("track")
    assert "\r\x1b[Ktrack: [" in tty.getvalue() and "100% 100/100 frames" in tty.getvalue()
    assert tty.getvalue().endswith("\r\x1b[K")  # the bar line is cleared when the node ends
    lines = log.getvalue().splitlines()
    assert 2 <= len(lines) <= 3  # throttled: one line per 2 s, none in the first second
    assert all(line.startswith("track: ") and "%" in line for line in lines)
    quick = io.StringIO()
    q = scheduler.Progress(quick, tty=False)
    q.start("fast")
    q.update("fast", 1, 1, "done")  # a node that finishes at once prints nothing
    assert quick.getvalue() == ""
