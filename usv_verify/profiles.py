"""Check budgets: Hypothesis settings profiles and simulation budgets, chosen by name.

Profiles, registered once with Hypothesis and selected by the ``HYPOTHESIS_PROFILE`` environment
variable (pytest) or ``--profile`` (CLI; the same default, ``standard``, for ``claims``, ``report`` and
``check``):

* ``quick``    -- a first look: the standard simulation budgets for the cheap checks, fewer Hypothesis
                  examples, a 512-trajectory invariance search, the few costly checks left out; derandomized.
* ``standard`` -- (alias ``ci``) derandomized (a fixed seed per test), no example database: the same
                  verdicts on every run; the budget the gate's expectations were measured with.
* ``dev``      -- random seeds, moderate budgets, the local example database.
* ``thorough`` -- large budgets; for a night run, not for CI.

Simulation-backed checks batch their cases (``sim_batch`` scenarios per
simulation, ``sim_batches`` simulations), so a case costs a fraction of a
Python-level simulation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from hypothesis import HealthCheck, settings

from usv_verify.errors import InvalidParameter, UnknownName

__all__ = ["Budget", "PROFILES", "get_budget", "profile_from_environment", "DEFAULT_PROFILE", "register_hypothesis_profiles"]


@dataclass(frozen=True, kw_only=True)
class Budget:
    """What one check may spend.

    ``max_examples`` Hypothesis examples per property; ``sim_batch`` scenarios
    per batched simulation; ``sim_batches`` batched simulations per
    simulation-backed property; ``deadline_ms`` per Hypothesis example
    (None: none, for simulation-backed examples whose cost is known);
    ``derandomize`` fixed seeds; ``seed`` the base seed of numpy samplers;
    ``invariance_trajectories`` the exact trajectory budget of the falsifier per invariance claim
    on the consistent reading (the readings expected to fail stop at their first counterexample,
    within ``invariance_trajectories // 4``).
    """

    name: str
    max_examples: int
    sim_batch: int
    sim_batches: int
    deadline_ms: int | None
    derandomize: bool
    seed: int = 20261213
    skip: tuple[str, ...] = ()
    invariance_trajectories: int = 10_000
    #: certify under validated numerics (usv_verify.analyses.certify, ~5-20 s per 15 s trajectory) the
    #: decisive case of these invariance readings: "none", "consistent" (the gated reading) or "all"
    certify: str = "consistent"
    #: a :class:`usv_verify.analyses.handover.budget.HandoverBudget` replacing the one the hand-over studies derive
    #: from this profile (None: derived; a test's small budget)
    handover: object | None = None

    def __post_init__(self) -> None:
        if isinstance(self.invariance_trajectories, bool) or not isinstance(self.invariance_trajectories, int) \
                or self.invariance_trajectories < 16:
            raise InvalidParameter("invariance_trajectories", self.invariance_trajectories, "must be an integer >= 16")
        if self.certify not in ("none", "consistent", "all"):
            raise InvalidParameter("certify", self.certify, "must be 'none', 'consistent' or 'all'")

    def certifies(self, reading: str) -> bool:
        """Whether the decisive case of an invariance claim on ``reading`` is certified."""
        return self.certify == "all" or (self.certify == "consistent" and reading == "consistent")

    def skips(self, tags: tuple[str, ...], gated: bool) -> bool:
        """Whether this profile leaves out a claim with these tags (never a gated one): one of its tags is
        in ``skip``; its verdict is then ``inconclusive``."""
        return not gated and any(t in self.skip for t in tags)

    def hypothesis_settings(self, *, simulation: bool = False, **overrides) -> settings:
        base = dict(
            max_examples=max(1, self.sim_batches) if simulation else self.max_examples,
            deadline=None if simulation else self.deadline_ms,
            derandomize=self.derandomize,
            database=None if self.derandomize else settings.default.database,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
            print_blob=True,
            report_multiple_bugs=False,  # one shrunk witness, even when a fault trips several checks
        )
        base.update(overrides)
        return settings(**base)


#: the tags of the claims the quick profile leaves out (reported inconclusive, "not run in this profile"):
#: ``cost:expensive``, the checks that cost seconds even with the compiled engine -- the continuous-time
#: Theorem 1 check (solve_ivp), the no-PPC baseline (not FtppcDesign, so the numpy engine) and the ordering
#: that needs it, Remark 7's guard study, the frozen-time margins along a trajectory, and the hand-over
#: studies (15-20 s of CPU per set, against a 9 s quick report)
QUICK_SKIPS = ("cost:expensive",)

PROFILES: dict[str, Budget] = {
    "quick": Budget(name="quick", max_examples=20, sim_batch=32, sim_batches=2, deadline_ms=2000, derandomize=True,
                    skip=QUICK_SKIPS, invariance_trajectories=512, certify="none"),
    "standard": Budget(name="standard", max_examples=60, sim_batch=32, sim_batches=2, deadline_ms=2000, derandomize=True,
                 invariance_trajectories=10_000),
    "dev": Budget(name="dev", max_examples=300, sim_batch=64, sim_batches=4, deadline_ms=5000, derandomize=False,
                  invariance_trajectories=40_000),
    "thorough": Budget(name="thorough", max_examples=3000, sim_batch=256, sim_batches=16, deadline_ms=None,
                       derandomize=False, invariance_trajectories=1_000_000, certify="all"),
}
#: other names of profiles: ``ci`` is the standard profile (what CI runs)
ALIASES = {"ci": "standard"}


def get_budget(name: str | None = None) -> Budget:
    """The named budget (default: ``standard``). The environment is not read here: the pytest
    configuration reads ``HYPOTHESIS_PROFILE`` once (:func:`profile_from_environment`) and the CLI
    takes ``--profile``."""
    name = name or DEFAULT_PROFILE
    name = ALIASES.get(name, name)
    try:
        return PROFILES[name]
    except KeyError as err:
        raise UnknownName("profile", name, list(PROFILES) + list(ALIASES)) from err


#: the profile of a run that names none
DEFAULT_PROFILE = "standard"


def profile_from_environment(environ=None) -> str:
    """The profile the environment asks for (``HYPOTHESIS_PROFILE``, default ``standard``), checked: for the
    edge only (the pytest configuration, which then passes the budget on explicitly)."""
    env = os.environ if environ is None else environ
    name = env.get("HYPOTHESIS_PROFILE") or DEFAULT_PROFILE
    get_budget(name)  # an unknown name fails here, naming the valid ones
    return name


def register_hypothesis_profiles() -> None:
    """Register every profile (and alias) with Hypothesis (idempotent)."""
    for name, budget in PROFILES.items():
        settings.register_profile(name, budget.hypothesis_settings())
    for alias, name in ALIASES.items():
        settings.register_profile(alias, PROFILES[name].hypothesis_settings())
