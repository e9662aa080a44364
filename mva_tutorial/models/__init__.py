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

_NAMES = {  # name -> the module of this package that defines it
    "ConfigIO": "base", "RENDER_FIELDS": "base", "VolumeModel": "base", "check_image_size": "base",
    "check_some_foreground": "base", "check_view_intrinsics": "base", "check_views": "base",
    "BasicBlock": "dnp", "DepthPoseModel": "dnp", "DepthUNet": "dnp", "DnPConfig": "dnp",
    "PoseNet": "dnp", "cam2world_from_pose": "dnp", "depth_loss": "dnp", "pose_loss": "dnp",
    "pose_vector": "dnp",
    "CoordWarmup": "methods", "DepthPoseWarmup": "methods", "DnPLoss": "methods",
    "METHODS": "methods", "MODEL_SIZES": "methods", "MethodSpec": "methods",
    "JointLoss": "methods", "PAPER_SCALE": "methods", "R2N2Loss": "methods",
    "TrainingLoss": "methods",
    "build_model": "methods", "foreground_shares": "methods", "joint_terms": "methods",
    "loss_weights": "methods",
    "method_spec": "methods", "model_config": "methods", "training_loss": "methods",
    "warmup_loss": "methods",
    "CHECKPOINT_FORMAT": "pretrained", "DIGEST_KEY": "pretrained", "RESUME_REQUIRED": "pretrained",
    "atomic_torch_save": "pretrained", "check_device": "pretrained",
    "check_out_folder": "pretrained", "check_state_shapes": "pretrained",
    "checkpoint_digest": "pretrained", "load_checkpoint": "pretrained",
    "load_pretrained": "pretrained", "load_resume": "pretrained", "overwrite_files": "pretrained",
    "read_checkpoint": "pretrained", "resume_extra": "pretrained", "resume_seconds": "pretrained",
    "run_files": "pretrained", "save_checkpoint": "pretrained", "save_resume": "pretrained",
    "state_digest": "pretrained", "train_command": "pretrained",
    "ConvGRU3d": "r2n2", "R2N2Config": "r2n2", "R2N2Model": "r2n2", "ViewEncoder": "r2n2",
    "gru_reference": "r2n2",
    "DepthScoreNet": "renderer", "ImageDecoder": "renderer", "OCCLUSION": "renderer",
    "composite": "renderer", "ray_context_dilations": "renderer", "ray_depths": "renderer",
    "ray_points": "renderer", "sample_frustum": "renderer",
    "ConvBlock2d": "unet2d", "check_widths": "unet2d", "group_norm_groups": "unet2d",
    "ConvBlock3d": "unet3d",
}

__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
