"""``cuegraph batch``: many pipelines at once on a local Dask cluster, sharing one cache."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import socket
import textwrap
from pathlib import Path

from enginetest import HERE, REPO, run_cli

# two shots that track the same clip the same way (the shared `slow` step) and then differ
SHOT_A = """\
nodes:
  clip: {type: toy.const, params: {value: 2}}
  slow: {type: toy.sleep, params: {seconds: 2.0}, inputs: {x: clip}}
  save: {type: toy.write, params: {path: out/a.txt}, inputs: {x: slow}}
"""
SHOT_B = """\
nodes:
  clip: {type: toy.const, params: {value: 2}}
  slow: {type: toy.sleep, params: {seconds: 2.0}, inputs: {x: clip}}
  check: {type: toy.fail, params: {fail: true}, inputs: {x: slow}}
  save: {type: toy.write, params: {path: out/b.txt}, inputs: {x: check}}
"""
SHOT_CRASH = """\
nodes:
  clip: {type: toy.const, params: {value: 3}}
  bug: {type: toy.fail, params: {fail: false, crash: true}, inputs: {x: clip}}
"""


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def test_batch_computes_shared_work_once_and_keeps_failures_apart(tmp_path):
    for name, text in (("a.yaml", SHOT_A), ("b.yaml", SHOT_B), ("crash.yaml", SHOT_CRASH)):
        write(tmp_path, name, text)
    with socket.socket() as dashboard:  # another Dask scheduler's default HTTP port, if free
        with contextlib.suppress(OSError):
            dashboard.bind(("127.0.0.1", 8787))
            dashboard.listen()
        proc = run_cli(
            ["batch", "a.yaml", "b.yaml", "crash.yaml", "--workers", "2", "--json", "batch.json"],
            tmp_path,
            timeout=120,
        )
    assert proc.returncode == 1, proc.stderr
    report = json.loads((tmp_path / "batch.json").read_text())
    runs = {r["pipeline"]: r for r in report["pipelines"]}
    assert list(runs) == ["a.yaml", "b.yaml", "crash.yaml"]
    assert [runs[p]["exit"] for p in runs] == [0, 1, 1]
    assert not report["ok"]
    # the two ran at once: the shared step ran in one, and the other waited for its result
    slow = {
        runs[p]["nodes"]["slow"]["status"]: runs[p]["nodes"]["slow"] for p in ("a.yaml", "b.yaml")
    }
    assert sorted(slow) == ["cached", "ran"]
    assert slow["cached"]["reason"] == "computed by another run meanwhile"
    assert runs["a.yaml"]["nodes"]["slow"]["key"] == runs["b.yaml"]["nodes"]["slow"]["key"]
    # a failure stops only its own pipeline, and says which node and why
    assert (tmp_path / "out" / "a.txt").read_text() == "2.0\n"
    assert not (tmp_path / "out" / "b.txt").exists()
    assert runs["b.yaml"]["nodes"]["check"]["status"] == "failed"
    assert runs["b.yaml"]["nodes"]["save"]["status"] == "skipped"
    assert "error: node `check` (toy.fail) failed: input 2.0 is not acceptable" in proc.stdout
    assert "RuntimeError: boom" in proc.stdout  # a crashing node shows its traceback
    assert not any("resume with" in line for r in runs.values() for line in r["messages"])
    assert "2 of 3 pipelines failed: b.yaml, crash.yaml" in proc.stderr
    assert "cuegraph run b.yaml" in proc.stderr
    assert "heartbeat" not in proc.stderr  # the cluster's shutdown stays quiet
    assert "already in use" not in proc.stderr  # its HTTP server takes any free loopback port

    again = run_cli(
        ["batch", "a.yaml", "b.yaml", "--workers", "2", "--json", "again.json"], tmp_path
    )
    assert again.returncode == 1
    rerun = {
        r["pipeline"]: r for r in json.loads((tmp_path / "again.json").read_text())["pipelines"]
    }
    assert {n["status"] for n in rerun["a.yaml"]["nodes"].values()} == {"cached"}
    assert rerun["b.yaml"]["nodes"]["slow"]["status"] == "cached"
    assert rerun["b.yaml"]["nodes"]["check"]["status"] == "failed"


def test_batch_refuses_pipelines_that_race_on_files_before_running_any(tmp_path):
    write(tmp_path, "a.yaml", SHOT_A)
    write(tmp_path, "a_copy.yaml", SHOT_A)  # writes out/a.txt too
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "a.txt").write_text("from last week\n")
    write(tmp_path, "reader.yaml", "nodes:\n  take: {type: toy.read, params: {path: out/a.txt}}\n")
    write(tmp_path, "typo.yaml", "nodes:\n  clip: {type: toy.konst}\n")
    proc = run_cli(
        ["batch", "a.yaml", "a_copy.yaml", "./a.yaml", "reader.yaml", "typo.yaml"], tmp_path
    )
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert "error: ./a.yaml: listed twice (as a.yaml)" in lines
    assert any(
        line.startswith("a_copy.yaml:4:42: error: node 'save': param 'path':")
        and "also written by node 'save' of a.yaml" in line
        for line in lines
    ), proc.stderr
    assert any(
        line.startswith("reader.yaml:2:41: error: node 'take': param 'path':")
        and "which node 'save' of a.yaml writes in the same batch" in line
        for line in lines
    ), proc.stderr
    assert any(line.startswith("typo.yaml:2:16: error:") for line in lines), proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / ".cuegraph").exists()  # nothing ran, no cache made
    assert (tmp_path / "out" / "a.txt").read_text() == "from last week\n"


def test_batch_says_how_to_install_dask_when_it_is_missing(tmp_path):
    shadow = tmp_path / "shadow" / "distributed"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError('not installed here')\n")
    write(tmp_path, "a.yaml", SHOT_A)
    path = os.pathsep.join([str(shadow.parent), str(HERE), str(REPO)])
    proc = run_cli(["batch", "a.yaml"], tmp_path, PYTHONPATH=path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        "error: cuegraph batch needs Dask distributed, which is not installed: "
        "pip install 'cuegraph[batch]' (or pip install distributed)"
    )
    assert not (tmp_path / ".cuegraph").exists()


def test_batch_runs_on_a_cluster_someone_else_started(tmp_path, monkeypatch):
    import logging

    from distributed import Client, LocalCluster
    from enginetest import subprocess_env

    from engine.batch import run_batch

    write(tmp_path, "a.yaml", SHOT_A.replace("seconds: 2.0", "seconds: 0.1"))
    # the cluster's workers inherit this environment: the toy nodes, as a studio's workers would
    # have cuegraph and its plugins installed
    for name, value in subprocess_env().items():
        monkeypatch.setenv(name, value)
    with LocalCluster(
        n_workers=1, processes=True, dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL
    ) as cluster:
        both = run_cli(
            ["batch", "a.yaml", "--scheduler", cluster.scheduler_address, "--workers", "2"],
            tmp_path,
        )
        proc = run_cli(["batch", "a.yaml", "--scheduler", cluster.scheduler_address], tmp_path)
        # while a pipeline runs, the batch says every `interval` s that it still does
        calls = []
        client = Client(cluster)
        try:
            slow = write(tmp_path, "slow.yaml", SHOT_A.replace("a.txt", "slow.txt"))
            outcome = run_batch(
                [str(slow)],
                tmp_path / "cache",
                client,
                on_wait=lambda *call: calls.append(call),
                interval=0.5,
            )
        finally:
            client.close()
    assert outcome[0].ok, outcome[0].messages
    assert len(calls) >= 2, calls  # a 2 s step, 0.5 s apart
    assert all(done == 0 and total == 1 for done, total, _ in calls)
    seconds = [call[2] for call in calls]
    assert seconds[0] >= 0.5 and all(b - a >= 0.5 for a, b in itertools.pairwise(seconds))
    assert both.returncode == 2
    assert "--workers starts a local cluster" in both.stderr
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"batch: 1 pipeline on the cluster at {cluster.scheduler_address}" in proc.stdout
    assert (tmp_path / "out" / "a.txt").read_text() == "2.0\n"
    assert (tmp_path / ".cuegraph" / "cache" / "keys").is_dir()


def test_a_run_does_not_inherit_the_settings_dask_gives_its_own_workers(monkeypatch):
    from engine.batch_worker import child_environment

    # as a nanny spawns a worker; MALLOC_TRIM_THRESHOLD_=65536 slows a shot by half (docs/engine.md)
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "4")  # the user's own value, not the nanny's
    monkeypatch.setenv("CUEGRAPH_PRESETS", "/studio/presets")
    env = child_environment()
    assert "MALLOC_TRIM_THRESHOLD_" not in env
    assert "OPENBLAS_NUM_THREADS" not in env
    assert env["OMP_NUM_THREADS"] == "4"
    assert env["CUEGRAPH_PRESETS"] == "/studio/presets"


def test_ctrl_c_stops_the_batch_and_its_runs(tmp_path):
    import signal
    import subprocess
    import time

    import psutil
    from enginetest import PYTHON, subprocess_env

    pipeline = write(tmp_path, "long.yaml", SHOT_A.replace("seconds: 2.0", "seconds: 60"))
    batch = subprocess.Popen(
        [PYTHON, "-m", "engine.cli", "batch", "long.yaml"],
        cwd=tmp_path,
        env=subprocess_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    keys = tmp_path / ".cuegraph" / "cache" / "keys"
    deadline = time.monotonic() + 60
    while not (keys.is_dir() and any(keys.rglob("*.json"))):  # `clip` done: `slow` is sleeping
        assert batch.poll() is None and time.monotonic() < deadline, batch.communicate()
        time.sleep(0.1)
    runs = [
        p
        for p in psutil.process_iter(["cmdline"])
        if str(pipeline.resolve()) in (p.info["cmdline"] or [])
    ]
    assert len(runs) == 1
    os.killpg(batch.pid, signal.SIGINT)  # Ctrl-C: every process of the group gets it
    stdout, stderr = batch.communicate(timeout=30)
    assert batch.returncode == 130, stdout + stderr
    assert stderr.strip().splitlines()[-1] == "interrupted"
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    psutil.wait_procs(runs, timeout=10)
    assert not runs[0].is_running()  # the run was stopped, not left to sleep on
    assert not (tmp_path / "out" / "a.txt").exists()
    assert len(list(keys.rglob("*.json"))) == 1  # the cut-off step left no record


def test_batch_set_overrides_a_param_in_every_pipeline(tmp_path):
    quick = SHOT_A.replace("seconds: 2.0", "seconds: 0.1")
    write(tmp_path, "a.yaml", quick)
    write(tmp_path, "b.yaml", quick.replace("a.txt", "b.txt"))
    write(tmp_path, "still.yaml", "nodes:\n  clip: {type: toy.const, params: {value: 1}}\n")
    # every pipeline must have the node; the message names the pipeline that does not
    proc = run_cli(
        ["batch", "a.yaml", "still.yaml", "--set", "clip.value=-1", "--set", "slow.seconds=x"],
        tmp_path,
    )
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert "error: --set slow.seconds=x: no node 'slow' in still.yaml" in lines, proc.stderr
    assert any(
        line.startswith("error: a.yaml: --set slow.seconds=x: param 'seconds':") for line in lines
    ), proc.stderr
    assert not (tmp_path / ".cuegraph").exists()

    proc = run_cli(
        ["batch", "a.yaml", "b.yaml", "--set", "clip.value=5", "--json", "r.json"], tmp_path
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (tmp_path / "out" / "a.txt").read_text() == "5.0\n"
    assert (tmp_path / "out" / "b.txt").read_text() == "5.0\n"
    runs = json.loads((tmp_path / "r.json").read_text())["pipelines"]
    # the same const with the same override in both: computed once
    assert sorted(r["nodes"]["clip"]["status"] for r in runs) == ["cached", "ran"]
