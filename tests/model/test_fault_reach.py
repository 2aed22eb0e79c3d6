"""A planted fault reaches the simulation it is meant to break, under the default ``auto`` engine.

The compiled kernel (usv_verify/sim/compiled.py) re-implements the closed loop, so a fault planted
in the Python code would silently miss it if the kernel ran. Nothing is fingerprinted: a fault is a
*value* -- a subclass overriding a method (design, envelope, constraint set), or
``SimOptions.faults`` replacing a module-level step of the numpy loop -- and the kernel runs only
the exact types it knows.

For every function the numpy loop runs that the kernel mirrors, *and every function those call*
(found by walking their source with ``ast``, so a new callee is covered without editing this
file), a fault is planted as a value and the ``auto`` result must (1) come from the numpy engine,
(2) equal the numpy engine's faulted result and (3) differ from the unfaulted ``auto`` result.
A module function called from inside a method is planted through a subclass of that method's
class whose method runs with the function replaced (the fault still travels with the object).

The file also checks the structure of the kernel (no function over 60 lines or 12 parameters)
and two regressions of the simulation layer.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import inspect
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from usv_verify.model.baselines import classic_ppc_design
from usv_verify.model.constraints import Polytope
from usv_verify.model.controller import FtppcDesign
from usv_verify.model.human import Joystick
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim import compiled, simulator
from usv_verify.sim.types import FAULTABLE_STEPS, Faults, SimOptions

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

STEP = "usv_verify.sim.simulator"  # the module whose module-level steps SimOptions.faults replaces

#: what the numpy loop calls that the kernel mirrors: (owner, name, configuration it runs in)
ROOTS = (
    [(STEP, name, "mixed") for name in FAULTABLE_STEPS if name not in ("tracking_error", "policy_levers")]
    + [(STEP, "tracking_error", "human"), (STEP, "policy_levers", "policy")]
    + [(FtppcDesign, m, "mixed") for m in ("output", "engage", "advance", "_levels", "_alpha", "envelopes",
                                           "virtual_control")]
    + [(FixedTimeEnvelope, m, "mixed") for m in ("value_rate", "initial_psi0_for")]
    + [(ExponentialEnvelope, m, "exp") for m in ("value_rate", "initial_psi0_for")]
    + [(Polytope, m, "mixed") for m in ("signed_margin", "row_margins", "values")]
)


def _key(owner, name) -> str:
    return f"{owner if isinstance(owner, str) else owner.__name__}.{name}"


def _function(owner, name):
    if isinstance(owner, str):
        return sys.modules[owner].__dict__[name]
    f = inspect.getattr_static(owner, name)
    return f.__func__ if isinstance(f, staticmethod) else f


def _callees(owner, name):
    """``(owner, name)`` of what the function calls: module functions of the package as bound in
    the function's own module, and methods of its own class called on ``self``."""
    func = _function(owner, name)
    mod = sys.modules[func.__module__]
    out = []
    for node in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(func)))):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name):
            obj = mod.__dict__.get(f.id)
            if (inspect.isfunction(obj) and obj.__module__.startswith("usv_verify.")
                    and obj.__module__ not in ("usv_verify._validate", "usv_verify.errors")):
                out.append((func.__module__, f.id))
        elif (isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id in ("self", "cls")
              and not isinstance(owner, str) and callable(getattr(owner, f.attr, None))):
            out.append((owner, f.attr))
    return out


def _closure():
    """Every root and every callee, with the callers (and their configurations) through which a
    fault in it can be planted."""
    sites = {}  # key -> (owner, name, [(caller key or None, configuration), ...])
    todo = [(o, n, None, c) for o, n, c in ROOTS]
    while todo:
        owner, name, caller, config = todo.pop(0)
        k = _key(owner, name)
        if k in sites:
            sites[k][2].append((caller, config))
            continue
        sites[k] = (owner, name, [(caller, config)])
        todo.extend((o, n, k, config) for o, n in _callees(owner, name))
    return sites


SITES = _closure()


