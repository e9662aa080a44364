"""Warm-up probe of f_theta with a global layout code (not in the package; docs/accuracy_gap.md).

    python experiments/encoder_probes/context_probe.py 1000 > .../context_1000.log

The shipped UNet2D (16, 32, 64) plus a branch at its coarsest level: two stride-2 conv blocks,
4 x 4 average pooling, a linear layer to one vector per image, added to every pixel's coarsest
features before decoding, so each pixel sees the whole object's layout (e.g. which end has the
fin or the lights). Then the same warm-up as warmup_probe.py and the per-type costs of
type_costs.py on the validation split.

Commit: 48574ae, the last commit that changed this script; ``git checkout 48574ae`` gives the
package code it runs with. It imports private helpers of the package (``train._batches``), so it
is kept with that commit: a later package may rename them.
"""

import json
import sys
import time

import torch
import torch.nn.functional as F
from probe_loop import warm_up
from torch import nn

from mva_tutorial import data
from mva_tutorial.analysis import type_costs
from mva_tutorial.methods import build_model, warmup_loss
from mva_tutorial.models.unet2d import UNet2D
from mva_tutorial.models.unet2d import group_norm_groups as _groups
from mva_tutorial.train import TrainConfig, _batches, validate_warmup


class ContextUNet2D(UNet2D):
    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        c = self.widths[-1]
        self.context = nn.Sequential(
            nn.Conv2d(c, c, 3, stride=2, padding=1, bias=False), nn.GroupNorm(_groups(c), c),
            nn.ReLU(inplace=True),
            nn.Conv2d(c, c, 3, stride=2, padding=1, bias=False), nn.GroupNorm(_groups(c), c),
            nn.ReLU(inplace=True), nn.AdaptiveAvgPool2d(4), nn.Flatten(), nn.Linear(16 * c, c))

    def forward(self, rgb, mask):
        n, _, h, w = rgb.shape
        x = torch.cat([rgb, mask.to(rgb.dtype)], dim=1)
        skips = []
        for i, block in enumerate(self.down):
            if i > 0:
                x = F.max_pool2d(x, 2)
            x = block(x)
            skips.append(x)
        x = x + self.context(x)[:, :, None, None]  # the layout code, at every coarsest pixel
        for lateral, block, skip in zip(self.lateral, self.up, reversed(skips[:-1])):
            x = F.interpolate(lateral(x), size=skip.shape[-2:], mode="bilinear",
                              align_corners=False)
            x = block(x + skip)
        g = self.n_types
        coords = 0.5 * torch.tanh(self.coord_head(x)).view(n, g, 3, h, w)
        return {"feats": self.feat_head(x), "coords": coords,
                "probs": torch.softmax(self.prob_head(x), dim=1)}


steps = int(sys.argv[1])
torch.set_num_threads(2)
torch.manual_seed(0)
train_set = data.MVADataset("train", 5, 0, config="small", views="random")
val_set = data.MVADataset("val", 4, 0, config="small")
model = build_model("ours", "default")
c = model.config
model.encoder = ContextUNet2D(c.feat_channels, len(c.types), c.unet2d_widths)
warm = warmup_loss("ours", model)
print("params f_theta", sum(p.numel() for p in model.encoder.parameters()))
batches = _batches(train_set, TrainConfig(), 1, 0, torch.Generator().manual_seed(0))
t0 = time.time()


def check(step, terms):
    v = validate_warmup(warm, val_set, "cpu", 65)
    train = {k: float(x.detach()) for k, x in terms.items()}
    print(json.dumps({"step": step, "sec_per_step": (time.time() - t0) / step, "train": train,
                      **v}), flush=True)


warm_up(model, warm, batches, steps, check)
for sym, r in type_costs(model, [val_set[i] for i in range(len(val_set))]).items():
    print(sym, r["objects"], " ".join(
        f"{t}:{r['coord'][t]:.3f}+{r['spurious'][t]:.3f} p{r['prob'][t]:.2f}" for t in c.types))
