"""The report page, drawn from a results document alone: ``safety-report.html``.

:func:`render_html` fills the template (``templates/report.html.j2``, autoescaped) with the page model of
a results document (:func:`usv_verify.output.page.page_model`); nothing is run or recomputed, so the page
is a function of the document (and of the ledger, ``docs/interpretations.md``): ``usv-verify report``
and ``usv-verify render`` of the same ``results.json`` give the same bytes.
"""

from __future__ import annotations

from pathlib import Path

from .atomic import write_atomic
from .page import page_model

__all__ = ["PAGE_NAME", "render_html", "render_page"]

#: the page's file name in a report folder
PAGE_NAME = "safety-report.html"


def render_html(doc: dict) -> str:
    """The page of the results document ``doc`` (a document as ``results.json`` holds it), as HTML text."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("usv_verify.output", "templates"),
                             autoescape=jinja2.select_autoescape(default=True, default_for_string=True))
    return env.get_template("report.html.j2").render(**page_model(doc))


def render_page(doc: dict, out_dir: Path | str) -> Path:
    """Write the page of ``doc`` to ``out_dir/safety-report.html`` (atomically) and return its path. Its links
    (``results.json``, ``witnesses/...``) are relative to ``out_dir``."""
    path = Path(out_dir) / PAGE_NAME
    write_atomic(path, render_html(doc))
    return path
