"""Procedural meshes for the paper's 13 ShapeNet categories, built from trimesh primitives.

One small generator per category assembles an object from closed primitives (boxes, rods and
frusta, capsules, spheres, convex extrusions) with random proportions, part counts and
sub-types, colours every part by its type (all legs alike, all wheels alike), concatenates
the parts into one mesh (parts may overlap; no boolean operations) and normalises it.

Convention: the canonical frame of DESIGN.md section 1. z is up, the left-right axis is y,
the front faces +x: chair and sofa backrests are on -x; screens, doors and drivers face +x;
fuselage, barrel and hull run along x. Every object is built symmetric about the plane y = 0
(``reflect_y``) or about the z axis through x = y = 0 (``rot2_z``, ``rot4_z``,
``rot_cont_z``), so centring its bounding box keeps the symmetry. Colours follow the part
types, so the recorded symmetry holds for appearance too. Round parts are 32-gons, so a
continuous symmetry holds up to r (1 - cos(pi / 32)) ~ 0.005 r.

Layout: this package's face is the public API below (``from mva_tutorial.data.shapes import
make_shape, CATEGORIES``); its modules are :mod:`~mva_tutorial.data.shapes.registry` (the
categories, their symmetry types and the category -> generator table ``GENERATORS``),
:mod:`~mva_tutorial.data.shapes.generators` (aero, car, display, phone, rifle, speaker, vessel),
:mod:`~mva_tutorial.data.shapes.furniture` (bench, cabinet, chair, lamp, sofa, table) and
:mod:`~mva_tutorial.data.shapes.parts` (the ``Parts`` primitive collector, the ring, wing and
colour helpers and the per-category palettes ``PALETTES``).

``make_shape(category, seed)`` returns the normalised mesh (face colours RGBA uint8 in
``mesh.visual.face_colors``; ``mesh.metadata`` holds ``category``, ``seed``, ``symmetry``,
``part_names`` and ``face_part``, the (F,) index of each face's part type) and its symmetry.
"""

from __future__ import annotations

import numpy as np
import trimesh

from ...ops.input_checks import check_positive_int
from .parts import PALETTES, Parts
from .registry import CATEGORIES, GENERATORS, SYMMETRY_OF, SYMMETRY_TYPES

__all__ = ["CATEGORIES", "SYMMETRY_OF", "SYMMETRY_TYPES", "describe", "make_shape",
           "normalize_mesh"]


def normalize_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Return a copy of ``mesh`` with its axis-aligned bounding box centred and diagonal 1.

    Vertices ``(V, 3)`` are shifted by minus the bbox centre and scaled by 1 / diagonal, so
    the result lies in [-0.5, 0.5]^3 (DESIGN.md section 1). Faces and visuals are kept.
    Raises ``ValueError`` for a mesh without faces, with non-finite vertices or with a
    zero-size bounding box.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise ValueError("mesh has no faces: nothing to normalise (load a non-empty mesh)")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.isfinite(v).all():
        raise ValueError("mesh has non-finite (NaN or inf) vertices; clean the mesh first")
    used = v[np.unique(mesh.faces)]
    lo, hi = used.min(0), used.max(0)
    diag = float(np.linalg.norm(hi - lo))
    if diag <= 1e-12:
        raise ValueError(f"mesh bounding box has zero size (diagonal {diag}); cannot normalise")
    out = mesh.copy()
    out.vertices = (v - (lo + hi) / 2) / diag
    return out


def make_shape(category: str, seed: int) -> tuple[trimesh.Trimesh, str]:
    """Build one procedural object of ``category``; deterministic for (category, seed).

    Returns the normalised mesh (vertices ``(V, 3)``, faces ``(F, 3)``, face colours
    ``(F, 4)`` uint8) in the canonical frame (see the module docstring) and the symmetry
    type it is built with, one of `SYMMETRY_TYPES` (for analysis only; training never
    uses it). Raises ``ValueError`` for an unknown category or a negative seed and
    ``TypeError`` for a seed that is not an int.
    """
    if category not in GENERATORS:
        raise ValueError(f"unknown category {category!r}; valid names: {', '.join(CATEGORIES)}")
    seed = check_positive_int(seed, "seed", minimum=0)
    geo, col = (np.random.default_rng(s) for s in
                np.random.SeedSequence([CATEGORIES.index(category), seed]).spawn(2))
    parts = Parts()
    sym = GENERATORS[category](geo, parts)
    mesh = normalize_mesh(parts.merge(col, PALETTES[category]))
    mesh.metadata.update(category=category, seed=seed, symmetry=sym)
    return mesh, sym


def describe() -> str:
    """One line per category: its name and the symmetry types its sub-types produce."""
    return "\n".join(f"{c:8s} {', '.join(SYMMETRY_OF[c])}" for c in CATEGORIES)
