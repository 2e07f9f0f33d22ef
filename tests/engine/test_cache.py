"""The store: corruption, verify, gc, SIGKILL mid-write, concurrent runs, atomic writes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pytest
from enginetest import PYTHON, run_cli, subprocess_env

from engine import cache as cache_mod
from engine.fsutil import atomic_output, atomic_write_bytes

CHAIN = """\
nodes:
  a: {type: toy.const, params: {value: 2}}
  b: {type: toy.scale, inputs: {x: a}, params: {factor: 3}}
  c: {type: toy.scale, inputs: {x: b}, params: {factor: 0.5}}
"""


def _object_file(ws, digest: str):
    return ws.cache.object_dir(digest) / "value.json"


def test_layout_objects_and_records(ws):
    ws.write("p.yaml", CHAIN)
    states = ws.run()
    b = states["b"]
    record = json.loads(ws.cache.key_file(b.key).read_text())
    assert record["node_type"] == "toy.scale"
    assert record["outputs"] == {"out": {"type": "Number", "hash": b.outputs["out"]}}
    assert record["params"] == {"factor": 3.0, "label": "x"}
    assert _object_file(ws, b.outputs["out"]).read_text() == "6.0"
    assert not list(ws.cache.tmp.iterdir())  # scratch folders and temp objects are gone


def test_corrupt_object_is_reported_dropped_and_recomputed(ws, capsys):
    ws.write("p.yaml", CHAIN)
    states = ws.run()
    digest = states["b"].outputs["out"]
    _object_file(ws, digest).write_text("9.0")  # same size, different bytes
    from engine.scheduler import Executor, Options, Progress

    messages = []

    class Capture(Progress):
        def warn(self, text):
            messages.append(text)

    graph = ws.graph(sets=("c.factor=10",))
    states = Executor(graph, ws.cache, ws.registry, ws.types, Options(), Capture(quiet=True)).run()
    assert states["b"].status == "ran" and "corrupt" in states["b"].reason
    assert states["c"].status == "ran"
    assert any("corrupt" in m and "`b`" in m for m in messages), messages
    assert (
        _object_file(ws, states["c"].outputs["out"]).read_text() == "60.0"
    )  # not 90: never served
    assert _object_file(ws, digest).read_text() == "6.0"  # recomputed object
    assert cache_mod.verify(ws.cache, log=lambda m: None)["corrupt"] == 0


def test_verify_drops_corrupt_objects_and_their_entries(ws):
    ws.write("p.yaml", CHAIN)
    states = ws.run()
    digest = states["a"].outputs["out"]
    _object_file(ws, digest).write_text("2.5")
    logs = []
    result = cache_mod.verify(ws.cache, log=logs.append)
    assert result["corrupt"] == 1 and result["dropped_records"] == 1
    assert any(digest[:16] in line for line in logs)
    assert not ws.cache.object_dir(digest).exists()
    plan = ws.plan()
    assert plan["a"].status == "run" and plan["a"].reason == "no cache entry (evicted or dropped)"
    assert ws.ran() == {"a"}
    assert cache_mod.verify(ws.cache, log=logs.append)["corrupt"] == 0


def test_missing_object_means_not_cached(ws):
    ws.write("p.yaml", CHAIN)
    states = ws.run()
    ws.cache.drop_object(states["c"].outputs["out"])
    assert ws.plan()["c"].reason == "cached output missing"
    assert ws.ran() == {"c"}


def test_gc_keep_and_max_size(ws):
    ws.write("p.yaml", CHAIN)
    ws.write("q.yaml", "nodes:\n  z: {type: toy.const, params: {value: 99}}\n")
    ws.run("p.yaml")
    ws.run("q.yaml")
    keep = {s.key for s in ws.plan("p.yaml").values()}
    result = cache_mod.gc(ws.cache, keep_keys=keep, log=lambda m: None)
    assert result["evicted"] == 1
    assert ws.ran("p.yaml") == set() and ws.ran("q.yaml") == {"z"}
    # LRU under a cap: blobs of 100 kB, used at different times
    ws.write(
        "b.yaml",
        "nodes:\n"
        + "".join(
            f"  b{i}: {{type: toy.blob, params: {{size: 100000, seconds: 0, }}}}\n".replace(
                "size: 100000", f"size: {100000 + i}"
            )
            for i in range(3)
        ),
    )
    states = ws.run("b.yaml")
    for i, nid in enumerate(["b1", "b0", "b2"]):  # b1 least recently used
        t = time.time() - 100 + i
        os.utime(ws.cache.key_file(states[nid].key), (t, t))
    result = cache_mod.gc(ws.cache, max_size=250_000, log=lambda m: None)
    assert result["evicted"] == 1 and result["bytes"] <= 250_000
    plan = ws.plan("b.yaml")
    assert {n for n, s in plan.items() if s.status == "run"} == {"b1"}


def test_cli_cache_commands(cli_main, capsys, tmp_path):
    (tmp_path / "p.yaml").write_text(CHAIN)
    assert cli_main("run", "p.yaml") == 0
    capsys.readouterr()
    assert cli_main("cache", "info", "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert (
        info["entries"] == 3
        and info["objects"] == 3
        and info["by_node_type"] == {"toy.const": 1, "toy.scale": 2}
    )
    assert cli_main("cache", "verify") == 0
    assert "0 corrupt" in capsys.readouterr().out
    assert cli_main("cache", "gc", "--keep", "p.yaml") == 0
    assert "evicted 0 entries" in capsys.readouterr().out
    assert cli_main("cache", "gc", "--max-size", "0") == 0
    assert "evicted 3 entries" in capsys.readouterr().out
    assert cli_main("cache", "gc", "--max-size", "lots") == 2


def _wait_for(path, timeout=20.0):
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} never appeared")
        time.sleep(0.02)


@pytest.mark.parametrize("stage", ["object", "record"])
def test_sigkill_mid_write_leaves_no_partial_entry(tmp_path, stage):
    (tmp_path / "p.yaml").write_text(
        "nodes:\n  big: {type: toy.blob, params: {size: 4000000, seconds: 0.6}}\n"
        "  n: {type: toy.const}\n  s: {type: toy.scale, inputs: {x: n}}\n"
    )
    marker = tmp_path / "marker"
    env = subprocess_env(CUEGRAPH_TEST_PAUSE=f"{stage}:30", CUEGRAPH_TEST_PAUSE_MARKER=str(marker))
    env["TOY_BLOB_MARKER"] = str(tmp_path / "blob-started")
    proc = subprocess.Popen(
        [PYTHON, "-m", "engine.cli", "run", "p.yaml"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        if stage == "object":
            _wait_for(tmp_path / "blob-started")
            time.sleep(0.3)  # the codec is half-way through writing 4 MB
        else:
            _wait_for(marker)  # objects stored, record not yet written
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    cache = cache_mod.Cache(tmp_path / ".cuegraph" / "cache")
    assert list(cache.iter_records()) == []  # nothing half-done is visible as an entry
    rerun = run_cli(["run", "p.yaml", "--json", "r.json"], tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["nodes"]["big"]["status"] == "ran"
    verify = run_cli(["cache", "verify"], tmp_path)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert "0 corrupt, 0 entries dropped" in verify.stdout
    again = run_cli(["run", "p.yaml", "--json", "r.json"], tmp_path)
    assert again.returncode == 0
    assert {
        v["status"] for v in json.loads((tmp_path / "r.json").read_text())["nodes"].values()
    } == {"cached"}


def test_two_concurrent_runs_both_succeed_and_agree(tmp_path):
    (tmp_path / "p.yaml").write_text(
        "nodes:\n  a: {type: toy.const}\n"
        "  s1: {type: toy.sleep, inputs: {x: a}, params: {seconds: 0.4, tag: one}}\n"
        "  s2: {type: toy.sleep, inputs: {x: s1}, params: {seconds: 0.4, tag: two}}\n"
        "  t: {type: toy.scale, inputs: {x: s2}}\n"
    )
    procs = [
        subprocess.Popen(
            [PYTHON, "-m", "engine.cli", "run", "p.yaml", "--json", f"r{i}.json"],
            cwd=tmp_path,
            env=subprocess_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for i in range(2)
    ]
    for p in procs:
        out, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
    reports = [json.loads((tmp_path / f"r{i}.json").read_text()) for i in range(2)]
    keys = [{n: v["key"] for n, v in r["nodes"].items()} for r in reports]
    outs = [{n: v["outputs"] for n, v in r["nodes"].items()} for r in reports]
    assert keys[0] == keys[1] and outs[0] == outs[1]
    for nid in ("a", "s1", "s2", "t"):  # each node computed exactly once across both runs
        statuses = sorted(r["nodes"][nid]["status"] for r in reports)
        assert statuses == ["cached", "ran"], (nid, statuses)
    verify = run_cli(["cache", "verify"], tmp_path)
    assert verify.returncode == 0 and "0 corrupt" in verify.stdout


def test_atomic_output_success_and_failure(tmp_path):
    target = tmp_path / "deep" / "out.mp4"
    with atomic_output(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".mp4" and not target.exists()
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("encoder died")
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.mp4"]
    folder = tmp_path / "frames"
    with atomic_output(folder) as tmp:
        tmp.mkdir()
        (tmp / "0001.png").write_bytes(b"x")
    assert (folder / "0001.png").read_bytes() == b"x"
    atomic_write_bytes(tmp_path / "a" / "b.bin", b"data")
    assert (tmp_path / "a" / "b.bin").read_bytes() == b"data"


def test_file_hash_memo(tmp_path):
    cache = cache_mod.Cache(tmp_path / "cache")
    data = tmp_path / "big.bin"
    data.write_bytes(b"x" * 1000)
    old = time.time() - 60
    os.utime(data, (old, old))
    hasher = cache_mod.FileHasher(cache)
    first = hasher.hash_path(data)
    hasher.save()
    memo = json.loads((cache.root / "memo.json").read_text())
    assert memo[str(data)][3] == first.split(":")[1]
    # a memo hit does not read the file: poison the memo to prove it
    memo[str(data)][3] = "f" * 64
    (cache.root / "memo.json").write_text(json.dumps(memo))
    assert cache_mod.FileHasher(cache).hash_path(data) == "file:" + "f" * 64
    os.utime(data, (old + 1, old + 1))  # touched: re-hashed, same content
    assert cache_mod.FileHasher(cache).hash_path(data) == first
    folder = tmp_path / "frames"
    folder.mkdir()
    (folder / "1.png").write_bytes(b"a")
    h1 = cache_mod.FileHasher(cache).hash_path(folder)
    (folder / "2.png").write_bytes(b"b")
    assert h1.startswith("dir:") and cache_mod.FileHasher(cache).hash_path(folder) != h1


def test_parse_size():
    assert cache_mod.parse_size("2G") == 2 << 30
    assert cache_mod.parse_size("500MiB") == 500 << 20
    assert cache_mod.parse_size("1024") == 1024
    with pytest.raises(ValueError):
        cache_mod.parse_size("lots")
