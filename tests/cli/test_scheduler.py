"""`--scheduler`: where the campaigns' simulations run must not change any verdict or number."""

import json

import pytest

from usv_verify.cli import main

IDS = "thm3.invariance.human-only/P_a2,thm3.invariance/P_a2"


def _claims(capsys, *extra):
    rc = main(["claims", "--only", IDS, "--profile", "quick", "--json", *extra])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    return [(c["id"], c["verdict"], c["summary"], c["evidence"].get("smallest_margin")) for c in doc["claims"]]


@pytest.mark.slow
def test_campaigns_on_two_processes_give_the_in_process_results(capsys):
    # default: the claims on the pool (one per worker); serial: both in this process; processes:2: the
    # claims here, each campaign's parts on two processes
    default = _claims(capsys)
    assert default == _claims(capsys, "--scheduler", "serial") == _claims(capsys, "--scheduler", "processes:2")


def _route(monkeypatch, claims, executor):
    """Which runner :func:`run_claims_here` picks: 'pool' or 'here' (both replaced by recorders)."""
    import types

    import usv_verify.claims.parallel as par
    import usv_verify.claims.registry as reg
    from usv_verify.cli.common import run_claims_here
    picked = []
    monkeypatch.setattr(par, "run_claims_parallel", lambda ids, ctx, progress=None: ([], picked.append("pool")))
    monkeypatch.setattr(reg, "run_claims", lambda cl, ctx, progress=None: picked.append("here") or [])
    monkeypatch.setattr("usv_verify.sim.executor.default_workers", lambda: 2)
    run_claims_here(claims, types.SimpleNamespace(progress=None), types.SimpleNamespace(executor=executor))
    return picked


def test_claims_run_on_both_cores_unless_a_scheduler_is_given(monkeypatch):
    from dataclasses import replace

    from usv_verify.claims import REGISTRY
    two = [REGISTRY["def1.rate"], REGISTRY["thm1.autonomy"]]
    assert _route(monkeypatch, two, None) == ["pool"]
    assert _route(monkeypatch, two, object()) == ["here"]  # --scheduler: the campaigns' parts go there
    assert _route(monkeypatch, two[:1], None) == ["here"]  # one claim: no pool to start
    closure = replace(two[0], check=lambda ctx: None)  # a scenario file's claim: same id, not the registered one
    assert _route(monkeypatch, [closure, two[1]], None) == ["here"]


def test_unknown_scheduler_is_a_usage_error(capsys):
    rc = main(["claims", "--only", "def1.rate", "--scheduler", "carrier-pigeon"])
    err = capsys.readouterr().err
    assert rc == 2 and "scheduler" in err and "tcp://HOST:PORT" in err and len(err.strip().splitlines()) == 1
