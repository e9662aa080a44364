"""Result tables of the evaluation: CSV rows, Markdown tables in the paper's layout, plots.

A *row* is a tuple ``(method, views, category, value)``; ``category`` is one of
:data:`mva_tutorial.data.shapes.CATEGORIES` or ``"mean"`` (the mean over categories, each counted
once, as the paper does). :func:`metric_rows` turns evaluation results into rows,
:func:`write_rows` / :func:`read_rows` store them as ``results/iou.csv`` and
``results/l1.csv`` (columns ``method,views,category,iou`` and ``method,views,category,l1x100``),
:func:`markdown_table` prints Table 1 or Table 2 of the paper (13 categories + mean, one row per
method, the paper's own numbers on the row below ours) and :func:`plot_view_curves` draws the
mean against the number of views (the paper's Figure 4).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from ..data.shapes import CATEGORIES
from ..files import atomic_write, atomic_write_text
from .paper_numbers import PAPER_NAMES

__all__ = ["category_means", "COLUMNS", "lookup", "markdown_table", "mean_by_views",
           "METRIC_HEADERS", "metric_rows", "order_table", "plot_view_curves", "read_rows",
           "report_markdown", "save_figure", "views_table", "write_order", "write_rows"]

Row = tuple[str, int, str, float]
COLUMNS = tuple(CATEGORIES) + ("mean",)
METRIC_HEADERS = {"iou": "iou", "l1x100": "l1x100", "psnr": "psnr", "ssim": "ssim"}


def category_means(values: Sequence[float], categories: Sequence[str]) -> dict[str, float]:
    """Per-category mean of per-object ``values`` and ``"mean"`` (mean over the categories
    present), in the order of :data:`COLUMNS`; a category without objects is left out."""
    if len(values) != len(categories):
        raise ValueError(f"got {len(values)} values for {len(categories)} categories")
    if not len(values):
        raise ValueError("no values to average (an empty evaluation?)")
    v = np.asarray(values, dtype=float)
    if not np.isfinite(v).all():
        raise ValueError("values hold NaN or inf; the evaluation produced a non-finite number")
    cats = np.asarray(categories)
    known = [c for c in CATEGORIES if c in set(categories)]
    extra = sorted(set(categories) - set(CATEGORIES))  # e.g. ShapeNet synset ids
    out = {c: float(v[cats == c].mean()) for c in known + extra}
    out["mean"] = float(np.mean(list(out.values())))
    return out


def metric_rows(results: Mapping[str, Mapping[int, Mapping]], metric: str) -> list[Row]:
    """Rows ``(method, views, category, value)`` of one metric.

    ``results[method][views]`` is a dict of per-object lists with ``metric`` and ``category``
    (what :func:`mva_tutorial.evaluation.evaluate_model` returns).
    """
    rows: list[Row] = []
    for method, by_views in results.items():
        for k in sorted(by_views):
            res = by_views[k]
            if metric not in res:
                raise ValueError(f"results of {method} with {k} views hold no {metric!r}")
            for cat, v in category_means(res[metric], res["category"]).items():
                rows.append((str(method), int(k), cat, float(v)))
    return rows


def write_rows(path: str | os.PathLike, rows: Iterable[Row], value_name: str,
               digits: int = 4) -> Path:
    """Write rows as CSV ``method,views,category,<value_name>`` atomically; returns the path."""
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method", "views", "category", value_name])
    for m, k, c, v in rows:
        w.writerow([m, int(k), c, round(float(v), digits)])
    path = Path(path)
    atomic_write_text(path, buf.getvalue())
    return path


def read_rows(path: str | os.PathLike) -> list[Row]:
    """Rows of a CSV written by :func:`write_rows`."""
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        if header[:3] != ["method", "views", "category"] or len(header) != 4:
            raise ValueError(f"{path} is not a results table (header {header})")
        return [(m, int(k), c, float(v)) for m, k, c, v in r]


def lookup(rows: Iterable[Row]) -> dict[tuple[str, int, str], float]:
    """``{(method, views, category): value}`` of rows."""
    return {(m, k, c): v for m, k, c, v in rows}


def _cell(v: float | None, fmt: str, missing: str) -> str:
    return missing if v is None else format(v, fmt)


def markdown_table(rows: Iterable[Row], methods: Sequence[str], n_views: int = 4,
                   paper: Mapping[str, Mapping[str, float | None]] | None = None,
                   fmt: str = ".3f", title: str = "") -> str:
    """A Markdown table in the layout of the paper's Tables 1 and 2: the 13 categories and
    the mean as columns, one row per method (``-`` where a method was not evaluated) and, when
    ``paper`` is given, the paper's own number on the row below (``n/a`` where not known)."""
    table = lookup(rows)
    head = "| method | " + " | ".join(COLUMNS) + " |"
    lines = ([f"**{title}**", ""] if title else []) + [head,
                                                       "|" + "---|" * (len(COLUMNS) + 1)]
    for m in methods:
        vals = [table.get((m, n_views, c)) for c in COLUMNS]
        lines.append(f"| {m} (this run, {n_views} views) | "
                     + " | ".join(_cell(v, fmt, "-") for v in vals) + " |")
        if paper is not None and m in paper:
            pv = [paper[m].get(c) for c in COLUMNS]
            lines.append(f"| {PAPER_NAMES.get(m, m)} (paper, ShapeNet) | "
                         + " | ".join(_cell(v, fmt, "n/a") for v in pv) + " |")
    return "\n".join(lines)


