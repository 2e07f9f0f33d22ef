"""Plan (what runs and why) and execute (in order; in parallel over independent branches).

A node's cache key is the sha256 of the canonical JSON of its *components*::

    {"type": id, "version": n, "code": code hash,
     "params": merged params (InputFile values replaced by the content hash of the file/folder),
     "inputs": {port: content hash of the upstream artifact}}

so a node is cached exactly when a record for that key exists (with its objects and, for nodes with
``OutputFile`` params, the files they wrote). Keys depend on the *content* of inputs, which gives
early cut-off: an upstream node that re-runs and produces the same bytes leaves its consumers'
keys, and so their cached results, unchanged.

The plan cannot know the key of a node below one that must run (its inputs do not exist yet), so
``plan`` shows such nodes as ``run`` with the reason "input `x` from `up` re-runs"; ``run`` decides
for real once the upstream is done, and may find them cached.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine.cache import Cache, Committer, CorruptObject, FileHasher
from engine.fsutil import canonical_json
from engine.graph import Graph, ResolvedNode, port_type_base
from engine.registry import NodeError, Registry
from engine.types import TYPES, TypeRegistry


@dataclass
class Options:
    until: str | None = None
    from_: str | None = None
    force: tuple[str, ...] = ()
    jobs: int = 1


@dataclass
class NodeState:
    id: str
    status: str = "pending"  # plan: cached | run | skip ; run: ran | cached | failed | skipped
    reason: str = ""
    key: str | None = None
    seconds: float = 0.0
    outputs: dict[str, str] = field(default_factory=dict)  # port -> object hash
    error: str = ""
    components: dict[str, Any] | None = None
    produced: bool = False  # objects written by this process (no need to verify on load)

    def report(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "status": self.status,
            "seconds": round(self.seconds, 4),
            "key": self.key,
            "reason": self.reason,
        }
        if self.outputs:
            out["outputs"] = dict(self.outputs)
        if self.error:
            out["error"] = self.error
        return out


def validate_options(graph: Graph, options: Options) -> None:
    from engine.spec import UserError, did_you_mean

    names = list(graph.nodes)
    for flag, value in (("--until", options.until), ("--from", options.from_)):
        if value is not None and value not in graph.nodes:
            raise UserError(
                f"{flag} {value}: no node '{value}' in "
                f"{graph.spec.display}{did_you_mean(value, names)}"
            )
    for value in options.force:
        if value not in graph.nodes:
            raise UserError(
                f"--force {value}: no node '{value}' in "
                f"{graph.spec.display}{did_you_mean(value, names)}"
            )


def selection(graph: Graph, options: Options) -> tuple[set[str], dict[str, str]]:
    """(nodes to consider, node -> forced reason)."""
    if options.until is not None:
        selected = {options.until} | graph.ancestors(options.until)
    else:
        selected = set(graph.nodes)
    forced: dict[str, str] = {}
    if options.from_ is not None:
        forced[options.from_] = f"forced (--from {options.from_})"
        for d in graph.descendants(options.from_):
            forced.setdefault(d, f"forced (--from {options.from_})")
    for f in options.force:
        forced[f] = f"forced (--force {f})"
    return selected, forced


def _short(value: Any) -> str:
    text = canonical_json(value) if not isinstance(value, str) else value
    return text if len(text) <= 40 else text[:37] + "..."


class KeyMaker:
    """Key components of a node from its resolved params and upstream object hashes."""

    def __init__(self, graph: Graph, registry: Registry | None, hasher: FileHasher) -> None:
        self.graph = graph
        self.registry = registry
        self.hasher = hasher

    def key_params(self, node: ResolvedNode) -> dict[str, Any]:
        params = dict(node.display_params)
        for name, paths in node.input_files.items():
            hashes = [self.hasher.hash_path(p) for p in paths]
            value = node.display_params.get(name)
            params[name] = hashes if isinstance(value, list) else hashes[0]
        return params

    def code_hash(self, node: ResolvedNode) -> str:
        if self.registry is not None and node.type.id in self.registry:
            return self.registry.code_hash(node.type.id)
        from engine.codehash import code_hash

        return code_hash(node.type.module)

    def components(self, node: ResolvedNode, states: dict[str, NodeState]) -> dict[str, Any]:
        inputs: dict[str, Any] = {}
        for port, refs in node.inputs.items():
            hashes = [states[up].outputs[up_port] for up, up_port in refs]
            inputs[port] = hashes if port in node.list_ports else hashes[0]
        return {
            "type": node.type.id,
            "version": node.type.version,
            "code": self.code_hash(node),
            "params": self.key_params(node),
            "inputs": inputs,
        }


def key_of(components: dict[str, Any]) -> str:
    return hashlib.sha256(canonical_json(components).encode()).hexdigest()


def explain(node: ResolvedNode, components: dict[str, Any], last: dict[str, Any] | None) -> str:
    """Why a node without a cache entry must run, by comparing with its last run."""
    if not last or "components" not in last:
        return "never run"
    old = last["components"]
    if last.get("failed") and old == components:
        return f"failed last time: {_short(last['failed'])}"
    reasons: list[str] = []
    if old.get("type") != components["type"]:
        reasons.append(f"node type changed: {old.get('type')} -> {components['type']}")
    elif old.get("version") != components["version"]:
        reasons.append(f"version changed: {old.get('version')} -> {components['version']}")
    elif old.get("code") != components["code"]:
        reasons.append("code changed")
    old_display = last.get("display_params", {})
    changed = []
    for name in sorted(set(old_display) | set(node.display_params)):
        a, b = old_display.get(name, "<unset>"), node.display_params.get(name, "<unset>")
        if a != b:
            changed.append(f"{name}: {_short(a)} -> {_short(b)}")
        elif name in node.input_files and old.get("params", {}).get(name) != components[
            "params"
        ].get(name):
            reasons.append(f"input file {_short(b)} changed")
    if changed:
        reasons.append("params changed: " + ", ".join(changed))
    old_inputs = old.get("inputs", {})
    for port in sorted(set(old_inputs) | set(components["inputs"])):
        if old_inputs.get(port) != components["inputs"].get(port):
            reasons.append(f"input `{port}` changed")
    if not reasons:
        return "no cache entry (evicted or dropped)"
    return "; ".join(reasons)


def _output_files_ok(node: ResolvedNode, record: dict[str, Any], hasher: FileHasher) -> str | None:
    """None if every OutputFile of a cached node is as it wrote it, else the reason to re-run."""
    recorded = record.get("output_files", {})
    for name, path in node.output_files.items():
        shown = node.display_params.get(name, str(path))
        if not path.exists():
            return f"output file {shown} missing"
        want = recorded.get(name)
        if want and hasher.hash_path(path) != want:
            return f"output file {shown} changed since it was written"
    return None


def plan(
    graph: Graph,
    cache: Cache,
    registry: Registry | None = None,
    options: Options | None = None,
    hasher: FileHasher | None = None,
) -> dict[str, NodeState]:
    """What would run and why, touching nothing (no locks, no writes)."""
    options = options or Options()
    validate_options(graph, options)
    hasher = hasher or FileHasher(cache)
    keys = KeyMaker(graph, registry, hasher)
    selected, forced = selection(graph, options)
    last = cache.read_last(graph.spec.path)
    states: dict[str, NodeState] = {}
    for nid, node in graph.nodes.items():
        state = NodeState(nid)
        states[nid] = state
        if nid not in selected:
            state.status = "skip"
            state.reason = f"not needed for --until {options.until}"
            continue
        pending = list(
            dict.fromkeys(
                (port, up)
                for port, refs in node.inputs.items()
                for up, _ in refs
                if states[up].status == "run"
            )
        )
        if pending:
            state.status = "run"
            state.reason = forced.get(nid) or "; ".join(
                f"input `{port}` from `{up}` re-runs" for port, up in pending
            )
            continue
        state.components = keys.components(node, states)
        state.key = key_of(state.components)
        record = cache.get_record(state.key)
        if nid in forced:
            state.status, state.reason = "run", forced[nid]
        elif record is None:
            state.status, state.reason = "run", explain(node, state.components, last.get(nid))
        elif not cache.record_complete(record):
            state.status, state.reason = "run", "cached output missing"
        else:
            why = _output_files_ok(node, record, hasher)
            if why:
                state.status, state.reason = "run", why
            else:
                state.status = "cached"
        if state.status == "cached" or record is not None:
            if record is not None:
                state.outputs = {p: o["hash"] for p, o in record["outputs"].items()}
    return states


class Progress:
    """Per-node progress: a bar on a terminal (stderr), plain throttled lines otherwise."""

    def __init__(self, stream=None, tty: bool | None = None, quiet: bool = False) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.quiet = quiet
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}
        self._started: dict[str, float] = {}
        self._line = False
        self._ticker: threading.Thread | None = None

    HEARTBEAT_S = 30.0  # a node silent this long gets a "still running" line (logs)

    def start(self, node_id: str) -> None:
        with self._lock:
            self._started[node_id] = time.monotonic()
            if self._ticker is None and not self.quiet:
                self._ticker = threading.Thread(
                    target=self._tick, name="cuegraph-progress", daemon=True
                )
                self._ticker.start()

    def _tick(self) -> None:
        """Heartbeat for nodes that report no progress: elapsed time on the bar line / in logs."""
        while True:
            time.sleep(0.5 if self.tty else 1.0)
            now = time.monotonic()
            with self._lock:
                if not self._started:  # nothing running: stop (start() makes a new one)
                    self._ticker = None
                    return
                running = [
                    (nid, now - t0)
                    for nid, t0 in self._started.items()
                    if now - self._last.get(nid, t0) >= (2.0 if self.tty else self.HEARTBEAT_S)
                ]
                for nid, elapsed in running[:1] if self.tty else running:
                    if self.tty:
                        self.stream.write(f"\r\x1b[K{nid}: running {elapsed:4.0f} s"[:200])
                        self._line = True
                    else:
                        self.stream.write(f"{nid}: still running ({elapsed:.0f} s)\n")
                        self._last[nid] = now
                if running:
                    self.stream.flush()

    def _clear(self) -> None:
        if self._line:
            self.stream.write("\r\x1b[K")
            self._line = False

    def message(self, text: str) -> None:
        if not self.quiet:
            self.warn(text)

    def warn(self, text: str) -> None:
        """Printed even with --quiet (corrupt objects, tracebacks of crashing nodes)."""
        with self._lock:
            self._clear()
            self.stream.write(text + "\n")
            self.stream.flush()

    def update(self, node_id: str, done: int, total: int | None, message: str) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        with self._lock:
            # quick nodes print nothing; then at most every 0.1 s (terminal) or 2 s (log)
            if now - self._started.setdefault(node_id, now) < (0.3 if self.tty else 1.0):
                return
            if now - self._last.get(node_id, 0.0) < (0.1 if self.tty else 2.0):
                return
            self._last[node_id] = now
            if total:
                frac = min(1.0, done / total) if total else 0.0
                count = f"{done}/{total}"
            else:
                frac = None
                count = str(done)
            if self.tty:
                bar = ""
                if frac is not None:
                    filled = int(frac * 24)
                    bar = "[" + "#" * filled + "-" * (24 - filled) + f"] {frac * 100:3.0f}% "
                self.stream.write(f"\r\x1b[K{node_id}: {bar}{count} {message}"[:200])
                self._line = True
            else:
                pct = f" ({frac * 100:.0f}%)" if frac is not None else ""
                self.stream.write(f"{node_id}: {count}{pct} {message}".rstrip() + "\n")
            self.stream.flush()

    def done(self, node_id: str) -> None:
        with self._lock:
            self._last.pop(node_id, None)
            self._started.pop(node_id, None)
            self._clear()


class _Context:
    """The RunContext a node's run function receives (``workdir`` is created on first use)."""

    def __init__(self, node_id: str, cache: Cache, progress: Progress) -> None:
        self.node_id = node_id
        self._cache = cache
        self._workdir: Path | None = None
        self._progress = progress

    @property
    def workdir(self) -> Path:
        if self._workdir is None:
            self._workdir = self._cache.new_tmp_dir(f"work-{self.node_id}")
        return self._workdir

    def cleanup(self) -> None:
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)

    def progress(self, done: int, total: int | None = None, message: str = "") -> None:
        self._progress.update(self.node_id, done, total, message)

    def log(self, message: str) -> None:
        self._progress.message(f"{self.node_id}: {message}")


