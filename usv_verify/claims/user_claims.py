"""Every claim family of the paper on a user's scenario file.

:func:`user_claims` gives, for each loaded scenario file
(:func:`usv_verify.scenarios.config.load_scenario`), one claim per family of the paper's registry
(the family of a registered id is the part before ``/``: ``thm3.invariance/P_a1`` is of the family
``thm3.invariance``), id ``<family>/<scenario name>``, parameterized by the file: its vessel, design
(gains, envelopes, filter, nominal model), set, switch, reference, joystick, actuator limits,
disturbance and ``[simulation]`` (plant step, horizon, controller period of every simulation the
claim runs; recorded in each result's evidence under ``scenario_file``). ``[variants]`` selects the
invariance readings that run. A family that does not apply to the file (no settled straight line
for the margins, a horizon that ends before the settling time, an exponential envelope for
Definition 1) or that is not parameterized by the file is reported ``inconclusive`` with the
reason, never left out; families that are identities of the paper's equations (the ``sym.*``
derivations, Definition 2, Remark 2, eq. 1) run the paper's check, which holds for every parameter
value, under the file's id.

Expectations (ledger I-63): a family the file's ``[[gate]]`` names is gated with the file's
expected verdict; the others are not gated and expect what the paper claims -- ``proved`` for
certificates and symbolic identities, ``not-refuted`` for sampled checks, ``falsified`` for the
human-only baseline and for the printed equations that do not hold -- so that :func:`unexpected`
lists every finding the user did not expect.

Witnesses carry the scenario file (``scenario_file``: name, source, sha256 and text), so
``usv-verify replay`` rebuilds the claim without the file (:func:`claim_for_witness`). The claims of
other modules join when those modules exist: requirement claims
(``usv_verify.claims.requirement_claims.requirement_claims(config)``) and hand-over claims
(``usv_verify.claims.handover_claims.handover_claims(scenario)``).

Why one file (about 700 lines): it is one mapping, from the paper's claim families to a user's file,
family by family in the registry's order; each entry is short and they share the file's parameter
plumbing (the scenario's ``[simulation]``, ``[variants]`` and evidence record).
"""

from __future__ import annotations

import hashlib
import importlib
import math
from dataclasses import dataclass, replace
from typing import Callable

from usv_verify.errors import InvalidParameter, UnknownName, WitnessError
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .registry import REGISTRY, Claim, ClaimRun, Method
from .witness import WitnessShape, claim_shape

__all__ = ["user_claims", "all_claims", "paper_families", "family_of", "unexpected", "claim_for_witness",
           "config_claims", "SCENARIO_FILE_KEY"]

#: the witness field that carries the scenario file
SCENARIO_FILE_KEY = "scenario_file"


def family_of(c: Claim) -> str:
    """The family of a claim (its ``family:`` tag, :attr:`Claim.family`)."""
    return c.family


def paper_families() -> list[str]:
    """The families of the paper's registry, in registry order."""
    from usv_verify import claims as _claims  # noqa: F401  (registers every module's claims)
    return list(dict.fromkeys(c.family for c in REGISTRY.values()))


def unexpected(runs: list[ClaimRun]) -> list[ClaimRun]:
    """The runs whose verdict differs from their claim's expected verdict, gated or not (in order)."""
    return [r for r in runs if r.result.verdict is not r.claim.expected]


def all_claims(configs=()) -> list[Claim]:
    """Every claim the tool can name: the paper's registry, then each scenario file's claims."""
    from usv_verify import claims as _claims  # noqa: F401
    return list(REGISTRY.values()) + user_claims(list(configs))


def user_claims(configs) -> list[Claim]:
    """Every family's claim on each scenario file (see the module docstring)."""
    out: list[Claim] = []
    for cfg in configs:
        out.extend(config_claims(cfg))
    return out


# -- the file and its wrapper ------------------------------------------------------------------


@dataclass(frozen=True)
class _File:
    """One scenario file as the builders see it."""

    cfg: object

    @property
    def sc(self):
        return self.cfg.scenario

    @property
    def name(self) -> str:
        return self.cfg.scenario.name

    @property
    def doc(self) -> dict:
        """What a witness embeds: enough to rebuild the claims without the file."""
        c = self.cfg
        return {"name": c.scenario.name, "source": str(c.source), "sha256": c.sha256, "text": c.text}

    @property
    def sim(self) -> dict:
        s = self.sc
        return {"t_final": s.t_final, "dt": s.dt, "control_every": s.control_every,
                "control_period": s.dt * s.control_every}

    @property
    def gates(self) -> dict[str, Verdict]:
        return {g.claim: Verdict(g.expected) for g in self.cfg.gates}

    def cid(self, family: str) -> str:
        return f"{family}/{self.name}"


