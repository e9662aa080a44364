"""Render the README's overview picture: docs/overview.png.

    python docs/make_readme_figure.py [--out docs/overview.png]

Top row: one procedural object of each of the 13 categories (rgb, 128 x 128) with its category
and the symmetry it was built with. Bottom row: for four of them, a second view and its NOCS map
(canonical x, y, z + 0.5 as red, green, blue), and the NOCS pixels of five views of one chair
lifted into one canonical point cloud. Needs headless OpenGL (EGL or OSMesa), about 10 s.
The PNG is written atomically (reduced to 256 colours only if it exceeds 290 KB).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from mva_tutorial.data import render, shapes  # noqa: E402
from mva_tutorial.ops import camera  # noqa: E402
from mva_tutorial.viz import set_axes_equal  # noqa: E402

RES = 128
SEED = 1  # the object of each category: make_shape(category, SEED)
PAIRS = ("chair", "table", "car", "lamp")  # objects shown with a NOCS map
DISTANCE = 1.5  # closer than the dataset's 2, so the objects fill the thumbnails


def _cam(azimuth: float, elevation: float) -> np.ndarray:
    return camera.cam2world_from_params(np.array([azimuth]), np.array([elevation]),
                                        np.zeros((1, 3)), DISTANCE)


def make_figure():
    """Build the figure (matplotlib ``Figure``) without saving it."""
    K = camera.intrinsics(RES)
    meshes = {c: shapes.make_shape(c, SEED) for c in shapes.CATEGORIES}
    front = _cam(35.0, 20.0)
    n = len(shapes.CATEGORIES)
    fig = plt.figure(figsize=(1.15 * n, 3.0))
    gs = fig.add_gridspec(2, n, height_ratios=(1, 1.05), hspace=0.35, wspace=0.04,
                          left=0.005, right=0.995, top=0.9, bottom=0.02)
    for col, c in enumerate(shapes.CATEGORIES):
        mesh, sym = meshes[c]
        ax = fig.add_subplot(gs[0, col])
        ax.imshow(render.render_views(mesh, front, K, RES)["rgb"][0])
        ax.set_title(f"{c}\n{sym}", fontsize=8)
        ax.axis("off")
    side = _cam(300.0, 25.0)
    for p, c in enumerate(PAIRS):
        out = render.render_views(meshes[c][0], side, K, RES)
        for k, (img, name) in enumerate(((out["rgb"][0], "view"), (out["nocs"][0], "NOCS"))):
            ax = fig.add_subplot(gs[1, 2 * p + k])
            ax.imshow(img)
            ax.set_title(f"{c} {name}", fontsize=7)
            ax.axis("off")
    ax = fig.add_subplot(gs[1, 2 * len(PAIRS):], projection="3d")
    cams = camera.sample_cameras(5, seed=3)
    out = render.render_views(meshes["chair"][0], cams, camera.intrinsics(64), 64)
    pts = out["nocs"][out["mask"]]  # (N, 3) in [0, 1]
    ax.scatter(*(pts - 0.5).T, c=pts, s=1.5, depthshade=False)
    for a in (-0.5, 0.5):  # the edges of the canonical cube
        for b in (-0.5, 0.5):
            for d in range(3):
                seg = np.zeros((2, 3))
                seg[:, d] = (-0.5, 0.5)
                seg[:, (d + 1) % 3], seg[:, (d + 2) % 3] = a, b
                ax.plot(*seg.T, color="0.7", lw=0.5)
    set_axes_equal(ax, half=0.42)
    ax.set_axis_off()
    ax.set_title("NOCS pixels of 5 views lifted into\none canonical point cloud", fontsize=7)
    ax.view_init(elev=20, azim=-60)
    return fig


def save_png(fig, out: Path, dpi: int = 100, max_kb: int = 290) -> None:
    """Save ``fig`` as a PNG at ``out``, atomically; as 256 colours if larger than ``max_kb``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi)
        img = Image.open(tmp).convert("RGB")
        img.save(tmp, optimize=True)
        if os.path.getsize(tmp) > max_kb * 1024:
            img.quantize(colors=256, method=Image.Quantize.MAXCOVERAGE,
                         dither=Image.Dither.FLOYDSTEINBERG).save(tmp, optimize=True)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the picture is for everyone
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "overview.png")
    args = p.parse_args(argv)
    fig = make_figure()
    save_png(fig, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