def test_the_callee_walk_finds_the_functions_under_the_mirrored_ones():
    """The issue's example (``_base`` under ``value_rate``) and callees two levels down."""
    for k in ("FixedTimeEnvelope._base", "usv_verify.model.plant.coriolis_times",
              "usv_verify.model.plant.body_to_earth", "usv_verify.model.controller.barrier_terms",
              "usv_verify.model.controller.wrap_angle", "usv_verify.model.controller.filter_derivatives"):
        assert k in SITES, sorted(SITES)
    assert SITES["FixedTimeEnvelope._base"][2] == [("FixedTimeEnvelope.value_rate", "mixed")]


# -- planting a fault as a value --------------------------------------------------------------------
def _perturbed(x):
    """A plausible wrong value of the same kind: numbers 1 % off (plus a small offset), booleans
    flipped, an enum's next member; a tuple in its first item, a dataclass in its float fields."""
    if isinstance(x, tuple):
        return (_perturbed(x[0]),) + tuple(x[1:])
    if isinstance(x, enum.Enum):
        members = list(type(x))
        return members[(members.index(x) + 1) % len(members)]
    if dataclasses.is_dataclass(x):
        return dataclasses.replace(x, **{f.name: _perturbed(getattr(x, f.name)) for f in dataclasses.fields(x)
                                         if f.init and np.asarray(getattr(x, f.name)).dtype.kind == "f"})
    a = np.asarray(x)
    if a.dtype == bool:
        return ~a
    return a * 1.01 + 1e-3


def _faulty(func):
    def faulty(*a, **kw):
        return _perturbed(func(*a, **kw))
    return faulty


def _within(func, module, name, replacement):
    """``func`` run with ``module.name`` replaced (the fault travels with the object that calls it)."""
    def wrapped(*a, **kw):
        ns = sys.modules[module].__dict__
        saved = ns[name]
        ns[name] = replacement
        try:
            return func(*a, **kw)
        finally:
            ns[name] = saved
    return wrapped


def _copy_as(cls, obj):
    return cls(**{f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init})


def _plant(key, make, problem, options, caller=None):
    """``(problem, options)`` with the function at ``key`` replaced by ``make(original)``, as a value
    (a module function through ``caller``, default its first one)."""
    owner, name, callers = SITES[key]
    caller = callers[0][0] if caller is None else caller
    if isinstance(owner, str) and owner == STEP:
        return problem, dataclasses.replace(options, faults=Faults(**{name: make(_function(owner, name))}))
    if isinstance(owner, str):  # a module function: planted in its caller
        return _plant(caller, lambda orig: _within(orig, owner, name, make(_function(owner, name))),
                      problem, options)
    static = isinstance(inspect.getattr_static(owner, name), staticmethod)
    new = make(_function(owner, name))
    sub = type(f"Faulty{owner.__name__}", (owner,), {name: staticmethod(new) if static else new})
    if owner is FtppcDesign:
        return dataclasses.replace(problem, controller=_copy_as(sub, problem.controller)), options
    if owner in (FixedTimeEnvelope, ExponentialEnvelope):
        ctrl = problem.controller
        assert type(ctrl.env_eta) is owner, "the configuration must use this envelope"
        env = _copy_as(sub, ctrl.env_eta)
        return dataclasses.replace(problem, controller=dataclasses.replace(ctrl, env_eta=env, env_V=env)), options
    if owner is Polytope:
        return dataclasses.replace(problem, polytope=_copy_as(sub, problem.polytope)), options
    raise AssertionError(f"no way to plant a fault in {key}")


# -- the configurations -----------------------------------------------------------------------------
def _configuration(config):
    """A short run of paper-fig4-pa3 (hand-overs within 5 s) that exercises the planted function."""
    sc = get_scenario("paper-fig4-pa3")
    opts = SimOptions(t_final=5.0, dt=sc.sim_options().dt, keep_series=False, settle_after=0.0)
    rows = 3
    eta0 = np.tile(sc.eta0, (rows, 1)) + np.array([[0.0, 0.0, 0.0], [0.05, -0.05, 0.0], [0.0, 0.1, 0.02]])
    V0 = np.tile(sc.V0, (rows, 1))
    names = tuple(f"r{i}" for i in range(rows))
    if config == "human":
        return sc.problem(eta0=eta0, V0=V0, names=names), "human", opts
    if config == "policy":
        P = np.random.default_rng(4).uniform(-1.0, 1.0, (rows, 7))
        return (sc.problem(eta0=eta0, V0=V0, names=names, joystick=Joystick(kind="policy", policy=P)),
                ["auto", "shared", "shared"], opts)
    problem = sc.problem(eta0=eta0, V0=V0, names=names)
    if config == "exp":
        problem = dataclasses.replace(problem, controller=classic_ppc_design(base=problem.controller))
    return problem, ["auto", "shared", "human"], opts


