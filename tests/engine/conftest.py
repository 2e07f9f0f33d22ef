"""Fixtures for engine tests (helpers live in enginetest.py, importable from the tests)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import toy_nodes  # noqa: E402
from enginetest import Workspace  # noqa: E402

from engine import cli  # noqa: E402


@pytest.fixture
def ws(tmp_path: Path) -> Workspace:
    return Workspace(tmp_path)


@pytest.fixture
def cli_main(monkeypatch, tmp_path: Path):
    """Run the CLI in-process with the toy nodes in the default registries (removed afterwards)."""
    from engine.registry import REGISTRY
    from engine.types import TYPES

    had_types = set(TYPES.names())
    toy_nodes.register()
    monkeypatch.setattr(cli, "_LOADED", True)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("CUEGRAPH_CACHE", raising=False)
    monkeypatch.delenv("CUEGRAPH_PRESETS", raising=False)

    def call(*args: str, capsys=None):
        from engine import fastpath

        fastpath.PROCESS_START = time.time()  # as if a new process started now
        return cli.main(list(args))

    yield call
    for type_id in [t for t in REGISTRY.ids() if t.startswith("toy.")]:
        REGISTRY.remove(type_id)
    for name in set(TYPES.names()) - had_types:
        TYPES._types.pop(name, None)
