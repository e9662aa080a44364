"""The paper's own numbers (Tulsiani, Litany, Qi, Wang, Guibas, "Object-Centric Multi-View
Aggregation", arXiv 2007.10300), printed beside the package's in every results table.

Table 1 of the paper: per-category voxel IoU (x 100 in the paper) on ShapeNet with 4 input
views for 3D-R2N2, DnP, ours without symmetry and ours; Table 2: the L1 error (x 100) of novel
view synthesis with 4 input views. :data:`PAPER_TABLES` holds every figure of both tables as
printed in the paper (``table, metric, method, category, value``, method names as this package
spells them); :data:`PAPER_IOU` (as a fraction, like the package's IoU) and :data:`PAPER_L1`
(x 100, like the package's ``l1x100``) are the same figures by method and category.

The paper's figures are on ShapeNet with 224 x 224 images; the package's are on its procedural
13-category dataset at reduced scale (DESIGN.md section 7): they are printed side by side as a
reference, not as a like-for-like comparison.

>>> PAPER_IOU["ours"]["mean"], PAPER_L1["ours"]["mean"]
(0.645, 3.12)
>>> paper_ranking("iou")
['ours', 'dnp', 'r2n2', 'ours_nosym']
"""

from __future__ import annotations

import csv
import io

from ..data.shapes import CATEGORIES

__all__ = ["METHODS", "NOTE", "PAPER_IOU", "PAPER_L1", "PAPER_NAMES", "paper_ranking",
           "PAPER_SOURCE", "PAPER_TABLES"]

PAPER_SOURCE = "https://arxiv.org/abs/2007.10300"

NOTE = ("paper numbers: Tables 1 and 2 of the paper, on ShapeNet with 224 x 224 images and "
        "4 input views; the package's own are on procedural shapes at reduced scale "
        "(64 x 64 images, 32^3 voxels), so the two sets share a protocol, not a dataset. "
        "ours_cont (rot_cont_z only) is this package's ablation and has no row in the paper.")

