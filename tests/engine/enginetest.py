"""Helpers for engine tests: toy registries, a pipeline workspace, CLI runners."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))

import toy_nodes  # noqa: E402

from engine.cache import Cache  # noqa: E402
from engine.graph import load_graph  # noqa: E402
from engine.registry import Registry  # noqa: E402
from engine.scheduler import Executor, Options, Progress, plan  # noqa: E402
from engine.types import TypeRegistry  # noqa: E402

PYTHON = sys.executable


def subprocess_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), str(REPO)])
    env["CUEGRAPH_PLUGINS"] = "toy_nodes:register"
    env["CUEGRAPH_NO_ENTRY_POINTS"] = "1"
    env.pop("CUEGRAPH_CACHE", None)
    env.pop("CUEGRAPH_PRESETS", None)
    env.update(extra)
    return env


class Workspace:
    """A folder with pipeline files, a cache and toy registries; runs in-process."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.cache_dir = root / "cache"
        self.cache = Cache(self.cache_dir)
        self.registry = Registry()
        self.types = TypeRegistry()
        toy_nodes.register(self.registry, self.types)

    def write(self, name: str, text: str) -> Path:
        path = self.root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
        return path

    def graph(self, pipeline: str = "p.yaml", sets: tuple[str, ...] = ()):
        return load_graph(
            self.root / pipeline, self.registry, overrides=sets, types=self.types, display=pipeline
        )

    def run(self, pipeline: str = "p.yaml", sets: tuple[str, ...] = (), **opts):
        graph = self.graph(pipeline, sets)
        ex = Executor(
            graph, self.cache, self.registry, self.types, Options(**opts), Progress(quiet=True)
        )
        return ex.run()

    def ran(self, pipeline: str = "p.yaml", sets: tuple[str, ...] = (), **opts) -> set[str]:
        return {nid for nid, s in self.run(pipeline, sets, **opts).items() if s.status == "ran"}

    def plan(self, pipeline: str = "p.yaml", sets: tuple[str, ...] = (), **opts):
        return plan(self.graph(pipeline, sets), self.cache, self.registry, Options(**opts))


def run_cli(
    args: list[str], cwd: Path, timeout: float = 60, **env: str
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PYTHON, "-m", "engine.cli", *args],
        cwd=cwd,
        env=subprocess_env(**env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
