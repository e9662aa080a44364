"""Cameras: intrinsics, look-at, the paper's view sampling, project / unproject, rays.

Convention
----------
- **World frame** = the canonical object frame (z up, object in ``[-0.5, 0.5]^3``).
- **cam2world** is a 4x4 rigid matrix in the OpenGL convention that pyrender uses: the
  camera looks down its own **-z** axis, **+y** is image up, **+x** image right. Its last
  column is the camera centre in world coordinates.
- **Intrinsics K** (3x3, pixels): ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``. Pixel ``(i, j)``
  (row i, column j) covers ``[j, j+1] x [i, i+1]`` and has its centre at ``(u, v) =
  (j + 0.5, i + 0.5)``, so the principal point of a W x H image is ``(W / 2, H / 2)``.
- **Image rows**: row 0 is the TOP of the image, so ``v`` grows downward while camera y
  points up. A camera-frame point ``(x, y, -d)`` (in front of the camera at depth d > 0)
  maps to ``u = fx * x / d + cx``, ``v = -fy * y / d + cy``.
- **Depth** is the distance along the camera's -z axis (not along the ray), as pyrender's
  depth buffer stores it.

Functions accept numpy arrays or torch tensors (torch if any input is a tensor; results are
then differentiable) and broadcast leading batch dimensions.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
import torch

from .input_checks import check_positive_int, check_resolution, check_shape

__all__ = ["cam2world_from_params", "camera_params_from_cam2world", "camera_rays",
           "check_cam2world", "check_intrinsics", "DISTANCE", "ELEVATION_RANGE_DEG", "FOV_DEG",
           "intrinsics", "look_at", "OFFSET_RANGE", "pixel_grid", "project",
           "sample_camera_params", "sample_cameras", "scale_intrinsics", "unproject",
           "unproject_depth", "unproject_depth_torch"]

ELEVATION_RANGE_DEG = (-20.0, 40.0)
OFFSET_RANGE = 0.1
DISTANCE = 2.0
FOV_DEG = 40.0

Array = np.ndarray | torch.Tensor  # the helpers take either and return the same kind


def _meta(x) -> torch.Tensor:
    return x if isinstance(x, torch.Tensor) else torch.empty(np.shape(x), device="meta")


def _common(*xs):
    """Convert inputs to one namespace: torch (dtype/device of the first tensor) or numpy f64."""
    ref = next((x for x in xs if isinstance(x, torch.Tensor)), None)
    if ref is None:
        return np, [np.asarray(x, dtype=np.float64) for x in xs]
    dtype = ref.dtype if ref.is_floating_point() else torch.float64
    return torch, [torch.as_tensor(x, dtype=dtype, device=ref.device) for x in xs]


def _finite(xp, x, name: str) -> None:
    ok = bool(torch.isfinite(x).all()) if xp is torch else bool(np.isfinite(x).all())
    if not ok:
        raise ValueError(f"{name} contains NaN or inf")


def check_intrinsics(K, xp=None) -> None:
    """``ValueError`` unless ``K (..., 3, 3)`` (numpy or torch; ``xp`` the namespace, inferred
    when None) is finite with non-zero focal lengths and invertible: a pinhole matrix.

    >>> check_intrinsics(intrinsics(64))  # silent when K is a pinhole matrix
    """
    xp = (torch if isinstance(K, torch.Tensor) else np) if xp is None else xp
    check_shape(_meta(K), "K", ("...", 3, 3))
    _finite(xp, K, "K")
    diag = K.detach() if xp is torch else K
    if bool((diag[..., 0, 0] == 0).any()) or bool((diag[..., 1, 1] == 0).any()):
        raise ValueError("K has a zero focal length (K[0, 0] or K[1, 1]); use intrinsics()")
    det = torch.linalg.det(diag) if xp is torch else np.linalg.det(diag)
    if bool((det == 0).any()):
        raise ValueError("K is singular; a pinhole intrinsic matrix has the last row (0, 0, 1): "
                         "use intrinsics()")


def check_cam2world(c2w, xp=None) -> None:
    """``ValueError`` unless ``c2w (..., 4, 4)`` (numpy or torch; ``xp`` inferred when None) is
    finite with a rotation (orthonormal, determinant +1) in ``[..., :3, :3]``: a rigid,
    right-handed camera-to-world.

    >>> check_cam2world(np.eye(4))
    """
    xp = (torch if isinstance(c2w, torch.Tensor) else np) if xp is None else xp
    check_shape(_meta(c2w), "cam2world", ("...", 4, 4))
    _finite(xp, c2w, "cam2world")
    R = c2w[..., :3, :3].detach() if xp is torch else c2w[..., :3, :3]
    RtR = (R.transpose(-1, -2) if xp is torch else np.swapaxes(R, -1, -2)) @ R
    err = RtR - (torch.eye(3, dtype=R.dtype, device=R.device) if xp is torch else np.eye(3))
    if float(abs(err).max()) > 1e-4:
        raise ValueError("cam2world[..., :3, :3] is not a rotation; pass a rigid camera-to-world")
    det = torch.linalg.det(R) if xp is torch else np.linalg.det(R)
    if bool((det < 0).any()):
        raise ValueError("cam2world[..., :3, :3] is a reflection (determinant -1), not a rotation; "
                         "a mirrored camera flips the image: pass a right-handed camera-to-world "
                         "(look_at builds one)")
    bottom = c2w[..., 3, :].detach() if xp is torch else c2w[..., 3, :]
    want = (torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=R.dtype, device=R.device) if xp is torch
            else np.array([0.0, 0.0, 0.0, 1.0]))
    if float(abs(bottom - want).max()) > 1e-4:
        raise ValueError("cam2world's last row must be (0, 0, 0, 1), a rigid homogeneous "
                         "transform")


# --------------------------------------------------------------------------- building cameras


def intrinsics(resolution: int, fov_deg: float = FOV_DEG) -> np.ndarray:
    """K ``(3, 3)`` float64 for a square ``resolution`` x ``resolution`` image.

    ``fov_deg`` is the vertical (= horizontal) field of view; ``fx = fy = (H / 2) /
    tan(fov / 2)``, principal point ``(W / 2, H / 2)`` (pixel centres at integer + 0.5).

    >>> K = intrinsics(64)
    >>> float(K[0, 2]), float(K[1, 2]), round(float(K[0, 0]), 2)
    (32.0, 32.0, 87.92)
    """
    resolution = check_resolution(resolution)
    if not 0 < fov_deg < 180:
        raise ValueError(f"need 0 < fov_deg < 180, got {fov_deg}")
    f = (resolution / 2) / math.tan(math.radians(fov_deg) / 2)
    c = resolution / 2
    return np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])


def scale_intrinsics(K: Array, sx: float, sy: float | None = None) -> Array:
    """K for the same camera on an image resized by ``(sx, sy)`` (e.g. 0.5 for 64 -> 32 px).

    With pixel centres at integer + 0.5, image coordinates simply scale:
    ``fx, cx -> sx * fx, sx * cx`` and ``fy, cy -> sy * fy, sy * cy``. ``K`` is ``(..., 3, 3)``.

    >>> bool(np.allclose(scale_intrinsics(intrinsics(64), 0.5), intrinsics(32)))
    True
    """
    sy = sx if sy is None else sy
    for name, v in (("sx", sx), ("sy", sy)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be a finite number > 0 (the resize factor), got {v!r}")
    xp, (K,) = _common(K)
    check_intrinsics(K, xp)
    if xp is torch:
        return torch.diag(torch.tensor([sx, sy, 1.0], dtype=K.dtype, device=K.device)) @ K
    return np.diag([sx, sy, 1.0]) @ K


def look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """cam2world ``(4, 4)`` float64 of a camera at ``eye`` (3,) looking at ``target`` (3,).

    OpenGL convention: the camera's -z points from eye to target, its +y is as close to
    ``up`` as possible. When eye is directly above or below target (view direction parallel
    to ``up``) the roll is undetermined; then the world axis least aligned with the view
    direction is used as up (so a camera looking straight down the z axis has image up =
    world +x, the limit of ``cam2world_from_params`` at azimuth 180, elevation 90).

    >>> T = look_at(np.array([2.0, 0.0, 0.0]), np.zeros(3))  # on +x, looking at the origin
    >>> (T[:3, 2] + 0.0).tolist(), T[:3, 3].tolist()  # the camera's +z points away from it
    ([1.0, 0.0, 0.0], [2.0, 0.0, 0.0])
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    for name, v in (("eye", eye), ("target", target), ("up", up)):
        check_shape(_meta(v), name, (3,))
        _finite(np, v, name)
    if np.linalg.norm(up) < 1e-12:
        raise ValueError("up must be a non-zero vector")
    fwd = target - eye
    if np.linalg.norm(fwd) < 1e-12:
        raise ValueError("eye and target coincide; the viewing direction is undefined")
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    if np.linalg.norm(right) < 1e-9 * np.linalg.norm(up):
        axis = np.eye(3)[np.argmin(np.abs(fwd))]
        right = np.cross(fwd, axis)
    right = right / np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, true_up, -fwd, eye
    return c2w


