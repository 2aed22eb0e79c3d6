"""Every relative link of README.md and docs/*.md points at a file that exists and, with ``#anchor``, at a
heading of that file (GitHub's anchors: lowercase, punctuation dropped, spaces to hyphens, ``-1``,
``-2`` ... for repeated headings). Web links (``http:``, ``https:``, ``mailto:``) are not followed."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^\s*(```|~~~)")


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _prose(text: str) -> list[str]:
    """The lines outside fenced code blocks."""
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced:
            out.append(line)
    return out


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives the Markdown headings of ``text``."""
    out: set[str] = set()
    seen: dict[str, int] = {}
    for line in _prose(text):
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        title = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", m.group(1))  # a link in a heading: its text
        slug = re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def broken_links(page: Path) -> list[str]:
    """``page:line: link (why)`` for each relative link of ``page`` that does not resolve."""
    out = []
    for lineno, line in enumerate(_prose(page.read_text(encoding="utf-8")), 1):
        for target in LINK.findall(line):
            if re.match(r"[a-z][a-z0-9+.-]*:", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                out.append(f"{page.name}: {target} (no file {path})")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text(encoding="utf-8")):
                out.append(f"{page.name}: {target} (no heading #{anchor} in {dest.name})")
    return out


def test_every_relative_link_of_readme_and_docs_resolves():
    bad = [b for p in pages() for b in broken_links(p)]
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_a_planted_broken_link_and_anchor_are_caught(tmp_path):
    (tmp_path / "other.md").write_text("# Other page\n\n## The gate, and `check` (CI)\n\n## Notes\n\n## Notes\n")
    page = tmp_path / "page.md"
    page.write_text("# Page\n\n## Local heading\n\n"
                    "[ok](other.md) [ok](other.md#the-gate-and-check-ci) [ok](other.md#notes-1) [ok](#local-heading)\n"
                    "[web](https://example.org/x#y) [ok](other.md \"title\")\n"
                    "```\n[in code](nowhere.md)\n```\n"
                    "[bad file](missing.md) [bad anchor](other.md#the-gate) [bad local](#nope)\n")
    bad = broken_links(page)
    assert len(bad) == 3, bad
    assert "missing.md (no file missing.md)" in bad[0]
    assert "other.md#the-gate (no heading #the-gate in other.md)" in bad[1]
    assert "#nope (no heading #nope in page.md)" in bad[2]
