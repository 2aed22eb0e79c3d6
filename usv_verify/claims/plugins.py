"""Claims a user adds: loading plugin modules that register claims of their own.

A plugin is a Python module that registers claims when it is imported, with the same API as the
suite's own check modules: the :func:`usv_verify.claims.registry.claim` decorator (or
:func:`~usv_verify.claims.registry.defer` for claims built from data). Its claims join the registry,
so every command that reads claims (``claims``, ``check``, ``report``, ``replay``, ``certify``) runs,
lists, reports, gates and replays them like the paper's. ``examples/plugins/my_claims.py`` is a
worked example; docs/guide.md, "Adding your own claims", the short version.

Where plugins come from (the CLI loads both before it reads the registry; nothing is loaded at import):

* **installed packages**: every entry point of the group ``usv_verify.claims``
  (:data:`ENTRY_POINT_GROUP`) names a module to import, e.g. in the package's ``pyproject.toml``::

      [project.entry-points."usv_verify.claims"]
      my_claims = "my_usv_claims.claims"

  (the value is a module, not ``module:attr``; entry points load in the order of their names);
* **the command line**: ``--plugin MODULE_OR_FILE`` (repeatable), a dotted module name importable from
  ``sys.path`` or a path to a ``.py`` file (imported on its own, as the module
  ``usv_verify_plugin_<stem>``: its folder is not put on ``sys.path``; a plugin of several modules is a
  package, named by its dotted name).

Report sections: a claim's ``group`` is its section of the report. A plugin uses a built-in one
(:data:`~usv_verify.claims.registry.GROUPS`: ``plant``, ``controller``, ...) or adds its own, before it
registers claims in it, with :func:`~usv_verify.claims.registry.register_group` ``(key, title)``
(``key`` a short lowercase identifier; a built-in key may only be registered again with its own title).
Plugin sections come after the built-in ones. There is no implicit default section: an unknown group
is refused, naming the known ones.

Refusals (:class:`PluginError`, an :class:`~usv_verify.errors.UsvVerifyError`: the CLI prints one line
and exits 2 before running any claim): a missing file or module, a module that fails to import (the
exception's message and the plugin's line), a claim id that is already registered (naming who has it),
a group that is neither built in nor registered, and a plugin that registers no claim. A refused plugin
leaves the registry and the report sections as they were.

Worker processes: :func:`loaded` lists the plugins loaded in this process;
:func:`usv_verify.claims.parallel.run_claims_parallel` hands that list to each task, which loads them
first (:func:`load_plugins` is idempotent: a forked worker already has them, a spawned one imports
them). Functions a plugin's check sends to ``ctx.executor`` itself are pickled by reference to its
module: a forked worker has the module (the ``processes`` scheduler on Linux); on a Dask cluster the
plugin must be an installed package.

Usage from Python (what the CLI does)::

    from usv_verify.claims.plugins import load_plugins
    ids = load_plugins(["examples/plugins/my_claims.py"])   # plus the installed entry points
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import re
import sys
import traceback
from pathlib import Path

from usv_verify.errors import UsvVerifyError

from .registry import GROUPS, REGISTRY, DuplicateClaim

__all__ = ["ENTRY_POINT_GROUP", "PluginError", "load_plugin", "load_plugins", "load_entry_points", "loaded"]

#: the entry-point group whose entries name plugin modules
ENTRY_POINT_GROUP = "usv_verify.claims"
#: what ``--plugin`` accepts, for the messages
ALLOWED = "give a dotted module name importable from sys.path, or a path to a .py file"
_DOTTED = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
#: the plugins loaded in this process, in order: spec (a module name, or a file's absolute path) -> the ids
#: of the claims it registered (mutated in place, never rebound)
_LOADED: dict[str, tuple[str, ...]] = {}
#: module name -> spec, for naming the plugin that registered a claim
_MODULES: dict[str, str] = {}
_PACKAGE_DIR = str(Path(__file__).resolve().parents[1])
_IMPORTLIB = f"{os.sep}importlib{os.sep}"


class PluginError(UsvVerifyError, ValueError):
    """A plugin that cannot be loaded: ``where`` names it (``--plugin 'x.py'``, or the entry point),
    ``problem`` says what is wrong, on one line."""

    def __init__(self, where: str, problem: str) -> None:
        self.where, self.problem = where, problem
        super().__init__(f"{where}: {problem}")

    def __reduce__(self):  # from a worker process to its parent
        return (type(self), (self.where, self.problem))


def loaded() -> tuple[str, ...]:
    """The plugins loaded in this process, in load order (what a worker process must load too)."""
    return tuple(_LOADED)


def load_plugins(specs=(), *, entry_points: bool = True, option: str = "--plugin") -> list[str]:
    """Load the installed entry points (unless ``entry_points`` is false), then each of ``specs`` (see
    :func:`load_plugin`); returns the ids of the claims they registered. Idempotent."""
    ids = load_entry_points() if entry_points else []
    for spec in specs:
        ids += load_plugin(spec, where=f"{option} {spec!r}")
    return list(dict.fromkeys(ids))  # a plugin both installed and named once


def load_entry_points(eps=None) -> list[str]:
    """Import the module of every entry point of :data:`ENTRY_POINT_GROUP` (``eps``: those instead), in
    the order of their names; returns the ids of the claims they registered."""
    if eps is None:
        from importlib.metadata import entry_points
        eps = entry_points(group=ENTRY_POINT_GROUP)
    ids: list[str] = []
    for ep in sorted(eps, key=lambda e: (e.name, e.value)):
        dist = getattr(ep, "dist", None)
        where = (f"entry point '{ep.name} = {ep.value}' (group {ENTRY_POINT_GROUP}"
                 f"{f', distribution {dist.name}' if dist is not None else ''})")
        if ep.attr or not _DOTTED.fullmatch(ep.module or ""):
            raise PluginError(where, "must name a module (`package.module`, no ':attr'); the module registers "
                                     "its claims when it is imported")
        ids += load_plugin(ep.module, where=where)
    return ids


def load_plugin(spec: str, *, where: str | None = None) -> list[str]:
    """Import the plugin ``spec`` (a dotted module name, or a path to a ``.py`` file) and return the ids
    of the claims it registered; a plugin already loaded is not imported again (its ids are returned).
    Raises :class:`PluginError` (``where`` names the plugin in the message), the registry unchanged."""
    where = where or f"plugin {spec!r}"
    key, name, path = _resolve(spec, where)
    if key in _LOADED:
        return list(_LOADED[key])
    before = set(REGISTRY)  # every claim built (the shipped scenario files' too): a clash is seen now
    imported = path is None and name in sys.modules
    with _all_or_nothing(name):
        try:
            _import(name, path)
            ids = [i for i in REGISTRY if i not in before]  # the plugin's deferred builders run here
        except DuplicateClaim as err:
            raise PluginError(where, f"claim id {err.claim_id!r} is already registered{_owner(err.claim_id)}; "
                                     "a plugin's claim ids must be new") from None
        except UsvVerifyError as err:  # a bad group, tag or verdict: the registry's own message
            raise PluginError(where, f"{_one_line(err)}{_at(err)}") from None
        except (Exception, SystemExit) as err:  # noqa: BLE001  (any failure of user code is reported)
            raise PluginError(where, f"failed to import: {type(err).__name__}: {_one_line(err)}{_at(err)}") \
                from None
        if not ids:
            raise PluginError(where, "imported, but it registered no claim (register them with "
                                     "usv_verify.claims.registry.claim or defer, at import)"
                                     + ("; it had been imported before, so its registrations ran then"
                                        if imported else ""))
    _LOADED[key] = tuple(ids)
    _MODULES[name] = key
    return ids


def _resolve(spec: str, where: str) -> tuple[str, str, Path | None]:
    """``(key, module name, file or None)`` of a spec; a missing file or a malformed name is refused."""
    if not isinstance(spec, str) or not spec.strip():
        raise PluginError(where, f"is empty; {ALLOWED}")
    if spec.endswith(".py") or "/" in spec or "\\" in spec:
        path = Path(spec)
        if not path.exists():
            raise PluginError(where, f"no such file; {ALLOWED}")
        if not path.is_file() or path.suffix != ".py":
            raise PluginError(where, f"is not a .py file; {ALLOWED}")
        path = path.resolve()
        return str(path), _file_module_name(path), path
    if not _DOTTED.fullmatch(spec):
        raise PluginError(where, f"is neither a module name nor a .py file; {ALLOWED}")
    if importlib.util.find_spec(spec.partition(".")[0]) is None:
        raise PluginError(where, f"no module named {spec.partition('.')[0]!r} on sys.path; {ALLOWED}")
    return spec, spec, None


def _file_module_name(path: Path) -> str:
    """The module name a plugin file is imported as: ``usv_verify_plugin_<stem>``, made unique by the
    path's hash when another file took that name."""
    stem = re.sub(r"\W", "_", path.stem)
    name = f"usv_verify_plugin_{stem}"
    if (name in _MODULES and _MODULES[name] != str(path)) or (name in sys.modules and name not in _MODULES):
        import hashlib
        name = f"{name}_{hashlib.sha256(str(path).encode()).hexdigest()[:8]}"
    return name


