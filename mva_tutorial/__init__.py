"""mva_tutorial: Object-Centric Multi-View Aggregation (Tulsiani et al.), taught end to end.

Modules (see DESIGN.md for the conventions):

- :mod:`mva_tutorial.ops.symmetry` symmetry types, closures, exact distances, L_c and L_s
- :mod:`mva_tutorial.ops.camera`   cameras, sampling, project / unproject, look-at
- :mod:`mva_tutorial.data.shapes`   the 13 procedural categories
- :mod:`mva_tutorial.data.render`   headless pyrender: rgb, mask, depth, NOCS
- :mod:`mva_tutorial.ops.voxels`   voxelisation, distance fields, grid <-> coordinates
- :mod:`mva_tutorial.data`     dataset build, manifest, torch Dataset, ShapeNet reader
- :mod:`mva_tutorial.ops.splat`    trilinear splatting, lifting with closures, view averaging
- :mod:`mva_tutorial.models`   UNet2D, UNet3D, heads, renderer, MultiViewAggregator
- :mod:`mva_tutorial.models.methods`  the trainable methods (ours, its ablations, the baselines)
- :mod:`mva_tutorial.training.run_config` the presets (reduced, tiny) and :class:`TrainConfig`
- :mod:`mva_tutorial.training.train`    the training run: setup
(:mod:`mva_tutorial.training.run_state`), steps,
  finish
- :mod:`mva_tutorial.evaluation` the metrics over a split, its worker processes, the results
- :mod:`mva_tutorial.evaluation.evaluate` the evaluation job and its command line
- :mod:`mva_tutorial.models.pretrained` checkpoints (digest, save, load, upgrade) and a run's files

``mva_tutorial.load_pretrained(name)`` loads a shipped checkpoint.
"""

from .version import __version__

__all__ = ["__version__", "load_pretrained"]


def __getattr__(name: str):
    # `mva_tutorial.load_pretrained` without importing torch-heavy modules at package import.
    if name == "load_pretrained":
        from .models.pretrained import load_pretrained

        return load_pretrained
    raise AttributeError(f"module 'mva_tutorial' has no attribute {name!r}")


def __dir__() -> list[str]:
    # tab completion in a notebook offers the lazy attribute too
    return sorted(set(globals()) | {"load_pretrained"})
