"""Pipeline files: YAML loading that keeps the line and column of every key and value.

``yaml.safe_load`` forgets where things were; :func:`load_yaml` composes the document with a
``SafeLoader`` (no tags that construct objects), then builds plain dicts/lists/scalars while
recording a :class:`Mark` for every key and value by path, so any later error (a bad param value
found by pydantic, an unknown upstream node) can name ``file:line:column``.

A pipeline file::

    pipeline: metronome-anticipation      # optional name
    description: ...                      # optional
    nodes:
      clip: {type: video.read, params: {path: ../data/metronome.mp4}}
      snap: {type: cue.anticipation, preset: snappy, inputs: {pose: doll.pose}}

Structure errors are collected (several per file where possible) as :class:`Problem` and raised
together as :class:`PipelineError`.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from engine.errors import Mark, PipelineError, Problem, UserError

__all__ = ["Mark", "PipelineError", "Problem", "UserError"]

NODE_ID = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
PIPELINE_KEYS = ("pipeline", "description", "nodes")
NODE_KEYS = ("type", "params", "preset", "inputs", "description")


def did_you_mean(word: str, options: list[str] | tuple[str, ...] | Any) -> str:
    """`` (did you mean 'x'?)`` or ``""``."""
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


class _Loader(yaml.SafeLoader):
    pass


@dataclass
class Document:
    """A parsed YAML document: its plain value, and marks of keys and values by path."""

    file: str
    data: Any
    values: dict[tuple, Mark] = field(default_factory=dict)
    keys: dict[tuple, Mark] = field(default_factory=dict)

    def at(self, path: tuple, *, key: bool = False) -> Mark:
        """Mark of the value (or key) at ``path``; falls back to the nearest enclosing known "
        "mark."""
        table = self.keys if key else self.values
        probe = tuple(path)
        while probe:
            if probe in table:
                return table[probe]
            if probe in self.values:
                return self.values[probe]
            probe = probe[:-1]
        return self.values.get((), Mark(self.file, 1, 1))


def _mark(file: str, m: yaml.Mark) -> Mark:
    return Mark(file, m.line + 1, m.column + 1)


def load_yaml(text: str, file: str) -> Document:
    """Parse YAML text safely, keeping marks. Raises :class:`UserError` on a syntax error."""
    loader = _Loader(text)
    try:
        try:
            root = loader.get_single_node()
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            cause = exc.problem or exc.context or "invalid YAML"
            raise UserError(
                Problem(_mark(file, mark) if mark else Mark(file, 1, 1), f"YAML syntax: {cause}")
            ) from None
        except yaml.YAMLError as exc:
            raise UserError(Problem(Mark(file, 1, 1), f"YAML syntax: {exc}")) from None
        doc = Document(file, None)
        if root is None:
            doc.values[()] = Mark(file, 1, 1)
            return doc
        problems: list[Problem] = []

        def build(node: yaml.Node, path: tuple) -> Any:
            doc.values[path] = _mark(file, node.start_mark)
            if isinstance(node, yaml.MappingNode | yaml.SequenceNode) and node.tag not in (
                "tag:yaml.org,2002:map",
                "tag:yaml.org,2002:seq",
                "tag:yaml.org,2002:omap",
            ):
                raise UserError(
                    Problem(_mark(file, node.start_mark), f"YAML: tag {node.tag!r} is not allowed")
                )
            if isinstance(node, yaml.MappingNode):
                try:
                    loader.flatten_mapping(node)
                except yaml.MarkedYAMLError as exc:
                    raise UserError(
                        Problem(_mark(file, exc.problem_mark), f"YAML: {exc.problem}")
                    ) from None
                out: dict[Any, Any] = {}
                for key_node, value_node in node.value:
                    if not isinstance(key_node, yaml.ScalarNode):
                        problems.append(
                            Problem(_mark(file, key_node.start_mark), "YAML: keys must be scalars")
                        )
                        continue
                    key = loader.construct_object(key_node, deep=True)
                    if key in out:
                        problems.append(
                            Problem(_mark(file, key_node.start_mark), f"duplicate key '{key}'")
                        )
                    doc.keys[path + (key,)] = _mark(file, key_node.start_mark)
                    out[key] = build(value_node, path + (key,))
                return out
            if isinstance(node, yaml.SequenceNode):
                return [build(item, path + (i,)) for i, item in enumerate(node.value)]
            try:
                return loader.construct_object(node, deep=True)
            except yaml.constructor.ConstructorError as exc:
                mark = exc.problem_mark or node.start_mark
                raise UserError(Problem(_mark(file, mark), f"YAML: {exc.problem}")) from None

        doc.data = build(root, ())
        if problems:
            raise UserError(problems)
        return doc
    finally:
        loader.dispose()


def load_yaml_file(path: str | Path, display: str | None = None) -> Document:
    path = Path(path)
    name = display or str(path)
    from engine.fastpath import note_file

    note_file(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{name}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{name}: cannot read: {exc}") from None
    return load_yaml(text, name)


@dataclass
class InputRef:
    """``inputs: {port: node}`` or ``{port: node.port}``; ``port`` None means "the only output"."""

    node: str
    port: str | None
    mark: Mark

    def __str__(self) -> str:
        return self.node if self.port is None else f"{self.node}.{self.port}"


@dataclass
class NodeSpec:
    id: str
    type: str
    params: dict[str, Any]
    preset: str | None
    inputs: dict[str, list[InputRef]]
    input_is_list: dict[str, bool]
    mark: Mark  # the node id key
    type_mark: Mark
    description: str = ""


@dataclass
class PipelineSpec:
    path: Path  # absolute path of the pipeline file
    display: str  # as the user named it
    name: str
    description: str
    nodes: dict[str, NodeSpec]
    doc: Document

    @property
    def base_dir(self) -> Path:
        return self.path.parent


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(value), type(value).__name__
    )


