"""Toy node and artifact types for the engine tests (no dependency on nodes/).

``register(registry, types)`` fills the given registries (the defaults when None). Subprocess tests
load it with ``CUEGRAPH_PLUGINS=toy_nodes:register`` and ``PYTHONPATH=tests/engine``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from pydantic import BaseModel, Field

from engine.fsutil import atomic_output
from engine.registry import REGISTRY, InputFile, NodeError, OutputFile, Registry, node
from engine.types import TYPES, ArtifactType, TypeRegistry

SLEEPS: list[tuple[str, float, float]] = []  # (node id, start, end) of toy.sleep runs, in-process


def _save_number(value, directory: Path) -> None:
    (directory / "value.json").write_text(json.dumps(value))


def _load_number(directory: Path):
    return json.loads((directory / "value.json").read_text())


def _save_text(value, directory: Path) -> None:
    (directory / "text.txt").write_text(value)


def _load_text(directory: Path):
    return (directory / "text.txt").read_text()


def _save_blob(value, directory: Path) -> None:
    # value: (size in bytes, seconds to take): written in chunks, slowly
    size, seconds = value
    chunks = 20
    with open(directory / "blob.bin", "wb") as fh:
        for i in range(chunks):
            n = size // chunks + (size % chunks if i == chunks - 1 else 0)
            fh.write(bytes([(i + size) % 251]) * n)
            fh.flush()
            time.sleep(seconds / chunks)


def _load_blob(directory: Path):
    return (directory / "blob.bin").stat().st_size


class ConstParams(BaseModel):
    value: float = Field(
        1.0, ge=-1000, le=1000, description="the number", json_schema_extra={"unit": "1"}
    )


class ScaleParams(BaseModel):
    factor: float = Field(2.0, ge=0, le=100, description="multiplier")
    label: str = Field("x", description="a label")


class AddParams(BaseModel):
    offset: float = Field(0.0, description="added to the sum")


class RoundParams(BaseModel):
    digits: int = Field(0, ge=0, le=6, description="decimal digits kept")


class ReadParams(BaseModel):
    path: InputFile = Field(..., description="text file to read")


class WriteParams(BaseModel):
    path: OutputFile = Field(..., description="where to write the number")


class FailParams(BaseModel):
    fail: bool = Field(True, description="raise a NodeError")
    crash: bool = Field(False, description="raise a plain exception")


class BlobParams(BaseModel):
    size: int = Field(1 << 20, ge=1, description="bytes", json_schema_extra={"unit": "B"})
    seconds: float = Field(0.0, ge=0, description="time to write it")


class SleepParams(BaseModel):
    seconds: float = Field(0.2, ge=0, description="sleep")
    tag: str = Field("", description="changes the key")


class HeavyParams(BaseModel):
    value: float = Field(1.0, description="passed through")


class Empty(BaseModel):
    pass


def register(registry: Registry | None = None, types: TypeRegistry | None = None) -> None:
    registry = registry if registry is not None else REGISTRY
    types = types if types is not None else TYPES
    for t in (
        ArtifactType("Number", _save_number, _load_number),
        ArtifactType("Text", _save_text, _load_text),
        ArtifactType("Blob", _save_blob, _load_blob),
    ):
        if t.name not in types:
            types.register(t)

    @node(
        "toy.const",
        version=1,
        params=ConstParams,
        inputs={},
        outputs={"out": "Number"},
        registry=registry,
    )
    def const(ctx, params):
        """A constant number."""
        return {"out": params.value}

    @node(
        "toy.scale",
        version=1,
        params=ScaleParams,
        inputs={"x": "Number"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def scale(ctx, params, x):
        """x * factor."""
        ctx.progress(1, 1, "scaled")
        return {"out": x * params.factor}

    @node(
        "toy.add",
        version=1,
        params=AddParams,
        inputs={"a": "Number", "b": "Number"},
        outputs={"out": "Number"},
        optional_inputs=("b",),
        registry=registry,
    )
    def add(ctx, params, a, b):
        """a + b + offset."""
        return {"out": a + (b or 0) + params.offset}

    @node(
        "toy.round",
        version=1,
        params=RoundParams,
        inputs={"x": "Number"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def round_(ctx, params, x):
        """round(x)."""
        return {"out": round(x, params.digits)}

    @node(
        "toy.read",
        version=1,
        params=ReadParams,
        inputs={},
        outputs={"text": "Text"},
        registry=registry,
    )
    def read(ctx, params):
        """Read a text file."""
        return {"text": Path(params.path).read_text()}

    @node(
        "toy.length",
        version=1,
        params=Empty,
        inputs={"text": "Text"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def length(ctx, params, text):
        """len(text)."""
        return {"out": len(text)}

    @node(
        "toy.split",
        version=1,
        params=Empty,
        inputs={"x": "Number"},
        outputs={"int": "Number", "frac": "Number"},
        registry=registry,
    )
    def split(ctx, params, x):
        """Integer and fractional part."""
        return {"int": float(int(x)), "frac": x - int(x)}

    @node(
        "toy.sum",
        version=1,
        params=Empty,
        inputs={"xs": "Number[]"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def sum_(ctx, params, xs):
        """Sum of several numbers."""
        return {"out": sum(xs)}

    @node(
        "toy.write",
        version=1,
        params=WriteParams,
        inputs={"x": "Number"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def write(ctx, params, x):
        """Write the number to a user-facing file (none for an empty path)."""
        if not params.path:
            return {"out": x}
        with atomic_output(params.path) as tmp:
            Path(tmp).write_text(f"{x}\n")
        return {"out": x}

    @node(
        "toy.fail",
        version=1,
        params=FailParams,
        inputs={"x": "Number"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def fail(ctx, params, x):
        """Fails on purpose."""
        if params.crash:
            raise RuntimeError("boom")
        if params.fail:
            raise NodeError(f"input {x} is not acceptable")
        return {"out": x}

    @node(
        "toy.blob",
        version=1,
        params=BlobParams,
        inputs={},
        outputs={"out": "Blob"},
        registry=registry,
    )
    def blob(ctx, params):
        """A big artifact written slowly."""
        marker = os.environ.get("TOY_BLOB_MARKER")
        if marker:
            Path(marker).write_text("writing")
        return {"out": (params.size, params.seconds)}

    @node(
        "toy.sleep",
        version=1,
        params=SleepParams,
        inputs={"x": "Number"},
        outputs={"out": "Number"},
        registry=registry,
    )
    def sleep(ctx, params, x):
        """Sleep, then pass x through."""
        start = time.monotonic()
        time.sleep(params.seconds)
        SLEEPS.append((ctx.node_id, start, time.monotonic()))
        return {"out": x}

    @node(
        "toy.heavy",
        version=1,
        params=HeavyParams,
        inputs={},
        outputs={"out": "Number"},
        registry=registry,
    )
    def heavy(ctx, params):
        """Imports cv2 and scipy inside its run function, as node modules should."""
        import cv2  # noqa: F401
        import scipy.ndimage  # noqa: F401

        return {"out": params.value}
