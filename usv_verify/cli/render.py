"""``usv-verify render``: redraw safety-report.html from a results.json, without running anything.

The page is drawn from the document alone (:func:`usv_verify.output.render.render_page`), so rendering
the ``results.json`` a report wrote gives the page that report wrote, byte for byte. Into another folder
(``--out``), the witnesses and a copy of ``results.json`` are written beside the page as well, so that its
links resolve. Bad input exits 2 with one line: a missing file, text that is not JSON, a file that is not a
results document or of another schema version, an output folder that cannot be written.
"""

from __future__ import annotations

from pathlib import Path

HELP = "redraw safety-report.html from a results.json (runs nothing)"


def add_parser(sub) -> None:
    r = sub.add_parser("render", help=HELP)
    r.add_argument("results", type=Path, metavar="RESULTS", help="a results.json written by usv-verify report")
    r.add_argument("--out", type=Path, metavar="DIR",
                   help="folder for safety-report.html (default: the folder of RESULTS)")


def run(args) -> int:
    from usv_verify.cli.common import UsageError, check_out_dir
    source = args.results
    if source.is_dir():
        raise UsageError(f"{str(source)!r} is a folder; give its results.json")
    out = args.out if args.out is not None else (source.parent if str(source.parent) else Path("."))
    check_out_dir(out)
    from usv_verify.output.report import ResultsError, read_results, write_report
    try:
        doc = read_results(source)
    except ResultsError as err:
        raise UsageError(str(err)) from None
    from usv_verify.output.render import render_page
    if out.exists() and out.resolve() == source.resolve().parent:
        path = render_page(doc, out)
    else:  # a new folder: the page with the files it links to
        path = write_report(doc, out, results=source.read_text(encoding="utf-8")).html_path
    print(f"wrote {path} from {source} ({len(doc['claims'])} claims, profile {doc['profile']})")
    return 0
