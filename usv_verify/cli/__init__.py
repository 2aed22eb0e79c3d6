"""Command-line interface: ``usv-verify COMMAND``, one module per command.

Exit codes: 0 success; 1 a gate mismatch (``check``, ``report --fail-on-gate``) or a witness that does
not reproduce (``replay``, ``certify``); 2 bad input or usage (one line on stderr naming the value and
what is allowed), refused before any heavy import or work; 130 interrupted (SIGINT, Ctrl-C: the process
then ends by SIGINT, see :func:`entry`); 143
terminated (SIGTERM, e.g. a cancelled CI job): both unwind the command (worker processes stopped,
temporary files removed, earlier outputs kept) and print one line; 141, silently, when the reader
of standard output or error has gone (``usv-verify claims --list | head``). An unexpected failure
prints one line without a traceback (``USV_VERIFY_DEBUG=1`` shows it).

Each command module exposes ``add_parser(subparsers)`` and ``run(args)`` and imports the scientific
stack only inside ``run``.
"""

from __future__ import annotations

import os
import sys
from typing import Sequence

from usv_verify import __version__
from usv_verify.cli import check, claims, render, replay, report, scenarios, simulate
from usv_verify.cli.common import Parser, UsageError
from usv_verify.cli.process import Terminated, end_by_sigint, gone_readers, sigterm_unwinds, to_devnull
from usv_verify.errors import InvalidParameter, UsvVerifyError

__all__ = ["main", "entry", "build_parser", "COMMANDS"]

#: command name -> (module registering the parser, function running it)
COMMANDS = {
    "scenarios": (scenarios.add_parser, scenarios.run),
    "simulate": (simulate.add_parser, simulate.run),
    "claims": (claims.add_parser, claims.run),
    "replay": (replay.add_parser, replay.run),
    "certify": (replay.add_certify_parser, replay.run_certify),
    "report": (report.add_parser, report.run),
    "render": (render.add_parser, render.run),
    "check": (check.add_parser, check.run),
}
_OPTIONAL = ("validate",)  # command modules added when present (usv_verify/cli/<name>.py)


def _commands() -> dict:
    out = dict(COMMANDS)
    for name in _OPTIONAL:
        try:
            mod = __import__(f"usv_verify.cli.{name}", fromlist=["run"])
        except ImportError:
            continue
        out[name] = (mod.add_parser, mod.run)
    return out


def build_parser(commands: dict | None = None) -> Parser:
    commands = _commands() if commands is None else commands
    p = Parser(prog="usv-verify", description="Verification suite for FTPPC shared control of USVs.")
    p.add_argument("--version", action="version", version=f"usv-verify {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for add, _ in commands.values():
        add(sub)
    return p


def _overview(parser: Parser) -> str:
    """Bare ``usv-verify``: the commands, one line each."""
    sub = next(a for a in parser._actions if a.dest == "command")
    lines = [f"usv-verify {__version__}: verification suite for FTPPC shared control of USVs", "", "commands:"]
    lines += [f"  {c.dest:10s} {c.help}" for c in sub._choices_actions]
    lines += ["", "usv-verify COMMAND --help for its options"]
    return "\n".join(lines)


def _engine_from_environment() -> str | None:
    """``USV_VERIFY_ENGINE``, read once here (the package reads no environment) and checked: None when
    unset. The command runs inside its :func:`~usv_verify.sim.compiled.preferred_engine` and passes it
    on in each run context (``args.engine``), so that worker processes prefer it too."""
    value = os.environ.get("USV_VERIFY_ENGINE")
    if value:
        from usv_verify.sim.types import ENGINES
        if value not in ENGINES:
            raise UsageError(f"USV_VERIFY_ENGINE={value!r}; valid: {', '.join(ENGINES)} (or unset)")
    return value or None


def main(argv: Sequence[str] | None = None) -> int:
    with sigterm_unwinds():
        return _main(argv)


def entry() -> None:
    """The process edge (the console script and ``python -m usv_verify.cli``): :func:`main`, and the process
    ends with its code; except after an interrupt (130), where, once the command has unwound and printed
    its line, the process ends *by* SIGINT, after the interpreter's exit handlers. That is what a shell
    expects of an interrupted program: ``$?`` is 130 either way, but a script running it stops too
    only if it died of SIGINT (a plain exit 130 lets the script go on to its next line). CPython does
    the same for an unhandled KeyboardInterrupt, and did it here by chance: it marks a KeyboardInterrupt
    that escapes an ``exec`` of source text (a dataclass being created, for one) as unhandled even once
    caught, so an interrupted command ended by SIGINT about one time in four and with 130 otherwise."""
    import atexit

    interrupted: list[bool] = []
    atexit.register(end_by_sigint, interrupted)  # registered first, so run last
    code = main()
    if code == 130:
        interrupted.append(True)
    sys.exit(code)


def _main(argv: Sequence[str] | None) -> int:
    commands = _commands()
    parser = build_parser(commands)
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        print(_overview(parser))
        return 0
    try:
        args = parser.parse_args(argv)
        args.engine = _engine_from_environment()
        if args.command is None:
            raise UsageError("no command given; run `usv-verify` for the list")
        run = commands[args.command][1]
        with _edge(args):
            return run(args)
    except (UsageError, InvalidParameter, UsvVerifyError) as err:
        print(f"usv-verify: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("usv-verify: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("usv-verify: terminated", file=sys.stderr)
        return 143
    except Exception as err:  # never a traceback for users; USV_VERIFY_DEBUG shows it
        gone = gone_readers() if isinstance(err, BrokenPipeError) else []
        if gone:  # `usv-verify ... | head`: the reader has what it wanted; stop quietly, as a tool
            to_devnull(gone)  # killed by SIGPIPE does (128 + 13)
            return 141
        if os.environ.get("USV_VERIFY_DEBUG"):
            raise
        print(f"usv-verify: unexpected failure: {type(err).__name__}: {err} "
              f"(set USV_VERIFY_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


def _edge(args):
    """The block a command runs in: its engine preferred (``args.engine``) and, with ``--scheduler``, its
    executor open as ``args.executor`` (closed after the command; None without one). Commands pass both
    on explicitly, in the :class:`~usv_verify.claims.context.RunContext` they make
    (:func:`usv_verify.cli.common.run_context`)."""
    import contextlib
    stack = contextlib.ExitStack()
    args.executor = None
    if args.engine is not None:
        from usv_verify.sim.compiled import preferred_engine
        stack.enter_context(preferred_engine(args.engine))
    spec = getattr(args, "scheduler", None)
    if spec is not None:
        from usv_verify.sim.executor import get_executor
        args.executor = stack.enter_context(get_executor(spec))
    return stack
