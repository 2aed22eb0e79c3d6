"""Atomic file writes: a crash or Ctrl-C mid-write leaves the previous file intact; files that belong
together (the report's HTML and its ``results.json``) are replaced as a set or not at all.

:func:`write_atomic` replaces one file through a temporary file in the same folder and a rename.
:func:`write_pair_atomic` replaces several: every new content is first written in full to a
temporary file beside its destination and flushed to disk (``fsync``), so a full disk or any other
write error happens before any destination is touched and leaves the old set as it was; then each
old file is kept as a hard link, the temporaries are renamed over the destinations, and a failed
rename puts the old files back. What remains unprotected is a power cut or ``kill -9`` in the
microseconds between two renames; the old file of that moment is then left as ``.NAME.old-*``
beside it.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Mapping

__all__ = ["write_atomic", "write_pair_atomic"]


def _mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask  # mkstemp creates 0600; give the file the usual mode


def _write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to ``fd`` (the one place bytes reach the disk; tests inject ENOSPC here)."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _encode(content: str | bytes) -> bytes:
    return content.encode("utf-8") if isinstance(content, str) else bytes(content)


def _temporary(path: Path, data: bytes) -> str:
    """``data`` written and fsynced to a new temporary file in ``path``'s folder; its name."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        try:
            _write_all(fd, data)
            os.fchmod(fd, _mode())
            os.fsync(fd)
        finally:
            os.close(fd)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: Path | str, text: str | bytes) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    write_pair_atomic({path: text})


def write_pair_atomic(files: Mapping[Path | str, str | bytes]) -> None:
    """Replace every file of ``files`` (``{path: content}``, text as UTF-8) together, or none of them.

    Phase 1 writes each content to a temporary file in its destination's folder and fsyncs it; any
    error (``ENOSPC`` included) removes the temporaries and re-raises with every destination as it
    was. Phase 2 keeps each existing destination as a hard link ``.NAME.old-*``, renames the
    temporaries over the destinations and, if a rename fails, renames the kept files back (a
    destination that did not exist is removed), then re-raises. On success the folders are fsynced
    and the kept links removed.
    """
    items = [(Path(p), _encode(c)) for p, c in files.items()]
    if len({p.resolve() for p, _ in items}) != len(items):
        raise ValueError("write_pair_atomic: the same destination is given twice")
    for path, _ in items:
        path.parent.mkdir(parents=True, exist_ok=True)
    temps: list[str] = []
    try:
        for path, data in items:
            temps.append(_temporary(path, data))
    except BaseException:
        for tmp in temps:
            Path(tmp).unlink(missing_ok=True)
        raise
    kept: list[str | None] = []
    done: list[int] = []
    try:
        for path, _ in items:
            kept.append(_keep(path))
        for i, ((path, _), tmp) in enumerate(zip(items, temps)):
            os.replace(tmp, path)
            done.append(i)
    except BaseException:
        _roll_back(items, temps, kept, done)
        raise
    for folder in {p.parent for p, _ in items}:
        _fsync_dir(folder)
    for old in kept:
        if old is not None:
            Path(old).unlink(missing_ok=True)


def _keep(path: Path) -> str | None:
    """A hard link to the current ``path`` (None when there is none), to restore it if a rename fails."""
    if not path.exists():
        return None
    for _ in range(100):
        name = tempfile.mktemp(prefix=f".{path.name}.old-", dir=path.parent)  # os.link never overwrites
        try:
            os.link(path, name)
            return name
        except FileExistsError:
            continue
        except OSError:  # no hard links on this file system: a copy does the same job
            import shutil
            shutil.copy2(path, name)
            return name
    raise FileExistsError(f"cannot find a free name beside {path}")


def _roll_back(items, temps, kept, done) -> None:
    for i in reversed(done):
        path = items[i][0]
        old = kept[i] if i < len(kept) else None
        try:
            if old is not None:
                os.replace(old, path)
            else:
                path.unlink(missing_ok=True)
        except OSError:
            pass
    for i, tmp in enumerate(temps):
        if i not in done:
            Path(tmp).unlink(missing_ok=True)
    for i, old in enumerate(kept):
        if old is not None and i not in done:
            Path(old).unlink(missing_ok=True)
