"""Scenarios: the problems the analyses take.

``scenario`` (the :class:`Scenario` bundle and :func:`stack`), ``config`` (scenario files, TOML,
schema ``usv-verify.scenario/1``) and ``shipped`` (the paper's four cases, section IV, Fig. 3-4,
read from ``files/`` on first use). The names of ``shipped`` are re-exported here.
"""

from .scenario import INITIAL_OFFSET, PAPER_SWITCH, Scenario, stack
from .shipped import PAPER_SCENARIOS, get_scenario, scenario_names, scenario_text

__all__ = ["Scenario", "PAPER_SCENARIOS", "PAPER_SWITCH", "INITIAL_OFFSET", "get_scenario", "scenario_names",
           "scenario_text", "stack"]
