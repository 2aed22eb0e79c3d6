"""The compiled engine: which engine runs a simulation, and the compiled one's entry point.

:func:`usv_verify.sim.simulator.simulate` is the reference implementation: vectorized numpy over the
batch, one array operation per term. Its cost is dominated by the fixed overhead of those
operations (about 0.3 ms per step whatever the batch), which is what a campaign of a few dozen
trajectories pays. The compiled engine runs the *same* loop in machine code (:func:`run_compiled`): per
row and step it does exactly what the numpy loop does, in the same order of operations, so the two agree
to rounding (``tests/test_compiled.py`` checks every summary, series, status and message on every shipped
scenario, mode, clock, blend law, term form, envelope, disturbance and saturation). Its pieces, one
concept per module:

* :mod:`.compiled_jit` -- how the kernels are compiled and cached (numba's decorators, the on-disk cache);
* :mod:`.compiled_scalar` -- the model's pieces for one row (eq. 2, 20-37), the kernels' integer codes;
* :mod:`.compiled_types` -- what the kernels are given (namedtuples of arrays);
* :mod:`.compiled_phases` -- the loop's phases for one row at a time;
* :mod:`.compiled_rows` -- the engine's kernel: the phases inlined into one loop per row;
* :mod:`.compiled_marshal` -- the driver: a problem into arrays, blocks of signals, a result out.

What stays in numpy, single-sourced: the exogenous signals (reference, joystick, disturbance) are
evaluated by their own classes for a block of steps and handed to the kernel as arrays, and the
failure messages of stopped rows are recomputed by :meth:`FtppcDesign.output`.

The engine is chosen by :func:`choose_engine`: ``numpy`` whenever the compiled loop cannot
reproduce the run -- numba missing, or an object the kernel does not know by its exact type (a
controller other than :class:`FtppcDesign`, or a subclassed or wrapped design, envelope, set,
switch, plant, disturbance, reference or joystick: that is how a planted fault is passed in, as a
value), or :attr:`SimOptions.faults` set. Nothing is fingerprinted: a test that monkeypatches a
module function asks for ``engine="numpy"`` itself. Inside :func:`preferred_engine` (entered by the
run context from ``USV_VERIFY_ENGINE``, read once at the edge) one engine is forced everywhere.
"""

from __future__ import annotations

import contextlib
import contextvars

from usv_verify.errors import InvalidParameter
from usv_verify.model.constraints import Polytope
from usv_verify.model.controller import FtppcDesign, FtppcGains
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import Joystick, JoystickKind
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import VesselParams
from usv_verify.model.reference import Reference
from usv_verify.model.shared import SwitchParams

from .compiled_jit import available
from .compiled_jit import enable_disk_cache as _enable_disk_cache  # noqa: F401 (the probe's name, tests)
from .compiled_marshal import run_compiled
from .compiled_scalar import BREACHED, DIVERGED, OK, PLANT_DIVERGED, PRECONDITION  # noqa: F401 (the codes)
from .types import ENGINES

__all__ = ["ENGINES", "available", "requested_engine", "preferred_engine", "current_preference", "check_engine", "choose_engine", "unsupported_reason", "run_compiled"]

