"""Voxel grids: cell centres, occupancy of meshes, distance fields, surface samples.

Convention
----------
A grid has ``R`` cells per axis over the canonical cube ``[-0.5, 0.5]^3``. Cell ``(i, j, k)``
has its centre at ``(-0.5 + (i + 0.5) / R, -0.5 + (j + 0.5) / R, -0.5 + (k + 0.5) / R)`` and
arrays are indexed ``[i, j, k]`` = ``[x, y, z]`` (DESIGN.md section 1). A cell is *occupied*
when its centre lies inside the filled shape or the surface crosses the cell (closed cell:
touching counts). ``voxelize_in_box`` is the same over any axis-aligned cube
``origin + size * [0, 1]^3``; ``voxelize`` is it with ``origin = -0.5, size = 1``.

How inside is decided (works on open, non-watertight meshes)
------------------------------------------------------------
The mesh is split into connected pieces (vertices merged by position first, so texture
seams do not cut pieces apart). For each piece and each axis, a ray through every column of
cell centres counts the piece's surface crossings below and above each centre; the axis votes
"inside" when both counts are odd. A cell is inside a piece when at least two of the three
axes vote so, and inside the shape when inside any piece (the procedural shapes are unions of
closed, overlapping parts, where parity over the whole mesh would be wrong). On a closed piece
this is exact ray parity; on an open one (a box missing a face) the two axes that see the
walls still agree. "The surface crosses the cell" is an exact triangle-box overlap test
(separating axes).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import torch
import trimesh
from scipy.spatial import cKDTree

from .grid import cell_centers_1d
from .input_checks import check_positive_int, check_resolution, check_shape

__all__ = ["cell_centers", "distance_field", "grid_to_points", "points_to_grid_index",
           "sample_surface", "surface_distance_reference", "voxelize", "voxelize_in_box"]

_PAIR_CHUNK = 1_000_000  # (triangle, cell) pairs processed at once


def _check_array(x, name: str, expected) -> np.ndarray:
    """Shape-check a numpy array (or array-like) with ``check_shape`` and return it."""
    x = np.asarray(x)
    check_shape(torch.empty(x.shape, device="meta"), name, expected)
    return x


def _check_mesh(mesh) -> trimesh.Trimesh:
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(
            f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__} (for a Scene use "
            "trimesh.load(path, force='mesh'))"
        )
    if len(mesh.faces) == 0:
        raise ValueError("mesh has no faces")
    if not np.isfinite(mesh.vertices).all():
        raise ValueError("mesh.vertices contains NaN or inf")
    return mesh


# --------------------------------------------------------------------------- grid helpers


def cell_centers(resolution: int = 32) -> np.ndarray:
    """Centres of all cells, ``(R, R, R, 3)`` float64, ``[i, j, k]`` = x, y, z (see Convention).

    >>> cell_centers(2)[1, 0, 1].tolist()  # cell (1, 0, 1) of a 2^3 grid
    [0.25, -0.25, 0.25]
    """
    r = check_resolution(resolution)
    c = cell_centers_1d(r, torch.float64).numpy()  # (R,)
    return np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1)


def grid_to_points(indices, resolution: int = 32) -> np.ndarray:
    """Cell indices ``(..., 3)`` (int, order i, j, k) -> their centres ``(..., 3)`` float64.

    >>> grid_to_points(np.array([0, 1, 3]), resolution=4).tolist()
    [-0.375, -0.125, 0.375]
    """
    r = check_resolution(resolution)
    idx = _check_array(indices, "indices", ("...", 3))
    if not np.issubdtype(idx.dtype, np.integer):
        raise TypeError(f"indices must be integers, got {idx.dtype}")
    return -0.5 + (idx + 0.5) / r


def points_to_grid_index(points, resolution: int = 32) -> np.ndarray:
    """Points ``(..., 3)`` -> index ``(..., 3)`` int64 of the cell that contains each one.

    Cell ``i`` covers ``[-0.5 + i / R, -0.5 + (i + 1) / R)``. Points outside the cube get
    indices outside ``[0, R - 1]``; keep ``((idx >= 0) & (idx < R)).all(-1)`` to drop them.

    >>> points_to_grid_index(np.array([[0.0, -0.49, 0.6]]), resolution=4).tolist()  # z outside
    [[2, 0, 4]]
    """
    r = check_resolution(resolution)
    p = _check_array(points, "points", ("...", 3)).astype(np.float64)
    if not np.isfinite(p).all():
        raise ValueError("points contains NaN or inf")
    return np.floor((p + 0.5) * r).astype(np.int64)


# --------------------------------------------------------------------------- pieces


def _merged_pieces(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    """Triangles ``(F, 3, 3)`` grouped into connected pieces after merging equal positions."""
    scale = max(float(mesh.scale), 1e-12)
    q = np.round(mesh.vertices / (1e-7 * scale)).astype(np.int64)
    _, inv = np.unique(q, axis=0, return_inverse=True)
    faces = inv.reshape(-1)[mesh.faces]
    n = int(faces.max()) + 1
    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = scipy.sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, vertex_label = scipy.sparse.csgraph.connected_components(graph, directed=False)
    face_label = vertex_label[faces[:, 0]]
    order = np.argsort(face_label, kind="stable")
    splits = np.flatnonzero(np.diff(face_label[order])) + 1
    tris = np.asarray(mesh.triangles, dtype=np.float64)
    return [tris[group] for group in np.split(order, splits)]


# --------------------------------------------------------------------------- inside (parity)


def _expand_ranges(lo: np.ndarray, hi: np.ndarray):
    """For boxes of integer ranges ``lo..hi`` (``(T, D)``), list (box, offset (D,)) pairs."""
    ext = np.maximum(hi - lo + 1, 0)
    counts = ext.prod(axis=1)
    owner = np.repeat(np.arange(len(lo)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    offsets = np.empty((len(owner), lo.shape[1]), dtype=np.int64)
    for d in range(lo.shape[1] - 1, -1, -1):
        e = ext[owner, d]
        offsets[:, d] = local % e
        local = local // e
    return owner, lo[owner] + offsets


def _chunks(counts: np.ndarray):
    """Split triangles into consecutive chunks of at most ``_PAIR_CHUNK`` pairs."""
    start, acc = 0, 0
    for t, c in enumerate(counts):
        if acc + c > _PAIR_CHUNK and t > start:
            yield slice(start, t)
            start, acc = t, 0
        acc += c
    if start < len(counts):
        yield slice(start, len(counts))


def _parity_axis(tris: np.ndarray, r: int, axis: int) -> np.ndarray:
    """Axis vote for one piece: ``(R, R, R)`` bool, True where both crossing counts are odd.

    ``tris`` ``(T, 3, 3)`` are in grid units (cell centres at ``index + 0.5``).
    """
    p_ax, q_ax = [a for a in range(3) if a != axis]
    # a tiny irrational shift keeps the rays off shared edges and vertices
    pq = tris[:, :, [p_ax, q_ax]] - np.array([1.3e-9 * np.sqrt(2), 1.7e-9 * np.sqrt(3)])
    a = tris[:, :, axis]
    lo = np.clip(np.ceil(pq.min(axis=1) - 0.5), 0, r).astype(np.int64)
    hi = np.clip(np.floor(pq.max(axis=1) - 0.5), -1, r - 1).astype(np.int64)
    hist = np.zeros(r * r * (r + 1), dtype=np.int64)
    counts = np.maximum(hi - lo + 1, 0).prod(axis=1)
    for sl in _chunks(counts):
        owner, cols = _expand_ranges(lo[sl], hi[sl])
        if len(owner) == 0:
            continue
        t = pq[sl][owner]  # (P, 3, 2)
        a_t = a[sl][owner]  # (P, 3)
        cp, cq = cols[:, 0] + 0.5, cols[:, 1] + 0.5
        (p0, p1, p2), (q0, q1, q2) = t[:, :, 0].T, t[:, :, 1].T
        den = (q1 - q2) * (p0 - p2) + (p2 - p1) * (q0 - q2)
        safe = np.where(den == 0, 1.0, den)
        l0 = ((q1 - q2) * (cp - p2) + (p2 - p1) * (cq - q2)) / safe
        l1 = ((q2 - q0) * (cp - p2) + (p0 - p2) * (cq - q2)) / safe
        l2 = 1.0 - l0 - l1
        hit = (den != 0) & (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        depth = l0 * a_t[:, 0] + l1 * a_t[:, 1] + l2 * a_t[:, 2]
        # first cell whose centre lies above the crossing
        k0 = np.clip(np.floor(depth - 0.5) + 1, 0, r).astype(np.int64)
        flat = (cols[:, 0] * r + cols[:, 1]) * (r + 1) + k0
        hist += np.bincount(flat[hit], minlength=hist.size)
    hist = hist.reshape(r, r, r + 1)
    below = np.cumsum(hist, axis=-1)[..., :r]
    above = hist.sum(axis=-1, keepdims=True) - below
    vote = (below % 2 == 1) & (above % 2 == 1)  # indexed [p, q, axis]
    return np.moveaxis(vote, -1, axis)


def _inside_piece(tris: np.ndarray, r: int) -> np.ndarray:
    votes = sum(_parity_axis(tris, r, ax).astype(np.int8) for ax in range(3))
    return votes >= 2


# --------------------------------------------------------------------------- surface (SAT)


def _triangle_box_overlap(v: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Separating-axis test of triangles ``(P, 3, 3)`` against unit cubes at ``centre`` (P, 3).

    Box half-size 0.5 (grid units); the caller guarantees the bounding boxes overlap.
    Returns ``(P,)`` bool, True when they overlap (touching counts).
    """
    tol = 1e-9
    v = v - centre[:, None, :]
    sep = np.zeros(len(v), dtype=bool)
    edges = (v[:, 1] - v[:, 0], v[:, 2] - v[:, 1], v[:, 0] - v[:, 2])
    for e in edges:
        for j in range(3):
            # axis = e x unit_j; with unit_j the j-th basis vector only two components survive
            u, w = (j + 1) % 3, (j + 2) % 3
            axis = np.zeros_like(e)
            axis[:, u] = e[:, w]
            axis[:, w] = -e[:, u]
            proj = np.einsum("pd,pkd->pk", axis, v)
            rad = 0.5 * np.abs(axis).sum(axis=1)
            sep |= (proj.min(axis=1) > rad + tol) | (proj.max(axis=1) < -rad - tol)
    normal = np.cross(edges[0], edges[1])
    dist = np.einsum("pd,pd->p", normal, v[:, 0])
    sep |= np.abs(dist) > 0.5 * np.abs(normal).sum(axis=1) + tol
    return ~sep


