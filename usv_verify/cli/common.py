"""What every command shares: the usage error, the parser class, argument types, formatting, progress.

Nothing here imports the scientific stack, so a bad option or a bad file is refused before any heavy
import (the commands import what they need inside ``run``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from usv_verify.errors import UsvVerifyError

__all__ = ["UsageError", "Parser", "positive_float", "positive_int", "pick", "fmt", "PROFILES_HELP",
           "add_profile", "add_scheduler", "add_config", "load_configs", "add_plugin", "load_plugins", "Progress",
           "run_claims_here"]

#: one profile vocabulary for ``claims``, ``report`` and ``check`` (same default everywhere)
PROFILES_HELP = ("quick | standard (default) | thorough; dev is a larger standard run, ci an alias of standard "
                 "(see docs/guide.md, Profiles)")
DEFAULT_PROFILE = "standard"


class UsageError(UsvVerifyError, ValueError):
    """Bad command-line usage (exit code 2)."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        where = self.prog.removeprefix("usv-verify").strip()
        raise UsageError(f"{where}: {message}" if where else message)


def positive_float(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r} is not a number") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{name}={text!r} must be a finite number > 0")
        return value
    return parse


def positive_int(name: str, maximum: int = 10**9):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r} is not an integer") from None
        if not 1 <= value <= maximum:
            raise argparse.ArgumentTypeError(f"{name}={text!r} must be an integer in [1, {maximum}]")
        return value
    return parse


def pick(kind: str, value: str, enum_cls, extra: tuple[str, ...] = ()):
    """``value`` as a member of ``enum_cls`` (:func:`usv_verify.errors.coerce_enum`, the one coercion), as
    a usage error naming ``kind`` and the valid values (``extra``: other words the option accepts)."""
    from usv_verify.errors import InvalidChoice, coerce_enum
    try:
        return coerce_enum(enum_cls, kind, value)
    except InvalidChoice:
        valid = ", ".join([m.value for m in enum_cls] + list(extra))
        raise UsageError(f"unknown {kind} {value!r}; valid: {valid}") from None


def fmt(x, unit="", digits=4):
    return "n/a" if x is None else f"{x:.{digits}g}{unit}"


def add_profile(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default=None, metavar="P", help=PROFILES_HELP)


def add_scheduler(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", default=None, metavar="SPEC",
                   help="where campaign simulations run: serial | processes[:N] | local (a Dask cluster on loopback) | "
                        "tcp://HOST:PORT (a Dask scheduler: it executes the pickled code sent to it, so use only one "
                        "you control)")


def add_config(p: argparse.ArgumentParser, what: str = "a scenario file (repeatable)") -> None:
    p.add_argument("--config", type=Path, action="append", default=[], metavar="FILE", help=what)


#: the entry-point group of claim plugins (:data:`usv_verify.claims.plugins.ENTRY_POINT_GROUP`), named here
#: too so that a command finds none without importing the claims
PLUGIN_GROUP = "usv_verify.claims"
_PLUGIN_ALLOWED = "give a dotted module name importable from sys.path, or a path to a .py file"


def plugin_spec(text: str) -> str:
    """``--plugin`` as given, refused at parsing when it names no file or is no module name (the import
    itself, and what it registers, are checked by :func:`load_plugins`)."""
    import re
    if text.endswith(".py") or "/" in text or "\\" in text:
        path = Path(text)
        if not path.exists():
            raise argparse.ArgumentTypeError(f"{text!r}: no such file; {_PLUGIN_ALLOWED}")
        if not path.is_file() or path.suffix != ".py":
            raise argparse.ArgumentTypeError(f"{text!r} is not a .py file; {_PLUGIN_ALLOWED}")
    elif not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", text, flags=re.ASCII):
        raise argparse.ArgumentTypeError(f"{text!r} is neither a module name nor a .py file; {_PLUGIN_ALLOWED}")
    return text


def add_plugin(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plugin", type=plugin_spec, action="append", default=[], metavar="MODULE_OR_FILE",
                   help="also load the claims a module (dotted name) or a .py file registers (repeatable); "
                        f"installed packages' `{PLUGIN_GROUP}` entry points are always loaded (docs/guide.md, "
                        "Adding your own claims)")


def load_plugins(args) -> None:
    """Load the claim plugins of a command (:mod:`usv_verify.claims.plugins`): the installed entry points,
    then ``--plugin`` in order. A plugin that cannot be loaded is a usage error (exit 2), before any claim
    runs; with neither, nothing is imported."""
    from importlib.metadata import entry_points
    specs = getattr(args, "plugin", None) or []
    if not specs and not entry_points(group=PLUGIN_GROUP):
        return
    from usv_verify.claims.plugins import PluginError, load_plugins as load
    try:
        load(specs)
    except PluginError as err:
        raise UsageError(str(err)) from None


