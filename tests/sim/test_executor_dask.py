"""The executor interface: chunked simulations do not depend on how they are split (chunk size,
executor, worker count), on a process pool or on a Dask cluster."""

import math

import numpy as np
import pytest

from usv_verify.sim.types import Mode
from usv_verify.errors import InvalidParameter
from usv_verify.sim.executor import (ProcessExecutor, SerialExecutor, get_executor, simulate_chunked,
                                 simulate_split)
from usv_verify.model.human import Joystick
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim.simulator import SimOptions, simulate

SC = get_scenario("paper-fig3-pa1")


def _problem(B=11):
    rng = np.random.default_rng(7)
    return SC.problem(eta0=SC.eta0 + rng.normal(0, 0.002, (B, 3)), V0=np.tile(SC.V0, (B, 1)),
                      joystick=Joystick(kind="constant", level=rng.uniform(-1, 1, (B, 3))),
                      names=tuple(f"r{i}" for i in range(B)))


def _assert_same_result(a, b):
    assert a.names == b.names and a.modes == b.modes and a.clocks == b.clocks and a.blends == b.blends
    assert a.status == b.status and a.messages == b.messages and a.settling_time == b.settling_time
    np.testing.assert_array_equal(a.t_stop, b.t_stop)
    for f in a.summary.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a.summary, f), getattr(b.summary, f), err_msg=f)


@pytest.mark.slow
def test_chunked_simulation_does_not_depend_on_chunking_or_executor():
    p = _problem()
    modes = ["shared", "human", "auto"] * 3 + ["shared", "shared"]  # rows differ: chunks must keep the order
    o = SimOptions(t_final=1.0, keep_series=False)
    one = simulate(p, modes, o)
    serial = SerialExecutor()
    for size in (3, 5, 100):
        _assert_same_result(one, simulate_chunked(p, modes, o, executor=serial, chunk_size=size))
    with ProcessExecutor(2) as ex:
        _assert_same_result(one, simulate_chunked(p, modes, o, executor=ex, chunk_size=3))
        _assert_same_result(one, simulate_chunked(p, modes, o, executor=ex, chunk_size=None))
    _assert_same_result(one, simulate_split(p, modes, o, workers=2))


def test_chunked_simulation_rejects_series_and_bad_chunks():
    p = _problem(3)
    with pytest.raises(InvalidParameter, match="keep_series"):
        simulate_chunked(p, "shared", SimOptions(t_final=0.1), executor=SerialExecutor(), chunk_size=2)
    o = SimOptions(t_final=0.1, keep_series=False)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(InvalidParameter, match="chunk_size"):
            simulate_chunked(p, "shared", o, executor=SerialExecutor(), chunk_size=bad)
    with pytest.raises(InvalidParameter, match="mode"):
        simulate_chunked(p, ["shared"] * 2, o, executor=SerialExecutor(), chunk_size=2)


@pytest.mark.parametrize("spec, kind, workers", [(None, ProcessExecutor, None), ("serial", SerialExecutor, 1),
                                                 ("processes", ProcessExecutor, None),
                                                 ("processes:3", ProcessExecutor, 3),
                                                 (" Processes:1 ", ProcessExecutor, 1)])
def test_get_executor_parses_local_specs(spec, kind, workers):
    with get_executor(spec) as ex:
        assert type(ex) is kind
        if workers is not None:
            assert ex.workers == workers


@pytest.mark.parametrize("spec", ["", "thread", "processes:", "processes:0", "processes:-2", "processes:x",
                                  "tcp://", "tcp://host", "tcp://host:port", "tcp://host:70000", "tcp://:8786",
                                  "tcp://host:8786/path", "http://host:8786", "localhost:8786", 3])
def test_get_executor_rejects_anything_else(spec):
    with pytest.raises(InvalidParameter, match="scheduler"):
        get_executor(spec)


