"""Atomic file writes: a reader never sees half a file, a killed writer leaves no partial file.

Nodes writing user-facing files (``OutputFile`` params) use :func:`atomic_output`::

    with atomic_output(params.path) as tmp:
        write_mp4(tmp, frames)          # written to a temp file beside the target
    # here params.path holds the complete file (fsynced, renamed over the old one)

On an exception inside the block the temp file is removed and the target is left as it was.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

TMP_PREFIX = ".cuegraph-tmp-"


def fsync_dir(directory: str | os.PathLike[str]) -> None:
    """fsync a directory so a rename inside it is durable (best effort on odd filesystems)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_tree(directory: str | os.PathLike[str], dirs: bool = True) -> None:
    """fsync every file (and, with ``dirs``, every folder) below ``directory``."""
    for root, _dirs, files in os.walk(directory):
        for name in files:
            fd = os.open(os.path.join(root, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        if dirs:
            fsync_dir(root)


def _tmp_sibling(path: Path) -> Path:
    suffix = "".join(path.suffixes[-1:])  # keep the extension: encoders pick the format from it
    return path.with_name(f"{TMP_PREFIX}{path.stem}.{uuid.uuid4().hex[:12]}{suffix}")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temp path beside ``path``; on success fsync it and ``os.replace`` it onto ``path``.

    Parent folders are created. The temp name keeps the extension of ``path`` (``.mp4``, ``.png``)
    so libraries that choose a format by extension work. If the block raises, the temp file (or
    folder) is removed and ``path`` is untouched. A folder written at the temp path replaces an
    existing folder at ``path`` too (the old one is removed after the swap).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_sibling(target)
    try:
        yield tmp
        if tmp.is_dir():
            fsync_tree(tmp)
            old = None
            if target.is_dir():
                old = target.with_name(f"{TMP_PREFIX}old-{uuid.uuid4().hex[:12]}")
                os.rename(target, old)
            os.rename(tmp, target)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        elif tmp.exists():
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, target)
        else:
            raise FileNotFoundError(f"atomic_output: nothing was written to {tmp}")
        fsync_dir(target.parent)
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, fsync: bool = True, dir_fsync: bool | None = None
) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder and ``os.replace``.

    ``fsync`` flushes the file before the rename; ``dir_fsync`` (default: same as ``fsync``) also
    flushes the folder after it, making the rename itself durable.
    """
    target = Path(path)
    tmp = _tmp_sibling(target)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileNotFoundError:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        try:
            view = memoryview(data)
            while view:
                written = os.write(fd, view)
                view = view[written:]
            if fsync:
                os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if fsync if dir_fsync is None else dir_fsync:
        fsync_dir(target.parent)


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, fsync: bool = True, dir_fsync: bool | None = None
) -> None:
    atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync, dir_fsync=dir_fsync)


def atomic_write_json(
    path: str | os.PathLike[str], value: Any, *, fsync: bool = True, dir_fsync: bool | None = None
) -> None:
    data = (json.dumps(value, indent=1, sort_keys=True) + "\n").encode()
    atomic_write_bytes(path, data, fsync=fsync, dir_fsync=dir_fsync)


RACY_SECONDS = 2.0  # a file modified this recently cannot vouch for its content by its stamp


def merge_json_memo(path: str | os.PathLike[str], new: dict[str, Any], prune_over: int = 0) -> None:
    """Merge ``new`` into the JSON object in ``path`` (missing or unreadable: empty) and write it
    atomically; with more than ``prune_over`` entries, drop those whose key, a file path, no longer
    exists. Callers hold whatever lock they need."""
    try:
        with open(path, "rb") as fh:
            current = json.loads(fh.read())
    except (OSError, ValueError):
        current = {}
    current = current if isinstance(current, dict) else {}
    current.update(new)
    if len(current) > prune_over:
        current = {p: e for p, e in current.items() if os.path.exists(p)}
    atomic_write_json(path, current, fsync=False)


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no whitespace: the form hashed into cache keys."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=str)


@contextlib.contextmanager
def flocked(
    path: str | os.PathLike[str], *, shared: bool = False, blocking: bool = True
) -> Iterator[bool]:
    """Hold an ``fcntl.flock`` on ``path`` (created if needed) for the block.

    Yields True when the lock is held; with ``blocking=False`` yields False if it is taken.
    The lock is released when the process dies, so a killed run never leaves a stale lock.
    """
    import fcntl

    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        op = fcntl.LOCK_SH if shared else fcntl.LOCK_EX
        if not blocking:
            op |= fcntl.LOCK_NB
        try:
            fcntl.flock(fd, op)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