def load_configs(paths: list[Path]):
    """The scenario files, loaded and validated (exit 2 naming the file and key), names unique."""
    if not paths:
        return []
    from usv_verify.scenarios.config import load_scenario
    configs = [load_scenario(p) for p in paths]
    names = [c.scenario.name for c in configs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"--config: scenario name(s) {', '.join(map(repr, dup))} appear more than once")
    return configs


def budget_for(profile: str | None):
    from usv_verify.profiles import get_budget
    return get_budget(profile or DEFAULT_PROFILE)


def run_context(args, budget=None, progress=None):
    """The :class:`~usv_verify.claims.context.RunContext` of a command: its profile's budget (or
    ``budget``), the engine and executor the edge set on ``args`` (:func:`usv_verify.cli._edge`), fresh
    caches and ``progress``."""
    from usv_verify.claims.context import RunContext
    return RunContext(budget=budget if budget is not None else budget_for(getattr(args, "profile", None)),
                      engine=getattr(args, "engine", None), executor=getattr(args, "executor", None),
                      progress=progress)


def run_claims_here(claims: list, ctx, args, progress=None) -> list:
    """Run a command's claims: on :func:`~usv_verify.sim.executor.default_workers` processes (both cores
    here; the claims of one ``share:`` tag in one process, :func:`usv_verify.claims.parallel.run_claims_parallel`)
    when no ``--scheduler`` was given and every claim is registered (a worker finds it by id: the paper's
    claims and the plugins'); otherwise in this process, the campaigns' parts on the scheduler if any (a
    scenario file's claims are closures, built here). The verdicts are the same either way: every check
    is deterministic for its budget."""
    from usv_verify.claims import REGISTRY
    from usv_verify.claims.registry import run_claims
    from usv_verify.sim.executor import default_workers
    progress = progress if progress is not None else ctx.progress
    registered = all(c.id in REGISTRY and REGISTRY[c.id] is c for c in claims)
    if getattr(args, "executor", None) is None and registered and len(claims) > 1 and default_workers() > 1:
        from usv_verify.claims.parallel import run_claims_parallel
        runs, _ = run_claims_parallel([c.id for c in claims], ctx, progress=progress)
        return runs
    return run_claims(claims, ctx, progress=progress)


class Progress:
    """Progress on stderr: a bar on a terminal; on anything else (a CI log) one line per finished claim
    (``[k/n] id verdict seconds``) and a final line with totals."""

    def __init__(self, stream=None, tty: bool | None = None) -> None:
        import time
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self._clock = time.monotonic
        self.t0 = self.last = self._clock()
        self.counts: dict[str, int] = {}

    def __call__(self, k: int, n: int, cid: str, run=None) -> None:
        now = self._clock()
        # the claim's own check time when known (on a pool, claims finish in batches: the time since the
        # previous line would be 0 for all but one)
        seconds, self.last = (run.seconds if run is not None else now - self.last), now
        verdict = "-" if run is None else run.result.verdict.value
        if run is not None:
            self.counts[verdict] = self.counts.get(verdict, 0) + 1
        if self.tty:
            width = 30
            done = int(width * k / max(n, 1))
            end = "\n" if k == n else ""
            print(f"\r[{'#' * done}{'.' * (width - done)}] {k}/{n} {cid[:48]:<48s}", end=end, file=self.stream,
                  flush=True)
        else:
            print(f"[{k}/{n}] {cid} {verdict} {seconds:.1f} s", file=self.stream, flush=True)
        if k == n and not self.tty:
            totals = ", ".join(f"{v} {key}" for key, v in sorted(self.counts.items()))
            print(f"done: {n} claims in {now - self.t0:.1f} s ({totals})", file=self.stream, flush=True)


