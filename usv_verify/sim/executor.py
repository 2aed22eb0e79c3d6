"""Run batched simulations and other independent tasks on several processes, or on a Dask cluster.

Batched simulations and the analyses' campaigns run through an :class:`Executor`:
:class:`SerialExecutor` (this process), :class:`ProcessExecutor` (a local process pool, both
cores by default) or :class:`DaskExecutor` (Dask distributed: a scheduler address, or a local
cluster of two single-threaded worker processes listening on 127.0.0.1). :func:`get_executor`
parses the spec a ``--scheduler`` option would take. The executor knows nothing of what it runs:
callers hand it module-level functions and their arguments (:meth:`Executor.map`). The batch of a
simulation is cut into chunks of ``chunk_size`` rows (one task each, :func:`simulate_chunked`) and
the results are merged in row order, so they are bitwise the same whatever the chunk size, the
executor and the number of workers (every scenario of a batch is independent).

Usage (the lead's ``--scheduler`` value goes to :func:`get_executor`)::

    from usv_verify.claims.context import RunContext
    from usv_verify.claims.invariance_claims import CONSISTENT, invariance_verdict, scenario_campaign
    from usv_verify.profiles import get_budget
    from usv_verify.scenarios import get_scenario
    from usv_verify.sim.executor import get_executor, simulate_chunked
    from usv_verify.sim.simulator import SimOptions

    sc = get_scenario("paper-fig3-pa1")
    # "serial" | "processes" | "processes:4" | "local" | "tcp://10.0.0.5:8786"; None: processes, both cores
    with get_executor("local") as ex:
        res = simulate_chunked(sc.problem(), "shared", SimOptions(t_final=12.0, keep_series=False),
                               executor=ex, chunk_size=64)
        ctx = RunContext(budget=get_budget("quick"), executor=ex)
        camp = scenario_campaign(sc, ctx, [CONSISTENT])["consistent"]
    check = invariance_verdict("thm3.invariance/P_a1", sc, CONSISTENT, get_budget("quick"), campaign=camp)

Functions and arguments sent to a :class:`ProcessExecutor` go through
:mod:`pickle` (module-level functions, no lambdas: a :class:`Variant` with a
``patch`` closure cannot be sent there); Dask uses cloudpickle. Dask is an
optional dependency: ``pip install 'usv-verify[dask]'``. The local cluster's workers are
spawned, so a script that starts one needs the usual ``if __name__ == "__main__":`` guard
(the console script and ``python -m`` are fine; piping a script on stdin is not).

Why one file (about 650 lines): the three executors are one interface (:class:`Executor`) with the
chunking and the row-order merge that make their results bitwise equal; they are tested against each
other, and the chunk/merge code they share is most of the file.
"""

from __future__ import annotations

import abc
import contextlib
import math
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Iterable
from urllib.parse import urlsplit

from usv_verify.errors import InvalidParameter

__all__ = ["default_workers", "make_pool", "stop_pool", "sigint_deferred", "simulate_split", "positive_int",
           "chunk_size_for", "Executor", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "get_executor",
           "simulate_chunked", "merge_results"]

#: most worker processes a spec may ask for (each one is a full copy of the suite, about 150 MB)
MAX_WORKERS = 64


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


# -- workers die with their parent -----------------------------------------------------------

_PR_SET_DEATHSIG = 1  # linux/prctl.h
#: how often a worker's watchdog thread checks that its parent is alive (s)
WATCHDOG_PERIOD = 0.25


def _watch_parent(parent_pid: int) -> None:
    import time
    while True:
        if os.getppid() != parent_pid:  # re-parented: the parent is gone (kill -9 included)
            os._exit(70)
        time.sleep(WATCHDOG_PERIOD)


def die_with_parent(parent_pid: int | None = None) -> None:
    """Make this (worker) process end when its parent process ends, ``kill -9`` of the parent included.

    Two mechanisms: on Linux ``prctl(PR_SET_DEATHSIG, SIGKILL)`` (immediate; set only when this
    process was forked from its parent's main thread, because the kernel ties the signal to the
    thread that forked), and everywhere a daemon watchdog thread that exits the process within
    :data:`WATCHDOG_PERIOD` once it has been re-parented. Used as the initializer of
    :func:`make_pool`'s workers and, through a worker plugin, of a local Dask cluster's workers.
    """
    import signal
    import sys
    import threading

    parent = os.getppid() if parent_pid is None else parent_pid
    if sys.platform.startswith("linux") and threading.current_thread().name == "MainThread":
        try:
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_DEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watchdog alone
            pass
    if os.getppid() != parent:  # the parent ended before the signal was armed
        os._exit(70)
    threading.Thread(target=_watch_parent, args=(parent,), name="usv-verify-parent-watchdog", daemon=True).start()


