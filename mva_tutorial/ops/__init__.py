"""The geometric operations the method is built from, with no learning and no data in them:
symmetry types, closures and the losses L_c and L_s (:mod:`.symmetry`), the voxel grid
(:mod:`.grid`), cameras (:mod:`.camera`), foreground packing (:mod:`.pixels`), splatting,
lifting and aggregation (:mod:`.splat`, its kernels :mod:`.splat_kernels`), the frustum
sampling kernel (:mod:`.frustum`), voxels and distance fields (:mod:`.voxels`,
:mod:`.binvox`), occupancy metrics (:mod:`.metrics`), ground-truth lifting coverage
(:mod:`.coverage`) and the shared input checks (:mod:`.input_checks`).

The lowest layer: it imports nothing of the package above it (``tests/test_layout.py``).
"""

from ..namespace import lazy_exports

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("binvox", "camera", "coverage", "frustum", "grid", "input_checks", "metrics", "pixels",
            "splat", "splat_kernels", "symmetry", "voxels")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)
