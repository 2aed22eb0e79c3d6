"""``usv-verify replay`` and ``usv-verify certify``: re-run a witness file written by the claims."""

from __future__ import annotations

import json
from pathlib import Path

from usv_verify.cli.common import UsageError, add_config, add_plugin, load_plugins

HELP = "replay a witness file written by `claims --witness-dir` (exit 0 when it reproduces)"
CERTIFY_HELP = ("re-run an invariance witness under validated numerics (arb balls): a rigorous interval for its "
                "smallest margin to P_a over continuous time")


def add_parser(sub) -> None:
    rp = sub.add_parser("replay", help=HELP)
    rp.add_argument("file", type=Path, metavar="FILE")
    add_config(rp, "the scenario file a user-scenario witness came from (repeatable; default: the file the "
                   "witness carries)")
    add_plugin(rp)


def add_certify_parser(sub) -> None:
    ce = sub.add_parser("certify", help=CERTIFY_HELP)
    ce.add_argument("file", type=Path, metavar="FILE")
    ce.add_argument("--json", action="store_true", help="print the certificate as one JSON object")
    add_config(ce, "the scenario file a user-scenario witness came from (repeatable; default: the file the "
                   "witness carries)")
    add_plugin(ce)


def read_witness(path: Path):
    """The JSON content of a witness file (exit 2 naming the file when it cannot be read or parsed): the
    bounded reader :func:`usv_verify._validate.read_json` (regular files only, 1 MB, nesting bounded;
    docs/limits.md), light enough to refuse a bad file before the claims are imported."""
    from usv_verify._validate import read_json
    return read_json(path, "witness file")


def witness_claim(doc, config_paths=()):
    """``(claim, witness)`` of a witness file's content: a registered claim's, or a scenario file's claim
    (from ``--config`` files, else the scenario file the witness carries), validated."""
    from usv_verify.claims import REGISTRY
    from usv_verify.claims.witness import validate_witness
    cid = doc.get("claim_id") if isinstance(doc, dict) else None
    if not isinstance(cid, str) or cid in REGISTRY:
        return validate_witness(doc)
    from usv_verify.cli.common import load_configs
    from usv_verify.claims.user_claims import claim_for_witness
    return validate_witness(doc, claim=claim_for_witness(doc, load_configs(list(config_paths))))


def run(args) -> int:
    """Validate the witness (exit 2 naming the field and the rule), then replay it: exit 0 when it
    reproduces the falsification, 1 when a well-formed witness does not reproduce."""
    doc = read_witness(args.file)
    load_plugins(args)  # a plugin claim's witness needs its plugin
    c, witness = witness_claim(doc, getattr(args, "config", ()) or ())
    if c.replay is None:
        raise UsageError(f"claim {c.id!r} has no replay (its witness is the evidence itself)")
    import warnings
    try:
        with warnings.catch_warnings():  # a numerical warning of a hostile witness is not a second line
            warnings.simplefilter("ignore")
            result = c.replay(witness)
    except (LookupError, TypeError, ValueError, ArithmeticError, AttributeError) as err:
        raise UsageError(f"witness for {c.id!r} is malformed: {type(err).__name__}: {err}") from None
    from usv_verify.claims.registry import default_strength
    strength = result.strength or default_strength(c.method, result.verdict)
    print(f"{c.id}: {result.verdict.value} [{strength.value}]: {result.summary}")
    return 0 if result.verdict.value == "falsified" else 1


def run_certify(args) -> int:
    """Validate the witness (exit 2), then certify its trajectory: exit 0 when the enclosure decides
    the question (an exit, or no exit, or a certain barrier stop), 1 when it cannot."""
    from usv_verify.claims.user_claims import SCENARIO_FILE_KEY
    doc = read_witness(args.file)
    load_plugins(args)
    c, witness = witness_claim(doc, getattr(args, "config", ()) or ())
    if c.certify is None:
        raise UsageError(f"claim {c.id!r}: certify re-runs invariance witnesses (thm3.invariance*) only")
    cert = c.certify({k: v for k, v in witness.items() if k != SCENARIO_FILE_KEY})
    if args.json:
        print(json.dumps({"claim_id": c.id, **cert}, allow_nan=False, default=str))
    else:
        print(f"{c.id}: certified: {str(cert['certified']).lower()} ({cert['status']}); smallest margin to P_a over "
              f"continuous time in [{cert['min_margin_lower']:.9g}, {cert['min_margin_upper']:.9g}] m; "
              f"enclosure width <= {cert['enclosure_width_max']:.3g} m; {cert['seconds']:.1f} s")
    return 0 if cert["certified"] else 1
