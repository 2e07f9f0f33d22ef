"""Code hash of a node type: its module's source plus the same-package modules it imports.

Imports are found by scanning the AST of each source file (``import a.b``, ``from a import b``,
``from .b import c``, also inside functions), never by importing, so hashing has no side effects and
costs no heavy imports. Only modules of the node module's own top-level package are followed
(``nodes.anticipation`` -> ``nodes.kinematics``): editing a shared helper re-runs the nodes that use
it, while editing an unrelated node module re-runs nothing else. Package ``__init__`` files are
not added implicitly (``nodes/__init__.py`` imports every node module in ``register_all``); they
count only when a name is imported from the package itself (``from nodes import helper_function``).

Hashes are cached per process and per file (mtime_ns, size), so a pipeline of 200 nodes from 10
modules reads and parses each module once. ``use_scan_memo`` keeps the scans (the source's sha256
and its imports, by (size, mtime_ns, inode)) across processes too: parsing the demo's 13 node
modules and the helpers they import took ~0.5 s of every run, which a cue change re-pays.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import json
import os
import sys
import threading
import time
from pathlib import Path

from engine.fsutil import RACY_SECONDS, merge_json_memo

Imports = list[tuple[str, tuple[str, ...]]]
_lock = threading.Lock()
_imports_cache: dict[str, tuple[tuple[int, int, int], bytes, Imports]] = {}
_hash_cache: dict[str, str] = {}
_scan_memo: dict[str, list] = {}  # path -> [size, mtime_ns, inode, sha256 hex, imports]
_scan_new: dict[str, list] = {}
_scan_path: Path | None = None


def _scan(path: str, stamp: tuple[int, int, int]) -> tuple[bytes, Imports]:
    """sha256 of a file's bytes and its raw imports ``(absolute module name or relative spec,
    names)``: from the scan memo if its stamp matches, else read and parsed."""
    entry = _scan_memo.get(path)
    if entry is not None and tuple(entry[:3]) == stamp:
        try:
            return bytes.fromhex(entry[3]), [(spec, tuple(names)) for spec, names in entry[4]]
        except (TypeError, ValueError, IndexError):
            pass  # a damaged entry: scan again
    with open(path, "rb") as fh:
        source = fh.read()
    imports: Imports = []
    try:
        tree = ast.parse(source, filename=path)
    except SyntaxError:
        tree = None
    if tree is not None:
        for item in ast.walk(tree):
            if isinstance(item, ast.Import):
                for alias in item.names:
                    imports.append((alias.name, ()))
            elif isinstance(item, ast.ImportFrom):
                names = tuple(alias.name for alias in item.names)
                imports.append(("." * item.level + (item.module or ""), names))
    digest = hashlib.sha256(source).digest()
    if _scan_path is not None and time.time() - stamp[1] / 1e9 > RACY_SECONDS:
        _scan_new[path] = _scan_memo[path] = [*stamp, digest.hex(), imports]
    return digest, imports


def _read(path: str) -> tuple[bytes, Imports]:
    """sha256 of a file's bytes and its raw imports (see ``_scan``); cached per process."""
    st = os.stat(path)
    stamp = (st.st_size, st.st_mtime_ns, st.st_ino)
    cached = _imports_cache.get(path)
    if cached is not None and cached[0] == stamp:
        return cached[1], cached[2]
    digest, imports = _scan(path, stamp)
    _imports_cache[path] = (stamp, digest, imports)
    return digest, imports


def use_scan_memo(path: str | os.PathLike[str]) -> None:
    """Read and keep source scans in the JSON file ``path`` (written by ``save_scan_memo``)."""
    global _scan_path
    try:
        with open(path, "rb") as fh:
            data = json.loads(fh.read())
    except (OSError, ValueError):
        data = {}
    with _lock:
        _scan_path = Path(path)
        _scan_memo.clear()
        _scan_memo.update(data if isinstance(data, dict) else {})


def save_scan_memo() -> None:
    """Merge this process's new scans into the memo file (atomically; files gone are dropped),
    and stop using it."""
    global _scan_path
    with _lock:
        path, _scan_path = _scan_path, None
        _scan_memo.clear()
        if path is None or not _scan_new or not path.parent.is_dir():
            _scan_new.clear()
            return
        with contextlib.suppress(OSError):  # a memo only: a read-only cache goes without
            merge_json_memo(path, _scan_new)
        _scan_new.clear()