def leave_sigint_to_parent() -> None:
    """Ignore SIGINT in this (worker) process. A Ctrl-C at a terminal reaches the whole process group;
    the parent alone handles it (it stops its pool, :func:`stop_pool`, or closes its cluster), so no
    worker prints a ``KeyboardInterrupt`` traceback or breaks the pool by dying of it. Only the main
    thread may set a handler; elsewhere this does nothing."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_worker(parent_pid: int) -> None:
    """Initializer of :func:`make_pool`'s workers: they end with their parent (:func:`die_with_parent`),
    leave SIGINT to it (:func:`leave_sigint_to_parent`) and die of SIGTERM. A forked worker inherits
    its parent's handlers, and the CLI's SIGTERM handler raises (to unwind the command): in a worker
    it would turn ``stop_pool``'s terminate into an exception inside the task, and the worker would
    go on to the next one."""
    import signal

    die_with_parent(parent_pid)
    leave_sigint_to_parent()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def make_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool (fork where available: the registry is already imported) whose workers end with
    this process, ``kill -9`` included (:func:`die_with_parent`), and leave SIGINT to it. Shut it
    down with :func:`stop_pool`."""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    return ProcessPoolExecutor(max_workers=default_workers() if workers is None else workers, mp_context=ctx,
                               initializer=_pool_worker, initargs=(os.getpid(),))


def stop_pool(pool: ProcessPoolExecutor, *, abandon: bool) -> None:
    """Shut ``pool`` down: after its running tasks (``abandon=False``, the normal end), or at once
    (``abandon=True``: an interrupt or an error in the caller; queued tasks are cancelled and the
    workers still running one are terminated, so a Ctrl-C never waits for a minute of simulation).

    Python 3.14 has ``ProcessPoolExecutor.terminate_workers``; before it the workers are the
    executor's ``_processes`` (a private attribute, read defensively: if it is missing, the shutdown
    waits for the running tasks, as without this function)."""
    if abandon:
        terminate = getattr(pool, "terminate_workers", None)
        if terminate is not None:
            terminate()
        else:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                if proc.is_alive():
                    proc.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


def _simulate_rows(problem, rows, mode, options, clocks, blends):
    from dataclasses import replace as _replace

    from .simulator import simulate

    sub = _replace(problem, reference=problem.reference.take(rows) if problem.reference.batch > 1 else problem.reference,
                   joystick=problem.joystick.take(rows) if problem.joystick.batch > 1 else problem.joystick,
                   eta0=problem.eta0[rows], V0=problem.V0[rows], names=tuple(problem.names[i] for i in rows))
    pick = (lambda x: x if x is None or isinstance(x, str) or not hasattr(x, "__len__")
            else [x[i] for i in rows])
    return simulate(sub, pick(mode), options, clocks=pick(clocks), blends=pick(blends))


def _require_summaries(func: str, options) -> None:
    if options.keep_series:
        raise InvalidParameter("keep_series", True, f"{func} keeps summaries only (keep_series=False)")


def merge_results(parts: list) -> Any:
    """One :class:`~usv_verify.sim.simulator.SimResult` from the results of consecutive row chunks, in order.

    Summaries only (no series); the parts' ``engine`` is kept (see
    :func:`usv_verify.sim.types.concatenate_results`, the one place results are concatenated).
    """
    from .types import concatenate_results

    return concatenate_results(parts)


def _simulate_row_chunks(problem, mode, options, chunks: list[list[int]], executor: "Executor",
                         clocks=None, blends=None):
    """Simulate each chunk of row indices as one task of ``executor``; merged in chunk order."""
    n = len(chunks)
    parts = executor.map(_simulate_rows, [problem] * n, chunks, [mode] * n, [options] * n,
                         [clocks] * n, [blends] * n)
    return merge_results(parts)


