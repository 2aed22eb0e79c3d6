"""Numbers and labels of the report: lengths in mm or m, numbers with units, evidence fields in words.

Pure functions of values as they stand in a results document (non-finite numbers as the strings
``"nan"``, ``"inf"``, ``"-inf"``: the document's one encoding, ``usv_verify._json.jsonable``).
"""

from __future__ import annotations

import math

__all__ = ["num", "fmt_length", "fmt_number", "EVIDENCE_LABELS", "evidence_label", "fmt_value", "evidence_rows"]


def num(x) -> float:
    """A float from a document's value (``"inf"``/``"nan"`` strings as the document encodes them; NaN for
    anything else that is not a number)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def fmt_length(x: float) -> str:
    """A length in metres, in mm below 0.1 m: ``0.00315`` -> ``3.15 mm``, ``-2.51`` -> ``-2.51 m``."""
    x = num(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x * 1e3:.3g} mm" if abs(x) < 0.1 else f"{x:.3g} m"


def fmt_number(x, unit: str = "") -> str:
    """A number with its unit, 4 significant digits; lengths in m through :func:`fmt_length`."""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}" + (f" {unit}" if unit else "")
    v = num(x)
    if unit == "m" and math.isfinite(v):
        return fmt_length(v)
    text = {math.inf: "infinite", -math.inf: "minus infinite"}.get(v, "not a number" if v != v else f"{v:.4g}")
    return text + (f" {unit}" if unit and math.isfinite(v) else "")


#: evidence fields shown under a readable label (label, unit of the stored value); other fields get their
#: name in words (:func:`evidence_label`); the raw JSON stays available, collapsed, under each claim
EVIDENCE_LABELS: dict[str, tuple[str, str]] = {
    "n_cases": ("distinct cases", ""), "n_calls": ("test calls", ""), "domain": ("domain searched", ""),
    "distribution": ("sampling distribution", ""), "profile": ("profile", ""),
    "violation_probability_upper_95": ("p(violation), 95 % upper bound", ""),
    "n_trajectories": ("adversarial trajectories", ""), "budget": ("trajectory budget", ""),
    "n_simulations": ("simulations", ""), "scenario": ("scenario", ""), "variant": ("reading", ""),
    "found_by": ("found by", ""), "smallest_margin": ("closest approach to the boundary", "m"),
    "robustness": ("robustness (signed margin)", "m"), "halved_step_margin": ("closest approach at dt/2", "m"),
    "halved_step_status": ("status at dt/2", ""), "inter_step_slack": ("inter-step slack dt max|V|", "m"),
    "first_violation_at": ("trajectories to the first counterexample", ""), "seconds": ("wall time", "s"),
    "period_ladder": ("controller-period ladder", ""), "counterexample_ladders": ("ladders of each counterexample", ""),
    "families": ("adversary families", ""), "search": ("search", ""), "horizon": ("horizon searched", "s"),
    "first": ("first counterexample", ""), "deepest": ("deepest run", ""),
    "deepest_defined": ("deepest exit with the loop defined", ""), "deepest_margin": ("deepest margin", "m"),
    "design": ("initial design (independent draws)", ""),
    "trajectories_per_second": ("campaign throughput", "trajectories/s"), "ladder": ("robustness ladder", ""),
    "stops_holding_at": ("stops holding at", ""), "parameter": ("parameter varied", ""),
    "per_scenario": ("per scenario", ""), "failing_scenarios": ("failing scenarios", ""),
    "settling_time_T": ("settling time T", "s"), "psi_T": ("envelope at T", "m"),
    "guaranteed_bound_after_T": ("barrier's guarantee after T", "m"), "max_err_after_T_passing": (
        "largest error after T (passing runs)", "m"), "peak_tau_passing_max": ("peak force (passing runs)", "N"),
    "t_final": ("horizon", "s"), "dt": ("plant step", "s"), "n_scenarios": ("scenarios simulated", ""),
    "n_failed": ("scenarios failing", ""), "status_counts": ("run statuses", ""), "breaches": ("breaches", ""),
    "witness_at_half_dt": ("witness at dt/2", ""), "polytope": ("set", ""), "m": ("constraints m", ""),
    "n": ("dimension n", ""), "solver": ("solver", ""), "n_lps": ("linear programs solved", ""),
    "point": ("interior point", ""), "inscribed_radius_lp": ("inscribed ball radius", "m"),
    "exact_verification": ("exact re-verification", ""), "solver_warnings": ("solver warnings", ""),
    "box_lower": ("box, lower corner", ""), "box_upper": ("box, upper corner", ""),
    "unbounded_coordinate": ("unbounded direction", ""), "lp_status": ("LP status", ""),
    "max_active": ("most active constraints", ""), "max_violated": ("most violated constraints", ""),
    "b2": ("switch threshold b2", "m"), "critical_b2": ("critical b2", "m"), "n_groups": ("groups N_c", ""),
    "min_damping": ("least damping", ""), "w_min_damping": ("at frequency", "rad/s"),
    "spectral_abscissa": ("spectral abscissa", "1/s"), "critical_period_ms": ("critical controller period", "ms"),
    "closed_loop_poles": ("closed-loop poles", ""), "witness_eigenvalue": ("unstable eigenvalue", ""),
    "targets": ("targets", ""), "strength_note": ("strength", ""), "note": ("note", ""),
    "skipped_by_profile": ("not run in profile", ""), "runs": ("runs", ""), "T_exact": ("T exactly", "s"),
    "T_decimal": ("T", "s"), "printed": ("printed value", ""), "downgraded_from": ("downgraded from", ""),
}


def evidence_label(key: str) -> str:
    """The readable label of an evidence field (:data:`EVIDENCE_LABELS`, else the field name in words)."""
    hit = EVIDENCE_LABELS.get(key)
    return hit[0] if hit else key.replace("_", " ")


def _unit_of(key: str) -> str:
    hit = EVIDENCE_LABELS.get(key)
    if hit:
        return hit[1]
    for suffix, unit in (("_ms", "ms"), ("_deg", "deg"), ("_db", "dB"), ("_s", "s"), ("_m", "m")):
        if key.lower().endswith(suffix):
            return unit
    return ""


def fmt_value(key: str, v, depth: int = 0) -> str:
    """An evidence value in words and numbers with units; lists and records summarized (the raw JSON below
    each claim has them in full)."""
    unit = _unit_of(key)
    if v is None:
        return "none"
    if isinstance(v, (bool, int, float)):
        return fmt_number(v, unit)
    if isinstance(v, str):
        return fmt_number(v, unit) if v in ("inf", "-inf", "nan") else v
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            if len(v) <= 8:
                return "[" + ", ".join(fmt_number(x) for x in v) + "]" + (f" {unit}" if unit else "")
            return f"{len(v)} values from {fmt_number(min(v), unit)} to {fmt_number(max(v), unit)}"
        if len(v) <= 6 and all(isinstance(x, str) for x in v):
            return ", ".join(v)
        return f"{len(v)} entries (in the raw JSON)"
    if isinstance(v, dict):
        if depth == 0 and len(v) <= 10:
            return "; ".join(f"{evidence_label(k)}: {fmt_value(k, x, 1)}" for k, x in v.items())
        return f"{len(v)} fields (in the raw JSON)"
    return str(v)


def evidence_rows(evidence: dict) -> list[tuple[str, str]]:
    """(label, formatted value) for the evidence table of one claim (no raw field names, no cut-off text)."""
    return [(evidence_label(k), fmt_value(k, v)) for k, v in evidence.items()
            if k not in ("margins_sample", "traceback")]
