"""The process edge of the CLI: how signals and broken pipes end a command.

SIGINT (Ctrl-C) raises ``KeyboardInterrupt`` and SIGTERM raises :class:`Terminated` in the main thread
(:func:`sigterm_unwinds`), so that the command unwinds (worker processes stopped, temporary files
removed, earlier outputs kept) and prints one line; an interrupted process then ends *by* SIGINT
(:func:`end_by_sigint`, see :func:`usv_verify.cli.entry`). A broken pipe whose reader has gone
(``| head``) ends it quietly (:func:`gone_readers`, :func:`to_devnull`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["Terminated", "sigterm_unwinds", "end_by_sigint", "gone_readers", "to_devnull"]


class Terminated(BaseException):
    """SIGTERM, raised in the main thread (:func:`sigterm_unwinds`) so that a terminated command unwinds
    as an interrupted one does, instead of dying where it stands. A ``BaseException``, like
    ``KeyboardInterrupt``: no ``except Exception`` of the suite swallows it."""


@contextlib.contextmanager
def sigterm_unwinds():
    """SIGTERM raises :class:`Terminated` during the block (main thread only; the previous handler is
    restored after it). Pool workers forked meanwhile reset it (``sim.executor._pool_worker``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def end_by_sigint(interrupted: list[bool]) -> None:
    """An exit handler: if ``interrupted`` is not empty, flush the standard streams and end the process
    by SIGINT (its default action), as a shell expects of an interrupted program."""
    if not interrupted:
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGINT)


def gone_readers() -> list:
    """The standard streams (stdout, stderr) that are a pipe or socket whose reader has closed it: a
    broken pipe that is the reader's doing (``| head``), not a failure of the command (a broken pipe
    to a worker is one)."""
    import select

    gone = []
    for stream in (sys.stdout, sys.stderr):
        try:
            poller = select.poll()
            poller.register(stream.fileno(), select.POLLOUT)
            if any(ev & select.POLLERR for _, ev in poller.poll(0)):
                gone.append(stream)
        except (AttributeError, OSError, ValueError):  # no poll, or the stream is not a file
            pass
    return gone


def to_devnull(streams: list) -> None:
    """Point the file descriptors of ``streams`` at /dev/null, so that the interpreter's final flush of
    what is still buffered for the gone reader does not fail again ("Exception ignored ... BrokenPipeError")."""
    for stream in streams:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stream.fileno())
            os.close(devnull)
        except (AttributeError, OSError, ValueError):
            pass
