"""Pictures: the plots the notebooks share (:mod:`.figures`: point clouds, closures, voxel
grids, image rows, meshes), the drawings of the conventions and cameras (:mod:`.geometry`),
the method's schematic with a notebook's part marked (:mod:`.pipeline`) and the interactive
explorers (:mod:`.widgets`, imported on its own: it needs ipywidgets).

The plots, drawings and the schematic are importable from ``mva_tutorial.viz``.
"""

from ..namespace import lazy_exports
from .figures import (
    occupancy_to_mesh,
    plot_closure,
    plot_grid_slices,
    plot_mesh,
    plot_points_3d,
    plot_voxels,
    set_axes_equal,
    show_images,
)
from .geometry import (
    frustum_corners,
    plot_camera_frustum,
    plot_cameras,
    plot_nocs_difference,
    plot_pixel_convention,
    plot_points_in_grid,
    plot_voxel_convention,
    projected_silhouette,
    show_render_grid,
)
from .pipeline import plot_pipeline

__all__ = ["frustum_corners", "occupancy_to_mesh", "plot_camera_frustum", "plot_cameras",
           "plot_closure", "plot_grid_slices", "plot_mesh", "plot_nocs_difference",
           "plot_pipeline", "plot_pixel_convention", "plot_points_3d", "plot_points_in_grid",
           "plot_voxel_convention", "plot_voxels", "projected_silhouette", "set_axes_equal",
           "show_images", "show_render_grid"]

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("pipeline", "widgets")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)
