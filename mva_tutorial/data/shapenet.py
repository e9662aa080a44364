"""ShapeNetCore as a dataset: find the models of a tree, load one into the canonical frame
(:func:`load_shapenet_mesh`), render and voxelise them through the procedural pipeline's code
(:func:`build_shapenet`) and read them as :class:`ShapeNetDataset`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import warnings
from pathlib import Path

import numpy as np

from ..ops import camera
from ..paths import cache_dir
from .config import INPUT_VIEWS, NOVEL_VIEWS, DatasetConfig, get_config, object_seed, split_counts
from .dataset import MVADataset
from .manifest import SPLITS, file_entry, write_manifest
from .procedural import render_object, run_jobs, save_arrays
from .shapes import normalize_mesh

__all__ = ["SHAPENET_TO_CANONICAL", "SHAPENET_SYNSETS", "find_shapenet_models",
           "load_shapenet_mesh", "build_shapenet", "ShapeNetDataset"]

# ShapeNetCore v2 ``model_normalized.obj`` files have +y up and the front facing -z, with the
# y-z plane as the bilateral symmetry plane (shapenet.org's notes on ShapeNetCore v2). Our
# canonical frame has z up, the front facing +x and y left-right, so x = -z_s, y = -x_s,
# z = y_s (a proper rotation, determinant +1).
SHAPENET_TO_CANONICAL = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

SHAPENET_SYNSETS = {
    "02691156": "aero", "02828884": "bench", "02933112": "cabinet", "02958343": "car",
    "03001627": "chair", "03211117": "display", "03636649": "lamp", "03691459": "speaker",
    "04090263": "rifle", "04256520": "sofa", "04379243": "table", "04401088": "phone",
    "04530566": "vessel",
}


def find_shapenet_models(root: str | os.PathLike, synsets=None) -> list[tuple[str, str, Path]]:
    """``(synset, model_id, obj_path)`` for every ``<root>/<synset>/<model>/models/
    model_normalized.obj`` (ShapeNetCore v2) or ``<root>/<synset>/<model>/model.obj`` (v1)
    under ``root``, sorted; ``synsets`` restricts the synset ids. v1's models are rotated as
    v2's are (:data:`SHAPENET_TO_CANONICAL`): an assumption, not checked on a v1 tree here;
    look at a few renders of yours before training."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"ShapeNet root {root} is not a folder")
    if isinstance(synsets, (str, bytes)):
        raise TypeError(f"synsets must be a list of synset ids such as [{synsets!r}], got the "
                        "bare string (which would be read as its characters)")
    wanted = None if synsets is None else {str(s) for s in synsets}
    found = []
    v2 = sorted(root.glob("*/*/models/model_normalized.obj"))
    for obj in v2 or sorted(root.glob("*/*/model.obj")):
        synset, model = (obj.parts[-4], obj.parts[-3]) if v2 else (obj.parts[-3], obj.parts[-2])
        if wanted is None or synset in wanted:
            found.append((synset, model, obj))
    if not found:
        raise FileNotFoundError(f"no <synset>/<model>/models/model_normalized.obj (or v1's "
                                f"<synset>/<model>/model.obj) under {root}"
                                + (f" for synsets {sorted(wanted)}" if wanted else ""))
    return found


def load_shapenet_mesh(path: str | os.PathLike):
    """Load a ShapeNet model, rotate it into the canonical z-up frame and normalise it.

    ``ValueError`` naming the file for one that trimesh cannot read (a face index out of range,
    a truncated vertex line, ...) or that holds no triangles.
    """
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - trimesh raises anything on a malformed file
        raise ValueError(f"{path} is not a readable mesh ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path} holds no triangles")
    if not np.isfinite(mesh.vertices).all() or float(np.ptp(mesh.vertices, axis=0).max()) == 0:
        raise ValueError(f"{path} has non-finite or coincident vertices")
    try:
        mesh.visual = mesh.visual.to_color()  # textures -> per-vertex colours for the renderer
    except Exception:  # noqa: BLE001 - a model without usable visuals renders grey
        pass
    rot = np.eye(4)
    rot[:3, :3] = SHAPENET_TO_CANONICAL
    mesh.apply_transform(rot)
    return normalize_mesh(mesh)


def _build_shapenet_object(job) -> dict:
    cfg, synset, model, obj_path, split, out = job
    try:
        mesh = load_shapenet_mesh(obj_path)
    except ValueError as e:  # a malformed model: skipped (or raised) by build_shapenet
        return {"skipped": str(obj_path), "reason": str(e)}
    seed = object_seed(cfg, synset, int(hashlib.sha256(model.encode()).hexdigest()[:7], 16))
    arrays = render_object(mesh, camera.sample_cameras(cfg.n_views, seed), cfg)
    category = SHAPENET_SYNSETS.get(synset, synset)
    arrays.update(category=np.array(category), symmetry=np.array("unknown"),
                  object_id=np.array(f"{synset}/{model}"))
    path = Path(out) / split / synset / f"{model}.npz"
    save_arrays(path, arrays)
    return {"object_id": f"{synset}/{model}", "category": category, "symmetry": "unknown",
            "split": split, "seed": seed, **file_entry(out, path)}


