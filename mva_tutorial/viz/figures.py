"""Plots shared by the notebooks: point clouds, closures, voxel grids, image rows.

Everything here takes numpy arrays or tensors (moved to numpy) and draws on matplotlib axes
that it returns, so notebooks can compose figures.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from ..ops.symmetry import closure


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def set_axes_equal(ax, half: float = 0.5) -> None:
    """Equal-aspect 3D axes over the canonical cube ``[-half, half]^3``, labelled x, y, z."""
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-half, half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (front)")
    ax.set_ylabel("y (left-right)")
    ax.zaxis.set_rotate_label(False)  # keep "z (up)" upright
    ax.set_zlabel("z (up)")


def plot_points_3d(ax, points, colors=None, size: float = 1.0, alpha: float = 0.3, **kw):
    """Scatter ``points (N, 3)`` on a 3D axis; ``colors`` an (N, 3) array or a colour name."""
    p = _np(points).reshape(-1, 3)
    c = "0.6" if colors is None else colors
    if not isinstance(c, str):
        c = np.clip(_np(c).reshape(-1, _np(c).shape[-1]), 0, 1)
    ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=c, s=size, alpha=alpha, depthshade=False, **kw)
    return ax


def plot_closure(ax, points, sym: str, n: int = 16, shape_points=None, title: str | None = None):
    """Draw ``points (P, 3)`` (stars) and their closures under ``sym`` (dots, one colour each)
    over optional grey ``shape_points (N, 3)``."""
    if shape_points is not None:
        plot_points_3d(ax, shape_points, size=0.5, alpha=0.15)
    pts = torch.as_tensor(_np(points), dtype=torch.float64).reshape(-1, 3)
    orbit = closure(pts, sym, n).numpy()  # (P, M, 3)
    cmap = plt.get_cmap("tab10")
    for i, (p, o) in enumerate(zip(pts.numpy(), orbit)):
        ax.scatter(o[:, 0], o[:, 1], o[:, 2], color=cmap(i), s=18, depthshade=False)
        ax.scatter(*p, color=cmap(i), s=120, marker="*", edgecolor="k", depthshade=False)
        if sym == "rot_cont_z":
            t = np.linspace(0, 2 * np.pi, 100)
            r = np.hypot(p[0], p[1])
            ax.plot(r * np.cos(t), r * np.sin(t), np.full_like(t, p[2]), color=cmap(i), lw=1)
    set_axes_equal(ax)
    ax.set_title(title or f"{sym}: M = {orbit.shape[1]}")
    return ax


def show_images(images, titles=None, ncols: int | None = None, size: float = 2.0, cmap=None):
    """Show a list of images (H, W, 3) / (H, W) or (3, H, W) tensors in one row (or grid)."""
    images = [_np(im) for im in images]
    images = [im.transpose(1, 2, 0) if im.ndim == 3 and im.shape[0] in (1, 3) else im
              for im in images]
    n = len(images)
    ncols = ncols or n
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(size * ncols, size * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, im in enumerate(images):
        ax = axes.ravel()[i]
        ax.imshow(im.squeeze(), cmap=cmap, vmin=0 if cmap else None, vmax=None)
        if titles is not None:
            ax.set_title(titles[i], fontsize=8)
    fig.tight_layout()
    return fig, axes


def plot_voxels(ax, occupancy, colors=None, title: str | None = None):
    """Draw a bool grid ``(R, R, R)`` indexed [x, y, z] in the canonical cube.

    ``colors`` (R, R, R, 3) in [0, 1] colours each occupied cell (e.g. aggregated RGB).
    """
    occ = _np(occupancy).astype(bool)
    r = occ.shape[0]
    edges = np.linspace(-0.5, 0.5, r + 1)
    x, y, z = np.meshgrid(edges, edges, edges, indexing="ij")
    fc = None
    if colors is not None:
        c = np.clip(_np(colors), 0, 1)
        fc = np.concatenate([c, np.ones(c.shape[:-1] + (1,))], -1)
    ax.voxels(x, y, z, occ, facecolors=fc if fc is not None else "tab:blue",
              edgecolor=None if r > 16 else "k", linewidth=0.2)
    set_axes_equal(ax)
    if title:
        ax.set_title(title)
    return ax


def plot_grid_slices(grids, titles=None, axis: int = 2, index: int | None = None,
                     size: float = 2.6, cmap: str = "viridis", vmax=None):
    """One slice of each grid ``(R, R, R)`` (or ``(3, R, R, R)`` colours) side by side.

    Convention: grids are indexed [x, y, z]; the default slice is the middle one along z, drawn
    with x to the right and y up (``origin="lower"``), i.e. the object seen from above.
    """
    grids = [_np(g).astype(float) for g in grids]
    fig, axes = plt.subplots(1, len(grids), figsize=(size * len(grids), size), squeeze=False)
    names = "xyz"
    for i, (ax, g) in enumerate(zip(axes[0], grids)):
        colour = g.ndim == 4
        r = g.shape[-1]
        k = r // 2 if index is None else index
        sl = np.take(g, k, axis=axis + (1 if colour else 0))
        img = np.clip(np.moveaxis(sl, 0, -1), 0, 1).transpose(1, 0, 2) if colour else sl.T
        ax.imshow(img, origin="lower", cmap=None if colour else cmap, vmin=0,
                  vmax=None if colour else vmax, interpolation="nearest")
        rest = [names[d] for d in range(3) if d != axis]
        ax.set_xlabel(rest[0])
        ax.set_ylabel(rest[1])
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{titles[i] if titles else ''}\n{names[axis]} slice {k}", fontsize=8)
    fig.tight_layout()
    return fig, axes[0]


def occupancy_to_mesh(grid, level: float = 0.5):
    """Marching cubes of a grid ``(R, R, R)`` (probabilities or bool) -> trimesh in canonical
    coordinates (cell centres at ``-0.5 + (i + 0.5) / R``); the grid is padded with zeros so
    the surface is closed. Returns None when no cell reaches ``level``."""
    import trimesh
    from skimage.measure import marching_cubes

    g = np.pad(_np(grid).astype(np.float32), 1)
    if g.max() < level or g.min() > level:
        return None
    verts, faces, _, _ = marching_cubes(g, level=level)
    r = g.shape[0] - 2
    return trimesh.Trimesh(-0.5 + (verts - 1 + 0.5) / r, faces, process=False)


def plot_mesh(ax, mesh, color="tab:blue", title: str | None = None, alpha: float = 1.0):
    """Draw a trimesh on a 3D axis of the canonical cube (nothing when ``mesh`` is None)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if mesh is not None and len(mesh.faces):
        tris = mesh.vertices[mesh.faces]
        light = np.clip(np.abs(mesh.face_normals @ np.array([0.3, -0.5, 0.8])), 0.25, 1)
        base = np.array(plt.matplotlib.colors.to_rgb(color))
        ax.add_collection3d(Poly3DCollection(tris, facecolors=light[:, None] * base,
                                             edgecolor="none", alpha=alpha))
    set_axes_equal(ax)
    if title:
        ax.set_title(title, fontsize=9)
    return ax
