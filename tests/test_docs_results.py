"""docs/results.md shows the tables that `reproduce` wrote into docs/results/tables.md."""

from __future__ import annotations

import importlib.util
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _sync():
    spec = importlib.util.spec_from_file_location("sync_results_tables",
                                                  DOCS / "sync_results_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_results_page_carries_the_generated_tables():
    results = (DOCS / "results.md").read_text()
    text, left = _sync().synced(results, (DOCS / "results" / "tables.md").read_text())
    assert not left, left
    assert text == results, "docs/results.md is out of date: python docs/sync_results_tables.py"


def test_a_changed_figure_is_copied_and_titles_pick_between_equal_headers():
    tables = ("**Table 1: IoU**\n\n| method | a |\n|---|---|\n| ours | 0.5 |\n\n"
              "**Table 2: L1**\n\n| method | a |\n|---|---|\n| ours | 2.0 |\n")
    page = ("Intro.\n\n**Table 2: L1**\n\n| method | a |\n|---|---|\n| ours | 9.9 |\n\n"
            "**Other**\n\n| x | y |\n|---|---|\n| 1 | 2 |\n")
    text, left = _sync().synced(page, tables)
    assert "| ours | 2.0 |" in text and "9.9" not in text and "0.5" not in text
    assert left == ["| x | y |"] and "| 1 | 2 |" in text
