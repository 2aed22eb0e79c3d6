"""How the compiled kernels are compiled and cached: numba's decorators, the kernel registry, the on-disk cache.

Every kernel function of the ``compiled*`` modules is decorated here (:data:`njit`, :data:`phase`), at module
level so that numba's on-disk cache can keep the entry kernels between processes; they compile on first call,
not at import.

Without numba's reference counting (``_nrt=False``): the kernels allocate nothing (the work arrays are made by
the drivers) and only read and write arrays whose owners the driver holds for the whole call, so there is
nothing to count -- an allocation in a kernel function would fail to compile, not leak. With counting on,
every phase that takes the namedtuples counted each of their ~80 arrays in and out per row and step: 19x
slower on benchmarks/bench_sweep.py (3.2 s against 0.17 s for 200 x 5 s, human mode).

The on-disk cache is switched on at the first run (:func:`enable_disk_cache`, :func:`enable_cache`), not at
decoration: ``njit(cache=True)`` calls ``Dispatcher.enable_caching()`` at import, which probes the cache folder
by creating temporary files in it (some 40 per import); deferred, importing these modules does no file I/O.
Only the entry kernels are cached (:data:`ENTRY_KERNELS`): numba keys a cache entry by the function's own file,
and an entry kernel is compiled with the functions of every ``compiled*.py`` module inlined or linked in, so a
hash of those files is kept beside each entry and a stale entry is removed (:func:`enable_cache`).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import sys
import time
from pathlib import Path

try:  # numba is a dependency; the reference engine still runs without it
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba cannot be installed
    _numba = None

__all__ = ["available", "njit", "phase", "entry", "ENTRY_KERNELS", "enable_disk_cache", "enable_cache",
           "kernel_files", "noticed_call", "COMPILE_NOTICE_S"]


def available() -> bool:
    """Whether numba imported (the compiled engine can run at all)."""
    return _numba is not None


#: the entry kernels of the discrete-time engine, in definition order (their caches are enabled together, once)
ENTRY_KERNELS: list = []

if _numba is not None:
    _FLAGS = dict(cache=False, nogil=True, error_model="numpy", _nrt=False)
    #: a kernel function (compiled on its own, linked into its callers)
    njit = _numba.njit(**_FLAGS)
    #: a per-step phase: inlined into its caller at numba's IR level
    phase = _numba.njit(inline="always", **_FLAGS)
else:  # pragma: no cover
    def njit(f):
        return f
    phase = njit


def entry(f):
    """A kernel a driver calls (:data:`njit`, registered in :data:`ENTRY_KERNELS` for the on-disk cache)."""
    d = njit(f)
    ENTRY_KERNELS.append(d)
    return d


def kernel_files() -> list[Path]:
    """Every file whose functions the entry kernels inline or link: this package's ``compiled*.py``."""
    return sorted(Path(__file__).parent.glob("compiled*.py"))


def enable_cache(kernel, files=None) -> None:
    """numba's on-disk cache for ``kernel`` (``cache=True``, deferred, see the module docstring).

    numba keys a cached function by its own file only; the kernels are compiled with the functions of the
    files ``files`` (default :func:`kernel_files`) inlined or linked in, so a cache entry made from other
    versions of those files is removed first (their hash is kept beside the cache)."""
    kernel.enable_caching()
    with contextlib.suppress(OSError, AttributeError):
        folder = Path(kernel._cache._cache_path)
        digest = hashlib.sha256(b"".join(Path(f).read_bytes() for f in (files or kernel_files()))).hexdigest()
        stem = f"{kernel.py_func.__module__.rsplit('.', 1)[-1]}.{kernel.py_func.__name__}"
        stamp = folder / f"{stem}.deps"
        if stamp.exists() and stamp.read_text() == digest:
            return
        for f in folder.glob(f"{stem}-*.nb[ic]"):
            f.unlink()
        stamp.write_text(digest)


@functools.cache
def enable_disk_cache() -> int:
    """numba's on-disk cache for every entry kernel of the engine (:data:`ENTRY_KERNELS`), once per process,
    before the first compilation; returns how many."""
    for d in ENTRY_KERNELS:
        enable_cache(d)
    return len(ENTRY_KERNELS)


#: a first run that compiles for longer than this (s) says so on stderr (a cached run loads in well under)
COMPILE_NOTICE_S = 1.0


@contextlib.contextmanager
def compile_lock(kernel):
    """One process at a time makes the first call of ``kernel`` (an exclusive ``flock`` on a file beside
    its disk cache): the report's two workers asked for the same kernel at once and both compiled it
    (2 x 44-51 s for the hand-over collection kernel on a fresh install); the second now waits and loads
    what the first wrote. Without a writable cache folder or ``fcntl``, no lock."""
    try:
        import fcntl
        fd = os.open(Path(kernel._cache._cache_path) / f"{kernel.py_func.__name__}.compile.lock",
                     os.O_CREAT | os.O_RDWR, 0o644)
    except (ImportError, OSError, AttributeError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def cached_on_disk(kernel) -> bool:
    """Whether numba's disk cache holds an index for ``kernel`` (a first call then loads, not compiles)."""
    try:
        return Path(kernel._cache._cache_file._index_path).exists()
    except (AttributeError, TypeError):
        return False


def noticed_call(kernel, what: str, *args):
    """``kernel(*args)``; the process's first call of ``kernel`` that compiled (no on-disk cache yet) for
    longer than :data:`COMPILE_NOTICE_S` says so, once, on stderr. A first call with nothing on disk
    holds :func:`compile_lock` (the whole call: numba compiles inside it), so that processes started
    together compile a kernel once between them; with a cache on disk no call waits for another."""
    first = not kernel.signatures
    with compile_lock(kernel) if first and not cached_on_disk(kernel) else contextlib.nullcontext():
        t0 = time.perf_counter()
        out = kernel(*args)
        took = time.perf_counter() - t0
    if first and took > COMPILE_NOTICE_S and any(kernel.stats.cache_misses.values()):
        print(f"usv-verify: compiled {what} in {took:.1f} s (once; numba caches it on disk for later runs)",
              file=sys.stderr)
    return out
