"""The compile notice and the compile lock of usv_verify.sim.compiled_jit (on a stand-in kernel)."""

import fcntl
import os
import threading
import time
from types import SimpleNamespace

from usv_verify.sim import compiled_jit as J


class _Kernel:
    """A stand-in for a numba dispatcher: no signatures until called, a disk-cache folder, stats."""

    def __init__(self, folder, seconds=0.0, misses=1):
        self.signatures, self.calls, self.seconds = [], [], seconds
        self._cache = SimpleNamespace(_cache_path=str(folder),
                                      _cache_file=SimpleNamespace(_index_path=str(folder / "kern.nbi")))
        self.py_func = SimpleNamespace(__name__="kern")
        self.stats = SimpleNamespace(cache_misses={"sig": misses})

    def __call__(self, *args):
        time.sleep(self.seconds)
        self.calls.append(time.monotonic())
        self.signatures.append("sig")
        return sum(args)


def test_a_first_call_waits_for_another_process_compiling_the_same_kernel(tmp_path):
    k = _Kernel(tmp_path)
    fd = os.open(tmp_path / "kern.compile.lock", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another process is compiling it
    out = []
    th = threading.Thread(target=lambda: out.append(J.noticed_call(k, "the stand-in", 1, 2)))
    th.start()
    time.sleep(0.3)
    assert k.calls == [] and not out  # waits (a flock on a new descriptor blocks, even in this process)
    released = time.monotonic()
    os.close(fd)
    th.join(5)
    assert out == [3] and k.calls and k.calls[0] >= released
    # a later call does not take the lock again (held elsewhere: it would block)
    fd = os.open(tmp_path / "kern.compile.lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)
    assert J.noticed_call(k, "the stand-in", 2, 2) == 4
    os.close(fd)


def test_the_notice_is_printed_once_for_a_long_compile_only(tmp_path, capsys):
    slow, quick, cached = _Kernel(tmp_path, 1.1 * J.COMPILE_NOTICE_S), _Kernel(tmp_path), _Kernel(tmp_path, 1.1, 0)
    J.noticed_call(slow, "the slow one", 1)
    J.noticed_call(slow, "the slow one", 1)
    J.noticed_call(quick, "the quick one", 1)
    J.noticed_call(cached, "the cached one", 1)  # long, but loaded from the disk cache
    err = capsys.readouterr().err
    assert err.count("compiled the slow one in") == 1 and "quick one" not in err and "cached one" not in err


def test_no_writable_cache_folder_means_no_lock(tmp_path):
    k = _Kernel(tmp_path / "missing")
    assert J.noticed_call(k, "the stand-in", 1) == 1


def test_a_kernel_cached_on_disk_takes_no_lock(tmp_path):
    k = _Kernel(tmp_path)
    (tmp_path / "kern.nbi").write_bytes(b"")  # numba's index of the kernel's disk cache
    fd = os.open(tmp_path / "kern.compile.lock", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # held elsewhere: a call that took it would block here
    assert J.noticed_call(k, "the stand-in", 1, 2) == 3
    os.close(fd)