def simulate_split(problem, mode, options, *, workers: int | None = None, clocks=None, blends=None):
    """:func:`usv_verify.sim.simulator.simulate` with the batch split across ``workers`` processes.

    Summaries only (``options.keep_series`` must be False); the result is the
    same as one batched call (every scenario is independent), merged in order.
    """
    import numpy as np

    from .simulator import simulate

    _require_summaries("simulate_split", options)
    workers = default_workers() if workers is None else workers
    B = problem.batch
    if workers <= 1 or B < 2:
        return simulate(problem, mode, options, clocks=clocks, blends=blends)
    chunks = [c.tolist() for c in np.array_split(np.arange(B), workers) if c.size]
    with ProcessExecutor(workers) as ex:
        return _simulate_row_chunks(problem, mode, options, chunks, ex, clocks, blends)


# -- executors ---------------------------------------------------------------------------------

class Executor(abc.ABC):
    """Runs independent tasks; :meth:`map` returns the results in the order of the inputs.

    ``workers`` is the number of tasks it runs at once (used for default chunk
    sizes). Executors are context managers (:meth:`close` on exit).
    """

    workers: int = 1

    @abc.abstractmethod
    def map(self, fn: Callable, *iterables: Iterable) -> list:
        """``[fn(*args) for args in zip(*iterables)]``, possibly in parallel, in input order."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the workers (idempotent)."""

    def describe(self) -> str:
        return f"{type(self).__name__}({self.workers} workers)"

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SerialExecutor(Executor):
    """Everything in this process, one task after the other."""

    workers = 1

    def map(self, fn, *iterables):
        return list(map(fn, *iterables))

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return "serial"


def positive_int(name: str, value, allowed: str = "must be an integer >= 1") -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidParameter(name, value, allowed)
    return value


class ProcessExecutor(Executor):
    """A local process pool (:func:`make_pool`: fork where available), created at the first :meth:`map`.

    ``pool`` lends an existing pool instead (not shut down by :meth:`close`).
    """

    def __init__(self, workers: int | None = None, *, pool: ProcessPoolExecutor | None = None) -> None:
        self.workers = default_workers() if workers is None else positive_int("workers", workers)
        self._pool = pool
        self._own = pool is None

    @property
    def pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = make_pool(self.workers)
        return self._pool

    def map(self, fn, *iterables):
        return list(self.pool.map(fn, *iterables))

    def close(self) -> None:
        self._stop(abandon=False)

    def __exit__(self, exc_type, *exc) -> None:
        self._stop(abandon=exc_type is not None)  # an interrupt or an error: the running tasks are dropped

    def _stop(self, *, abandon: bool) -> None:
        if self._own and self._pool is not None:
            stop_pool(self._pool, abandon=abandon)
        self._pool = None

    def describe(self) -> str:
        return f"processes:{self.workers}"


_DASK_MISSING = "needs the optional dependency dask[distributed]: pip install 'usv-verify[dask]'"
#: largest first message accepted from a peer before it is known to be a Dask scheduler (bytes); a
#: scheduler's handshake is about 100 bytes
MAX_HANDSHAKE_BYTES = 64 * 1024
#: what a peer that is a Dask comm says in its handshake (``distributed.comm.core.Comm.handshake_info``)
_HANDSHAKE_KEYS = (b"compression", b"pickle-protocol")


def _recv_exactly(sock, n: int, deadline: float) -> bytes:
    import time
    buf = bytearray()
    while len(buf) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("no complete answer")
        sock.settimeout(left)
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("the peer closed the connection")
        buf += chunk
    return bytes(buf)


