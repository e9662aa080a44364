"""Symmetry inference where this machine can train it (issue 21, item 10).

f_theta's warm-up alone (L_c + w_s * L_s on 4 views, the shipped ``ours`` network and
optimiser settings) on three categories whose built symmetries differ: chair (mostly
``reflect_y``), table (``rot4_z`` / ``rot2_z``) and lamp (mostly ``rot_cont_z``). After
training it measures, on the validation objects of those categories, where the type
probability goes for each *built* symmetry (the dataset's record, read for analysis only), with
the shipped ``ours`` measured on the same objects beside it.

Two runs, one weight of L_s each (section 3.2 of the paper weights the terms to roughly equalise
them; the shipped recipe uses 1):

    python experiments/symmetry_inference.py --spurious-weight 1
    python experiments/symmetry_inference.py --spurious-weight 3

Each writes into ``data_small/checkpoints/symmetry_inference/`` (``--out``): ``ours_ws<w>.pt``
(a checkpoint of the whole ``ours`` model whose 3D parts are untrained: only f_theta is meant
to be read), ``ours_ws<w>_log.jsonl`` and ``ours_ws<w>_shares.json`` (the validation shares).
Notebook 08 loads the checkpoints.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Subset

from mva_tutorial import load_pretrained
from mva_tutorial.analysis import type_shares
from mva_tutorial.data import MVADataset
from mva_tutorial.methods import build_model, warmup_loss
from mva_tutorial.pretrained import save_checkpoint
from mva_tutorial.run_config import TrainConfig, cosine_schedule

CATEGORIES = ("chair", "table", "lamp")


def subset(ds: MVADataset, categories) -> Subset:
    return Subset(ds, [i for i, e in enumerate(ds.entries) if e["category"] in categories])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spurious-weight", type=float, default=1.0)
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--out", default="data_small/checkpoints/symmetry_inference")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(2)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = f"ours_ws{args.spurious_weight:g}"

    train_set = subset(MVADataset("train", n_views=4, n_novel=0, views="random"), CATEGORIES)
    val_items = list(subset(MVADataset("val", n_views=4, n_novel=0), CATEGORIES))
    model = build_model("ours", "default")
    warm = warmup_loss("ours", model)
    opt = torch.optim.Adam(warm.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, cosine_schedule(args.steps))
    weights = {"coord": 1.0, "spurious": args.spurious_weight}
    gen = torch.Generator().manual_seed(args.seed)
    log = open(out / f"{tag}_log.jsonl", "w")
    log.write(json.dumps({"event": "start", "categories": CATEGORIES, "train_objects":
                          len(train_set), "steps": args.steps, "weights": weights,
                          "batch_size": args.batch_size, "train_views": 4,
                          "cpu": torch.backends.cpu.get_cpu_capability()}) + "\n")
    step, t0, sums = 0, time.time(), {"coord": 0.0, "spurious": 0.0}
    model.train()
    while step < args.steps:
        loader = DataLoader(train_set, batch_size=args.batch_size, shuffle=True, generator=gen,
                            drop_last=True)
        for batch in loader:
            terms = warm(batch)
            loss = sum(weights[k] * v for k, v in terms.items())
            if not math.isfinite(float(loss.detach())):
                raise RuntimeError(f"non-finite loss at step {step}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            for k in sums:
                sums[k] += float(terms[k].detach())
            if step % 100 == 0 or step == args.steps:
                n = 100 if step % 100 == 0 else step % 100
                rec = {"step": step, **{k: v / n for k, v in sums.items()},
                       "sec_per_step": (time.time() - t0) / step}
                log.write(json.dumps(rec) + "\n")
                log.flush()
                print(rec, flush=True)
                sums = {k: 0.0 for k in sums}
            if step == args.steps:
                break
    minutes = (time.time() - t0) / 60
    cfg = TrainConfig(method="ours", steps=1, pretrain_steps=args.steps, batch_size=args.batch_size,
                      train_views=(4, 4), weights={"coord": 1.0, "spurious": args.spurious_weight,
                                                   "vol": 1.0, "view": 1.0})
    save_checkpoint(model, out / f"{tag}.pt", "ours", step, train_config=cfg)
    with torch.no_grad():
        run = type_shares(model.eval(), val_items, by="symmetry")
        shipped = type_shares(load_pretrained("ours"), val_items, by="symmetry")
    shares = {"run": run, "shipped_ours": shipped,
              "split": "val", "categories": CATEGORIES, "minutes": round(minutes, 1)}
    (out / f"{tag}_shares.json").write_text(json.dumps(shares, indent=1) + "\n")
    log.write(json.dumps({"event": "finished", "step": step, "minutes": round(minutes, 1)}) + "\n")
    log.close()
    print(json.dumps(shares, indent=1))


if __name__ == "__main__":
    main()
