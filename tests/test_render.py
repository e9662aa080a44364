"""Tests for mva_tutorial.data.render: depth and pixel conventions end to end, NOCS, colours,
leaks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from scipy.ndimage import binary_erosion

from mva_tutorial.data import render as R
from mva_tutorial.ops import camera as C
from mva_tutorial.ops import voxels as V

REAL = Path(__file__).resolve().parents[2] / "shared" / "real_meshes"


@pytest.fixture(scope="module", autouse=True)
def _need_gl():
    try:
        R.render_views(trimesh.creation.box(extents=(0.2,) * 3), C.look_at([2, 0, 0]),
                       C.intrinsics(8), 8)
    except RuntimeError as err:
        pytest.skip(f"no headless OpenGL here: {err}")
    yield


def _ray_box(origins, dirs, lo, hi):
    """Camera depth at which each ray (dir with camera -z component 1) enters a box, or 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - origins) / dirs, (hi - origins) / dirs
    t_near = np.minimum(t0, t1).max(-1)
    t_far = np.maximum(t0, t1).min(-1)
    return np.where((t_near <= t_far) & (t_far > 0), t_near, 0.0)


def test_box_at_known_distance_depth_convention():
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    out = R.render_views(box, C.look_at([2.0, 0.0, 0.0])[None], C.intrinsics(64), 64)
    assert out["rgb"].shape == (1, 64, 64, 3) and out["rgb"].dtype == np.float32
    assert out["depth"].dtype == np.float32 and out["mask"].dtype == bool
    # the +x face sits at x = 0.25, i.e. 1.75 along the camera's -z; 0 where nothing
    assert abs(out["depth"][0, 32, 32] - 1.75) < 1e-4 and out["depth"][0, 0, 0] == 0.0
    assert np.allclose(out["rgb"][0, 0, 0], 1.0)  # white background
    assert not out["mask"][0, 0, 0] and out["mask"][0, 32, 32]


def test_mask_and_depth_match_exact_ray_casting():
    """Pixel centres, row order and depth end to end: rasterised box vs analytic rays."""
    lo, hi = np.array([-0.31, -0.17, -0.23]), np.array([0.27, 0.21, 0.13])
    box = trimesh.creation.box(bounds=np.stack([lo, hi]))
    T = C.sample_cameras(3, seed=11)
    K = C.intrinsics(48)
    out = R.render_views(box, T, K, 48)
    origins, dirs = C.camera_rays(torch.tensor(np.repeat(K[None], 3, 0)), torch.tensor(T), 48, 48)
    want = _ray_box(origins.numpy(), dirs.numpy(), lo, hi)
    assert (out["mask"] == (want > 0)).mean() > 0.999  # only exact ties may differ
    both = out["mask"] & (want > 0)
    assert np.abs(out["depth"][both] - want[both]).max() < 1e-4
    # a box corner projects (camera.project) to a pixel whose centre is within a pixel of it
    corner = np.array([hi[0], hi[1], hi[2]])
    pix, _ = C.project(corner, K, T[0])
    i, j = np.floor(pix[::-1]).astype(int)
    near = out["mask"][0, max(i - 1, 0):i + 2, max(j - 1, 0):j + 2]
    assert near.any() and not near.all()  # the silhouette passes through that pixel


def test_nocs_lies_on_the_surface_and_matches_depth():
    sphere = trimesh.creation.icosphere(3, radius=0.4)
    sphere.apply_translation([0.05, -0.03, 0.02])
    T, K = C.sample_cameras(4, seed=3), C.intrinsics(32)
    out = R.render_views(sphere, T, K, 32)
    m = out["mask"]
    assert m.sum() > 500
    pts = out["nocs"][m].astype(np.float64) - 0.5
    assert V.surface_distance_reference(sphere, pts[::7]).max() < 1e-3
    assert np.all(out["nocs"][~m] == 0) and np.all(out["depth"][~m] == 0)
    # NOCS re-projects to its own pixel centre at its own depth
    pix, depth = C.project(pts, K, np.broadcast_to(T[:, None, None], (4, 32, 32, 4, 4))[m])
    assert np.abs(pix - C.pixel_grid(32, 32)[np.nonzero(m)[1:]]).max() < 1e-3
    assert np.abs(depth - out["depth"][m]).max() < 1e-3


def test_colour_pass_nocs_agrees_inside_differs_on_silhouette():
    sphere = trimesh.creation.icosphere(4, radius=0.45)
    T, K = C.sample_cameras(3, seed=1), C.intrinsics(64)
    exact = R.render_views(sphere, T, K, 64)
    colour = R.render_nocs_colour_pass(sphere, T, K, 64)
    assert colour.shape == (3, 64, 64, 3) and np.allclose(colour * 255, np.round(colour * 255))
    m = exact["mask"]
    inner = np.stack([binary_erosion(x, iterations=2) for x in m])
    diff = np.abs(colour - exact["nocs"]).max(-1)
    assert diff[inner].mean() < 0.004
    assert diff[m & ~inner].max() > 0.05