def _inconclusive(cid: str, reason: str, **evidence) -> CheckResult:
    return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, summary=f"does not apply to this file: {reason}",
                       evidence={"not_applicable": reason, **evidence})


def _embed(f: _File, witness: dict | None, cid: str) -> dict | None:
    """The witness with its claim id and the scenario file; a top-level ``scenario`` naming the file's
    scenario is dropped (the file itself is in ``scenario_file``; witness validation knows the paper's
    names only)."""
    if witness is None:
        return None
    w = {k: v for k, v in witness.items() if not (k == "scenario" and v == f.name)}
    w["claim_id"] = cid
    w[SCENARIO_FILE_KEY] = f.doc
    return w


def _finish(f: _File, cid: str, result: CheckResult) -> CheckResult:
    ev = dict(result.evidence)
    ev["scenario_file"] = {"name": f.name, "source": str(f.cfg.source), "sha256": f.cfg.sha256,
                           "simulation": f.sim}
    return replace(result, claim_id=cid, evidence=ev, witness=_embed(f, result.witness, cid))


def _shape_for(paper: Claim | None, extra=()) -> WitnessShape:
    base = claim_shape(paper) if paper is not None else WitnessShape.of({"claim_id"})
    return WitnessShape(base.required - {"scenario"},
                        base.optional | {SCENARIO_FILE_KEY, "scenario", "claim_id"} | frozenset(extra))


def _expected(family: str, paper: Claim | None, method: Method) -> Verdict:
    """What the paper claims for the family on any file (ledger I-63)."""
    if family == "thm3.invariance.human-only":
        return Verdict.FALSIFIED
    if paper is not None and "study:derivation" in paper.tags:
        return paper.expected  # the printed equations are wrong on every file; the identities hold on every file
    return Verdict.PROVED if method in (Method.CERTIFICATE, Method.SYMBOLIC) else Verdict.NOT_REFUTED


def _claim(f: _File, family: str, check: Callable, *, paper: Claim | None, method: Method | None = None,
           statement: str | None = None, replay: Callable | None = None, validate: Callable | None = None,
           shape: WitnessShape | None = None, expected: Verdict | None = None, tags=(), reading=None,
           source: str | None = None, certify: Callable | None = None) -> Claim:
    """A claim of ``family`` on the file: ``check(ctx)`` returns a result (any claim id); the wrapper
    gives it the file's id, records the file's simulation settings and embeds the file in its witness.
    Its tags: ``tags`` when given (a module's own scenario-file claim), else the paper claim's family,
    group, cost and share tags (a share key made the file's own); ``set:<file>`` always."""
    cid = f.cid(family)
    method = method or (paper.method if paper is not None else Method.SIMULATION)
    gates = f.gates
    exp = gates[family] if family in gates else (expected or _expected(family, paper, method))

    def run(ctx):
        return _finish(f, cid, check(ctx))

    def run_replay(witness):
        inner = {k: v for k, v in witness.items() if k != SCENARIO_FILE_KEY}
        return _finish(f, cid, replay(inner))

    def run_validate(witness):
        doc = witness.get(SCENARIO_FILE_KEY)
        if doc is not None and (not isinstance(doc, dict) or doc.get("sha256") != f.cfg.sha256):
            raise WitnessError(f"witness.{SCENARIO_FILE_KEY}.sha256",
                               f"must be the claim's scenario file's ({f.cfg.sha256})")
        if validate is not None:
            validate({k: v for k, v in witness.items() if k != SCENARIO_FILE_KEY})

    stmt = statement or (f"{f.name}: {paper.statement}" if paper is not None else f"{f.name}: {family}")
    return Claim(id=cid, source=source or (paper.source if paper is not None else "scenario file"),
                 statement=stmt, method=method, check=run, expected=exp,
                 reading=tuple(reading if reading is not None else (paper.reading if paper is not None else ())),
                 gated=family in gates, replay=run_replay if replay is not None else None,
                 tags=_file_tags(f, family, paper, tags), validate=run_validate,
                 context={SCENARIO_FILE_KEY: f.name},  # no paper scenario to pin; the hook checks the file
                 witness_shape=shape or _shape_for(paper),
                 certify=None if certify is None else (
                     lambda w: certify({k: v for k, v in w.items() if k != SCENARIO_FILE_KEY})))


def _file_tags(f: _File, family: str, paper: Claim | None, tags) -> tuple[str, ...]:
    if tags:
        return tuple(dict.fromkeys((*tags, f"set:{f.name}")))
    out = [f"family:{family}"]
    if paper is not None and paper.group:
        out.append(f"group:{paper.group}")
    if paper is not None:
        out += [t for t in paper.tags if t.startswith(("cost:", "study:"))]
        out += [f"share:{paper.tag('share')}/{f.name}"] if paper.tag("share") else []
    return tuple(dict.fromkeys((*out, f"set:{f.name}")))