# -- what the kernel knows: exact types; anything else (a wrapped or subclassed object) goes to numpy --
def unsupported_reason(problem, options) -> str | None:
    """Why the compiled engine cannot run this simulation (None: it can).

    The kernel re-implements the methods of the objects it is given, so it runs only objects it knows
    by their *exact* type: :class:`FtppcDesign` with its gains, filter, model and one of the two
    envelopes, a plain :class:`Polytope`, :class:`SwitchParams`, :class:`VesselParams`,
    :class:`Disturbance`, :class:`Reference` and :class:`Joystick`. A planted fault is a value -- a
    subclass overriding a method, or a wrapper -- and so runs on the numpy engine, which calls the
    objects' own methods; so does a run with :attr:`SimOptions.faults` set (replaced module-level steps).
    """
    if not available():
        return "numba is not installed"
    if getattr(options, "faults", None):
        return "SimOptions.faults replaces steps of the loop (only the numpy engine runs them)"
    ctrl = problem.controller
    if type(ctrl) is not FtppcDesign:
        return f"controller {type(ctrl).__name__} is not FtppcDesign"
    known = [("gains", ctrl.gains, (FtppcGains,)), ("filter", ctrl.filt, (FilterParams,)),
             ("controller model", ctrl.model, (VesselParams,)),
             ("position envelope", ctrl.env_eta, (FixedTimeEnvelope, ExponentialEnvelope)),
             ("velocity envelope", ctrl.env_V, (FixedTimeEnvelope, ExponentialEnvelope)),
             ("constraint set", problem.polytope, (Polytope,)),
             ("switch", problem.switch, (SwitchParams,)), ("plant", problem.plant, (VesselParams,)),
             ("disturbance", problem.disturbance, (Disturbance,)), ("reference", problem.reference, (Reference,)),
             ("joystick", problem.joystick, (Joystick,))]
    for what, obj, types in known:
        if type(obj) not in types:
            return f"{what} {type(obj).__name__} is not one the kernel knows ({', '.join(t.__name__ for t in types)})"
    if type(problem.joystick.kind) is not JoystickKind:
        return f"joystick kind {problem.joystick.kind!r} is not one the kernel knows"
    return None


#: the engine a run prefers over its options' (None: each simulation's own ``options.engine``); set only
#: inside :func:`preferred_engine`, which the run context enters around each check and each worker task
#: (a context variable, scoped like ``numpy.errstate``, so that no analysis can forget to pass it on)
_PREFERRED: contextvars.ContextVar[str | None] = contextvars.ContextVar("usv_verify_preferred_engine",
                                                                         default=None)


def check_engine(name: str, value) -> str:
    """``value`` if it names an engine (``auto``, ``numpy``, ``compiled``); raises :class:`InvalidParameter`
    naming ``name`` otherwise (the edge checks ``USV_VERIFY_ENGINE`` with this)."""
    if value not in ENGINES:
        raise InvalidParameter(name, value, f"must be one of {list(ENGINES)}")
    return value


@contextlib.contextmanager
def preferred_engine(engine: str | None):
    """Inside the block, every simulation runs on ``engine`` whatever its options ask; ``auto``: the
    options decide again; None: the enclosing block's preference stays. The edge (the CLI, the pytest
    configuration) reads ``USV_VERIFY_ENGINE`` once and passes it in a
    :class:`usv_verify.claims.context.RunContext`, which enters this block around each check."""
    if engine is None:
        yield
        return
    check_engine("engine", engine)
    token = _PREFERRED.set(None if engine == "auto" else engine)
    try:
        yield
    finally:
        _PREFERRED.reset(token)


def current_preference() -> str | None:
    """The engine the enclosing :func:`preferred_engine` forces (None: none), to hand to a worker process,
    which does not inherit the block."""
    return _PREFERRED.get()


def requested_engine(default: str = "auto") -> str:
    """The engine asked for: the :func:`preferred_engine` of the enclosing block when one is set, else
    ``default`` (the simulation's ``options.engine``)."""
    return check_engine("engine", _PREFERRED.get() or default)


def choose_engine(problem, options) -> tuple[str, str]:
    """``(engine, why)`` for this run: ``options.engine``, overridden inside :func:`preferred_engine`."""
    wanted = requested_engine(options.engine)
    if wanted == "numpy":
        return "numpy", "asked for"
    reason = unsupported_reason(problem, options)
    if reason is None:
        return "compiled", "supported"
    if wanted == "compiled":
        raise InvalidParameter("engine", "compiled", f"cannot run this simulation: {reason}")
    return "numpy", reason
