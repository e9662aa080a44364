"""Pictures of the geometry conventions: camera frusta, pixel centres, voxel indexing, renders.

These are the drawings of notebook 02 (DESIGN.md section 1). Every function draws on
matplotlib axes it is given (or makes a figure) and returns them, so figures compose.
Arrays are numpy (tensors are moved to numpy).

Convention
----------
- Cameras follow :mod:`mva_tutorial.ops.camera`: ``K`` ``(3, 3)`` in pixels with pixel centres at
  integer + 0.5, ``cam2world`` ``(4, 4)`` in the OpenGL convention (the camera looks down its
  -z, +y is image up), image row 0 at the top.
- Images are shown with ``extent = (0, W, H, 0)``, so pixel ``(i, j)`` covers
  ``[j, j + 1] x [i, i + 1]`` in the plot and a projected point ``(u, v)`` is drawn at
  ``(u, v)``: plot coordinates *are* image coordinates.
- Voxel grids are indexed ``[i, j, k]`` = ``(x, y, z)`` over ``[-0.5, 0.5]^3``.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from ..ops import camera
from ..ops.input_checks import check_shape
from ..ops.voxels import grid_to_points
from .figures import set_axes_equal

_CORNERS = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))  # TL, TR, BR, BL in (u/W, v/H)


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _checked(x, name: str, expected) -> np.ndarray:
    x = _np(x)
    check_shape(torch.empty(x.shape, device="meta"), name, expected)
    return x


# --------------------------------------------------------------------------- cameras


def frustum_corners(K, cam2world, resolution: int, depth: float = 0.5) -> np.ndarray:
    """World positions ``(..., 4, 3)`` of the image corners at camera depth ``depth``.

    Order: top-left, top-right, bottom-right, bottom-left, i.e. pixel coordinates
    ``(0, 0), (W, 0), (W, H), (0, H)`` with ``W = H = resolution``. ``K`` ``(3, 3)``,
    ``cam2world`` ``(..., 4, 4)``. Computed with ``camera.unproject``, so the drawing follows
    the package's convention rather than restating it.
    """
    K = _checked(K, "K", (3, 3))
    T = _checked(cam2world, "cam2world", ("...", 4, 4))
    if depth <= 0:
        raise ValueError(f"depth must be > 0 (in front of the camera), got {depth}")
    uv = np.array(_CORNERS) * resolution  # (4, 2)
    uv = np.broadcast_to(uv, T.shape[:-2] + (4, 2))
    return camera.unproject(uv, np.full(uv.shape[:-1], float(depth)), K, T[..., None, :, :])


def plot_camera_frustum(ax, K, cam2world, resolution: int, depth: float = 0.5, color="k",
                        label: str | None = None, axes_length: float = 0.0, lw: float = 1.0):
    """Draw one camera ``cam2world (4, 4)`` as a pyramid on a 3D axis.

    The pyramid runs from the camera centre to the image corners at camera depth ``depth``;
    a filled triangle on the top edge marks image up (camera +y), and a dotted line the
    optical axis (camera -z, to the principal point). With ``axes_length > 0`` the camera's
    own x (red), y (green) and z (blue) axes are drawn too: blue points *away* from where
    the camera looks (OpenGL convention).
    """
    T = _checked(cam2world, "cam2world", (4, 4))
    K = _checked(K, "K", (3, 3))
    c = T[:3, 3]
    corners = frustum_corners(K, T, resolution, depth)  # (4, 3)
    for p in corners:
        ax.plot(*np.stack([c, p]).T, color=color, lw=lw)
    ring = np.concatenate([corners, corners[:1]])
    ax.plot(*ring.T, color=color, lw=lw)
    W = float(resolution)
    up_uv = np.array([[0.3 * W, 0.0], [0.7 * W, 0.0], [0.5 * W, -0.25 * W]])
    up = camera.unproject(up_uv, np.full(3, float(depth)), K, T)
    ax.add_collection3d(_poly3d([up], color))
    axis_end = camera.unproject(K[:2, 2], np.asarray(float(depth)), K, T)
    ax.plot(*np.stack([c, axis_end]).T, color=color, lw=0.6 * lw, ls=":")
    if axes_length > 0:
        for col, rgb in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
            ax.plot(*np.stack([c, c + axes_length * T[:3, col]]).T, color=rgb, lw=1.5 * lw)
    if label is not None:
        ax.text(*(c + 0.08 * (c - axis_end) / max(depth, 1e-9)), label, color=color, fontsize=7)
    return ax


def _poly3d(polys, color):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    return Poly3DCollection(polys, facecolor=color, edgecolor=color, alpha=0.8)


def plot_cameras(ax, K, cam2world, resolution: int, depth: float = 0.5, cmap: str = "viridis",
                 numbers: bool = True, axes_length: float = 0.0, half: float = 2.3):
    """Draw V cameras ``cam2world (V, 4, 4)`` (frusta, one colour each, numbered 0..V-1).

    The 3D axes are set equal over ``[-half, half]^3`` (cameras sit at distance ~2).
    """
    T = _checked(cam2world, "cam2world", ("V", 4, 4))
    colours = plt.get_cmap(cmap)(np.linspace(0.0, 0.9, max(len(T), 1)))
    for v, t in enumerate(T):
        plot_camera_frustum(ax, K, t, resolution, depth, color=colours[v],
                            label=str(v) if numbers else None, axes_length=axes_length)
    set_axes_equal(ax, half=half)
    return ax


# --------------------------------------------------------------------------- pixels, voxels


def plot_pixel_convention(ax, H: int = 4, W: int = 6, pixel: tuple[int, int] = (1, 2)):
    """Draw an ``H x W`` pixel grid with its centres and the image coordinates ``(u, v)``.

    Pixel ``(i, j)`` (row i from the top, column j) covers ``[j, j+1] x [i, i+1]``; its centre
    ``(u, v) = (j + 0.5, i + 0.5)`` is a dot. The highlighted ``pixel`` is labelled.
    """
    i0, j0 = pixel
    if not (0 <= i0 < H and 0 <= j0 < W):
        raise ValueError(f"pixel {pixel} is outside a {H} x {W} grid")
    for x in range(W + 1):
        ax.plot([x, x], [0, H], color="0.6", lw=0.8)
    for y in range(H + 1):
        ax.plot([0, W], [y, y], color="0.6", lw=0.8)
    ax.add_patch(plt.Rectangle((j0, i0), 1, 1, color="tab:orange", alpha=0.35))
    uv = camera.pixel_grid(H, W).reshape(-1, 2)
    ax.scatter(uv[:, 0], uv[:, 1], s=12, color="k", zorder=3)
    ax.scatter([0], [0], s=25, color="tab:purple", zorder=4)
    ax.text(-0.15, -0.15, "(u, v) = (0, 0)", color="tab:purple", fontsize=7, ha="right",
            va="bottom")
    ax.annotate(f"pixel (i, j) = ({i0}, {j0}) covers\nu in [{j0}, {j0 + 1}], v in [{i0}, {i0 + 1}];"
                f"\nits centre is (u, v) = ({j0 + 0.5}, {i0 + 0.5})",
                xy=(j0 + 0.5, i0 + 0.5), xytext=(W + 0.4, H * 0.5), fontsize=7, va="center",
                arrowprops={"arrowstyle": "->", "lw": 0.8}, annotation_clip=False)
    ax.annotate("", xy=(W + 0.3, -0.4), xytext=(0, -0.4),
                arrowprops={"arrowstyle": "->", "color": "tab:red"}, annotation_clip=False)
    ax.annotate("", xy=(-0.4, H + 0.3), xytext=(-0.4, 0),
                arrowprops={"arrowstyle": "->", "color": "tab:green"}, annotation_clip=False)
    ax.text(W * 0.5, -0.55, "u (to the right)", color="tab:red", ha="center",
            va="bottom", fontsize=8)
    ax.text(-0.55, H * 0.5, "v (downward)", color="tab:green", ha="right",
            va="center", rotation=90, fontsize=8)
    ax.set_xlim(-1.2, W + 4.2)
    ax.set_ylim(H + 0.6, -1.2)  # rows grow downward
    ax.set_aspect("equal")
    ax.axis("off")
    return ax


def plot_voxel_convention(ax, resolution: int = 4, cells=((0, 0, 0), (3, 1, 2))):
    """Draw a ``resolution^3`` grid over ``[-0.5, 0.5]^3`` on a 3D axis with a few cells.

    Each cell ``(i, j, k)`` in ``cells`` is filled and labelled with its index and its centre
    ``-0.5 + (index + 0.5) / R``; arrows show that i, j, k run along x, y, z.
    """
    r = int(resolution)
    occ = np.zeros((r, r, r), dtype=bool)
    for c in cells:
        if not all(0 <= a < r for a in c):
            raise ValueError(f"cell {c} is outside a {r}^3 grid")
        occ[tuple(c)] = True
    edges = np.linspace(-0.5, 0.5, r + 1)
    x, y, z = np.meshgrid(edges, edges, edges, indexing="ij")
    colours = plt.get_cmap("tab10")(np.arange(len(cells)) % 10)
    fc = np.zeros((r, r, r, 4))
    for n, c in enumerate(cells):
        fc[tuple(c)] = colours[n] * np.array([1, 1, 1, 0.6])
    ax.voxels(x, y, z, occ, facecolors=fc, edgecolor="k", linewidth=0.4)
    for a in edges:  # the grid lines of the bottom face
        ax.plot([a, a], [-0.5, 0.5], [-0.5, -0.5], color="0.75", lw=0.5)
        ax.plot([-0.5, 0.5], [a, a], [-0.5, -0.5], color="0.75", lw=0.5)
    for n, c in enumerate(cells):
        centre = grid_to_points(np.asarray(c), r)
        ax.scatter(*centre, color="k", s=10)
        xyz = ", ".join(f"{v:+.3f}" for v in centre)
        ax.text2D(0.0, 0.9 - 0.06 * n, f"cell [{c[0]}, {c[1]}, {c[2]}]: centre ({xyz})",
                  transform=ax.transAxes, fontsize=7, color=colours[n])
    o = np.full(3, -0.5)
    for d, (name, col) in enumerate((("i: x", "tab:red"), ("j: y", "tab:green"),
                                     ("k: z", "tab:blue"))):
        e = np.eye(3)[d] * 1.25
        ax.quiver(*o, *e, color=col, lw=1.5, arrow_length_ratio=0.08)
        ax.text(*(o + 1.3 * e), name, color=col, fontsize=8)
    set_axes_equal(ax, half=0.6)
    ax.set_title(f"cell [i, j, k] = (x, y, z), R = {r}: centre -0.5 + (index + 0.5) / R",
                 fontsize=8)
    return ax


def projected_silhouette(vertices, faces, K, cam2world, resolution: int,
                         pixel_offset: float = 0.5) -> np.ndarray:
    """Pixels ``(H, W)`` bool whose sample point lies inside some projected triangle.

    ``vertices (N, 3)``, ``faces (F, 3)``, ``K (3, 3)``, ``cam2world (4, 4)``. The sample
    point of pixel ``(i, j)`` is ``(j + pixel_offset, i + pixel_offset)``: with the package's
    convention (0.5) this is what a rasteriser covers, so it reproduces the rendered mask; 0
    (pixel corners) does not. Triangles with a vertex behind the camera are skipped. A naive
    loop over triangles, for teaching and checks (about 0.3 ms per triangle at 64 x 64).
    """
    verts = _checked(vertices, "vertices", ("N", 3)).astype(np.float64)
    faces = _checked(faces, "faces", ("F", 3)).astype(np.int64)
    uv, depth = camera.project(verts, _checked(K, "K", (3, 3)),
                               _checked(cam2world, "cam2world", (4, 4)))
    H = W = int(resolution)
    v, u = np.meshgrid(np.arange(H) + pixel_offset, np.arange(W) + pixel_offset, indexing="ij")
    out = np.zeros((H, W), dtype=bool)
    for f in faces:
        if (depth[f] <= 0).any():
            continue
        t = uv[f]  # (3, 2)
        lo, hi = np.floor(t.min(0)).astype(int) - 1, np.ceil(t.max(0)).astype(int) + 1
        j0, j1, i0, i1 = max(lo[0], 0), min(hi[0], W), max(lo[1], 0), min(hi[1], H)
        if j0 >= j1 or i0 >= i1:
            continue
        pu, pv = u[i0:i1, j0:j1], v[i0:i1, j0:j1]
        e = [(t[(a + 1) % 3, 0] - t[a, 0]) * (pv - t[a, 1])
             - (t[(a + 1) % 3, 1] - t[a, 1]) * (pu - t[a, 0]) for a in range(3)]
        inside = ((e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)) | (
            (e[0] <= 0) & (e[1] <= 0) & (e[2] <= 0))
        out[i0:i1, j0:j1] |= inside
    return out


# --------------------------------------------------------------------------- images


def _depth_image(depth: np.ndarray, mask: np.ndarray) -> np.ma.MaskedArray:
    return np.ma.masked_array(depth, mask=~mask)


def show_render_grid(rgb, mask, depth, nocs, titles=None, size: float = 1.2):
    """One column per view, rows rgb / mask / depth / NOCS: ``fig, axes (4, N)``.

    ``rgb (N, H, W, 3)`` in [0, 1], ``mask (N, H, W)`` bool, ``depth (N, H, W)`` (0 on
    background, drawn white; each view's own colour range), ``nocs (N, H, W, 3)`` in [0, 1]
    (the canonical x, y, z + 0.5 shown as red, green, blue).
    """
    rgb = _checked(rgb, "rgb", ("N", "H", "W", 3))
    sizes = {"N": rgb.shape[0], "H": rgb.shape[1], "W": rgb.shape[2]}
    mask = _checked(mask, "mask", ("N", "H", "W")).astype(bool)
    depth = _checked(depth, "depth", ("N", "H", "W"))
    nocs = _checked(nocs, "nocs", ("N", "H", "W", 3))
    for name, x in (("mask", mask), ("depth", depth), ("nocs", nocs)):
        if x.shape[:3] != (sizes["N"], sizes["H"], sizes["W"]):
            raise ValueError(f"{name} has shape {x.shape}, expected (N, H, W) = "
                             f"{(sizes['N'], sizes['H'], sizes['W'])} like rgb")
    n = len(rgb)
    fig, axes = plt.subplots(4, n, figsize=(size * n, size * 4 + 0.3), squeeze=False)
    cmap = plt.get_cmap("viridis").with_extremes(bad="white")
    for c in range(n):
        axes[0, c].imshow(np.clip(rgb[c], 0, 1))
        axes[1, c].imshow(mask[c], cmap="gray", vmin=0, vmax=1)
        axes[2, c].imshow(_depth_image(depth[c], mask[c]), cmap=cmap)
        axes[3, c].imshow(np.clip(nocs[c], 0, 1))
        if titles is not None:
            axes[0, c].set_title(titles[c], fontsize=7)
    for r, name in enumerate(("rgb", "mask", "depth", "NOCS")):
        axes[r, 0].set_ylabel(name, fontsize=8)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout(pad=0.3)
    return fig, axes


def plot_nocs_difference(nocs_depth, nocs_colour, interior, silhouette, title: str = ""):
    """NOCS from depth, from an 8-bit colour pass, their difference and its histogram.

    ``nocs_depth``, ``nocs_colour`` ``(H, W, 3)``; ``interior``, ``silhouette`` ``(H, W)``
    bool. The difference is the mean over x, y, z of the absolute difference, shown on a log
    scale; the histogram compares interior with silhouette pixels. Returns ``fig, axes (4,)``.
    """
    a = _checked(nocs_depth, "nocs_depth", ("H", "W", 3)).astype(np.float64)
    b = _checked(nocs_colour, "nocs_colour", ("H", "W", 3)).astype(np.float64)
    inner = _checked(interior, "interior", a.shape[:2]).astype(bool)
    sil = _checked(silhouette, "silhouette", a.shape[:2]).astype(bool)
    if b.shape != a.shape:
        raise ValueError(f"nocs_colour has shape {b.shape}, nocs_depth {a.shape}; they must match")
    from matplotlib.colors import LogNorm

    diff = np.abs(a - b).mean(-1)
    fig, axes = plt.subplots(1, 4, figsize=(11, 2.7))
    axes[0].imshow(np.clip(a, 0, 1))
    axes[0].set_title("NOCS from float depth", fontsize=8)
    axes[1].imshow(np.clip(b, 0, 1))
    axes[1].set_title("NOCS from 8-bit colour pass", fontsize=8)
    im = axes[2].imshow(np.where(inner | sil, np.maximum(diff, 1e-4), np.nan),
                        norm=LogNorm(1e-4, 1.0), cmap="magma")
    fig.colorbar(im, ax=axes[2], fraction=0.046)
    axes[2].set_title("|difference| (log scale)", fontsize=8)
    bins = np.logspace(-4, 0, 41)
    for sel, name, col in ((inner, "interior", "tab:blue"), (sil, "silhouette", "tab:red")):
        if sel.any():
            axes[3].hist(np.maximum(diff[sel], 1e-4), bins=bins, alpha=0.6, color=col,
                         label=f"{name}: mean {diff[sel].mean():.4f}")
    axes[3].axvline(1 / 255, color="k", ls="--", lw=0.8, label="1/255")
    axes[3].set_xscale("log")
    axes[3].set_xlabel("|NOCS colour - NOCS depth|", fontsize=8)
    axes[3].legend(fontsize=7)
    for ax in axes[:3]:
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig, axes


def plot_points_in_grid(ax, points, occupancy, colors=None, size: float = 1.0,
                        cell_alpha: float = 0.06, title: str | None = None):
    """Points ``(N, 3)`` (centred canonical) over the occupied cells of ``occupancy (R, R, R)``.

    Occupied cells are drawn as faint boxes (indexed [x, y, z]); ``colors`` is an ``(N, 3)``
    array in [0, 1] (e.g. the NOCS colours) or a matplotlib colour.
    """
    p = _checked(points, "points", ("N", 3))
    occ = _checked(occupancy, "occupancy", ("R", "R", "R")).astype(bool)
    r = occ.shape[0]
    edges = np.linspace(-0.5, 0.5, r + 1)
    x, y, z = np.meshgrid(edges, edges, edges, indexing="ij")
    ax.voxels(x, y, z, occ, facecolors=(0.5, 0.5, 0.5, cell_alpha), edgecolor=None)
    c = "k" if colors is None else colors
    if not isinstance(c, str):
        c = np.clip(_np(c).reshape(-1, 3), 0, 1)
    ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=c, s=size, depthshade=False)
    set_axes_equal(ax)
    if title:
        ax.set_title(title, fontsize=9)
    return ax