# -- the builders, one per family (or family prefix) --------------------------------------------


def _b_thm1(f: _File, fam: str, paper):
    from . import closed_loop as cl
    sc, d = f.sc, f.sc.controller
    cid = f.cid(fam)

    def check(ctx):
        if not sc.t_final > d.settling_time:
            return _inconclusive(cid, f"the horizon t_final = {sc.t_final:g} s ends before the settling time "
                                      f"T = {d.settling_time:.4g} s: objective (2) cannot be observed")
        return cl.thm1_autonomy(ctx.budget, d, t_final=sc.t_final, dt=sc.dt, control_every=sc.control_every,
                                scenario=sc, claim_id=cid)

    def validate(w):
        cl.validate_thm1_input(w["input"], t_final_max=sc.t_final, dt_max=sc.dt, design_required=d)

    return _claim(f, fam, check, paper=paper, replay=lambda w: cl.replay_thm1(w, scenario=sc, claim_id=cid),
                  validate=validate, statement=f"{f.name}: Theorem 1 in autonomy mode for the file's design, vessel, "
                                               f"actuator limits and disturbance, at its step, controller period and "
                                               f"horizon (references and initial states drawn as in thm1.autonomy)")


def _b_thm1_continuous(f: _File, fam: str, paper):
    from . import closed_loop as cl
    from . import continuous_claims as cc
    sc, d = f.sc, f.sc.controller
    cid = f.cid(fam)

    def check(ctx):
        if not sc.t_final > d.settling_time:
            return _inconclusive(cid, f"the horizon t_final = {sc.t_final:g} s ends before T = {d.settling_time:.4g} s")
        return cc.thm1_continuous(ctx.budget, d, t_final=sc.t_final, dt=sc.dt, control_every=sc.control_every,
                                  scenario=sc, claim_id=cid)

    def validate(w):
        cl.validate_thm1_input(w["input"], t_final_max=sc.t_final, dt_max=sc.dt, design_required=d)

    return _claim(f, fam, check, paper=paper, validate=validate,
                  replay=lambda w: cc.replay_thm1_continuous(w, scenario=sc, claim_id=cid))


def _fig5_designs(sc) -> dict:
    from usv_verify.model.baselines import BacksteppingDesign, classic_ppc_design
    d = sc.controller
    return {"FTPPC": d, "classic PPC": classic_ppc_design(base=d),
            "no PPC": BacksteppingDesign(filt=d.filt, model=d.model, settling_time=d.settling_time)}


def _b_fig5(f: _File, fam: str, paper):
    from . import closed_loop as cl
    sc = f.sc
    cid = f.cid(fam)
    scs = {sc.name: sc}
    designs = _fig5_designs(sc)
    T = sc.controller.settling_time
    kw = dict(t_final=sc.t_final, dt=sc.dt, control_every=sc.control_every, scenarios=scs, claim_id=cid)
    labels = {"fig5.ftppc": ("FTPPC",), "fig5.ppc": ("classic PPC",), "fig5.no-ppc": ("no PPC",),
              "fig5.ordering": ("FTPPC", "classic PPC", "no PPC")}[fam]

    def check(ctx):
        if not sc.t_final > T:
            return _inconclusive(cid, f"the horizon t_final = {sc.t_final:g} s ends before the FTPPC's T = {T:.4g} s")
        if fam == "fig5.ftppc":
            return cl.fig5_ftppc(ctx, designs["FTPPC"], **kw)
        if fam == "fig5.ppc":
            return cl.fig5_ppc(ctx, designs["classic PPC"], settle_after=T, **kw)
        if fam == "fig5.no-ppc":
            return cl.fig5_no_ppc(ctx, designs["no PPC"], settle_after=T, **kw)
        return cl.fig5_ordering(ctx, designs["FTPPC"], designs["classic PPC"], designs["no PPC"], **kw)

    stmt = (f"{f.name}: {paper.statement} -- on this file in autonomy mode with its FTPPC design, the classic PPC "
            f"(the file's gains, exponential funnel) and the no-PPC backstepping (the file's filter and model)")
    return _claim(f, fam, check, paper=paper, statement=stmt,
                  replay=cl._replay_fig5(cid, scs, family=fam),
                  validate=cl._validate_fig5(cid, labels, scs, t_final_max=sc.t_final, dt_max=sc.dt, family=fam))