# Warnings: none is exempted. pytest's filterwarnings = error stays on for the Dask tests, on purpose: the
# warnings a LocalCluster is known for are prevented by construction, not silenced -- "Port 8787 is already in
# use" (the scheduler's HTTP endpoint is bound to 127.0.0.1:0, no dashboard), unclosed sockets and event loops
# left to the garbage collector (the fixture closes client and cluster explicitly), and "Sending large graph"
# (arguments shared by every task are scattered once). With dask/distributed 2026.11 none is emitted; a new
# one should fail here and be looked at, not be absorbed.
@pytest.fixture(scope="module")
def dask_executor():
    pytest.importorskip("distributed", reason="dask[distributed] is not installed (pip install 'usv-verify[dask]')")
    from usv_verify.sim.executor import DaskExecutor

    ex = DaskExecutor("local")
    yield ex
    ex.close()


@pytest.mark.slow
def test_chunked_simulation_on_a_dask_cluster(dask_executor):
    p = _problem(7)
    o = SimOptions(t_final=0.5, keep_series=False)
    _assert_same_result(simulate(p, "shared", o), simulate_chunked(p, "shared", o, executor=dask_executor,
                                                                   chunk_size=2))


def test_a_scheduler_address_connects_to_a_running_cluster(dask_executor):
    import operator

    address = dask_executor.client.cluster.scheduler_address
    with get_executor(address) as remote:
        assert remote.describe().startswith(f"dask {address}")
        assert remote.map(operator.add, [1, 2, 3], [10, 20, 30]) == [11, 22, 33]
        assert remote.map(operator.add, [], []) == []
    assert dask_executor.map(operator.neg, [1, 2]) == [-1, -2]  # closing the remote client keeps the cluster


def test_an_unreachable_scheduler_is_a_clear_error(dask_executor):
    import socket

    from usv_verify.sim.executor import DaskExecutor

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(InvalidParameter, match=r"scheduler='tcp://127.0.0.1:\d+'.*cannot connect within 1 s"):
        DaskExecutor(f"tcp://127.0.0.1:{port}", timeout=1.0)


# -- hostile peers, workers that die with their parent (issue 15) -------------------------------

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path


class _Peer:
    """A local TCP server that accepts and then stays silent (``answer=None``) or sends ``answer``."""

    def __init__(self, answer: bytes | None = None) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.answer, self.conns = answer, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)
            if self.answer is not None:
                c.sendall(self.answer)

    def close(self) -> None:
        for c in self.conns:
            c.close()
        self.sock.close()


HTTP_ANSWER = b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nContent-Length: 11\r\n\r\nbad request"


@pytest.mark.parametrize("answer, rule", [(None, "sent no Dask handshake within 1 s"),
                                          (HTTP_ANSWER, "does not speak Dask's protocol: its first message announces"),
                                          (b"\x18\x00\x00\x00\x00\x00\x00\x00" + b"\x01" + b"\x00" * 23,
                                           "not a Dask handshake")],
                         ids=["silent", "http", "framed-garbage"])
def test_a_silent_or_foreign_peer_is_refused_quickly(answer, rule):
    pytest.importorskip("distributed")
    from usv_verify.sim.executor import DaskExecutor

    peer = _Peer(answer)
    try:
        t0 = time.monotonic()
        with pytest.raises(InvalidParameter, match=rule):
            DaskExecutor(f"tcp://127.0.0.1:{peer.port}", timeout=1.0)
        assert time.monotonic() - t0 < 5.0
    finally:
        peer.close()


def test_the_probe_lets_a_real_scheduler_through(dask_executor):
    from usv_verify.sim.executor import probe_dask_scheduler

    host, port = dask_executor.client.cluster.scheduler_address.removeprefix("tcp://").rsplit(":", 1)
    probe_dask_scheduler(host, int(port), 5.0)  # no exception: a real handshake passes


