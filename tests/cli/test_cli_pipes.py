"""`usv-verify ... | head`: when the reader of standard output (or error) goes away, the command stops quietly
(exit 141, as a tool killed by SIGPIPE; nothing on stderr), and only then: a broken pipe of its own
is still an unexpected failure."""

import subprocess
import sys

import pytest

from usv_verify import cli


@pytest.mark.parametrize("argv", [["claims", "--list"], ["scenarios", "--show", "paper-fig3-pa1"]])
def test_a_reader_that_goes_away_ends_the_command_quietly(argv):
    proc = subprocess.Popen([sys.executable, "-m", "usv_verify.cli", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the first line is written
    with proc.stderr:
        err = proc.stderr.read()
    assert proc.wait(timeout=60) == 141, err
    assert err == "", err  # no "unexpected failure", no "Exception ignored ... BrokenPipeError"


@pytest.mark.slow
def test_a_reader_of_stderr_that_goes_away_ends_the_command_quietly():
    """``usv-verify claims 2>&1 >/dev/null | head -1``: the progress lines are on stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "usv_verify.cli", "claims", "--profile", "quick",
                             "--only", "def1"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    proc.stderr.close()
    assert proc.wait(timeout=120) == 141


def test_a_broken_pipe_that_is_not_stdout_is_an_unexpected_failure(monkeypatch, capsys):
    def run(args):
        raise BrokenPipeError(32, "Broken pipe")  # e.g. a pipe to a worker

    commands = dict(cli._commands())
    commands["scenarios"] = (commands["scenarios"][0], run)
    monkeypatch.setattr(cli, "_commands", lambda: commands)
    monkeypatch.delenv("USV_VERIFY_DEBUG", raising=False)
    assert cli.main(["scenarios"]) == 1
    assert "unexpected failure: BrokenPipeError" in capsys.readouterr().err
