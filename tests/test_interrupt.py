"""Ctrl-C during a long command: a clean exit (130), one line, no traceback, no half-written file."""

import os
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.slow
def test_sigint_during_claims_exits_cleanly(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        # the continuous-time Theorem 1 check: tens of seconds of solve_ivp, so 6 s is well inside it
        [sys.executable, "-m", "usv_verify.cli", "claims", "--only", "thm1.autonomy.continuous", "--profile", "ci",
         "--witness-dir", str(tmp_path / "w")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(6.0)
    assert proc.poll() is None, "the command finished before the interrupt: this test would test nothing"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err and "interrupted" in err
    assert not list(tmp_path.glob("w/.*"))  # no temporary file left behind


@pytest.mark.slow
def test_sigint_during_report_keeps_the_previous_report(tmp_path):
    out_dir = tmp_path / "reports"
    out_dir.mkdir()
    (out_dir / "safety-report.html").write_text("previous report")
    proc = subprocess.Popen([sys.executable, "-m", "usv_verify.cli", "report", "--profile", "standard",
                             "--out", str(out_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # the standard profile takes about a minute
    assert proc.poll() is None, "the report finished before the interrupt: this test would test nothing"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err
    assert (out_dir / "safety-report.html").read_text() == "previous report"
    assert not list(out_dir.glob(".*"))
