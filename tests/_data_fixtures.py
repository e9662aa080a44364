"""A small procedural dataset for the data tests: 3 categories x 3 objects, 32-pixel images and
a 16^3 grid, built into a temporary folder (seconds, no cache). Each test module's ``built``
fixture calls :func:`build_small`."""

import shutil
from pathlib import Path

from mva_tutorial import data

CFG = data.DatasetConfig("unit", objects_per_category=3, image_size=32, grid=16,
                         categories=("table", "chair", "lamp"))  # not alphabetical


def build_small(tmp_path_factory) -> Path:
    """The folder of :data:`CFG` built once for the calling module (9 objects: 1/1/1 a split
    per category)."""
    return data.build_dataset(CFG, tmp_path_factory.mktemp("ds") / "unit", workers=2)


def copy_dataset(built: Path, tmp_path: Path, name: str = "copy") -> Path:
    """A copy of a built dataset folder under ``tmp_path`` (for tests that damage it)."""
    shutil.copytree(built, tmp_path / name)
    return tmp_path / name