def probe_dask_scheduler(host: str, port: int, timeout: float) -> None:
    """Check, before Dask is handed the address, that ``host:port`` speaks Dask's comm protocol.

    Bounded in every phase: the TCP connect and the peer's first message (a Dask server sends its
    handshake as soon as it accepts) each within ``timeout`` seconds; the message's announced length
    is checked against :data:`MAX_HANDSHAKE_BYTES` before anything is read or allocated on its word
    (Dask's own reader would allocate what an HTTP server's first 8 bytes spell, exabytes), and its
    frames must carry the handshake keys. Raises :class:`InvalidParameter` (exit 2) saying which.
    """
    import socket
    import struct
    import time

    spec = f"tcp://{host}:{port}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as err:  # refused, unreachable, timed out, unknown host
        raise InvalidParameter("scheduler", spec, f"cannot connect within {timeout:g} s ({err})") from None
    try:
        deadline = time.monotonic() + timeout
        try:
            (n,) = struct.unpack("<Q", _recv_exactly(sock, 8, deadline))
            if not 16 <= n <= MAX_HANDSHAKE_BYTES:
                raise ValueError(f"its first message announces {n} bytes (a Dask handshake has 16 to "
                                 f"{MAX_HANDSHAKE_BYTES})")
            body = _recv_exactly(sock, n, deadline)
        except (TimeoutError, socket.timeout):
            raise InvalidParameter("scheduler", spec, f"the peer accepted but sent no Dask handshake within "
                                                      f"{timeout:g} s; is it a Dask scheduler?") from None
        except (ConnectionError, OSError) as err:
            raise InvalidParameter("scheduler", spec, f"the peer closed the connection before a Dask handshake "
                                                      f"({err}); is it a Dask scheduler?") from None
        except ValueError as err:
            raise InvalidParameter("scheduler", spec, f"the peer does not speak Dask's protocol: {err}") from None
        (nframes,) = struct.unpack_from("<Q", body, 0)
        lengths_ok = 8 + 8 * nframes <= n and nframes >= 1
        if lengths_ok:
            lengths = struct.unpack_from(f"<{nframes}Q", body, 8)
            lengths_ok = 8 + 8 * nframes + sum(lengths) == n
        if not lengths_ok or not all(k in body for k in _HANDSHAKE_KEYS):
            raise InvalidParameter("scheduler", spec, "the peer does not speak Dask's protocol (its first message "
                                                      "is not a Dask handshake)")
    finally:
        sock.close()


def _die_with_parent_plugin(parent_pid: int):
    """A Dask worker plugin: each worker process of a local cluster ends with the process that started
    the cluster (:func:`die_with_parent`), ``kill -9`` included; restarted workers too."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class DieWithParent(WorkerPlugin):
        name = "usv-verify-die-with-parent"

        def __init__(self, pid: int) -> None:
            self.parent_pid = pid

        def setup(self, worker=None) -> None:
            if os.getpid() != self.parent_pid:  # never in the starting process itself (threaded workers)
                die_with_parent(self.parent_pid)
                leave_sigint_to_parent()  # the worker's event loop runs on its main thread

    return DieWithParent(parent_pid)


@contextlib.contextmanager
def sigint_deferred():
    """Hold a Ctrl-C (SIGINT) that arrives during the block until the block has ended, then deliver it
    to the handler that was there before; a second Ctrl-C during the block is not held (the user
    insists: KeyboardInterrupt at once). For start-ups that must not be cut in the middle (a local Dask
    cluster, whose own clean-up fails on a half-started one). Main thread only; elsewhere the block
    runs as it is. If the block raises, a held Ctrl-C is dropped: the exception already unwinds."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum, frame):
        if held:
            raise KeyboardInterrupt
        held.append(signum)

    previous = signal.signal(signal.SIGINT, hold)
    # blocked too, in this thread and so in the threads and processes started from it meanwhile (a mask
    # survives fork and exec): a Ctrl-C reaches the whole process group, and a worker process still
    # importing would die of it before it can ignore it (leave_sigint_to_parent)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if hasattr(signal, "pthread_sigmask") else None
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a pending Ctrl-C now goes to `previous`
    if held:
        signal.raise_signal(signal.SIGINT)


def _no_gc_diagnosis() -> None:
    """Switch off Dask's GC diagnosis in this process, which the in-process scheduler of a local cluster
    switches on: a ``gc.callbacks`` hook run at every collection (a log line when collections take long).
    Python ignores an exception raised in a gc callback ("Exception ignored in ..."), so with the hook on
    a Ctrl-C that arrives during a collection is lost and the campaigns, which collect often, go on. The
    scheduler's own switch-off at close is then a no-op (``distributed.gc`` keeps a count)."""
    try:
        from distributed.gc import disable_gc_diagnosis
    except ImportError:  # a distributed without this function: the diagnosis stays on
        return
    disable_gc_diagnosis(force=True)