def _b_feasibility(f: _File, fam: str, paper):
    from . import feasibility_claims as fc
    from usv_verify.analyses.feasibility.catalogue import CLAIM_IDS
    sc = f.sc
    cid = f.cid(fam)
    stmt = f"{f.name}: {sc.polytope.name}: {CLAIM_IDS[fam]}"
    if fam == "lemma1.near-b2":
        stmt += f" (b2 = {sc.switch.b2:g})"
    return _claim(f, fam, lambda ctx: fc.run_check(fam, sc.polytope, sc.switch.b2, cid), paper=paper,
                  statement=stmt, replay=fc.replay_for(fam, lambda: sc.polytope, lambda: sc.switch.b2, cid),
                  method=Method.CERTIFICATE)


def _b_symbolic(f: _File, fam: str, paper):
    from . import symbolic_claims as sy
    fn = next(s[1] for s in sy._SPECS if s[0] == fam)
    cid = f.cid(fam)
    g = f.sc.controller.gains
    note = ""
    if fam == "sym.v-positive":
        note = (f"; the file's k_eta = {g.k_eta:g}, k_V = {g.k_V:g} (k^2 < pi: "
                f"{g.k_eta ** 2 < math.pi and g.k_V ** 2 < math.pi})")
    stmt = (f"{f.name}: {paper.statement} (an identity of the paper's equations for every parameter value: the "
            f"same derivation as the paper's claim, whatever the file{note})")
    return _claim(f, fam, lambda ctx: sy.run_symbolic(fn, cid), paper=paper, statement=stmt,
                  replay=sy.replay_for(fn, cid))


def _b_same(f: _File, fam: str, paper):
    """A property of a library function that no file parameter enters: the paper's check."""
    stmt = f"{f.name}: {paper.statement} (no parameter of the file enters this property: the paper's check)"
    return _claim(f, fam, paper.check, paper=paper, statement=stmt, replay=paper.replay)


def _fixed_time_envs(sc) -> list:
    from usv_verify.model.performance import FixedTimeEnvelope
    d = sc.controller
    return list(dict.fromkeys(e for e in (d.env_eta, d.env_V) if isinstance(e, FixedTimeEnvelope)))


def _b_envelope(f: _File, fam: str, paper):
    from hypothesis import strategies as st
    from . import envelope as ev
    from .runner import predicate_replay, property_check
    cid = f.cid(fam)
    envs = _fixed_time_envs(f.sc)
    preds = {"def1.psi-bounds": ev._psi_bounds, "def1.c1-at-T": ev._c1_at_T, "def1.rate": ev._rate_fd,
             "eq16.transformed-dynamics": ev._transformed_dynamics}
    pred = preds[fam]

    def check(ctx):
        if not envs:
            return _inconclusive(cid, "both envelopes of the file are exponential; Definition 1 is about the "
                                      "fixed-time envelope of eq. 7")
        if fam == "eq16.transformed-dynamics":
            strat = st.tuples(st.sampled_from(envs), st.floats(0.05, 0.9), st.floats(0.1, 5.0).map(
                lambda w: w), st.floats(0.0, 2 * math.pi), st.floats(0.0, 1.5))
            strat = strat.map(lambda a: (a[0], a[1], a[2] / max(a[0].settling_time, 1e-3), a[3],
                                         a[4] * a[0].settling_time))
        else:
            strat = st.sampled_from(envs)
        return property_check(cid, strat, pred, ctx.budget, domain=f"the file's fixed-time envelope(s) {envs}")

    decode = (lambda w: (ev._env_from(w[0]), *w[1:])) if fam == "eq16.transformed-dynamics" else ev._env_from
    return _claim(f, fam, check, paper=paper, replay=predicate_replay(cid, pred, decode),
                  statement=f"{f.name}: {paper.statement} -- for the file's envelope(s)")


def _b_settling(f: _File, fam: str, paper):
    import sympy as sp
    cid = f.cid(fam)
    envs = _fixed_time_envs(f.sc)

    def check(ctx):
        if not envs:
            return _inconclusive(cid, "the file's envelopes are exponential: no finite settling time")
        rows, ok = [], True
        for e in envs:
            a = sp.Rational(int(e.p), int(e.d))
            T = sp.Rational(e.psi0) ** a / (a * sp.Rational(e.lam))
            exact = float(sp.N(T, 30))
            good = abs(e.settling_time - exact) <= 1e-12 * exact
            ok &= good
            rows.append({"psi0": e.psi0, "lam": e.lam, "p": int(e.p), "d": int(e.d), "T_exact": exact,
                         "T_implementation": e.settling_time, "agrees": good})
        ev = {"envelopes": rows}
        if ok:
            return CheckResult(claim_id=cid, verdict=Verdict.PROVED, evidence=ev, strength=Strength.RIGOROUS,
                               summary="T = psi0^(p/d)/((p/d) lam) (exact, sympy) = " + ", ".join(
                                   f"{r['T_exact']:.6f} s" for r in rows) + "; the implementation agrees to 1e-12")
        return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, evidence=ev, witness={"input": ev},
                           summary=f"the implementation's settling time differs from the exact T: {rows}")

    return _claim(f, fam, check, paper=paper, method=Method.SYMBOLIC, replay=lambda w: check(None),
                  statement=f"{f.name}: the file's fixed-time envelope(s) settle at T = psi0^a/(a lam), a = p/d "
                            f"(exact), and the implementation's settling_time agrees")