def _cli(*args, timeout=60):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("USV_VERIFY_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "usv_verify.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.mark.slow
@pytest.mark.parametrize("answer", [None, HTTP_ANSWER], ids=["silent", "http"])
def test_check_exits_2_within_30_s_on_a_silent_or_foreign_peer(answer):
    pytest.importorskip("distributed")
    peer = _Peer(answer)
    try:
        t0 = time.monotonic()
        out = _cli("check", "--profile", "quick", "--scheduler", f"tcp://127.0.0.1:{peer.port}", timeout=60)
        took = time.monotonic() - t0
    finally:
        peer.close()
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "scheduler=" in lines[0] and "Dask" in lines[0], out.stderr
    assert took < 30.0


def test_the_scheduler_help_says_tcp_runs_pickled_code_and_local_is_loopback():
    out = _cli("check", "--help")
    text = " ".join(out.stdout.split())
    assert "executes the pickled code sent to it" in text and "loopback" in text


_POOL_SCRIPT = """
import os, sys, time
from usv_verify.sim.executor import make_pool
from concurrent.futures import ProcessPoolExecutor
import multiprocessing as mp

def busy(_):
    t = time.time()
    while time.time() - t < 60:
        pass

if __name__ == "__main__":
    planted = sys.argv[1] == "plain"  # the fault: a pool without die_with_parent
    pool = ProcessPoolExecutor(2, mp_context=mp.get_context("fork")) if planted else make_pool(2)
    futures = [pool.submit(busy, i) for i in range(2)]
    time.sleep(0.5)
    print(" ".join(str(p.pid) for p in pool._processes.values()), flush=True)
    time.sleep(60)
"""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie has ended (only its exit status is left)


def _survivors_after_kill9(proc) -> list[int]:
    """Read the two worker pids ``proc`` prints, ``kill -9`` it, and return the workers still alive 5 s later."""
    try:
        pids = [int(x) for x in proc.stdout.readline().split()]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _workers_after_kill9(tmp_path, mode: str) -> list[int]:
    script = tmp_path / "pool.py"
    script.write_text(_POOL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), mode], stdout=subprocess.PIPE, text=True)
    return _survivors_after_kill9(proc)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
def test_pool_workers_end_with_a_parent_killed_by_sigkill(tmp_path):
    assert _workers_after_kill9(tmp_path, "ours") == []
    survivors = _workers_after_kill9(tmp_path, "plain")  # planted fault: without it they run on
    try:
        assert survivors, "the planted pool's workers should have outlived their parent"
    finally:
        for pid in survivors:
            os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
def test_report_workers_end_when_the_cli_is_killed(tmp_path):
    """``kill -9`` of a ``report`` that started its claims pool: no worker outlives it."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "usv_verify.cli", "report", "--profile", "quick", "--out",
                             str(tmp_path / "r")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    kids: set[int] = set()
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and len(kids) < 1:
            time.sleep(0.2)
            kids = _children(proc.pid)
        assert kids, "report started no worker process within 60 s"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(p) for p in kids):
        time.sleep(0.1)
    assert not [p for p in kids if _alive(p)]


def _ignores_sigint(pid: int) -> bool:
    """Whether process ``pid`` ignores SIGINT (bit 2 of the SigIgn mask in /proc/PID/status)."""
    try:
        line = next(x for x in Path(f"/proc/{pid}/status").read_text().splitlines() if x.startswith("SigIgn:"))
    except (OSError, StopIteration):
        return False
    return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid``."""
    return {int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit() and _ppid(int(p.name)) == pid}


