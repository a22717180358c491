"""The Python snippets of README.md and docs/*.md that are marked runnable run as written.

A snippet is a fenced ```python block whose fence is preceded (on the line before) by the HTML
comment ``<!-- runnable -->``; it renders invisibly on GitHub and in the docs. The runnable blocks of
one file run in order in one namespace, so a later block may use the names of an earlier one, as a
reader would. Keep them short: this test is in the fast lane.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MARK = "<!-- runnable -->"
FENCE = re.compile(r"^```python\s*$")


def _files() -> list[Path]:
    docs = [p for p in sorted((ROOT / "docs").rglob("*.md")) if "_build" not in p.parts and "_generated" not in p.parts]
    return [ROOT / "README.md", *docs]


def runnable_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number, source) of every marked ```python block of a markdown text."""
    lines = text.splitlines()
    blocks = []
    i = 0
    while i < len(lines):
        if FENCE.match(lines[i]) and i > 0 and lines[i - 1].strip() == MARK:
            start = i + 1
            j = start
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            if j == len(lines):
                raise AssertionError(f"unclosed ```python block at line {i + 1}")
            blocks.append((start + 1, "\n".join(lines[start:j]) + "\n"))
            i = j
        i += 1
    return blocks


FILES = [p for p in _files() if runnable_blocks(p.read_text(encoding="utf-8"))]


def test_the_marker_finds_blocks():
    text = f"x\n{MARK}\n```python\na = 1\n```\n```python\nnot run\n```\n{MARK}\n```python\nb = a + 1\n```\n"
    assert runnable_blocks(text) == [(4, "a = 1\n"), (11, "b = a + 1\n")]
    assert FILES, "README.md has runnable snippets"


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(ROOT)) for p in FILES])
def test_snippets_run(path: Path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(ROOT)
    namespace: dict = {"__name__": "__snippet__"}
    for line, source in runnable_blocks(path.read_text(encoding="utf-8")):
        code = compile(source, f"{path.relative_to(ROOT)}:{line}", "exec")
        with contextlib.redirect_stdout(io.StringIO()) as out:
            exec(code, namespace)  # noqa: S102 - the documented snippet, as a reader runs it
        assert "Traceback" not in out.getvalue()
