"""Headless rendering with pyrender: rgb, mask, depth and NOCS images of a canonical mesh.

Convention
----------
- Cameras, pixels and depth follow :mod:`mva_tutorial.ops.camera`: ``K`` (3, 3) with pixel
  centres at integer + 0.5, ``cam2world`` (V, 4, 4) in the OpenGL convention, image row 0 at
  the top, depth = distance along the camera's -z (pyrender's convention), 0 on background.
- **Background** of ``rgb`` is WHITE (1.0), as in ShapeNet renders; ``mask`` says which
  pixels are foreground. ``depth`` and ``nocs`` are 0 on background.
- **NOCS** = centred canonical coordinate + 0.5, in [0, 1]. It is the float depth buffer
  unprojected with K and cam2world (not an 8-bit colour pass); the mesh must already be in
  the canonical frame (``shapes.normalize_mesh``).
- **Depth and mask are exact at pixel centres.** pyrender renders into a 4x multisampled
  framebuffer and copies depth from ONE sample, which is not at the pixel centre (on Mesa it
  sits a quarter to three eighths of a pixel away, enough for NOCS errors of 5e-3). Depth is
  therefore rendered by a second renderer whose framebuffer has a single sample; ``rgb``
  keeps pyrender's 4x antialiasing, so its silhouette pixels blend with the background.
- **Lighting**: ambient plus a directional light attached to the camera, so shading depends
  only on the surface normal relative to the viewer and appearance respects the object's
  symmetry. Face or vertex colours of ``mesh.visual`` are shown (as authored: they are
  linearised before pyrender's gamma 2.2); meshes without colours are neutral grey. Faces are
  two-sided (open meshes show their inside).

Headless OpenGL: ``PYOPENGL_PLATFORM`` is set to ``egl`` if unset and libEGL loads, else to
``osmesa`` if libOSMesa loads (the choice must be made before OpenGL is first imported; to
force one, set the variable yourself). numpy 2 removed ``np.infty``, which pyrender 0.1.45
still uses in ``Mesh.bounds``; it is restored as an alias of ``np.inf`` before importing.
"""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import os
import warnings

import numpy as np
import torch
import trimesh

from ..ops import camera
from ..ops.input_checks import check_resolution, check_shape

__all__ = ["AMBIENT", "as_model_views", "backend_name", "close_renderers", "GREY",
           "LIGHT_INTENSITY", "PACKAGES", "render_nocs_colour_pass", "render_views"]

AMBIENT = 0.55  # ambient light intensity
LIGHT_INTENSITY = 1.6  # directional light attached to the camera
GREY = (0.6, 0.6, 0.6)  # colour of meshes without colours
PACKAGES = "libegl1 and libegl-mesa0 (EGL) or libosmesa6 (OSMesa)"

_LIBS = {"egl": ("EGL", "libEGL.so.1"), "osmesa": ("OSMesa", "libOSMesa.so.8")}


def _library_loads(name: str) -> bool:
    for lib in (ctypes.util.find_library(_LIBS[name][0]), _LIBS[name][1]):
        if lib:
            try:
                ctypes.CDLL(lib)
                return True
            except OSError:
                pass
    return False


def _choose_platform(env, loads=_library_loads) -> str | None:
    """``PYOPENGL_PLATFORM`` if set, else the first of egl, osmesa whose library loads."""
    if env.get("PYOPENGL_PLATFORM"):
        return env["PYOPENGL_PLATFORM"]
    return next((name for name in ("egl", "osmesa") if loads(name)), None)


def _backend_error(platform: str | None, err: BaseException | None = None) -> RuntimeError:
    tried = (f"PYOPENGL_PLATFORM={platform}" if platform
             else "EGL (libEGL.so.1) and OSMesa (libOSMesa.so.8), neither loads")
    detail = f": {type(err).__name__}: {err}" if err is not None else ""
    return RuntimeError(
        f"headless OpenGL rendering is unavailable (tried {tried}{detail}). Install the Debian "
        f"packages {PACKAGES}, e.g. `apt-get install libegl1 libegl-mesa0`, or set "
        "PYOPENGL_PLATFORM=egl|osmesa before anything imports OpenGL."
    )


_PLATFORM = _choose_platform(os.environ)
if _PLATFORM is not None and not os.environ.get("PYOPENGL_PLATFORM"):
    os.environ["PYOPENGL_PLATFORM"] = _PLATFORM