def _fingerprint_of(res) -> np.ndarray:
    s = res.summary
    return np.concatenate([np.ravel(np.asarray(getattr(s, f.name), dtype=float)) for f in dataclasses.fields(s)])


_CLEAN: dict = {}


def _clean(config):
    if config not in _CLEAN:
        problem, modes, opts = _configuration(config)
        res = simulator.simulate(problem, modes, opts)
        assert res.engine == "compiled"  # the unfaulted run uses the kernel: the comparison means something
        _CLEAN[config] = res
    return _CLEAN[config]


def _differs(a, b) -> bool:
    if a.status != b.status:
        return True
    x, y = _fingerprint_of(a), _fingerprint_of(b)
    same = np.isclose(x, y, rtol=1e-9, atol=1e-12) | (np.isnan(x) & np.isnan(y))
    return not same.all()


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(SITES))
def test_a_fault_planted_as_a_value_reaches_the_auto_engine(key):
    """Through one of its callers at least (a fault in ``wrap_angle`` shows in the closed loop, not in
    the human-only run's tracking error, where the position error dominates)."""
    tried = []
    for caller, config in SITES[key][2]:
        problem, modes, opts = _configuration(config)
        fproblem, fopts = _plant(key, _faulty, problem, opts, caller)
        auto = simulator.simulate(fproblem, modes, fopts)
        ref = simulator.simulate(fproblem, modes, dataclasses.replace(fopts, engine="numpy"))
        assert auto.engine == "numpy", compiled.choose_engine(fproblem, fopts)
        assert auto.status == ref.status and auto.messages == ref.messages
        np.testing.assert_array_equal(_fingerprint_of(auto), _fingerprint_of(ref))
        if _differs(auto, _clean(config)):
            return
        tried.append((caller, config))
    raise AssertionError(f"a fault in {key} did not change the run through any of {tried}")


@pytest.mark.slow
def test_the_issue_example_base_under_value_rate():
    """Replacing ``FixedTimeEnvelope._base`` changed nothing under ``auto`` before (issue 16)."""
    problem, modes, opts = _configuration("mixed")

    def base(orig):
        def wrong(self, t, psi0):
            b, before = orig(self, t, psi0)
            return 0.5 * b, before
        return wrong

    fproblem, fopts = _plant("FixedTimeEnvelope._base", base, problem, opts)
    auto = simulator.simulate(fproblem, modes, fopts)
    assert auto.engine == "numpy"
    clean = _clean("mixed")
    assert not np.allclose(auto.summary.max_abs_z_eta, clean.summary.max_abs_z_eta, rtol=1e-6)


def test_an_unfaulted_copy_of_a_known_type_still_runs_compiled():
    """The routing is by type, not by identity: a fresh equal design and set keep the kernel."""
    problem, modes, opts = _configuration("mixed")
    fresh = dataclasses.replace(problem, controller=dataclasses.replace(problem.controller),
                                polytope=dataclasses.replace(problem.polytope))
    assert compiled.choose_engine(fresh, opts) == ("compiled", "supported")


# -- the kernel's structure -------------------------------------------------------------------------
KERNEL = Path(compiled.__file__)
MAX_LINES, MAX_PARAMS = 60, 12


def _oversized(source: str):
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            n_params = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
            n_lines = node.end_lineno - node.lineno + 1
            if n_lines > MAX_LINES or n_params > MAX_PARAMS:
                out.append((node.name, n_lines, n_params))
    return out


def test_the_structure_check_can_fail():
    long_body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    many = ", ".join(f"a{i}" for i in range(MAX_PARAMS + 1))
    src = f"def long():\n{long_body}\n\ndef wide({many}):\n    pass\n\ndef fine(a, b):\n    return a\n"
    assert [n for n, _, _ in _oversized(src)] == ["long", "wide"]


def test_no_kernel_function_is_over_60_lines_or_12_parameters():
    assert _oversized(KERNEL.read_text()) == []
