"""Tests for mva_tutorial.viz.geometry: right geometry, figures that build, clear errors."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import trimesh  # noqa: E402

from mva_tutorial.ops import camera as C  # noqa: E402
from mva_tutorial.viz import geometry as G  # noqa: E402

K = C.intrinsics(32)
T = C.sample_cameras(3, seed=4)


def _ax3d():
    return plt.figure().add_subplot(projection="3d")


def test_frustum_corners_project_to_image_corners():
    corners = G.frustum_corners(K, T, 32, depth=0.7)
    assert corners.shape == (3, 4, 3)
    assert G.frustum_corners(K, T[0], 32).shape == (4, 3)
    uv, d = C.project(corners, K, T[:, None])
    assert np.allclose(uv, [[0, 0], [32, 0], [32, 32], [0, 32]], atol=1e-9)
    assert np.allclose(d, 0.7)
    # top-left is left of (camera -x) and above (camera +y) the optical axis
    cam = np.einsum("vji,vkj->vki", T[:, :3, :3], corners - T[:, None, :3, 3])  # R^T (p - t)
    assert (cam[:, 0, 0] < 0).all() and (cam[:, 0, 1] > 0).all()
    with pytest.raises(ValueError):
        G.frustum_corners(K, T, 32, depth=0.0)
    with pytest.raises(ValueError, match="cam2world"):
        G.frustum_corners(K, T[:, :3], 32)


def test_camera_plots_build():
    ax = _ax3d()
    G.plot_camera_frustum(ax, K, T[0], 32, axes_length=0.3, label="0")
    n_lines = len(ax.lines)
    assert n_lines == 4 + 1 + 1 + 3  # edges, image rectangle, optical axis, camera axes
    ax = _ax3d()
    G.plot_cameras(ax, K, T, 32)
    assert len(ax.lines) == 3 * 6
    assert ax.get_xlim() == pytest.approx((-2.3, 2.3))
    with pytest.raises(ValueError, match="K"):
        G.plot_camera_frustum(_ax3d(), K[:2], T[0], 32)


def test_pixel_and_voxel_convention_plots():
    fig, ax = plt.subplots()
    G.plot_pixel_convention(ax, H=3, W=4, pixel=(2, 3))
    offsets = ax.collections[0].get_offsets()
    assert offsets.shape == (12, 2)
    assert np.allclose(sorted({float(u) for u in offsets[:, 0]}), [0.5, 1.5, 2.5, 3.5])
    with pytest.raises(ValueError, match="outside"):
        G.plot_pixel_convention(ax, H=3, W=4, pixel=(3, 0))
    ax = _ax3d()
    G.plot_voxel_convention(ax, resolution=4, cells=((0, 0, 0), (3, 1, 2)))
    with pytest.raises(ValueError, match="outside"):
        G.plot_voxel_convention(_ax3d(), resolution=4, cells=((4, 0, 0),))


def test_projected_silhouette_of_a_square_uses_pixel_centres():
    # a square facing a camera on the +x axis, covering u, v in [10.2, 20.7] exactly
    cam = C.look_at([2.0, 0.0, 0.0])
    depth = 2.0
    uv = np.array([[10.2, 10.2], [20.7, 10.2], [20.7, 20.7], [10.2, 20.7]])
    verts = C.unproject(uv, np.full(4, depth), K, cam)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    sil = G.projected_silhouette(verts, faces, K, cam, 32)
    expected = np.zeros((32, 32), dtype=bool)
    expected[10:21, 10:21] = True  # centres 10.5 .. 20.5 lie inside [10.2, 20.7]
    assert (sil == expected).all()
    corner = G.projected_silhouette(verts, faces, K, cam, 32, pixel_offset=0.0)
    expected_corner = np.zeros((32, 32), dtype=bool)
    expected_corner[11:21, 11:21] = True  # sample points 11 .. 20
    assert (corner == expected_corner).all()
    behind = G.projected_silhouette(verts, faces, K, C.look_at([-2.0, 0, 0], [-4.0, 0, 0]), 32)
    assert not behind.any()  # triangles behind the camera are skipped
    with pytest.raises(ValueError, match="faces"):
        G.projected_silhouette(verts, faces[:, :2], K, cam, 32)


def test_projected_silhouette_matches_renderer():
    render = pytest.importorskip("mva_tutorial.data.render")
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.3)
    try:
        mask = render.render_views(mesh, T, K, 32)["mask"]
    except RuntimeError as err:
        pytest.skip(f"no headless OpenGL here: {err}")
    for v in range(len(T)):
        sil = G.projected_silhouette(mesh.vertices, mesh.faces, K, T[v], 32)
        assert (sil != mask[v]).sum() <= 1  # ties on an edge may go either way


def test_render_grid_and_nocs_difference():
    rng = np.random.default_rng(0)
    N, H = 3, 8
    mask = rng.random((N, H, H)) > 0.5
    depth = np.where(mask, 2.0, 0.0)
    nocs = rng.random((N, H, H, 3)) * mask[..., None]
    fig, axes = G.show_render_grid(rng.random((N, H, H, 3)), mask, depth, nocs, list("abc"))
    assert axes.shape == (4, N)
    assert axes[0, 1].get_title() == "b"
    with pytest.raises(ValueError, match="depth"):
        G.show_render_grid(rng.random((N, H, H, 3)), mask, depth[:2], nocs)
    fig, axes = G.plot_nocs_difference(nocs[0], nocs[0] + 0.01, mask[0], ~mask[0])
    assert axes.shape == (4,)
    with pytest.raises(ValueError):
        G.plot_nocs_difference(nocs[0], nocs[0, :4], mask[0], mask[0])
    with pytest.raises(ValueError, match="interior"):
        G.plot_nocs_difference(nocs[0], nocs[0], mask[0, :4], mask[0])


def test_points_in_grid():
    occ = np.zeros((4, 4, 4), dtype=bool)
    occ[1:3, 1:3, 1:3] = True
    pts = np.random.default_rng(1).uniform(-0.2, 0.2, (50, 3))
    ax = _ax3d()
    G.plot_points_in_grid(ax, pts, occ, colors=pts + 0.5, title="t")
    assert ax.get_title() == "t"
    with pytest.raises(ValueError, match="points"):
        G.plot_points_in_grid(_ax3d(), pts[:, :2], occ)
    with pytest.raises(ValueError, match="occupancy"):
        G.plot_points_in_grid(_ax3d(), pts, occ[:, :, :2])