def _b_plant(f: _File, fam: str, paper):
    from . import plant_claims as pc
    sc = f.sc
    cid = f.cid(fam)
    vessels = tuple(dict.fromkeys((sc.plant, sc.controller.model)))
    if fam == "plant.C-skew":
        return _claim(f, fam, lambda ctx: pc.c_skew_on(ctx.budget, vessels, cid), paper=paper,
                      replay=pc._replay(cid, pc._c_skew, pc._decode_c),
                      statement=f"{f.name}: C(V) + C(V)^T = 0 and V^T C(V) V = 0 for every V, for the file's vessel "
                                f"and the controller's model")
    return _claim(f, fam, lambda ctx: pc.energy_decay_on(ctx.budget, sc.plant, cid), paper=paper,
                  replay=pc._replay(cid, lambda V: pc._energy_decay(V, sc.plant), pc._vec3),
                  statement=f"{f.name}: with tau = 0, free motion of the file's vessel loses energy at every instant "
                            f"(d/dt (V^T M V / 2) = -V^T D V <= 0)")


def _b_controller(f: _File, fam: str, paper):
    from . import controller_claims as cc
    from .runner import predicate_replay, property_check
    sc = f.sc
    d = sc.controller
    g, filt = d.gains, d.filt
    cid = f.cid(fam)
    h = sc.dt * sc.control_every
    if fam == "v.controller-positive":
        return _claim(f, fam, lambda ctx: property_check(
            cid, cc.v_cases_at(g.k_eta, g.k_V, g.form), cc._v_positive, ctx.budget,
            domain=f"the file's k_eta = {g.k_eta:g}, k_V = {g.k_V:g}, form {g.form.value}; z = k u, u in (-1, 1), "
                   f"psi in [1e-3, 10]"), paper=paper, replay=predicate_replay(cid, cc._v_positive, cc._decode_dict),
            statement=f"{f.name}: v > 0 for |z| < k at both levels with the file's k_eta, k_V")
    if fam == "prop1.kappa-nonneg":
        return _claim(f, fam, lambda ctx: property_check(
            cid, cc.kappa_cases_at(filt.b, filt.b_bar), cc._kappa_exact, ctx.budget,
            domain=f"the file's b = {filt.b:g}, b_bar = {filt.b_bar:g}; kappa0 = 0 or in [0, 100]^3, "
                   f"piecewise-constant omega"), paper=paper,
            replay=predicate_replay(cid, cc._kappa_exact, cc._decode_dict),
            statement=f"{f.name}: kappa_hat(t) >= 0 for any |omega| with the file's b, b_bar (continuous time)")
    if fam == "prop1.kappa-nonneg.euler":
        return _claim(f, fam, lambda ctx: property_check(
            cid, cc.euler_cases_at(h, filt.b, filt.b_bar), cc._kappa_euler, ctx.budget,
            domain=f"the file's controller period h = {h:g} s, b = {filt.b:g}, b_bar = {filt.b_bar:g} "
                   f"(h b_bar = {h * filt.b_bar:.4g}); kappa0 = 0 or in [0, 100]^3, omega in [-1e3, 1e3]^3"),
            paper=paper, replay=predicate_replay(cid, cc._kappa_euler, cc._decode_dict),
            statement=f"{f.name}: the implementation's explicit Euler of eq. 22 at the file's controller period and "
                      f"filter keeps kappa_hat >= 0")
    if fam == "rem7.finite":
        pred = lambda x: cc._finite(x, d)  # noqa: E731
        return _claim(f, fam, lambda ctx: property_check(
            cid, cc.controller_cases_at(d), pred, ctx.budget,
            domain=f"the file's design (k_eta = {g.k_eta:g}, k_V = {g.k_V:g}, form {g.form.value}, its envelopes, "
                   f"filter and model); |z| < k drawn per DOF; t in [0, 2.5 T]; restart widths psi0 the file's or in "
                   f"[1e-3, 10]; |eta_d| <= 10, |alpha_c| <= 5, kappa in [0, 100], Mhat' = M^-1 + perturbation"),
            paper=paper, replay=predicate_replay(cid, pred, cc._decode_dict),
            statement=f"{f.name}: the file's controller outputs are finite for every state inside the barrier")
    if fam == "rem7.guarded-terms-vanish":
        return _claim(f, fam, lambda ctx: property_check(
            cid, cc.small_z_cases_at(d), cc._vanish, ctx.budget,
            domain=f"the file's (k, l) at both levels ({g.k_eta:g}, {g.l_eta:g}), ({g.k_V:g}, {g.l_V:g}), sigma = "
                   f"{g.sigma:g}, form {g.form.value}; psi in [1e-3, 10], psi_dot = 0 or in [-10, -1e-3]; 12 small z"),
            paper=paper, replay=predicate_replay(cid, cc._vanish, cc._decode_dict),
            statement=f"{f.name}: the guarded terms of eq. 31/36 tend to 0 as z -> 0 with the file's gains and form")
    if fam == "rem7.guard-effect":
        def check(ctx):
            if not sc.t_final > d.settling_time:
                return _inconclusive(cid, f"the horizon t_final = {sc.t_final:g} s ends before T = "
                                          f"{d.settling_time:.4g} s: no error after T to compare")
            return cc.guard_effect(ctx.budget, scenario=sc, claim_id=cid)
        return _claim(f, fam, check, paper=paper, replay=lambda w: cc._replay_guard_effect(w, scenario=sc,
                                                                                           claim_id=cid),
                      statement=f"{f.name}: setting the guarded terms to 0 for |z| < sigma does not affect the "
                                f"control effect of the file's design (its own case and random references, at its "
                                f"step, period and horizon; sigma in {{1e-3, 1e-2, 5e-2, 1e-1}})")
    return _b_not_parameterized(f, fam, paper)  # a controller family added later


