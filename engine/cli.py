"""The ``cuegraph`` command.

Exit status: 0 ok; 1 a node failed (``batch``: a pipeline failed; ``cache verify``: damage found);
2 a user error in the pipeline, a preset or the flags (reported as ``file:line:column: error:
cause``, before any node runs and without touching the cache; ``--debug`` adds the traceback);
130 interrupted.

Node types come from the entry points of group ``cuegraph.nodes`` (``builtin = nodes:register_all``)
plus ``$CUEGRAPH_PLUGINS`` (comma-separated ``module:function``, called after the entry points;
used by tests and for out-of-tree nodes). ``CUEGRAPH_NO_ENTRY_POINTS=1`` skips the entry points.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from engine import fastpath  # first: it notes the process start and the initial sys.path
from engine.errors import UserError

PLUGIN_ERRORS: list[str] = []
_LOADED = False


def load_plugins(debug: bool = False) -> list[str]:
    """Call every registration function once; returns the failures (also kept in PLUGIN_ERRORS)."""
    global _LOADED
    if _LOADED:
        return PLUGIN_ERRORS
    _LOADED = True
    import importlib

    targets: list[tuple[str, str]] = []
    if not os.environ.get("CUEGRAPH_NO_ENTRY_POINTS"):
        targets.extend(_entry_points())
    for item in os.environ.get("CUEGRAPH_PLUGINS", "").split(","):
        if item.strip():
            targets.append((item.strip(), item.strip()))
    for name, value in targets:
        module_name, _, func_name = value.partition(":")
        try:
            module = importlib.import_module(module_name.strip())
            if func_name:
                getattr(module, func_name.strip())()
        except Exception as exc:  # a broken node module must not take the whole CLI down
            if debug:
                import traceback

                traceback.print_exc()
            label = name if name == value else f"{name} ({value})"
            PLUGIN_ERRORS.append(f"plugin {label} failed to load: {type(exc).__name__}: {exc}")
    return PLUGIN_ERRORS


def _entry_points() -> list[tuple[str, str]]:
    """(name, 'module:function') of group cuegraph.nodes, with a small on-disk memo.

    ``importlib.metadata`` scans every installed distribution (~40 ms); the memo is keyed by the
    mtimes of the sys.path folders (a pip install changes them) and lives beside the venv's
    site-packages in the user cache folder.
    """
    stamp = []
    for entry in sys.path:
        try:
            stamp.append([entry, os.stat(entry or ".").st_mtime_ns])
        except OSError:
            stamp.append([entry, 0])
    memo_dir = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cuegraph"
    import hashlib

    memo = memo_dir / f"entry-points-{hashlib.sha256(sys.prefix.encode()).hexdigest()[:16]}.json"
    try:
        data = json.loads(memo.read_text())
        if data.get("stamp") == stamp:
            return [tuple(x) for x in data["entry_points"]]
    except (OSError, ValueError, AttributeError, KeyError):
        pass
    from importlib.metadata import entry_points

    found = sorted({(ep.name, ep.value) for ep in entry_points(group="cuegraph.nodes")})
    try:
        from engine.fsutil import atomic_write_json

        memo_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_json(memo, {"stamp": stamp, "entry_points": found}, fsync=False)
    except OSError:
        pass
    return found


def _registry():
    from engine.registry import REGISTRY

    return REGISTRY


def _types():
    from engine.types import TYPES

    return TYPES


def _err(text: str) -> None:
    sys.stderr.write(text + "\n")


def _print_user_error(exc: UserError) -> None:
    for problem in exc.problems:
        if problem.mark is not None:
            _err(f"{problem.mark}: error: {problem.message}")
        else:
            _err(f"error: {problem.message}")
    if PLUGIN_ERRORS and any("unknown node type" in p.message for p in exc.problems):
        _err("note: a plugin failed to load (see the warning above); its node types are missing")


def _display_path(path: str) -> str:
    return path


def _load_graph(args: argparse.Namespace):
    from engine.graph import load_graph

    for error in load_plugins(args.debug):
        _err(f"warning: {error}")
    return load_graph(
        args.pipeline,
        _registry(),
        overrides=args.set or (),
        types=_types(),
        display=_display_path(args.pipeline),
    )


def _cache(args: argparse.Namespace):
    from engine.cache import Cache, default_root

    return Cache(default_root(getattr(args, "cache", None)))


def _options(args: argparse.Namespace):
    from engine.scheduler import Options

    jobs = getattr(args, "jobs", 1) or 1
    if jobs < 1:
        raise UserError(f"--jobs {jobs}: must be at least 1")
    return Options(until=args.until, from_=args.from_, force=tuple(args.force or ()), jobs=jobs)


# -- commands -------------------------------------------------------------------------------------


def cmd_plan(args: argparse.Namespace) -> int:
    from engine.scheduler import plan

    graph = _load_graph(args)
    states = plan(graph, _cache(args), _registry(), _options(args))
    width = max((len(n) for n in states), default=4)
    twidth = max((len(graph.nodes[n].type.id) for n in states), default=4)
    for nid, state in states.items():
        tid = graph.nodes[nid].type.id
        line = f"{nid:<{width}}  {tid:<{twidth}}  {state.status:<6}"
        if state.reason:
            line += f"  {state.reason}"
        print(line.rstrip())
    counts = {}
    for s in states.values():
        counts[s.status] = counts.get(s.status, 0) + 1
    print(", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0


def _summary(rows: list[tuple[str, str, float, str]]) -> None:
    width = max((len(r[0]) for r in rows), default=4)
    out = sys.stdout
    for nid, status, seconds, extra in rows:
        out.write(f"{nid:<{width}}  {status:<7} {seconds:7.2f}s{extra}\n")
    out.flush()


def _print_output_files(files: list[str]) -> None:
    """Where the user-facing files of this run are (relative to the working directory if inside)."""
    if not files:
        return
    cwd = Path.cwd()
    sys.stdout.write("outputs:\n")
    for f in files:
        path = Path(f)
        shown = path.relative_to(cwd) if path.is_relative_to(cwd) else path
        sys.stdout.write(f"  {shown}\n")
    sys.stdout.flush()


def _write_json(path: str, data: dict[str, Any]) -> None:
    from engine.fsutil import atomic_write_json

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, data, fsync=False)


def _write_report(
    path: str, pipeline: str, ok: bool, seconds: float, nodes: dict[str, Any]
) -> None:
    report = {"pipeline": pipeline, "ok": ok, "seconds": round(seconds, 4), "nodes": nodes}
    _write_json(path, report)


def cmd_run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    cache = _cache(args)
    memo = fastpath.memo_path(cache.root, args.pipeline, args.set or [], args.until)
    use_memo = not (args.force or args.from_) and not os.environ.get("CUEGRAPH_NO_FASTPATH")
    if use_memo:
        data = fastpath.try_noop(memo)
        if data is not None:
            nodes = {nid: data["nodes"][nid] for nid in data["order"]}
            seconds = time.perf_counter() - start
            if not args.quiet:
                _summary([(nid, "cached", 0.0, "") for nid in nodes])
                _print_output_files([f for n in nodes.values() for f in n.get("files", [])])
            if args.json:
                report = {
                    nid: {
                        "status": "cached",
                        "seconds": 0.0,
                        "key": n["key"],
                        "reason": "",
                        **({"outputs": n["outputs"]} if n.get("outputs") else {}),
                    }
                    for nid, n in nodes.items()
                }
                _write_report(args.json, args.pipeline, True, seconds, report)
            return 0
    fastpath.CURRENT = watch = fastpath.Watch()

    from engine import codehash
    from engine.scheduler import Executor, Progress, resume_command

    codehash.use_scan_memo(cache.root / "codescan.json")

    graph = _load_graph(args)
    options = _options(args)
    progress = Progress(quiet=args.quiet)
    executor = Executor(graph, cache, _registry(), _types(), options, progress, args.debug)
    states = executor.run()
    codehash.save_scan_memo()
    seconds = time.perf_counter() - start
    ok = all(s.status in ("ran", "cached") for s in states.values())
    if ok:
        from engine.codehash import read_stamps

        fastpath.write_memo(
            memo,
            cache.root,
            watch,
            {
                nid: {
                    "key": s.key,
                    "outputs": s.outputs,
                    "files": [str(p) for p in graph.nodes[nid].output_files.values()],
                }
                for nid, s in states.items()
            },
            [str(p) for nid in states for p in graph.nodes[nid].output_files.values()],
            read_stamps(),
        )
    else:
        fastpath.forget(memo)
    fastpath.CURRENT = None
    if not args.quiet or not ok:
        rows = []
        for nid, state in states.items():
            extra = ""
            if state.status == "ran" and state.reason:
                extra = f"  ({state.reason})"
            elif state.status in ("failed", "skipped"):
                extra = f"  {state.reason}"
            rows.append((nid, state.status, state.seconds, extra))
        _summary(rows)
    if ok and not args.quiet:
        _print_output_files(
            [str(p) for nid in states for p in graph.nodes[nid].output_files.values()]
        )
    if args.json:
        _write_report(
            args.json, args.pipeline, ok, seconds, {nid: s.report() for nid, s in states.items()}
        )
    if not ok:
        failed = [s for s in states.values() if s.status == "failed"]
        skipped = [s.id for s in states.values() if s.status == "skipped"]
        argv = ["cuegraph", *sys.argv[1:]] if args.argv is None else ["cuegraph", *args.argv]
        for s in failed:
            tid = graph.nodes[s.id].type.id
            _err(f"error: node `{s.id}` ({tid}) failed: {s.error}")
        if skipped:
            _err(f"skipped (below a failed node): {', '.join(skipped)}")
        _err("everything else finished and is cached; after fixing, resume with:")
        _err(f"  {resume_command(argv)}")
        return 1
    return 0


def _load_batch(args: argparse.Namespace) -> dict[str, Any]:
    """Each pipeline file of a batch, loaded and checked; every problem of every file at once."""
    from engine import batch
    from engine.errors import Problem
    from engine.graph import load_graph

    for error in load_plugins(args.debug):
        _err(f"warning: {error}")
    problems: list[Problem] = []
    graphs: dict[str, Any] = {}
    seen: dict[Path, str] = {}
    for pipeline in args.pipelines:
        resolved = Path(pipeline).resolve()
        if resolved in seen:
            problems.append(Problem(None, f"{pipeline}: listed twice (as {seen[resolved]})"))
            continue
        seen[resolved] = pipeline
        try:
            graphs[pipeline] = load_graph(
                pipeline, _registry(), overrides=args.set or (), types=_types(), display=pipeline
            )
        except UserError as exc:
            problems.extend(  # a --set problem has no line to point at: name the pipeline
                Problem(None, f"{pipeline}: {p.message}")
                if p.mark is None and pipeline not in p.message
                else p
                for p in exc.problems
            )
    try:
        batch.check_batch(graphs)
    except UserError as exc:
        problems.extend(exc.problems)
    if problems:
        raise UserError(problems)
    return graphs


def cmd_batch(args: argparse.Namespace) -> int:
    from engine import batch
    from engine.cache import default_root

    start = time.perf_counter()
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be at least 1")
    if args.workers is not None and args.scheduler:
        raise UserError("--workers starts a local cluster; with --scheduler the cluster is yours")
    graphs = _load_batch(args)
    try:
        import distributed
    except ImportError:
        raise UserError(batch.DISTRIBUTED_MISSING) from None
    cluster = None
    if args.scheduler:
        try:
            client = distributed.Client(args.scheduler, timeout=10)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"--scheduler {args.scheduler}: cannot connect: {exc}") from None
        where = f"the cluster at {args.scheduler}"
    else:
        workers = args.workers or min(len(graphs), os.cpu_count() or 1)
        cluster, client = batch.local_client(workers)
        where = f"{workers} local worker{'s' if workers > 1 else ''}"
    width = max(len(p) for p in graphs)
    cache_root = default_root(args.cache)

    def show(outcome: batch.Outcome) -> None:
        if args.quiet and outcome.ok:
            return
        counts = ", ".join(f"{n} {status}" for status, n in sorted(outcome.counts().items()))
        status = "ok" if outcome.ok else "failed"
        print(f"{status:<7} {outcome.pipeline:<{width}}  {outcome.seconds:7.2f}s  {counts}")
        for line in outcome.messages:
            print(f"    {line}")
        sys.stdout.flush()

    def waiting(finished: int, total: int, seconds: float) -> None:
        print(f"still running: {finished} of {total} pipelines finished ({seconds:.0f} s)")
        sys.stdout.flush()

    if not args.quiet:
        count = f"{len(graphs)} pipeline{'s' if len(graphs) > 1 else ''}"
        print(f"batch: {count} on {where}, cache {cache_root}")
        sys.stdout.flush()
    try:
        outcomes = batch.run_batch(
            list(graphs),
            cache_root,
            client,
            show,
            None if args.quiet else waiting,
            sets=tuple(args.set or ()),
        )
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    seconds = time.perf_counter() - start
    ok = all(o.ok for o in outcomes)
    if not args.quiet:
        _print_output_files(
            [
                str(p)
                for o in outcomes
                if o.ok
                for rn in graphs[o.pipeline].nodes.values()
                for p in rn.output_files.values()
            ]
        )
    if args.json:
        pipelines = [o.to_json() for o in outcomes]
        _write_json(args.json, {"ok": ok, "seconds": round(seconds, 4), "pipelines": pipelines})
    if not ok:
        failed = [o.pipeline for o in outcomes if not o.ok]
        _err(f"error: {len(failed)} of {len(outcomes)} pipelines failed: {', '.join(failed)}")
        import shlex

        flags = "".join(f" --set {shlex.quote(flag)}" for flag in args.set or ())
        flags += f" --cache {shlex.quote(args.cache)}" if args.cache else ""
        _err("everything else finished and is cached; after fixing, run the batch again")
        _err(f"(cached work is reused), or one pipeline: cuegraph run {failed[0]}{flags}")
        return 1
    return 0


def cmd_nodes(args: argparse.Namespace) -> int:
    from engine.schema import nodes_json

    errors = load_plugins(args.debug)
    registry = _registry()
    if args.json:
        print(json.dumps(nodes_json(registry), indent=2, sort_keys=True))
    else:
        for type_id in registry.ids():
            nt = registry.get(type_id)
            ins = ", ".join(
                f"{p}: {t}{'?' if p in nt.optional_inputs else ''}" for p, t in nt.inputs.items()
            )
            outs = ", ".join(f"{p}: {t}" for p, t in nt.outputs.items())
            print(f"{type_id} v{nt.version}  ({ins or '-'}) -> ({outs or '-'})")
            if nt.description:
                print(f"    {nt.description}")
            roles = nt.path_roles()
            for name, info in nt.params.model_fields.items():
                if info.is_required():
                    default = "required"
                elif info.default_factory is not None:
                    try:
                        default = f"= {info.default_factory()!r}"
                    except Exception:
                        default = "= <factory>"
                else:
                    default = f"= {info.default!r}"
                extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
                unit = f" [{extra['unit']}]" if extra.get("unit") else ""
                role = ""
                if name in roles:
                    ends = " or ".join(roles[name].suffixes)
                    role = f" ({roles[name].role} path{', ' + ends if ends else ''})"
                desc = f"  {info.description}" if info.description else ""
                print(f"    {name} {default}{unit}{role}{desc}")
    for e in errors:
        _err(f"warning: {e}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from engine.schema import pipeline_schema

    errors = load_plugins(args.debug)
    text = json.dumps(pipeline_schema(_registry()), indent=2, sort_keys=True)
    if args.output:
        from engine.fsutil import atomic_write_text

        atomic_write_text(args.output, text + "\n", fsync=False)
    else:
        print(text)
    for e in errors:
        _err(f"warning: {e}")
    return 0


def cmd_graph(args: argparse.Namespace) -> int:
    from engine.graph import dot, mermaid

    graph = _load_graph(args)
    sys.stdout.write(mermaid(graph) if args.format == "mermaid" else dot(graph))
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    from engine import cache as cache_mod

    cache = _cache(args)
    if args.cache_command == "info":
        data = cache_mod.info(cache)
        if args.json:
            print(json.dumps(data, indent=2))
        else:
            print(f"cache     {data['root']}")
            print(f"entries   {data['entries']}")
            print(f"objects   {data['objects']} ({data['size']})")
            if data["tmp_leftovers"]:
                print(f"leftovers {data['tmp_leftovers']} in tmp/ (removed by `cuegraph cache gc`)")
            for tid, n in data["by_node_type"].items():
                print(f"  {tid:<24} {n}")
        return 0
    if args.cache_command == "verify":
        result = cache_mod.verify(cache, log=print)
        print(
            f"verified {result['objects']} objects, {result['records']} entries: "
            f"{result['corrupt']} corrupt, {result['dropped_records']} entries dropped, "
            f"{result['leftovers']} temp leftovers removed"
        )
        return 1 if result["corrupt"] or result["dropped_records"] else 0
    if args.cache_command == "gc":
        keep = None
        if args.keep:
            keep = set()
            load_plugins(args.debug)
            from engine.graph import load_graph
            from engine.scheduler import plan

            for pipeline in args.keep:
                graph = load_graph(pipeline, _registry(), types=_types())
                for state in plan(graph, cache, _registry()).values():
                    if state.key and state.status == "cached":
                        keep.add(state.key)
        max_size = None
        if args.max_size:
            try:
                max_size = cache_mod.parse_size(args.max_size)
            except ValueError as exc:
                raise UserError(f"--max-size: {exc}") from None
        result = cache_mod.gc(cache, keep, max_size, log=print)
        print(
            f"evicted {result['evicted']} entries, removed {result['objects_removed']} objects "
            f"({cache_mod.human_size(result['bytes_freed'])}), {result['leftovers']} temp "
            f"leftovers and {result['memos_removed']} stale no-op memos; "
            f"{cache_mod.human_size(result['bytes'])} remain"
        )
        return 0
    raise UserError("cache: expected info, verify or gc")


def cmd_presets(args: argparse.Namespace) -> int:
    from engine import presets as presets_mod

    pipeline_dir = Path(args.pipeline).resolve().parent if getattr(args, "pipeline", None) else None
    if args.presets_command == "list":
        roots = presets_mod.preset_roots(
            Path(args.from_pipeline).resolve().parent if args.from_pipeline else None
        )
        rows = presets_mod.list_presets(roots, args.type)
        for tid, name, path, description in rows:
            print(f"{tid}/{name}  {description}  ({os.path.relpath(path)})")
        if not rows:
            print("no presets found in: " + ", ".join(str(r) for r in roots))
        return 0
    if args.presets_command == "show":
        tid, slash, name = args.name.rpartition("/")
        if not slash or not tid or not name:
            raise UserError(f"presets show {args.name}: expected TYPE/NAME")
        roots = presets_mod.preset_roots(
            Path(args.from_pipeline).resolve().parent if args.from_pipeline else None
        )
        load_plugins(args.debug)
        registry = _registry()
        names = None
        if tid in registry:
            from engine.graph import _param_names

            names = _param_names(registry.get(tid).params)
        preset = presets_mod.load_preset(tid, name, roots, param_names=names)
        if tid in registry:
            _validate_preset_values(registry.get(tid), preset)
        import yaml

        print(
            f"# {preset.path}"
            + (f" (extends {', '.join(map(str, preset.chain[1:]))})" if preset.chain[1:] else "")
        )
        print(
            yaml.safe_dump(
                {"description": preset.description, "params": preset.params}, sort_keys=False
            ).rstrip()
        )
        return 0
    if args.presets_command == "save":
        import yaml

        from engine.fsutil import atomic_write_text

        graph = _load_graph(args)
        if args.node not in graph.nodes:
            from engine.spec import did_you_mean

            raise UserError(
                f"presets save: no node '{args.node}' in "
                f"{args.pipeline}{did_you_mean(args.node, list(graph.nodes))}"
            )
        rn = graph.nodes[args.node]
        params = {k: rn.display_params[k] for k in rn.display_params if k in rn.origins}
        base = Path(args.dir) if args.dir else (pipeline_dir or Path.cwd()) / "presets"
        target = base / rn.type.id / f"{args.name}.yaml"
        if target.exists() and not args.force:
            raise UserError(f"presets save: {target} exists (use --force to overwrite)")
        description = args.description or f"saved from {args.pipeline} node {args.node}"
        text = yaml.safe_dump({"description": description, "params": params}, sort_keys=False)
        atomic_write_text(target, text)
        print(f"wrote {target}")
        return 0
    raise UserError("presets: expected list, show or save")


def _validate_preset_values(node_type: Any, preset: Any) -> None:
    from pydantic import ValidationError

    from engine.spec import Problem

    try:
        node_type.params.model_validate(preset.params)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            if err.get("type") == "missing":
                continue
            loc = tuple(err.get("loc") or ())
            field = str(loc[0]) if loc else ""
            doc = preset.docs.get(field)
            mark = doc.at(("params", *loc)) if doc is not None else None
            problems.append(Problem(mark, f"param '{'.'.join(map(str, loc))}': {err.get('msg')}"))
        if problems:
            raise UserError(problems) from None


# -- argument parsing ---------------------------------------------------------------------------


def _run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("pipeline", help="pipeline YAML file")
    p.add_argument(
        "--set", action="append", metavar="NODE.PARAM=VALUE", help="override a param (YAML value)"
    )
    p.add_argument("--until", metavar="NODE", help="run only what NODE needs")
    p.add_argument(
        "--from", dest="from_", metavar="NODE", help="force NODE and everything below it"
    )
    p.add_argument("--force", action="append", metavar="NODE", help="re-run NODE even if cached")
    p.add_argument("--jobs", "-j", type=int, default=1, metavar="N", help="parallel branches")
    _cache_flag(p)


def _cache_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cache", metavar="DIR", help="cache folder (default $CUEGRAPH_CACHE or .cuegraph/cache)"
    )


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # exit 2 with a one-line cause (argparse's default, kept short)
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="cuegraph", description="cuegraph: node-graph dataflow for cartoon motion cues"
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks for user errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("run", help="run a pipeline (cached nodes are not re-run)")
    _run_flags(p)
    p.add_argument("--json", metavar="REPORT", help="write the run report as JSON")
    p.add_argument(
        "--quiet", "-q", action="store_true", help="no progress or summary unless a node fails"
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("batch", help="run many pipelines at once on Dask, sharing the cache")
    p.add_argument("pipelines", nargs="+", metavar="PIPELINE", help="pipeline YAML files")
    p.add_argument(
        "--set",
        action="append",
        metavar="NODE.PARAM=VALUE",
        help="override a param in every pipeline (each must have NODE)",
    )
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler (default: a local cluster)"
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes (default: one per core, at most one per pipeline)",
    )
    _cache_flag(p)
    p.add_argument("--json", metavar="REPORT", help="write every run's report as one JSON file")
    p.add_argument("--quiet", "-q", action="store_true", help="print only failed pipelines")
    p.set_defaults(func=cmd_batch)

    p = sub.add_parser("plan", help="show what would run and why")
    _run_flags(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("nodes", help="list node types")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_nodes)

    p = sub.add_parser("schema", help="JSON Schema of pipeline files")
    p.add_argument("--output", "-o", metavar="FILE")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("graph", help="draw a pipeline")
    p.add_argument("pipeline")
    p.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE")
    p.set_defaults(func=cmd_graph)

    p = sub.add_parser("cache", help="inspect and maintain the cache")
    csub = p.add_subparsers(dest="cache_command", required=True, parser_class=_Parser)
    for name, help_text in (
        ("info", "sizes and counts"),
        ("verify", "check every object's hash"),
        ("gc", "remove leftovers, evict entries"),
    ):
        c = csub.add_parser(name, help=help_text)
        c.add_argument("--cache", metavar="DIR")
        if name == "info":
            c.add_argument("--json", action="store_true")
        if name == "gc":
            c.add_argument(
                "--keep", nargs="+", metavar="PIPELINE", help="keep what these pipelines use"
            )
            c.add_argument("--max-size", metavar="SIZE", help="cap the store (e.g. 2G), LRU first")
    p.set_defaults(func=cmd_cache)

    p = sub.add_parser("presets", help="list, show and save presets")
    psub = p.add_subparsers(dest="presets_command", required=True, parser_class=_Parser)
    c = psub.add_parser("list")
    c.add_argument("type", nargs="?")
    c.add_argument(
        "--pipeline", dest="from_pipeline", metavar="FILE", help="include FILE's presets folder"
    )
    c = psub.add_parser("show")
    c.add_argument("name", metavar="TYPE/NAME")
    c.add_argument(
        "--pipeline", dest="from_pipeline", metavar="FILE", help="include FILE's presets folder"
    )
    c = psub.add_parser("save")
    c.add_argument("pipeline")
    c.add_argument("node")
    c.add_argument("name")
    c.add_argument("--dir", metavar="DIR", help="preset root (default: <pipeline folder>/presets)")
    c.add_argument("--description")
    c.add_argument("--force", action="store_true", help="overwrite an existing preset")
    c.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE")
    p.set_defaults(func=cmd_presets)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv
    for name in ("until", "from_", "force", "set"):
        if not hasattr(args, name):
            setattr(args, name, None)
    try:
        return args.func(args)
    except UserError as exc:
        if args.debug:
            import traceback

            traceback.print_exc()
        _print_user_error(exc)
        return 2
    except KeyboardInterrupt:
        _err("interrupted")
        return 130
    except BrokenPipeError:  # `cuegraph nodes --json | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
