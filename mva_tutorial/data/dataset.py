"""The torch Dataset over a built procedural dataset folder: :class:`MVADataset` (the
ShapeNet one, :class:`~mva_tutorial.data.shapenet.ShapeNetDataset`, subclasses it). Both are
importable from :mod:`mva_tutorial.data`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from ..ops.input_checks import check_positive_int
from .config import INPUT_VIEWS, NOVEL_VIEWS, dataset_root
from .manifest import SPLITS, check_manifest_config, load_object
from .procedural import ensure_dataset

__all__ = ["MVADataset"]


class MVADataset(Dataset):
    """Objects of one split, each with ``n_views`` input views and ``n_novel`` novel views.

    Args:
        split: ``"train"``, ``"val"`` or ``"test"``.
        n_views: input views per item (1 to 5), chosen among views 0-4.
        n_novel: novel views per item (0 to 5), views 5-9 in order.
        config: dataset config name (``"tiny"``, ``"small"``) or a :class:`DatasetConfig`.
        root: a dataset folder (default: the cache folder of ``config``, built on first use).
        views: ``"first"`` (views 0..n_views-1, the default), ``"random"`` (a random subset in
            random order, for training) or an explicit sequence of view indices in 0-4.
        lazy: read each object's file when the item is asked for, not all of them at once
            (a ShapeNet-sized split does not fit in memory; DataLoader workers read in
            parallel: ``train --workers N``).

    Items (torch tensors unless noted), with K = n_views, K' = n_novel:
        ``rgb (K, 3, H, W)`` float in [0, 1], ``mask (K, 1, H, W)`` bool, ``K (3, 3)``,
        ``cam2world (K, 4, 4)``, ``nocs (K, 3, H, W)`` in [0, 1] (0 on background),
        ``depth (K, 1, H, W)``, ``occupancy (R, R, R)`` bool, ``distance_field (1, R, R, R)``,
        ``novel_rgb (K', 3, H, W)``, ``novel_mask (K', 1, H, W)``, ``novel_depth
        (K', 1, H, W)``, ``novel_cam2world
        (K', 4, 4)``, ``view_ids (K,)``, and the strings ``category``, ``symmetry``,
        ``object_id`` (symmetry is for analysis only; training never reads it).
    """

    def __init__(self, split: str, n_views: int = 4, n_novel: int = 5, config="small",
                 root: str | os.PathLike | None = None, views="first", build: bool = True,
                 lazy: bool = False):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        n_views = check_positive_int(n_views, "n_views", maximum=len(INPUT_VIEWS))
        n_novel = check_positive_int(n_novel, "n_novel", minimum=0, maximum=len(NOVEL_VIEWS))
        named = isinstance(views, str) and views in ("first", "random")
        listed = (not isinstance(views, str) and hasattr(views, "__len__")
                  and len(views) == n_views and len(set(views)) == n_views
                  and set(views) <= set(INPUT_VIEWS))
        if not (named or listed):
            raise ValueError(f"views must be 'first', 'random' or {n_views} distinct indices in "
                             f"0-4, got {views!r}")
        if root is None or build:
            self.root = (ensure_dataset(config, root, splits=(split,)) if build
                         else dataset_root(config))
        else:
            self.root = Path(root)
        self.manifest = check_manifest_config(self.root, config)
        self.split, self.n_views, self.n_novel, self.views = split, n_views, n_novel, views
        self.entries = [e for e in self.manifest["objects"] if e["split"] == split]
        self.objects = None if lazy else [load_object(self.root, e) for e in self.entries]

    def __len__(self) -> int:
        return len(self.entries)

    def _view_ids(self) -> list[int]:
        if self.views == "first":
            return list(INPUT_VIEWS[: self.n_views])
        if self.views == "random":
            return torch.randperm(len(INPUT_VIEWS))[: self.n_views].tolist()
        return list(self.views)

    def __getitem__(self, index: int) -> dict:
        o = self.objects[index] if self.objects is not None else \
            load_object(self.root, self.entries[index])
        ids = self._view_ids()
        novel = list(NOVEL_VIEWS[: self.n_novel])

        def rgb(v):
            return torch.from_numpy(o["rgb"][v]).permute(0, 3, 1, 2).float() / 255.0

        def mask(v):
            return torch.from_numpy(o["mask"][v])[:, None]

        return {
            "rgb": rgb(ids), "mask": mask(ids),
            "K": torch.from_numpy(o["K"]),
            "cam2world": torch.from_numpy(o["cam2world"][ids]),
            "nocs": torch.from_numpy(o["nocs"][ids].astype(np.float32) / 65535).permute(0, 3, 1, 2),
            "depth": torch.from_numpy(o["depth"][ids])[:, None],
            "occupancy": torch.from_numpy(o["occupancy"]),
            "distance_field": torch.from_numpy(o["distance_field"].astype(np.float32))[None],
            "novel_rgb": rgb(novel), "novel_mask": mask(novel),
            "novel_depth": torch.from_numpy(o["depth"][novel])[:, None],
            "novel_cam2world": torch.from_numpy(o["cam2world"][novel]),
            "view_ids": torch.tensor(ids),
            "category": str(o["category"]), "symmetry": str(o["symmetry"]),
            "object_id": str(o["object_id"]),
        }
