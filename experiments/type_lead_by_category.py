"""How much of ours' lead over ``ours_cont`` comes from choosing another type than the circle.

Reads the test IoU per category at 4 views from ``docs/results/iou.csv`` (written by
``python -m mva_tutorial reproduce``) and the type audit of the shipped ``ours`` on the
validation split (``python -m mva_tutorial types``), and prints, per category, ours'
largest-share type and ``ours - ours_cont``, then the mean lead over the categories where ours
puts its largest share on another type than ``rot_cont_z`` and over those where it keeps the
circle (where ours and ours_cont splat the same kind of ring)::

    python experiments/type_lead_by_category.py > experiments/type_lead_by_category.log

The first line names the commit it ran at.
"""

from __future__ import annotations

import csv
from pathlib import Path

from mva_tutorial.evaluation.type_report import report_checkpoint
from mva_tutorial.paths import checkpoint_dir, source_commit

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    print(f"commit {source_commit()}")
    iou = {}
    with open(ROOT / "docs" / "results" / "iou.csv") as f:
        for row in csv.DictReader(f):
            if row["views"] == "4":
                iou[(row["method"], row["category"])] = float(row["iou"])
    report = report_checkpoint(checkpoint_dir() / "ours.pt", "val")
    groups: dict[bool, list[float]] = {True: [], False: []}
    print(f"{'category':10s} {'largest share':>14s} {'share':>6s} {'ours - ours_cont':>17s}")
    for cat, c in report.categories.items():
        lead = iou[("ours", cat)] - iou[("ours_cont", cat)]
        other = c["largest"] != "rot_cont_z"
        groups[other].append(lead)
        print(f"{cat:10s} {c['largest']:>14s} {c['share'][c['largest']]:6.3f} {lead * 100:+17.1f}")
    for other, name in ((True, "another type"), (False, "the circle")):
        v = groups[other]
        mean = f"{sum(v) / len(v) * 100:+.1f} points" if v else "-"
        print(f"largest share on {name}: {len(v)} categories, mean lead {mean}")
    print(f"all 13: {sum(groups[True] + groups[False]) / 13 * 100:+.1f} points "
          f"(mean IoU {iou[('ours', 'mean')]:.3f} against {iou[('ours_cont', 'mean')]:.3f})")


if __name__ == "__main__":
    main()
