"""Probe: does a larger step size train the 3D stage faster? (exploratory; docs/accuracy_gap.md,
"Which half limits the IoU")

    python docs/experiments/refiner_lr.py "dict(steps=2000,lr=3e-3)"

``refiner_capacity.py``'s protocol, on the lifting it saved (``runs/own_lifting.pt``: the
shipped ``ours``' 4-view lifting of the 455 training and 65 validation objects; run that script
first), with the keyword arguments of ``ceiling.fit_refiner`` given on the command line, one
row per argument. ``refiner_capacity.py``'s ``base`` row is ``dict(steps=2000)`` at the default
``lr=1e-3``.
Output: ``refiner_lr.log`` (written by this code, with the lifting read from ``/work/scratch``
instead of ``runs/``; a second row, ``lr=1e-2``, was stopped unfinished).
"""

import ast
import json
import sys
import time

import torch

from mva_tutorial.ceiling import fit_refiner, threshold_ious

torch.set_num_threads(2)
saved = torch.load("runs/own_lifting.pt", weights_only=True)
tr, va = saved["tr"], saved["va"]
for arg in sys.argv[1:]:
    call = ast.parse(arg, mode="eval").body
    kw = {k.arg: ast.literal_eval(k.value) for k in call.keywords}  # dict(steps=..., lr=...)
    t0 = time.time()
    ref, hist = fit_refiner(tr["inputs"], tr["occupancy"], val=(va["inputs"], va["occupancy"]),
                            eval_every=1000, **kw)
    tri = threshold_ious(ref, tr["inputs"][:130], tr["occupancy"][:130])
    print(json.dumps({"tag": arg, "min": (time.time() - t0) / 60, "val": hist[-1],
                      "train130": tri,
                      "hist": [(h["step"], max(h["iou"].values())) for h in hist]}), flush=True)
