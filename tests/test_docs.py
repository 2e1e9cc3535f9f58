"""The user guide (``docs/*.md``) runs as written.

Each page's ```python blocks are executed in order, in one namespace (``__name__`` is
``"__main__"``, as in a script), in an empty temporary folder, with progress bars off and
matplotlib drawing off-screen. Blocks that are not meant to run carry another fence
language: ``yade-python`` (YADE scripts), ``bash`` (shell commands) and ``text`` (tables,
file contents); any other fence, and a fence without a language, is refused.

Every block must run: a failure, a missing name included, fails the page's test.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = sorted(p.name for p in DOCS.glob("*.md"))
LANGUAGES = {"python", "yade-python", "bash", "text"}
#: pages whose blocks take more than a few seconds: run with ``-m slow``
SLOW = {"fem.md", "yade.md", "openfoam.md", "periodic_triaxial.md"}

_FENCE = re.compile(r"^```(.*)$")


def blocks(text: str):
    """``(language, code, line)`` of every fenced block of a Markdown text."""
    out, lang, start, body = [], None, 0, []
    for number, line in enumerate(text.splitlines(), 1):
        m = _FENCE.match(line.strip()) if line.lstrip().startswith("```") else None
        if m and lang is None:
            lang, start, body = m.group(1).strip(), number, []
            indent = len(line) - len(line.lstrip())
        elif m and m.group(1).strip() == "" and lang is not None:
            out.append((lang, "\n".join(body) + "\n", start))
            lang = None
        elif lang is not None:
            body.append(line[indent:] if line[:indent].strip() == "" else line)
    if lang is not None:
        raise ValueError(f"unclosed ``` block from line {start}")
    return out


def test_guide_has_pages_and_index_links_them():
    """Every page is linked from the index (a page nobody finds is not part of the guide)."""
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    assert len(PAGES) >= 12
    unlinked = [p for p in PAGES if p != "index.md" and f"({p})" not in index]
    assert not unlinked, f"pages not linked from docs/index.md: {unlinked}"


@pytest.mark.parametrize("page", PAGES)
def test_fences_have_known_languages(page):
    """Every fenced block says what it is: python (run), yade-python, bash or text (not run)."""
    bad = [(line, lang) for lang, _, line in blocks((DOCS / page).read_text(encoding="utf-8"))
           if lang not in LANGUAGES]
    assert not bad, f"{page}: blocks with fence languages outside {sorted(LANGUAGES)} at (line, language) {bad}"


def test_blocks_are_found_with_their_languages():
    """The fence parser sees bare fences, languages and indented (list item) blocks."""
    text = "a\n```python\nx = 1\n```\n- item\n\n  ```bash\n  ls\n  ```\n```\nplain\n```\n"
    assert blocks(text) == [("python", "x = 1\n", 2), ("bash", "ls\n", 7), ("", "plain\n", 10)]


def test_yade_script_in_the_guide_is_the_file():
    """The YADE script shown in yade.md is docs/yade/deposition.py (the file that was run by YADE),
    minus its two header comment lines."""
    shown = [code for lang, code, _ in blocks((DOCS / "yade.md").read_text(encoding="utf-8"))
             if lang == "yade-python"]
    script = (DOCS / "yade" / "deposition.py").read_text(encoding="utf-8").splitlines(keepends=True)
    body = "".join(line for line in script if not line.startswith("# "))
    assert len(shown) == 1 and shown[0].strip() == body.strip()


def _run_page(page, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")       # a page that plots draws off-screen
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MULTIGRAIN_PROGRESS", "0")
    namespace = {"__name__": "__main__"}
    for lang, code, line in blocks((DOCS / page).read_text(encoding="utf-8")):
        if lang != "python":
            continue
        exec(compile("\n" * line + code, str(DOCS / page), "exec"), namespace)   # page line numbers


@pytest.mark.parametrize("page", [pytest.param(p, marks=pytest.mark.slow) if p in SLOW else p
                                  for p in PAGES])
def test_page_runs(page, tmp_path, monkeypatch):
    """Every python block of the page runs, in order, in one namespace."""
    _run_page(page, tmp_path, monkeypatch)
