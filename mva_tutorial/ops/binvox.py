"""Reading and writing binvox files, the format of the binvox voxelizer (a peer's output that
``tests/test_voxels.py`` compares :func:`mva_tutorial.ops.voxels.voxelize` against).

Convention: binvox stores voxels in x-z-y order (data index = x * W * H + z * W + y) with
run-length encoding; the header's ``translate`` and ``scale`` map voxel indices to the mesh's
frame (cell i covers ``translate + scale * [i, i + 1] / dims``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..files import atomic_write

__all__ = ["read_binvox", "write_binvox"]


def read_binvox(path) -> tuple[np.ndarray, np.ndarray, float]:
    """Read a ``.binvox`` file -> ``(occ (D, D, D) bool [x, y, z], translate (3,), scale)``.

    binvox stores run-length pairs (value, count) in x-z-y order (y fastest:
    ``index = x * (w * h) + z * w + y``); they are reordered here to ``[x, y, z]``.
    Cell ``(i, j, k)`` covers ``translate + scale * ([i, i+1], [j, j+1], [k, k+1]) / D`` in
    the model's own frame, so ``voxelize_in_box(mesh, translate, scale, D)`` is comparable.
    Header lines may carry ``#`` comments and stray whitespace.
    """
    raw = Path(path).read_bytes()
    header, dims, translate, scale, pos = None, None, None, None, 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise ValueError(f"{path}: no 'data' line in the binvox header")
        line = raw[pos:end].decode("ascii", errors="replace")
        pos = end + 1
        if header is None:
            if not line.startswith("#binvox"):
                raise ValueError(f"{path}: not a binvox file (first line {line[:20]!r})")
            header = line
            continue
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        key, vals = words[0].lower(), words[1:]
        if key == "data":
            break
        if key == "dim":
            dims = tuple(int(v) for v in vals[:3])
        elif key == "translate":
            translate = np.array([float(v) for v in vals[:3]])
        elif key == "scale":
            scale = float(vals[0])
    if dims is None or len(dims) != 3 or translate is None or translate.shape != (3,):
        raise ValueError(f"{path}: binvox header lacks 'dim' or 'translate'")
    scale = 1.0 if scale is None else scale
    rle = np.frombuffer(raw[pos:], dtype=np.uint8)
    if len(rle) % 2:
        rle = rle[:-1]
    values, counts = rle[0::2], rle[1::2].astype(np.int64)
    flat = np.repeat(values.astype(bool), counts)
    if flat.size != np.prod(dims):
        raise ValueError(f"{path}: data holds {flat.size} voxels, header dims {dims} say otherwise")
    occ = flat.reshape(dims).transpose(0, 2, 1)  # stored [x, z, y] -> [x, y, z]
    return np.ascontiguousarray(occ), translate, scale


def write_binvox(path, occ: np.ndarray, translate, scale: float) -> None:
    """Write ``occ (D, D, D) bool [x, y, z]`` as ``.binvox`` (inverse of ``read_binvox``).

    Written to a temporary file and renamed, so a reader never sees half a file.
    """
    occ = np.asarray(occ).astype(bool)
    t = np.asarray(translate, dtype=np.float64)
    if occ.ndim != 3 or len(set(occ.shape)) != 1:
        raise ValueError(f"occ must be a cubic grid (D, D, D), got shape {occ.shape}")
    if t.shape != (3,):
        raise ValueError(f"translate must have shape (3,), got {t.shape}")
    flat = occ.transpose(0, 2, 1).reshape(-1).astype(np.uint8)
    change = np.flatnonzero(np.diff(flat)) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [flat.size]]))
    out = bytearray()
    for s, n in zip(starts, lengths):
        while n > 0:
            m = min(int(n), 255)
            out += bytes((int(flat[s]), m))
            n -= m
    d = occ.shape[0]
    head = f"#binvox 1\ndim {d} {d} {d}\ntranslate {t[0]} {t[1]} {t[2]}\nscale {scale}\ndata\n"
    blob = head.encode("ascii") + bytes(out)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(blob))