def build_shapenet(root, synsets=None, config: str | DatasetConfig = "small", out=None,
                   workers: int = 2, on_error: str = "skip") -> Path:
    """Render and voxelise a ShapeNetCore tree through the procedural pipeline's code.

    Splits are 0.7 / 0.1 / 0.2 per synset, by the sorted model ids. A model that does not load
    (:func:`load_shapenet_mesh`) is skipped with one warning that names every such file and
    their count, and listed in the manifest's ``skipped``; ``on_error="raise"`` stops at the
    first instead. The build writes into a temporary folder beside ``out`` and renames it at the
    end, so a stopped or failed build leaves no partial dataset.
    """
    if on_error not in ("skip", "raise"):
        raise ValueError(f"on_error must be 'skip' or 'raise', got {on_error!r}")
    cfg = get_config(config)
    models = find_shapenet_models(root, synsets)
    key = hashlib.sha256(f"{Path(root).resolve()}|{sorted({m[0] for m in models})}|"
                         f"{len(models)}|{cfg.digest()}".encode()).hexdigest()[:10]
    out = Path(out) if out is not None else cache_dir() / f"shapenet-{key}"
    if (out / "manifest.json").exists():
        return out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"{out} exists and holds no manifest.json (not a built dataset); "
                         "delete it or pass another cache folder")
    tmp = out.with_name(f".{out.name}.building")
    if tmp.exists():
        shutil.rmtree(tmp)  # what an interrupted build left
    try:
        _build_shapenet_into(tmp, root, models, cfg, workers, on_error)
        if out.exists():
            out.rmdir()  # empty (checked above)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out


def _build_shapenet_into(out: Path, root, models, cfg, workers: int, on_error: str) -> None:
    out.mkdir(parents=True)
    jobs = []
    for synset in sorted({m[0] for m in models}):
        mine = [m for m in models if m[0] == synset]
        counts = split_counts(len(mine)) if len(mine) >= 3 else {"train": len(mine)}
        splits = [s for s in SPLITS for _ in range(counts.get(s, 0))]
        jobs += [(cfg, synset, model, str(path), split, str(out))
                 for (_, model, path), split in zip(mine, splits)]
    done = run_jobs(_build_shapenet_object, jobs, workers, "rendering ShapeNet")
    skipped = [r for r in done if "skipped" in r]
    if skipped and on_error == "raise":
        raise ValueError(f"ShapeNet model {skipped[0]['reason']}; on_error='skip' skips such "
                         "models with a warning")
    if skipped:
        warnings.warn(f"skipped {len(skipped)} of {len(done)} ShapeNet models that do not load: "
                      + "; ".join(r["reason"] for r in skipped[:10])
                      + (" ..." if len(skipped) > 10 else ""), stacklevel=3)
    objects = [r for r in done if "skipped" not in r]
    if not objects:
        raise ValueError(f"none of the {len(done)} ShapeNet models under {root} loads")
    write_manifest(out, {"format": 1, "source": "shapenet", "config": dataclasses.asdict(cfg),
                         "digest": cfg.digest(), "objects": objects, "skipped": skipped,
                         "input_views": INPUT_VIEWS, "novel_views": NOVEL_VIEWS})


class ShapeNetDataset(MVADataset):
    """A ShapeNetCore tree as an :class:`MVADataset` (rendered and voxelised on first use).

    Args:
        root: the ShapeNetCore folder (``<root>/<synset>/<model>/models/model_normalized.obj``).
        synsets: synset ids to use (default: all found; the paper's 13 are
            :data:`SHAPENET_SYNSETS`).
        split, n_views, n_novel, views: as for :class:`MVADataset`.
        config: rendering config (image size, grid, views per object).
        cache: where the rendered arrays go (default: a folder under the cache).
        on_error: ``"skip"`` (default) skips a model that does not load, with a warning that
            names it; ``"raise"`` stops the build (which then leaves no folder behind).
    """

    def __init__(self, root, synsets=None, split: str = "train", n_views: int = 4,
                 n_novel: int = 5, config="small", views="first", cache=None, workers: int = 2,
                 on_error: str = "skip"):
        built = build_shapenet(root, synsets, config, cache, workers, on_error)
        super().__init__(split, n_views, n_novel, config=config, root=built, views=views,
                         build=False)
