"""Tests for mva_tutorial.ops.voxels: grid conventions, occupancy, distance fields, binvox."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from mva_tutorial.ops import binvox
from mva_tutorial.ops import voxels as V

REAL = Path(__file__).resolve().parents[2] / "shared" / "real_meshes"


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


# ----------------------------------------------------------------------------- naive references


def _winding_number(tris: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Generalised winding number (sum of signed solid angles / 4 pi), brute force."""
    a, b, c = (tris[None, :, i] - pts[:, None] for i in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    det = np.einsum("pfd,pfd->pf", a, np.cross(b, c))
    den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb
    return (2 * np.arctan2(det, den)).sum(1) / (4 * np.pi)


def _clip_overlaps(tri: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Triangle-box overlap by clipping the triangle polygon against the 6 box planes."""
    poly = [p for p in tri]
    for d in range(3):
        for bound, sign in ((lo[d], 1.0), (hi[d], -1.0)):
            out = []
            for n in range(len(poly)):
                p, q = poly[n], poly[(n + 1) % len(poly)]
                fp, fq = sign * (p[d] - bound), sign * (q[d] - bound)
                if fp >= 0:
                    out.append(p)
                if fp * fq < 0:
                    out.append(p + (q - p) * fp / (fp - fq))
            poly = out
            if not poly:
                return False
    return True


# ----------------------------------------------------------------------------- grid helpers


def test_cell_centers_follow_design_convention():
    r = 4
    c = V.cell_centers(r)
    assert c.shape == (r, r, r, 3)
    assert np.allclose(c[1, 2, 3], [-0.5 + 1.5 / r, -0.5 + 2.5 / r, -0.5 + 3.5 / r])
    assert np.allclose(c[..., 0][:, 0, 0], -0.5 + (np.arange(r) + 0.5) / r)  # axis 0 is x


def test_grid_index_round_trip_and_outside():
    r = 8
    idx = np.stack(np.meshgrid(*[np.arange(r)] * 3, indexing="ij"), -1).reshape(-1, 3)
    assert np.array_equal(V.points_to_grid_index(V.grid_to_points(idx, r), r), idx)
    out = V.points_to_grid_index(np.array([[0.5, 0.0, -0.51]]), r)
    assert out[0, 0] == r and out[0, 2] == -1
    with pytest.raises(ValueError):
        V.points_to_grid_index(np.zeros((4, 2)), r)
    with pytest.raises(TypeError):
        V.grid_to_points(np.zeros((4, 3)), r)


# ----------------------------------------------------------------------------- occupancy


def test_triangle_box_overlap_matches_clipping_reference():
    rng = np.random.default_rng(0)
    r = 6
    for _ in range(12):
        tri = rng.uniform(-0.5, r + 0.5, size=(1, 3, 3)) * rng.uniform(0.2, 1.0)
        got = V._surface_cells(tri, r)
        want = np.zeros_like(got)
        for i, j, k in np.ndindex(r, r, r):
            want[i, j, k] = _clip_overlaps(tri[0], np.array([i, j, k]), np.array([i, j, k]) + 1)
        assert np.array_equal(got, want)


def test_box_occupancy_is_exact():
    lo, hi = np.array([-0.31, -0.2, -0.43]), np.array([0.27, 0.11, 0.05])
    box = trimesh.creation.box(bounds=np.stack([lo, hi]))
    r = 16
    edges = -0.5 + np.arange(r + 1) / r
    want = np.ones((r, r, r), dtype=bool)
    for d in range(3):  # closed cell [e_i, e_i+1] overlaps the closed box
        ok = (edges[1:] >= lo[d]) & (edges[:-1] <= hi[d])
        shape = [1, 1, 1]
        shape[d] = r
        want &= ok.reshape(shape)
    assert np.array_equal(V.voxelize(box, r), want)


def test_inside_matches_winding_number_reference():
    sphere = trimesh.creation.icosphere(2, radius=0.4)
    r = 16
    w = _winding_number(sphere.triangles, V.cell_centers(r).reshape(-1, 3)).reshape(r, r, r)
    inside = V._inside_piece((sphere.triangles + 0.5) * r, r)
    assert np.array_equal(inside, w > 0.5)
    occ = V.voxelize(sphere, r)
    assert np.array_equal(occ, inside | V._surface_cells((sphere.triangles + 0.5) * r, r))


def test_overlapping_parts_and_unmerged_vertices():
    a = trimesh.creation.box(bounds=[[-0.4, -0.3, -0.3], [0.2, 0.3, 0.3]])
    b = trimesh.creation.box(bounds=[[-0.2, -0.25, -0.2], [0.4, 0.25, 0.4]])
    union = trimesh.util.concatenate([a, b])  # overlapping, not booleaned
    r = 16
    want = V.voxelize(a, r) | V.voxelize(b, r)
    assert np.array_equal(V.voxelize(union, r), want)
    # the overlap is inside even though a global ray parity would count it as outside
    assert V.voxelize(union, r)[r // 2, r // 2, r // 2]
    soup = trimesh.Trimesh(union.triangles.reshape(-1, 3), np.arange(36 * 2).reshape(-1, 3),
                           process=False)  # every triangle has its own vertices
    assert np.array_equal(V.voxelize(soup, r), want)


def test_open_mesh_is_still_filled():
    box = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    top = np.flatnonzero(box.face_normals[:, 2] > 0.9)
    open_box = trimesh.Trimesh(box.vertices, np.delete(box.faces, top, axis=0))
    assert not open_box.is_watertight
    r = 16
    assert _iou(V.voxelize(open_box, r), V.voxelize(box, r)) > 0.95


def test_voxelize_speed_10k_faces():
    mesh = trimesh.creation.icosphere(4, radius=0.45)
    mesh = trimesh.util.concatenate([mesh, mesh.copy().apply_translation([0.02, 0, 0])])
    assert len(mesh.faces) >= 10_000
    V.voxelize(mesh, 32)
    t = time.perf_counter()
    V.voxelize(mesh, 32)
    assert time.perf_counter() - t < 1.0


def test_voxelize_bad_input():
    with pytest.raises(TypeError):
        V.voxelize(trimesh.Scene(), 8)
    with pytest.raises(ValueError):
        V.voxelize(trimesh.creation.box(), 0)
    with pytest.raises(ValueError):
        V.voxelize_in_box(trimesh.creation.box(), [0, 0, 0], -1.0, 8)


# ----------------------------------------------------------------------------- distances, samples


@pytest.mark.parametrize("make", [lambda: trimesh.creation.icosphere(3, radius=0.4),
                                  lambda: trimesh.creation.cylinder(0.3, 0.8, sections=48)])
def test_distance_field_against_exact(make):
    mesh = make()
    r = 16
    d = V.distance_field(mesh, r)
    assert d.shape == (r, r, r) and d.dtype == np.float32
    rng = np.random.default_rng(1)
    idx = rng.integers(0, r, size=(25, 3))
    exact = V.surface_distance_reference(mesh, V.grid_to_points(idx, r))
    got = d[idx[:, 0], idx[:, 1], idx[:, 2]]
    assert np.all(got >= exact - 1e-6)  # samples lie on the surface
    assert np.max(got - exact) < 0.01  # sampling error


def test_sample_surface_on_surface_and_seeded():
    mesh = trimesh.creation.box(extents=(0.5, 0.4, 0.3))
    p = V.sample_surface(mesh, 200, seed=3)
    assert p.shape == (200, 3)
    assert np.allclose(p, V.sample_surface(mesh, 200, seed=3))
    assert not np.allclose(p, V.sample_surface(mesh, 200, seed=4))
    assert V.surface_distance_reference(mesh, p[:20]).max() < 1e-9


# ----------------------------------------------------------------------------- binvox


def test_binvox_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    occ = rng.random((6, 6, 6)) < 0.3
    occ[0, 1, 2], occ[0, 2, 1] = True, False  # an asymmetric voxel to pin the axis order
    path = tmp_path / "x.binvox"
    binvox.write_binvox(path, occ, [0.1, -0.2, 0.3], 1.5)
    back, translate, scale = binvox.read_binvox(path)
    assert np.array_equal(back, occ)
    assert np.allclose(translate, [0.1, -0.2, 0.3]) and scale == 1.5
    raw = path.read_bytes()
    rle = np.frombuffer(raw[raw.index(b"data\n") + 5:], dtype=np.uint8)
    data = np.repeat(rle[0::2], rle[1::2])
    assert data[0 * 36 + 2 * 6 + 1] == 1  # stored index = x * w*h + z * w + y
    (tmp_path / "bad.binvox").write_bytes(b"hello\n")
    with pytest.raises(ValueError):
        binvox.read_binvox(tmp_path / "bad.binvox")


def test_chair_matches_binvox():
    if not (REAL / "chair_model.obj").exists():
        pytest.skip("shared/real_meshes is absent")
    occ_b, translate, scale = binvox.read_binvox(REAL / "chair_model.binvox")
    mesh = trimesh.load(REAL / "chair_model.obj", force="mesh")
    assert not mesh.is_watertight
    occ = V.voxelize_in_box(mesh, translate, scale, occ_b.shape[0])
    iou = _iou(occ, occ_b)
    print(f"chair IoU against binvox: {iou:.3f}")
    assert iou >= 0.8
    assert _iou(occ, occ_b.transpose(0, 2, 1)) < 0.5  # the x-z-y storage order matters
