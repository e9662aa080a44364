"""The category registry of :mod:`mva_tutorial.data.shapes`: the 13 categories, the symmetry types
each one can produce and the generator that builds it.

>>> len(CATEGORIES), CATEGORIES[0], SYMMETRY_OF["table"]
(13, 'aero', ('rot4_z', 'rot2_z', 'rot_cont_z'))
>>> sorted(GENERATORS) == sorted(CATEGORIES)
True
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import furniture, generators
from .parts import Parts

CATEGORIES = ("aero", "bench", "cabinet", "car", "chair", "display", "lamp", "speaker",
              "rifle", "sofa", "table", "phone", "vessel")
SYMMETRY_TYPES = ("identity", "reflect_y", "rot2_z", "rot4_z", "rot_cont_z")  # symmetry.TYPES
SYMMETRY_OF = {  # the symmetry types each generator can produce (sub-type decides)
    "aero": ("reflect_y",), "bench": ("reflect_y", "rot2_z"), "cabinet": ("reflect_y",),
    "car": ("reflect_y",), "chair": ("reflect_y", "rot4_z", "rot_cont_z"),
    "display": ("reflect_y",), "lamp": ("rot_cont_z", "reflect_y"),
    "speaker": ("reflect_y", "rot_cont_z"), "rifle": ("reflect_y",), "sofa": ("reflect_y",),
    "table": ("rot4_z", "rot2_z", "rot_cont_z"), "phone": ("reflect_y",),
    "vessel": ("reflect_y",),
}

Generator = Callable[[np.random.Generator, Parts], str]
"""``generator(rng, P) -> symmetry type``: fills the collector ``P`` from ``rng``."""

GENERATORS: dict[str, Generator] = {
    "aero": generators.aero, "bench": furniture.bench, "cabinet": furniture.cabinet,
    "car": generators.car, "chair": furniture.chair, "display": generators.display,
    "lamp": furniture.lamp, "speaker": generators.speaker, "rifle": generators.rifle,
    "sofa": furniture.sofa, "table": furniture.table, "phone": generators.phone,
    "vessel": generators.vessel}
"""Category name -> its generator (:mod:`.generators` or :mod:`.furniture`)."""
