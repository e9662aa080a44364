"""What the aggregate representation uses: the paper's representation analysis.

- :func:`input_saliency`: back-propagate the sum of a region of a rendered novel view to the
  input images; the gradient magnitude per input pixel shows which pixels of which views the
  rendered region depends on most (:func:`plot_saliency` draws it).
- :func:`closest_coordinate_matches`: for a query pixel of one view, the pixels of the other
  views whose predicted symmetry-aware coordinates are closest, the distance being the one
  between the two closures (:func:`closure_distance`; :func:`plot_coordinate_matches`).
- Per-type probability maps (the paper's appendix figure): :func:`mva_tutorial.evaluation.analysis.
  plot_type_maps`.

Convention: one object at a time, ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``; pixels are
``(row, col)`` with row 0 at the top of the image; coordinates are centred canonical ones
(DESIGN.md section 1). Ours detaches the coordinates and probabilities before the splat by
default (the paper's decoupling), so the saliency reaches the images only through the
per-pixel features (and, for DnP, likewise not through its depth and pose).
"""

from __future__ import annotations

import contextlib

import numpy as np
import torch

from ..ops.input_checks import check_shape
from ..ops.symmetry import closure, min_closure_distance

__all__ = ["closest_coordinate_matches", "closure_distance", "closure_distance_reference",
           "input_saliency", "plot_coordinate_matches", "plot_saliency", "predicted_coordinates",
           "region_gradient", "region_mask", "top_pixels"]


@contextlib.contextmanager
def _eval_mode(model):
    """Evaluate ``model`` in eval mode and give it back in the mode it came in."""
    was_training = model.training
    model.eval()
    try:
        yield
    finally:
        model.train(was_training)


def _check_object(rgb: torch.Tensor, mask: torch.Tensor) -> dict:
    sizes = check_shape(rgb, "rgb", ("K", 3, "H", "W"))
    check_shape(mask, "mask", ("K", 1, "H", "W"), sizes)
    return sizes


def region_mask(region, height: int, width: int) -> torch.Tensor:
    """A float ``(H, W)`` mask from ``region``: ``(row0, row1, col0, col1)`` (half-open pixel
    ranges) or a bool / float array ``(H, W)``."""
    if isinstance(region, (tuple, list)) and len(region) == 4:
        r0, r1, c0, c1 = (int(v) for v in region)
        if not (0 <= r0 < r1 <= height and 0 <= c0 < c1 <= width):
            raise ValueError(f"region {tuple(region)} must satisfy 0 <= row0 < row1 <= {height} "
                             f"and 0 <= col0 < col1 <= {width}")
        m = torch.zeros(height, width)
        m[r0:r1, c0:c1] = 1.0
        return m
    m = torch.as_tensor(np.asarray(region), dtype=torch.float32)
    if m.shape != (height, width):
        raise ValueError(f"region must be (row0, row1, col0, col1) or an array ({height}, "
                         f"{width}), got shape {tuple(m.shape)}")
    if float(m.sum()) <= 0:
        raise ValueError("region selects no pixel")
    return m


def region_gradient(model, rgb: torch.Tensor, mask: torch.Tensor, K: torch.Tensor,
                    cam2world: torch.Tensor, region) -> torch.Tensor:
    """d(sum of the rendered region) / d(input images): ``(K, 3, H, W)``.

    Args:
        model: any method of :data:`mva_tutorial.models.methods.METHODS`.
        rgb: ``(K, 3, H, W)`` input images of one object; ``mask``: ``(K, 1, H, W)``.
        K: ``(3, 3)`` intrinsics of the query camera; ``cam2world``: ``(4, 4)`` its pose.
        region: pixels of the rendered view, see :func:`region_mask`.

    The sum runs over the colour channels of the region. The model's parameters get no
    gradient (``torch.autograd.grad`` on the images only).
    """
    _check_object(rgb, mask)
    check_shape(K, "K", (3, 3))
    check_shape(cam2world, "cam2world", (4, 4))
    x = rgb.detach().clone().requires_grad_(True)
    with _eval_mode(model), torch.enable_grad():
        out = model(x[None], mask[None])
        img = model.render(out["volume"], K[None].to(x), cam2world[None, None].to(x))[0, 0]
        rm = region_mask(region, img.shape[-2], img.shape[-1]).to(img)
        (grad,) = torch.autograd.grad((img * rm).sum(), x)
    return grad


def input_saliency(model, rgb: torch.Tensor, mask: torch.Tensor, K: torch.Tensor,
                   cam2world: torch.Tensor, region) -> np.ndarray:
    """Gradient magnitude ``(K, H, W)`` (numpy): the sum over colour channels of
    ``|d(rendered region) / d(input pixel)|`` (:func:`region_gradient`)."""
    return region_gradient(model, rgb, mask, K, cam2world, region).abs().sum(1).cpu().numpy()


