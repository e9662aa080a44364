"""What a dataset holds: :class:`DatasetConfig`, the named configs :data:`CONFIGS` (``tiny``,
``small``), the views of each object (:data:`INPUT_VIEWS`, :data:`NOVEL_VIEWS`), the splits'
sizes and where a built dataset lives.

A preset name of :mod:`mva_tutorial.training.run_config` (``reduced``, ``small``, ``tiny``) means
one of these configs: :func:`mva_tutorial.training.run_config.dataset_config`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

from ..ops import camera
from ..ops.input_checks import check_positive_int
from ..paths import cache_dir
from .shapes import CATEGORIES

INPUT_VIEWS = (0, 1, 2, 3, 4)  # the candidate input views of every object
NOVEL_VIEWS = (5, 6, 7, 8, 9)  # the novel views the renderer is trained and scored on


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """What a dataset holds. Two configs with the same fields build identical arrays.

    >>> cfg = DatasetConfig("demo", objects_per_category=3, image_size=32, grid=16)
    >>> cfg.n_views, len(cfg.categories), len(cfg.digest())
    (10, 13, 10)
    """

    name: str
    objects_per_category: int
    image_size: int = 64
    grid: int = 32
    n_views: int = 10
    fov_deg: float = camera.FOV_DEG
    seed: int = 0
    categories: tuple[str, ...] = CATEGORIES

    def __post_init__(self):
        for name in ("objects_per_category", "image_size", "grid"):
            check_positive_int(getattr(self, name), f"DatasetConfig.{name}")
        if self.n_views != len(INPUT_VIEWS) + len(NOVEL_VIEWS):
            raise ValueError(f"DatasetConfig.n_views must be {len(INPUT_VIEWS) + len(NOVEL_VIEWS)}"
                             f" (views {INPUT_VIEWS} are inputs, {NOVEL_VIEWS} novel), got "
                             f"{self.n_views}")
        unknown = sorted(set(self.categories) - set(CATEGORIES))
        if unknown or not self.categories:
            raise ValueError(f"DatasetConfig.categories must be a non-empty subset of "
                             f"{CATEGORIES}, got unknown {unknown}")

    def digest(self) -> str:
        """10 hex digits of the SHA-256 of every field: the dataset's identity."""
        blob = json.dumps(dataclasses.asdict(self), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:10]


CONFIGS = {
    "tiny": DatasetConfig("tiny", objects_per_category=4, image_size=32, grid=16),
    "small": DatasetConfig("small", objects_per_category=50),
    # the paper's renders (section 4): 224 x 224 images, a 32^3 grid; meant for --data shapenet
    "paper": DatasetConfig("paper", objects_per_category=50, image_size=224, grid=32),
}


def get_config(config: str | DatasetConfig) -> DatasetConfig:
    """The :class:`DatasetConfig` of a dataset name (a config is returned as it is).

    >>> get_config("tiny").grid
    16
    """
    if isinstance(config, DatasetConfig):
        return config
    if config not in CONFIGS:
        raise ValueError(f"unknown dataset config {config!r}; choose one of {sorted(CONFIGS)}")
    return CONFIGS[config]


def split_counts(n: int) -> dict[str, int]:
    """Objects per split for ``n`` objects of a category (0.7 / 0.1 / 0.2, at least 1 each).

    >>> split_counts(50)
    {'train': 35, 'val': 5, 'test': 10}
    """
    if n < 3:
        raise ValueError(f"need at least 3 objects per category for 3 splits, got {n}")
    test, val = max(1, round(0.2 * n)), max(1, round(0.1 * n))
    return {"train": n - test - val, "val": val, "test": test}


def object_seed(cfg: DatasetConfig, category: str, index: int) -> int:
    """A stable seed per object (independent of Python's hash randomisation)."""
    blob = f"{cfg.seed}/{category}/{index}".encode()
    return int.from_bytes(hashlib.sha256(blob).digest()[:4], "little")


def dataset_root(config: str | DatasetConfig, root: str | os.PathLike | None = None) -> Path:
    """The folder of a built dataset: ``<cache>/<name>-<digest>`` unless ``root`` is given."""
    cfg = get_config(config)
    return Path(root) if root is not None else cache_dir() / f"{cfg.name}-{cfg.digest()}"