def _bounded(call: Callable, timeout: float, what: str, spec: str):
    """``call()`` in a daemon thread, given up (InvalidParameter) after ``timeout`` seconds."""
    import threading

    box: dict[str, Any] = {}

    def target():
        try:
            box["value"] = call()
        except BaseException as err:  # noqa: BLE001 - handed back to the caller
            box["error"] = err

    t = threading.Thread(target=target, name="usv-verify-dask-connect", daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        raise InvalidParameter("scheduler", spec, f"{what} did not finish within {timeout:g} s")
    if "error" in box:
        raise box["error"]
    return box["value"]


class DaskExecutor(Executor):
    """Tasks on a Dask distributed cluster.

    ``address``: ``"local"`` starts a :class:`distributed.LocalCluster` of
    ``n_workers`` single-threaded worker processes bound to 127.0.0.1 only (scheduler, workers and
    HTTP endpoints on free loopback ports, no dashboard), closed with the executor; its workers end
    with this process, ``kill -9`` included. Otherwise a scheduler address (``tcp://host:port``):
    probed first (:func:`probe_dask_scheduler`: a silent or foreign peer is refused within
    ``timeout`` seconds), then connected with ``timeout`` for the client's start and its first
    answer (the scheduler's identity must say ``Scheduler``); the cluster is left running. A Dask
    scheduler runs the pickled functions it is sent: connect only to one you control. Arguments
    that are the same object in every task (the problem, the scenario) are scattered once.
    """

    def __init__(self, address: str = "local", *, n_workers: int = 2, timeout: float = 10.0) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as err:
            raise InvalidParameter("scheduler", address, _DASK_MISSING) from err
        self.address = address
        self._cluster = None
        self._client = None
        if address == "local":
            positive_int("n_workers", n_workers)
            # started now, not in the block: starting it unblocks SIGINT in the calling thread
            from multiprocessing import resource_tracker
            resource_tracker.ensure_running()
            try:
                with sigint_deferred():  # a Ctrl-C in the middle of Dask's start-up left a half-started
                    self._start_local(LocalCluster, Client, n_workers)  # cluster and its tracebacks
            except BaseException:
                self.close()
                raise
        else:
            parts = urlsplit(address)
            probe_dask_scheduler(parts.hostname, parts.port, timeout)
            self._client = _bounded(lambda: self._connect(Client, address, timeout), 2 * timeout + 5,
                                    "connecting to the Dask scheduler", address)

    def _start_local(self, LocalCluster, Client, n_workers: int) -> None:
        self._cluster = LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            # the scheduler always serves HTTP (health routes); keep it on loopback, on a free port
            dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
            worker_dashboard_address=None)
        _no_gc_diagnosis()
        self._client = Client(self._cluster, set_as_default=False)
        self._client.register_plugin(_die_with_parent_plugin(os.getpid()), name="usv-verify-die-with-parent")

    @staticmethod
    def _identity(address: str, timeout: float) -> dict:
        """The peer's answer to Dask's ``identity`` call, within ``timeout`` (before any client exists:
        a client that fails half-way leaves a closing thread and a traceback at exit)."""
        import asyncio

        from distributed.core import rpc

        async def ask():
            r = rpc(address, timeout=timeout)
            try:
                return await asyncio.wait_for(r.identity(), timeout)
            finally:
                await r.close_rpc()

        try:
            info = asyncio.run(ask())
        except (OSError, asyncio.TimeoutError) as err:
            raise InvalidParameter("scheduler", address, f"no answer to Dask's identity call within {timeout:g} s "
                                                         f"({type(err).__name__})") from None
        except Exception as err:  # noqa: BLE001 - whatever the peer made of the call
            raise InvalidParameter("scheduler", address, f"the peer did not answer as a Dask scheduler "
                                                         f"({type(err).__name__}: {err})") from None
        kind = info.get("type") if isinstance(info, dict) else None
        if kind != "Scheduler":
            raise InvalidParameter("scheduler", address, f"the peer is a Dask {kind or 'server'}, not a scheduler")
        return info

    @classmethod
    def _connect(cls, Client, address: str, timeout: float):
        cls._identity(address, timeout)
        try:
            client = Client(address, timeout=timeout, set_as_default=False)
        except OSError as err:  # includes TimeoutError
            raise InvalidParameter("scheduler", address,
                                   f"no Dask scheduler answered there within {timeout:g} s ({err})") from None
        except Exception as err:  # noqa: BLE001 - e.g. a Dask worker's address: its identity call fails
            raise InvalidParameter("scheduler", address, f"the peer did not answer as a Dask scheduler "
                                                         f"({type(err).__name__}: {err})") from None
        try:
            info = client.scheduler_info()
            kind = info.get("type") if isinstance(info, dict) else None
            if kind != "Scheduler":
                raise InvalidParameter("scheduler", address, f"the peer is a Dask {kind or 'server'}, not a scheduler")
        except BaseException:
            client.close()
            raise
        return client

    @property
    def client(self):
        return self._client

    @property
    def workers(self) -> int:  # type: ignore[override]
        return max(1, sum(self._client.nthreads().values()))

    def map(self, fn, *iterables):
        cols = [list(it) for it in iterables]
        n = min((len(c) for c in cols), default=0)
        if n == 0:
            return []
        cols = [c[:n] for c in cols]
        scattered = []
        for j, col in enumerate(cols):
            if n > 1 and all(x is col[0] for x in col) and not isinstance(col[0], (str, int, float, type(None))):
                fut = self._client.scatter([col[0]], hash=False)[0]  # a list, so the object is one datum
                scattered.append(fut)
                cols[j] = [fut] * n
        futures = self._client.map(fn, *cols, pure=False)
        try:
            return self._client.gather(futures)
        except BaseException:
            self._client.cancel(futures)
            raise
        finally:
            del futures, scattered

    def close(self) -> None:
        client, self._client = getattr(self, "_client", None), None
        if client is not None:
            client.close()
        cluster, self._cluster = self._cluster, None
        if cluster is not None:
            cluster.close()

    def describe(self) -> str:
        where = self._cluster.scheduler_address if self._cluster is not None else self.address
        return f"dask {where} ({self.workers} threads)" if self._client is not None else f"dask {where} (closed)"