def top_pixels(saliency: np.ndarray, n: int = 50) -> np.ndarray:
    """The ``n`` most influential pixels of a saliency ``(K, H, W)``: ``(n, 3)`` int array of
    ``(view, row, col)``, largest first."""
    s = np.asarray(saliency)
    if s.ndim != 3:
        raise ValueError(f"saliency must be (K, H, W), got shape {s.shape}")
    flat = np.argsort(s.ravel())[::-1][:n]
    return np.stack(np.unravel_index(flat, s.shape), 1)


def _types_of(model) -> tuple[str, ...]:
    types = getattr(model, "types", None)
    return tuple(types if types is not None else model.config.types)


@torch.no_grad()
def predicted_coordinates(model, rgb: torch.Tensor, mask: torch.Tensor) -> dict:
    """The coordinate of the most probable symmetry type of every pixel of one object.

    Returns ``coords (K, 3, H, W)`` (centred canonical), ``type_index (K, H, W)`` (into
    ``types``) and ``types``. ``ValueError`` for a model without per-pixel coordinates (3D-R2N2).
    """
    _check_object(rgb, mask)
    with _eval_mode(model):
        out = model(rgb[None], mask[None])
    if "coords" not in out or "probs" not in out:
        raise ValueError(f"{type(model).__name__} predicts no per-pixel coordinates (only ours, "
                         "ours_nosym and dnp do)")
    coords, probs = out["coords"][0], out["probs"][0]  # (K, G, 3, H, W), (K, G, H, W)
    best = probs.argmax(1)  # (K, H, W)
    idx = best[:, None, None].expand(-1, 1, 3, -1, -1)
    return {"coords": torch.gather(coords, 1, idx)[:, 0], "type_index": best,
            "types": _types_of(model)}


def closure_distance(x: torch.Tensor, x_type: str, ys: torch.Tensor, y_types,
                     n: int = 16) -> torch.Tensor:
    """Distance between the closure of ``x (3,)`` under ``x_type`` and the closure of each
    ``ys (N, 3)`` under its type ``y_types`` (N strings): ``(N,)``.

    ``min_{a in g(x), b in g'(y)} ||a - b||``, exact over ``g'`` (:func:`mva_tutorial.ops.symmetry.
    min_closure_distance`) and over ``n`` samples of ``g`` when ``x_type`` is ``rot_cont_z``.
    """
    check_shape(x, "x", (3,))
    check_shape(ys, "ys", ("N", 3))
    if len(y_types) != len(ys):
        raise ValueError(f"got {len(y_types)} types for {len(ys)} points")
    qa = closure(x, x_type, n)  # (M, 3)
    out = torch.empty(len(ys), dtype=ys.dtype, device=ys.device)
    names = np.asarray(list(y_types))
    for t in sorted(set(names.tolist())):
        sel = torch.as_tensor(names == t, device=ys.device)
        y = ys[sel][:, None].expand(-1, len(qa), 3)  # (Ns, M, 3)
        a = qa[None].expand(len(y), -1, -1).to(ys)
        out[sel] = min_closure_distance(y.contiguous(), a.contiguous(), t).amin(1)
    return out


def closure_distance_reference(x: torch.Tensor, x_type: str, ys: torch.Tensor, y_types,
                               n: int = 16, n_ref: int = 720) -> torch.Tensor:
    """Naive :func:`closure_distance`: a loop over points, the minimum over all pairs of the two
    sampled closures (``y``'s continuous closure with ``n_ref`` samples)."""
    qa = closure(x, x_type, n)
    out = []
    for y, t in zip(ys, y_types):
        yb = closure(y, t, n_ref)
        out.append(torch.cdist(qa[None], yb[None])[0].min())
    return torch.stack(out) if out else torch.zeros(0, dtype=ys.dtype)