class Executor:
    def __init__(
        self,
        graph: Graph,
        cache: Cache,
        registry: Registry | None = None,
        types: TypeRegistry | None = None,
        options: Options | None = None,
        progress: Progress | None = None,
        debug: bool = False,
    ) -> None:
        self.graph = graph
        self.cache = cache
        self.registry = registry
        self.types = types if types is not None else TYPES
        self.options = options or Options()
        self.progress = progress or Progress()
        self.debug = debug
        self.hasher = FileHasher(cache)
        self.keys = KeyMaker(graph, registry, hasher=self.hasher)
        self.states: dict[str, NodeState] = {nid: NodeState(nid) for nid in graph.nodes}
        self.values: dict[str, Any] = {}  # object hash -> loaded value (this run)
        self.verified: set[str] = set()
        self._value_locks: dict[str, threading.Lock] = {}
        self._node_locks: dict[str, threading.Lock] = {nid: threading.Lock() for nid in graph.nodes}
        self._lock = threading.Lock()
        self._refs: dict[str, int] = {}
        self.last: dict[str, Any] = {}
        self.new_last: dict[str, Any] = {}
        self.committer = Committer(cache)

    # -- values -------------------------------------------------------------------------------
    def _load(self, type_name: str, digest: str, verify: bool) -> Any:
        with self._lock:
            if digest in self.values:
                return self.values[digest]
            lock = self._value_locks.setdefault(digest, threading.Lock())
        with lock:
            with self._lock:
                if digest in self.values:
                    return self.values[digest]
            if verify and digest not in self.verified:
                self.cache.check_object(digest)
            base, _ = port_type_base(type_name)
            value = self.types.get(base).load(self.cache.object_dir(digest))
            with self._lock:
                self.verified.add(digest)
                self.values[digest] = value
            return value

    def _inputs(self, node: ResolvedNode) -> dict[str, Any]:
        """Load the node's inputs; a corrupt cached upstream object is dropped and recomputed."""
        values: dict[str, Any] = {}
        for port in node.type.inputs:
            refs = node.inputs.get(port)
            if refs is None:
                values[port] = None
                continue
            items = []
            for up, up_port in refs:
                for attempt in range(3):
                    up_state = self.states[up]
                    digest = up_state.outputs[up_port]
                    type_name = self.graph.nodes[up].type.outputs[up_port]
                    try:
                        items.append(self._load(type_name, digest, verify=not up_state.produced))
                        break
                    except CorruptObject as exc:
                        if attempt == 2:
                            raise
                        self._recompute(up, digest, exc)
            values[port] = items if port in node.list_ports else items[0]
        return values

    def _recompute(self, node_id: str, digest: str, exc: CorruptObject) -> None:
        with self._node_locks[node_id]:
            state = self.states[node_id]
            if digest not in state.outputs.values():
                return  # another thread already recomputed it
            what = "missing" if exc.actual is None else f"corrupt (content hash {exc.actual[:12]})"
            self.progress.warn(
                f"cache: object {digest[:12]} of `{node_id}` is {what}: dropped, recomputing "
                f"`{node_id}`"
            )
            self.cache.drop_object(digest)
            if state.key:
                self.cache.drop_record(state.key)
            node = self.graph.nodes[node_id]
            self._execute(
                node, state, reason=f"cached output was {what.split(' (')[0]}; recomputed"
            )

    # -- one node -----------------------------------------------------------------------------
    def _execute(
        self, node: ResolvedNode, state: NodeState, reason: str, forced: bool = False
    ) -> None:
        """Run the node under its key lock (unless another process produced the key meanwhile)."""
        start = time.perf_counter()
        inputs = self._inputs(node)
        # inputs may have been recomputed (corrupt upstream) with different bytes: re-key
        state.components = self.keys.components(node, self.states)
        state.key = key_of(state.components)
        fd = self.cache.acquire(
            state.key,
            on_wait=lambda: self.progress.message(
                f"{node.id}: waiting for another run computing the same result"
            ),
        )
        handed_off = False
        try:
            record = None if forced else self.cache.get_record(state.key)
            if (
                record is not None
                and self.cache.record_complete(record)
                and not _output_files_ok(node, record, self.hasher)
            ):
                state.status = "cached"
                state.reason = "computed by another run meanwhile"
                state.outputs = {p: o["hash"] for p, o in record["outputs"].items()}
                self.cache.touch(state.key)
                state.seconds = time.perf_counter() - start
                return
            ctx = _Context(node.id, self.cache, self.progress)
            try:
                self.progress.start(node.id)
                result = node.type.run(ctx, node.params, **inputs)
                self.progress.done(node.id)
                outputs = self._check_outputs(node, result)
                hashes: dict[str, str] = {}
                out_records: dict[str, Any] = {}
                for port, value in outputs.items():
                    base, _ = port_type_base(node.type.outputs[port])
                    digest = self.cache.put_object(self.types.get(base).save, value, durable=False)
                    hashes[port] = digest
                    out_records[port] = {"type": base, "hash": digest}
            finally:
                ctx.cleanup()
            output_files = {}
            for name, path in node.output_files.items():
                if path.exists():
                    output_files[name] = self.hasher.hash_path_fresh(path)
            now = time.time()
            record = {
                "node_type": node.type.id,
                "version": node.type.version,
                "node_id": node.id,
                "pipeline": str(self.graph.spec.path),
                "outputs": out_records,
                "output_files": output_files,
                "params": node.display_params,
                "seconds": round(time.perf_counter() - start, 4),
                "created": now,
                "last_used": now,
            }
            # fsync objects, write the record, release the lock: in the background
            self.committer.submit(node.id, state.key, fd, sorted(set(hashes.values())), record)
            handed_off = True
        finally:
            if not handed_off:
                os.close(fd)
        state.outputs = hashes
        state.produced = True
        state.status = "ran"
        state.reason = reason
        state.seconds = time.perf_counter() - start

    def _check_outputs(self, node: ResolvedNode, result: Any) -> dict[str, Any]:
        if not isinstance(result, dict):
            raise NodeError(
                f"run function of {node.type.id} returned {type(result).__name__}, "
                f"not a dict of its outputs ({', '.join(node.type.outputs)})"
            )
        missing = [p for p in node.type.outputs if p not in result]
        extra = [p for p in result if p not in node.type.outputs]
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"no value for output(s) {', '.join(missing)}")
            if extra:
                parts.append(f"unknown output(s) {', '.join(map(str, extra))}")
            raise NodeError(f"run function of {node.type.id} returned " + " and ".join(parts))
        return result

    def _process(self, nid: str, forced: dict[str, str]) -> None:
        node = self.graph.nodes[nid]
        state = self.states[nid]
        start = time.perf_counter()
        try:
            bad = [
                up
                for up in self.graph.preds[nid]
                if self.states[up].status in ("failed", "skipped")
            ]
            if bad:
                state.status = "skipped"
                state.reason = "upstream " + ", ".join(f"`{b}`" for b in bad) + " did not finish"
                return
            state.components = self.keys.components(node, self.states)
            state.key = key_of(state.components)
            last = self.last.get(nid)
            if nid in forced:
                self._execute(node, state, forced[nid], forced=True)
            else:
                record = self.cache.get_record(state.key)
                why: str | None
                if record is None:
                    why = explain(node, state.components, last)
                elif not self.cache.record_complete(record):
                    why = "cached output missing"
                else:
                    why = _output_files_ok(node, record, self.hasher)
                if why is None:
                    state.status = "cached"
                    state.outputs = {p: o["hash"] for p, o in record["outputs"].items()}
                    self.cache.touch(state.key)
                else:
                    self._execute(node, state, why)
            self.new_last[nid] = {
                "key": state.key,
                "components": state.components,
                "display_params": node.display_params,
            }
        except NodeError as exc:
            state.status = "failed"
            state.error = str(exc)
            state.reason = str(exc)
            self._note_failure(nid, node, state)
        except Exception as exc:  # a bug in a node (or a codec): show where
            state.status = "failed"
            state.error = f"{type(exc).__name__}: {exc}"
            state.reason = state.error
            self._note_failure(nid, node, state)
            tb = traceback.format_exc()
            self.progress.warn(f"{nid}: {type(exc).__name__} in {node.type.id}:\n{tb.rstrip()}")
        finally:
            self.progress.done(nid)
            if state.status in ("pending",):
                state.status = "failed"
            if state.status != "ran" or not state.seconds:
                state.seconds = time.perf_counter() - start
            self._release(nid)

    def _note_failure(self, nid: str, node: ResolvedNode, state: NodeState) -> None:
        if state.components is not None:
            self.new_last[nid] = {
                "key": state.key,
                "components": state.components,
                "display_params": node.display_params,
                "failed": state.error,
            }

    def _release(self, nid: str) -> None:
        """Forget loaded input values no remaining consumer needs (big artifacts free early)."""
        with self._lock:
            for refs in self.graph.nodes[nid].inputs.values():
                for up, up_port in refs:
                    digest = self.states[up].outputs.get(up_port)
                    if digest is None:
                        continue
                    self._refs[digest] = self._refs.get(digest, 1) - 1
                    if self._refs[digest] <= 0:
                        self.values.pop(digest, None)

    # -- whole graph --------------------------------------------------------------------------
    def run(self) -> dict[str, NodeState]:
        validate_options(self.graph, self.options)
        selected, forced = selection(self.graph, self.options)
        order = [nid for nid in self.graph.nodes if nid in selected]
        self.last = self.cache.read_last(self.graph.spec.path)
        # consumer counts by upstream output, mapped to hashes as they become known
        consumers: dict[tuple[str, str], int] = {}
        for nid in order:
            for refs in self.graph.nodes[nid].inputs.values():
                for ref in refs:
                    consumers[ref] = consumers.get(ref, 0) + 1
        self._consumers = consumers
        with self.cache.session():
            try:
                if self.options.jobs <= 1:
                    for nid in order:
                        self._process(nid, forced)
                        self._count_refs(nid)
                else:
                    self._run_parallel(order, forced)
            finally:
                self.committer.drain()
                self.committer.close()
            for nid, error in self.committer.errors.items():
                state = self.states[nid]
                state.status, state.error, state.reason = "failed", error, error
                self.new_last.pop(nid, None)
            self.hasher.save()
            self.cache.write_last(self.graph.spec.path, self.new_last)
        return {nid: self.states[nid] for nid in order}

    def _count_refs(self, nid: str) -> None:
        with self._lock:
            for port, digest in self.states[nid].outputs.items():
                count = self._consumers.get((nid, port), 0)
                self._refs[digest] = self._refs.get(digest, 0) + count

    def _run_parallel(self, order: list[str], forced: dict[str, str]) -> None:
        from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

        selected = set(order)
        waiting = {nid: sum(1 for p in self.graph.preds[nid] if p in selected) for nid in order}
        position = {nid: i for i, nid in enumerate(order)}
        ready = [nid for nid in order if waiting[nid] == 0]
        running: dict[Any, str] = {}
        with ThreadPoolExecutor(
            max_workers=self.options.jobs, thread_name_prefix="cuegraph"
        ) as pool:
            while ready or running:
                ready.sort(key=position.__getitem__)
                while ready and len(running) < self.options.jobs:
                    nid = ready.pop(0)
                    running[pool.submit(self._process, nid, forced)] = nid
                done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in done:
                    nid = running.pop(fut)
                    fut.result()
                    self._count_refs(nid)
                    for s in self.graph.succs[nid]:
                        if s in waiting:
                            waiting[s] -= 1
                            if waiting[s] == 0:
                                ready.append(s)


def run(
    graph: Graph,
    cache: Cache,
    registry: Registry | None = None,
    types: TypeRegistry | None = None,
    options: Options | None = None,
    progress: Progress | None = None,
) -> dict[str, NodeState]:
    return Executor(graph, cache, registry, types, options, progress).run()


def resume_command(argv: list[str]) -> str:
    """The command that resumes a run: the same flags without --force/--from (cached work is "
    "kept)."""
    import shlex

    out: list[str] = []
    skip = False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
            continue
        if arg in ("--force", "--from"):
            skip = True
            continue
        if arg.startswith(("--force=", "--from=")):
            continue
        out.append(arg)
        del i
    return shlex.join(out)


def environment_summary() -> str:  # pragma: no cover - debugging aid
    return f"python {sys.version.split()[0]} pid {os.getpid()}"
