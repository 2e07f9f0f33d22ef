"""Pipeline spec + registry -> a checked graph of resolved nodes.

Every check runs before any node does and reports ``file:line:column: cause``: unknown node type or
param (did-you-mean), bad param value (pydantic's error mapped back to the value's line, in the
pipeline, a preset file or the ``--set`` flag it came from), unknown preset, unknown upstream node
or port, port type mismatch, missing required input, missing input file, cycle.

The graph is a small adjacency structure of our own (``preds``/``succs`` in topological order)
rather than a networkx DiGraph: importing networkx costs ~0.15 s, more than the whole budget of a
no-op re-run. :meth:`Graph.to_networkx` builds the DiGraph for callers that want one.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine.presets import load_preset, preset_roots
from engine.registry import REGISTRY, NodeType, Registry
from engine.spec import (
    Mark,
    NodeSpec,
    PipelineError,
    PipelineSpec,
    Problem,
    UserError,
    _Loader,
    did_you_mean,
    parse_pipeline,
)

ANY = "Any"


def port_type_base(type_name: str) -> tuple[str, bool]:
    """``"Overlay[]"`` -> ("Overlay", True): a list port takes several upstream refs."""
    if type_name.endswith("[]"):
        return type_name[:-2], True
    return type_name, False


def types_compatible(produced: str, expected: str) -> bool:
    base, _ = port_type_base(expected)
    return produced == base or ANY in (produced, base)


@dataclass
class SetOverride:
    """One ``--set NODE.PARAM=VALUE`` flag."""

    flag: str
    node: str
    param: str
    value: Any


def parse_set(flag: str) -> SetOverride:
    text = flag
    name, eq, raw = text.partition("=")
    node_id, dot, param = name.strip().partition(".")
    if not eq or not dot or not node_id or not param:
        raise UserError(f"--set {flag}: expected NODE.PARAM=VALUE")
    import yaml

    try:
        value = yaml.load(raw, Loader=_Loader) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise UserError(f"--set {flag}: value is not valid YAML: {exc}") from None
    return SetOverride(flag, node_id, param.strip(), value)


@dataclass
class Origin:
    """Where a param value came from: a pipeline/preset document path, or a --set flag."""

    mark: Mark | None
    flag: str | None = None
    doc: Any = None
    path: tuple = ()

    def locate(self, rest: tuple = ()) -> Mark | None:
        if self.doc is not None:
            return self.doc.at(self.path + tuple(rest))
        return self.mark


@dataclass
class ResolvedNode:
    id: str
    spec: NodeSpec
    type: NodeType
    params: Any  # the validated params model, paths resolved to absolute (what run() gets)
    display_params: dict[str, Any]  # JSON form with paths as written (plan, reports, key)
    input_files: dict[str, list[Path]]  # InputFile params -> absolute paths
    output_files: dict[str, Path]  # OutputFile params -> absolute path
    inputs: dict[str, list[tuple[str, str]]]  # port -> [(upstream id, upstream port)]
    list_ports: frozenset[str] = frozenset()
    origins: dict[str, Origin] = field(default_factory=dict)
    preset_name: str | None = None


@dataclass
class Graph:
    spec: PipelineSpec
    nodes: dict[str, ResolvedNode]  # in topological order
    preds: dict[str, list[str]]
    succs: dict[str, list[str]]
    overrides: list[SetOverride] = field(default_factory=list)

    def order(self) -> list[str]:
        return list(self.nodes)

    def ancestors(self, node_id: str) -> set[str]:
        return _reachable(self.preds, node_id)

    def descendants(self, node_id: str) -> set[str]:
        return _reachable(self.succs, node_id)

    def to_networkx(self):
        import networkx as nx

        g = nx.DiGraph()
        for node_id, node in self.nodes.items():
            g.add_node(node_id, type=node.type.id)
        for node_id, node in self.nodes.items():
            for port, refs in node.inputs.items():
                for up, up_port in refs:
                    g.add_edge(up, node_id, src_port=up_port, dst_port=port)
        return g


def _param_names(model: Any) -> list[str]:
    names: list[str] = []
    for name, info in model.model_fields.items():
        names.append(name)
        if info.alias:
            names.append(info.alias)
    return names


def _allows_extra(model: Any) -> bool:
    return model.model_config.get("extra") == "allow"


def _fmt(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def resolve_params(
    spec: PipelineSpec,
    node: NodeSpec,
    node_type: NodeType,
    overrides: list[SetOverride],
    roots: list[Path],
    problems: list[Problem],
) -> tuple[Any, dict[str, Any], dict[str, Origin], dict[str, list[Path]], dict[str, Path]] | None:
    """Merge preset < node params < --set, validate, resolve paths. Appends problems; None if "
    "bad."""
    model = node_type.params
    names = _param_names(model)
    allow_extra = _allows_extra(model)
    merged: dict[str, Any] = {}
    origins: dict[str, Origin] = {}
    bad = False
    if node.preset:
        try:
            preset = load_preset(
                node_type.id,
                node.preset,
                roots,
                where=spec.doc.at(("nodes", node.id, "preset")),
                param_names=names,
                allow_extra=allow_extra,
            )
        except UserError as exc:
            problems.extend(exc.problems)
            return None
        for key, value in preset.params.items():
            merged[key] = value
            doc = preset.docs[key]
            origins[key] = Origin(preset.marks[key], doc=doc, path=("params", key))
    for key, value in node.params.items():
        if not allow_extra and key not in names:
            problems.append(
                Problem(
                    spec.doc.at(("nodes", node.id, "params", key), key=True),
                    f"node '{node.id}': unknown param '{key}' for "
                    f"{node_type.id}{did_you_mean(key, names)}",
                )
            )
            bad = True
            continue
        merged[key] = value
        origins[key] = Origin(None, doc=spec.doc, path=("nodes", node.id, "params", key))
    for ov in overrides:
        if ov.node != node.id:
            continue
        if not allow_extra and ov.param not in names:
            problems.append(
                Problem(
                    None,
                    f"--set {ov.flag}: node '{node.id}' ({node_type.id}) has no param "
                    f"'{ov.param}'{did_you_mean(ov.param, names)}",
                )
            )
            bad = True
            continue
        merged[ov.param] = ov.value
        origins[ov.param] = Origin(None, flag=ov.flag)
    if bad:
        return None
    from pydantic import ValidationError

    try:
        validated = model.model_validate(merged)
    except ValidationError as exc:
        for err in exc.errors():
            loc = tuple(err.get("loc") or ())
            field_name = str(loc[0]) if loc else None
            where = ".".join(str(p) for p in loc) or "params"
            if err.get("type") == "missing":
                problems.append(
                    Problem(
                        node.mark,
                        f"node '{node.id}' ({node_type.id}): missing required param '{where}'",
                    )
                )
                continue
            msg = err.get("msg", "invalid value")
            value = err.get("input")
            got = f" (got {_fmt(value)})" if not isinstance(value, dict) else ""
            origin = origins.get(field_name) if field_name else None
            if origin is not None and origin.flag is not None:
                problems.append(Problem(None, f"--set {origin.flag}: param '{where}': {msg}{got}"))
            else:
                mark = origin.locate(loc[1:]) if origin is not None else node.mark
                problems.append(Problem(mark, f"node '{node.id}': param '{where}': {msg}{got}"))
        return None
    # paths: resolve against the pipeline file; InputFile must exist
    roles = node_type.path_roles()
    display = validated.model_dump(mode="json")
    updates: dict[str, Any] = {}
    input_files: dict[str, list[Path]] = {}
    output_files: dict[str, Path] = {}
    for name, path_role in roles.items():
        role = path_role.role
        value = getattr(validated, name)
        if value is None or (role == "output" and value == ""):
            continue  # no file (an empty output path is how several nodes say so)
        values = value if isinstance(value, list | tuple) else [value]
        listed = isinstance(value, list | tuple)
        if role == "input" and "" in values:
            # it would resolve to the pipeline's own folder and hash all of it
            i = values.index("")
            problems.append(
                _path_problem(node, name, origins, (i,) if listed else (), "empty path")
            )
            bad = True
            continue
        resolved = [
            Path(os.path.normpath(spec.base_dir / os.path.expanduser(str(v)))) for v in values
        ]
        updates[name] = [str(p) for p in resolved] if listed else str(resolved[0])
        if role == "input":
            for i, p in enumerate(resolved):
                if not p.exists():
                    what = f"missing input file {values[i]} ({p})"
                    problems.append(
                        _path_problem(node, name, origins, (i,) if listed else (), what)
                    )
                    bad = True
            input_files[name] = resolved
        else:
            out = resolved[0]
            what = _output_path_problem(str(values[0]), out, path_role.suffixes)
            if what is not None:
                problems.append(_path_problem(node, name, origins, (), what))
                bad = True
            output_files[name] = out
    if bad:
        return None
    run_params = validated.model_copy(update=updates) if updates else validated
    return run_params, display, origins, input_files, output_files


