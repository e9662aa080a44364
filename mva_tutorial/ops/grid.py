"""The voxel grid's coordinate convention, and trilinear sampling of a volume in it.

Convention
----------
A volume is ``(B, C, R, R, R)`` indexed ``[b, c, i, j, k]`` = (x, y, z) over the cube
``[-0.5, 0.5]^3``; cell ``(i, j, k)`` has its centre at ``-0.5 + (i + 0.5) / R`` (and the same
for y, z). ``torch.nn.functional.grid_sample`` reads the *last* grid coordinate as the *first*
spatial axis and, with ``align_corners=False``, maps -1 and +1 to the outer faces of the
border cells. A centred canonical point ``(x, y, z)`` is therefore the grid_sample coordinate
``(2z, 2y, 2x)``. :func:`to_grid_sample_coords` does this reversal and scaling in one place.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .input_checks import check_finite, check_floating, check_shape

__all__ = ["cell_centers_1d", "cell_centers_torch", "sample_distance_field", "sample_volume",
           "to_grid_sample_coords"]


def to_grid_sample_coords(points: torch.Tensor) -> torch.Tensor:
    """Centred canonical points ``(..., 3)`` (x, y, z) -> grid_sample coordinates 2 (z, y, x).

    >>> to_grid_sample_coords(torch.tensor([0.25, 0.0, -0.5])).tolist()
    [-1.0, 0.0, 0.5]
    """
    return 2.0 * points.flip(-1)


def cell_centers_1d(resolution: int, dtype=torch.float32, device=None) -> torch.Tensor:
    """Cell centres along one axis, ``(R,)``: ``-0.5 + (i + 0.5) / R`` (the one copy of it).

    >>> cell_centers_1d(4).tolist()
    [-0.375, -0.125, 0.125, 0.375]
    """
    return -0.5 + (torch.arange(resolution, dtype=dtype, device=device) + 0.5) / resolution


def cell_centers_torch(resolution: int, dtype=torch.float32, device=None) -> torch.Tensor:
    """Cell centres of the grid, ``(R, R, R, 3)``, indexed ``[i, j, k]`` = (x, y, z).

    >>> cell_centers_torch(4)[0, 1, 3].tolist()  # -0.5 + (i + 0.5) / R per axis
    [-0.375, -0.125, 0.375]
    """
    c = cell_centers_1d(resolution, dtype, device)
    return torch.stack(torch.meshgrid(c, c, c, indexing="ij"), dim=-1)


def sample_volume(volume: torch.Tensor, points: torch.Tensor,
                  padding: str = "zeros") -> torch.Tensor:
    """Trilinearly sample ``volume (B, C, R, R, R)`` at ``points (B, N, 3)`` -> ``(B, N, C)``.

    ``padding="zeros"`` treats the outside of the grid as zero (the splat's adjoint, used by the
    renderer); ``padding="border"`` clamps to the border cells (used for distance fields).

    Convention: points are centred canonical coordinates (x, y, z) in the voxel-grid convention
    of the module docstring; sampling is exact at cell centres.

    >>> vol = torch.arange(8.0).reshape(1, 1, 2, 2, 2)  # value 4 i + 2 j + k in cell (i, j, k)
    >>> sample_volume(vol, torch.tensor([[[0.25, -0.25, 0.25], [0.0, 0.0, 0.0]]])).tolist()
    [[[5.0], [3.5]]]
    """
    sizes = check_shape(volume, "volume", ("B", "C", "R", "R", "R"))
    check_shape(points, "points", ("B", "N", 3), sizes)
    check_floating(volume, "volume")
    check_floating(points, "points")
    check_finite(points, "points")
    if padding not in ("zeros", "border"):
        raise ValueError(f"padding must be 'zeros' or 'border', got {padding!r}")
    grid = to_grid_sample_coords(points.to(volume.dtype))[:, :, None, None, :]  # (B, N, 1, 1, 3)
    out = F.grid_sample(volume, grid, mode="bilinear", padding_mode=padding, align_corners=False)
    return out[:, :, :, 0, 0].transpose(1, 2)  # (B, C, N, 1, 1) -> (B, N, C)


def sample_distance_field(field: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Unsigned distance ``(B, N)`` at ``points (B, N, 3)`` read from ``field (B, 1, S, S, S)``.

    Inside the cube the field is read trilinearly; outside, the value at the nearest point of
    the cube plus the distance to the cube (an upper bound that keeps growing away from the
    object, so far-away closure points are never mistaken for points near the shape).
    """
    check_shape(field, "distance_field", ("B", 1, "S", "S", "S"))
    inside = points.clamp(-0.5, 0.5)
    out = sample_volume(field, inside, padding="border")[..., 0]
    gap = points - inside
    gap_sq = (gap * gap).sum(-1)
    pos = gap_sq > 0
    gap_len = torch.where(pos, torch.sqrt(torch.where(pos, gap_sq, torch.ones_like(gap_sq))), 0.0)
    return out + gap_len
