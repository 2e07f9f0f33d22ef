"""Engine overhead benchmark (not a test).

Measures, via the CLI in a subprocess (as users run it):
  * the interpreter's bare start-up (``python -c pass``),
  * a no-op re-run (everything cached) of a 10-node and a 200-node toy pipeline,
  * the per-node overhead of a run: (cold run of 200 trivial nodes - cold run of 10) / 190, each
    node storing an artifact and a record; also measured in-process (200 nodes, one Executor).

Toy nodes come from tests/engine/toy_nodes.py (``CUEGRAPH_PLUGINS``), so the figures are the
engine's own, not the cost of importing numpy-heavy node modules; the no-op re-run with the
builtin node plugin loaded as well is reported for information.

    .venv/bin/python bench/engine.py            # prints and writes bench/results/engine.json
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TOYS = REPO / "tests" / "engine"
PYTHON = sys.executable
CLI = [PYTHON, "-m", "engine.cli"]
_script = Path(PYTHON).parent / "cuegraph"
if _script.exists():
    CLI = [str(_script)]


def pipeline(n: int) -> str:
    lines = [f"pipeline: bench-{n}", "nodes:"]
    for i in range(n):
        if i % 10 == 0:
            lines.append(f"  n{i}: {{type: toy.const, params: {{value: {i}}}}}")
        else:
            lines.append(
                f"  n{i}: {{type: toy.scale, inputs: {{x: n{i - 1}}}, params: {{factor: 1.5}}}}"
            )
    return "\n".join(lines) + "\n"


def env(builtin: bool = False, **extra: str) -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(TOYS), str(REPO)])
    e["CUEGRAPH_PLUGINS"] = "toy_nodes:register"
    if not builtin:
        e["CUEGRAPH_NO_ENTRY_POINTS"] = "1"
    e.pop("CUEGRAPH_CACHE", None)
    e.pop("CUEGRAPH_NO_FASTPATH", None)
    e.pop("PYTHONDONTWRITEBYTECODE", None)  # measure what users get: bytecode cached
    e.update(extra)
    return e


CPU: dict[int, list[float]] = {}


def timed(cmd: list[str], cwd: Path, environ: dict[str, str], repeat: int) -> list[float]:
    """Wall times; the child's CPU time (user+sys) is kept in CPU[id(result)]."""
    times, cpu = [], []
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=cwd, env=environ, capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    CPU[id(times)] = cpu
    return times


def summary(times: list[float]) -> dict[str, float]:
    out = {
        "median_s": round(statistics.median(times), 4),
        "min_s": round(min(times), 4),
        "runs": len(times),
    }
    if id(times) in CPU:
        out["median_cpu_s"] = round(statistics.median(CPU[id(times)]), 4)
    return out


def in_process_overhead(n: int, root: Path) -> float:
    sys.path[:0] = [str(TOYS), str(REPO)]
    import toy_nodes

    from engine.cache import Cache
    from engine.graph import load_graph
    from engine.registry import Registry
    from engine.scheduler import Executor, Progress
    from engine.types import TypeRegistry

    reg, types = Registry(), TypeRegistry()
    toy_nodes.register(reg, types)
    (root / "inproc.yaml").write_text(pipeline(n))
    graph = load_graph(root / "inproc.yaml", reg, types=types)
    t0 = time.perf_counter()
    Executor(graph, Cache(root / "inproc-cache"), reg, types, progress=Progress(quiet=True)).run()
    return (time.perf_counter() - t0) / n


def main() -> None:
    repeat = int(os.environ.get("BENCH_REPEAT", "7"))
    root = Path(tempfile.mkdtemp(prefix="cuegraph-bench-"))
    results: dict[str, object] = {"python": sys.version.split()[0], "cpus": os.cpu_count()}
    try:
        startup = timed([PYTHON, "-c", "pass"], root, env(), repeat * 2)
        results["interpreter_startup"] = summary(startup)
        for n in (10, 200):
            folder = root / f"p{n}"
            folder.mkdir()
            (folder / "p.yaml").write_text(pipeline(n))
            cold = timed([*CLI, "run", "-q", "p.yaml"], folder, env(), 1)[0]
            noop = timed([*CLI, "run", "-q", "p.yaml"], folder, env(), repeat)
            results[f"noop_rerun_{n}_nodes"] = {
                **summary(noop),
                "over_startup_s": round(statistics.median(noop) - statistics.median(startup), 4),
            }
            full = timed(
                [*CLI, "run", "-q", "p.yaml"], folder, env(CUEGRAPH_NO_FASTPATH="1"), repeat
            )
            results[f"noop_rerun_{n}_nodes_without_memo"] = {
                **summary(full),
                "over_startup_s": round(statistics.median(full) - statistics.median(startup), 4),
            }
            results[f"cold_run_{n}_nodes_s"] = round(cold, 4)
            if n == 200:  # the fixed cost (imports, parsing) cancels out
                results["per_node_overhead_ms"] = round(
                    (cold - results["cold_run_10_nodes_s"]) / 190 * 1000, 3
                )
        builtin_folder = root / "p10"
        try:
            timed([*CLI, "run", "-q", "p.yaml"], builtin_folder, env(builtin=True), 1)
            noop_builtin = timed(
                [*CLI, "run", "-q", "p.yaml"], builtin_folder, env(builtin=True), repeat
            )
            results["noop_rerun_10_nodes_with_builtin_plugin"] = summary(noop_builtin)
            full_builtin = timed(
                [*CLI, "run", "-q", "p.yaml"],
                builtin_folder,
                env(builtin=True, CUEGRAPH_NO_FASTPATH="1"),
                repeat,
            )
            results["noop_rerun_10_nodes_with_builtin_plugin_without_memo"] = summary(full_builtin)
        except SystemExit as exc:  # nodes/ may be mid-edit by others
            results["noop_rerun_10_nodes_with_builtin_plugin"] = {"error": str(exc)[:300]}
        results["per_node_overhead_in_process_ms"] = round(in_process_overhead(200, root) * 1000, 3)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    noop10 = results["noop_rerun_10_nodes"]["over_startup_s"]  # type: ignore[index]
    results["goals"] = {
        "noop_10_within_0.3s_of_startup": noop10 <= 0.3,
        "per_node_overhead_under_5ms": results["per_node_overhead_ms"] < 5,  # type: ignore[operator]
    }
    out = REPO / "bench" / "results" / "engine.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
