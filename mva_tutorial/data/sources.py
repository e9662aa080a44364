"""Where a run's objects come from: ``--data procedural`` (the default) or ``--data
shapenet:PATH[:SYNSETS]``, the same option on ``train``, ``evaluate``, ``reproduce`` and
``data build``.

``procedural`` is the package's own 13 categories (:mod:`.procedural`). ``shapenet:PATH`` is a
ShapeNetCore tree: PATH holds one folder per synset (``02691156/`` ...), each one folder per
model, with ``models/model_normalized.obj`` (ShapeNetCore v2) or ``model.obj`` (v1). SYNSETS
is a comma-separated list of synset ids (default: the paper's 13, those of
:data:`~mva_tutorial.data.shapenet.SHAPENET_SYNSETS` that the tree holds). Either way the
objects are rendered and voxelised once, by the same code, into a folder of the cache, and
split 0.7 / 0.1 / 0.2 per category (the paper's section 4).

>>> parse_data("procedural")
DataSource(kind='procedural', path=None, synsets=None)
>>> parse_data("shapenet:/data/ShapeNetCore.v2:03001627,04379243").synsets
('03001627', '04379243')
>>> parse_data("imagenet:/x")
Traceback (most recent call last):
...
ValueError: --data must be 'procedural' or 'shapenet:PATH[:SYNSETS]', got 'imagenet:/x'
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from .config import DatasetConfig, get_config
from .manifest import SPLITS
from .procedural import ensure_dataset

__all__ = ["DataSource", "parse_data", "prepare_data", "PROCEDURAL", "shapenet_layout"]

PROCEDURAL = "procedural"


@dataclasses.dataclass(frozen=True)
class DataSource:
    """A parsed ``--data``: ``kind`` ``"procedural"`` or ``"shapenet"``, the tree's ``path`` and
    the ``synsets`` asked for (None: the paper's 13 that the tree holds)."""

    kind: str
    path: Path | None = None
    synsets: tuple[str, ...] | None = None

    def __str__(self) -> str:
        if self.kind == PROCEDURAL:
            return PROCEDURAL
        tail = f":{','.join(self.synsets)}" if self.synsets else ""
        return f"shapenet:{self.path}{tail}"


def parse_data(spec: str | DataSource | None) -> DataSource:
    """The :class:`DataSource` of a ``--data`` value (None: procedural); ``ValueError`` naming
    the accepted forms otherwise. The path is not checked here (:func:`prepare_data` does)."""
    if isinstance(spec, DataSource):
        return spec
    if spec is None or spec == PROCEDURAL:
        return DataSource(PROCEDURAL)
    if not isinstance(spec, str) or not spec.startswith("shapenet:") or spec == "shapenet:":
        raise ValueError("--data must be 'procedural' or 'shapenet:PATH[:SYNSETS]', got "
                         f"{spec!r}")
    rest = spec[len("shapenet:"):]
    path, sep, tail = rest.rpartition(":")
    if not sep:  # no synsets
        return DataSource("shapenet", Path(rest).expanduser(), None)
    wanted = tuple(s.strip() for s in tail.split(",") if s.strip())
    bad = [s for s in wanted if not (s.isdigit() and len(s) == 8)]
    if bad or not wanted:
        raise ValueError("--data shapenet:PATH:SYNSETS takes 8-digit synset ids such as "
                         f"03001627 (chair), got {tail!r}")
    return DataSource("shapenet", Path(path).expanduser(), wanted)


def shapenet_layout(root: str | os.PathLike) -> str:
    """``"v2"`` or ``"v1"``: which ShapeNetCore layout the tree at ``root`` has, by its first
    model; ``FileNotFoundError`` saying what a ShapeNetCore tree holds when it is neither."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"--data shapenet:{root}: no such folder")
    if next(root.glob("*/*/models/model_normalized.obj"), None) is not None:
        return "v2"
    if next(root.glob("*/*/model.obj"), None) is not None:
        return "v1"
    hint = ""
    if next(root.glob("*/models/model_normalized.obj"), None) is not None or \
            next(root.glob("*/model.obj"), None) is not None:
        hint = f" ({root} looks like one synset's folder: name its parent)"
    raise FileNotFoundError(
        f"--data shapenet:{root} is not a ShapeNetCore tree{hint}: it should hold one folder "
        "per synset (02691156/, 03001627/, ...), each with one folder per model holding "
        "models/model_normalized.obj (ShapeNetCore v2) or model.obj (v1)")


def prepare_data(source: str | DataSource | None, config: str | DatasetConfig,
                 splits: tuple[str, ...] = SPLITS, workers: int = 2) -> Path:
    """The folder of the built dataset ``source`` gives at ``config`` (its image size, grid
    and views), building what is missing: the procedural splits asked for, or a ShapeNet
    tree's renders (all splits at once, cached by the tree, the synsets and the config)."""
    from .shapenet import SHAPENET_SYNSETS, build_shapenet

    src, cfg = parse_data(source), get_config(config)
    if src.kind == PROCEDURAL:
        return ensure_dataset(cfg, splits=splits, workers=workers)
    shapenet_layout(src.path)
    synsets = src.synsets
    if synsets is None:
        have = {p.name for p in src.path.iterdir() if p.is_dir()}
        synsets = tuple(s for s in SHAPENET_SYNSETS if s in have) or None
    return build_shapenet(src.path, synsets, cfg, workers=workers)