def _surface_cells(tris: np.ndarray, r: int) -> np.ndarray:
    """Cells ``(R, R, R)`` that any triangle (grid units) overlaps."""
    lo = np.clip(np.floor(tris.min(axis=1)), 0, r).astype(np.int64)
    hi = np.clip(np.floor(tris.max(axis=1)), -1, r - 1).astype(np.int64)
    outside = (tris.max(axis=1) < 0).any(axis=1) | (tris.min(axis=1) > r).any(axis=1)
    hi[outside] = lo[outside] - 1
    occ = np.zeros(r**3, dtype=bool)
    counts = np.maximum(hi - lo + 1, 0).prod(axis=1)
    for sl in _chunks(counts):
        owner, cells = _expand_ranges(lo[sl], hi[sl])
        if len(owner) == 0:
            continue
        hit = _triangle_box_overlap(tris[sl][owner], cells + 0.5)
        c = cells[hit]
        occ[(c[:, 0] * r + c[:, 1]) * r + c[:, 2]] = True
    return occ.reshape(r, r, r)


# --------------------------------------------------------------------------- public


def voxelize_in_box(mesh: trimesh.Trimesh, origin, size: float, resolution: int) -> np.ndarray:
    """Occupancy of ``mesh`` on the cube ``origin + size * [0, 1]^3``, ``(R, R, R)`` bool.

    Cell ``(i, j, k)`` covers ``origin + size * ([i, i+1], [j, j+1], [k, k+1]) / R``; indexed
    ``[x, y, z]``. Occupied = centre inside (per-piece 3-axis ray parity, see module doc) or
    surface crosses the cell (exact triangle-box test). Parts outside the box are ignored.

    >>> box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    >>> bool(voxelize_in_box(box, (-0.25, -0.25, -0.25), 0.5, 4).all())  # the box fills its cube
    True
    """
    mesh = _check_mesh(mesh)
    r = check_resolution(resolution)
    origin = _check_array(origin, "origin", (3,)).astype(np.float64)
    if not (np.isfinite(origin).all() and np.isfinite(size) and size > 0):
        raise ValueError(f"need a finite origin and size > 0, got origin={origin}, size={size}")
    cell = float(size) / r
    occ = np.zeros((r, r, r), dtype=bool)
    for tris in _merged_pieces(mesh):
        g = (tris - origin) / cell  # grid units: cell centres at index + 0.5
        occ |= _surface_cells(g, r)
        if len(g) >= 4:  # fewer triangles cannot enclose a volume
            occ |= _inside_piece(g, r)
    return occ


