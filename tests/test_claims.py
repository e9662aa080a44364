"""The paper's findings checked on synthetic results: each can hold, fail or be unmeasured."""

import pytest

from mva_tutorial.data.shapes import CATEGORIES
from mva_tutorial.evaluation.claims import claims_markdown, paper_claims

METHODS = ("ours", "ours_nosym", "dnp", "r2n2")


def _rows(means: dict[str, dict[int, float]], boost: dict[str, float] | None = None):
    """Rows with every category at the method's mean (plus ``boost`` per category for ours)."""
    boost = boost or {}
    rows = []
    for m, by_k in means.items():
        for k, v in by_k.items():
            cats = {c: v + (boost.get(c, 0.0) if m == "ours" else 0.0) for c in CATEGORIES}
            rows += [(m, k, c, x) for c, x in cats.items()]
            rows.append((m, k, "mean", sum(cats.values()) / len(cats)))
    return rows


def _by(claims, text):
    return next(c for c in claims if text in c.finding)


def test_the_papers_ordering_holds_everywhere():
    iou = _rows({"ours": {1: 0.55, 4: 0.66}, "dnp": {1: 0.45, 4: 0.64},
                 "r2n2": {1: 0.44, 4: 0.62}, "ours_nosym": {1: 0.43, 4: 0.60}},
                boost={"bench": 0.05, "lamp": 0.05, "table": 0.05, "car": -0.01})
    l1 = _rows({"ours": {4: 3.1}, "dnp": {4: 3.3}, "ours_nosym": {4: 3.35}, "r2n2": {4: 3.7}})
    claims = paper_claims(iou, l1)
    assert all(c.holds is True for c in claims), [c for c in claims if c.holds is not True]
    md = claims_markdown(claims)
    assert md.count("\n") == len(claims) + 1 and "| yes |" in md


def test_a_different_ordering_is_reported_as_not_holding():
    iou = _rows({"ours": {1: 0.50, 4: 0.57}, "ours_nosym": {1: 0.46, 4: 0.51},
                 "r2n2": {1: 0.41, 4: 0.49}, "dnp": {1: 0.37, 4: 0.43}})
    claims = paper_claims(iou, [])
    assert _by(claims, "best mean IoU").holds is True
    rank = _by(claims, "IoU ranking")
    assert rank.holds is False and rank.measured.startswith("Ours > Ours w/o symmetry")
    assert _by(claims, "lowest novel-view L1").holds is None  # no L1 rows
    assert _by(claims, "above its mean").holds is False  # no category stands out
    assert "**no**" in claims_markdown(claims)


def test_gains_larger_with_fewer_views_can_fail():
    iou = _rows({"ours": {1: 0.50, 4: 0.70}, "ours_nosym": {1: 0.49, 4: 0.60},
                 "dnp": {1: 0.49, 4: 0.55}, "r2n2": {1: 0.48, 4: 0.50}})
    claim = _by(paper_claims(iou, []), "fewer views")
    assert claim.holds is False and "+1.0 points with 1 view, +10.0 with 4" in claim.measured


@pytest.mark.parametrize("present", [("ours",), ("dnp", "r2n2")])
def test_missing_methods_are_not_measured(present):
    iou = _rows({m: {4: 0.5} for m in present})
    claims = paper_claims(iou, [])
    assert _by(claims, "symmetry helps").holds is None
    assert _by(claims, "IoU ranking").holds is None or "of the methods" in _by(
        claims, "IoU ranking").measured


def test_a_curve_that_falls_names_where():
    iou = _rows({"ours": {1: 0.36, 4: 0.59, 5: 0.58}, "ours_nosym": {1: 0.46, 4: 0.51, 5: 0.52},
                 "dnp": {1: 0.37, 4: 0.43, 5: 0.44}, "r2n2": {1: 0.41, 4: 0.49, 5: 0.49}})
    claim = _by(paper_claims(iou, []), "every method improves")
    assert claim.holds is False
    assert "ours 0.360 -> 0.580, falls from 4 to 5 views (0.590 -> 0.580)" in claim.measured
    assert "dnp 0.370 -> 0.440, rising at every step" in claim.measured
