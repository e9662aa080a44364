"""Part-building helpers and colour tables for :mod:`mva_tutorial.data.shapes`.

`Parts` collects (part type, closed mesh) pairs built from trimesh primitives (boxes, rods
and frusta, capsules, spheres, convex hulls) and `Parts.merge` colours them per part type
from `PALETTES` and concatenates them. The per-category generators that use these live in
:mod:`mva_tutorial.data.shapes.generators` and :mod:`mva_tutorial.data.shapes.furniture`.

Convention: the canonical frame of DESIGN.md section 1 (z up, left-right axis y, front +x).
"""

from __future__ import annotations

import colorsys

import numpy as np
import trimesh

_N = 32  # sections of every round part (divisible by 4, so 32-gons keep the 4-fold symmetry)


def ring(c, d, r: float, n: int = _N) -> np.ndarray:
    """(n, 3) points of a circle of radius r about centre c in the plane normal to d.

    The in-plane basis is built from d and z only, so rotating d about z rotates the ring
    and mirroring d in y mirrors it (n even): rods built this way keep those symmetries.
    """
    d = np.asarray(d, float) / np.linalg.norm(d)
    a = np.cross(d, [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-9:
        a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    else:
        a /= np.linalg.norm(a)
        b = np.cross(d, a)
    t = 2 * np.pi * np.arange(n) / n
    return np.asarray(c, float) + r * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)


class Parts:
    """Collects (part type, closed mesh) pairs; `merge` colours them per type."""

    def __init__(self) -> None:
        self.items: list[tuple[str, trimesh.Trimesh]] = []

    def add(self, part: str, mesh: trimesh.Trimesh) -> None:
        self.items.append((part, mesh))

    def box(self, part, ext, c) -> None:
        self.add(part, trimesh.creation.box(extents=ext, transform=_shift(c)))

    def hull(self, part, pts) -> None:
        self.add(part, trimesh.convex.convex_hull(np.asarray(pts, float)))

    def rod(self, part, p0, p1, r0, r1=None) -> None:
        """Cylinder (or frustum with end radius r1) from p0 to p1."""
        d = np.subtract(p1, p0)
        self.hull(part, np.vstack([ring(p0, d, r0), ring(p1, d, r0 if r1 is None else r1)]))

    def sphere(self, part, r, c) -> None:
        self.add(part, trimesh.creation.uv_sphere(r, count=[8, 16], transform=_shift(c)))

    def capsule(self, part, r, p0, p1) -> None:
        s = trimesh.creation.uv_sphere(r, count=[8, 16]).vertices
        self.hull(part, np.vstack([s + p0, s + p1]))

    def slab(self, part, x0, x1, y, half_w, z0, z1, lean=0.0) -> None:
        """Box [x0, x1] x [y - half_w, y + half_w] x [z0, z1], leaning by -lean in x at z1."""
        self.hull(part, [(x - lean * (z - z0) / (z1 - z0), y + s * half_w, z)
                         for x in (x0, x1) for s in (-1, 1) for z in (z0, z1)])

    def merge(self, rng: np.random.Generator, palette: dict) -> trimesh.Trimesh:
        names = sorted(palette)  # colours drawn for every type, in a fixed order
        colours = {n: _colour(rng, *palette[n]) for n in names}
        used = sorted({p for p, _ in self.items})
        labels = []
        for part, m in self.items:
            m.visual.face_colors = colours[part]
            labels.append(np.full(len(m.faces), used.index(part)))
        mesh = trimesh.util.concatenate([m for _, m in self.items])
        mesh.metadata.update(part_names=tuple(used), face_part=np.concatenate(labels))
        return mesh


def _shift(c) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = c
    return t


def _colour(rng, h: float, s: float, v: float, jitter: float) -> np.ndarray:
    """RGBA uint8 from HSV, hue moved by up to +-jitter/2 (1.0: any hue)."""
    h = (h + jitter * rng.uniform(-0.5, 0.5)) % 1.0
    s = float(np.clip(s * rng.uniform(0.8, 1.2), 0, 1))
    v = float(np.clip(v * rng.uniform(0.8, 1.15), 0.05, 1))
    rgb = np.round(np.array(colorsys.hsv_to_rgb(h, s, v)) * 255)
    return np.array([*rgb, 255], dtype=np.uint8)


def pick(rng, options):
    return options[int(rng.integers(len(options)))]


def wings(P, part, x, z, root, tip, span, sweep, thick, y0):
    """Add a mirrored pair of flat trapezoid wings (root chord at |y| = y0, tip at y0 + span)."""
    for s in (-1, 1):
        le, te = x + root / 2, x - root / 2
        outline = ((le, y0), (te, y0), (le - sweep, y0 + span), (le - sweep - tip, y0 + span))
        P.hull(part, [(a, s * b, z + dz) for a, b in outline for dz in (-thick / 2, thick / 2)])


def _palettes(table: str) -> dict[str, dict[str, tuple[float, float, float, float]]]:
    """``{category: {part: (hue, saturation, value, hue jitter)}}`` from the rows of ``table``."""
    out: dict[str, dict[str, tuple[float, float, float, float]]] = {}
    for row in table.splitlines():
        if row.strip() and not row.lstrip().startswith("#"):
            category, part, *hsvj = row.split()
            out.setdefault(category, {})[part] = tuple(float(x) for x in hsvj)
    return out


PALETTES = _palettes("""
# category  part      hue    sat    value  jitter
aero        body      0.6    0.08   0.92   0.2
aero        wing      0.58   0.2    0.72   0.1
aero        fin       0.0    0.75   0.8    1.0
aero        engine    0.6    0.15   0.45   0.1
bench       seat      0.08   0.6    0.65   0.06
bench       leg       0.6    0.15   0.3    0.3
bench       back      0.07   0.55   0.55   0.06
cabinet     body      0.09   0.5    0.7    0.1
cabinet     door      0.1    0.35   0.85   0.2
cabinet     handle    0.6    0.05   0.6    0.1
cabinet     plinth    0.07   0.5    0.3    0.1
cabinet     top       0.08   0.6    0.5    0.1
car         body      0.0    0.75   0.8    1.0
car         cabin     0.58   0.4    0.35   0.05
car         wheel     0.0    0.0    0.12   0.0
car         hub       0.6    0.05   0.75   0.0
car         bumper    0.6    0.1    0.5    0.1
car         light     0.14   0.7    0.95   0.05
chair       seat      0.0    0.6    0.7    1.0
chair       leg       0.08   0.5    0.4    0.15
chair       back      0.0    0.55   0.6    1.0
chair       arm       0.08   0.4    0.5    0.15
chair       ring      0.6    0.1    0.35   0.1
display     frame     0.6    0.1    0.25   0.2
display     screen    0.6    0.6    0.5    0.1
display     stand     0.6    0.05   0.55   0.2
lamp        base      0.1    0.3    0.4    0.2
lamp        pole      0.12   0.2    0.7    0.2
lamp        shade     0.1    0.5    0.9    1.0
lamp        bulb      0.15   0.3    1.0    0.05
speaker     body      0.08   0.4    0.35   0.3
speaker     driver    0.6    0.1    0.15   0.1
speaker     cap       0.6    0.1    0.55   0.1
speaker     base      0.6    0.05   0.3    0.1
rifle       metal     0.6    0.1    0.22   0.1
rifle       wood      0.07   0.65   0.5    0.08
rifle       mag       0.3    0.2    0.25   0.4
rifle       scope     0.6    0.05   0.1    0.1
sofa        frame     0.0    0.45   0.55   1.0
sofa        cushion   0.0    0.35   0.75   1.0
sofa        leg       0.07   0.6    0.3    0.05
table       top       0.08   0.55   0.7    0.1
table       leg       0.07   0.5    0.4    0.3
table       shelf     0.09   0.45   0.55   0.1
phone       body      0.6    0.1    0.4    1.0
phone       screen    0.62   0.7    0.3    0.05
phone       button    0.6    0.05   0.7    0.1
phone       camera    0.0    0.0    0.05   0.0
vessel      hull      0.0    0.6    0.6    1.0
vessel      cabin     0.1    0.05   0.95   0.1
vessel      mast      0.08   0.5    0.45   0.05
vessel      sail      0.15   0.05   0.97   0.05
vessel      funnel    0.02   0.8    0.75   0.1
""")
"""Category -> part type -> ``(hue, saturation, value, hue jitter)``, each in [0, 1]; a hue
jitter of 1.0 means any hue. :meth:`Parts.merge` draws one colour per part type from these."""
