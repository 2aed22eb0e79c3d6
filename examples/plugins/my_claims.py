"""An example claims plugin: a claim of your own, run by every usv-verify command like the paper's.

Run it from the command line with ``--plugin``::

    usv-verify claims --plugin examples/plugins/my_claims.py --only example --profile quick --json
    usv-verify check --plugin examples/plugins/my_claims.py --profile quick     # it is gated

The claim, ``example.coast-down``: with the thrusters off (tau = 0, no disturbance), CyberShip II
coasting from any body velocity with |u|, |v| <= 2 m/s and |r| <= 1 rad/s keeps at most half of its
kinetic energy after 60 s. It is a simulation sweep: the corners of the box and random draws from it,
integrated together with the suite's RK4 step (``usv_verify.sim.simulator.rk4_step``) on the plant model
of ``usv_verify.model.plant``, looked up at call time so that a change to the plant is seen. The worst
case a local search finds keeps about 0.23 (a slow surge of 0.11 m/s with a little sway and yaw; after
30 s it would still keep 0.93, which is why the horizon is 60 s); a plant whose damping were weaker
would keep more, and the claim would be ``falsified``, with the initial velocity as its witness
(``usv-verify replay --plugin examples/plugins/my_claims.py WITNESS.json`` re-runs it). It is gated with the expected verdict ``not-refuted``, so ``check`` fails if it ever flips.

Writing your own: register each claim with ``usv_verify.claims.registry.claim`` at import; its check
receives the run context (``ctx.claim_id``, ``ctx.budget`` for how much to spend) and returns a
``CheckResult``. Use a built-in report section (``group="plant"``, ...) or register one, as below.

Shipping it as a package (no ``--plugin`` needed): put this module in a package, say
``my_usv_claims/claims.py``, and declare it as an entry point of the group ``usv_verify.claims`` in the
package's ``pyproject.toml``::

    [project]
    name = "my-usv-claims"
    version = "0.1.0"
    dependencies = ["usv-verify"]

    [project.entry-points."usv_verify.claims"]
    my_claims = "my_usv_claims.claims"      # the module to import (not module:function)

After ``pip install .`` (or ``pip install -e .``) every usv-verify command imports
``my_usv_claims.claims`` before it reads the claims.
"""

from __future__ import annotations

import itertools

import numpy as np

from usv_verify.claims.registry import Method, claim, register_group
from usv_verify.claims.witness import in_range, vector
from usv_verify.model import plant
from usv_verify.model.disturbance import Disturbance
from usv_verify.sim.simulator import rk4_step
from usv_verify.verdicts import CheckResult, Strength, Verdict

#: the report section of this plugin's claims (after the built-in sections)
GROUP = register_group("examples", "Example plugin claims (examples/plugins/my_claims.py)")

V_MAX = np.array([2.0, 2.0, 1.0])  # |u|, |v| (m/s), |r| (rad/s)
HORIZON = 60.0  # s
DT = 0.05  # s, the plant step
KEEP = 0.5  # the largest fraction of the initial kinetic energy left after HORIZON


def energy_kept(V0: np.ndarray) -> np.ndarray:
    """E(HORIZON) / E(0) of free motion (tau = 0) from each row of ``V0`` (shape (n, 3))."""
    params, calm = plant.CYBERSHIP2, Disturbance()
    eta, V = np.zeros_like(V0), np.array(V0, dtype=float)
    tau = np.zeros(3)
    for k in range(round(HORIZON / DT)):
        eta, V = rk4_step(eta, V, tau, DT, k * DT, params, calm)
    return plant.kinetic_energy(V, params) / plant.kinetic_energy(V0, params)


def _verdict(claim_id: str, V0: np.ndarray, evidence: dict) -> CheckResult:
    kept = energy_kept(V0)
    worst = int(np.argmax(kept))
    evidence = {**evidence, "worst_energy_kept": float(kept[worst]), "worst_V0": V0[worst].tolist()}
    if kept[worst] > KEEP:
        return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED,
                           summary=f"coasting from V0 = {V0[worst].round(4).tolist()} keeps {kept[worst]:.3f} of "
                                   f"its energy after {HORIZON:g} s (at most {KEEP} claimed)",
                           evidence=evidence, witness={"claim_id": claim_id, "input": V0[worst].tolist()})
    return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                       summary=f"the worst of {len(V0)} coast-downs keeps {kept[worst]:.3f} of its energy after "
                               f"{HORIZON:g} s (at most {KEEP} claimed)",
                       evidence=evidence)


def replay(witness: dict) -> CheckResult:
    """Re-run the one coast-down of a witness (``usv-verify replay``)."""
    V0 = np.array([witness["input"]], dtype=float)
    return _verdict("example.coast-down", V0, {"n_cases": 1, "distribution": "the replayed witness"})


def validate(witness: dict) -> None:
    """A witness's initial velocity is three finite numbers inside the claim's box (before a replay)."""
    for i, (x, bound) in enumerate(zip(vector(witness, "input", 3), V_MAX)):
        in_range(x, -bound, bound, f"witness.input[{i}]")


@claim(id="example.coast-down", group=GROUP, source="examples/plugins/my_claims.py",
       statement=f"with tau = 0, CyberShip II coasting from |u|, |v| <= 2 m/s, |r| <= 1 rad/s keeps at most "
                 f"{KEEP} of its kinetic energy after {HORIZON:g} s",
       method=Method.SIMULATION, expected=Verdict.NOT_REFUTED, gated=True, replay=replay, validate=validate)
def check_coast_down(ctx) -> CheckResult:
    b = ctx.budget
    n = 4 * b.sim_batch * b.sim_batches  # 256 draws in the quick and standard profiles
    corners = np.array(list(itertools.product(*[(-v, v) for v in V_MAX])))
    draws = np.random.default_rng(b.seed).uniform(-V_MAX, V_MAX, size=(n, 3))
    V0 = np.vstack([corners, draws])
    return _verdict(ctx.claim_id, V0, {
        "n_cases": len(V0), "horizon_s": HORIZON, "dt_s": DT,
        "distribution": f"the 8 corners of the box, then {n} draws uniform on |u|, |v| <= 2 m/s, |r| <= 1 rad/s "
                        f"(seed {b.seed})"})
