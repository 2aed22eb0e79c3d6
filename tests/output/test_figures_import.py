"""Importing the figure modules does no matplotlib work (issue 16.4): no matplotlib import, no backend chosen.

Each probe runs in a fresh interpreter (``sys.executable -c``), since matplotlib, once imported by any test,
stays in ``sys.modules``. The planted probes import pyplot or select a backend first and show that the
same assertions fail, so they can detect what they guard against.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

FIGURE_MODULES = ("usv_verify.output.figures", "usv_verify.output.handover_figures")

_PROBE = """
import json, sys
{pre}
for name in {modules!r}:
    __import__(name)
state = {{"matplotlib": "matplotlib" in sys.modules}}
if {draw!r}:
    import numpy as np
    from usv_verify.output import figures
    svg = figures.switch_signal(np.arange(5.0), np.array([0.0, 1.0, 1.0, 0.0, 0.0]), "probe")
    state["svg"] = svg.startswith("<svg")
state["pyplot"] = "matplotlib.pyplot" in sys.modules
if "matplotlib" in sys.modules:
    import matplotlib
    state["backend"] = matplotlib.rcParams._get_backend_or_none()  # None: no backend selected yet
print(json.dumps(state))
"""


def _probe(modules=FIGURE_MODULES, *, pre: str = "", draw: bool = False) -> dict:
    """What a fresh interpreter has loaded after running ``pre`` and importing ``modules`` (then drawing one
    figure if ``draw``): ``matplotlib``/``pyplot`` loaded, and the selected ``backend`` (None: none)."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}  # a user's backend choice is not ours
    out = subprocess.run([sys.executable, "-c", _PROBE.format(pre=pre, modules=tuple(modules), draw=draw)],
                         capture_output=True, text=True, timeout=300, env=env, check=False)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_figure_modules_does_not_import_matplotlib():
    state = _probe()
    assert state == {"matplotlib": False, "pyplot": False}, state


def test_drawing_uses_no_pyplot_and_selects_no_backend():
    """A figure is a ``Figure`` on its own Agg canvas: drawing one loads neither pyplot nor a backend."""
    state = _probe(draw=True)
    assert state["svg"] is True
    assert state["pyplot"] is False, state
    assert state["backend"] is None, state


def test_importing_the_report_selects_no_backend():
    """The report's own imports pull in matplotlib (python-control, imported by ``analyses.margins``, imports
    pyplot), so only the backend can be checked there: nothing in the package selects one."""
    state = _probe(FIGURE_MODULES + ("usv_verify.output.report",))
    assert state.get("backend") is None, state


def test_planted_pyplot_import_is_detected():
    state = _probe(pre="import matplotlib.pyplot")
    assert state["matplotlib"] is True and state["pyplot"] is True, state


def test_planted_backend_selection_is_detected():
    state = _probe(pre="import matplotlib; matplotlib.use('Agg')")
    assert state["matplotlib"] is True and str(state["backend"]).lower() == "agg", state