#: Tables 1 and 2 of the paper, every figure as printed (IoU and L1 both x 100).
PAPER_TABLES = """\
table,metric,method,category,value
1,iou_x100,r2n2,aero,58.0
1,iou_x100,r2n2,bench,55.0
1,iou_x100,r2n2,cabinet,71.5
1,iou_x100,r2n2,car,79.3
1,iou_x100,r2n2,chair,57.2
1,iou_x100,r2n2,display,51.4
1,iou_x100,r2n2,lamp,46.4
1,iou_x100,r2n2,speaker,65.2
1,iou_x100,r2n2,rifle,61.4
1,iou_x100,r2n2,sofa,67.7
1,iou_x100,r2n2,table,60.0
1,iou_x100,r2n2,phone,70.4
1,iou_x100,r2n2,vessel,59.5
1,iou_x100,r2n2,mean,61.8
1,iou_x100,dnp,aero,57.6
1,iou_x100,dnp,bench,56.1
1,iou_x100,dnp,cabinet,70.7
1,iou_x100,dnp,car,80.1
1,iou_x100,dnp,chair,61.8
1,iou_x100,dnp,display,54.1
1,iou_x100,dnp,lamp,46.4
1,iou_x100,dnp,speaker,66.2
1,iou_x100,dnp,rifle,65.2
1,iou_x100,dnp,sofa,70.5
1,iou_x100,dnp,table,60.1
1,iou_x100,dnp,phone,69.8
1,iou_x100,dnp,vessel,58.8
1,iou_x100,dnp,mean,62.9
1,iou_x100,ours_nosym,aero,55.8
1,iou_x100,ours_nosym,bench,52.0
1,iou_x100,ours_nosym,cabinet,69.5
1,iou_x100,ours_nosym,car,78.7
1,iou_x100,ours_nosym,chair,58.2
1,iou_x100,ours_nosym,display,49.5
1,iou_x100,ours_nosym,lamp,42.3
1,iou_x100,ours_nosym,speaker,64.1
1,iou_x100,ours_nosym,rifle,63.5
1,iou_x100,ours_nosym,sofa,69.2
1,iou_x100,ours_nosym,table,55.4
1,iou_x100,ours_nosym,phone,65.8
1,iou_x100,ours_nosym,vessel,56.5
1,iou_x100,ours_nosym,mean,60.0
1,iou_x100,ours,aero,58.6
1,iou_x100,ours,bench,59.4
1,iou_x100,ours,cabinet,74.0
1,iou_x100,ours,car,80.3
1,iou_x100,ours,chair,62.1
1,iou_x100,ours,display,53.0
1,iou_x100,ours,lamp,49.0
1,iou_x100,ours,speaker,66.6
1,iou_x100,ours,rifle,66.0
1,iou_x100,ours,sofa,72.6
1,iou_x100,ours,table,65.0
1,iou_x100,ours,phone,71.6
1,iou_x100,ours,vessel,60.6
1,iou_x100,ours,mean,64.5
2,l1_x100,r2n2,aero,1.54
2,l1_x100,r2n2,bench,3.40
2,l1_x100,r2n2,cabinet,4.43
2,l1_x100,r2n2,car,4.03
2,l1_x100,r2n2,chair,4.36
2,l1_x100,r2n2,display,4.76
2,l1_x100,r2n2,lamp,2.58
2,l1_x100,r2n2,speaker,5.92
2,l1_x100,r2n2,rifle,1.89
2,l1_x100,r2n2,sofa,3.80
2,l1_x100,r2n2,table,3.85
2,l1_x100,r2n2,phone,4.57
2,l1_x100,r2n2,vessel,2.52
2,l1_x100,r2n2,mean,3.67
2,l1_x100,dnp,aero,1.42
2,l1_x100,dnp,bench,3.12
2,l1_x100,dnp,cabinet,4.13
2,l1_x100,dnp,car,3.47
2,l1_x100,dnp,chair,3.74
2,l1_x100,dnp,display,4.44
2,l1_x100,dnp,lamp,2.40
2,l1_x100,dnp,speaker,5.47
2,l1_x100,dnp,rifle,1.61
2,l1_x100,dnp,sofa,3.21
2,l1_x100,dnp,table,3.68
2,l1_x100,dnp,phone,3.86
2,l1_x100,dnp,vessel,2.40
2,l1_x100,dnp,mean,3.30
2,l1_x100,ours_nosym,aero,1.44
2,l1_x100,ours_nosym,bench,3.30
2,l1_x100,ours_nosym,cabinet,3.77
2,l1_x100,ours_nosym,car,3.43
2,l1_x100,ours_nosym,chair,3.86
2,l1_x100,ours_nosym,display,4.40
2,l1_x100,ours_nosym,lamp,2.63
2,l1_x100,ours_nosym,speaker,5.44
2,l1_x100,ours_nosym,rifle,1.65
2,l1_x100,ours_nosym,sofa,3.15
2,l1_x100,ours_nosym,table,3.94
2,l1_x100,ours_nosym,phone,3.79
2,l1_x100,ours_nosym,vessel,2.44
2,l1_x100,ours_nosym,mean,3.33
2,l1_x100,ours,aero,1.41
2,l1_x100,ours,bench,2.87
2,l1_x100,ours,cabinet,3.61
2,l1_x100,ours,car,3.19
2,l1_x100,ours,chair,3.63
2,l1_x100,ours,display,4.25
2,l1_x100,ours,lamp,2.28
2,l1_x100,ours,speaker,5.27
2,l1_x100,ours,rifle,1.58
2,l1_x100,ours,sofa,2.98
2,l1_x100,ours,table,3.13
2,l1_x100,ours,phone,4.06
2,l1_x100,ours,vessel,2.29
2,l1_x100,ours,mean,3.12
"""

METHODS = ("r2n2", "dnp", "ours_nosym", "ours")
"""The paper's four methods, in the order of its tables."""


def _read(metric: str, scale: float) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {m: {} for m in METHODS}
    for r in csv.DictReader(io.StringIO(PAPER_TABLES)):
        if r["metric"] == metric:
            out[r["method"]][r["category"]] = round(float(r["value"]) * scale, 6)
    for m, row in out.items():  # every category and the mean, in the package's column order
        missing = [c for c in (*CATEGORIES, "mean") if c not in row]
        assert not missing, (metric, m, missing)
        out[m] = {c: row[c] for c in (*CATEGORIES, "mean")}
    return out


PAPER_IOU: dict[str, dict[str, float]] = _read("iou_x100", 0.01)
"""Table 1: voxel IoU with 4 views, as a fraction (the paper prints it x 100)."""

PAPER_L1: dict[str, dict[str, float]] = _read("l1_x100", 1.0)
"""Table 2: novel-view L1 x 100 with 4 views."""

PAPER_NAMES = {"ours": "Ours", "ours_nosym": "Ours w/o symmetry", "dnp": "DnP",
               "r2n2": "3D-R2N2"}
"""How the paper names each method in its tables."""


def paper_ranking(metric: str = "iou") -> list[str]:
    """The paper's methods from best to worst by mean ``metric`` (``"iou"``: higher is better,
    ``"l1"``: lower is better)."""
    if metric not in ("iou", "l1"):
        raise ValueError(f"metric must be 'iou' or 'l1', got {metric!r}")
    table = PAPER_IOU if metric == "iou" else PAPER_L1
    return sorted(table, key=lambda m: -table[m]["mean"] if metric == "iou" else table[m]["mean"])