def _module_file(root: Path, top: str, module: str) -> str | None:
    """File of ``module`` (dotted, inside package ``top`` rooted at ``root``), or None."""
    parts = module.split(".")
    if parts[0] != top:
        return None
    base = root.joinpath(*parts[1:]) if len(parts) > 1 else root
    init = base / "__init__.py"
    if init.is_file():
        return str(init)
    if len(parts) > 1:
        mod = base.with_suffix(".py")
        if mod.is_file():
            return str(mod)
    return None


def _package_of(module: str, path: str) -> str:
    return module if path.endswith("__init__.py") else module.rpartition(".")[0]


def _resolve(
    module: str, path: str, spec: str, names: tuple[str, ...], root: Path, top: str
) -> list[str]:
    """Files inside package ``top`` that an import statement in ``module`` refers to."""
    if spec.startswith("."):
        level = len(spec) - len(spec.lstrip("."))
        package = _package_of(module, path)
        for _ in range(level - 1):
            package = package.rpartition(".")[0]
        rest = spec[level:]
        target = f"{package}.{rest}" if rest and package else (rest or package)
    else:
        target = spec
    if not target or target.split(".")[0] != top:
        return []
    found: list[str] = []
    if names:  # from target import a, b: each may be a submodule or a name defined in target
        for name in names:
            sub = _module_file(root, top, f"{target}.{name}") if name != "*" else None
            if sub is not None:
                found.append(sub)
            else:
                own = _module_file(root, top, target)
                if own is not None:
                    found.append(own)
    else:  # import a.b.c: a.b.c itself (its parents' __init__ are not followed, see module doc)
        own = _module_file(root, top, target)
        if own is not None:
            found.append(own)
    return found


def _module_name_of(path: str, root: Path, top: str) -> str:
    rel = Path(path).relative_to(root).with_suffix("")
    parts = [top, *rel.parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_files(module: str) -> list[str]:
    """The module's source file plus every same-package module it imports, transitively (sorted)."""
    mod = sys.modules.get(module)
    path = getattr(mod, "__file__", None) if mod is not None else None
    if path is None:
        import importlib.util

        spec = importlib.util.find_spec(module)
        path = spec.origin if spec is not None else None
    if path is None or not os.path.isfile(path):
        return []
    path = os.path.abspath(path)
    top = module.split(".")[0]
    if "." in module or path.endswith("__init__.py"):
        top_mod = sys.modules.get(top)
        top_file = getattr(top_mod, "__file__", None)
        if top_file:
            root = Path(top_file).resolve().parent
        else:  # walk up from the module file
            depth = module.count(".") + (0 if not path.endswith("__init__.py") else 1)
            root = Path(path).resolve().parent
            for _ in range(depth - 1):
                root = root.parent
    else:  # a top-level single-file module: only itself
        _read(path)
        return [path]
    seen: set[str] = set()
    stack = [(module, str(Path(path).resolve()))]
    while stack:
        name, file = stack.pop()
        if file in seen:
            continue
        seen.add(file)
        _digest, imports = _read(file)
        for spec, names in imports:
            for dep in _resolve(name, file, spec, names, root, top):
                if dep not in seen:
                    stack.append((_module_name_of(dep, root, top), dep))
    return sorted(seen)


def code_hash(module: str) -> str:
    """sha256 over (relative name, source) of :func:`source_files`; cached per process."""
    with _lock:
        cached = _hash_cache.get(module)
        if cached is not None:
            return cached
        files = source_files(module)
        digest = hashlib.sha256()
        if not files:
            digest.update(f"<no source: {module}>".encode())
        for file in files:
            file_digest, _ = _read(file)
            digest.update(os.path.basename(file).encode() + b"\0")
            digest.update(file_digest)
        value = digest.hexdigest()
        _hash_cache[module] = value
        return value


def read_stamps() -> dict[str, list[int]]:
    """(size, mtime_ns, inode) of every source file read for code hashes (for the no-op memo)."""
    with _lock:
        return {path: list(entry[0]) for path, entry in _imports_cache.items()}


def clear_cache() -> None:
    """Forget cached hashes (tests that edit a module in-process call this)."""
    with _lock:
        _hash_cache.clear()
        _imports_cache.clear()