def parse_pipeline(path: str | Path, display: str | None = None) -> PipelineSpec:
    """Load and structurally check a pipeline file (node types and params are checked in "
    "graph.py)."""
    path = Path(path)
    display = display or str(path)
    doc = load_yaml_file(path, display)
    problems: list[Problem] = []
    data = doc.data
    if not isinstance(data, dict):
        raise PipelineError(
            Problem(
                doc.at(()), f"a pipeline file is a mapping with 'nodes:', not {_type_name(data)}"
            )
        )
    for key in data:
        if key not in PIPELINE_KEYS:
            problems.append(
                Problem(
                    doc.at((key,), key=True),
                    f"unknown key '{key}'{did_you_mean(key, PIPELINE_KEYS)}",
                )
            )
    name = data.get("pipeline", path.stem)
    if not isinstance(name, str | int | float) or isinstance(name, bool):
        problems.append(Problem(doc.at(("pipeline",)), "'pipeline' must be a name (a string)"))
        name = path.stem
    description = data.get("description") or ""
    nodes_data = data.get("nodes")
    nodes: dict[str, NodeSpec] = {}
    if "nodes" not in data:
        problems.append(Problem(doc.at(()), "missing 'nodes:' (a mapping of node id -> node)"))
    elif not isinstance(nodes_data, dict):
        problems.append(
            Problem(
                doc.at(("nodes",)),
                f"'nodes' must be a mapping of node id -> node, not {_type_name(nodes_data)}",
            )
        )
    else:
        for node_id, body in nodes_data.items():
            spec = _parse_node(doc, node_id, body, problems)
            if spec is not None:
                nodes[spec.id] = spec
    if problems:
        raise PipelineError(problems)
    return PipelineSpec(path.resolve(), display, str(name), str(description), nodes, doc)


def _parse_node(doc: Document, node_id: Any, body: Any, problems: list[Problem]) -> NodeSpec | None:
    base = ("nodes", node_id)
    id_mark = doc.at(base, key=True)
    ok = True
    if not isinstance(node_id, str) or not NODE_ID.match(node_id):
        why = (
            " (no dots: 'node.port' names an output)"
            if isinstance(node_id, str) and "." in node_id
            else ""
        )
        problems.append(
            Problem(id_mark, f"bad node id '{node_id}': use letters, digits, '_' and '-'{why}")
        )
        ok = False
    if not isinstance(body, dict):
        problems.append(
            Problem(
                doc.at(base),
                f"node '{node_id}' must be a mapping with 'type:', not {_type_name(body)}",
            )
        )
        return None
    for key in body:
        if key not in NODE_KEYS:
            problems.append(
                Problem(
                    doc.at(base + (key,), key=True),
                    f"node '{node_id}': unknown key '{key}'{did_you_mean(key, NODE_KEYS)}",
                )
            )
            ok = False
    type_id = body.get("type")
    if "type" not in body:
        problems.append(Problem(id_mark, f"node '{node_id}': missing 'type:'"))
        ok = False
    elif not isinstance(type_id, str):
        problems.append(
            Problem(doc.at(base + ("type",)), f"node '{node_id}': 'type' must be a string")
        )
        ok = False
    params = body.get("params")
    if params is None:
        params = {}
    elif not isinstance(params, dict):
        problems.append(
            Problem(
                doc.at(base + ("params",)),
                f"node '{node_id}': 'params' must be a mapping, not {_type_name(params)}",
            )
        )
        ok = False
    preset = body.get("preset")
    if preset is not None and not isinstance(preset, str):
        problems.append(
            Problem(doc.at(base + ("preset",)), f"node '{node_id}': 'preset' must be a preset name")
        )
        ok = False
    inputs_data = body.get("inputs")
    inputs: dict[str, list[InputRef]] = {}
    is_list: dict[str, bool] = {}
    if inputs_data is None:
        inputs_data = {}
    if not isinstance(inputs_data, dict):
        problems.append(
            Problem(
                doc.at(base + ("inputs",)),
                f"node '{node_id}': 'inputs' must be a mapping of port -> node[.port]",
            )
        )
        ok = False
    else:
        for port, ref in inputs_data.items():
            where = base + ("inputs", port)
            refs = ref if isinstance(ref, list) else [ref]
            is_list[str(port)] = isinstance(ref, list)
            parsed: list[InputRef] = []
            for i, item in enumerate(refs):
                item_path = where + (i,) if isinstance(ref, list) else where
                mark = doc.at(item_path)
                if not isinstance(item, str) or not item:
                    problems.append(
                        Problem(
                            mark, f"node '{node_id}': input '{port}' must name a node or node.port"
                        )
                    )
                    ok = False
                    continue
                upstream, _, out_port = item.partition(".")
                if "." in out_port:
                    problems.append(
                        Problem(
                            mark,
                            f"node '{node_id}': input '{port}': '{item}' is not node or node.port",
                        )
                    )
                    ok = False
                    continue
                parsed.append(InputRef(upstream, out_port or None, mark))
            inputs[str(port)] = parsed
    if not ok:
        return None
    return NodeSpec(
        id=node_id,
        type=type_id,
        params=params,
        preset=preset,
        inputs=inputs,
        input_is_list=is_list,
        mark=id_mark,
        type_mark=doc.at(base + ("type",)),
        description=str(body.get("description") or ""),
    )
