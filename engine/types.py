"""Artifact types: what flows on an edge, and how it is stored.

An artifact type has a name (``"PoseTrajectory"``) and a codec. A codec writes a value into an
empty directory and reads it back; the content hash of an artifact is the hash of the files its
codec wrote (names and bytes), so two runs that produce the same value produce the same hash
(early cut-off).

The engine knows no domain types: ``nodes/`` registers them (``Video``, ``Doll``, ...) with
``register_type``. Codecs must be deterministic: same value -> same bytes.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class ArtifactType:
    """A named artifact type with its codec.

    save(value, directory) writes the value's files into ``directory`` (which exists and is empty).
    load(directory) returns the value; it may keep references to files inside ``directory`` (a
    ``Video`` handle streams frames from the MP4 stored there), which the cache never mutates.
    """

    name: str
    save: Callable[[Any, Path], None]
    load: Callable[[Path], Any]
    description: str = ""


class TypeRegistry:
    def __init__(self) -> None:
        self._types: dict[str, ArtifactType] = {}

    def register(self, artifact_type: ArtifactType) -> ArtifactType:
        existing = self._types.get(artifact_type.name)
        if existing is not None and existing != artifact_type:
            raise ValueError(f"artifact type {artifact_type.name!r} is registered twice")
        self._types[artifact_type.name] = artifact_type
        return artifact_type

    def get(self, name: str) -> ArtifactType:
        try:
            return self._types[name]
        except KeyError:
            raise KeyError(f"unknown artifact type {name!r}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._types

    def names(self) -> list[str]:
        return sorted(self._types)


TYPES = TypeRegistry()


def register_type(
    name: str,
    save: Callable[[Any, Path], None],
    load: Callable[[Path], Any],
    description: str = "",
) -> ArtifactType:
    """Register an artifact type in the default type registry."""
    return TYPES.register(ArtifactType(name, save, load, description))


def hash_directory(directory: Path) -> str:
    """sha256 over the sorted relative paths and bytes of every file below ``directory``."""
    digest = hashlib.sha256()
    for path in sorted(p for p in directory.rglob("*") if p.is_file()):
        rel = path.relative_to(directory).as_posix()
        digest.update(rel.encode() + b"\0")
        digest.update(str(path.stat().st_size).encode() + b"\0")
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def hash_file(path: str | os.PathLike[str]) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