def test_colours_show_and_grey_default():
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    front = box.face_normals[:, 0] > 0.9
    coloured = box.copy()
    fc = np.tile([200, 30, 30, 255], (len(box.faces), 1))
    fc[front] = [20, 160, 240, 255]
    coloured.visual.face_colors = fc
    T, K = C.look_at([2.0, 0.0, 0.0])[None], C.intrinsics(32)
    px = R.render_views(coloured, T, K, 32)["rgb"][0, 16, 16]
    assert np.allclose(px / px.max(), np.array([20, 160, 240]) / 240, atol=0.03)
    sphere = trimesh.creation.icosphere(2, radius=0.4)
    sphere.visual.vertex_colors = np.tile([40, 220, 40, 255], (len(sphere.vertices), 1))
    g = R.render_views(sphere, T, K, 32)["rgb"][0, 16, 16]
    assert g[1] > 0.6 and g[0] < 0.3 and g[2] < 0.3
    plain = R.render_views(box, T, K, 32)["rgb"][0, 16, 16]
    assert np.allclose(plain, plain[0]) and 0.3 < plain[0] < 0.9


def test_appearance_respects_reflection_symmetry():
    """A y-symmetric coloured object seen from mirrored cameras gives mirrored images."""
    parts = [trimesh.creation.box(bounds=[[-0.3, -0.25, -0.1], [0.3, 0.25, 0.1]]),
             trimesh.creation.cylinder(0.08, 0.6, sections=24)]
    parts[1].apply_translation([0.0, 0.0, 0.1])
    for part, rgb in zip(parts, ([220, 120, 40, 255], [40, 90, 200, 255])):
        part.visual.face_colors = np.tile(rgb, (len(part.faces), 1))
    mesh = trimesh.util.concatenate(parts)
    off = np.array([0.03, 0.05, -0.02])
    T = C.cam2world_from_params(np.array([35.0, -35.0]), np.array([20.0, 20.0]),
                                np.stack([off, off * [1, -1, 1]]))
    out = R.render_views(mesh, T, C.intrinsics(48), 48)
    a, b = out["rgb"][0], out["rgb"][1][:, ::-1]
    both = out["mask"][0] & out["mask"][1][:, ::-1]
    assert (out["mask"][0] != out["mask"][1][:, ::-1]).sum() <= 4
    assert np.abs(a - b)[both].mean() < 0.01
    na, nb = out["nocs"][0], out["nocs"][1][:, ::-1] * [1, -1, 1] + [0, 1, 0]
    assert np.abs(na - nb)[both].max() < 1e-3


def test_many_small_renders_reuse_one_context():
    box = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    T, K = C.sample_cameras(1, seed=0), C.intrinsics(16)
    statm = Path("/proc/self/statm")
    rss = (lambda: int(statm.read_text().split()[1])) if statm.exists() else (lambda: 0)
    for _ in range(30):
        R.render_views(box, T, K, 16)
    n_renderers, before = len(R._RENDERERS), rss()
    for _ in range(300):
        out = R.render_views(box, T, K, 16)
    assert out["mask"].any() and len(R._RENDERERS) == n_renderers
    assert (rss() - before) * 4096 < 40e6  # pages; a leaked context or buffer per call grows


def test_close_renderers_and_bad_inputs():
    box = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    R.render_views(box, C.sample_cameras(1, 0), C.intrinsics(8), 8)
    R.close_renderers()
    assert not R._RENDERERS
    assert R.render_views(box, C.sample_cameras(1, 0), C.intrinsics(8), 8)["mask"].any()
    with pytest.raises(ValueError, match="cam2world"):
        R.render_views(box, np.eye(3), C.intrinsics(8), 8)
    with pytest.raises(TypeError):
        R.render_views("box", np.eye(4), C.intrinsics(8), 8)
    with pytest.warns(UserWarning, match="outside"):
        R.render_views(trimesh.creation.box(extents=(2, 2, 2)), C.look_at([4, 0, 0]),
                       C.intrinsics(8), 8)


def test_backend_choice_and_error_message():
    assert R._choose_platform({"PYOPENGL_PLATFORM": "osmesa"}, lambda n: True) == "osmesa"
    assert R._choose_platform({}, lambda n: True) == "egl"
    assert R._choose_platform({}, lambda n: n == "osmesa") == "osmesa"
    assert R._choose_platform({}, lambda n: False) is None
    msg = str(R._backend_error(None))
    for word in ("EGL", "OSMesa", "libegl1", "libegl-mesa0", "libosmesa6"):
        assert word in msg


def test_real_chair_nocs_on_surface():
    if not (REAL / "chair_model.obj").exists():
        pytest.skip("shared/real_meshes is absent")
    mesh = trimesh.load(REAL / "chair_model.obj", force="mesh")
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # y-up
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / np.linalg.norm(mesh.extents))
    out = R.render_views(mesh, C.sample_cameras(2, seed=7), C.intrinsics(48), 48)
    m = out["mask"]
    inner = np.stack([binary_erosion(x) for x in m])[m]
    pts = out["nocs"][m].astype(np.float64) - 0.5
    assert inner.sum() > 50
    rng = np.random.default_rng(0)
    sel = rng.choice(np.flatnonzero(inner), 40, replace=False)
    assert V.surface_distance_reference(mesh, pts[sel]).max() < 1e-3
    # silhouette pixels at grazing angles on thin parts may be off by a few 1e-3 (fixed-point
    # vertex snapping in the rasteriser), but most are exact too
    sel = rng.choice(np.flatnonzero(~inner), 40, replace=False)
    assert np.mean(V.surface_distance_reference(mesh, pts[sel]) < 1e-3) > 0.85
