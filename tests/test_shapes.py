"""Tests for mva_tutorial.data.shapes: normalisation, determinism, variety, symmetry in
shape+colour."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import trimesh

from mva_tutorial.data.shapes import (
    CATEGORIES,
    SYMMETRY_OF,
    SYMMETRY_TYPES,
    describe,
    make_shape,
    normalize_mesh,
)

SEEDS = (0, 1, 2)


@functools.cache
def _shape(category: str, seed: int) -> tuple[trimesh.Trimesh, str]:
    """Cached make_shape (callers must not modify the mesh)."""
    return make_shape(category, seed)


def _rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _transforms(sym: str, rng: np.random.Generator) -> list[np.ndarray]:
    """3x3 matrices that generate the symmetry group (written here, independent of symmetry.py)."""
    if sym == "reflect_y":
        return [np.diag([1.0, -1.0, 1.0])]
    if sym == "rot2_z":
        return [_rot_z(np.pi)]
    if sym == "rot4_z":
        return [_rot_z(np.pi / 2), _rot_z(np.pi)]
    if sym == "rot_cont_z":
        return [_rot_z(a) for a in rng.uniform(0, 2 * np.pi, 4)]
    raise AssertionError(f"unexpected symmetry {sym}")


def _dist_to_same_colour(mesh: trimesh.Trimesh, pts: np.ndarray, colours: np.ndarray,
                         tol: float) -> np.ndarray:
    """(N,) exact distance from each point to the mesh faces of its colour (inf beyond tol).

    Candidate faces are those whose bounding box, grown by ``tol``, contains the point.
    """
    tris = mesh.triangles
    lo, hi = tris.min(1) - tol, tris.max(1) + tol
    fc = mesh.visual.face_colors
    out = np.full(len(pts), np.inf)
    for k, (p, c) in enumerate(zip(pts, colours)):
        cand = np.flatnonzero(np.all((lo <= p) & (p <= hi), 1) & np.all(fc == c, 1))
        if cand.size:
            q = trimesh.triangles.closest_point(tris[cand], np.repeat(p[None], cand.size, 0))
            out[k] = np.linalg.norm(q - p, axis=1).min()
    return out


def _symmetry_error(mesh: trimesh.Trimesh, matrix: np.ndarray, tol: float, n: int = 200,
                    seed: int = 0) -> float:
    """Largest distance from transformed surface samples to the surface of the same colour."""
    pts, fidx = trimesh.sample.sample_surface(mesh, n, seed=seed)
    d = _dist_to_same_colour(mesh, pts @ matrix.T, mesh.visual.face_colors[fidx], tol)
    return float(d.max())


def _seeds_covering(category: str) -> list[int]:
    """SEEDS plus, for each symmetry type the category can produce, the first seed giving it."""
    seeds, found = list(SEEDS), set()
    for s in range(60):
        sym = _shape(category, s)[1]
        if sym not in found:
            found.add(sym)
            seeds.append(s)
        if found == set(SYMMETRY_OF[category]):
            break
    assert found == set(SYMMETRY_OF[category]), (category, found)
    return sorted(set(seeds))


@pytest.mark.parametrize("category", CATEGORIES)
def test_normalised_coloured_deterministic(category):
    for seed in SEEDS:
        mesh, sym = make_shape(category, seed)
        assert sym in SYMMETRY_OF[category] and sym in SYMMETRY_TYPES
        v = np.asarray(mesh.vertices)
        assert len(mesh.faces) > 0 and np.isfinite(v).all()
        assert len(mesh.faces) <= 5000
        lo, hi = v.min(0), v.max(0)
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-6)
        assert abs(np.linalg.norm(hi - lo) - 1.0) < 1e-6
        fc = mesh.visual.face_colors
        assert fc.shape == (len(mesh.faces), 4) and fc.dtype == np.uint8
        assert len(np.unique(fc, axis=0)) >= 2  # at least two part types
        assert mesh.metadata["symmetry"] == sym and mesh.metadata["category"] == category
        assert mesh.metadata["face_part"].shape == (len(mesh.faces),)
        again, sym2 = make_shape(category, seed)
        assert sym2 == sym
        np.testing.assert_array_equal(again.vertices, mesh.vertices)
        np.testing.assert_array_equal(again.faces, mesh.faces)
        np.testing.assert_array_equal(again.visual.face_colors, fc)
        other = make_shape(category, seed + 100)[0]
        assert other.vertices.shape != v.shape or not np.allclose(other.vertices, v)


@pytest.mark.parametrize("category", CATEGORIES)
def test_recorded_symmetry_holds_in_shape_and_colour(category):
    rng = np.random.default_rng(0)
    for seed in _seeds_covering(category):
        mesh, sym = _shape(category, seed)
        tol = 0.015 if sym == "rot_cont_z" else 1e-5
        for m in _transforms(sym, rng):
            err = _symmetry_error(mesh, m, tol, seed=seed)
            assert err <= tol, f"{category} seed {seed} {sym}: error {err}"


def test_symmetry_check_can_fail():
    # chairs have their back on -x: mirroring x -> -x must not map the chair onto itself
    mesh, sym = _shape("chair", next(s for s in range(50) if _shape("chair", s)[1] == "reflect_y"))
    assert _symmetry_error(mesh, np.diag([-1.0, 1.0, 1.0]), 0.01) > 0.01
    # a reflect_y object with its colours swapped on one side fails the colour check
    bad = mesh.copy()
    centres = bad.triangles_center
    fc = bad.visual.face_colors.copy()
    fc[centres[:, 1] > 0.05] = [255, 0, 255, 255]
    bad.visual.face_colors = fc
    assert _symmetry_error(bad, np.diag([1.0, -1.0, 1.0]), 1e-5, n=400) > 1e-5


def _part_centre(mesh, part, axis):
    names = mesh.metadata["part_names"]
    faces = mesh.metadata["face_part"] == names.index(part)
    return float(np.average(mesh.triangles_center[faces, axis], weights=mesh.area_faces[faces]))


def test_canonical_orientation():
    for seed in range(6):
        chair, sym = _shape("chair", seed)
        if sym == "reflect_y":
            assert _part_centre(chair, "back", 0) < 0  # backrest on -x
        assert _part_centre(_shape("sofa", seed)[0], "frame", 0) < 0  # backrest on -x
        assert _part_centre(_shape("display", seed)[0], "screen", 0) > 0  # faces +x
        assert _part_centre(_shape("cabinet", seed)[0], "door", 0) > 0
        assert _part_centre(_shape("phone", seed)[0], "screen", 0) > 0
        for cat in ("rifle", "vessel", "car"):
            ext = _shape(cat, seed)[0].extents
            assert ext[0] == ext.max(), (cat, seed, ext)  # long along x
        aero = _shape("aero", seed)[0]
        body = aero.metadata["face_part"] == aero.metadata["part_names"].index("body")
        body_ext = np.ptp(aero.triangles[body].reshape(-1, 3), axis=0)
        assert body_ext[0] > 3 * body_ext[1]  # fuselage along x
        lamp = _shape("lamp", seed)[0]
        assert _part_centre(lamp, "base", 2) < _part_centre(lamp, "shade", 2)  # z up


@pytest.mark.parametrize("category", CATEGORIES)
def test_variety_within_category(category):
    meshes = [_shape(category, s)[0] for s in range(8)]
    ext = np.array([m.extents for m in meshes])
    assert ext.std(0).max() > 0.01
    faces = {len(m.faces) for m in meshes}
    colours = {m.visual.face_colors[0].tobytes() for m in meshes}
    assert len(faces) >= 2
    assert len(colours) >= 4


def test_make_shape_errors():
    with pytest.raises(ValueError, match="valid names: aero"):
        make_shape("airplane", 0)
    with pytest.raises(ValueError, match="seed"):
        make_shape("chair", -1)
    with pytest.raises(TypeError, match="seed"):
        make_shape("chair", 1.5)
    with pytest.raises(TypeError, match="seed"):
        make_shape("chair", True)
    assert len(describe().splitlines()) == len(CATEGORIES)


def test_normalize_mesh():
    box = trimesh.creation.box(extents=(2.0, 4.0, 6.0))
    box.apply_translation((3.0, -1.0, 7.0))
    box.visual.face_colors = [10, 20, 30, 255]
    out = normalize_mesh(box)
    assert out is not box and np.allclose(box.bounds[0], (2.0, -3.0, 4.0))  # input untouched
    np.testing.assert_allclose(out.bounds, np.array([[-1, -2, -3], [1, 2, 3]]) / np.sqrt(56))
    assert (out.visual.face_colors == [10, 20, 30, 255]).all()
    with pytest.raises(ValueError, match="no faces"):
        normalize_mesh(trimesh.Trimesh())
    nan = box.copy()
    nan.vertices[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        normalize_mesh(nan)
    flat = trimesh.Trimesh(vertices=np.ones((3, 3)), faces=[[0, 1, 2]], process=False)
    with pytest.raises(ValueError, match="zero size"):
        normalize_mesh(flat)
    with pytest.raises(TypeError):
        normalize_mesh(np.zeros((3, 3)))