_SPEC_ALLOWED = ("must be 'serial', 'processes', 'processes:N' (1 <= N <= 64), 'local' (a local Dask cluster "
                 "on loopback) or the address 'tcp://HOST:PORT' of a Dask scheduler you control (it runs the "
                 "pickled code it is sent)")


def get_executor(spec: str | None = None) -> Executor:
    """The executor a ``--scheduler`` value names; ``None`` is a process pool on both cores.

    ``"serial"``, ``"processes"`` / ``"processes:N"``, ``"local"`` (a Dask
    LocalCluster, 2 worker processes) or ``"tcp://HOST:PORT"`` (a running Dask
    scheduler). Anything else is an :class:`~usv_verify.errors.InvalidParameter`.
    """
    if spec is None:
        return ProcessExecutor()
    if not isinstance(spec, str):
        raise InvalidParameter("scheduler", spec, _SPEC_ALLOWED)
    text = spec.strip()
    low = text.lower()
    if low == "serial":
        return SerialExecutor()
    if low == "processes":
        return ProcessExecutor()
    if low.startswith("processes:"):
        n = low.split(":", 1)[1].strip()
        if not n.isdigit() or len(n) > 6 or not 1 <= int(n) <= MAX_WORKERS:
            raise InvalidParameter("scheduler", spec, f"the worker count of 'processes:N' must be an integer in "
                                                      f"[1, {MAX_WORKERS}]; {_SPEC_ALLOWED}")
        return ProcessExecutor(int(n))
    if low == "local":
        return DaskExecutor("local")
    if low.startswith("tcp://"):
        parts = urlsplit(text)
        try:
            port = parts.port
        except ValueError:
            port = None
        if not parts.hostname or port is None or not 0 < port < 65536 or parts.path not in ("", "/") \
                or parts.query or parts.fragment or parts.username:
            raise InvalidParameter("scheduler", spec, "a Dask scheduler address must look like tcp://HOST:PORT "
                                                      "(port 1-65535)")
        return DaskExecutor(text.rstrip("/"))
    raise InvalidParameter("scheduler", spec, _SPEC_ALLOWED)


def chunk_size_for(chunk_size, n: int, executor: Executor) -> int:
    if chunk_size is None:  # one chunk per worker
        return max(1, math.ceil(n / max(1, executor.workers)))
    return positive_int("chunk_size", chunk_size)


def simulate_chunked(problem, mode, options, *, executor: Executor, chunk_size: int | None, clocks=None,
                     blends=None):
    """:func:`usv_verify.sim.simulator.simulate` with the batch cut into chunks of ``chunk_size`` rows.

    Each chunk is one task of ``executor``; the summaries are merged in row
    order, so the result is the same as one batched call for any chunk size
    and worker count. Summaries only (``options.keep_series`` must be False).
    ``chunk_size=None``: one chunk per worker of the executor.
    """
    _require_summaries("simulate_chunked", options)
    B = problem.batch
    for name, value in (("mode", mode), ("clocks", clocks), ("blends", blends)):
        if value is not None and not isinstance(value, str) and hasattr(value, "__len__") and len(value) != B:
            raise InvalidParameter(name, f"{len(value)} values", f"needs one per scenario ({B})")
    size = chunk_size_for(chunk_size, B, executor)
    chunks = [list(range(i, min(i + size, B))) for i in range(0, B, size)]
    return _simulate_row_chunks(problem, mode, options, chunks, executor, clocks, blends)
