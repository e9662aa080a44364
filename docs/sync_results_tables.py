"""Copy the tables that ``reproduce`` writes into docs/results/tables.md over the same tables in
docs/results.md, so the prose page always shows the generated figures.

    python docs/sync_results_tables.py [--check]

A table of results.md is replaced by the table of tables.md with the same header row; where
several share a header (Tables 1 and 2, the per-view means), the bold title or heading above
it decides. A table with no match is left alone and named. ``--check`` changes nothing and
exits 1 if results.md is out of date.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent


def table_blocks(lines: list[str]) -> list[tuple[str | None, str, int, int]]:
    """``(title above, header row, first line, end line)`` of every Markdown table."""
    out, i, title = [], 0, None
    while i < len(lines):
        if lines[i].startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            out.append((title, lines[i], i, j))
            i = j
            continue
        if lines[i].startswith(("**", "#")):
            title = lines[i].strip()
        i += 1
    return out


def synced(results_md: str, tables_md: str) -> tuple[str, list[str]]:
    """results.md with its tables replaced from tables.md, and the headers left alone."""
    src, dst = tables_md.split("\n"), results_md.split("\n")
    sources = table_blocks(src)
    new: list[str] = []
    last, left = 0, []
    for title, head, i, j in table_blocks(dst):
        cands = [b for b in sources if b[1] == head]
        if len(cands) > 1:
            cands = [b for b in cands if b[0] == title]
        if len(cands) != 1:
            left.append(head)
            continue
        _, _, si, sj = cands[0]
        new += dst[last:i] + src[si:sj]
        last = j
    return "\n".join(new + dst[last:]), left


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if out of date")
    args = ap.parse_args()
    results = DOCS / "results.md"
    page = results.read_text()
    text, left = synced(page, (DOCS / "results" / "tables.md").read_text())
    for head in left:
        print(f"left alone (no single matching table in results/tables.md): {head[:70]}")
    if text == page:
        print("docs/results.md is up to date")
        return 0
    if args.check:
        print("docs/results.md differs from docs/results/tables.md: run this script")
        return 1
    tmp = results.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(results)
    print("docs/results.md updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
