"""Shared test fixtures: where the real clips are, a ctx stub for calling node run functions."""

from __future__ import annotations

import os
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("CUEGRAPH_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data beside the repo (CI and developers have it; a user's fresh clone may not)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real clips not present at {SHARED_DATA} (see README: ../shared/data)")
    return SHARED_DATA


@pytest.fixture
def ctx(tmp_path: Path):
    """A minimal RunContext for calling node run functions without the scheduler."""
    work = tmp_path / "work"
    work.mkdir()
    logs: list[str] = []
    return types.SimpleNamespace(
        node_id="test", workdir=work, progress=lambda *a, **k: None, log=logs.append, logs=logs
    )
