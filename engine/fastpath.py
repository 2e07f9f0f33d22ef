"""No-op fast path: answer "everything is cached" without importing yaml, pydantic or node modules.

A full no-op re-run has to parse the pipeline, import every node module (which builds pydantic
models and imports numpy) and compute every key: ~0.2-1 s. After a run in which every node ended
``ran`` or ``cached``, the CLI writes ``<cache>/noop/<id>.json`` recording everything the keys were
computed from, by ``(size, mtime_ns, inode)`` stamp:

* the pipeline file, every preset file read, and the preset lookup candidates that did *not* exist
  (creating a preset that would shadow the one used invalidates the memo);
* every ``InputFile`` file (and the folders, whose mtime changes when entries come and go);
* every project source module loaded (anything not under the interpreter's prefixes: engine/,
  nodes/, plugins) and every same-package module read for code hashes;
* ``sys.path``, the mtimes of its site-packages folders (installing a package changes them), the
  Python version,
  the environment variables the engine reads;
* the key records, objects and ``OutputFile`` files of every node.

The next ``cuegraph run`` with the same pipeline, ``--set`` flags and ``--until`` (and no
``--force``/``--from``) checks those stamps; if all match, every key would come out the same and
every entry still exists, so it prints the all-cached summary (and report) and stops. Any
mismatch falls back to the normal path, which rewrites the memo. The memo is written only when no
recorded file was modified during the run, so a stamp match implies the same content under the
same assumption the input-file hash memo already makes. A file read within the filesystem's
timestamp granularity of being written ("racy", as in git's index: a later write in the same tick
could keep its stamp) is vouched for only if the run hashed it (input and output files): then
the memo waits out that granularity (50 ms) and hashes it again, and a file that still has the
stamp and the digest the run used can no longer change without a new stamp. So the run that
wrote an output file (a render) writes the memo too, and the next no-op takes the fast path.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

VERSION = 2
ENV_VARS = ("CUEGRAPH_PRESETS", "CUEGRAPH_PLUGINS", "CUEGRAPH_NO_ENTRY_POINTS", "PYTHONPATH")
SETTLE_MAX_S = 0.2  # longest wait for racy stamps (whole-second filesystems: no memo instead)
PROCESS_START = time.time()
START_SYS_PATH = list(sys.path)  # as the process started (plugins may extend sys.path later)


def _stamp(path: str) -> list[int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns, st.st_ino]


def _granularity(mtime_ns: int) -> float:
    """Timestamp resolution to allow for: fine (ns) filesystems vs whole-second ones."""
    return 0.05 if mtime_ns % 1_000_000_000 else 2.0


class Watch:
    """Files (with the stamp and time they were read, and the content digest where the run
    hashed them) and absent paths a run depended on."""

    def __init__(self) -> None:
        self.files: dict[str, tuple[list[int], float, str | None]] = {}
        self.absent: set[str] = set()

    def file(
        self,
        path: str | os.PathLike[str],
        stamp: list[int] | None = None,
        digest: str | None = None,
        seen: float | None = None,
    ) -> None:
        path = os.path.abspath(path)
        stamp = stamp if stamp is not None else _stamp(path)
        if stamp is not None:  # the latest observation wins (an output file rewritten by a run)
            self.files[path] = (stamp, time.time() if seen is None else seen, digest)

    def missing(self, path: str | os.PathLike[str]) -> None:
        self.absent.add(os.path.abspath(path))


CURRENT: Watch | None = None


def note_file(
    path: str | os.PathLike[str],
    stamp: list[int] | None = None,
    digest: str | None = None,
    seen: float | None = None,
) -> None:
    """Record that the run read ``path`` (at ``seen``, with ``stamp``; ``digest`` of its bytes,
    ``engine.types.hash_file``, where it hashed them)."""
    if CURRENT is not None:
        CURRENT.file(path, stamp, digest, seen)


def note_absent(path: str | os.PathLike[str]) -> None:
    if CURRENT is not None:
        CURRENT.missing(path)


def memo_path(cache_root: Path, pipeline: str, sets: list[str], until: str | None) -> Path:
    ident = json.dumps([os.path.abspath(pipeline), list(sets), until, os.getcwd()])
    return cache_root / "noop" / (hashlib.sha256(ident.encode()).hexdigest()[:32] + ".json")


def _path_dirs() -> list[list[Any]]:
    """sys.path, with the mtime of installation folders (pip install/uninstall changes it)."""
    out: list[list[Any]] = []
    for entry in START_SYS_PATH:
        stamp = None
        if entry.rstrip(os.sep).endswith(("site-packages", "dist-packages")):
            try:
                stamp = os.stat(entry).st_mtime_ns
            except OSError:
                pass
        out.append([entry, stamp])
    return out


def _context() -> dict[str, Any]:
    return {
        "python": sys.version,
        "executable": sys.executable,
        "env": {k: os.environ.get(k) for k in ENV_VARS},
        "sys_path": _path_dirs(),
    }


def _project_sources() -> list[str]:
    """Source files of loaded modules that are not part of the Python installation."""
    prefixes = tuple(
        {os.path.realpath(p) + os.sep for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    )
    found = []
    for module in list(sys.modules.values()):
        file = getattr(module, "__file__", None)
        if not file or not file.endswith(".py"):
            continue
        real = os.path.realpath(file)
        if not real.startswith(prefixes):
            found.append(os.path.abspath(file))
    return found


def try_noop(memo: Path) -> dict[str, Any] | None:
    """The recorded run if nothing it depended on changed (all entries present), else None."""
    try:
        with open(memo, "rb") as fh:
            data = json.loads(fh.read())
    except (OSError, ValueError):
        return None
    try:
        if data.get("version") != VERSION or data.get("context") != _context():
            return None
        if sorted(data["order"]) != sorted(data["nodes"]):
            return None
        for path, stamp in data["files"]:
            if _stamp(path) != stamp:
                return None
        for path in data["absent"]:
            if os.path.lexists(path):
                return None
        root = Path(data["cache_root"])
        for key, inode in data["keys"].items():  # a rewritten record has a new inode
            try:
                if os.stat(root / "keys" / key[:2] / f"{key}.json").st_ino != inode:
                    return None
            except OSError:
                return None
        for digest in data["objects"]:
            if not os.path.isdir(root / "objects" / digest[:2] / digest):
                return None
    except (KeyError, TypeError, ValueError):
        return None
    for key in data["keys"]:  # mark them used (LRU for gc)
        try:
            os.utime(root / "keys" / key[:2] / f"{key}.json")
        except OSError:
            pass
    return data


def write_memo(
    memo: Path,
    cache_root: Path,
    watch: Watch,
    nodes: dict[str, dict[str, Any]],
    output_files: list[str],
    code_files: dict[str, list[int]],
) -> bool:
    """Record a successful run's dependencies; False (and no memo) if any stamp is racy."""
    files: dict[str, list[int]] = {}
    now = time.time()
    keys: dict[str, int] = {}
    for n in nodes.values():
        try:
            keys[n["key"]] = os.stat(cache_root / "keys" / n["key"][:2] / f"{n['key']}.json").st_ino
        except OSError:
            return False
    racy: list[tuple[str, list[int], str]] = []
    for path, (stamp, seen, digest) in watch.files.items():
        if _stamp(path) != stamp:
            return False
        if stamp[1] / 1e9 >= seen - _granularity(stamp[1]):
            if digest is None:
                return False
            racy.append((path, stamp, digest))
        files[path] = stamp
    for path, stamp in code_files.items():
        if _stamp(path) != stamp or stamp[1] / 1e9 >= PROCESS_START - _granularity(stamp[1]):
            return False
        files[path] = stamp
    for path in _project_sources() + list(output_files):
        stamp = _stamp(path)
        if stamp is None:
            return False
        if path not in output_files and stamp[1] / 1e9 >= PROCESS_START - _granularity(stamp[1]):
            return False  # edited while we ran (or racy): do not vouch for it
        files.setdefault(path, stamp)
    if racy and not _settled(racy):
        return False
    data = {
        "version": VERSION,
        "created": now,
        "cache_root": str(cache_root),
        "context": _context(),
        "files": sorted([p, s] for p, s in files.items()),
        "absent": sorted(watch.absent),
        "keys": keys,
        "objects": sorted({h for n in nodes.values() for h in n.get("outputs", {}).values()}),
        "nodes": nodes,
        "order": list(nodes),  # the run's order of nodes (the file's keys are sorted)
    }
    from engine.fsutil import atomic_write_json

    memo.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(memo, data, fsync=False)
    return True


def _settled(racy: list[tuple[str, list[int], str]]) -> bool:
    """True if each (path, stamp, digest) read within its timestamp granularity of being written
    still has that stamp and digest once the granularity has passed: a write from then on gets a
    new mtime. False (at once) where that would mean waiting over ``SETTLE_MAX_S``."""
    from engine.types import hash_file

    wait = max(s[1] / 1e9 + _granularity(s[1]) for _, s, _ in racy) - time.time()
    if wait > SETTLE_MAX_S:
        return False
    if wait > 0:
        time.sleep(wait + 0.005)
    for path, stamp, digest in racy:
        if _stamp(path) != stamp or hash_file(path) != digest:
            return False
    return all(_stamp(path) == stamp for path, stamp, _ in racy)  # none written while hashed


def forget(memo: Path) -> None:
    try:
        os.unlink(memo)
    except OSError:
        pass
