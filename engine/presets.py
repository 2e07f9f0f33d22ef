"""Presets: named params bundles for one node type, shared as YAML files (data, never code).

``<root>/<node-type>/<name>.yaml``::

    description: short, snappy anticipation for fast swings
    extends: default          # optional: another preset of the same node type
    params:
      emphasis: 1.5

Lookup order for ``preset: NAME`` on a node of type T (first file found wins):

1. ``<pipeline folder>/presets/T/NAME.yaml``
2. each root in ``$CUEGRAPH_PRESETS`` (``os.pathsep``-separated): ``<root>/T/NAME.yaml``
3. the shipped presets: ``<repo>/pipelines/presets/T/NAME.yaml``

``extends:`` is looked up the same way; a preset's own params override those it extends. Merge order
on a node: preset (with its extends chain) < the node's ``params`` < ``--set``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine.spec import Document, Mark, Problem, UserError, did_you_mean, load_yaml_file

PRESET_KEYS = ("description", "extends", "params")


def shipped_root() -> Path:
    return Path(__file__).resolve().parents[1] / "pipelines" / "presets"


def preset_roots(pipeline_dir: Path | None = None) -> list[Path]:
    roots: list[Path] = []
    if pipeline_dir is not None:
        roots.append(Path(pipeline_dir) / "presets")
    for item in os.environ.get("CUEGRAPH_PRESETS", "").split(os.pathsep):
        if item.strip():
            roots.append(Path(item.strip()))
    roots.append(shipped_root())
    seen: set[Path] = set()
    unique = []
    for root in roots:
        key = root.resolve() if root.exists() else root
        if key not in seen:
            seen.add(key)
            unique.append(root)
    return unique


def find_preset(type_id: str, name: str, roots: list[Path]) -> Path | None:
    from engine.fastpath import note_absent

    for root in roots:
        for suffix in (".yaml", ".yml"):
            candidate = root / type_id / f"{name}{suffix}"
            if candidate.is_file():
                return candidate
            note_absent(candidate)  # creating it later would shadow what we found
    return None


def available(type_id: str, roots: list[Path]) -> list[str]:
    names: set[str] = set()
    for root in roots:
        folder = root / type_id
        if folder.is_dir():
            names.update(p.stem for p in folder.iterdir() if p.suffix in (".yaml", ".yml"))
    return sorted(names)


@dataclass
class Preset:
    type_id: str
    name: str
    path: Path
    description: str
    params: dict[str, Any]  # merged over the extends chain
    marks: dict[str, Mark] = field(default_factory=dict)  # value mark of each param (its own file)
    docs: dict[str, Document] = field(default_factory=dict)  # param -> document it came from
    chain: list[Path] = field(default_factory=list)  # this file first, then what it extends


def _display(path: Path) -> str:
    try:
        return os.path.relpath(path)
    except ValueError:
        return str(path)


def load_preset(
    type_id: str,
    name: str,
    roots: list[Path],
    *,
    where: Mark | None = None,
    param_names: list[str] | None = None,
    allow_extra: bool = False,
    _chain: tuple[Path, ...] = (),
) -> Preset:
    """Load preset ``type_id/name`` with its ``extends`` chain; check keys and param names.

    ``where`` is the mark of the ``preset: NAME`` that asked for it (for "no such preset" errors);
    ``param_names`` are the node type's params (unknown names are errors with a did-you-mean).
    """
    path = find_preset(type_id, name, roots)
    if path is None:
        options = available(type_id, roots)
        hint = did_you_mean(name, options)
        known = f"; presets of {type_id}: {', '.join(options)}" if options and not hint else ""
        raise UserError(
            Problem(where, f"no preset '{name}' for node type '{type_id}'{hint}{known}")
        )
    resolved = path.resolve()
    if resolved in _chain:
        cycle = " -> ".join(_display(p) for p in (*_chain, resolved))
        raise UserError(Problem(where, f"preset extends cycle: {cycle}"))
    doc = load_yaml_file(path, _display(path))
    data = doc.data
    problems: list[Problem] = []
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UserError(Problem(doc.at(()), "a preset file is a mapping with 'params:'"))
    for key in data:
        if key not in PRESET_KEYS:
            problems.append(
                Problem(
                    doc.at((key,), key=True), f"unknown key '{key}'{did_you_mean(key, PRESET_KEYS)}"
                )
            )
    params = data.get("params") or {}
    if not isinstance(params, dict):
        problems.append(
            Problem(doc.at(("params",)), "'params' must be a mapping of param -> value")
        )
        params = {}
    if param_names is not None and not allow_extra:
        for key in params:
            if key not in param_names:
                problems.append(
                    Problem(
                        doc.at(("params", key), key=True),
                        f"unknown param '{key}' for node type "
                        f"'{type_id}'{did_you_mean(key, param_names)}",
                    )
                )
    extends = data.get("extends")
    if extends is not None and not isinstance(extends, str):
        problems.append(Problem(doc.at(("extends",)), "'extends' must be a preset name"))
        extends = None
    if problems:
        raise UserError(problems)
    merged: dict[str, Any] = {}
    marks: dict[str, Mark] = {}
    docs: dict[str, Document] = {}
    chain = [path]
    if extends:
        parent = load_preset(
            type_id,
            extends,
            roots,
            where=doc.at(("extends",)),
            param_names=param_names,
            allow_extra=allow_extra,
            _chain=(*_chain, resolved),
        )
        merged.update(parent.params)
        marks.update(parent.marks)
        docs.update(parent.docs)
        chain.extend(parent.chain)
    for key, value in params.items():
        merged[key] = value
        marks[key] = doc.at(("params", key))
        docs[key] = doc
    return Preset(
        type_id=type_id,
        name=name,
        path=path,
        description=str(data.get("description") or ""),
        params=merged,
        marks=marks,
        docs=docs,
        chain=chain,
    )


def list_presets(roots: list[Path], type_id: str | None = None) -> list[tuple[str, str, Path, str]]:
    """``(type, name, path, description)`` of every visible preset (the first of a name wins)."""
    from engine.spec import load_yaml_file as _load

    found: dict[tuple[str, str], Path] = {}
    for root in roots:
        if not root.is_dir():
            continue
        types = [root / type_id] if type_id else sorted(p for p in root.iterdir() if p.is_dir())
        for folder in types:
            if not folder.is_dir():
                continue
            for file in sorted(folder.iterdir()):
                if file.suffix in (".yaml", ".yml"):
                    found.setdefault((folder.name, file.stem), file)
    rows = []
    for (tid, name), path in sorted(found.items()):
        try:
            data = _load(path).data
            description = str(data.get("description") or "") if isinstance(data, dict) else ""
        except UserError:
            description = "(unreadable)"
        rows.append((tid, name, path, description))
    return rows
