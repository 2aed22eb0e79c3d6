"""The report's folder, written from a results document: ``results.json``, the witnesses beside it and
``safety-report.html``; and a results document read back for ``usv-verify render``.

:func:`write_report` writes the three together (:func:`usv_verify.output.atomic.write_pair_atomic`: all of
them replaced, or none, so an interrupted run leaves the previous report intact), the page rendered from
the very text written as ``results.json``. :func:`read_results` reads a document and refuses, with one
line (:class:`ResultsError`), what is not a results document of the version this renderer draws;
reading one imports nothing of the drawing stack, so bad input is refused at once.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from usv_verify.errors import UsvVerifyError

from .atomic import write_pair_atomic

__all__ = ["SCHEMA", "RESULTS_NAME", "WITNESS_DIR", "ResultsError", "ReportFiles", "results_text", "check_document",
           "read_results", "witness_files", "write_witnesses", "write_report"]

#: the results document version this renderer draws (what :mod:`usv_verify.claims.session` writes)
SCHEMA = "usv-verify.results/2"
RESULTS_NAME = "results.json"
WITNESS_DIR = "witnesses"
#: what every results document and each of its claims carries (``docs/results.schema.json``)
DOCUMENT_KEYS = ("schema", "generated_at", "environment", "profile", "seed", "config", "scenarios", "wall_time_s",
                 "counts", "gate", "groups", "claims", "figures")
CLAIM_KEYS = ("id", "source", "statement", "reading", "method", "verdict", "strength", "gated", "expected", "summary",
              "evidence", "witness", "seconds", "tags", "group", "witness_file", "replay")
#: the kinds of the simulations' figure records (``figures.simulations[*].figures``)
SIMULATION_KINDS = ("xy", "margin", "error-ratio", "fig56")
#: a claim's witness file: a plain name in the witness folder (never a path out of the report's folder)
_WITNESS_FILE = re.compile(rf"{WITNESS_DIR}/[A-Za-z0-9_.-]+\.json")


class ResultsError(UsvVerifyError, ValueError):
    """A file that is not a results document this version draws (the command line's exit code 2)."""


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote: ``results.json``, the page, and claim id -> witness file."""

    json_path: Path
    html_path: Path
    witnesses: dict[str, Path] = field(default_factory=dict)


def results_text(doc: dict) -> str:
    """``results.json`` of a document: strict JSON (the document already holds non-finite numbers as strings),
    one key per line, indented by one space a level, and every list of plain values (a figure's series, a
    witness's vector) on one line."""
    out: list[str] = []
    _encode(doc, 0, out)
    return "".join(out)


def _encode(x, level: int, out: list[str]) -> None:
    nested = isinstance(x, dict) or (isinstance(x, list) and any(isinstance(v, (dict, list)) for v in x))
    if not nested or not x:
        out.append(json.dumps(x, allow_nan=False))
        return
    pad = "\n" + " " * (level + 1)
    items = x.items() if isinstance(x, dict) else ((None, v) for v in x)
    out.append("{" if isinstance(x, dict) else "[")
    for i, (k, v) in enumerate(items):
        out.append(("," if i else "") + pad + ("" if k is None else json.dumps(k) + ": "))
        _encode(v, level + 1, out)
    out.append("\n" + " " * level + ("}" if isinstance(x, dict) else "]"))


def check_document(doc, where: str = "results") -> dict:
    """``doc`` when it is a results document of version :data:`SCHEMA` with every key the page reads; else
    :class:`ResultsError` naming the first thing missing."""
    if not isinstance(doc, dict) or "schema" not in doc:
        raise ResultsError(f"{where}: not a usv-verify results document (no \"schema\" key)")
    if doc["schema"] != SCHEMA:
        raise ResultsError(f"{where}: schema {doc['schema']!r}; this version of usv-verify renders {SCHEMA!r} "
                           f"(make it again with usv-verify report)")
    missing = [k for k in DOCUMENT_KEYS if k not in doc]
    if missing:
        raise ResultsError(f"{where}: no {', '.join(map(repr, missing))} in the results document")
    if not isinstance(doc["claims"], list) or not all(isinstance(c, dict) for c in doc["claims"]):
        raise ResultsError(f"{where}: \"claims\" must be a list of claim records")
    for i, c in enumerate(doc["claims"]):
        gone = [k for k in CLAIM_KEYS if k not in c]
        if gone:
            raise ResultsError(f"{where}: claims[{i}] has no {', '.join(map(repr, gone))}")
        wf = c["witness_file"]
        if wf is not None and not (isinstance(wf, str) and _WITNESS_FILE.fullmatch(wf)):
            raise ResultsError(f"{where}: claims[{i}].witness_file {wf!r} is not {WITNESS_DIR}/<name>.json")
    figs = doc["figures"]
    if not isinstance(figs, dict) or not all(isinstance(figs.get(k), list) for k in ("simulations", "handover")):
        raise ResultsError(f"{where}: \"figures\" must hold the lists \"simulations\" and \"handover\"")
    records = [(f"figures.handover[{i}]", f, ("handover",)) for i, f in enumerate(figs["handover"])]
    for i, b in enumerate(figs["simulations"]):
        if not (isinstance(b, dict) and isinstance(b.get("facts"), dict) and isinstance(b.get("figures"), list)):
            raise ResultsError(f"{where}: figures.simulations[{i}] must hold \"facts\" and a list \"figures\"")
        records += [(f"figures.simulations[{i}].figures[{j}]", f, SIMULATION_KINDS) for j, f in enumerate(b["figures"])]
    for at, f, kinds in records:
        if not (isinstance(f, dict) and isinstance(f.get("id"), str) and f.get("kind") in kinds
                and isinstance(f.get("data"), dict)):
            raise ResultsError(f"{where}: {at} must be a figure record (id, kind one of {', '.join(kinds)}, data)")
    return doc


def read_results(path: Path | str) -> dict:
    """The results document in the file ``path`` (checked by :func:`check_document`); :class:`ResultsError`
    for a missing or unreadable file, text that is not JSON, or a document of another kind or version."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ResultsError(f"{str(path)!r}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ResultsError(f"{str(path)!r}: cannot be read ({getattr(err, 'strerror', None) or err})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ResultsError(f"{str(path)!r} is not JSON ({err.msg} at line {err.lineno})") from None
    return check_document(doc, repr(str(path)))


def witness_files(claims: list[dict], out_dir: Path | str) -> dict[str, tuple[Path, str]]:
    """Each claim record's witness file (its ``witness_file``, relative to ``out_dir``): id -> (path, content in
    the format of ``claims --witness-dir``, what ``replay`` and ``certify`` read)."""
    return {c["id"]: (Path(out_dir) / c["witness_file"],
                      json.dumps({"claim_id": c["id"], "witness": c["witness"]}, indent=2, allow_nan=False))
            for c in claims if c.get("witness_file")}


def _remove_stale_witnesses(out_dir: Path, keep: list[Path]) -> None:
    """Remove the witness files of an earlier report that this one did not write (the folder then
    describes this report only; files that are not ``*.json`` are left alone)."""
    folder = Path(out_dir) / WITNESS_DIR
    names = {p.name for p in keep}
    if folder.is_dir():
        for old in folder.glob("*.json"):
            if old.name not in names:
                old.unlink(missing_ok=True)


def write_witnesses(claims: list[dict], out_dir: Path | str) -> dict[str, Path]:
    """Write the witness files of the claim records ``claims`` (:func:`witness_files`) together (all or none) and
    remove stale ones; returns id -> path."""
    files = witness_files(claims, out_dir)
    write_pair_atomic({path: text for path, text in files.values()})
    _remove_stale_witnesses(Path(out_dir), [p for p, _ in files.values()])
    return {cid: p for cid, (p, _) in files.items()}


def write_report(doc: dict, out_dir: Path | str, *, results: str | None = None) -> ReportFiles:
    """Write the report folder of ``doc`` into ``out_dir``: each witness under ``witnesses/``, ``results.json``
    (``results``, the document's text when given, else :func:`results_text`) and ``safety-report.html``
    rendered from that text read back, so the page shows exactly what the file holds. All replaced together,
    or none of them; stale witness files are removed afterwards."""
    from .render import PAGE_NAME, render_html  # the drawing stack (numpy, matplotlib) only to write a page

    out = Path(out_dir)
    text = results_text(doc) if results is None else results
    page = render_html(check_document(json.loads(text)))
    files = witness_files(doc["claims"], out)
    json_path, html_path = out / RESULTS_NAME, out / PAGE_NAME
    write_pair_atomic({**{p: t for p, t in files.values()}, json_path: text, html_path: page})
    _remove_stale_witnesses(out, [p for p, _ in files.values()])
    return ReportFiles(json_path=json_path, html_path=html_path, witnesses={cid: p for cid, (p, _) in files.items()})
