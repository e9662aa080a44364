"""The symmetry ablation: which part of ours' lead over identity-only lifting the types explain.

Three methods differ only in the symmetry types f_theta predicts
(:mod:`mva_tutorial.models.methods`): ``ours_nosym`` (identity only: a point per pixel),
``ours_cont`` (the single type ``rot_cont_z``: a ring about z per pixel) and ``ours`` (the paper's
five types and their probabilities). With all three evaluated, ``ours_cont - ours_nosym`` is what
splatting every pixel as a ring gives, and ``ours - ours_cont`` what the five types add on top:
their choice per pixel and whatever training the other types' heads does to the shared network. Only
where ours' probability really moves between types (``analysis.type_shares``) is that second step
the paper's inference of each object's symmetry (section 3.1).

>>> rows = [("ours_nosym", 4, "mean", 0.50), ("ours_cont", 4, "mean", 0.56),
...         ("ours", 4, "mean", 0.57)]
>>> [(r["method"], r["gain_over_identity"]) for r in symmetry_ablation(rows, [])]
[('ours_nosym', 0.0), ('ours_cont', 6.0), ('ours', 7.0)]
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

__all__ = ["ABLATION", "ablation_markdown", "symmetry_ablation"]

Row = tuple[str, int, str, float]

ABLATION: dict[str, str] = {
    "ours_nosym": "identity only (a point per pixel)",
    "ours_cont": "rot_cont_z only (a ring about z per pixel)",
    "ours": "all five types, with their probabilities",
}
"""The three methods of the ablation, in order, and what f_theta predicts in each."""


def symmetry_ablation(iou_rows: Iterable[Row], l1_rows: Iterable[Row], n_views: int = 4
                      ) -> list[dict]:
    """One dict per evaluated method of :data:`ABLATION` (in its order): ``method``,
    ``types`` (what f_theta predicts), ``iou`` and ``l1x100`` (the means at ``n_views`` views,
    None where not evaluated) and ``gain_over_identity`` (IoU points over ``ours_nosym``; None
    without it). Rows are ``(method, views, category, value)``
    (:func:`~mva_tutorial.evaluation.tables.metric_rows`)."""
    iou = {m: v for m, k, c, v in iou_rows if k == n_views and c == "mean"}
    l1 = {m: v for m, k, c, v in l1_rows if k == n_views and c == "mean"}
    base = iou.get("ours_nosym")
    out = []
    for m, types in ABLATION.items():
        if m not in iou and m not in l1:
            continue
        gain = None if base is None or m not in iou else round(100 * (iou[m] - base), 1)
        out.append({"method": m, "types": types, "iou": iou.get(m), "l1x100": l1.get(m),
                    "gain_over_identity": gain})
    return out


def ablation_markdown(records: Sequence[dict], n_views: int = 4) -> str:
    """The ablation as a markdown table and one sentence that splits ours' gain (empty string
    with fewer than two methods)."""
    if len(records) < 2:
        return ""

    def cell(v, fmt):
        return "-" if v is None else format(v, fmt)

    lines = [f"| method | f_theta predicts | IoU, {n_views} views | L1 x100, {n_views} views | "
             "IoU points over identity only |", "|---|---|---|---|---|"]
    for r in records:
        lines.append(f"| {r['method']} | {r['types']} | {cell(r['iou'], '.3f')} | "
                     f"{cell(r['l1x100'], '.2f')} | {cell(r['gain_over_identity'], '+.1f')} |")
    gains = {r["method"]: r["gain_over_identity"] for r in records}
    if None not in (gains.get("ours"), gains.get("ours_cont")):
        ring, total = gains["ours_cont"], gains["ours"]
        lines.append("")
        lines.append(f"Of ours' {total:+.1f} IoU points over identity-only lifting, "
                     f"{ring:+.1f} come with the ring alone (`ours_cont`) and "
                     f"{total - ring:+.1f} with the five types (their choice per pixel and "
                     "what training the other types' heads changes; the type shares say "
                     "whether the probability moves between types at all).")
    return "\n".join(lines)
