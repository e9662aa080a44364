"""The geometric operations the method is built from, with no learning and no data in them:
symmetry types, closures and the losses L_c and L_s (:mod:`.symmetry`), the voxel grid
(:mod:`.grid`), cameras (:mod:`.camera`), foreground packing (:mod:`.pixels`), splatting,
lifting and aggregation (:mod:`.splat`, its kernels :mod:`.splat_kernels`), the frustum
sampling kernel (:mod:`.frustum`), voxels and distance fields (:mod:`.voxels`,
:mod:`.binvox`), occupancy metrics (:mod:`.metrics`), ground-truth lifting coverage
(:mod:`.coverage`) and the shared input checks (:mod:`.input_checks`).

The lowest layer: it imports nothing of the package above it (``tests/test_layout.py``).
"""
