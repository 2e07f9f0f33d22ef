"""Content-addressed store on disk.

Layout under the cache root (default ``.cuegraph/cache``; ``$CUEGRAPH_CACHE``; ``--cache DIR``)::

    objects/<h[:2]>/<h>/...      one artifact: the files its codec wrote; h = hash of those files
    keys/<k[:2]>/<k>.json        one node result: {node_type, outputs: {port: {type, hash}}, ...}
    pipelines/<p>.json           per pipeline file: the key components of each node's last run
                                 (only used to explain *why* a node re-runs)
    memo.json                    hash memo of input files: path -> size, mtime_ns, inode, hash
    locks/<k[:2]>.lock           fcntl locks striped by key: one process computes a key, others wait
    session.lock                 runs hold it shared; ``gc``/``verify`` hold it exclusive
    tmp/                         objects and scratch folders being written (ignored; gc removes)

Write order: an object is written into ``tmp/``, hashed and renamed into ``objects/`` (a directory
rename is atomic); its files are fsynced, and only then the key record is written with temp +
fsync + ``os.replace`` (the fsyncs and the record run on a background committer thread, off the
node's critical path; the key lock is held until the record is written). A process killed at any
point leaves at most leftovers in ``tmp/`` and objects without a record (gc removes both).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from engine.fastpath import note_file
from engine.fsutil import (
    RACY_SECONDS,
    TMP_PREFIX,
    atomic_write_json,
    flocked,
    fsync_dir,
    fsync_tree,
    merge_json_memo,
)
from engine.types import hash_directory, hash_file

LAYOUT_VERSION = 1


def default_root(explicit: str | os.PathLike[str] | None = None) -> Path:
    if explicit:
        return Path(explicit)
    env = os.environ.get("CUEGRAPH_CACHE")
    if env:
        return Path(env)
    return Path.cwd() / ".cuegraph" / "cache"


class CorruptObject(Exception):
    def __init__(self, digest: str, actual: str | None) -> None:
        self.digest = digest
        self.actual = actual
        super().__init__(f"object {digest[:12]} is corrupt (content hash {str(actual)[:12]})")


def _debug_pause(stage: str) -> None:
    """Test hook: ``CUEGRAPH_TEST_PAUSE=stage:seconds`` sleeps inside a cache write."""
    spec = os.environ.get("CUEGRAPH_TEST_PAUSE")
    if spec:
        name, _, seconds = spec.partition(":")
        if name == stage:
            marker = os.environ.get("CUEGRAPH_TEST_PAUSE_MARKER")
            if marker:
                Path(marker).write_text(stage)
            time.sleep(float(seconds or 60))


class Cache:
    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root).absolute()
        self.objects = self.root / "objects"
        self.keys = self.root / "keys"
        self.tmp = self.root / "tmp"
        self.locks = self.root / "locks"
        self.pipelines = self.root / "pipelines"
        self._ready = False
        self._ready_lock = threading.Lock()
        self._known_dirs: set[Path] = set()

    # -- layout ----------------------------------------------------------------------------
    def ensure(self) -> None:
        """Create the layout (only when something is written: a failed check leaves no cache)."""
        if self._ready:
            return
        with self._ready_lock:
            for folder in (self.objects, self.keys, self.tmp, self.locks, self.pipelines):
                folder.mkdir(parents=True, exist_ok=True)
            version = self.root / "VERSION"
            if not version.exists():
                version.write_text(f"{LAYOUT_VERSION}\n")
            self._ready = True

    def object_dir(self, digest: str) -> Path:
        return self.objects / digest[:2] / digest

    def key_file(self, key: str) -> Path:
        return self.keys / key[:2] / f"{key}.json"

    # -- sessions and locks ----------------------------------------------------------------
    @contextlib.contextmanager
    def session(self, exclusive: bool = False) -> Iterator[None]:
        """Runs hold this shared, so ``gc``/``verify`` (exclusive) never delete in-flight temp "
        "files."""
        self.ensure()
        with flocked(self.root / "session.lock", shared=not exclusive):
            yield

    @contextlib.contextmanager
    def key_lock(self, key: str) -> Iterator[None]:
        fd = self.acquire(key)
        try:
            yield
        finally:
            os.close(fd)

    def acquire(self, key: str, on_wait: Callable[[], None] | None = None) -> int:
        """Block until this process holds the lock of ``key``; returns the fd (close it to release).

        Locks are striped over 256 files (``locks/<k[:2]>.lock``) so the folder stays small; two
        different keys sharing a stripe only wait for each other, never deadlock (a holder never
        waits for another lock).
        """
        import fcntl

        self.ensure()
        fd = os.open(self.locks / f"{key[:2]}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            deadline = time.monotonic() + 1.0
            while True:  # short waits (a stripe shared with a commit in flight) stay silent
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        if on_wait is not None:
                            on_wait()
                        fcntl.flock(fd, fcntl.LOCK_EX)
                        break
                    time.sleep(0.005)
        except BaseException:
            os.close(fd)
            raise
        return fd

    # -- records ---------------------------------------------------------------------------
    def get_record(self, key: str) -> dict[str, Any] | None:
        try:
            with open(self.key_file(key), "rb") as fh:
                record = json.loads(fh.read())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return None  # unreadable record: treated as absent, replaced when recomputed
        if not isinstance(record, dict) or not isinstance(record.get("outputs"), dict):
            return None
        return record

    def record_complete(self, record: dict[str, Any]) -> bool:
        """All objects of the record are present (cheap: one stat each; content is checked on "
        "load)."""
        return all(os.path.isdir(self.object_dir(o["hash"])) for o in record["outputs"].values())

    def _subdir(self, folder: Path) -> None:
        if folder not in self._known_dirs:
            folder.mkdir(exist_ok=True)
            self._known_dirs.add(folder)

    def write_record(self, key: str, record: dict[str, Any]) -> None:
        """Write a key record (temp + fsync + replace); call only once its objects are durable."""
        self.ensure()
        path = self.key_file(key)
        self._subdir(path.parent)
        _debug_pause("record")
        atomic_write_json(path, record, dir_fsync=False)

    def touch(self, key: str) -> None:
        """Mark a record used now (LRU for gc); the file mtime is the last-used time."""
        with contextlib.suppress(OSError):
            os.utime(self.key_file(key))

    def drop_record(self, key: str) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.key_file(key))

    # -- objects ---------------------------------------------------------------------------
    def new_tmp_dir(self, prefix: str) -> Path:
        self.ensure()
        path = self.tmp / f"{prefix}-{os.getpid()}-{uuid.uuid4().hex[:12]}"
        path.mkdir()
        return path

    def put_object(
        self, save: Callable[[Any, Path], None], value: Any, durable: bool = True
    ) -> str:
        """Serialise ``value`` with ``save`` into the store; returns its content hash.

        The codec writes into a fresh folder in ``tmp/``, which is hashed and renamed into
        ``objects/`` (atomic). With ``durable`` its files are fsynced first; the scheduler passes
        False and lets :class:`Committer` fsync them before the key record is written, off the
        critical path (a crash before that leaves an object without a record, or an object whose
        hash no longer matches: both are recomputed, never served).
        """
        tmp = self.new_tmp_dir("obj")
        try:
            save(value, tmp)
            _debug_pause("object")
            if durable:
                fsync_tree(tmp)
            digest = hash_directory(tmp)
            dest = self.object_dir(digest)
            if os.path.isdir(dest):
                shutil.rmtree(tmp, ignore_errors=True)
                return digest
            self._subdir(dest.parent)
            try:
                os.rename(tmp, dest)
            except OSError:
                if not os.path.isdir(dest):
                    raise
                shutil.rmtree(tmp, ignore_errors=True)  # another process stored it first
            if durable:
                fsync_dir(dest.parent)
            return digest
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def sync_object(self, digest: str) -> None:
        fsync_tree(self.object_dir(digest), dirs=False)

    def check_object(self, digest: str) -> None:
        """Raise :class:`CorruptObject` unless the object's files hash to ``digest``."""
        path = self.object_dir(digest)
        if not path.is_dir():
            raise CorruptObject(digest, None)
        actual = hash_directory(path)
        if actual != digest:
            raise CorruptObject(digest, actual)

    def drop_object(self, digest: str) -> None:
        """Remove an object atomically (rename away first, so nobody sees half of it)."""
        path = self.object_dir(digest)
        if not path.exists():
            return
        self.ensure()
        dead = self.tmp / f"dead-{uuid.uuid4().hex[:12]}"
        try:
            os.rename(path, dead)
        except FileNotFoundError:
            return
        shutil.rmtree(dead, ignore_errors=True)

    def object_size(self, digest: str) -> int:
        total = 0
        for root, _dirs, files in os.walk(self.object_dir(digest)):
            for name in files:
                with contextlib.suppress(OSError):
                    total += os.lstat(os.path.join(root, name)).st_size
        return total

    # -- iteration ---------------------------------------------------------------------------
    def iter_records(self) -> Iterator[tuple[str, Path]]:
        if not self.keys.is_dir():
            return
        for sub in sorted(self.keys.iterdir()):
            if not sub.is_dir():
                continue
            for file in sorted(sub.iterdir()):
                if file.suffix == ".json" and not file.name.startswith(TMP_PREFIX):
                    yield file.stem, file

    def iter_objects(self) -> Iterator[str]:
        if not self.objects.is_dir():
            return
        for sub in sorted(self.objects.iterdir()):
            if sub.is_dir():
                for obj in sorted(sub.iterdir()):
                    if obj.is_dir():
                        yield obj.name

    def leftovers(self) -> list[Path]:
        """Temp files/folders of interrupted writes (call under an exclusive session)."""
        found: list[Path] = []
        if self.tmp.is_dir():
            found.extend(self.tmp.iterdir())
        for base in (self.keys, self.pipelines, self.root):
            if not base.is_dir():
                continue
            subs = [base] + ([p for p in base.iterdir() if p.is_dir()] if base == self.keys else [])
            for sub in subs:
                found.extend(p for p in sub.iterdir() if p.name.startswith(TMP_PREFIX))
        return found

    def remove_leftovers(self) -> int:
        """Delete the temp files/folders of interrupted writes; how many there were."""
        found = self.leftovers()
        for leftover in found:
            if leftover.is_dir():
                shutil.rmtree(leftover, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    leftover.unlink()
        return len(found)

    # -- last-run components, for plan reasons ----------------------------------------------
    def _pipeline_file(self, pipeline: Path) -> Path:
        import hashlib

        return self.pipelines / (hashlib.sha256(str(pipeline).encode()).hexdigest()[:24] + ".json")

    def read_last(self, pipeline: Path) -> dict[str, Any]:
        try:
            with open(self._pipeline_file(pipeline), "rb") as fh:
                data = json.loads(fh.read())
            return data.get("nodes", {}) if isinstance(data, dict) else {}
        except (OSError, ValueError):
            return {}

    def write_last(self, pipeline: Path, nodes: dict[str, Any]) -> None:
        if not nodes:
            return
        self.ensure()
        path = self._pipeline_file(pipeline)
        with flocked(self.locks / "pipelines.lock"):
            merged = self.read_last(pipeline)
            if merged == {**merged, **nodes}:
                return
            merged.update(nodes)
            atomic_write_json(path, {"pipeline": str(pipeline), "nodes": merged})


class Committer:
    """Makes results durable in the background: fsync the objects, write the record, unlock.

    The node's key lock is held until its record is written, so another process computing the
    same key waits and then finds the entry. Downstream nodes of this run do not wait: they use
    the objects, which are complete in ``objects/`` already. :meth:`drain` waits for all.
    """

    WORKERS = 4  # concurrent fsyncs share journal commits (ext4/xfs batch them)

    def __init__(self, cache: Cache) -> None:
        import queue

        self.cache = cache
        self.queue: queue.Queue = queue.Queue(maxsize=256)
        self.errors: dict[str, str] = {}
        self._threads: list[threading.Thread] = []

    def submit(
        self, node_id: str, key: str, lock_fd: int, digests: list[str], record: dict
    ) -> None:
        if not self._threads:
            for i in range(self.WORKERS):
                thread = threading.Thread(
                    target=self._work, name=f"cuegraph-commit-{i}", daemon=True
                )
                thread.start()
                self._threads.append(thread)
        self.queue.put((node_id, key, lock_fd, digests, record))

    def _work(self) -> None:
        while True:
            item = self.queue.get()
            if item is None:
                self.queue.task_done()
                return
            node_id, key, fd, digests, record = item
            try:
                for digest in digests:
                    self.cache.sync_object(digest)
                self.cache.write_record(key, record)
            except BaseException as exc:  # disk full, permissions: report against the node
                self.errors[node_id] = f"could not store the result: {type(exc).__name__}: {exc}"
            finally:
                os.close(fd)
                self.queue.task_done()

    def drain(self) -> None:
        if self._threads:
            self.queue.join()

    def close(self) -> None:
        for _ in self._threads:
            self.queue.put(None)
        for thread in self._threads:
            thread.join()
        self._threads = []


class FileHasher:
    """Content hashes of input files and folders, memoised by (size, mtime_ns, inode)."""

    def __init__(self, cache: Cache) -> None:
        self.cache = cache
        self.path = cache.root / "memo.json"
        self._memo: dict[str, list[Any]] | None = None
        self._new: dict[str, list[Any]] = {}
        self._lock = threading.Lock()
        self._results: dict[str, str] = {}

    def _load(self) -> dict[str, list[Any]]:
        if self._memo is None:
            try:
                with open(self.path, "rb") as fh:
                    data = json.loads(fh.read())
                self._memo = data if isinstance(data, dict) else {}
            except (OSError, ValueError):
                self._memo = {}
        return self._memo

    def _file(self, path: str, st: os.stat_result) -> str:
        stamp = [st.st_size, st.st_mtime_ns, st.st_ino]
        seen = time.time()
        memo = self._load()
        entry = memo.get(path)
        if entry is not None and entry[:3] == stamp:
            note_file(path, stamp, entry[3], seen)
            return entry[3]
        digest = hash_file(path)
        note_file(path, stamp, digest, seen)
        if time.time() - st.st_mtime_ns / 1e9 > RACY_SECONDS:
            self._new[path] = [*stamp, digest]
            memo[path] = self._new[path]
        return digest

    def hash_path(self, path: str | os.PathLike[str]) -> str:
        """``file:<sha256>`` of a file's bytes or ``dir:<sha256>`` over a folder's files."""
        path = os.path.abspath(path)
        with self._lock:
            if path in self._results:
                return self._results[path]
            st = os.stat(path)
            if os.path.isdir(path):
                import hashlib

                digest = hashlib.sha256()
                for root, dirs, files in os.walk(path):
                    note_file(root)  # entries added or removed change a folder's mtime
                    dirs.sort()
                    for name in sorted(files):
                        full = os.path.join(root, name)
                        rel = os.path.relpath(full, path).replace(os.sep, "/")
                        digest.update(rel.encode() + b"\0")
                        digest.update(self._file(full, os.stat(full)).encode() + b"\0")
                value = "dir:" + digest.hexdigest()
            else:
                value = "file:" + self._file(path, st)
            self._results[path] = value
            return value

    def hash_path_fresh(self, path: str | os.PathLike[str]) -> str:
        """Like :meth:`hash_path`, forgetting what this run hashed before (a file just written)."""
        with self._lock:
            self._results.pop(os.path.abspath(path), None)
        return self.hash_path(path)

    def save(self) -> None:
        """Merge new memo entries into memo.json (under a lock, atomically)."""
        if not self._new:
            return
        self.cache.ensure()
        with flocked(self.cache.locks / "memo.lock"):
            # forget files that no longer exist, so the memo does not grow forever
            merge_json_memo(self.path, self._new, prune_over=2000)
        self._new = {}


# -- maintenance ------------------------------------------------------------------------------


def parse_size(text: str) -> int:
    units = {
        "": 1,
        "b": 1,
        "k": 1 << 10,
        "kb": 1 << 10,
        "m": 1 << 20,
        "mb": 1 << 20,
        "g": 1 << 30,
        "gb": 1 << 30,
        "t": 1 << 40,
        "tb": 1 << 40,
    }
    raw = text.strip().lower().replace("ib", "b")
    number = raw.rstrip("kmgtb")
    unit = raw[len(number) :]
    try:
        value = float(number)
    except ValueError:
        raise ValueError(f"bad size {text!r}: use e.g. 500M, 2G, 1048576") from None
    if unit not in units:
        raise ValueError(f"bad size {text!r}: use e.g. 500M, 2G, 1048576")
    return int(value * units[unit])


def human_size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def info(cache: Cache) -> dict[str, Any]:
    records = list(cache.iter_records())
    objects = list(cache.iter_objects())
    size = sum(cache.object_size(o) for o in objects)
    tmp = len(list(cache.tmp.iterdir())) if cache.tmp.is_dir() else 0
    by_type: dict[str, int] = {}
    oldest = newest = None
    for _key, file in records:
        try:
            rec = json.loads(file.read_bytes())
            by_type[rec.get("node_type", "?")] = by_type.get(rec.get("node_type", "?"), 0) + 1
        except (OSError, ValueError):
            by_type["(unreadable)"] = by_type.get("(unreadable)", 0) + 1
        mtime = file.stat().st_mtime
        oldest = mtime if oldest is None else min(oldest, mtime)
        newest = mtime if newest is None else max(newest, mtime)
    return {
        "root": str(cache.root),
        "entries": len(records),
        "objects": len(objects),
        "bytes": size,
        "size": human_size(size),
        "tmp_leftovers": tmp,
        "by_node_type": dict(sorted(by_type.items())),
        "oldest_use": oldest,
        "newest_use": newest,
    }


def verify(cache: Cache, log: Callable[[str], None] = print) -> dict[str, int]:
    """Check every object's hash and every record's objects; drop what is bad. Exclusive."""
    result = {"objects": 0, "corrupt": 0, "records": 0, "dropped_records": 0, "leftovers": 0}
    if not cache.root.is_dir():
        return result
    with cache.session(exclusive=True):
        result["leftovers"] = cache.remove_leftovers()
        for digest in list(cache.iter_objects()):
            result["objects"] += 1
            try:
                cache.check_object(digest)
            except CorruptObject as exc:
                result["corrupt"] += 1
                log(
                    f"corrupt: {cache.object_dir(digest)}: content hash {str(exc.actual)[:16]}, "
                    f"expected {digest[:16]}; dropped"
                )
                cache.drop_object(digest)
        for key, file in list(cache.iter_records()):
            result["records"] += 1
            record = cache.get_record(key)
            if record is None or not cache.record_complete(record):
                result["dropped_records"] += 1
                why = "unreadable" if record is None else "refers to a missing object"
                log(f"dropped entry {key[:16]} ({why})")
                with contextlib.suppress(FileNotFoundError):
                    file.unlink()
    return result


def gc(
    cache: Cache,
    keep_keys: set[str] | None = None,
    max_size: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, int]:
    """Remove leftovers and unreferenced objects; evict entries.

    With ``keep_keys`` (keys the named pipelines still use) every other entry is evicted, unless
    ``max_size`` is also given: then other entries are evicted least recently used first until the
    store fits. With only ``max_size``, LRU eviction until the store fits. Kept keys are never
    evicted (even over the cap).
    """
    result = {
        "evicted": 0,
        "objects_removed": 0,
        "bytes_freed": 0,
        "leftovers": 0,
        "bytes": 0,
        "memos_removed": 0,
    }
    if not cache.root.is_dir():
        return result
    with cache.session(exclusive=True):
        result["leftovers"] = cache.remove_leftovers()
        entries: list[tuple[float, str, Path, list[str]]] = []
        for key, file in cache.iter_records():
            record = cache.get_record(key)
            if record is None:
                file.unlink()
                continue
            hashes = [o["hash"] for o in record["outputs"].values()]
            entries.append((file.stat().st_mtime, key, file, hashes))
        sizes = {d: cache.object_size(d) for d in cache.iter_objects()}
        refs: dict[str, int] = {}
        for _t, _k, _f, hashes in entries:
            for h in set(hashes):
                refs[h] = refs.get(h, 0) + 1

        def remove_object(digest: str) -> None:
            result["objects_removed"] += 1
            result["bytes_freed"] += sizes.pop(digest, 0)
            cache.drop_object(digest)

        for digest in [d for d in sizes if d not in refs]:
            remove_object(digest)
        total = sum(sizes.values())
        entries.sort()  # least recently used first
        keep_keys = keep_keys if keep_keys is not None else None
        for _mtime, key, file, hashes in entries:
            if keep_keys is not None and key in keep_keys:
                continue
            if max_size is not None:
                if total <= max_size:
                    break
            elif keep_keys is None:
                break
            with contextlib.suppress(FileNotFoundError):
                file.unlink()
            result["evicted"] += 1
            for h in set(hashes):
                refs[h] -= 1
                if refs[h] == 0 and h in sizes:
                    total -= sizes[h]
                    remove_object(h)
        result["bytes"] = sum(sizes.values())
        result["memos_removed"] = drop_stale_memos(cache)
    return result


def drop_stale_memos(cache: Cache) -> int:
    """Remove the no-op memos (``noop/*.json``, engine/fastpath.py) that name an entry no longer
    in the cache, or cannot be read: they can never answer again. Returns how many."""
    folder = cache.root / "noop"
    removed = 0
    for memo in folder.glob("*.json") if folder.is_dir() else ():
        try:
            keys = json.loads(memo.read_bytes())["keys"]
            stale = any(not cache.key_file(key).exists() for key in keys)
        except (OSError, ValueError, KeyError, TypeError):
            stale = True
        if stale:
            with contextlib.suppress(FileNotFoundError):
                memo.unlink()
            removed += 1
    return removed
