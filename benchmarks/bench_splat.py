"""Throughput of :func:`mva_tutorial.ops.splat.splat_points` against its grid_sample-adjoint
reference.

Both run in the same process on the same random points (about 1/4 of them partly or wholly
outside the grid), interleaved, so the ratio is fair even on a busy machine; the median of the
repeats is reported. Default: N = 200,000 points, C = 16, R = 32, float32, 2 threads, B = 1.

The reference is autograd through ``grid_sample`` (a forward pass, then its backward); for
scale, the bare backward kernel ``aten.grid_sampler_3d_backward`` is timed too ("kernel").

    python benchmarks/bench_splat.py            # B = 1
    python benchmarks/bench_splat.py --batch 4  # also B = 4
    python benchmarks/bench_splat.py --n 20000 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from mva_tutorial.ops.grid import to_grid_sample_coords
from mva_tutorial.ops.splat import splat_points, splat_points_reference


def adjoint_kernel(points, feats, weights, resolution):
    """Only the grid_sample backward kernel (no forward pass, no checks): ``(B, C+1, R, R, R)``."""
    b, _, c = feats.shape
    vals = torch.cat([feats * weights[..., None], weights[..., None]], -1)  # (B, N, C+1)
    vol = feats.new_zeros(b, c + 1, resolution, resolution, resolution)
    grid = to_grid_sample_coords(points)[:, :, None, None, :]  # (B, N, 1, 1, 3)
    grad, _ = torch.ops.aten.grid_sampler_3d_backward(
        vals.transpose(1, 2)[..., None, None], vol, grid, 0, 0, False, [True, False])
    return grad


def bench(n: int = 200_000, channels: int = 16, resolution: int = 32, batch: int = 1,
          repeats: int = 7, seed: int = 0) -> dict:
    """Time both ops; return points/s of each, the ratio fast/reference and the max deviation."""
    gen = torch.Generator().manual_seed(seed)
    points = torch.rand(batch, n, 3, generator=gen) * 1.2 - 0.6
    feats = torch.randn(batch, n, channels, generator=gen)
    weights = torch.rand(batch, n, generator=gen)
    fns = {"splat_points": splat_points, "reference": splat_points_reference,
           "kernel": adjoint_kernel}
    outs = {name: fn(points, feats, weights, resolution) for name, fn in fns.items()}  # warm-up
    dev = max(float((a - b).abs().max()) for a, b in zip(outs["splat_points"], outs["reference"]))
    v, w = outs["splat_points"]
    dev = max(dev, float((torch.cat([v, w], 1) - outs["kernel"]).abs().max()))
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn(points, feats, weights, resolution)
            times[name].append(time.perf_counter() - t0)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    total = batch * n
    return {"points_per_s": {k: total / v for k, v in med.items()},
            "ms": {k: 1e3 * v for k, v in med.items()},
            "ratio": med["reference"] / med["splat_points"],
            "ratio_kernel": med["kernel"] / med["splat_points"], "max_abs_diff": dev}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000, help="points per batch element")
    ap.add_argument("--channels", type=int, default=16)
    ap.add_argument("--resolution", type=int, default=32)
    ap.add_argument("--batch", type=int, default=None, help="also run this batch size")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    batches = [1] if args.batch in (None, 1) else [1, args.batch]
    print(f"splat_points vs grid_sample adjoint: N={args.n:,} C={args.channels} "
          f"R={args.resolution} float32, {args.threads} threads, median of {args.repeats}")
    for b in batches:
        r = bench(args.n, args.channels, args.resolution, b, args.repeats)
        pps, ms = r["points_per_s"], r["ms"]
        print(f"B={b}: splat_points {pps['splat_points'] / 1e6:6.2f} M points/s "
              f"({ms['splat_points']:.1f} ms) | reference {pps['reference'] / 1e6:6.2f} M points/s "
              f"({ms['reference']:.1f} ms) | ratio {r['ratio']:.2f}x | "
              f"max |diff| {r['max_abs_diff']:.1e}")
        print(f"     bare backward kernel {pps['kernel'] / 1e6:6.2f} M points/s "
              f"({ms['kernel']:.1f} ms) | splat_points / kernel {r['ratio_kernel']:.2f}x")


if __name__ == "__main__":
    main()
