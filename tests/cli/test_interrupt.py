"""Ctrl-C or SIGTERM during a long command: a prompt clean end (by SIGINT, $? 130 / exit 143), one line, no
traceback, no worker left, no half-written file; a shell script running an interrupted command stops."""

import os
import shlex
import signal
import subprocess
import sys
import time

import pytest

from usv_verify.sim.executor import WATCHDOG_PERIOD


@pytest.mark.slow
def test_sigint_during_claims_exits_cleanly(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        # one set's invariance search: about 85 s at ci on the 2-core machine, so 6 s is well inside it (the
        # continuous-time Theorem 1 check, used before, is compiled now and ends in a few seconds)
        [sys.executable, "-m", "usv_verify.cli", "claims", "--only", "thm3.invariance/P_a1", "--profile", "ci",
         "--witness-dir", str(tmp_path / "w")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(6.0)
    assert proc.poll() is None, "the command finished before the interrupt: this test would test nothing"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGINT, (out, err)  # ended by SIGINT: the shell's $? is 130
    assert "Traceback" not in err and "interrupted" in err
    assert not list(tmp_path.glob("w/.*"))  # no temporary file left behind


#: most seconds from the interrupt to the exit. The report's claims run on a process pool; a pool shut
#: down politely waits for its running claim groups (about a minute at the standard profile, more on
#: a loaded CI machine), which is what this bound catches (usv_verify.sim.executor.stop_pool).
PROMPT_EXIT = 20.0


#: how each test stops the report: (signal, to the whole process group?, return code, the one line). An
#: interrupted command ends by SIGINT once it has unwound (cli.entry): Popen's -2, the shell's $? 130.
STOPS = {
    "kill-INT-parent": (signal.SIGINT, False, -signal.SIGINT, "usv-verify: interrupted"),
    "ctrl-C-process-group": (signal.SIGINT, True, -signal.SIGINT, "usv-verify: interrupted"),  # workers too
    "kill-TERM-parent": (signal.SIGTERM, False, 143, "usv-verify: terminated"),    # a cancelled CI job
}


def _report_then_stop(out_dir, sig, group: bool):
    """Start the standard report, signal it after 6 s (its claims are on the pool by then), and
    return (exit code, stdout, stderr, seconds from the signal to the exit, processes left)."""
    proc = subprocess.Popen([sys.executable, "-m", "usv_verify.cli", "report", "--profile", "standard",
                             "--out", str(out_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        time.sleep(6.0)  # the standard profile takes minutes
        assert proc.poll() is None, "the report finished before the signal: this test would test nothing"
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        t0 = time.monotonic()
        out, err = proc.communicate(timeout=150)
        seconds = time.monotonic() - t0
        time.sleep(WATCHDOG_PERIOD * 4)  # orphaned workers would end within their watchdog's period anyway
        left = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
        return proc.returncode, out, err, seconds, left
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


@pytest.mark.slow
@pytest.mark.parametrize("stop", list(STOPS))
def test_a_stopped_report_keeps_the_previous_report(tmp_path, stop):
    sig, group, code, line = STOPS[stop]
    out_dir = tmp_path / "reports"
    out_dir.mkdir()
    (out_dir / "safety-report.html").write_text("previous report")
    rc, out, err, seconds, left = _report_then_stop(out_dir, sig, group)
    assert rc == code, (out, err)
    assert "Traceback" not in err and err.strip() == line, err
    assert seconds < PROMPT_EXIT, f"exited {seconds:.1f} s after the signal"
    assert left == [], f"processes left running: {left}"
    assert (out_dir / "safety-report.html").read_text() == "previous report"
    assert not list(out_dir.glob(".*"))


def _sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


@pytest.mark.slow
@pytest.mark.parametrize("abandon, least, most", [(True, 0.0, 4.0), (False, 6.0, 30.0)],
                         ids=["abandoned-at-once", "polite-waits"])
def test_stop_pool_abandons_running_tasks_only_when_asked(abandon, least, most):
    from usv_verify.sim.executor import make_pool, stop_pool

    pool = make_pool(2)
    futures = [pool.submit(_sleep, 8.0) for _ in range(2)]
    time.sleep(1.0)  # both tasks running
    procs = list(pool._processes.values())
    t0 = time.monotonic()
    stop_pool(pool, abandon=abandon)
    seconds = time.monotonic() - t0
    assert least <= seconds < most, seconds
    assert not any(p.is_alive() for p in procs)
    if not abandon:
        assert [f.result() for f in futures] == [8.0, 8.0]


def test_process_executor_left_by_an_exception_does_not_wait_for_its_tasks():
    from usv_verify.sim.executor import ProcessExecutor

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with ProcessExecutor(2) as ex:
            ex.pool.submit(_sleep, 8.0)
            time.sleep(0.5)
            raise KeyboardInterrupt
    assert time.monotonic() - t0 < 4.0


def test_pool_workers_leave_sigint_to_their_parent():
    """A Ctrl-C reaches the whole process group; an idle worker that took it would die printing a
    KeyboardInterrupt traceback and break the pool. The parent alone handles it."""
    from usv_verify.sim.executor import make_pool, stop_pool

    pool = make_pool(2)
    try:
        # a worker that has run a task has run its initializer; short tasks until both have (under load,
        # one worker may take every task of a batch while the other is still starting)
        seen: set[int] = set()
        deadline = time.monotonic() + 60.0
        while len(seen) < 2 and time.monotonic() < deadline:
            seen.update(pool.map(_pid_after, [0.2, 0.2]))
        procs = list(pool._processes.values())
        assert {p.pid for p in procs} == seen, "both workers should have run a task within 60 s"
        for p in procs:
            os.kill(p.pid, signal.SIGINT)
        time.sleep(0.5)
        assert all(p.is_alive() for p in procs)
        assert pool.submit(_sleep, 0.0).result(timeout=10) == 0.0
    finally:
        stop_pool(pool, abandon=True)


def test_a_pool_worker_forked_under_the_cli_dies_of_sigterm():
    """The CLI's SIGTERM handler raises; a forked worker inherits it and must not: stop_pool's
    terminate would become an exception inside the task and the worker would take the next one."""
    from usv_verify.cli.process import sigterm_unwinds
    from usv_verify.sim.executor import make_pool, stop_pool

    with sigterm_unwinds():
        pool = make_pool(1)
        try:
            assert pool.submit(_sleep, 0.0).result(timeout=30) == 0.0
            (proc,) = pool._processes.values()
            os.kill(proc.pid, signal.SIGTERM)
            proc.join(5.0)
            assert proc.exitcode == -signal.SIGTERM
        finally:
            stop_pool(pool, abandon=True)


@pytest.mark.slow
def test_ctrl_c_stops_the_shell_script_that_runs_the_command(tmp_path):
    """A shell waits for its interrupted child and stops the script only if the child died of SIGINT
    (a plain exit 130 lets it run the next line). Planted fault, measured: with ``main`` as the entry
    point (exit 130) the script printed its next line and ended 0."""
    script = f"{shlex.quote(sys.executable)} -m usv_verify.cli claims --only thm3.invariance/P_a1 --profile ci " \
             f"--witness-dir {shlex.quote(str(tmp_path / 'w'))}; echo next-line-ran"
    proc = subprocess.Popen(["bash", "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        time.sleep(6.0)
        assert proc.poll() is None, "the command finished before the interrupt: this test would test nothing"
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the shell and the command get it
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert "usv-verify: interrupted" in err
    assert "next-line-ran" not in out and proc.returncode != 0, (out, proc.returncode)