def _b_not_parameterized(f: _File, fam: str, paper):
    cid = f.cid(fam)
    reason = f"{fam} runs on the paper's design and scenarios only (not parameterized by a scenario file yet)"
    return _claim(f, fam, lambda ctx: _inconclusive(cid, reason), paper=paper,
                  statement=f"{f.name}: {paper.statement} [not run on this file: {reason}]")


def _b_invariance(f: _File, fam: str, paper):
    from . import invariance_claims as ic
    sc = f.sc
    cid = f.cid(fam)
    key = fam.removeprefix("thm3.invariance.")
    if key in ic.ROBUSTNESS:
        c = ic.scenario_robustness_claim(sc, key, horizon=sc.t_final)
        return _claim(f, fam, c.check, paper=paper, statement=c.statement, replay=c.replay, validate=c.validate,
                      shape=_shape_for(paper), tags=c.tags, certify=c.certify)
    selected = _selected_readings(f.cfg)
    var = ic.FAMILIES[fam][0]
    c, = ic.scenario_claims(sc, [fam], None, horizon=sc.t_final, own_sim=True)
    check = c.check
    if var.name not in selected:
        def check(ctx, _r=var.name):  # noqa: F811  (a reading [variants] leaves out is reported, not run)
            return _inconclusive(cid, f"the reading {_r!r} is not selected by the file's [variants] "
                                      f"(selected: {', '.join(selected)})")
    return _claim(f, fam, check, paper=paper, statement=c.statement, replay=c.replay, validate=c.validate,
                  shape=_shape_for(paper), tags=c.tags, certify=c.certify)


def _selected_readings(cfg) -> list[str]:
    """The invariance readings a file's ``[variants]`` selects: the consistent reading when it lists the
    ``restart`` clock and the ``consistent`` blend, ``global-clock`` with the ``global`` clock,
    ``printed-eq46`` with that blend; the human-only baseline always (ledger I-64)."""
    v = cfg.variants
    clocks = {c.value for c in v.clock}
    blends = {b.value for b in v.blend}
    out = []
    if "restart" in clocks and "consistent" in blends:
        out.append("consistent")
    if "global" in clocks:
        out.append("global-clock")
    if "printed-eq46" in blends:
        out.append("printed-eq46")
    return out + ["human-only"]


