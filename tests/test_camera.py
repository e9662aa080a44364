"""Tests for mva_tutorial.ops.camera: conventions, sampling, project/unproject round trips, rays."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mva_tutorial.ops import camera as C


def _is_rotation(R: np.ndarray) -> bool:
    return np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)


# ----------------------------------------------------------------------------- intrinsics


def test_intrinsics_pixel_centres_and_fov():
    K = C.intrinsics(64, 40.0)
    assert K.shape == (3, 3) and K.dtype == np.float64
    assert K[0, 2] == 32 and K[1, 2] == 32 and K[0, 0] == K[1, 1]
    d = 1.7
    t = math.tan(math.radians(20.0)) * d
    # identity camera at the origin looking down -z: top edge at v = 0, right edge at u = W
    pix, depth = C.project(np.array([[0.0, t, -d], [t, 0.0, -d]]), K, np.eye(4))
    assert np.allclose(pix[0], [32, 0]) and np.allclose(pix[1], [64, 32])
    assert np.allclose(depth, d)
    with pytest.raises(ValueError):
        C.intrinsics(64, 0.0)
    with pytest.raises(TypeError):
        C.intrinsics(64.0)


def test_projection_convention_explicit():
    K = np.array([[50.0, 0, 30], [0, 60.0, 20], [0, 0, 1]])
    x, y, d = 0.3, 0.2, 2.5
    pix, depth = C.project(np.array([x, y, -d]), K, np.eye(4))
    assert np.allclose(pix, [50 * x / d + 30, -60 * y / d + 20]) and np.isclose(depth, d)


def test_scale_intrinsics_keeps_image_coordinates():
    K = C.intrinsics(64)
    K2 = C.scale_intrinsics(K, 0.5)
    assert np.allclose(K2, C.intrinsics(32))
    assert torch.allclose(C.scale_intrinsics(torch.as_tensor(K), 0.5), torch.as_tensor(K2))


def test_pixel_grid():
    g = C.pixel_grid(3, 4)
    assert g.shape == (3, 4, 2)
    assert np.allclose(g[2, 1], [1.5, 2.5])  # (u, v) = (j + 0.5, i + 0.5)
    gt = C.pixel_grid(3, 4, like=torch.zeros(1, dtype=torch.float32))
    assert gt.dtype == torch.float32 and np.allclose(gt.numpy(), g)


# ----------------------------------------------------------------------------- look-at, sampling


def test_look_at_points_minus_z_at_target():
    eye, target = np.array([1.2, -0.7, 0.9]), np.array([0.1, 0.2, -0.1])
    T = C.look_at(eye, target)
    assert _is_rotation(T[:3, :3]) and np.allclose(T[:3, 3], eye)
    fwd = (target - eye) / np.linalg.norm(target - eye)
    assert np.allclose(-T[:3, 2], fwd)
    assert T[2, 1] > 0 and abs(T[2, 0]) < 1e-12  # image up has +z, image right is horizontal
    pix, depth = C.project(target, C.intrinsics(64), T)
    assert np.allclose(pix, [32, 32]) and depth > 0


def test_look_at_from_directly_above_and_degenerate():
    T = C.look_at([0.0, 0.0, 2.0])
    assert np.isfinite(T).all() and _is_rotation(T[:3, :3])
    assert np.allclose(T[:3, 2], [0, 0, 1]) and np.allclose(T[:3, 1], [1, 0, 0])
    assert np.allclose(T, C.cam2world_from_params(180.0, 90.0, np.zeros(3)), atol=1e-12)
    below = C.look_at([0.0, 0.0, -2.0])
    assert np.isfinite(below).all() and _is_rotation(below[:3, :3])
    with pytest.raises(ValueError):
        C.look_at([0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        C.look_at([1.0, 0.0, 0.0], up=[0.0, 0.0, 0.0])


def test_cam2world_from_params_matches_look_at():
    rng = np.random.default_rng(0)
    az, el = rng.uniform(0, 360, 20), rng.uniform(-80, 80, 20)
    off = rng.uniform(-0.1, 0.1, (20, 3))
    T = C.cam2world_from_params(az, el, off)
    assert T.shape == (20, 4, 4)
    for n in range(20):
        a, e = np.radians(az[n]), np.radians(el[n])
        eye = 2.0 * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        want = C.look_at(eye)
        want[:3, 3] += off[n]  # shifted without turning
        assert np.allclose(T[n], want, atol=1e-12)
    Tt = C.cam2world_from_params(torch.tensor(az), torch.tensor(el), torch.tensor(off))
    assert isinstance(Tt, torch.Tensor) and np.allclose(Tt.numpy(), T)


def test_cam2world_from_params_gradcheck():
    az = torch.tensor([10.0, 200.0], dtype=torch.float64, requires_grad=True)
    el = torch.tensor([-15.0, 35.0], dtype=torch.float64, requires_grad=True)
    off = torch.zeros(2, 3, dtype=torch.float64).uniform_(-0.1, 0.1).requires_grad_()
    assert torch.autograd.gradcheck(C.cam2world_from_params, (az, el, off))


def test_sample_cameras_follow_the_paper():
    n = 200
    p = C.sample_camera_params(n, seed=5)
    assert (p["azimuth"] >= 0).all() and (p["azimuth"] < 360).all()
    assert (p["elevation"] >= -20).all() and (p["elevation"] <= 40).all()
    assert (np.abs(p["offset"]) <= 0.1).all() and p["offset"].shape == (n, 3)
    T = C.sample_cameras(n, seed=5)
    assert T.shape == (n, 4, 4)
    assert np.allclose(np.linalg.norm(T[:, :3, 3] - p["offset"], axis=1), 2.0)
    for n_ in range(0, n, 40):
        assert _is_rotation(T[n_, :3, :3])
        # the optical axis passes through the origin before the shift, not after
        assert np.allclose(C.look_at(T[n_, :3, 3] - p["offset"][n_])[:3, :3], T[n_, :3, :3])
    assert np.array_equal(T, C.sample_cameras(n, seed=5))
    assert not np.allclose(T, C.sample_cameras(n, seed=6))
    # the object stays in frame: points of a ball of radius 0.45 project inside 64 x 64
    ball = np.random.default_rng(0).normal(size=(100, 3))
    ball = 0.45 * ball / np.linalg.norm(ball, axis=1, keepdims=True)
    pix, depth = C.project(ball[None], C.intrinsics(64), T[:, None])
    assert (depth > 0).all() and (pix >= 0).all() and (pix <= 64).all()


# ----------------------------------------------------------------------------- project / unproject


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_project_unproject_round_trip(backend):
    rng = np.random.default_rng(1)
    T = C.sample_cameras(4, seed=2)[:, None]  # (4, 1, 4, 4) against points (4, 50, 3)
    K = C.intrinsics(64)
    pts = rng.uniform(-0.5, 0.5, (4, 50, 3))
    if backend == "torch":
        T, K, pts = torch.tensor(T), torch.tensor(K), torch.tensor(pts)
    pix, depth = C.project(pts, K, T)
    assert tuple(pix.shape) == (4, 50, 2) and tuple(depth.shape) == (4, 50)
    back = C.unproject(pix, depth, K, T)
    assert type(back) is type(pts)
    assert np.abs(np.asarray(back) - np.asarray(pts)).max() < 1e-6
    pix2, depth2 = C.project(back, K, T)
    assert np.abs(np.asarray(pix2) - np.asarray(pix)).max() < 1e-6
    assert np.abs(np.asarray(depth2) - np.asarray(depth)).max() < 1e-6


def test_unproject_depth_matches_per_pixel_reference():
    rng = np.random.default_rng(3)
    T = C.sample_cameras(2, seed=1)
    K = C.intrinsics(8)
    depth = rng.uniform(1.5, 2.5, (2, 8, 8))
    pts = C.unproject_depth(depth, K, T)
    assert pts.shape == (2, 8, 8, 3)
    for v in range(2):
        for i in range(8):
            for j in range(8):
                want = C.unproject(np.array([j + 0.5, i + 0.5]), depth[v, i, j], K, T[v])
                assert np.allclose(pts[v, i, j], want)
    pt = C.unproject_depth_torch(torch.tensor(depth), torch.tensor(K).expand(2, 3, 3),
                                 torch.tensor(T))
    assert np.allclose(pt.numpy(), pts)
    pix, d = C.project(pts, K, T[:, None, None])
    assert np.allclose(pix, C.pixel_grid(8, 8)) and np.allclose(d, depth)


def test_camera_rays_scale_and_reference():
    T = torch.tensor(C.sample_cameras(3, seed=4))
    K = torch.tensor(C.intrinsics(16)).expand(3, 3, 3)
    origins, dirs = C.camera_rays(K, T, 16, 16)
    assert origins.shape == (3, 16, 16, 3) and dirs.shape == (3, 16, 16, 3)
    # camera -z component of every dir is exactly 1
    along = -(dirs[..., None, :] @ T[:, None, None, :3, 2:3])[..., 0, 0]
    assert torch.allclose(along, torch.ones_like(along))
    depth = torch.rand(3, 16, 16, dtype=torch.float64) + 1.5
    assert torch.allclose(origins + depth[..., None] * dirs, C.unproject_depth(depth, K, T))
    # a coarse grid with scaled K: each coarse ray is the mean of its 2 x 2 fine rays
    _, coarse = C.camera_rays(C.scale_intrinsics(K, 0.5), T, 8, 8)
    fine_mean = dirs.reshape(3, 8, 2, 8, 2, 3).mean(dim=(2, 4))
    assert torch.allclose(coarse, fine_mean)


def test_project_gradcheck():
    pts = torch.rand(5, 3, dtype=torch.float64, requires_grad=True)
    T = torch.tensor(C.sample_cameras(1, seed=0)[0]).requires_grad_()
    K = torch.tensor(C.intrinsics(16))

    def f(pts, T):
        pix, depth = C.project(pts, K, T)
        return pix, depth

    assert torch.autograd.gradcheck(f, (pts, T))


def test_camera_rays_gradcheck():
    K = torch.tensor(C.intrinsics(3)).unsqueeze(0).requires_grad_()
    T = torch.tensor(C.sample_cameras(1, seed=0)).requires_grad_()

    def f(K, T):
        return C.camera_rays(K, T, 3, 3)[1]

    assert torch.autograd.gradcheck(f, (K, T))


def test_bad_inputs_give_clear_errors():
    K, T = C.intrinsics(8), np.eye(4)
    with pytest.raises(ValueError, match="points_world"):
        C.project(np.zeros((5, 2)), K, T)
    with pytest.raises(ValueError, match="rotation"):
        C.project(np.zeros(3), K, 2 * np.eye(4))
    with pytest.raises(ValueError, match="NaN"):
        C.project(np.full(3, np.nan), K, T)
    with pytest.raises(ValueError, match="K"):
        C.unproject(np.zeros(2), 1.0, np.zeros((3, 3)), T)
    with pytest.raises(ValueError, match="cam2world"):
        C.camera_rays(torch.tensor(K)[None], torch.eye(4)[None].expand(2, 4, 4), 4, 4)
    with pytest.raises(TypeError):
        C.camera_rays(K, T, 4, 4)
    mirrored = np.diag([-1.0, 1.0, 1.0, 1.0])  # orthogonal, but a reflection
    with pytest.raises(ValueError, match="reflection"):
        C.project(np.zeros(3), K, mirrored)
    with pytest.raises(ValueError, match="reflection"):
        C.camera_rays(torch.tensor(K)[None], torch.tensor(mirrored)[None], 8, 8)
    projective = np.eye(4)
    projective[3, 2] = 0.5
    with pytest.raises(ValueError, match=r"last row must be \(0, 0, 0, 1\)"):
        C.project(np.zeros(3), K, projective)
    with pytest.raises(TypeError, match="H must be an int"):
        C.pixel_grid(8.0, 8)
    with pytest.raises(TypeError, match="W must be an int"):
        C.camera_rays(torch.tensor(K)[None], torch.eye(4)[None], 8, 8.5)


def test_bad_resize_factors_and_distances_are_refused():
    K = C.intrinsics(8)
    for bad in (float("nan"), 0, -1.0):
        with pytest.raises(ValueError, match="sx must be a finite number > 0"):
            C.scale_intrinsics(K, bad)
    with pytest.raises(ValueError, match="distance"):
        C.cam2world_from_params(30.0, 10.0, (0.0, 0.0, 0.0), distance=float("nan"))
    singular = K.copy()
    singular[2] = 0
    with pytest.raises(ValueError, match="singular"):
        C.unproject(np.zeros((1, 2)), np.ones(1), singular, np.eye(4))


def test_camera_params_round_trip():
    p = C.sample_camera_params(200, seed=3)
    q = C.camera_params_from_cam2world(C.sample_cameras(200, seed=3))
    daz = (q["azimuth"] - p["azimuth"] + 180) % 360 - 180  # circular difference
    assert np.abs(daz).max() < 1e-9 and ((q["azimuth"] >= 0) & (q["azimuth"] < 360)).all()
    assert np.allclose(q["elevation"], p["elevation"], atol=1e-9)
    assert np.allclose(q["offset"], p["offset"], atol=1e-12)
    # the centre alone would give other angles: the offset is not along the viewing direction
    centre = C.sample_cameras(200, seed=3)[:, :3, 3]
    naive = np.degrees(np.arcsin(centre[:, 2] / np.linalg.norm(centre, axis=1)))
    assert np.abs(naive - p["elevation"]).max() > 0.5
    # torch, float32, and the poles (azimuth from the right axis)
    az, el = torch.tensor([10.0, 250.0, 0.0]), torch.tensor([90.0, -90.0, 0.0])
    t = C.camera_params_from_cam2world(C.cam2world_from_params(az, el, torch.zeros(3, 3)))
    assert t["azimuth"].dtype == torch.float32
    assert torch.allclose(t["azimuth"], az, atol=1e-3) and torch.allclose(t["elevation"], el)
    with pytest.raises(ValueError, match="not a rotation"):
        C.camera_params_from_cam2world(2 * np.eye(4))