_PYRENDER = None
_RENDERERS: dict = {}  # (resolution, "aa" | "exact") -> pyrender.OffscreenRenderer


def _pyrender():
    global _PYRENDER
    if _PYRENDER is None:
        if _PLATFORM is None:
            raise _backend_error(None)
        if not hasattr(np, "infty"):  # numpy 2 removed the alias; pyrender 0.1.45 uses it
            np.infty = np.inf  # noqa: NPY201
        try:
            import pyrender
        except Exception as err:  # a broken GL library fails at import
            raise _backend_error(_PLATFORM, err) from err
        _PYRENDER = pyrender
    return _PYRENDER


def _single_sample(renderer) -> None:
    """Make pyrender's "multisample" framebuffer single-sampled, so depth is at pixel centres."""
    from OpenGL import GL

    inner = renderer._renderer
    configure = type(inner)._configure_main_framebuffer

    def configure_single_sample():
        configure(inner)
        key = (inner._main_cb_ms, inner._main_fb_dims)
        if getattr(inner, "_mva_single_sample", None) != key:
            w, h = inner._main_fb_dims
            for rb, fmt in ((inner._main_cb_ms, GL.GL_RGBA),
                            (inner._main_db_ms, GL.GL_DEPTH_COMPONENT24)):
                GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
                GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 0, fmt, w, h)
            inner._mva_single_sample = key

    inner._configure_main_framebuffer = configure_single_sample


def _renderer(resolution: int, kind: str):
    """The cached OffscreenRenderer for this resolution and kind ("aa" or "exact")."""
    key = (resolution, kind)
    if key not in _RENDERERS:
        pyrender = _pyrender()
        try:
            r = pyrender.OffscreenRenderer(resolution, resolution)
        except Exception as err:
            raise _backend_error(_PLATFORM, err) from err
        if kind == "exact":
            _single_sample(r)
        _RENDERERS[key] = r
    return _RENDERERS[key]


def close_renderers() -> None:
    """Delete every cached renderer and its GL context (they are re-created on demand)."""
    while _RENDERERS:
        _, r = _RENDERERS.popitem()
        try:
            r.delete()
        except Exception:  # pragma: no cover - a context already torn down at exit
            pass


atexit.register(close_renderers)


# --------------------------------------------------------------------------- scenes


def _corner_colours(mesh: trimesh.Trimesh) -> np.ndarray:
    """Colour of each face corner ``(3F, 3)`` float in [0, 1] from ``mesh.visual``."""
    faces = mesh.faces
    visual = mesh.visual
    try:
        if visual.kind == "face":
            rgb = np.repeat(np.asarray(visual.face_colors)[:, :3], 3, axis=0)
        elif visual.kind == "vertex":
            rgb = np.asarray(visual.vertex_colors)[faces.reshape(-1), :3]
        elif visual.kind == "texture":
            rgb = np.asarray(visual.to_color().vertex_colors)[faces.reshape(-1), :3]
        else:
            rgb = None
    except Exception:  # a texture without image or uv: fall back to grey
        rgb = None
    if rgb is None:
        return np.broadcast_to(np.asarray(GREY), (3 * len(faces), 3)).copy()
    return rgb.astype(np.float64) / 255.0


def _mesh_node(mesh: trimesh.Trimesh, corner_rgb: np.ndarray):
    """A flat-shaded, two-sided pyrender.Mesh with the given corner colours ``(3F, 3)``."""
    pyrender = _pyrender()
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=1.0,
        alphaMode="OPAQUE", doubleSided=True,
    )
    colours = np.concatenate([corner_rgb, np.ones((len(corner_rgb), 1))], axis=1)
    prim = pyrender.Primitive(
        positions=mesh.vertices[mesh.faces].reshape(-1, 3).astype(np.float32),
        normals=np.repeat(mesh.face_normals, 3, axis=0).astype(np.float32),
        color_0=colours.astype(np.float32), material=material, mode=4,  # GL_TRIANGLES
    )
    return pyrender.Mesh(primitives=[prim])