def _ppid(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


@pytest.mark.slow
def test_local_cluster_workers_end_with_their_parent(tmp_path):
    pytest.importorskip("distributed")
    script = tmp_path / "cluster.py"
    script.write_text("""
import os, time
from usv_verify.sim.executor import DaskExecutor
if __name__ == "__main__":
    ex = DaskExecutor("local")
    print(" ".join(str(p) for p in ex.client.run(os.getpid).values()), flush=True)
    time.sleep(60)
""")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert not _survivors_after_kill9(proc)


def test_a_local_cluster_listens_on_loopback_only(dask_executor):
    """Every listening TCP socket of the cluster's processes (scheduler and nannies here, the workers in
    theirs) is bound to 127.0.0.1."""
    psutil = pytest.importorskip("psutil")
    pids = {os.getpid(), *dask_executor.client.run(os.getpid).values()}
    listening = [(pid, c.laddr) for pid in pids for c in psutil.Process(pid).net_connections(kind="tcp")
                 if c.status == psutil.CONN_LISTEN]
    assert len(listening) >= 3  # the scheduler and at least one worker each
    assert all(addr.ip == "127.0.0.1" for _pid, addr in listening), listening


def test_a_dask_worker_address_is_not_a_scheduler(dask_executor):
    from usv_verify.sim.executor import DaskExecutor

    worker = next(iter(dask_executor.client.scheduler_info()["workers"]))
    t0 = time.monotonic()
    with pytest.raises(InvalidParameter, match="is a Dask Worker, not a scheduler"):
        DaskExecutor(worker, timeout=5.0)
    assert time.monotonic() - t0 < 10.0


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
@pytest.mark.parametrize("when", ["start-up", "running"])
def test_ctrl_c_with_a_local_cluster_is_one_line_and_leaves_no_worker(tmp_path, when):
    """Ctrl-C at a terminal reaches the whole process group, the cluster's worker processes included:
    they leave it to the parent (no KeyboardInterrupt traceback of theirs on stderr), which closes
    the cluster and ends promptly, by SIGINT (the shell's $? 130). ``start-up``: as soon as both
    worker processes exist, while they are still importing (it was a "Nanny failed to start" failure,
    exit 1, or Dask's tracebacks); ``running``: once every worker ignores SIGINT (it was lost in Dask's GC
    callback, and the check went on)."""
    pytest.importorskip("distributed")
    proc = subprocess.Popen([sys.executable, "-m", "usv_verify.cli", "check", "--profile", "standard",
                             "--scheduler", "local"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60.0
        kids: set[int] = set()
        while time.monotonic() < deadline and len(kids) < 3:  # multiprocessing's resource tracker, 2 workers
            time.sleep(0.02)
            kids = _children(proc.pid)
        assert len(kids) >= 3, "the local cluster started no workers within 60 s"
        if when == "running":
            # once every worker ignores SIGINT (the plugin has run), or after 30 s anyway (a worker without
            # the plugin's effect then shows as its traceback on stderr)
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and not all(_ignores_sigint(p) for p in kids):
                time.sleep(0.2)
            time.sleep(2.0)  # into the campaign
        assert proc.poll() is None, "the check ended before the interrupt: this test would test nothing"
        os.killpg(proc.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=60)
        seconds = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == -signal.SIGINT, (proc.returncode, err[-2000:])  # by SIGINT: the shell's $? 130
    assert err.strip() == "usv-verify: interrupted", err[-2000:]
    assert seconds < 20.0, seconds
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(p) for p in kids):
        time.sleep(0.1)
    assert not [p for p in kids if _alive(p)]


@pytest.mark.slow
def test_a_local_cluster_leaves_no_gc_callback_in_this_process():
    """The in-process scheduler switches Dask's GC diagnosis on: a gc callback, where Python ignores an
    exception ("Exception ignored in ..."), so a Ctrl-C during a collection was lost and the command
    went on (measured: 1 run in 3 interrupted 2 s into `check --scheduler local`)."""
    pytest.importorskip("distributed")
    import gc

    from usv_verify.sim.executor import DaskExecutor

    before = list(gc.callbacks)
    with DaskExecutor("local") as ex:
        assert ex.map(abs, [-1]) == [1]
        assert gc.callbacks == before, gc.callbacks
    assert gc.callbacks == before


def test_sigint_deferred_holds_one_interrupt_and_not_a_second():
    from usv_verify.sim.executor import sigint_deferred

    done = []
    with pytest.raises(KeyboardInterrupt):
        with sigint_deferred():
            signal.raise_signal(signal.SIGINT)
            done.append("after the first")  # held: the block goes on
    assert done == ["after the first"]
    with pytest.raises(KeyboardInterrupt):
        with sigint_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            os.kill(os.getpid(), signal.SIGINT)  # the user insists: at once
            time.sleep(0.05)
            done.append("not reached")
    assert done == ["after the first"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.slow
def test_sigint_deferred_blocks_sigint_in_processes_started_in_the_block():
    from usv_verify.sim.executor import sigint_deferred

    with sigint_deferred():
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        time.sleep(0.2)
        line = next(x for x in Path(f"/proc/{child.pid}/status").read_text().splitlines() if x.startswith("SigBlk:"))
        assert int(line.split()[1], 16) & (1 << (signal.SIGINT - 1))
    finally:
        child.kill()
        child.wait()
