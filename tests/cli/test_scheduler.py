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
    assert _claims(capsys) == _claims(capsys, "--scheduler", "processes:2")


def test_unknown_scheduler_is_a_usage_error(capsys):
    rc = main(["claims", "--only", "def1.rate", "--scheduler", "carrier-pigeon"])
    err = capsys.readouterr().err
    assert rc == 2 and "scheduler" in err and "tcp://HOST:PORT" in err and len(err.strip().splitlines()) == 1
