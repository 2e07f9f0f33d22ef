"""The no-op fast path answers only when nothing the keys depend on changed."""

from __future__ import annotations

import json
import os
import time

import pytest

from engine import cli

PIPE = """\
nodes:
  text: {type: toy.read, params: {path: in.txt}}
  n:    {type: toy.length, inputs: {text: text}}
  s:    {type: toy.scale, preset: fast, inputs: {x: n}}
  w:    {type: toy.write, inputs: {x: s}, params: {path: out/w.txt}}
"""


@pytest.fixture
def fast(cli_main, tmp_path, monkeypatch, capsys):
    """Run the CLI; returns (rc, statuses, used_fast_path)."""
    (tmp_path / "in.txt").write_text("hello")
    (tmp_path / "presets" / "toy.scale").mkdir(parents=True)
    (tmp_path / "presets" / "toy.scale" / "fast.yaml").write_text("params: {factor: 3}\n")
    (tmp_path / "p.yaml").write_text(PIPE)
    slow_calls = []
    real = cli._load_graph

    def spy(args):
        slow_calls.append(1)
        return real(args)

    monkeypatch.setattr(cli, "_load_graph", spy)

    def call(*extra: str):
        time.sleep(0.06)  # files written just before are "racy" for 50 ms
        before = len(slow_calls)
        rc = cli_main("run", "p.yaml", "--json", "r.json", *extra)
        capsys.readouterr()
        report = json.loads((tmp_path / "r.json").read_text())
        statuses = {n: v["status"] for n, v in report["nodes"].items()}
        return rc, statuses, len(slow_calls) == before

    return call


def ran(statuses):
    return {n for n, s in statuses.items() if s == "ran"}


def test_second_noop_uses_the_memo_and_reports_the_same_keys(fast, tmp_path):
    rc, st, used = fast()
    assert rc == 0 and ran(st) == {"text", "n", "s", "w"} and not used
    keys_slow = json.loads((tmp_path / "r.json").read_text())["nodes"]
    # w's output file was hashed right after it was written ("racy"): the first run waited out
    # the timestamp granularity, hashed it again and wrote the memo all the same
    rc, st, used = fast()
    assert rc == 0 and used and set(st.values()) == {"cached"}
    keys_fast = json.loads((tmp_path / "r.json").read_text())["nodes"]
    assert {n: v["key"] for n, v in keys_fast.items()} == {
        n: v["key"] for n, v in keys_slow.items()
    }


@pytest.mark.parametrize(
    "edit, expect_ran",
    [
        (
            lambda p: (p / "p.yaml").write_text(
                PIPE.replace("preset: fast", "preset: fast, params: {label: y}")
            ),
            {"s"},
        ),  # same output: w stays cached
        (lambda p: (p / "in.txt").write_text("HELLO"), {"text", "n"}),
        (lambda p: os.utime(p / "in.txt"), set()),
        (
            lambda p: (p / "presets" / "toy.scale" / "fast.yaml").write_text(
                "params: {factor: 4}\n"
            ),
            {"s", "w"},
        ),
        (lambda p: (p / "out" / "w.txt").unlink(), {"w"}),
        (lambda p: (p / "out" / "w.txt").write_text("x\n"), {"w"}),
    ],
    ids=["pipeline", "input-content", "input-touch", "preset", "output-missing", "output-changed"],
)
def test_any_change_falls_back_to_the_full_path(fast, tmp_path, edit, expect_ran):
    fast()
    fast()
    assert fast()[2]  # memo in use
    edit(tmp_path)
    rc, st, used = fast()
    assert rc == 0 and not used and ran(st) == expect_ran


