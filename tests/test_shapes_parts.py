"""The building blocks of mva_tutorial.data.shapes, tested directly: the registry, the palettes,
the ring and wing helpers and the Parts collector."""

import numpy as np
import trimesh

from mva_tutorial.data.shapes import CATEGORIES, SYMMETRY_OF, SYMMETRY_TYPES, parts, registry


def test_the_registry_covers_every_category_once():
    assert registry.CATEGORIES is CATEGORIES and len(set(CATEGORIES)) == 13
    assert list(registry.GENERATORS) == list(CATEGORIES) == list(SYMMETRY_OF)
    assert {t for ts in SYMMETRY_OF.values() for t in ts} <= set(SYMMETRY_TYPES)
    assert all(callable(g) for g in registry.GENERATORS.values())


def test_every_category_has_a_palette_of_hsv_and_jitter_in_0_1():
    assert set(parts.PALETTES) == set(CATEGORIES)
    for category, palette in parts.PALETTES.items():
        assert palette, category
        for part, hsvj in palette.items():
            assert len(hsvj) == 4 and all(type(v) is float and 0 <= v <= 1 for v in hsvj), part


def test_ring_is_a_circle_normal_to_its_axis():
    pts = parts.ring((1.0, 2.0, 3.0), (1.0, 0.0, 0.0), 0.5)
    assert pts.shape == (32, 3)
    np.testing.assert_allclose(np.linalg.norm(pts - (1, 2, 3), axis=1), 0.5)
    np.testing.assert_allclose(pts[:, 0], 1.0)  # in the plane x = 1
    up = parts.ring((0, 0, 0), (0, 0, 1), 1.0, n=8)  # along z: the fixed x, y basis
    np.testing.assert_allclose(up[0], (1, 0, 0), atol=1e-12)


def test_wings_are_a_mirrored_pair():
    P = parts.Parts()
    parts.wings(P, "wing", 0.0, 0.0, 0.3, 0.1, 0.5, 0.1, 0.02, 0.05)
    (_, left), (_, right) = P.items
    np.testing.assert_allclose(np.sort(left.vertices * (1, -1, 1), 0), np.sort(right.vertices, 0),
                               atol=1e-12)


def test_merge_colours_each_part_type_alike_and_labels_the_faces():
    P = parts.Parts()
    P.box("leg", (0.1, 0.1, 1.0), (0.5, 0, 0))
    P.box("leg", (0.1, 0.1, 1.0), (-0.5, 0, 0))
    P.sphere("seat", 0.3, (0, 0, 1))
    palette = {"leg": (0.1, 0.5, 0.5, 0.0), "seat": (0.6, 0.5, 0.5, 0.0), "back": (0, 0, 0, 0)}
    mesh = P.merge(np.random.default_rng(0), palette)
    assert isinstance(mesh, trimesh.Trimesh)
    assert mesh.metadata["part_names"] == ("leg", "seat")
    labels = mesh.metadata["face_part"]
    assert labels.shape == (len(mesh.faces),) and set(labels.tolist()) == {0, 1}
    colours = mesh.visual.face_colors
    for k in (0, 1):
        assert len(np.unique(colours[labels == k], axis=0)) == 1
    assert not (colours[labels == 0][0] == colours[labels == 1][0]).all()
    again = P.merge(np.random.default_rng(0), palette).visual.face_colors
    assert (again == colours).all()


def test_pick_draws_one_option():
    rng = np.random.default_rng(0)
    assert {parts.pick(rng, ("a", "b")) for _ in range(50)} == {"a", "b"}