def _path_problem(node, name: str, origins: dict, rest: tuple, what: str) -> Problem:
    """A path param's problem, placed where its value came from (a ``--set`` flag, or the
    document's mark of the value, item ``rest`` of a list)."""
    origin = origins.get(name)
    if origin is not None and origin.flag is not None:
        return Problem(None, f"--set {origin.flag}: {what}")
    mark = origin.locate(rest) if origin is not None else node.mark
    return Problem(mark, f"node '{node.id}': param '{name}': {what}")


def _output_path_problem(shown: str, out: Path, suffixes: tuple[str, ...]) -> str | None:
    """Why ``out`` cannot be written as a file (its name does not end in one of ``suffixes``, the
    formats the node writes; it is a folder, or lies under a file), or None."""
    if suffixes and out.suffix.lower() not in suffixes:
        ending = f"'{out.suffix}'" if out.suffix else "no ending"
        return f"output {shown} has {ending}; this param writes {' or '.join(suffixes)}"
    blocker = next((a for a in [out, *out.parents] if a.exists()), None)
    if blocker == out and out.is_dir():
        return f"output {shown} is a folder ({out})"
    if blocker is not None and blocker != out and not blocker.is_dir():
        return f"output {shown} cannot be made: {blocker} is a file, not a folder"
    return None


