"""The view-count widget of notebook 04: aggregate 1 to 5 views and watch the coverage change.

:func:`draw_aggregation` is the pure drawing function (one figure, one number);
:func:`view_count_explorer` wires it to an ``IntSlider`` "views" and a ``Checkbox``
"apply symmetry" with ``ipywidgets.interactive_output`` and shows the coverage in a ``Label``
whose text starts with ``"coverage"``. The measurement itself lives in
:mod:`mva_tutorial.ops.coverage`.

Convention
----------
Grids are drawn in the canonical cube ``[-0.5, 0.5]^3`` (z up, front +x), one marker per cell
centre ``-0.5 + (i + 0.5) / R``; the matplotlib ``voxels`` drawing of a 32^3 grid takes seconds,
a scatter of cell centres a fraction of one, which keeps the slider responsive.
"""

from __future__ import annotations

from collections.abc import Mapping

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
import torch

from ..ops.coverage import aggregate_ground_truth
from ..ops.grid import cell_centers_1d
from ..ops.input_checks import check_positive_int
from .figures import set_axes_equal

__all__ = ["coverage_text", "draw_aggregation", "draw_method_comparison", "iou_text",
           "method_comparison_explorer", "method_predictions", "plot_evidence_cells",
           "view_count_explorer"]


def plot_evidence_cells(ax, result: Mapping, show_missing: bool = True, size: float = 14.0):
    """Draw an aggregated grid as coloured cell centres on a 3D axis.

    Args:
        ax: a matplotlib 3D axis.
        result: a dict of :func:`mva_tutorial.ops.coverage.aggregate_ground_truth` (uses
            ``V_bar (3, R, R, R)``, ``evidence``, ``surface`` bool ``(R, R, R)``).
        show_missing: also mark the surface cells that received no evidence (small grey dots).
        size: marker size of an evidence cell.

    Every cell with evidence is drawn with its mean colour ``V_bar``; cells are indexed
    ``[i, j, k]`` = (x, y, z) and drawn at their centres.
    """
    v_bar, ev, surf = (np.asarray(result[k]) for k in ("V_bar", "evidence", "surface"))
    r = ev.shape[0]
    if v_bar.shape != (3, r, r, r) or surf.shape != ev.shape:
        raise ValueError(f"result must hold V_bar (3, R, R, R) and evidence/surface (R, R, R), "
                         f"got {v_bar.shape}, {ev.shape}, {surf.shape}")
    centre = cell_centers_1d(r, torch.float64).numpy()  # (R,)
    if show_missing:
        i, j, k = np.nonzero(surf & ~ev)
        ax.scatter(centre[i], centre[j], centre[k], s=size / 5, c="0.75", alpha=0.6,
                   depthshade=False, label="surface, no evidence")
    i, j, k = np.nonzero(ev)
    colors = np.clip(v_bar[:, i, j, k].T, 0.0, 1.0)
    ax.scatter(centre[i], centre[j], centre[k], s=size, c=colors, marker="s", alpha=0.9,
               depthshade=False, edgecolors="none", label="evidence (mean colour)")
    set_axes_equal(ax)
    ax.view_init(elev=25, azim=35)
    return ax


def coverage_text(coverage: float, n_views: int, use_symmetry: bool) -> str:
    """The label text, e.g. ``"coverage: 83.1 % of surface cells (4 views, symmetry off)"``."""
    s = "view" if n_views == 1 else "views"
    return (f"coverage: {100 * coverage:.1f} % of surface cells ({n_views} {s}, "
            f"symmetry {'on' if use_symmetry else 'off'})")


def draw_aggregation(item: Mapping, n_views: int, use_symmetry: bool = False, ax=None,
                     n_cont: int = 16):
    """Aggregate the first ``n_views`` views of ``item`` and draw the coloured grid.

    Args:
        item: an :class:`mva_tutorial.data.MVADataset` item (``nocs``, ``rgb``, ``mask``
            ``(K, ., H, W)``, ``occupancy (R, R, R)``, ``symmetry``) with at least ``n_views``
            views.
        n_views: how many views to aggregate (1 to K).
        use_symmetry: lift to the object's true symmetry closure instead of the identity.
        ax: a 3D axis to draw on (default: a new 4.5 x 4.5 inch figure).
        n_cont: closure samples of ``rot_cont_z``.

    Returns:
        ``(fig, coverage)``: the figure and the fraction of surface cells with evidence
        (:func:`mva_tutorial.ops.coverage.surface_coverage`).
    """
    result = aggregate_ground_truth(item, n_views, use_symmetry, n_cont)
    if ax is None:
        fig = plt.figure(figsize=(4.5, 4.5))
        ax = fig.add_subplot(projection="3d")
    elif not hasattr(ax, "get_zlim"):
        raise TypeError("ax must be a 3D axis (fig.add_subplot(projection='3d'))")
    fig = ax.figure
    plot_evidence_cells(ax, result)
    sym = f"closure {result['symmetry']}" if use_symmetry else "no symmetry"
    ax.set_title(f"{item.get('object_id', 'object')}: {result['n_views']} of "
                 f"{len(item['nocs'])} views, {sym}\ncoverage {100 * result['coverage']:.1f} %",
                 fontsize=9)
    return fig, result["coverage"]


