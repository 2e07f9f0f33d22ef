"""Many pipelines at once on Dask distributed, sharing one cache folder (``cuegraph batch``).

A studio runs one pipeline per shot. The batch checks every pipeline file first (all errors of all
files at once, before anything runs), refuses pipelines that would write the same file or read a
file another one writes, then runs each pipeline as one Dask task. The task starts ``cuegraph run``
in a child process on the worker: a pipeline's nodes keep process-wide state (the no-op memo, the
progress bar, OpenCV's thread pool), a crashing codec must not take the worker down, and a worker
with several threads then still runs each pipeline alone. Pipelines that share work (the same clip
tracked with the same params) compute it once: the cache's key locks make the second run wait and
take the first run's result (its node reads ``cached``, "computed by another run meanwhile").

The cache folder and the pipeline files must be on a file system every worker sees at the same
path (``flock`` must work there: a local disk, or NFSv4). ``distributed`` is imported only here
and in ``engine/batch_worker.py`` (the worker side: the run in its child process).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from engine.errors import Problem, UserError

DISTRIBUTED_MISSING = (
    "cuegraph batch needs Dask distributed, which is not installed: "
    "pip install 'cuegraph[batch]' (or pip install distributed)"
)


@dataclass
class Outcome:
    """How one pipeline of a batch ended: ``cuegraph run``'s exit status, report and messages."""

    pipeline: str  # as the user gave it
    exit: int  # 0 ok, 1 a node failed, 2 a user error, -1 the task itself failed
    seconds: float
    report: dict[str, Any] | None  # the run's --json report (None if it never wrote one)
    messages: list[str]  # what the run printed on stderr: warnings, errors, tracebacks

    @property
    def ok(self) -> bool:
        return self.exit == 0

    def counts(self) -> dict[str, int]:
        """Nodes per status (ran, cached, failed, skipped) in the run's report."""
        counts: dict[str, int] = {}
        for node in (self.report or {}).get("nodes", {}).values():
            counts[node["status"]] = counts.get(node["status"], 0) + 1
        return counts

    def to_json(self) -> dict[str, Any]:
        return {
            "pipeline": self.pipeline,
            "ok": self.ok,
            "exit": self.exit,
            "seconds": round(self.seconds, 4),
            "messages": self.messages,
            "nodes": (self.report or {}).get("nodes", {}),
        }


def check_batch(graphs: dict[str, Any]) -> None:
    """Refuse a batch whose pipelines would race on files: two writing one output, or one reading
    what another writes. ``graphs`` maps each pipeline as given to its checked graph."""
    problems: list[Problem] = []
    writers: dict[Path, tuple[str, str]] = {}
    for pipeline, nid, rn, name, path in _file_params(graphs, "output_files"):
        first = writers.setdefault(path, (pipeline, nid))
        if first[0] != pipeline:
            message = (
                f"node '{nid}': param '{name}': {path} is also written by node '{first[1]}' of "
                f"{first[0]}; a batch runs its pipelines at once: give each its own output file"
            )
            problems.append(_file_problem(rn, name, message))
    for pipeline, nid, rn, name, path in _file_params(graphs, "input_files"):
        writer = writers.get(path)
        if writer is not None and writer[0] != pipeline:
            message = (
                f"node '{nid}': param '{name}': reads {path}, which node '{writer[1]}' of "
                f"{writer[0]} writes in the same batch; run {writer[0]} first, then the batch "
                "without it"
            )
            problems.append(_file_problem(rn, name, message))
    if problems:
        raise UserError(problems)


def _file_params(graphs: dict[str, Any], kind: str) -> Iterator[tuple[str, str, Any, str, Path]]:
    """(pipeline, node id, node, param, path) of every ``kind`` file ("input_files" or
    "output_files") of every node of every pipeline."""
    for pipeline, graph in graphs.items():
        for nid, rn in graph.nodes.items():
            for name, value in getattr(rn, kind).items():
                for path in value if isinstance(value, list) else [value]:
                    yield pipeline, nid, rn, name, path


def _file_problem(rn: Any, param: str, message: str) -> Problem:
    origin = rn.origins.get(param)
    if origin is not None and origin.flag is not None:
        return Problem(None, f"--set {origin.flag}: {message}")
    return Problem(origin.locate() if origin is not None else rn.spec.mark, message)


def run_batch(
    pipelines: list[str],
    cache_root: Path,
    client: Any,
    on_done: Callable[[Outcome], None] = lambda outcome: None,
    on_wait: Callable[[int, int, float], None] | None = None,
    interval: float = 60.0,
    sets: tuple[str, ...] = (),
) -> list[Outcome]:
    """Submit one task per pipeline to ``client`` (a ``distributed.Client``), each run with the
    ``--set`` flags ``sets``; returns the outcomes in the order given. Calls ``on_done`` as each
    finishes, and ``on_wait(finished, total, seconds since the start)`` every ``interval`` s that
    none does. A task that fails on the worker (a worker killed, a worker whose Python lacks
    cuegraph) becomes an outcome with exit -1."""
    from distributed import wait

    from engine.batch_worker import run_pipeline_process

    start = time.perf_counter()
    cwd = os.getcwd()
    futures = {
        client.submit(
            run_pipeline_process,
            str(Path(p).resolve()),
            str(cache_root.resolve()),
            cwd,
            tuple(sets),
            pure=False,
        ): i
        for i, p in enumerate(pipelines)
    }
    outcomes: dict[int, Outcome] = {}
    pending = set(futures)
    while pending:
        try:
            finished, pending = wait(pending, timeout=interval, return_when="FIRST_COMPLETED")
        except TimeoutError:
            if on_wait is not None:
                on_wait(len(outcomes), len(futures), time.perf_counter() - start)
            continue
        for future in sorted(finished, key=futures.__getitem__):
            i = futures[future]
            try:
                outcome = future.result()
                outcome.pipeline = pipelines[i]
            except Exception as exc:  # the task itself, not the pipeline, failed
                message = f"error: the task failed on its worker: {type(exc).__name__}: {exc}"
                outcome = Outcome(pipelines[i], -1, 0.0, None, message.splitlines())
            outcomes[i] = outcome
            on_done(outcome)
    return [outcomes[i] for i in range(len(pipelines))]


def local_client(workers: int) -> tuple[Any, Any]:
    """A ``LocalCluster`` of ``workers`` single-threaded worker processes, and its client; the
    workers leave Ctrl-C to the batch and stop their runs when the cluster closes
    (``engine.batch_worker.LocalWorker``)."""
    import logging

    from distributed import Client, LocalCluster

    from engine.batch_worker import LocalWorker

    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address="127.0.0.1:0",  # loopback, any free port: no clash with a cluster on 8787
        silence_logs=logging.CRITICAL,  # a worker's heartbeat racing the shutdown logs an ERROR
    )
    client = Client(cluster)
    client.register_plugin(LocalWorker())
    return cluster, client
