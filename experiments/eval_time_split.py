"""Where one evaluation batch's time goes: the shipped ``ours`` on 2 batches of 4 test objects
(4 input views, 5 novel views each), one thread, inference mode, the frustum corners reused,
as in one of ``reproduce``'s worker processes.

Prints the seconds a batch of the model's forward (lift, splat, 3D UNet, occupancy) and of the
renderer, split into the occlusion network (``score_net``), the image decoder and the rest
(frustum gathers and compositing). A measurement for the main-job target, not used by the
package.

    python experiments/eval_time_split.py
"""

from __future__ import annotations

import time

import torch

from mva_tutorial.data import MVADataset
from mva_tutorial.evaluate import load_models
from mva_tutorial.fast import reuse_frustum
from mva_tutorial.metrics import batches


def timed(module: torch.nn.Module, name: str, acc: dict) -> None:
    """Wrap ``module.forward`` so each call adds its seconds to ``acc[name]``."""
    forward = module.forward

    def run(*args, **kwargs):
        t = time.perf_counter()
        out = forward(*args, **kwargs)
        acc[name] = acc.get(name, 0.0) + time.perf_counter() - t
        return out

    module.forward = run


def main() -> None:
    torch.set_num_threads(1)
    model = load_models(["ours"], verbose=False)[0]["ours"].eval()
    prep = list(batches(MVADataset("test", n_views=5, n_novel=5, config="small"), 4, "cpu",
                        limit=8))
    acc: dict[str, float] = {}
    r = model.renderer
    timed(r.score_net, "occlusion network", acc)
    timed(r.decoder, "image decoder", acc)
    timed(r, "renderer", acc)
    with reuse_frustum(), torch.inference_mode():
        for _ in range(2):  # the first pass fills the corner cache
            acc.clear()
            t = time.perf_counter()
            outs = [model(b["rgb"][:, :4], b["mask"][:, :4]) for b in prep]
            acc["forward"] = time.perf_counter() - t
            for o, b in zip(outs, prep):
                model.render(o["volume"], b["K"], b["novel_cam2world"])
    acc["renderer rest (gathers, compositing)"] = (acc["renderer"] - acc["occlusion network"]
                                                   - acc["image decoder"])
    print(f"cpu {torch.backends.cpu.get_cpu_capability()}, 1 thread, torch {torch.__version__}")
    for name, s in acc.items():
        print(f"{name}: {s / len(prep):.3f} s a batch")


if __name__ == "__main__":
    main()