def views_table(rows: Iterable[Row], methods: Sequence[str], views: Sequence[int],
                fmt: str = ".3f", title: str = "") -> str:
    """Mean over categories per method (rows) and number of views (columns), Markdown."""
    table = lookup(rows)
    lines = ([f"**{title}**", ""] if title else [])
    lines += ["| method | " + " | ".join(f"{k} view{'s' if k != 1 else ''}" for k in views) + " |",
              "|" + "---|" * (len(views) + 1)]
    for m in methods:
        lines.append(f"| {m} | " + " | ".join(_cell(table.get((m, k, "mean")), fmt, "-")
                                             for k in views) + " |")
    return "\n".join(lines)


def mean_by_views(rows: Iterable[Row], method: str) -> dict[int, float]:
    """``{views: mean over categories}`` of one method."""
    return {k: v for m, k, c, v in rows if m == method and c == "mean"}


def plot_view_curves(rows: Iterable[Row], ylabel: str, ax=None, title: str | None = None):
    """The mean over categories against the number of views, one line per method (the paper's
    Figure 4). Returns the axis."""
    import matplotlib.pyplot as plt

    rows = list(rows)
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 3.2))
    for m in dict.fromkeys(r[0] for r in rows):
        curve = sorted(mean_by_views(rows, m).items())
        ax.plot([k for k, _ in curve], [v for _, v in curve], "o-", ms=4, label=m)
    ax.set_xlabel("number of input views")
    ax.set_ylabel(ylabel)
    ax.set_xticks(sorted({r[1] for r in rows}))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG atomically (temporary file, then ``os.replace``)."""
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight",
                                                     format="png"), suffix=".png")


def order_table(order: Mapping[str, Mapping[str, float]], fmt: str = ".4f") -> str:
    """Markdown table of :func:`mva_tutorial.evaluation.view_order.order_sensitivity` per method."""
    lines = ["| method | objects | orders | mean abs IoU change | max abs IoU change |",
             "|---|---|---|---|---|"]
    for m, r in order.items():
        lines.append(f"| {m} | {r['objects']} | {r['orders']} | {format(r['mean_abs'], fmt)} | "
                     f"{format(r['max_abs'], fmt)} |")
    return "\n".join(lines)


def write_order(path: str | os.PathLike, order: Mapping[str, Mapping]) -> Path:
    """Write order-sensitivity results as CSV ``method,objects,orders,mean_abs,max_abs,
    mean_prob_change`` atomically."""
    lines = ["method,objects,orders,mean_abs,max_abs,mean_prob_change"]
    lines += [f"{m},{r['objects']},{r['orders']},{r['mean_abs']:.6g},{r['max_abs']:.6g},"
              f"{r['mean_prob_change']:.6g}" for m, r in order.items()]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def report_markdown(rows: Mapping[str, list[Row]], methods: Sequence[str], views: Sequence[int],
                    order: Mapping[str, Mapping] | None = None, title: str = "",
                    notes: Sequence[str] = ()) -> str:
    """The whole ``results/tables.md``: Tables 1 and 2 (at 4 views, or the most evaluated) with
    the paper's numbers, the paper's findings checked (:mod:`mva_tutorial.evaluation.claims`), the
    means against the number of views (IoU, L1, PSNR, SSIM), the
    view-order sensitivity and ``notes`` as a list. ``rows`` maps ``iou``, ``l1x100``,
    ``psnr``, ``ssim`` to rows."""
    from .claims import claims_markdown, paper_claims
    from .paper_numbers import PAPER_IOU, PAPER_L1

    views = sorted(views)
    k = 4 if 4 in views else views[-1]
    md = [f"# {title}", ""] if title else []
    md += [markdown_table(rows["iou"], methods, k, PAPER_IOU, ".3f",
                          f"Table 1: voxel IoU with {k} views (higher is better)"), "",
           markdown_table(rows["l1x100"], methods, k, PAPER_L1, ".2f",
                          f"Table 2: novel-view L1 x100 with {k} views (lower is better)"), "",
           claims_markdown(paper_claims(rows["iou"], rows["l1x100"], k),
                           "The paper's findings at this scale"), ""]
    for metric, fmt, name in (("iou", ".3f", "Mean IoU"), ("l1x100", ".2f", "Mean L1 x100"),
                              ("psnr", ".2f", "Mean PSNR (dB)"), ("ssim", ".3f", "Mean SSIM")):
        md += [views_table(rows[metric], methods, views, fmt, f"{name} against views"), ""]
    if order:
        md += ["**View-order sensitivity** (the same objects and views, shuffled input order)",
               "", order_table(order), ""]
    md += [f"- {n}" for n in notes]
    return "\n".join(md) + "\n"
