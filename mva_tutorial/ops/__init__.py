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

_NAMES = {  # name -> the module of this package that defines it
    "read_binvox": "binvox", "write_binvox": "binvox",
    "DISTANCE": "camera", "ELEVATION_RANGE_DEG": "camera", "FOV_DEG": "camera",
    "OFFSET_RANGE": "camera", "cam2world_from_params": "camera",
    "camera_params_from_cam2world": "camera", "camera_rays": "camera", "check_cam2world": "camera",
    "check_intrinsics": "camera", "intrinsics": "camera", "look_at": "camera",
    "pixel_grid": "camera", "project": "camera", "sample_camera_params": "camera",
    "sample_cameras": "camera", "scale_intrinsics": "camera", "unproject": "camera",
    "unproject_depth": "camera", "unproject_depth_torch": "camera",
    "EVIDENCE_EPS": "coverage", "aggregate_ground_truth": "coverage", "coverage_curve": "coverage",
    "evidence_outside": "coverage", "ground_truth_lift": "coverage", "surface_cells": "coverage",
    "surface_coverage": "coverage",
    "FrustumCorners": "frustum", "cached_corners": "frustum", "frustum_corners": "frustum",
    "gather_frustum": "frustum", "reuse_frustum": "frustum", "sample_frustum_fast": "frustum",
    "cell_centers_1d": "grid", "cell_centers_torch": "grid", "sample_distance_field": "grid",
    "sample_volume": "grid", "to_grid_sample_coords": "grid",
    "as_float_mask": "input_checks", "check_finite": "input_checks",
    "check_floating": "input_checks", "check_mask": "input_checks",
    "check_nonempty": "input_checks", "check_positive_int": "input_checks",
    "check_range": "input_checks", "check_resolution": "input_checks",
    "check_shape": "input_checks", "trusted_inputs": "input_checks",
    "value_checks_on": "input_checks",
    "THRESHOLDS": "metrics", "batches": "metrics", "best_threshold": "metrics",
    "choose_threshold": "metrics", "iou": "metrics",
    "occupancy_probs": "metrics", "per_category": "metrics", "subset_indices": "metrics",
    "foreground_index": "pixels", "gather_pixels": "pixels",
    "EPS": "splat", "aggregate": "splat", "cell_weights": "splat", "hat_weight": "splat",
    "lift": "splat", "splat_points": "splat", "splat_points_reference": "splat",
    "single_thread": "splat_kernels", "splat_rows": "splat_kernels",
    "uses_wide_buffer": "splat_kernels",
    "EXTRA_TYPES": "symmetry", "KNOWN_TYPES": "symmetry", "TYPES": "symmetry",
    "check_types": "symmetry", "closure": "symmetry", "closure_size": "symmetry",
    "coord_loss": "symmetry", "min_closure_distance": "symmetry", "nearest_in_closure": "symmetry",
    "orbit_representative": "symmetry", "spurious_loss": "symmetry",
    "symmetry_matrices": "symmetry",
    "cell_centers": "voxels", "distance_field": "voxels", "grid_to_points": "voxels",
    "points_to_grid_index": "voxels", "sample_surface": "voxels",
    "surface_distance_reference": "voxels", "voxelize": "voxels", "voxelize_in_box": "voxels",
}

__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
