"""Node types: id, version, params model, typed ports and a run function.

A node module declares its types with the ``@node`` decorator::

    class AnticipationParams(BaseModel):
        emphasis: float = Field(1.0, ge=0, le=10, description="depth of the dip, x |theta''(tau)|",
                                json_schema_extra={"unit": "1"})

    @node("cue.anticipation", version=1, params=AnticipationParams,
          inputs={"pose": "PoseTrajectory"}, outputs={"pose": "PoseTrajectory", "events": "Events"})
    def run_anticipation(ctx: RunContext, params: AnticipationParams, pose):
        return {"pose": ..., "events": ...}

Nodes register explicitly: ``nodes.register_all()`` imports the node modules, and the decorator
adds to ``REGISTRY`` (or to the ``registry=`` it is given). Paths in params are marked with
``InputFile``/``InputDir`` (read: resolved against the pipeline file, hashed by content into the
cache key) or ``OutputFile`` (written by the node: resolved against the pipeline file; in the key
as written).
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Protocol

from pydantic import BaseModel


class PathRole:
    """Marker in ``Annotated[str, PathRole("input")]``: how the engine treats a path param.

    ``suffixes`` (lower case, with the dot): the only file name endings the node handles; the
    graph check refuses others (a node that writes MP4 given ``shot.avi``)."""

    def __init__(self, role: str, suffixes: tuple[str, ...] = ()) -> None:
        if role not in ("input", "output"):
            raise ValueError(role)
        self.role = role
        self.suffixes = tuple(s.lower() for s in suffixes)

    def __repr__(self) -> str:
        return f"PathRole({self.role!r}, {self.suffixes!r})"


InputFile = Annotated[str, PathRole("input")]
"""A file (or folder) the node reads: resolved against the pipeline file; its content is in "
"the key."""
InputDir = Annotated[str, PathRole("input")]
"""A folder the node reads (same as InputFile: every file below it is hashed into the key)."""
OutputFile = Annotated[str, PathRole("output")]
"""A file the node writes outside the cache (a user-facing MP4/PNG): resolved, never overwritten
half-way (write to a temp file beside it, then rename)."""


def output_file(*suffixes: str) -> Any:
    """An OutputFile whose name must end in one of ``suffixes`` (".png"): the format it writes."""
    return Annotated[str, PathRole("output", suffixes)]


class RunContext(Protocol):
    """What a run function may use. The engine supplies it; nodes never import the scheduler."""

    node_id: str
    workdir: (
        Path  # an empty scratch folder of this run; files written here may be returned in artifacts
    )

    def progress(self, done: int, total: int | None = None, message: str = "") -> None: ...

    def log(self, message: str) -> None: ...


class NodeError(Exception):
    """A user-facing failure inside a node (bad input): the message is shown as is, no traceback.

    Say what is wrong with what, e.g. ``part 'beater', frame 12: no texture inside the outline``.
    """


@dataclass(frozen=True)
class NodeType:
    id: str
    version: int
    params: type[BaseModel]
    inputs: dict[str, str]
    outputs: dict[str, str]
    run: Callable[..., dict[str, Any]]
    optional_inputs: frozenset[str] = frozenset()
    description: str = ""
    module: str = ""
    code_hash: str = field(default="", compare=False)

    def path_roles(self) -> dict[str, PathRole]:
        """Param name -> its PathRole, for every path-valued param."""
        roles: dict[str, PathRole] = {}
        for name, info in self.params.model_fields.items():
            role = _path_role(info.metadata) or _path_role_in(info.annotation)
            if role is not None:
                roles[name] = role
        return roles


def _path_role(metadata: Any) -> PathRole | None:
    for meta in metadata or ():
        if isinstance(meta, PathRole):
            return meta
    return None


def _path_role_in(annotation: Any) -> PathRole | None:
    """PathRole anywhere inside an annotation (``InputFile | None``, ``list[InputFile]``)."""
    import typing

    if annotation is None:
        return None
    role = _path_role(getattr(annotation, "__metadata__", None))
    if role is not None:
        return role
    for arg in typing.get_args(annotation):
        role = _path_role_in(arg)
        if role is not None:
            return role
    return None


def module_code_hash(module_name: str) -> str:
    """sha256 of a module's source plus the same-package modules it imports (see "
    "engine.codehash)."""
    from engine.codehash import code_hash

    return code_hash(module_name)


class Registry:
    def __init__(self) -> None:
        self._nodes: dict[str, NodeType] = {}

    def add(self, node_type: NodeType) -> NodeType:
        if node_type.id in self._nodes and self._nodes[node_type.id].module != node_type.module:
            raise ValueError(f"node type {node_type.id!r} is registered twice")
        self._nodes[node_type.id] = node_type
        return node_type

    def get(self, type_id: str) -> NodeType:
        return self._nodes[type_id]

    def __contains__(self, type_id: str) -> bool:
        return type_id in self._nodes

    def ids(self) -> list[str]:
        return sorted(self._nodes)

    def code_hash(self, type_id: str) -> str:
        """Hash of the node's module source and the same-package modules it imports (cached)."""
        node_type = self._nodes[type_id]
        return module_code_hash(node_type.module) if node_type.module in sys.modules else ""

    def remove(self, type_id: str) -> None:
        self._nodes.pop(type_id, None)

    def __iter__(self):
        return iter(self.ids())

    def __len__(self) -> int:
        return len(self._nodes)


REGISTRY = Registry()


def node(
    type_id: str,
    *,
    version: int,
    params: type[BaseModel],
    inputs: dict[str, str],
    outputs: dict[str, str],
    optional_inputs: tuple[str, ...] = (),
    registry: Registry | None = None,
) -> Callable[[Callable[..., dict[str, Any]]], Callable[..., dict[str, Any]]]:
    """Register ``fn(ctx, params, **inputs) -> {output_port: value}`` as node type ``type_id``.

    ``inputs``/``outputs`` map port names to artifact type names (``"Overlay[]"``: a list port
    taking several upstream refs; ``"Any"``: any type). Ports in ``optional_inputs`` may be left
    unconnected; the run function then receives ``None`` for them.
    """

    def decorate(fn: Callable[..., dict[str, Any]]) -> Callable[..., dict[str, Any]]:
        (registry if registry is not None else REGISTRY).add(
            NodeType(
                id=type_id,
                version=version,
                params=params,
                inputs=dict(inputs),
                outputs=dict(outputs),
                run=fn,
                optional_inputs=frozenset(optional_inputs),
                description=(inspect.getdoc(fn) or "").split("\n\n")[0],
                module=fn.__module__,
            )
        )
        return fn

    return decorate
