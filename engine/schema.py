"""JSON Schema of pipeline files and of node types, built from a registry.

``pipeline_schema(registry)`` is what ``cuegraph schema`` prints; point yaml-language-server at it
(``# yaml-language-server: $schema=cuegraph-pipeline.schema.json`` on the first line of a pipeline,
or ``yaml.schemas`` in the editor settings) for validation and completion of node types, params
and ports. It is draft-07 (what yaml-language-server supports best); per node type it gives an
object with ``type`` const, ``preset``, ``params`` (the params model's schema, no unknown keys) and
``inputs`` (the node's input ports). Params required by the model are required only when the node
names no ``preset`` (a preset may supply them).
"""

from __future__ import annotations

import re
from typing import Any

from engine.registry import REGISTRY, NodeType, Registry

DRAFT = "http://json-schema.org/draft-07/schema#"
REF_PATTERN = r"^[A-Za-z_][A-Za-z0-9_-]*(\.[A-Za-z_][A-Za-z0-9_-]*)?$"


def params_schema(node_type: NodeType) -> dict[str, Any]:
    """The params model's JSON Schema (pydantic's, with its own ``$defs``)."""
    try:
        schema = node_type.params.model_json_schema()
    except Exception as exc:  # a param type pydantic cannot describe: stay permissive
        return {"type": "object", "description": f"(no JSON Schema: {type(exc).__name__}: {exc})"}
    if node_type.params.model_config.get("extra") != "allow":
        schema.setdefault("additionalProperties", False)
    for name, role in node_type.path_roles().items():
        prop = schema.get("properties", {}).get(name)
        if role.suffixes and isinstance(prop, dict):
            for branch in prop.get("anyOf", [prop]):  # ``Mp4File | None``: the string branch
                if branch.get("type") == "string":
                    branch["pattern"] = suffix_pattern(role.suffixes)
    return schema


def suffix_pattern(suffixes: tuple[str, ...]) -> str:
    """A JSON Schema (ECMA) pattern: empty, or ending in one of ``suffixes`` in any case."""
    alternatives = [
        "".join(f"[{c.lower()}{c.upper()}]" if c.isalpha() else re.escape(c) for c in suffix)
        for suffix in suffixes
    ]
    return f"^$|({'|'.join(alternatives)})$"


def _rewrite_refs(value: Any, prefix: str) -> Any:
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if k == "$ref" and isinstance(v, str) and v.startswith("#/$defs/"):
                out[k] = "#/definitions/" + prefix + v[len("#/$defs/") :]
            else:
                out[k] = _rewrite_refs(v, prefix)
        return out
    if isinstance(value, list):
        return [_rewrite_refs(v, prefix) for v in value]
    return value


def _safe(type_id: str) -> str:
    return type_id.replace(".", "_").replace("/", "_")


def node_schema(node_type: NodeType, definitions: dict[str, Any]) -> dict[str, Any]:
    prefix = _safe(node_type.id) + "__"
    params = params_schema(node_type)
    for name, sub in params.pop("$defs", {}).items():
        definitions[prefix + name] = _rewrite_refs(sub, prefix)
    params = _rewrite_refs(params, prefix)
    required = params.pop("required", [])
    params.pop("title", None)
    ref = {"type": "string", "pattern": REF_PATTERN}
    inputs: dict[str, Any] = {}
    for port, type_name in node_type.inputs.items():
        entry: dict[str, Any]
        if type_name.endswith("[]"):
            entry = {"anyOf": [ref, {"type": "array", "items": ref}]}
        else:
            entry = dict(ref)
        entry["description"] = f"{type_name}: upstream node, or node.port"
        inputs[port] = entry
    needed_inputs = [p for p in node_type.inputs if p not in node_type.optional_inputs]
    schema: dict[str, Any] = {
        "type": "object",
        "description": node_type.description or node_type.id,
        "properties": {
            "type": {"const": node_type.id},
            "description": {"type": "string"},
            "preset": {"type": "string", "description": f"a preset of {node_type.id}"},
            "params": params,
            "inputs": {
                "type": "object",
                "properties": inputs,
                "additionalProperties": False,
                **({"required": needed_inputs} if needed_inputs else {}),
            },
        },
        "required": ["type"] + (["inputs"] if needed_inputs else []),
        "additionalProperties": False,
    }
    if required:
        schema["if"] = {"not": {"required": ["preset"]}}
        schema["then"] = {"required": ["params"], "properties": {"params": {"required": required}}}
    return schema


def pipeline_schema(registry: Registry | None = None) -> dict[str, Any]:
    """JSON Schema (draft-07) of a pipeline file for the node types in ``registry``."""
    registry = registry if registry is not None else REGISTRY
    definitions: dict[str, Any] = {}
    ids = registry.ids()
    branches = []
    for type_id in ids:
        name = "node__" + _safe(type_id)
        definitions[name] = node_schema(registry.get(type_id), definitions)
        branches.append(
            {
                "if": {"properties": {"type": {"const": type_id}}, "required": ["type"]},
                "then": {"$ref": f"#/definitions/{name}"},
            }
        )
    node_any = {
        "type": "object",
        "properties": {
            "type": {"type": "string", "enum": ids, "description": "node type (cuegraph nodes)"},
        },
        "required": ["type"],
        "allOf": branches,
    }
    return {
        "$schema": DRAFT,
        "$id": "https://cuegraph.invalid/pipeline.schema.json",
        "title": "cuegraph pipeline",
        "type": "object",
        "properties": {
            "pipeline": {"type": "string", "description": "name of the pipeline"},
            "description": {"type": "string"},
            "nodes": {
                "type": "object",
                "description": "node id -> node",
                "propertyNames": {"pattern": r"^[A-Za-z_][A-Za-z0-9_-]*$"},
                "additionalProperties": {"$ref": "#/definitions/node"},
            },
        },
        "required": ["nodes"],
        "additionalProperties": False,
        "definitions": {"node": node_any, **definitions},
    }


def nodes_json(registry: Registry | None = None) -> dict[str, Any]:
    """``cuegraph nodes --json``: {type: {version, inputs, outputs, params: JSON Schema}}."""
    registry = registry if registry is not None else REGISTRY
    out: dict[str, Any] = {}
    for type_id in registry.ids():
        nt = registry.get(type_id)
        out[type_id] = {
            "version": nt.version,
            "inputs": dict(nt.inputs),
            "outputs": dict(nt.outputs),
            "params": params_schema(nt),
        }
        if nt.optional_inputs:
            out[type_id]["optional_inputs"] = sorted(nt.optional_inputs)
        if nt.description:
            out[type_id]["description"] = nt.description
    return out
