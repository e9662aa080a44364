"""Aggregation before any learning: lift ground-truth NOCS and measure how much surface it covers.

A perfect coordinate network would output, for every foreground pixel, the true canonical
coordinate of the surface point it sees: exactly the dataset's NOCS image minus 0.5. Lifting
those coordinates with :func:`mva_tutorial.ops.splat.lift` and averaging the views with
:func:`mva_tutorial.ops.splat.aggregate` (eqs. 3 to 5) shows what aggregation can achieve before
anything is learned, and how much of the object a few views leave unseen. Lifting each coordinate
to its whole symmetry closure (the object's *true* symmetry, recorded by the dataset for analysis
only) places the same evidence at the symmetric copies of every seen point, which fills in
regions that no view saw: the paper's core claim, measured here.

Measurement
-----------
*Surface cells* (:func:`surface_cells`) are the occupied cells with at least one empty
6-neighbour (the outside of the grid counts as empty). The dataset's occupancy includes the
filled interior, which no image can ever see, so coverage is measured against the surface shell.

A cell *received evidence* when its view-summed weight ``W_bar`` exceeds :data:`EVIDENCE_EPS`
(0.05, in units of one lifted point's weight: a pixel of the identity lift contributes a total
weight of 1, spread trilinearly over up to 8 cells). *Coverage* is the fraction of surface cells
that received evidence. The trilinear splat spreads each point over the 8 cells around it, so
part of the weight of a point on the surface always lands in the empty cells just outside; the
fraction of evidence outside the occupied cells (:func:`evidence_outside`) reports it. With
``dilate=1`` it counts only evidence more than one cell away from the shape, which is zero for
correct ground-truth coordinates (a check of the conventions and of the recorded symmetry).

Items are those of :class:`mva_tutorial.data.MVADataset`: ``nocs (K, 3, H, W)`` in [0, 1],
``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``, ``occupancy (R, R, R)`` and the string ``symmetry``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from scipy import ndimage

from .input_checks import check_finite, check_floating, check_positive_int, check_shape
from .splat import aggregate, lift
from .symmetry import KNOWN_TYPES

__all__ = ["aggregate_ground_truth", "coverage_curve", "EVIDENCE_EPS", "evidence_outside",
           "ground_truth_lift", "surface_cells", "surface_coverage"]

EVIDENCE_EPS = 0.05
"""``W_bar`` above this counts as evidence (units: the weight of one lifted point)."""

_SIX = ndimage.generate_binary_structure(3, 1)  # the 6-neighbourhood (and the cell itself)
_TWENTY_SIX = ndimage.generate_binary_structure(3, 3)  # faces, edges and corners


def _as_grid(x, name: str, dtype=None) -> np.ndarray:
    a = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
    if a.ndim != 3 or len(set(a.shape)) != 1:
        raise ValueError(f"{name} must be a cubic grid (R, R, R), got shape {a.shape}")
    return a.astype(dtype) if dtype is not None else a


def _as_weights(w_bar) -> np.ndarray:
    """``W_bar`` as ``(R, R, R)`` float64: also accepts the ``(1, R, R, R)`` channel layout."""
    a = w_bar.detach().cpu().numpy() if isinstance(w_bar, torch.Tensor) else np.asarray(w_bar)
    if a.ndim == 4 and a.shape[0] == 1:
        a = a[0]
    a = _as_grid(a, "W_bar", np.float64)
    if not np.isfinite(a).all():
        raise ValueError("W_bar contains NaN or inf; check the lifted coordinates")
    return a


def surface_cells(occupancy) -> np.ndarray:
    """The surface shell of a bool occupancy ``(R, R, R)`` -> bool ``(R, R, R)``.

    A cell is a surface cell when it is occupied and at least one of its 6 face neighbours is
    empty; cells on the border of the grid count as having an empty neighbour outside.

    Convention: the grid is indexed ``[i, j, k]`` = (x, y, z) as everywhere in the package.
    """
    occ = _as_grid(occupancy, "occupancy").astype(bool)
    interior = ndimage.binary_erosion(occ, structure=_SIX, border_value=0)
    return occ & ~interior


def surface_coverage(w_bar, occupancy, eps: float = EVIDENCE_EPS) -> float:
    """Fraction of the surface cells of ``occupancy (R, R, R)`` where ``W_bar > eps``.

    Args:
        w_bar: ``(R, R, R)`` or ``(1, R, R, R)`` view-summed weights (numpy or torch).
        occupancy: bool ``(R, R, R)`` ground truth (filled shape).
        eps: the evidence threshold (default :data:`EVIDENCE_EPS`).

    Returns:
        A float in [0, 1]; 0 when the occupancy is empty.
    """
    w = _as_weights(w_bar)
    surf = surface_cells(occupancy)
    if surf.shape != w.shape:
        raise ValueError(f"W_bar {w.shape} and occupancy {surf.shape} must have the same grid")
    if not eps >= 0:
        raise ValueError(f"eps must be >= 0, got {eps!r}")
    n = int(surf.sum())
    return float((w[surf] > eps).sum() / n) if n else 0.0


def evidence_outside(w_bar, occupancy, dilate: int = 0) -> float:
    """Fraction of the total evidence ``sum W_bar`` that lies outside the occupied cells.

    ``dilate`` grows the occupancy by that many cells first, in 26-neighbourhood steps (faces,
    edges and corners: the trilinear spread of a point reaches the 8 cells around it, which
    include the diagonal neighbours of the cell holding it). With ``dilate=1`` only evidence
    more than one cell away from the shape counts, which correct surface points never produce.
    Returns 0 when there is no evidence at all.
    """
    w = _as_weights(w_bar)
    occ = _as_grid(occupancy, "occupancy").astype(bool)
    if occ.shape != w.shape:
        raise ValueError(f"W_bar {w.shape} and occupancy {occ.shape} must have the same grid")
    dilate = check_positive_int(dilate, "dilate", minimum=0)
    if dilate:
        occ = ndimage.binary_dilation(occ, structure=_TWENTY_SIX, iterations=dilate)
    total = w.sum()
    return float(w[~occ].sum() / total) if total > 0 else 0.0


def _check_item(item) -> dict:
    if not isinstance(item, Mapping):
        raise TypeError(f"item must be a dict (an MVADataset item), got {type(item).__name__}")
    missing = [k for k in ("nocs", "rgb", "mask", "occupancy", "symmetry") if k not in item]
    if missing:
        raise ValueError(f"item lacks {missing}; pass an item of mva_tutorial.data.MVADataset")
    nocs, rgb, mask, occ = (torch.as_tensor(item[k]) for k in ("nocs", "rgb", "mask", "occupancy"))
    sizes = check_shape(nocs, "item['nocs']", ("K", 3, "H", "W"))
    check_shape(rgb, "item['rgb']", ("K", 3, "H", "W"), sizes)
    check_shape(mask, "item['mask']", ("K", 1, "H", "W"), sizes)
    check_shape(occ, "item['occupancy']", ("R", "R", "R"))
    for x, name in ((nocs, "item['nocs']"), (rgb, "item['rgb']")):
        check_floating(x, name)
        check_finite(x, name)
    return {"nocs": nocs, "rgb": rgb, "mask": mask, "occupancy": occ,
            "symmetry": str(item["symmetry"])}


def _lift_type(symmetry: str, use_symmetry: bool) -> str:
    if not use_symmetry:
        return "identity"
    if symmetry not in KNOWN_TYPES:
        raise ValueError(f"the item's symmetry {symmetry!r} is not one of {KNOWN_TYPES} (ShapeNet "
                         "objects record 'unknown'); use use_symmetry=False for it")
    return symmetry


def ground_truth_lift(item: Mapping, use_symmetry: bool = False,
                      n_cont: int = 16) -> tuple[torch.Tensor, torch.Tensor]:
    """Lift every view of ``item`` with its ground-truth NOCS and its RGB as features.

    Coordinates are ``NOCS - 0.5`` with one type (G = 1) of probability 1: ``("identity",)``,
    or with ``use_symmetry`` the object's recorded type ``(item["symmetry"],)``, whose closure
    places every pixel's colour at all the symmetric copies of its point.

    Returns:
        ``V_k (K, 3, R, R, R)`` and ``W_k (K, 1, R, R, R)`` (float32, from
        :func:`mva_tutorial.ops.splat.lift`), R taken from the occupancy grid.
    """
    it = _check_item(item)
    sym = _lift_type(it["symmetry"], use_symmetry)
    nocs = it["nocs"].float()
    k, _, h, w = nocs.shape
    coords = (nocs - 0.5)[None, :, None]  # (1, K, G=1, 3, H, W)
    probs = torch.ones(1, k, 1, h, w)
    v_k, w_k = lift(coords, probs, it["rgb"].float()[None], it["mask"][None],
                    it["occupancy"].shape[0], n_cont=n_cont, types=(sym,))
    return v_k[0], w_k[0]


def aggregate_ground_truth(item: Mapping, n_views: int, use_symmetry: bool = False,
                           n_cont: int = 16, eps: float = EVIDENCE_EPS) -> dict:
    """Aggregate the first ``n_views`` views of ``item`` (ground-truth NOCS, RGB features).

    Returns a dict:
        ``V_bar`` float32 ``(3, R, R, R)`` the mean colour per cell (eq. 5; 0 where unseen),
        ``W_bar`` float32 ``(R, R, R)`` the evidence, ``evidence`` bool ``(R, R, R)``
        (``W_bar > eps``), ``surface`` bool ``(R, R, R)`` (:func:`surface_cells`),
        ``occupancy`` bool ``(R, R, R)``, ``coverage`` (:func:`surface_coverage`), ``outside``
        (:func:`evidence_outside`), ``n_views`` and ``symmetry`` (the type lifted with:
        ``"identity"`` or the item's). Arrays are numpy, indexed ``[..., i, j, k]`` = (x, y, z).
    """
    it = _check_item(item)
    n = check_positive_int(n_views, "n_views (the item's views)", maximum=it["nocs"].shape[0])
    sub = dict(it, nocs=it["nocs"][:n], rgb=it["rgb"][:n], mask=it["mask"][:n])
    v_k, w_k = ground_truth_lift(sub, use_symmetry, n_cont)
    v_bar, w_bar = aggregate(v_k[None], w_k[None])  # (1, 3, R, R, R), (1, 1, R, R, R)
    w_np = w_bar[0, 0].numpy()
    occ = it["occupancy"].numpy().astype(bool)
    return {"V_bar": v_bar[0].numpy(), "W_bar": w_np, "evidence": w_np > eps,
            "surface": surface_cells(occ), "occupancy": occ,
            "coverage": surface_coverage(w_np, occ, eps), "outside": evidence_outside(w_np, occ),
            "n_views": n, "symmetry": _lift_type(it["symmetry"], use_symmetry)}


def coverage_curve(items: Sequence[Mapping], use_symmetry: bool = False,
                   max_views: int | None = None, n_cont: int = 16,
                   eps: float = EVIDENCE_EPS) -> dict[str, np.ndarray]:
    """Coverage of 1, 2, ..., V views for each of N items (the first n views of each).

    Every item is lifted once; the running sum over its views gives ``W_bar`` for every view
    count, so the curve costs one lift per item. ``max_views`` defaults to the fewest views any
    item has.

    Returns:
        ``coverage (N, V)``, ``outside (N, V)`` (:func:`evidence_outside`), ``outside_far (N, V)``
        (``dilate=1``) and ``views (V,)`` = 1..V.
    """
    if len(items) == 0:
        raise ValueError("items is empty; pass at least one MVADataset item")
    k_min = min(_check_item(it)["nocs"].shape[0] for it in items)
    v = (k_min if max_views is None
         else check_positive_int(max_views, "max_views (the items' views)", maximum=k_min))
    cov, out, far = (np.zeros((len(items), v)) for _ in range(3))
    for i, item in enumerate(items):
        _, w_k = ground_truth_lift(item, use_symmetry, n_cont)
        w_cum = w_k[:v, 0].cumsum(0).numpy()  # (V, R, R, R): W_bar of the first n views
        occ = torch.as_tensor(item["occupancy"]).numpy().astype(bool)
        for n in range(v):
            cov[i, n] = surface_coverage(w_cum[n], occ, eps)
            out[i, n] = evidence_outside(w_cum[n], occ)
            far[i, n] = evidence_outside(w_cum[n], occ, dilate=1)
    return {"coverage": cov, "outside": out, "outside_far": far, "views": np.arange(1, v + 1)}
