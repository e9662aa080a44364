"""The dataset: what it holds (:mod:`.config`), building, verifying and repairing it
(:mod:`.procedural`), its manifest (:mod:`.manifest`), the torch Dataset (:mod:`.dataset`) and
ShapeNet (:mod:`.shapenet`); every public name of those modules is importable from here. The
command line ``python -m mva_tutorial.data build`` is :func:`mva_tutorial.data.cli.main`.
"""

from ..namespace import lazy_exports
from .config import (
    CONFIGS,
    INPUT_VIEWS,
    NOVEL_VIEWS,
    DatasetConfig,
    dataset_root,
    get_config,
    object_seed,
    split_counts,
)
from .dataset import MVADataset
from .manifest import (
    ENTRY_KEYS,
    SPLITS,
    built_splits,
    check_manifest,
    check_manifest_config,
    file_entry,
    file_problem,
    load_manifest,
    load_object,
    manifest_hash,
    object_path,
    sha256_file,
    write_manifest,
)
from .procedural import (
    BuildReport,
    build,
    build_dataset,
    ensure_dataset,
    render_object,
    run_jobs,
    save_arrays,
)
from .shapenet import (
    SHAPENET_SYNSETS,
    SHAPENET_TO_CANONICAL,
    ShapeNetDataset,
    build_shapenet,
    find_shapenet_models,
    load_shapenet_mesh,
)
from .shapes import CATEGORIES, normalize_mesh

__all__ = ["DatasetConfig", "CONFIGS", "INPUT_VIEWS", "NOVEL_VIEWS", "get_config",
           "split_counts", "object_seed", "dataset_root", "CATEGORIES", "normalize_mesh", "build",
           "build_dataset", "BuildReport", "ensure_dataset", "render_object", "save_arrays",
           "run_jobs", "load_manifest", "check_manifest", "check_manifest_config", "object_path",
           "file_problem", "load_object", "manifest_hash", "built_splits", "ENTRY_KEYS", "SPLITS",
           "file_entry", "sha256_file", "write_manifest", "MVADataset", "ShapeNetDataset",
           "SHAPENET_SYNSETS", "SHAPENET_TO_CANONICAL", "find_shapenet_models",
           "load_shapenet_mesh", "build_shapenet"]

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("manifest", "render", "sources")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)