def voxelize(mesh: trimesh.Trimesh, resolution: int = 32) -> np.ndarray:
    """Occupancy ``(R, R, R)`` bool of a canonical mesh on ``[-0.5, 0.5]^3``, indexed [x, y, z].

    Works on open and non-watertight meshes and on unions of overlapping closed parts.
    About 0.1 s for a 10k-face mesh at R = 32.

    >>> occ = voxelize(trimesh.creation.box(extents=(0.5, 0.5, 0.5)), resolution=8)
    >>> occ.shape, bool(occ[4, 4, 4]), bool(occ[0, 0, 0])  # the centre is inside, a corner not
    ((8, 8, 8), True, False)
    """
    return voxelize_in_box(mesh, np.full(3, -0.5), 1.0, resolution)


def _sample_with_faces(mesh: trimesh.Trimesh, n: int, seed: int):
    if mesh.area <= 0:
        raise ValueError("mesh has zero surface area; cannot sample its surface")
    points, faces = trimesh.sample.sample_surface(mesh, int(n), seed=seed)
    return np.asarray(points, dtype=np.float64), np.asarray(faces)


def sample_surface(mesh: trimesh.Trimesh, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points ``(n, 3)`` float64, area-uniform on the surface; same seed, same points.

    >>> pts = sample_surface(trimesh.creation.box(extents=(0.5, 0.5, 0.5)), 100, seed=0)
    >>> pts.shape, float(np.abs(pts).max(1).min())  # every point on a face: max |coordinate| 0.25
    ((100, 3), 0.25)
    """
    mesh = _check_mesh(mesh)
    n = check_positive_int(n, "n")
    return _sample_with_faces(mesh, n, seed)[0]


def distance_field(
    mesh: trimesh.Trimesh, resolution: int = 32, n_samples: int = 60_000, seed: int = 0
) -> np.ndarray:
    """Unsigned distance ``(R, R, R)`` float32 from each cell centre to the surface, [x, y, z].

    Canonical units. Distance to the nearest of ``n_samples`` area-uniform surface samples
    (scipy cKDTree), in two levels: ``n_samples // 12`` samples for every centre, then all of
    them for the centres within 3 cells of the surface (far from the surface the coarse set
    is as accurate, and a query there costs much more). Samples lie on the surface, so the
    result is never below the true distance and exceeds it by the sampling error, about
    0.004 at the default on a normalised mesh. ``surface_distance_reference`` is exact.

    >>> d = distance_field(trimesh.creation.box(extents=(0.5, 0.5, 0.5)), 8, n_samples=2000)
    >>> d.shape, d.dtype, round(float(d[0, 0, 0]), 2)  # corner cell: about sqrt(3) * 0.1875 away
    ((8, 8, 8), dtype('float32'), 0.34)
    """
    mesh = _check_mesh(mesh)
    r = check_resolution(resolution)
    n_samples = check_positive_int(n_samples, "n_samples", minimum=12)
    centres = cell_centers(r).reshape(-1, 3)
    coarse = _sample_with_faces(mesh, max(n_samples // 12, 1), seed)[0]
    dist, _ = cKDTree(coarse).query(centres, k=1)
    near = dist < 3.0 / r
    if near.any():
        fine = _sample_with_faces(mesh, n_samples, seed + 1)[0]
        dist_fine, _ = cKDTree(fine).query(centres[near], k=1)
        dist[near] = np.minimum(dist[near], dist_fine)
    return dist.reshape(r, r, r).astype(np.float32)


def surface_distance_reference(mesh: trimesh.Trimesh, points) -> np.ndarray:
    """Exact unsigned distance ``(N,)`` from points ``(N, 3)`` to the mesh (brute force, slow).

    Every point against every triangle with ``trimesh.triangles.closest_point``; for tests
    (needs no rtree, unlike ``trimesh.proximity``).

    >>> box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    >>> surface_distance_reference(box, np.array([[0.0, 0.0, 0.5]])).tolist()
    [0.25]
    """
    mesh = _check_mesh(mesh)
    pts = _check_array(points, "points", (None, 3)).astype(np.float64)
    tris = np.asarray(mesh.triangles, dtype=np.float64)
    out = np.empty(len(pts))
    for n, p in enumerate(pts):
        q = np.broadcast_to(p, (len(tris), 3))
        out[n] = np.linalg.norm(trimesh.triangles.closest_point(tris, q) - q, axis=1).min()
    return out