def _b_switch(f: _File, fam: str, paper):
    from . import switch_claims as sw
    sc = f.sc
    cid = f.cid(fam)
    scs = {sc.name: sc}
    if fam in ("thm3.transparency", "eq48.latch"):
        which = "transparency" if fam == "thm3.transparency" else "latch"
        return _claim(f, fam, lambda ctx: sw.switch_properties(ctx.budget, sc.switch, which, cid), paper=paper,
                      replay=sw.switch_replay(cid, which, sc.switch),
                      statement=f"{f.name}: {paper.statement} (at the file's b1 = {sc.switch.b1:g}, "
                                f"b2 = {sc.switch.b2:g})")
    if fam == "thm3.transparency.closed-loop":
        return _claim(f, fam, lambda ctx: sw.transparency_closed_loop(ctx.budget, scs, own_sim=True, claim_id=cid),
                      paper=paper, replay=lambda w: sw.transparency_closed_loop(None, scs, own_sim=True, claim_id=cid),
                      statement=f"{f.name}: along the file's scenario in shared mode, every sample with k = 1 has "
                                f"u_s = u_h bitwise")
    return _claim(f, fam, lambda ctx: sw.switching(ctx.budget, scs, own_sim=True, claim_id=cid), paper=paper,
                  replay=lambda w: sw.replay_switching(w, scs), validate=sw._validate_switching(scs),
                  statement=f"{f.name}: {paper.statement} (the file's step and controller period halved twice, over "
                            f"its horizon)")


def _b_margins(f: _File, fam: str, paper):
    from . import margin_claims as mc
    sc = f.sc
    d = sc.controller
    cid = f.cid(fam)
    fn = {"margins.settled-stable": mc.check_settled_stable, "margins.settled": mc.check_settled_targets,
          "margins.frozen-time": mc.check_frozen_time, "margins.sampled": mc.check_sampled,
          "margins.crosscheck": mc.check_crosscheck}[fam]
    needs_line = fam != "margins.frozen-time"
    ref = sc.reference

    def check(ctx):
        if needs_line and (ref.batch != 1 or bool((ref.A != 0.0).any()) or float(ref.c1[0, 2]) != 0.0):
            return _inconclusive(cid, "the margins linearize about a settled straight line at constant heading; "
                                      "the file's reference is not one (A != 0 or a turning heading)")
        try:
            return fn(ctx, design=d, scenario=sc)
        except InvalidParameter as err:
            return _inconclusive(cid, f"no operating point to linearize about: {err}")

    replays = {"margins.settled": mc._replay_gain, "margins.frozen-time": mc._replay_frozen,
               "margins.settled-stable": mc._replay_settled_stable, "margins.sampled": mc._replay_sampled,
               "margins.crosscheck": mc._replay_crosscheck}
    rp = replays.get(fam)
    return _claim(f, fam, check, paper=paper,
                  replay=None if rp is None else (lambda w: rp(w, scenario=sc)),
                  statement=_margin_statement(f, fam, paper))


def _margin_statement(f: _File, fam: str, paper) -> str:
    text = paper.statement.replace("paper-fig3-pa1", f.name)
    h = f.sc.dt * f.sc.control_every
    ms = ", ".join(f"{x * 1e3:g}" for x in (h, 2 * h, 4 * h))
    text = text.replace("h = 2.5, 5 and 10 ms", f"h = {ms} ms (the file's controller period, twice, four times)")
    return f"{f.name}: " + text.replace("(h = 2.5 ms)", f"(h = {h * 1e3:g} ms)")


#: builders by family, then by a tag of the paper family's claims (the first that matches)
_BUILDERS: dict[str, Callable] = {
    "thm1.autonomy": _b_thm1, "thm1.autonomy.continuous": _b_thm1_continuous,
    "sec4.settling-time": _b_settling,
    "def2.etf": _b_same, "rem2.funnel-roundtrip": _b_same, "plant.J-orthogonal": _b_same,
    "thm3.transparency": _b_switch, "eq48.latch": _b_switch, "thm3.transparency.closed-loop": _b_switch,
    "thm3.switching": _b_switch,
}
_TAG_BUILDERS: tuple[tuple[str, Callable], ...] = (
    ("group:fig5-6", _b_fig5), ("group:sets", _b_feasibility), ("study:derivation", _b_symbolic),
    ("group:definitions", _b_envelope), ("group:plant", _b_plant), ("group:controller", _b_controller),
    ("study:invariance", _b_invariance), ("group:margins", _b_margins),
)


def builder_for(family: str) -> Callable | None:
    """The builder of a paper family (by name, else by its claims' tags), or None when the family has none
    (a test asserts there is none)."""
    if family in _BUILDERS:
        return _BUILDERS[family]
    paper = _paper_analogue(family)
    tags = () if paper is None else paper.tags
    return next((b for tag, b in _TAG_BUILDERS if tag in tags), None)


def _paper_analogue(family: str) -> Claim | None:
    return next((c for c in REGISTRY.values() if c.family == family), None)


