"""The paper's findings (section 4, Tables 1-2, the view-count figure) checked against a run.

Each :class:`Claim` states one finding of the paper in this package's words, the paper's own
figure for it, the figure measured here and whether the finding holds at this scale. The
paper's figures come from :mod:`mva_tutorial.evaluation.paper_numbers`; the measured ones from the
rows that :func:`mva_tutorial.evaluation.tables.metric_rows` makes (or
:func:`~mva_tutorial.evaluation.tables.read_rows` reads back from ``iou.csv`` / ``l1.csv``). A
finding whose methods or view counts were not evaluated is reported with ``holds=None`` ("not
measured"), never guessed.

>>> rows = [("ours", 4, "mean", 0.6), ("ours_nosym", 4, "mean", 0.5)]
>>> [c.holds for c in paper_claims(rows, [])][:1]
[True]
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ..data.shapes import CATEGORIES
from .paper_numbers import PAPER_IOU, PAPER_L1, PAPER_NAMES

__all__ = ["BASELINES", "Claim", "claims_markdown", "paper_claims", "SINGLED_OUT", "STATED"]

Row = tuple[str, int, str, float]
BASELINES = ("dnp", "r2n2")
STATED = "stated in section 4 (view-count figure)"
SINGLED_OUT = ("bench", "lamp", "table")
"""The categories where section 4 of the paper sees the clearest benefit of symmetry."""


@dataclass(frozen=True)
class Claim:
    """One finding: ``finding`` (where the paper makes it), ``paper`` (its figure), ``measured``
    (this run's), ``holds`` (``True`` / ``False``, ``None`` when not measured)."""

    finding: str
    paper: str
    measured: str
    holds: bool | None


def _table(rows: Iterable[Row]) -> dict[tuple[str, int, str], float]:
    return {(m, k, c): v for m, k, c, v in rows}


def _ranking(means: dict[str, float], higher_better: bool) -> list[str]:
    return sorted(means, key=lambda m: -means[m] if higher_better else means[m])


def _names(order: Sequence[str], higher_better: bool = True) -> str:
    """Best first: ``a > b`` for IoU (higher is better), ``a < b`` for L1."""
    return (" > " if higher_better else " < ").join(PAPER_NAMES.get(m, m) for m in order)


def _ranking_claims(t: dict, paper: dict, metric: str, views: int) -> list[Claim]:
    higher = metric == "IoU"
    fmt = ".3f" if higher else ".2f"
    scale = 100 if higher else 1
    present = {m: t[(m, views, "mean")] for m in paper if (m, views, "mean") in t}
    p_order = _ranking({m: r["mean"] for m, r in paper.items()}, higher)
    table = "Table 1" if higher else "Table 2"
    best = f"ours has the {'best mean IoU' if higher else 'lowest novel-view L1'} ({table})"
    rank = f"the {metric} ranking of the four methods ({table})"
    p_best = ", ".join(f"{PAPER_NAMES[m]} {paper[m]['mean'] * scale:.{1 if higher else 2}f}"
                       for m in p_order)
    if "ours" not in present or len(present) < 2:
        return [Claim(best, p_best, "not measured", None),
                Claim(rank, _names(p_order, higher), "not measured", None)]
    m_order = _ranking(present, higher)
    measured = ", ".join(f"{m} {format(present[m], fmt)}" for m in m_order)
    same = [m for m in p_order if m in present] == m_order
    return [Claim(best, p_best, measured, m_order[0] == "ours"),
            Claim(rank, _names(p_order, higher), _names(m_order, higher)
                  + ("" if len(present) == 4 else " (of the methods evaluated)"), same)]


def _symmetry_claims(t: dict, views: int) -> list[Claim]:
    p = {c: PAPER_IOU["ours"][c] - PAPER_IOU["ours_nosym"][c] for c in (*CATEGORIES, "mean")}
    p_wins = sum(p[c] > 0 for c in CATEGORIES)
    have = all((m, views, c) in t for m in ("ours", "ours_nosym") for c in (*CATEGORIES, "mean"))
    findings = [
        ("symmetry helps: ours beats ours without symmetry in mean IoU (Table 1)",
         f"+{p['mean'] * 100:.1f} points"),
        ("ours beats ours without symmetry in most categories (Table 1)",
         f"{p_wins} of {len(CATEGORIES)} categories"),
        (f"the gain is above its mean for {', '.join(SINGLED_OUT)} (section 4)",
         ", ".join(f"{c} +{p[c] * 100:.1f}" for c in SINGLED_OUT)
         + f" against +{p['mean'] * 100:.1f} on average"),
    ]
    if not have:
        return [Claim(f, pf, "not measured", None) for f, pf in findings]
    g = {c: t[("ours", views, c)] - t[("ours_nosym", views, c)] for c in (*CATEGORIES, "mean")}
    wins = sum(g[c] > 0 for c in CATEGORIES)
    return [
        Claim(*findings[0], f"{g['mean'] * 100:+.1f} points", g["mean"] > 0),
        Claim(*findings[1], f"{wins} of {len(CATEGORIES)} categories",
              wins > len(CATEGORIES) / 2),
        Claim(*findings[2], ", ".join(f"{c} {g[c] * 100:+.1f}" for c in SINGLED_OUT)
              + f" against {g['mean'] * 100:+.1f} on average",
              all(g[c] > g["mean"] for c in SINGLED_OUT)),
    ]


def _view_claims(t: dict) -> list[Claim]:
    views = sorted({k for (m, k, c) in t if m == "ours" and c == "mean"})
    others = sorted({m for (m, k, c) in t if m in (*BASELINES, "ours_nosym")})
    out = []
    f1 = "ours is best at every number of views, 1 to 5 (view-count figure)"
    f2 = "every method improves as views are added (view-count figure)"
    f3 = "ours' lead over the baselines is larger with fewer views (section 4)"
    if len(views) < 2 or not others:
        return [Claim(f, STATED, "not measured", None) for f in (f1, f2, f3)]
    lead = {k: t[("ours", k, "mean")] - max(t[(m, k, "mean")] for m in others
                                            if (m, k, "mean") in t) for k in views}
    # the paper's methods only: the ablation ours_cont is this package's, not the paper's
    out.append(Claim(f1, STATED, f"lead over the best of {', '.join(others)} (the paper's "
                     "methods; not the ablation ours_cont): " + ", ".join(
                         f"{k}: {lead[k] * 100:+.1f}" for k in views) + " points",
                     min(lead.values()) > 0))
    curves = {m: [(k, t[(m, k, "mean")]) for k in views if (m, k, "mean") in t]
              for m in ("ours", *others)}
    drops = {m: [f"falls from {k} to {k2} views ({a:.3f} -> {b:.3f})"
                 for (k, a), (k2, b) in zip(c, c[1:]) if b < a] for m, c in curves.items()}
    out.append(Claim(f2, STATED, "; ".join(
        f"{m} {c[0][1]:.3f} -> {c[-1][1]:.3f}, " + (" and ".join(drops[m]) or
                                                    "rising at every step")
        for m, c in curves.items()), not any(drops.values())))
    # the paper's baselines include ours without symmetry (section 4, "Baselines" c)
    base = [m for m in others if all((m, k, "mean") in t for k in views)]
    if not base:
        out.append(Claim(f3, STATED, "no baseline evaluated", None))
        return out
    gap = {k: t[("ours", k, "mean")] - max(t[(m, k, "mean")] for m in base) for k in views}
    lo, hi = views[0], (4 if 4 in views else views[-1])
    out.append(Claim(f3, STATED, f"lead over the best baseline: {gap[lo] * 100:+.1f} "
                     f"points with {lo} view{'s' if lo > 1 else ''}, {gap[hi] * 100:+.1f} with "
                     f"{hi}", gap[lo] > gap[hi]))
    return out


def paper_claims(iou_rows: Iterable[Row], l1_rows: Iterable[Row], n_views: int = 4) -> list[Claim]:
    """Every finding of the paper that the results can test, at ``n_views`` input views (the
    paper's tables use 4) and across the view counts evaluated.

    Args:
        iou_rows, l1_rows: ``(method, views, category, value)`` rows, IoU as a fraction and L1
            x 100, with ``category="mean"`` rows (as
            :func:`~mva_tutorial.evaluation.tables.metric_rows`).
    """
    t, t1 = _table(iou_rows), _table(l1_rows)
    return (_ranking_claims(t, PAPER_IOU, "IoU", n_views)
            + _ranking_claims(t1, PAPER_L1, "L1", n_views)
            + _symmetry_claims(t, n_views) + _view_claims(t))


def claims_markdown(claims: Sequence[Claim], title: str = "") -> str:
    """A Markdown table ``finding | paper (ShapeNet) | this run | holds here?``."""
    word = {True: "yes", False: "**no**", None: "not measured"}
    lines = ([f"**{title}**", ""] if title else [])
    lines += ["| finding of the paper | paper (ShapeNet) | this run | holds here? |",
              "|---|---|---|---|"]
    lines += [f"| {c.finding} | {c.paper} | {c.measured} | {word[c.holds]} |" for c in claims]
    return "\n".join(lines)