def test_a_new_shadowing_preset_invalidates(fast, tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    (shared / "toy.scale").mkdir(parents=True)
    (shared / "toy.scale" / "only.yaml").write_text("params: {factor: 5}\n")
    monkeypatch.setenv("CUEGRAPH_PRESETS", str(shared))
    (tmp_path / "p.yaml").write_text(PIPE.replace("preset: fast", "preset: only"))
    fast()
    fast()
    assert fast()[2]
    (tmp_path / "presets" / "toy.scale" / "only.yaml").write_text("params: {factor: 6}\n")
    rc, st, used = fast()
    assert not used and ran(st) == {"s", "w"}


def test_env_change_and_flags_invalidate(fast, tmp_path, monkeypatch):
    fast()
    fast()
    assert fast()[2]
    rc, st, used = fast("--set", "s.factor=3")  # other flags: their own memo
    assert not used and ran(st) == set()
    assert not fast("--force", "n")[2]
    monkeypatch.setenv("CUEGRAPH_PRESETS", str(tmp_path))
    assert not fast()[2]


def test_evicted_or_rewritten_entries_invalidate(fast, tmp_path):
    fast()
    fast()
    assert fast()[2]
    key = json.loads((tmp_path / "r.json").read_text())["nodes"]["n"]["key"]
    record = tmp_path / ".cuegraph" / "cache" / "keys" / key[:2] / f"{key}.json"
    from engine.fsutil import atomic_write_bytes

    atomic_write_bytes(record, record.read_bytes())  # rewritten (e.g. by a forced run elsewhere)
    rc, st, used = fast()
    assert not used and ran(st) == set()
    assert fast()[2]
    record.unlink()
    rc, st, used = fast()
    assert not used and ran(st) == {"n"}


def test_missing_input_after_memo_is_a_user_error(fast, tmp_path, capsys):
    fast()
    fast()
    assert fast()[2]
    (tmp_path / "in.txt").unlink()
    assert cli.main(["run", "p.yaml"]) == 2
    assert "missing input file in.txt" in capsys.readouterr().err


def test_until_has_its_own_memo(fast):
    fast()
    fast()
    rc, st, used = fast("--until", "n")
    assert not used and set(st) == {"text", "n"}
    rc, st, used = fast("--until", "n")
    assert used and set(st) == {"text", "n"} and set(st.values()) == {"cached"}


def test_a_racy_file_rewritten_under_the_same_stamp_gets_no_memo(tmp_path):
    """A file hashed within its timestamp granularity of being written, then rewritten in the
    same tick (same size, mtime and inode): its stamp cannot vouch for it, and the re-hash after
    the granularity catches the new bytes."""
    from engine import fastpath
    from engine.types import hash_file

    out = tmp_path / "out.txt"
    out.write_text("abc")
    st = os.stat(out)
    stamp = [st.st_size, st.st_mtime_ns, st.st_ino]
    watch = fastpath.Watch()
    watch.file(out, stamp, hash_file(out), seen=time.time())
    memo = tmp_path / "memo.json"
    assert fastpath.write_memo(memo, tmp_path, watch, {}, [str(out)], {})  # same bytes: vouched
    memo.unlink()
    out.write_text("xyz")
    os.utime(out, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert fastpath._stamp(str(out)) == stamp
    assert not fastpath.write_memo(memo, tmp_path, watch, {}, [str(out)], {})
    assert not memo.exists()
    read = tmp_path / "read.txt"  # read but not hashed (a pipeline file): nothing to re-check
    read.write_text("abc")
    other = fastpath.Watch()
    other.file(read)
    assert not fastpath.write_memo(memo, tmp_path, other, {}, [], {})
    time.sleep(0.06)
    other.file(read)  # read again once the granularity has passed: its stamp vouches for it
    assert fastpath.write_memo(memo, tmp_path, other, {}, [], {})


def test_the_fast_path_lists_the_nodes_in_the_runs_order(fast, cli_main, capsys, monkeypatch):
    """The all-cached summary lists the nodes as the full path does (the pipeline's order: text,
    n, s, w), not in the memo file's sorted order."""

    def listed() -> list[str]:
        time.sleep(0.06)
        assert cli_main("run", "p.yaml") == 0
        out = capsys.readouterr().out
        return [line.split()[0] for line in out.splitlines() if line.split()[1:2] == ["cached"]]

    fast()
    monkeypatch.setenv("CUEGRAPH_NO_FASTPATH", "1")
    with_full_path = listed()
    monkeypatch.delenv("CUEGRAPH_NO_FASTPATH")
    assert fast()[2]
    assert with_full_path == listed() == ["text", "n", "s", "w"]


def test_gc_drops_the_memos_of_evicted_entries(fast, cli_main, tmp_path, capsys):
    """A memo naming an entry gc evicted can never answer again: gc removes it, and keeps the
    memos whose entries all stay."""
    fast()
    other = PIPE.replace("preset: fast", "params: {factor: 7}").replace("out/w.txt", "out/q.txt")
    (tmp_path / "q.yaml").write_text(other)
    time.sleep(0.06)
    assert cli_main("run", "q.yaml") == 0
    noop = tmp_path / ".cuegraph" / "cache" / "noop"
    assert len(list(noop.glob("*.json"))) == 2
    (noop / "broken.json").write_text("{")  # unreadable: removed too
    assert cli_main("cache", "gc", "--keep", "p.yaml") == 0  # q's own entries are evicted
    assert "2 stale no-op memos" in capsys.readouterr().out
    assert len(list(noop.glob("*.json"))) == 1
    assert fast()[2]  # p's memo still answers
