"""Every witness the quick-profile claims write replays (exit 0), and every printed replay command runs.

One session fixture runs ``usv-verify claims --profile quick --witness-dir DIR`` on the paper's
scenarios and on a scenario file (a copy of paper-fig3-pa1 under another name, its set narrowed
and its step changed, so its claims differ from the paper's); every witness file is then replayed
with ``usv-verify replay FILE`` (the scenario-file ones after the file is deleted: the witness
carries it), and the replay commands of :func:`usv_verify.claims.session.replay_command` are run
as printed (each ``&&`` part through the CLI, in a fresh folder).
"""

from __future__ import annotations

import json
import os
import shlex
from pathlib import Path

import pytest

from usv_verify.cli import main
from usv_verify.scenarios.shipped import scenario_text

pytestmark = pytest.mark.slow


def _user_text(name: str = "my-design") -> str:
    text = scenario_text("paper-fig3-pa1").replace('name = "paper-fig3-pa1"', f'name = "{name}"')
    text = text.replace("upper = [-1.0, 0.5, 1.57]", "upper = [-1.05, 0.5, 1.57]")
    text = text.replace("t_final = 30.0   # s", "t_final = 12.0   # s")  # beyond T = 9.18 s, and cheaper
    return text.replace("dt = 0.0025      # s", "dt = 0.00125     # s\n").replace(
        "control_every = 1", "control_every = 2")


@pytest.fixture(scope="session")
def written(tmp_path_factory, paper_report):
    """The paper's witnesses as the session's quick report wrote them (``paper_report``: built once per
    session; ``claims --witness-dir`` writes the same files through the same functions, and writes the
    user scenario's here)."""
    root = tmp_path_factory.mktemp("witnesses")
    paper_dir, user_dir = paper_report.json_path.parent / "witnesses", root / "user"
    assert set(paper_report.witnesses.values()) == set(paper_dir.glob("*.json"))
    cfg = root / "my-design.toml"
    cfg.write_text(_user_text())
    assert main(["claims", "--profile", "quick", "--config", str(cfg), "--witness-dir", str(user_dir)]) == 0
    cfg.unlink()  # the user witnesses must replay without the file
    return paper_dir, user_dir


def _files(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.json"))


def test_paper_witnesses_written(written):
    paper_dir, user_dir = written
    assert len(_files(paper_dir)) >= 20, [p.name for p in _files(paper_dir)]
    assert len(_files(user_dir)) >= 10, [p.name for p in _files(user_dir)]


def test_every_witness_replays(written, capsys):
    failures = []
    for folder in written:
        for path in _files(folder):
            code = main(["replay", str(path)])
            out = capsys.readouterr()
            if code != 0:
                failures.append((path.name, code, (out.out + out.err).strip()[:300]))
    assert not failures, failures


def test_user_witness_carries_its_scenario_file(written):
    _, user_dir = written
    for path in _files(user_dir):
        doc = json.loads(path.read_text())
        assert doc["claim_id"].endswith("/my-design"), doc["claim_id"]
        emb = doc["witness"]["scenario_file"]
        assert emb["name"] == "my-design" and "control_every = 2" in emb["text"]


def test_edited_embedded_file_is_refused(written, tmp_path, capsys):
    _, user_dir = written
    path = _files(user_dir)[0]
    doc = json.loads(path.read_text())
    doc["witness"]["scenario_file"]["text"] += "\n# edited\n"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["replay", str(bad)]) == 2
    assert "sha256" in capsys.readouterr().err


def test_replay_with_config_instead_of_the_embedded_file(written, tmp_path, capsys):
    _, user_dir = written
    path = next(p for p in _files(user_dir) if p.name.startswith("thm3.invariance.human-only_"))  # always found
    doc = json.loads(path.read_text())
    del doc["witness"]["scenario_file"]
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(doc))
    assert main(["replay", str(bare)]) == 2  # neither the file nor --config: refused, naming the way out
    assert "--config" in capsys.readouterr().err
    cfg = tmp_path / "my-design.toml"
    cfg.write_text(_user_text())
    assert main(["replay", str(bare), "--config", str(cfg)]) == 0


def _run_printed(command: str, cwd: Path) -> list[int]:
    """Run a printed ``usv-verify ... && usv-verify ...`` command through the CLI, in ``cwd``."""
    codes = []
    old = os.getcwd()
    os.chdir(cwd)
    try:
        for part in command.split("&&"):
            argv = shlex.split(part)
            assert argv[0] == "usv-verify", command
            codes.append(main(argv[1:]))
            if codes[-1] != 0:
                break
    finally:
        os.chdir(old)
    return codes


def test_every_printed_replay_command_runs(written, tmp_path):
    from usv_verify.claims import REGISTRY
    from usv_verify.claims.session import replay_command
    failures = []
    for folder in written:
        for path in _files(folder):
            cid = json.loads(path.read_text())["claim_id"]
            commands = [replay_command(cid, path)]
            if cid in REGISTRY:  # the regenerate-then-replay form needs no file for the paper's claims; it
                # names the profile of the run that printed it (here quick), as the gate's and the report's do
                commands.append(replay_command(cid, profile="quick"))
            for cmd in commands:
                work = tmp_path / path.stem
                work.mkdir(exist_ok=True)
                codes = _run_printed(cmd, work)
                if codes[-1] != 0:
                    failures.append((cmd, codes))
    assert not failures, failures


# -- the replays decide from the witness (planted witnesses) ---------------------------------------


def test_sampled_margin_replay_follows_the_witness_period():
    from usv_verify.claims import REGISTRY
    c = REGISTRY["margins.sampled"]
    unstable = c.replay({"claim_id": c.id, "input": {"h": 0.02, "design": "FTPPC"}})  # above h_crit = 17.7 ms
    stable = c.replay({"claim_id": c.id, "input": {"h": 0.0025, "design": "FTPPC"}})
    assert unstable.verdict.value == "falsified" and stable.verdict.value == "not-refuted"


def test_compact_replay_checks_the_ray_exactly():
    from usv_verify.claims import REGISTRY
    c = REGISTRY["assumption.compact/P_a2"]
    good = c.checked(None).witness
    assert c.replay(good).verdict.value == "falsified"
    bad = dict(good, direction=[-1.0, 0.0, 0.0])  # leaves the quadrant
    r = c.replay(bad)
    assert r.verdict.value != "falsified" and "leaves" in r.summary


def test_symbolic_replay_evaluates_the_residual_at_the_witness_point():
    from usv_verify.claims import REGISTRY
    c = REGISTRY["sym.eq26-ev.printed-z-over-pi"]
    w = c.checked(None).witness
    assert c.replay(w).verdict.value == "falsified"
    assert c.replay(dict(w, point={"z": 0.0})).verdict.value == "not-refuted"  # the residual vanishes at z = 0
    assert c.replay(dict(w, residual="z")).verdict.value == "inconclusive"  # not the derivation's residual
