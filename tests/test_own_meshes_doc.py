"""docs/own_meshes.md: its example runs as written, and its helper turns renders into the
model's input tensors."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mva_tutorial.data import render

REPO = Path(__file__).resolve().parents[1]


def test_the_example_runs_and_prints_its_figures(tmp_path):
    text = (REPO / "docs" / "own_meshes.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    (tmp_path / "example.py").write_text(code)
    proc = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    iou = float(re.search(r"voxel IoU against the mesh: ([0-9.]+)", proc.stdout).group(1))
    l1 = float(re.search(r"L1 x100: ([0-9.]+)", proc.stdout).group(1))
    assert 0.0 < iou <= 1.0 and 0.0 < l1 < 100.0, proc.stdout


def _fake(v=3, res=8):
    return {"rgb": np.random.default_rng(0).random((v, res, res, 3), dtype=np.float32),
            "mask": np.ones((v, res, res), bool), "K": np.eye(3),
            "cam2world": np.tile(np.eye(4), (v, 1, 1))}


def test_as_model_views_is_channels_first_and_batched():
    a, b = _fake(), _fake()
    b["rgb"] = b["rgb"][::-1].copy()
    out = render.as_model_views([a, b], dtype=torch.float64)
    assert out["rgb"].shape == (2, 3, 3, 8, 8) and out["rgb"].dtype == torch.float64
    assert out["mask"].shape == (2, 3, 1, 8, 8) and out["mask"].dtype == torch.bool
    assert out["K"].shape == (2, 3, 3) and out["cam2world"].shape == (2, 3, 4, 4)
    # pixel (row 2, column 5) of view 1 of object 0, channel 1, is the numpy value
    assert out["rgb"][0, 1, 1, 2, 5].item() == pytest.approx(float(a["rgb"][1, 2, 5, 1]))


def test_as_model_views_refuses_what_it_cannot_stack():
    with pytest.raises(ValueError, match="same views and resolution"):
        render.as_model_views([_fake(3), _fake(2)])
    with pytest.raises(ValueError, match="missing"):
        render.as_model_views({"rgb": np.zeros((1, 4, 4, 3))})
    bad = _fake()
    bad["rgb"] = bad["rgb"].transpose(0, 3, 1, 2)  # already channels first
    with pytest.raises(ValueError, match=r"\(V, H, W, 3\)"):
        render.as_model_views(bad)
    with pytest.raises(ValueError, match="at least one"):
        render.as_model_views([])