def build_graph(
    spec: PipelineSpec,
    registry: Registry | None = None,
    overrides: list[SetOverride] | tuple = (),
    types: Any = None,
    roots: list[Path] | None = None,
) -> Graph:
    """Check everything and resolve every node. Raises :class:`PipelineError` listing all "
    "problems."""
    registry = registry if registry is not None else REGISTRY
    roots = roots if roots is not None else preset_roots(spec.base_dir)
    overrides = list(overrides)
    problems: list[Problem] = []
    for ov in overrides:
        if ov.node not in spec.nodes:
            problems.append(
                Problem(
                    None,
                    f"--set {ov.flag}: no node '{ov.node}' in "
                    f"{spec.display}{did_you_mean(ov.node, list(spec.nodes))}",
                )
            )
    resolved: dict[str, ResolvedNode] = {}
    for node in spec.nodes.values():
        if node.type not in registry:
            problems.append(
                Problem(
                    node.type_mark,
                    f"node '{node.id}': unknown node type "
                    f"'{node.type}'{did_you_mean(node.type, registry.ids())}",
                )
            )
            continue
        node_type = registry.get(node.type)
        result = resolve_params(spec, node, node_type, overrides, roots, problems)
        if result is None:
            continue
        run_params, display, origins, input_files, output_files = result
        resolved[node.id] = ResolvedNode(
            id=node.id,
            spec=node,
            type=node_type,
            params=run_params,
            display_params=display,
            input_files=input_files,
            output_files=output_files,
            inputs={},
            origins=origins,
            preset_name=node.preset,
        )
    # wiring
    for node in spec.nodes.values():
        if node.id not in resolved:
            continue
        rn = resolved[node.id]
        node_type = rn.type
        list_ports = set()
        for port, refs in node.inputs.items():
            if port not in node_type.inputs:
                mark = spec.doc.at(("nodes", node.id, "inputs", port), key=True)
                ports = list(node_type.inputs)
                problems.append(
                    Problem(
                        mark,
                        f"node '{node.id}': {node_type.id} has no input port '{port}'"
                        f"{did_you_mean(port, ports)}; its inputs: {', '.join(ports) or 'none'}",
                    )
                )
                continue
            expected = node_type.inputs[port]
            _base, is_list = port_type_base(expected)
            if is_list:
                list_ports.add(port)
            elif len(refs) != 1 or node.input_is_list.get(port):
                if len(refs) != 1:
                    problems.append(
                        Problem(
                            refs[0].mark if refs else node.mark,
                            f"node '{node.id}': input '{port}' takes one upstream, not {len(refs)}",
                        )
                    )
                    continue
            wired: list[tuple[str, str]] = []
            for ref in refs:
                if ref.node not in spec.nodes:
                    problems.append(
                        Problem(
                            ref.mark,
                            f"node '{node.id}': input '{port}': no node '{ref.node}' in the "
                            "pipeline"
                            f"{did_you_mean(ref.node, list(spec.nodes))}",
                        )
                    )
                    continue
                up_spec = spec.nodes[ref.node]
                if up_spec.type not in registry:
                    continue  # already reported
                up_type = registry.get(up_spec.type)
                outputs = list(up_type.outputs)
                if ref.port is None:
                    if len(outputs) != 1:
                        problems.append(
                            Problem(
                                ref.mark,
                                f"node '{node.id}': input '{port}': '{ref.node}' has outputs "
                                f"{', '.join(outputs)}; write '{ref.node}.<port>'",
                            )
                        )
                        continue
                    up_port = outputs[0]
                else:
                    up_port = ref.port
                    if up_port not in up_type.outputs:
                        problems.append(
                            Problem(
                                ref.mark,
                                f"node '{node.id}': input '{port}': '{ref.node}' "
                                f"({up_type.id}) has no "
                                f"output port '{up_port}'{did_you_mean(up_port, outputs)}; its "
                                "outputs: "
                                f"{', '.join(outputs) or 'none'}",
                            )
                        )
                        continue
                produced = up_type.outputs[up_port]
                if not types_compatible(produced, expected):
                    problems.append(
                        Problem(
                            ref.mark,
                            f"port type mismatch: {ref.node}.{up_port} ({up_type.id}) gives "
                            f"{produced}, "
                            f"but {node.id}.{port} ({node_type.id}) takes {expected}",
                        )
                    )
                    continue
                wired.append((ref.node, up_port))
            rn.inputs[port] = wired
        rn.list_ports = frozenset(list_ports)
        for port, type_name in node_type.inputs.items():
            if port not in node.inputs and port not in node_type.optional_inputs:
                problems.append(
                    Problem(
                        node.mark,
                        f"node '{node.id}' ({node_type.id}): missing required input '{port}' "
                        f"({type_name})",
                    )
                )
    if types is not None:
        for rn in resolved.values():
            for port, type_name in rn.type.outputs.items():
                base, _ = port_type_base(type_name)
                if base != ANY and base not in types:
                    problems.append(
                        Problem(
                            rn.spec.type_mark,
                            f"node type {rn.type.id}: output '{port}' has unregistered "
                            f"artifact type '{base}'",
                        )
                    )
    # two nodes writing the same user-facing file would overwrite each other
    writers: dict[Path, str] = {}
    for rn in resolved.values():
        for name, path in rn.output_files.items():
            if path in writers:
                origin = rn.origins.get(name)
                mark = origin.locate() if origin is not None else rn.spec.mark
                problems.append(
                    Problem(
                        mark,
                        f"node '{rn.id}': param '{name}': {rn.display_params.get(name)} is also "
                        f"written by node '{writers[path]}'",
                    )
                )
            else:
                writers[path] = rn.id
    # cycles (on the edges we could wire)
    preds = {
        nid: sorted({up for refs in rn.inputs.values() for up, _ in refs})
        for nid, rn in resolved.items()
    }
    cycle = _find_cycle(list(spec.nodes), {k: v for k, v in preds.items()})
    if cycle:
        first = spec.nodes[cycle[0]]
        problems.append(Problem(first.mark, "cycle: " + " -> ".join(cycle)))
    if problems:
        raise PipelineError(_sorted_problems(problems))
    order = _topo_order(list(spec.nodes), preds)
    succs: dict[str, list[str]] = {nid: [] for nid in order}
    for nid in order:
        for up in preds[nid]:
            succs[up].append(nid)
    return Graph(
        spec=spec,
        nodes={nid: resolved[nid] for nid in order},
        preds={nid: preds[nid] for nid in order},
        succs=succs,
        overrides=overrides,
    )