def _in_ipython() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:  # pragma: no cover - ipywidgets depends on IPython
        return False
    return get_ipython() is not None


def view_count_explorer(item: Mapping, n_views: int = 4, use_symmetry: bool = False,
                        n_cont: int = 16) -> widgets.VBox:
    """A slider "views" (1 to K) and a checkbox "apply symmetry" that redraw the aggregation.

    Built with ``ipywidgets.interactive_output``, so the first drawing happens on construction
    (also under nbval, without a browser). Layout: ``VBox([HBox([slider, checkbox]), label,
    output])``; the label's text is :func:`coverage_text` (starts with ``"coverage"``).

    Returns:
        The ``VBox``. Its attributes ``slider``, ``checkbox``, ``label``, ``output`` are the
        parts, and ``state`` is a dict updated by every redraw: ``n_views``, ``use_symmetry``,
        ``coverage``, ``draws`` (how many redraws ran).
    """
    if not isinstance(item, Mapping) or "nocs" not in item:
        raise ValueError("item must be an MVADataset item (a dict with 'nocs', 'rgb', 'mask', "
                         "'occupancy' and 'symmetry')")
    k = len(item["nocs"])
    check_positive_int(n_views, "n_views", maximum=k)
    aggregate_ground_truth(item, 1, use_symmetry, n_cont)  # validate the item before any widget
    slider = widgets.IntSlider(value=n_views, min=1, max=k, step=1, description="views",
                               continuous_update=False)
    checkbox = widgets.Checkbox(value=use_symmetry, description="apply symmetry")
    label = widgets.Label(value="coverage: (not drawn yet)")
    state = {"n_views": None, "use_symmetry": None, "coverage": None, "draws": 0}

    def redraw(views: int, apply_symmetry: bool) -> None:
        fig, cov = draw_aggregation(item, views, apply_symmetry, n_cont=n_cont)
        label.value = coverage_text(cov, views, apply_symmetry)
        state.update(n_views=views, use_symmetry=apply_symmetry, coverage=cov,
                     draws=state["draws"] + 1)
        if _in_ipython():
            from IPython.display import display

            display(fig)
        plt.close(fig)

    output = widgets.interactive_output(redraw, {"views": slider, "apply_symmetry": checkbox})
    box = widgets.VBox([widgets.HBox([slider, checkbox]), label, output])
    box.slider, box.checkbox, box.label, box.output, box.state = (slider, checkbox, label,
                                                                  output, state)
    return box


# --- notebook 08: the methods side by side ------------------------------------------------


def _surface_cells(occ: np.ndarray) -> np.ndarray:
    """Occupied cells with at least one empty 6-neighbour (what a drawing of the grid shows)."""
    p = np.pad(occ, 1)
    inner = np.ones_like(occ)
    for axis in range(3):
        for shift in (-1, 1):
            inner &= np.roll(p, shift, axis)[1:-1, 1:-1, 1:-1]
    return occ & ~inner


def method_predictions(models: Mapping, item: Mapping, n_views: int, novel: int = 0) -> dict:
    """Each model's prediction from the first ``n_views`` input views of one object.

    Args:
        models: ``{name: model}`` (any methods of :data:`mva_tutorial.models.methods.METHODS`).
        item: an :class:`mva_tutorial.data.MVADataset` item (``rgb (K, 3, H, W)``, ``mask``,
            ``K (3, 3)``, ``novel_cam2world (K', 4, 4)``, ``occupancy (R, R, R)``).
        n_views: how many input views (1 to K).
        novel: which novel view to render.

    Returns ``{name: {"probs": (R, R, R), "voxels": (R, R, R) bool (at the model's threshold),
    "iou": float, "view": (H, W, 3)}}`` (numpy).
    """
    import torch

    from ..ops.metrics import iou

    rgb, mask = item["rgb"][None, :n_views], item["mask"][None, :n_views]
    out = {}
    with torch.no_grad():
        for name, model in models.items():
            model.eval()
            res = model(rgb, mask)
            probs = torch.sigmoid(res["occupancy_logits"][:, 0])  # (1, R, R, R)
            vox = probs >= model.threshold
            view = model.render(res["volume"], item["K"][None],
                                item["novel_cam2world"][None, novel:novel + 1])[0, 0]
            out[name] = {"probs": probs[0].numpy(), "voxels": vox[0].numpy(),
                         "iou": float(iou(vox, item["occupancy"][None])[0]),
                         "view": view.clamp(0, 1).permute(1, 2, 0).numpy()}
    return out


