"""The networks of the method (DESIGN.md section 2).

- :class:`UNet2D` f_theta: per-pixel features, symmetry-aware coordinates and type probabilities
- :class:`UNet3D` h_psi: refines the view-averaged voxel features into the aggregate V
- :class:`OccupancyHead` and :func:`occupancy_loss`: volumetric reconstruction (L_vol)
- :class:`VolumeRenderer`: the DeepVoxels-style renderer for novel views
- :class:`MultiViewAggregator` and :class:`ModelConfig`: the whole model
"""

from ..namespace import lazy_exports
from .aggregator import ModelConfig, MultiViewAggregator
from .heads import OccupancyHead, occupancy_loss
from .renderer import VolumeRenderer
from .unet2d import UNet2D
from .unet3d import UNet3D

__all__ = [
    "ModelConfig",
    "MultiViewAggregator",
    "OccupancyHead",
    "UNet2D",
    "UNet3D",
    "VolumeRenderer",
    "occupancy_loss",
]

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("base", "dnp", "methods", "pretrained", "r2n2", "renderer", "unet2d", "unet3d")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)