def _import(name: str, path: Path | None) -> None:
    if path is None:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name and (name == err.name or name.startswith(err.name + ".")):
                raise PluginError("", f"no module named {err.name!r} on sys.path") from None
            raise
        return
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before it runs: pickle (worker processes) finds its functions by name
    spec.loader.exec_module(module)


@contextlib.contextmanager
def _all_or_nothing(name: str):
    """The registry, the report sections and the module table restored when the block fails."""
    state = (list(REGISTRY._entries), dict(REGISTRY._claims), REGISTRY._pending)
    groups, modules = dict(GROUPS), set(sys.modules)
    try:
        yield
    except BaseException:
        REGISTRY._entries, REGISTRY._claims, REGISTRY._pending = state
        GROUPS.clear()
        GROUPS.update(groups)
        for mod in [m for m in sys.modules if (m == name or m.startswith(name + ".")) and m not in modules]:
            del sys.modules[mod]  # the plugin's own modules only, so that loading it again imports them again
        raise


def _owner(claim_id: str) -> str:
    """`` (by <plugin or module>)`` for a registered id, '' when unknown."""
    c = REGISTRY._claims.get(claim_id)
    module = getattr(getattr(c, "check", None), "__module__", None)
    if module is None:
        return ""
    return f" (by plugin {_MODULES[module]!r})" if module in _MODULES else f" (by {module})"


def _one_line(err: BaseException) -> str:
    if isinstance(err, PluginError):
        return err.problem
    text = " ".join(str(err).split())
    return text or "(no message)"


def _at(err: BaseException) -> str:
    """`` (file.py, line N)``: the innermost frame outside usv-verify and the import machinery (the
    plugin's own line); '' when there is none (a syntax error names its line itself)."""
    if isinstance(err, (SyntaxError, PluginError)):
        return ""
    frames = [f for f in traceback.extract_tb(err.__traceback__)
              if not f.filename.startswith(("<", _PACKAGE_DIR)) and _IMPORTLIB not in f.filename]
    return f" ({Path(frames[-1].filename).name}, line {frames[-1].lineno})" if frames else ""
