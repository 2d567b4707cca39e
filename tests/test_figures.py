"""`make figures` (tools/figures.py): every figure block in docs/ is one the tool makes,
and a deterministic figure comes back byte for byte; a block that differs is rewritten,
and --check names it."""

import re
import shutil
from pathlib import Path

from mrowa.tools import figures

DOCS = Path(figures.ROOT) / "docs"


def test_every_figure_block_in_the_docs_is_made_by_the_tool_and_each_figure_has_one():
    named = []
    for doc in sorted(DOCS.glob("*.md")):
        text = doc.read_text(encoding="utf-8")
        opened = len(re.findall(r"<!-- figure ", text))
        found = figures.blocks(text)
        assert opened == len(found) == text.count("<!-- /figure -->"), f"{doc}: a block not closed"
        for m in found:
            assert m.group("name") in figures.FIGURES, f"{doc}: unknown figure {m.group('name')}"
            assert figures.FIGURES[m.group("name")].doc == f"docs/{doc.name}"
            assert f"python -m mrowa.tools.figures {m.group('name')}" in m.group(0)
            named.append(m.group("name"))
    assert sorted(named) == sorted(figures.FIGURES)


def test_the_exact_weights_come_back_as_the_doc_has_them():
    """Every row but CRC-32's, whose streamed dual takes minutes (make figures runs it)."""
    text = (DOCS / "experiments.md").read_text(encoding="utf-8")
    block = next(m for m in figures.blocks(text) if m.group("name") == "exact-weights").group("body")
    quick = [c for c in figures.EXACT_CRCS if c not in figures.SLOW_EXACT]
    made = figures.exact_table(figures.exact_rows(quick)).splitlines()
    doc_lines = [line for line in block.splitlines() if "--slow-exact" not in line]
    assert made == doc_lines


def test_a_block_that_differs_is_named_by_check_and_rewritten_by_the_tool(tmp_path, monkeypatch):
    (tmp_path / "docs").mkdir()
    doc = tmp_path / "docs" / "experiments.md"
    shutil.copy(DOCS / "experiments.md", doc)
    monkeypatch.setitem(figures.FIGURES, "exact-weights", figures.Figure(
        "docs/experiments.md", lambda: "| a | b |\n|---|---|\n| 1 | 2 |\n", "a stand-in"))
    assert figures.remake(["exact-weights"], check=True, root=tmp_path) == ["exact-weights"]
    assert doc.read_bytes() == (DOCS / "experiments.md").read_bytes()       # --check writes nothing
    assert figures.remake(["exact-weights"], root=tmp_path) == ["exact-weights"]
    text = doc.read_text(encoding="utf-8")
    assert "<!-- figure exact-weights: python -m mrowa.tools.figures exact-weights -->\n| a | b |\n" in text
    assert figures.remake(["exact-weights"], check=True, root=tmp_path) == []   # now the same
    assert figures.main(["nosuch"]) == 2
