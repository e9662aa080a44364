"""Forward time of the whole-ray occlusion network (``DepthScoreNet(occlusion="ray")``) on
contiguous frustum features against the same features in ``torch.channels_last_3d``.

One evaluation batch's renders: N = 20 frusta of C = 16 channels, 32 depth samples, 32 x 32
rays, score width 8, inference mode, the threads torch has; the whole network, then each of
its three parts on its own. The renderer already hands the occlusion network its frustum
features in ``channels_last_3d`` (``sample_frustum`` and ``fast.gather_frustum`` both return that
layout), so this measures what that layout is worth, not a speed-up still to take.

    python experiments/occlusion_channels_last.py [REPEATS]  # default 5
"""

from __future__ import annotations

import sys
import time

import torch

from mva_tutorial.models.renderer import DepthScoreNet


def seconds(fn, repeats: int) -> float:
    """Median seconds of ``fn()`` over ``repeats`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return sorted(times)[len(times) // 2]


def main(repeats: int = 5) -> None:
    torch.manual_seed(0)
    n, c, d, h = 20, 16, 32, 32
    net = DepthScoreNet(c, 8, occlusion="ray", depth_samples=d).eval()
    feats = torch.randn(n, c, d, h, h)
    depth = torch.linspace(0, 1, d).view(1, 1, d, 1, 1).expand(1, 1, d, h, h).contiguous()
    cl = torch.channels_last_3d
    print(f"cpu {torch.backends.cpu.get_cpu_capability()}, {torch.get_num_threads()} threads, "
          f"torch {torch.__version__}")
    with torch.inference_mode():
        ref = net(feats, depth)
        plain = seconds(lambda: net(feats, depth), repeats)
        fast = seconds(lambda: net(feats.contiguous(memory_format=cl),
                                   depth.contiguous(memory_format=cl)), repeats)
        diff = (net(feats.contiguous(memory_format=cl), depth.contiguous(memory_format=cl))
                - ref).abs().max().item()
        h8 = torch.relu(net.first_layer(feats, depth))
        layers = {"first (1x1x1)": lambda x: net.first_layer(x, depth.contiguous(
                      memory_format=torch.contiguous_format if x.is_contiguous() else cl)),
                  "five dilated (3, 1, 1)": lambda x: [conv(x) for conv in net.context],
                  "last (3x3x3 to 1)": lambda x: net.rest(x)}
        inputs = {"first (1x1x1)": feats}
        per_layer = {}
        for name, layer in layers.items():
            x = inputs.get(name, h8)
            xl = x.contiguous(memory_format=cl)
            per_layer[name] = (seconds(lambda f=layer, x=x: f(x), repeats),
                               seconds(lambda f=layer, x=xl: f(x), repeats))
    print(f"occlusion network forward: contiguous {plain:.3f} s, channels_last_3d {fast:.3f} s "
          f"({plain / fast:.2f}x; the conversion included), max |difference| {diff:.1e}")
    for name, (a, b) in per_layer.items():
        print(f"  {name}: contiguous {a:.3f} s, channels_last_3d {b:.3f} s ({a / b:.2f}x)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