def cam2world_from_params(azimuth_deg: Array, elevation_deg: Array, offset: Array,
                          distance: float = DISTANCE) -> Array:
    """cam2world ``(..., 4, 4)`` from the paper's 5 camera dof (numpy or differentiable torch).

    ``azimuth_deg`` ``(...)`` about +z from +x, ``elevation_deg`` ``(...)`` above the xy
    plane, ``offset`` ``(..., 3)``: the camera looks at the origin from
    ``distance * (cos e cos a, cos e sin a, sin e)``, then its centre moves by ``offset``
    without turning. Closed form, smooth everywhere (also at elevation +-90):
    right = (-sin a, cos a, 0), up = (-cos a sin e, -sin a sin e, cos e), back = +z_cam.
    Equals ``look_at(eye, 0, up=z)`` plus the offset for |elevation| < 90.
    """
    if isinstance(distance, numbers.Real) and not (math.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a finite number > 0, got {distance!r}")
    xp, (az, el, off) = _common(azimuth_deg, elevation_deg, offset)
    check_shape(_meta(off), "offset", ("...", 3))
    for name, v in (("azimuth_deg", az), ("elevation_deg", el), ("offset", off)):
        _finite(xp, v, name)
    a, e = az * (math.pi / 180), el * (math.pi / 180)
    sa, ca, se, ce = xp.sin(a), xp.cos(a), xp.sin(e), xp.cos(e)
    zero = xp.zeros_like(sa)
    right = xp.stack([-sa, ca, zero], -1)
    up = xp.stack([-ca * se, -sa * se, ce], -1)
    back = xp.stack([ce * ca, ce * sa, se], -1)
    centre = distance * back + off
    right, up, back, centre = (
        (xp.broadcast_to(v, centre.shape) if xp is np else v.expand(centre.shape))
        for v in (right, up, back, centre)
    )
    top = xp.stack([right, up, back, centre], -1)  # (..., 3, 4): columns
    bottom = xp.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return xp.concatenate([top, bottom], -2)


def camera_params_from_cam2world(cam2world, distance: float = DISTANCE) -> dict:
    """Inverse of :func:`cam2world_from_params`: the 5 camera dof of ``cam2world (..., 4, 4)``.

    Returns a dict (numpy float64, or torch in the input's dtype) of ``azimuth (...)`` in
    degrees in ``[0, 360)``, ``elevation (...)`` in degrees in ``[-90, 90]`` and
    ``offset (...,  3)``.

    Convention: the offset moves the centre without turning the camera, so the angles come
    from the viewing direction alone: the camera's +z column is ``back = (cos e cos a,
    cos e sin a, sin e)``, and ``offset = centre - distance * back``. (The centre minus the
    offset would need the offset first; the centre alone mixes the offset into the angles.)
    At elevation +-90 the azimuth is read from the camera's right axis ``(-sin a, cos a, 0)``.
    """
    xp, (c2w,) = _common(cam2world)
    check_cam2world(c2w, xp)
    back, right, centre = c2w[..., :3, 2], c2w[..., :3, 0], c2w[..., :3, 3]
    az = xp.arctan2(back[..., 1], back[..., 0]) if xp is np else torch.atan2(back[..., 1],
                                                                             back[..., 0])
    az_right = (xp.arctan2(-right[..., 0], right[..., 1]) if xp is np
                else torch.atan2(-right[..., 0], right[..., 1]))
    flat = (back[..., 0] ** 2 + back[..., 1] ** 2) < 1e-12
    az = xp.where(flat, az_right, az)
    az = (az * (180 / math.pi)) % 360.0
    el = xp.arcsin(xp.clip(back[..., 2], -1.0, 1.0)) if xp is np else torch.asin(
        back[..., 2].clamp(-1.0, 1.0))
    return {"azimuth": az, "elevation": el * (180 / math.pi), "offset": centre - distance * back}


def sample_camera_params(n: int, seed: int) -> dict:
    """The paper's random views: dict of numpy float64 ``azimuth`` (n,), ``elevation`` (n,)
    in degrees and ``offset`` (n, 3).

    Azimuth uniform in [0, 360), elevation uniform in [-20, 40], offset uniform in
    [-0.1, 0.1]^3; ``np.random.default_rng(seed)``, so the same seed gives the same views.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    return {
        "azimuth": rng.uniform(0.0, 360.0, size=n),
        "elevation": rng.uniform(*ELEVATION_RANGE_DEG, size=n),
        "offset": rng.uniform(-OFFSET_RANGE, OFFSET_RANGE, size=(n, 3)),
    }


def sample_cameras(n: int, seed: int) -> np.ndarray:
    """cam2world ``(n, 4, 4)`` float64 of ``sample_camera_params(n, seed)`` at distance 2."""
    p = sample_camera_params(n, seed)
    return cam2world_from_params(p["azimuth"], p["elevation"], p["offset"], DISTANCE)


# --------------------------------------------------------------------------- pixels <-> points


def pixel_grid(H: int, W: int, like: Array | None = None) -> Array:
    """Pixel centres ``(H, W, 2)``: ``[i, j] = (u, v) = (j + 0.5, i + 0.5)`` (row 0 at top).

    numpy float64, or a tensor of ``like``'s dtype and device when ``like`` is a tensor.

    >>> pixel_grid(2, 3)[1, 2].tolist()  # row 1, column 2: (u, v) = (2.5, 1.5)
    [2.5, 1.5]
    """
    H, W = check_positive_int(H, "H"), check_positive_int(W, "W")  # pixel rows, columns
    if isinstance(like, torch.Tensor):
        kw = {"dtype": like.dtype if like.is_floating_point() else torch.float64,
              "device": like.device}
        v, u = torch.meshgrid(torch.arange(H, **kw) + 0.5, torch.arange(W, **kw) + 0.5,
                              indexing="ij")
        return torch.stack([u, v], -1)
    v, u = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    return np.stack([u, v], -1)


def project(points_world: Array, K: Array, cam2world: Array) -> tuple[Array, Array]:
    """World points ``(..., 3)`` -> ``(pixels (..., 2), depth (...))``; see Convention.

    ``K`` ``(..., 3, 3)`` and ``cam2world`` ``(..., 4, 4)`` broadcast with the points' leading
    dims (e.g. points ``(V, N, 3)`` with cameras ``(V, 1, 4, 4)``). ``depth`` is along the
    camera's -z; pixels of points with depth <= 0 (behind the camera) are meaningless, and a
    depth of exactly 0 is divided as 1e-12 so that no NaN appears.

    The origin seen by a camera at distance 2 projects to the principal point, at depth 2:

    >>> c2w = look_at((2.0, 0.0, 0.0))
    >>> pixels, depth = project(np.zeros(3), intrinsics(64), c2w)
    >>> pixels.round(6).tolist(), float(depth)
    ([32.0, 32.0], 2.0)
    """
    xp, (p, K, c2w) = _common(points_world, K, cam2world)
    check_shape(_meta(p), "points_world", ("...", 3))
    check_intrinsics(K, xp)
    check_cam2world(c2w, xp)
    _finite(xp, p, "points_world")
    R, t = c2w[..., :3, :3], c2w[..., :3, 3]
    cam = ((p - t)[..., None, :] @ R)[..., 0, :]  # (..., 3) = R^T (p - t)
    depth = -cam[..., 2]
    cv = xp.stack([cam[..., 0], -cam[..., 1], depth], -1)  # OpenCV-style camera coordinates
    h = (K @ cv[..., :, None])[..., 0]
    denom = xp.where(depth == 0, 1e-12, depth) if xp is np else torch.where(
        depth == 0, torch.full_like(depth, 1e-12), depth)
    pixels = xp.stack([h[..., 0] / denom, h[..., 1] / denom], -1)
    return pixels, depth


def unproject(pixels: Array, depth: Array, K: Array, cam2world: Array) -> Array:
    """Pixels ``(..., 2)`` at camera depths ``(...)`` -> world points ``(..., 3)``.

    Inverse of ``project``: ``project(unproject(uv, d, K, T), K, T) == (uv, d)``. ``K`` and
    ``cam2world`` broadcast as in ``project``. For a whole depth map use ``unproject_depth``.
    """
    xp, (uv, d, K, c2w) = _common(pixels, depth, K, cam2world)
    check_shape(_meta(uv), "pixels", ("...", 2))
    check_intrinsics(K, xp)
    check_cam2world(c2w, xp)
    _finite(xp, uv, "pixels")
    _finite(xp, d, "depth")
    ones = xp.ones_like(uv[..., :1])
    rays_cv = (xp.linalg.inv(K) @ xp.concatenate([uv, ones], -1)[..., :, None])[..., 0]
    cam = xp.stack([rays_cv[..., 0] / rays_cv[..., 2], -rays_cv[..., 1] / rays_cv[..., 2],
                    -xp.ones_like(rays_cv[..., 2])], -1) * d[..., None]
    R, t = c2w[..., :3, :3], c2w[..., :3, 3]
    return (R @ cam[..., :, None])[..., 0] + t


def unproject_depth(depth: Array, K: Array, cam2world: Array) -> Array:
    """Depth maps ``(..., H, W)`` -> world points ``(..., H, W, 3)`` at every pixel centre.

    ``K`` ``(3, 3)`` or ``(..., 3, 3)`` and ``cam2world`` ``(4, 4)`` or ``(..., 4, 4)`` with
    the depth's leading dims (one camera per map). Pixels with depth 0 (background) map to
    the camera centre; mask them out.
    """
    check_shape(_meta(depth), "depth", ("...", "H", "W"))
    H, W = depth.shape[-2:]
    xp, (d, K, c2w) = _common(depth, K, cam2world)
    uv = pixel_grid(H, W, like=d if xp is torch else None)
    return unproject(uv, d, K[..., None, None, :, :], c2w[..., None, None, :, :])


def unproject_depth_torch(depth: torch.Tensor, K: torch.Tensor,
                          cam2world: torch.Tensor) -> torch.Tensor:
    """Torch-only ``unproject_depth``: ``(B, H, W)`` depths, ``(B, 3, 3)`` K, ``(B, 4, 4)``
    cameras -> ``(B, H, W, 3)`` world points, differentiable in all three."""
    for name, x in (("depth", depth), ("K", K), ("cam2world", cam2world)):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    sizes = check_shape(depth, "depth", ("B", "H", "W"))
    check_shape(K, "K", ("B", 3, 3), sizes)
    check_shape(cam2world, "cam2world", ("B", 4, 4), sizes)
    return unproject_depth(depth, K, cam2world)


def camera_rays(K: torch.Tensor, cam2world: torch.Tensor, H: int,
                W: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Rays through the pixel centres of B cameras: ``origins, dirs``, each ``(B, H, W, 3)``.

    ``K`` ``(B, 3, 3)`` must describe an ``H x W`` image (rescale with ``scale_intrinsics``
    for a coarser ray grid), ``cam2world`` ``(B, 4, 4)``. ``dirs`` are NOT unit vectors: their
    component along the camera's -z is 1, so ``origins + d * dirs`` is the point at camera
    depth ``d`` (as pyrender's depth and ``unproject`` define it). Differentiable.
    """
    for name, x in (("K", K), ("cam2world", cam2world)):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    sizes = check_shape(K, "K", ("B", 3, 3))
    check_shape(cam2world, "cam2world", ("B", 4, 4), sizes)
    uv = pixel_grid(H, W, like=K)  # (H, W, 2)
    Kb, c2w = K[:, None, None], cam2world[:, None, None]
    ends = unproject(uv, torch.ones_like(uv[..., 0]), Kb, c2w)  # depth-1 points, (B, H, W, 3)
    origins = cam2world[:, None, None, :3, 3].expand_as(ends)
    return origins, ends - origins
