"""A few procedural meshes written as a ShapeNetCore tree, for the tests that need ShapeNet's
layout and none of its files: ``<root>/<synset>/<model>/models/model_normalized.obj`` with its
``.mtl`` (v2), or ``<root>/<synset>/<model>/model.obj`` (v1), the meshes turned into
ShapeNet's axes (+y up, the front towards -z) so that the loader's rotation brings them back."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mva_tutorial.data.shapenet import SHAPENET_TO_CANONICAL
from mva_tutorial.data.shapes import make_shape

SYNSETS = {"03001627": "chair", "04379243": "table"}  # two of the paper's 13


def write_obj(mesh, folder: Path, stem: str, colour=(0.7, 0.4, 0.2)) -> Path:
    """``folder/<stem>.obj`` and its ``<stem>.mtl`` (one diffuse material): ShapeNet's form."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{stem}.mtl").write_text(
        f"newmtl material_0\nKa 0 0 0\nKd {colour[0]} {colour[1]} {colour[2]}\nKs 0 0 0\n"
        "d 1\nillum 2\n")
    lines = [f"mtllib {stem}.mtl"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
    lines.append("usemtl material_0")
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path = folder / f"{stem}.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_shapenet_tree(root: Path, models_per_synset: int = 5, layout: str = "v2") -> Path:
    """``root`` filled with ``models_per_synset`` procedural meshes of each of :data:`SYNSETS`;
    returns ``root``."""
    to_shapenet = np.linalg.inv(SHAPENET_TO_CANONICAL)
    for synset, category in SYNSETS.items():
        for i in range(models_per_synset):
            mesh, _ = make_shape(category, i)
            mesh = mesh.copy()
            mesh.vertices = mesh.vertices @ to_shapenet.T
            model = f"{i:04d}{synset[:4]}fixture"
            folder = root / synset / model
            if layout == "v2":
                write_obj(mesh, folder / "models", "model_normalized")
            else:
                write_obj(mesh, folder, "model")
    return root