def _check_inputs(mesh, cam2world, K, resolution):
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise ValueError("mesh has no faces")
    check_resolution(resolution)
    T = np.asarray(cam2world.detach().cpu() if isinstance(cam2world, torch.Tensor)
                   else cam2world, dtype=np.float64)
    K = np.asarray(K.detach().cpu() if isinstance(K, torch.Tensor) else K, dtype=np.float64)
    if T.shape == (4, 4):
        T = T[None]
    check_shape(torch.empty(T.shape, device="meta"), "cam2world", ("V", 4, 4))
    check_shape(torch.empty(K.shape, device="meta"), "K", (3, 3))
    camera.check_cam2world(T, np)
    camera.check_intrinsics(K, np)
    return T, K, int(resolution)


def _clip_planes(mesh: trimesh.Trimesh, T: np.ndarray) -> tuple[float, float]:
    """Near / far planes that bracket the mesh's bounding sphere from every camera."""
    centre = mesh.bounds.mean(axis=0)
    radius = 0.5 * float(np.linalg.norm(mesh.extents)) + 1e-3
    dist = np.linalg.norm(T[:, :3, 3] - centre, axis=1)
    near = max(0.5 * float(dist.min() - radius), 0.01)
    far = float(dist.max() + radius) * 1.05 + 0.01
    return near, far


def _scene(pyrender, mesh_node, K, near, far, bg, ambient):
    scene = pyrender.Scene(bg_color=[bg, bg, bg, 1.0], ambient_light=[ambient] * 3)
    scene.add(mesh_node)
    cam = pyrender.IntrinsicsCamera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], znear=near, zfar=far)
    return scene, scene.add(cam, pose=np.eye(4))


# --------------------------------------------------------------------------- public


def render_views(mesh: trimesh.Trimesh, cam2world, K, resolution: int) -> dict:
    """Render V views of a canonical mesh; see the module's Convention.

    Args:
        mesh: a ``trimesh.Trimesh`` in the canonical frame (inside ``[-0.5, 0.5]^3``).
        cam2world: ``(V, 4, 4)`` (or one ``(4, 4)``) OpenGL camera-to-world matrices.
        K: ``(3, 3)`` intrinsics for a ``resolution`` x ``resolution`` image.

    Returns dict of numpy arrays: ``rgb`` (V, H, W, 3) float32 in [0, 1] (white background),
    ``mask`` (V, H, W) bool, ``depth`` (V, H, W) float32 (along -z, 0 on background),
    ``nocs`` (V, H, W, 3) float32 in [0, 1] (0 on background), and the cameras ``K`` (3, 3)
    and ``cam2world`` (V, 4, 4) as float64.
    """
    T, K, res = _check_inputs(mesh, cam2world, K, resolution)
    pyrender = _pyrender()
    lo, hi = mesh.bounds
    if (lo < -0.5 - 1e-3).any() or (hi > 0.5 + 1e-3).any():
        warnings.warn("mesh extends outside [-0.5, 0.5]^3, so NOCS values are clipped to [0, 1];"
                      " normalise it first (shapes.normalize_mesh)", stacklevel=2)
    near, far = _clip_planes(mesh, T)
    corner = _corner_colours(mesh) ** 2.2  # pyrender applies gamma 1/2.2 after lighting
    scene_rgb, cam_rgb = _scene(pyrender, _mesh_node(mesh, corner), K, near, far, 1.0, AMBIENT)
    light = scene_rgb.add(pyrender.DirectionalLight(color=np.ones(3), intensity=LIGHT_INTENSITY))
    scene_d, cam_d = _scene(pyrender, _mesh_node(mesh, corner), K, near, far, 0.0, 0.0)
    aa, exact = _renderer(res, "aa"), _renderer(res, "exact")
    flags = pyrender.RenderFlags
    V = len(T)
    rgb = np.empty((V, res, res, 3), dtype=np.float32)
    depth = np.empty((V, res, res), dtype=np.float32)
    for v in range(V):
        for node in (cam_rgb, light):
            scene_rgb.set_pose(node, T[v])
        scene_d.set_pose(cam_d, T[v])
        colour, _ = aa.render(scene_rgb)
        rgb[v] = colour.astype(np.float32) / 255.0
        depth[v] = exact.render(scene_d, flags=flags.FLAT)[1]
    mask = depth > 0
    nocs = camera.unproject_depth(depth.astype(np.float64), K, T) + 0.5
    nocs = np.where(mask[..., None], np.clip(nocs, 0.0, 1.0), 0.0).astype(np.float32)
    return {"rgb": rgb, "mask": mask, "depth": depth, "nocs": nocs, "K": K, "cam2world": T}


