"""The worker side of ``cuegraph batch``: one pipeline run as a child process, per Dask task.

Imported on the workers (and by the batch once it knows Dask distributed is installed).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin

from engine.batch import Outcome

_RUNNING: set[subprocess.Popen] = set()  # this worker's pipeline runs now going on
_RUNNING_LOCK = threading.Lock()


def run_pipeline_process(
    pipeline: str, cache_root: str, cwd: str, sets: tuple[str, ...] = ()
) -> Outcome:
    """Run ``cuegraph run PIPELINE --cache ROOT [--set S]... -q --json`` in a child process (a
    Dask task).

    ``pipeline`` and ``cache_root`` are absolute; ``cwd`` is the batch's working directory (it
    only matters for what the run prints). The child inherits this process' environment, less
    what the nanny set for the worker (``child_environment``).
    """
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cuegraph-batch-") as tmp:
        report_path = Path(tmp) / "report.json"
        argv = [sys.executable, "-m", "engine.cli", "run", pipeline, "--cache", cache_root, "-q"]
        argv += [arg for flag in sets for arg in ("--set", flag)]
        proc = subprocess.Popen(
            [*argv, "--json", str(report_path)],
            cwd=cwd if os.path.isdir(cwd) else None,
            env=child_environment(),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        with _RUNNING_LOCK:
            _RUNNING.add(proc)
        try:
            _, stderr = proc.communicate()
        finally:
            with _RUNNING_LOCK:
                _RUNNING.discard(proc)
        try:
            report = json.loads(report_path.read_text())
        except (OSError, ValueError):
            report = None
    return Outcome(
        pipeline=pipeline,
        exit=proc.returncode,
        seconds=time.perf_counter() - start,
        report=report,
        messages=_messages(stderr),
    )


def stop_running(grace_s: float = 5.0) -> None:
    """Terminate this process' pipeline runs (SIGTERM, then SIGKILL after ``grace_s``). The cache
    keeps what they finished; a run cut off leaves at most temp files (``cuegraph cache gc``)."""
    with _RUNNING_LOCK:
        running = list(_RUNNING)
    for proc in running:
        proc.terminate()
    for proc in running:
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()


class LocalWorker(WorkerPlugin):
    """A Dask worker plugin for the batch's own local cluster. The worker ignores SIGINT (Ctrl-C in
    the terminal reaches every process of the batch; each worker printed its own KeyboardInterrupt
    traceback), so the batch alone handles it: it closes the cluster, and each worker then stops
    the pipeline runs it started (which inherit the ignored SIGINT) instead of leaving them to run
    on unwatched."""

    name = "cuegraph-local-worker"

    def setup(self, worker: Any) -> None:
        import signal

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker: Any) -> None:
        stop_running()


def child_environment() -> dict[str, str]:
    """This worker's environment without what its nanny set for the worker process itself.

    Dask's nanny spawns workers with ``distributed.nanny.pre-spawn-environ``: one BLAS thread and
    ``MALLOC_TRIM_THRESHOLD_=65536``. Inherited by a pipeline run, that trim threshold hands freed
    frame buffers back to the kernel on every frame: a 90-frame synthetic shot took 12.6 s with it
    against 8.2 s without (4.2 s against 1.0 s in the kernel). A variable the user set to exactly the
    nanny's value is dropped too; set it inside the pipeline's own environment if it matters.
    """
    import dask

    env = dict(os.environ)
    for name, value in (dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {}).items():
        if env.get(name) == str(value):
            del env[name]
    return env


def _messages(stderr: str) -> list[str]:
    """What the run printed on stderr (warnings, errors, a crashing node's traceback), without its
    "resume with" hint: that names the child's own flags; the batch prints its own."""
    lines = stderr.rstrip().splitlines()
    for i, line in enumerate(lines):
        if line.startswith("everything else finished and is cached"):
            return lines[:i]
    return lines
