"""Tests for mva_tutorial.evaluation.tables and mva_tutorial.evaluation.paper_numbers."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from mva_tutorial.data.shapes import CATEGORIES
from mva_tutorial.evaluation import tables as T
from mva_tutorial.evaluation.paper_numbers import PAPER_IOU, PAPER_L1, PAPER_NAMES, paper_ranking


def _results():
    cats = ["car", "aero", "car", "table"]
    return {"ours": {1: {"iou": [0.5, 0.1, 0.7, 0.3], "category": cats},
                     4: {"iou": [0.6, 0.2, 0.8, 0.4], "category": cats}},
            "r2n2": {4: {"iou": [0.1, 0.1, 0.1, 0.1], "category": cats}}}


def test_category_means_count_every_category_once_in_the_paper_order():
    m = T.category_means([0.5, 0.1, 0.7, 0.3], ["car", "aero", "car", "table"])
    assert list(m) == ["aero", "car", "table", "mean"]  # CATEGORIES order, not input order
    assert m["car"] == pytest.approx(0.6)
    assert m["mean"] == pytest.approx((0.1 + 0.6 + 0.3) / 3)  # not the mean over objects
    with pytest.raises(ValueError, match="non-finite"):
        T.category_means([np.nan], ["car"])
    with pytest.raises(ValueError, match="empty"):
        T.category_means([], [])
    with pytest.raises(ValueError, match="categories"):
        T.category_means([1.0], ["car", "aero"])


def test_rows_round_trip_through_csv(tmp_path):
    rows = T.metric_rows(_results(), "iou")
    assert ("ours", 4, "mean", pytest.approx((0.2 + 0.7 + 0.4) / 3)) in rows
    assert len(rows) == 3 * 4
    path = T.write_rows(tmp_path / "iou.csv", rows, "iou")
    assert path.read_text().splitlines()[0] == "method,views,category,iou"
    back = T.read_rows(path)
    assert [r[:3] for r in back] == [r[:3] for r in rows]
    np.testing.assert_allclose([r[3] for r in back], [r[3] for r in rows], atol=1e-4)
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(ValueError, match="no 'l1x100'"):
        T.metric_rows(_results(), "l1x100")
    (tmp_path / "bad.csv").write_text("a,b\n")
    with pytest.raises(ValueError, match="not a results table"):
        T.read_rows(tmp_path / "bad.csv")


def test_markdown_table_has_the_papers_layout_dashes_and_paper_rows():
    rows = T.metric_rows(_results(), "iou")
    md = T.markdown_table(rows, ["ours", "dnp", "r2n2"], 4, PAPER_IOU, ".3f", "Table 1")
    lines = [line for line in md.splitlines() if line.startswith("|")]
    assert lines[0] == "| method | " + " | ".join(CATEGORIES) + " | mean |"
    assert all(line.count("|") == len(CATEGORIES) + 3 for line in lines)
    ours = next(line for line in lines if line.startswith("| ours (this run"))
    cells = [c.strip() for c in ours.split("|")[2:-1]]
    assert cells[CATEGORIES.index("car")] == "0.700" and cells[-1] == "0.433"
    assert cells[CATEGORIES.index("bench")] == "-"  # not in the evaluated objects
    dnp = next(line for line in lines if line.startswith("| dnp (this run"))
    assert dnp.count("| - ") == len(CATEGORIES) + 1
    paper = next(line for line in lines if line.startswith("| Ours (paper"))
    assert paper.endswith("| 0.645 |") and "n/a" not in paper
    assert f"| {PAPER_IOU['ours']['car']:.3f} |" in paper
    assert sum(line.startswith("| 3D-R2N2 (paper") for line in lines) == 1


def test_views_table_and_mean_by_views():
    rows = T.metric_rows(_results(), "iou")
    assert T.mean_by_views(rows, "ours") == {1: pytest.approx(1 / 3), 4: pytest.approx(1.3 / 3)}
    md = T.views_table(rows, ["ours", "r2n2"], [1, 4])
    assert "| r2n2 | - | 0.100 |" in md


def test_plot_view_curves_draws_one_line_per_method_and_saves_a_png(tmp_path):
    rows = T.metric_rows(_results(), "iou")
    ax = T.plot_view_curves(rows, "mean IoU")
    assert len(ax.lines) == 2
    np.testing.assert_allclose(ax.lines[0].get_ydata(), [1 / 3, 1.3 / 3])
    path = T.save_figure(ax.figure, tmp_path / "curve.png")
    assert path.read_bytes()[:4] == b"\x89PNG" and not list(tmp_path.glob("*.png.*"))


def test_order_table_and_csv(tmp_path):
    order = {"ours": {"objects": 4, "orders": 3, "mean_abs": 0.0, "max_abs": 0.0,
                      "mean_prob_change": 1e-8}}
    assert "| ours | 4 | 3 | 0.0000 | 0.0000 |" in T.order_table(order)
    text = T.write_order(tmp_path / "o.csv", order).read_text().splitlines()
    assert text[0].startswith("method,objects") and text[1].startswith("ours,4,3,")


def test_paper_numbers_are_the_papers_tables_1_and_2():
    """Every figure of the paper's Tables 1 and 2, compared with ../shared/paper/tables.csv
    where it is present (the facts this module holds)."""
    for table in (PAPER_IOU, PAPER_L1):
        assert set(table) == set(PAPER_NAMES) == {"ours", "ours_nosym", "dnp", "r2n2"}
        for row in table.values():
            assert list(row) == list(CATEGORIES) + ["mean"]
            assert all(isinstance(v, float) for v in row.values())
    assert PAPER_IOU["ours"]["mean"] == 0.645 and PAPER_L1["ours"]["mean"] == 3.12
    assert paper_ranking("iou") == ["ours", "dnp", "r2n2", "ours_nosym"]
    assert paper_ranking("l1") == ["ours", "dnp", "ours_nosym", "r2n2"]
    for table in (PAPER_IOU, PAPER_L1):  # each printed mean is the mean of its 13 categories
        for row in table.values():
            cats = [row[c] for c in CATEGORIES]
            assert abs(sum(cats) / len(cats) - row["mean"]) < 0.006 * max(1, row["mean"])
    shared = Path(__file__).resolve().parents[2] / "shared" / "paper" / "tables.csv"
    if not shared.exists():
        pytest.skip(f"{shared} is absent")
    with open(shared, newline="") as f:
        facts = list(csv.DictReader(f))
    assert len(facts) == 2 * 4 * 14
    for r in facts:
        table, scale = (PAPER_IOU, 100.0) if r["metric"] == "iou_x100" else (PAPER_L1, 1.0)
        assert table[r["method"]][r["category"]] * scale == pytest.approx(float(r["value"]))