def render_nocs_colour_pass(mesh: trimesh.Trimesh, cam2world, K, resolution: int) -> np.ndarray:
    """The 8-bit NOCS a colour pass gives: ``(V, H, W, 3)`` float32, multiples of 1/255.

    Each vertex is coloured by its NOCS (position + 0.5), rendered unlit and antialiased
    (pyrender's 4x multisampling) on a black background, and quantised to uint8. Compared
    with ``render_views(...)["nocs"]`` it agrees to about 0.002-0.003 inside the object and
    differs on silhouette pixels, where colour blends with the background; this is why the
    dataset computes NOCS from the float depth buffer instead.
    """
    T, K, res = _check_inputs(mesh, cam2world, K, resolution)
    pyrender = _pyrender()
    near, far = _clip_planes(mesh, T)
    corner = np.clip(mesh.vertices[mesh.faces].reshape(-1, 3) + 0.5, 0.0, 1.0)
    scene, cam = _scene(pyrender, _mesh_node(mesh, corner), K, near, far, 0.0, 0.0)
    aa = _renderer(res, "aa")
    out = np.empty((len(T), res, res, 3), dtype=np.float32)
    for v in range(len(T)):
        scene.set_pose(cam, T[v])
        colour, _ = aa.render(scene, flags=pyrender.RenderFlags.FLAT)
        out[v] = colour.astype(np.float32) / 255.0
    return out


def backend_name() -> str:
    """The OpenGL platform the renderer uses (``"egl"`` or ``"osmesa"``), or ``"none"``."""
    return _PLATFORM or "none"


def as_model_views(renders: dict | list[dict], dtype: torch.dtype = torch.float32,
                   device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """The output of :func:`render_views` as the tensors the models take.

    ``renders`` is one ``render_views`` dict (one object: B = 1) or a list of them (B objects,
    each with the same V and resolution). Returns ``rgb (B, V, 3, H, W)`` (``dtype``, in
    ``[0, 1]``, white background), ``mask (B, V, 1, H, W)`` bool, ``K (B, 3, 3)`` and
    ``cam2world (B, V, 4, 4)`` (``dtype``): numpy's channels-last images become torch's
    channels-first, the cameras get the batch axis. ``mva_tutorial.load_pretrained(...)
    .predict_occupancy(v["rgb"], v["mask"])`` then reads them.

    >>> fake = {"rgb": np.ones((2, 8, 8, 3), np.float32), "mask": np.zeros((2, 8, 8), bool),
    ...         "K": np.eye(3), "cam2world": np.tile(np.eye(4), (2, 1, 1))}
    >>> {k: tuple(v.shape) for k, v in as_model_views(fake).items()}
    {'rgb': (1, 2, 3, 8, 8), 'mask': (1, 2, 1, 8, 8), 'K': (1, 3, 3), 'cam2world': (1, 2, 4, 4)}
    """
    items = [renders] if isinstance(renders, dict) else list(renders)
    if not items:
        raise ValueError("as_model_views needs at least one render_views dict")
    for n, r in enumerate(items):
        missing = {"rgb", "mask", "K", "cam2world"} - set(r) if isinstance(r, dict) else None
        if missing is None or missing:
            raise ValueError(f"renders[{n}] must be a dict of render_views (rgb, mask, K, "
                             f"cam2world); missing {sorted(missing or [])}")
        rgb = np.asarray(r["rgb"])
        if rgb.ndim != 4 or rgb.shape[-1] != 3 or np.asarray(r["mask"]).shape != rgb.shape[:3]:
            raise ValueError(f"renders[{n}]: rgb must be (V, H, W, 3) and mask (V, H, W), got "
                             f"{rgb.shape} and {np.asarray(r['mask']).shape}")
    shapes = {np.asarray(r["rgb"]).shape for r in items}
    if len(shapes) > 1:
        raise ValueError(f"every object needs the same views and resolution, got {sorted(shapes)}")

    def stack(key, fn):
        return torch.stack([torch.as_tensor(fn(np.asarray(r[key]))) for r in items]).to(device)

    return {"rgb": stack("rgb", lambda a: a.transpose(0, 3, 1, 2).copy()).to(dtype),
            "mask": stack("mask", lambda a: a[:, None].astype(bool)),
            "K": stack("K", lambda a: a.astype(np.float64)).to(dtype),
            "cam2world": stack("cam2world", lambda a: a.reshape(-1, 4, 4).astype(np.float64)
                               ).to(dtype)}