def iou_text(ious: Mapping[str, float], n_views: int) -> str:
    """The label text, e.g. ``"IoU (4 views): ours 0.612 | r2n2 0.551"``."""
    s = "view" if n_views == 1 else "views"
    return f"IoU ({n_views} {s}): " + " | ".join(f"{m} {v:.3f}" for m, v in ious.items())


def _draw_cells(ax, occ: np.ndarray, color: str) -> None:
    r = occ.shape[0]
    centre = cell_centers_1d(r, torch.float64).numpy()  # (R,)
    i, j, k = np.nonzero(_surface_cells(occ))
    ax.scatter(centre[i], centre[j], centre[k], s=4, color=color, marker="s", alpha=0.8,
               depthshade=True, edgecolors="none")
    set_axes_equal(ax)
    ax.view_init(elev=20, azim=-60)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_ticks([])
        axis.set_label_text("")


def draw_method_comparison(models: Mapping, item: Mapping, n_views: int, novel: int = 0,
                           predictions: Mapping | None = None, size: float = 2.4):
    """One row per method (reconstruction as surface voxels at its threshold, and the rendered
    novel view), below a row with the ground truth. Returns ``(fig, predictions)``
    (:func:`method_predictions`'s dict, computed unless given)."""
    preds = dict(predictions) if predictions is not None else method_predictions(
        models, item, n_views, novel)
    rows = 1 + len(preds)
    fig = plt.figure(figsize=(2 * size, rows * size * 0.95))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ax = fig.add_subplot(rows, 2, 1, projection="3d")
    _draw_cells(ax, np.asarray(item["occupancy"]).astype(bool), "0.4")
    ax.set_title(f"ground truth ({item.get('category', '')})", fontsize=8)
    ax = fig.add_subplot(rows, 2, 2)
    ax.imshow(np.asarray(item["novel_rgb"][novel].permute(1, 2, 0)))
    ax.set_title(f"true novel view {novel}", fontsize=8)
    ax.axis("off")
    for r, (name, p) in enumerate(preds.items(), start=1):
        ax = fig.add_subplot(rows, 2, 2 * r + 1, projection="3d")
        _draw_cells(ax, p["voxels"], colors[r % len(colors)])
        ax.set_title(f"{name}: IoU {p['iou']:.3f}", fontsize=8)
        ax = fig.add_subplot(rows, 2, 2 * r + 2)
        ax.imshow(p["view"])
        ax.set_title(f"{name}: rendered ({n_views} views)", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig, preds


def method_comparison_explorer(models: Mapping, item: Mapping, n_views: int = 4,
                               novel: int = 0) -> widgets.VBox:
    """A slider "views" (1 to 5) that redraws every method's reconstruction and one novel view
    of one test object (:func:`draw_method_comparison`).

    Built with ``ipywidgets.interactive_output`` (drawn on construction, also under nbval).
    Layout: ``VBox([slider, label, output])``; the label's text is :func:`iou_text` (starts with
    ``"IoU"``). Predictions are cached per number of views.

    Returns:
        The ``VBox``, with attributes ``slider``, ``label``, ``output`` and ``state`` (a dict
        updated by every redraw: ``n_views``, ``ious``, ``draws``).
    """
    if not isinstance(models, Mapping) or not models:
        raise ValueError("models must be a non-empty dict {name: model} (load them with "
                         "mva_tutorial.evaluation.evaluate.load_models)")
    k = min(5, len(item["rgb"]))
    check_positive_int(n_views, "n_views", maximum=k)
    if not 0 <= novel < len(item["novel_cam2world"]):
        raise ValueError(f"novel must be in 0..{len(item['novel_cam2world']) - 1}, got {novel}")
    slider = widgets.IntSlider(value=n_views, min=1, max=k, step=1, description="views",
                               continuous_update=False)
    label = widgets.Label(value="IoU: (not drawn yet)")
    state = {"n_views": None, "ious": None, "draws": 0}
    cache: dict[int, dict] = {}

    def redraw(views: int) -> None:
        if views not in cache:
            cache[views] = method_predictions(models, item, views, novel)
        fig, preds = draw_method_comparison(models, item, views, novel, cache[views])
        ious = {m: p["iou"] for m, p in preds.items()}
        label.value = iou_text(ious, views)
        state.update(n_views=views, ious=ious, draws=state["draws"] + 1)
        if _in_ipython():
            from IPython.display import display

            display(fig)
        plt.close(fig)

    output = widgets.interactive_output(redraw, {"views": slider})
    box = widgets.VBox([slider, label, output])
    box.slider, box.label, box.output, box.state = slider, label, output, state
    return box