def config_claims(cfg) -> list[Claim]:
    """The claims of one scenario file: every paper family, then requirement and hand-over claims."""
    f = _File(cfg)
    foreign = [_adopt(f, c) for c in
               _optional("usv_verify.claims.handover_claims", "handover_claims", cfg.scenario)
               + _optional("usv_verify.claims.requirement_claims", "requirement_claims", cfg)]
    provided = {c.family for c in foreign}
    out = []
    for fam in paper_families():
        if fam in provided:  # the module that owns the family builds its scenario-file claims
            continue
        paper = _paper_analogue(fam)
        build = builder_for(fam)
        if build is None:  # a family added to the registry without a user counterpart: reported, not dropped
            out.append(_claim(f, fam, lambda ctx, _c=f.cid(fam), _f=fam: _inconclusive(
                _c, f"no scenario-file counterpart of {_f} is implemented"), paper=paper))
            continue
        out.append(build(f, fam, paper))
    return out + foreign


def provided_families(cfg) -> set[str]:
    """The families whose scenario-file claims come from their own modules (hand-over, requirements)."""
    return {c.family for c in
            _optional("usv_verify.claims.handover_claims", "handover_claims", cfg.scenario)
            + _optional("usv_verify.claims.requirement_claims", "requirement_claims", cfg)}


def _adopt(f: _File, c: Claim) -> Claim:
    """A scenario-file claim built by another module, with the file recorded in its evidence and embedded
    in its witness (so ``replay`` works without the file); its own check, replay and hooks otherwise."""
    restore = {"scenario": f.name}

    def run(ctx):
        return _finish(f, c.id, c.check(ctx))

    def run_replay(witness):
        inner = {k: v for k, v in witness.items() if k != SCENARIO_FILE_KEY}
        if "scenario" not in inner and c.witness_shape is not None and "scenario" in getattr(
                c.witness_shape, "required", ()):
            inner.update(restore)
        return _finish(f, c.id, c.replay(inner))

    def run_validate(witness):
        doc = witness.get(SCENARIO_FILE_KEY)
        if doc is not None and (not isinstance(doc, dict) or doc.get("sha256") != f.cfg.sha256):
            raise WitnessError(f"witness.{SCENARIO_FILE_KEY}.sha256",
                               f"must be the claim's scenario file's ({f.cfg.sha256})")
        if c.validate is not None:
            inner = {k: v for k, v in witness.items() if k != SCENARIO_FILE_KEY}
            if "scenario" not in inner and "scenario" in getattr(c.witness_shape, "required", ()):
                inner.update(restore)
            c.validate(inner)

    shape = c.witness_shape if c.witness_shape is not None else claim_shape(c)
    return replace(c, check=run, replay=None if c.replay is None else run_replay, validate=run_validate,
                   context={SCENARIO_FILE_KEY: f.name},
                   witness_shape=WitnessShape(shape.required - {"scenario"},
                                              shape.optional | {SCENARIO_FILE_KEY, "scenario", "claim_id"}))


def _optional(module: str, func: str, arg) -> list[Claim]:
    """``module.func(arg)`` when that module exists (other parts of the suite add it); [] otherwise."""
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name == module:
            return []
        raise
    fn = getattr(mod, func, None)
    return [] if fn is None else list(fn(arg))


# -- replay of a scenario file's witness -----------------------------------------------------------


def claim_for_witness(doc: dict, configs=()) -> Claim:
    """The scenario-file claim a witness file belongs to: from ``configs`` (``--config``), else from the
    scenario file the witness carries (its text, checked against its sha256). Raises
    :class:`WitnessError` naming the field when neither gives the claim."""
    from usv_verify.scenarios.config import load_scenario
    cid = doc.get("claim_id") if isinstance(doc, dict) else None
    w = doc.get("witness") if isinstance(doc, dict) else None
    if not isinstance(cid, str):
        raise WitnessError("claim_id", "must be a string")
    cfgs = list(configs)
    if not cfgs:
        emb = w.get(SCENARIO_FILE_KEY) if isinstance(w, dict) else None
        if not isinstance(emb, dict) or not isinstance(emb.get("text"), str):
            raise WitnessError("claim_id", f"must be a registered claim id, or the witness must carry its scenario "
                                           f"file ({SCENARIO_FILE_KEY}) or be replayed with --config FILE; got {cid!r}")
        text = emb["text"]
        if hashlib.sha256(text.encode("utf-8", errors="surrogatepass")).hexdigest() != emb.get("sha256"):
            raise WitnessError(f"witness.{SCENARIO_FILE_KEY}.text", "does not match its sha256 (edited?)")
        cfgs = [load_scenario(text, source=str(emb.get("source", "<witness>")))]
    for c in user_claims(cfgs):
        if c.id == cid:
            return c
    try:
        raise UnknownName("claim", cid, [c.id for c in user_claims(cfgs)])
    except UnknownName as err:
        raise WitnessError("claim_id", str(err)) from None
