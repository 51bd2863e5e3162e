"""The README's benchmark tables are the ones generated from benchmarks/results."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import readme_table  # noqa: E402


def test_readme_tables_are_current(capsys):
    rc = readme_table.main(
        ["--results", str(ROOT / "benchmarks" / "results"), "--check", str(ROOT / "README.md")]
    )
    assert rc == 0, capsys.readouterr().out


def test_splice_replaces_only_the_marked_block():
    start, end = readme_table.MARKERS
    text = f"intro\n{start}\nold table\n{end}\noutro\n"
    assert readme_table.splice(text, "new") == f"intro\n{start}\nnew\n{end}\noutro\n"
    with pytest.raises(ValueError, match="no <!-- BENCHMARK-TABLE -->"):
        readme_table.splice("no markers here", "new")