def _sorted_problems(problems: list[Problem]) -> list[Problem]:
    def key(p: Problem):
        if p.mark is None:
            return (0, "", 0, 0)
        return (1, p.mark.file, p.mark.line, p.mark.column)

    return sorted(problems, key=key)


def _find_cycle(ids: list[str], preds: dict[str, list[str]]) -> list[str] | None:
    """A cycle as [a, b, ..., a] in data-flow direction, or None."""
    state: dict[str, int] = {}
    for start in ids:
        if start in state or start not in preds:
            continue
        stack: list[tuple[str, int]] = [(start, 0)]
        path: list[str] = []
        while stack:
            nid, i = stack.pop()
            if i == 0:
                state[nid] = 1
                path.append(nid)
            deps = preds.get(nid, [])
            if i < len(deps):
                stack.append((nid, i + 1))
                dep = deps[i]
                if state.get(dep) == 1:
                    loop = path[path.index(dep) :]
                    # path follows preds (consumer -> producer); print data-flow order
                    flow = list(reversed(loop))
                    first = min(range(len(flow)), key=lambda k: ids.index(flow[k]))
                    flow = flow[first:] + flow[:first]  # start at the node first in the file
                    return [*flow, flow[0]]
                if dep not in state and dep in preds:
                    stack.append((dep, 0))
            else:
                state[nid] = 2
                path.pop()
    return None