def check_run_options(opts, given: dict, *, where: str = "") -> None:
    """Refuse, before any work, a run the command line asks for that is outside docs/limits.md.

    ``opts`` is the run's :class:`~usv_verify.sim.types.SimOptions` (the scenario's values with the
    command line's on top); ``given`` maps the options the user gave (``{"--dt": 0.5, ...}``) so
    that the message names the one to change. Rules: the step ``dt`` within
    ``usv_verify._validate.DT_RANGE``, the horizon at most ``MAX_T_FINAL`` and at least one step,
    at most ``MAX_RUN_STEPS`` steps, a controller period (``control_every`` steps) within the
    horizon, and with ``keep_series`` at most ``MAX_SERIES_SAMPLES`` kept samples and a memory
    estimate within ``MAX_RUN_BYTES``. Raises :class:`UsageError` (exit 2).
    """
    from usv_verify import _validate as lim

    def blame(*names: str) -> str:
        for n in names:
            if n in given:
                return f"{n} {given[n]!r}"
        return f"the scenario{(' ' + where) if where else ''}'s {names[0].lstrip('-').replace('-', '_')}"

    lo, hi = lim.DT_RANGE
    if not lo <= opts.dt <= hi:
        raise UsageError(f"{blame('--dt')}: the plant step must lie in [{lo:g}, {hi:g}] s (docs/limits.md)")
    if opts.t_final > lim.MAX_T_FINAL:
        raise UsageError(f"{blame('--t-final')}: the horizon must be at most {lim.MAX_T_FINAL:g} s (docs/limits.md)")
    steps = opts.t_final / opts.dt
    if steps < 1.0:
        raise UsageError(f"{blame('--t-final', '--dt')}: t_final/dt = {opts.t_final:g}/{opts.dt:g} gives no step; "
                         "the horizon must be at least one plant step")
    if steps > lim.MAX_RUN_STEPS:
        raise UsageError(f"{blame('--t-final', '--dt')}: t_final/dt = {steps:.3g} steps exceeds the limit "
                         f"{lim.MAX_RUN_STEPS:,} of a run (docs/limits.md); raise --dt or shorten --t-final")
    if opts.control_every > opts.n_steps:
        raise UsageError(f"{blame('--control-every', '--t-final')}: a controller period of {opts.control_every} steps "
                         f"({opts.control_period:g} s) is longer than the horizon ({opts.n_steps} steps, "
                         f"{opts.t_final:g} s); the controller would sample only once, at t = 0")
    if opts.keep_series:
        samples = opts.n_steps // opts.control_every // opts.record_every + 1
        if samples > lim.MAX_SERIES_SAMPLES:
            raise UsageError(f"{blame('--record-every', '--t-final')}: the series would keep {samples:,} samples; at "
                             f"most {lim.MAX_SERIES_SAMPLES:,} (docs/limits.md); raise --record-every")


def check_out_file(path: Path, option: str = "--out") -> None:
    """Refuse, before any work, an output file that is a directory or a special file (FIFO, device,
    socket), or whose folder is missing or not writable."""
    import os
    import stat
    if path.exists() or path.is_symlink():
        try:
            mode = os.stat(path).st_mode
        except OSError as err:
            raise UsageError(f"{option} {str(path)!r}: {err.strerror}") from None
        if not stat.S_ISREG(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "a special file (FIFO, device or socket)"
            raise UsageError(f"{option} {str(path)!r} is {kind}; give a regular file path")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {str(path)!r}: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {str(path)!r}: folder {str(parent)!r} is not writable")


def check_out_dir(path: Path, option: str = "--out") -> None:
    """Refuse, before any work, an output folder that is an existing file, or that cannot be created or
    written (a missing parent, a read-only folder)."""
    import os
    if path.exists():
        if not path.is_dir():
            raise UsageError(f"{option} {str(path)!r} is an existing file, not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise UsageError(f"{option} {str(path)!r} is not writable")
        return
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {str(path)!r}: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {str(path)!r}: cannot create it, {str(parent)!r} is not writable")


def user_claims(configs) -> list:
    """Every claim family on the scenario files (:mod:`usv_verify.claims.user_claims`)."""
    from usv_verify.claims.user_claims import user_claims as build
    return build(configs)


def print_unexpected(runs, stream=None, budget=None) -> None:
    """A finding the user did not expect is loud: every claim whose verdict differs from its expectation,
    gated or not, listed before the table (the claims ``budget`` does not run are counted on one line)."""
    skipped = [r for r in runs if budget is not None and budget.skips(r.claim.tags, r.claim.gated)]
    skipped_ids = {r.claim.id for r in skipped}
    odd = [r for r in runs if not r.matches_expected and r.claim.id not in skipped_ids]
    out = stream if stream is not None else sys.stdout
    if skipped:
        print(f"({len(skipped)} claims not run in the {budget.name} profile: inconclusive; --profile standard "
              f"runs them)", file=out)
    if not odd:
        return
    print(f"UNEXPECTED: {len(odd)} claim(s) differ from their expected verdict:", file=out)
    for r in odd:
        gated = "gated" if r.claim.gated else "not gated"
        print(f"  {r.claim.id}: expected {r.claim.expected.value}, got {r.result.verdict.value} ({gated}): "
              f"{r.result.summary}", file=out)
    print(file=out)
