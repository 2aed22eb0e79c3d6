"""The command line as a user meets it: exit codes, one-line errors, the JSON keys."""

import json

import pytest

from usv_verify.cli import main

JSON_KEYS = {
    "scenario", "mode", "status", "t_final", "settling_time", "max_abs_error_after_settling",
    "funnel_violations", "min_constraint_margin", "handovers", "peak_tau",
}


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_scenarios_lists_the_four_paper_cases(capsys):
    rc, out, _ = run(capsys, "scenarios")
    assert rc == 0
    names = [line.split()[0] for line in out.strip().splitlines()]
    assert names == ["paper-fig3-pa1", "paper-fig3-pa2", "paper-fig4-pa3", "paper-fig4-pa4"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        pytest.param(["simulate", "--scenario", "nope", "--mode", "auto"], "'nope'", id="unknown-scenario"),
        pytest.param(["simulate", "--scenario", "paper-fig3-pa1", "--mode", "fly"], "'fly'", id="unknown-mode"),
        pytest.param(["simulate", "--scenario", "paper-fig3-pa1"], "--mode", id="missing-mode"),
        pytest.param(["simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", "--t-final", "-1"],
                     "--t-final", id="negative-horizon"),
        pytest.param(["simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", "--clock", "x"],
                     "restart, global", id="unknown-clock"),
        pytest.param(["simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", "--dt", "1e-9"],
                     "t_final", id="too-many-steps"),
        pytest.param(["frobnicate"], "frobnicate", id="unknown-command"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usv-verify: error:")
    assert needle in lines[0]
    assert "Traceback" not in err


def test_unknown_scenario_lists_the_valid_ones(capsys):
    _, _, err = run(capsys, "simulate", "--scenario", "nope", "--mode", "auto")
    assert "paper-fig3-pa1" in err and "paper-fig4-pa4" in err


def test_simulate_json_has_the_documented_keys(capsys):
    rc, out, _ = run(capsys, "simulate", "--scenario", "paper-fig3-pa1", "--mode", "human",
                     "--t-final", "2", "--json")
    assert rc == 0
    doc = json.loads(out)
    assert JSON_KEYS <= doc.keys()
    assert doc["scenario"] == "paper-fig3-pa1" and doc["mode"] == "human" and doc["status"] == "ok"
    assert len(doc["peak_tau"]) == 3


def test_simulate_out_writes_series(capsys, tmp_path):
    rc, _, err = run(capsys, "simulate", "--scenario", "paper-fig3-pa1", "--mode", "shared",
                     "--t-final", "1", "--out", str(tmp_path / "missing" / "run.json"))
    assert rc == 2 and "does not exist" in err  # refused before simulating
    out_file = tmp_path / "run.json"
    rc, _, _ = run(capsys, "simulate", "--scenario", "paper-fig3-pa1", "--mode", "shared",
                   "--t-final", "1", "--out", str(out_file), "--record-every", "10")
    assert rc == 0
    doc = json.loads(out_file.read_text())
    assert doc["summary"]["mode"] == "shared"
    assert len(doc["series"]["t"]) == len(doc["series"]["eta"]) == 41
    assert not list(out_file.parent.glob(".run.json.*"))  # no temporary file left behind


def test_global_clock_failure_is_a_status_not_a_crash(capsys):
    rc, out, _ = run(capsys, "simulate", "--scenario", "paper-fig3-pa2", "--mode", "shared",
                     "--clock", "global", "--t-final", "8", "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["status"] == "precondition_failed" and "k_eta" in doc["message"]


def test_the_report_states_its_campaign_throughput():
    from types import SimpleNamespace as NS

    from usv_verify.cli.report import campaign_throughput

    def run(ev):
        return NS(result=NS(evidence=ev))
    runs = [run({"n_trajectories": 1000, "seconds": 4.0, "trajectories_per_second": 250.0}),
            run({"n_trajectories": 500, "seconds": 1.0, "trajectories_per_second": 500.0}),
            run({"n_trajectories": 7}), run(None)]  # not campaigns
    line = campaign_throughput(runs)
    assert line == "campaigns: 1,500 trajectories in 5.0 s of campaign time over 2 claims (300 trajectories/s per process)"
    assert campaign_throughput(runs[2:]) is None