def _topo_order(ids: list[str], preds: dict[str, list[str]]) -> list[str]:
    """Kahn's algorithm, stable in file order."""
    remaining = {nid: len(preds[nid]) for nid in ids}
    succ: dict[str, list[str]] = {nid: [] for nid in ids}
    for nid in ids:
        for up in preds[nid]:
            succ[up].append(nid)
    position = {nid: i for i, nid in enumerate(ids)}
    import heapq

    ready = [(position[n], n) for n in ids if remaining[n] == 0]
    heapq.heapify(ready)
    order: list[str] = []
    while ready:
        _, nid = heapq.heappop(ready)
        order.append(nid)
        for s in succ[nid]:
            remaining[s] -= 1
            if remaining[s] == 0:
                heapq.heappush(ready, (position[s], s))
    return order


def load_graph(
    path: str | Path,
    registry: Registry | None = None,
    overrides: list[str] | tuple = (),
    types: Any = None,
    display: str | None = None,
) -> Graph:
    """Parse, resolve and check a pipeline file with ``--set`` flags (strings)."""
    parsed = [parse_set(flag) for flag in overrides]
    spec = parse_pipeline(path, display)
    return build_graph(spec, registry, parsed, types)


def mermaid(graph: Graph) -> str:
    lines = ["flowchart LR"]
    for nid, rn in graph.nodes.items():
        lines.append(f'  {_safe(nid)}["{nid}<br/><small>{rn.type.id}</small>"]')
    for nid, rn in graph.nodes.items():
        for port, refs in rn.inputs.items():
            for up, up_port in refs:
                label = port if port == up_port else f"{up_port} → {port}"
                lines.append(f"  {_safe(up)} -->|{label}| {_safe(nid)}")
    return "\n".join(lines) + "\n"


def dot(graph: Graph) -> str:
    lines = [
        f'digraph "{graph.spec.name}" {{',
        "  rankdir=LR;",
        "  node [shape=box, fontname=Helvetica];",
    ]
    for nid, rn in graph.nodes.items():
        lines.append(f'  "{nid}" [label="{nid}\\n{rn.type.id}"];')
    for nid, rn in graph.nodes.items():
        for port, refs in rn.inputs.items():
            for up, up_port in refs:
                label = port if port == up_port else f"{up_port} -> {port}"
                lines.append(f'  "{up}" -> "{nid}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def _safe(node_id: str) -> str:
    return "n_" + node_id.replace("-", "_")


def _reachable(edges: dict[str, list[str]], start: str) -> set[str]:
    """Every node reachable from ``start`` along ``edges`` (not ``start`` itself, unless in a cycle)."""
    seen: set[str] = set()
    stack = list(edges[start])
    while stack:
        item = stack.pop()
        if item not in seen:
            seen.add(item)
            stack.extend(edges[item])
    return seen
