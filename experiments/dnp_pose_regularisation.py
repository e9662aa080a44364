"""DnP's pose network over-fits in its warm-up (issue 21, item 4): does regularising it help?

The shipped DnP warm-up (``python -m mva_tutorial.train --method dnp --config reduced``) ends with
a training pose loss of about 0.13 and a validation pose L1 of 0.466 (``val_pose`` in
``data_small/checkpoints/dnp_log.jsonl``; 0.444 at its best, step 2,000). This script runs the
same warm-up (depth and pose networks alone, 5,000 steps, batch 4, 4 random input views, Adam
1e-3 with the cosine decay) with two regularisers a pose regressor without ImageNet
pre-training usually needs:

- ``--weight-decay W``: AdamW's decoupled weight decay on both networks;
- ``--colour-jitter J``: each input view's object pixels scaled per channel by a factor drawn
  from [1 - J, 1 + J] (the white background stays white), so the colours of one training
  object stop identifying its pose.

and logs ``val_depth`` and ``val_pose`` on the first 65 validation objects every 1,000 steps,
as ``train`` does (:func:`mva_tutorial.validation.validate_warmup`). Decisions on validation
only. The logged runs (5,000 steps each, as the shipped warm-up), without and with both:

    python experiments/dnp_pose_regularisation.py \\
        --out experiments/dnp_pose_plain_log.jsonl
    python experiments/dnp_pose_regularisation.py --weight-decay 0.05 \\
        --colour-jitter 0.3 --out experiments/dnp_pose_wd0.05_cj0.3_log.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch
from torch.utils.data import DataLoader

from mva_tutorial.data import MVADataset
from mva_tutorial.methods import build_model, warmup_loss
from mva_tutorial.run_config import cosine_schedule
from mva_tutorial.validation import validate_warmup


def jitter_colours(rgb: torch.Tensor, mask: torch.Tensor, amount: float,
                   gen: torch.Generator) -> torch.Tensor:
    """``rgb (B, K, 3, H, W)`` with each view's object pixels scaled per channel by a factor
    in ``[1 - amount, 1 + amount]``, clamped to [0, 1]; background pixels unchanged."""
    b, k = rgb.shape[:2]
    gain = 1 + amount * (2 * torch.rand(b, k, 3, 1, 1, generator=gen) - 1)
    m = mask.to(rgb.dtype)  # (B, K, 1, H, W)
    return (rgb * (1 - m) + (rgb * gain).clamp(0, 1) * m)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weight-decay", type=float, default=0.0)
    p.add_argument("--colour-jitter", type=float, default=0.0)
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--val-every", type=int, default=1000)
    p.add_argument("--out", required=True, help="the log (.jsonl)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(2)
    train_set = MVADataset("train", n_views=4, n_novel=0, views="random")
    val_set = MVADataset("val", n_views=4, n_novel=0)
    model = build_model("dnp", "default")
    warm = warmup_loss("dnp", model)
    opt = torch.optim.AdamW(warm.parameters(), lr=1e-3, weight_decay=args.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, cosine_schedule(args.steps))
    gen = torch.Generator().manual_seed(args.seed)
    log = open(args.out, "w")
    log.write(json.dumps({"event": "start", "steps": args.steps, "weight_decay":
                          args.weight_decay, "colour_jitter": args.colour_jitter,
                          "cpu": torch.backends.cpu.get_cpu_capability()}) + "\n")
    step, t0, sums = 0, time.time(), {"depth": 0.0, "pose": 0.0}
    warm.train()
    while step < args.steps:
        for batch in DataLoader(train_set, batch_size=4, shuffle=True, generator=gen,
                                drop_last=True):
            if args.colour_jitter > 0:
                batch["rgb"] = jitter_colours(batch["rgb"], batch["mask"], args.colour_jitter,
                                              gen)
            terms = warm(batch)
            loss = terms["depth"] + terms["pose"]
            if not math.isfinite(float(loss.detach())):
                raise RuntimeError(f"non-finite loss at step {step}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            for k in sums:
                sums[k] += float(terms[k].detach())
            if step % 100 == 0:
                rec = {"step": step, **{k: v / 100 for k, v in sums.items()},
                       "sec_per_step": (time.time() - t0) / step}
                sums = {k: 0.0 for k in sums}
                if step % args.val_every == 0 or step == args.steps:
                    rec.update(validate_warmup(warm, val_set, "cpu", 65))
                log.write(json.dumps(rec) + "\n")
                log.flush()
                print(rec, flush=True)
            if step == args.steps:
                break
    log.write(json.dumps({"event": "finished", "minutes": (time.time() - t0) / 60}) + "\n")
    log.close()


if __name__ == "__main__":
    main()