def closest_coordinate_matches(model, rgb: torch.Tensor, mask: torch.Tensor, view: int,
                               pixel: tuple[int, int], k: int = 5, n: int = 16) -> dict:
    """For the query ``pixel = (row, col)`` of ``view``, the ``k`` foreground pixels of every
    other view whose predicted coordinates have the closest closures (:func:`closure_distance`,
    each pixel with its most probable type).

    Returns ``query_coord (3,)``, ``query_type``, ``view``, ``pixel`` and ``matches``:
    ``{other view: {"pixels": (k, 2) int (row, col), "distances": (k,), "coords": (k, 3)}}``
    (numpy arrays).
    """
    sizes = _check_object(rgb, mask)
    if not 0 <= view < sizes["K"]:
        raise ValueError(f"view must be in 0..{sizes['K'] - 1}, got {view}")
    r, c = (int(v) for v in pixel)
    if not (0 <= r < sizes["H"] and 0 <= c < sizes["W"]):
        raise ValueError(f"pixel {pixel} lies outside the {sizes['H']}x{sizes['W']} image")
    fg = mask[:, 0].bool()
    if not fg[view, r, c]:
        raise ValueError(f"pixel {pixel} of view {view} is background; pick a foreground one")
    pred = predicted_coordinates(model, rgb, mask)
    coords, tidx, types = pred["coords"], pred["type_index"], pred["types"]
    x = coords[view, :, r, c]
    matches = {}
    for v in range(sizes["K"]):
        if v == view or not fg[v].any():
            continue
        rows, cols = torch.nonzero(fg[v], as_tuple=True)
        ys = coords[v][:, rows, cols].T  # (N, 3)
        d = closure_distance(x, types[int(tidx[view, r, c])], ys,
                             [types[int(i)] for i in tidx[v, rows, cols]], n)
        best = torch.argsort(d)[:k]
        matches[v] = {"pixels": torch.stack([rows[best], cols[best]], 1).cpu().numpy(),
                      "distances": d[best].cpu().numpy(), "coords": ys[best].cpu().numpy()}
    return {"view": view, "pixel": (r, c), "query_coord": x.cpu().numpy(),
            "query_type": types[int(tidx[view, r, c])], "matches": matches}


def _image(rgb: torch.Tensor) -> np.ndarray:
    return rgb.permute(1, 2, 0).clamp(0, 1).cpu().numpy()


def plot_saliency(rgb: torch.Tensor, saliency: np.ndarray, rendered: torch.Tensor, region,
                  top: int = 100, size: float = 1.9, title: str = ""):
    """The rendered view with its region outlined, then every input view with its saliency
    overlaid and the ``top`` most influential pixels (over all views) marked; ``title`` (e.g.
    the method) prefixes the first panel's title. Returns the figure.

    ``rgb (K, 3, H, W)``, ``saliency (K, H, W)``, ``rendered (3, H, W)``.
    """
    import matplotlib.pyplot as plt

    k = len(rgb)
    fig, axes = plt.subplots(1, k + 1, figsize=(size * (k + 1), size * 1.15))
    axes[0].imshow(_image(rendered))
    rm = region_mask(region, rendered.shape[-2], rendered.shape[-1]).numpy()
    axes[0].contour(rm, levels=[0.5], colors="r", linewidths=1)
    axes[0].set_title(f"{title}{': ' if title else ''}rendered\nview and region", fontsize=8)
    vmax = float(np.max(saliency)) or 1.0
    pix = top_pixels(saliency, top)
    for v in range(k):
        ax = axes[v + 1]
        ax.imshow(_image(rgb[v]) * 0.5)
        ax.imshow(saliency[v], cmap="inferno", alpha=0.75, vmin=0, vmax=vmax)
        sel = pix[pix[:, 0] == v]
        ax.scatter(sel[:, 2], sel[:, 1], s=4, c="cyan", marker="s", linewidths=0)
        ax.set_title(f"input {v}: {len(sel)} of\nthe top {top} pixels", fontsize=8)
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    return fig


def plot_coordinate_matches(rgb: torch.Tensor, result: dict, size: float = 1.9,
                            title: str = ""):
    """The query pixel (a cross) in its view and its closest matches (circles, best largest)
    in every other view, from :func:`closest_coordinate_matches`; ``title`` (e.g. the method)
    prefixes the first panel's title. Returns the figure."""
    import matplotlib.pyplot as plt

    k = len(rgb)
    fig, axes = plt.subplots(1, k, figsize=(size * k, size * 1.15), squeeze=False)
    axes = axes[0]
    r, c = result["pixel"]
    for v in range(k):
        ax = axes[v]
        ax.imshow(_image(rgb[v]))
        if v == result["view"]:
            ax.scatter([c], [r], s=60, c="r", marker="x")
            ax.set_title(f"{title}{': ' if title else ''}query (view {v})\ntype "
                         f"{result['query_type']}", fontsize=8)
        elif v in result["matches"]:
            m = result["matches"][v]
            ax.scatter(m["pixels"][:, 1], m["pixels"][:, 0], s=np.linspace(40, 10, len(
                m["pixels"])), facecolors="none", edgecolors="r")
            ax.set_title(f"view {v}: closest\nd = {m['distances'][0]:.3f}", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig
