"""ShapeNet as a dataset (mva_tutorial.data.shapenet): finding models, the frame they come
back in, and a malformed model named and skipped. Small ShapeNet-layout trees are written from
procedural meshes."""

import numpy as np
import pytest

from mva_tutorial import data
from mva_tutorial.data import DatasetConfig, ShapeNetDataset
from mva_tutorial.data.shapenet import SHAPENET_TO_CANONICAL, build_shapenet, find_shapenet_models
from mva_tutorial.data.shapes import make_shape


def test_shapenet_tree(tmp_path):
    """A small ShapeNet-layout tree written from procedural meshes, rotated into ShapeNet's
    frame (y up, front -z), comes back in the canonical frame."""
    inv = np.eye(4)
    inv[:3, :3] = SHAPENET_TO_CANONICAL.T
    for synset, cat in [("03001627", "chair"), ("04379243", "table")]:
        for i in range(3):
            mesh, _ = make_shape(cat, i)
            m = mesh.copy()
            m.apply_transform(inv)
            folder = tmp_path / "sn" / synset / f"model{i}" / "models"
            folder.mkdir(parents=True)
            m.export(folder / "model_normalized.obj")
    assert len(find_shapenet_models(tmp_path / "sn")) == 6
    assert len(find_shapenet_models(tmp_path / "sn", synsets=["03001627"])) == 3
    cfg = DatasetConfig("sn", objects_per_category=3, image_size=32, grid=16)
    ds = ShapeNetDataset(tmp_path / "sn", split="train", n_views=2, config=cfg,
                         cache=tmp_path / "cache", workers=1)
    assert len(ds) == 2
    item = ds[0]
    assert item["category"] in ("chair", "table") and item["symmetry"] == "unknown"
    # the occupancy equals the procedural one: the frame came back
    ref = __import__("mva_tutorial.ops.voxels", fromlist=["voxelize"]).voxelize(
        make_shape(item["category"], 0)[0], 16)
    occ = item["occupancy"].numpy()
    iou = (occ & ref).sum() / (occ | ref).sum()
    assert iou > 0.9, iou
    with pytest.raises(FileNotFoundError):
        find_shapenet_models(tmp_path / "nothing")


def _shapenet_tree(root, bad: dict[str, str]):
    inv = np.eye(4)
    inv[:3, :3] = SHAPENET_TO_CANONICAL.T
    for i in range(3):
        m = make_shape("chair", i)[0].copy()
        m.apply_transform(inv)
        folder = root / "03001627" / f"model{i}" / "models"
        folder.mkdir(parents=True)
        m.export(folder / "model_normalized.obj")
    for name, text in bad.items():
        folder = root / "03001627" / name / "models"
        folder.mkdir(parents=True)
        (folder / "model_normalized.obj").write_text(text)


def test_a_malformed_shapenet_model_is_named_and_skipped(tmp_path):
    bad = {"zbroken": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "zempty": "# nothing\n"}
    _shapenet_tree(tmp_path / "sn", bad)
    cfg = DatasetConfig("sn", objects_per_category=3, image_size=32, grid=16)
    with pytest.raises(ValueError, match=r"zbroken/models/model_normalized\.obj"):
        build_shapenet(tmp_path / "sn", config=cfg, out=tmp_path / "raised", workers=1,
                       on_error="raise")
    assert not (tmp_path / "raised").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["sn"]  # no partial folder either
    with pytest.warns(UserWarning, match=r"skipped 2 of 5 ShapeNet models.*zbroken.*IndexError"):
        out = build_shapenet(tmp_path / "sn", config=cfg, out=tmp_path / "skipped", workers=1)
    m = data.load_manifest(out)
    assert len(m["objects"]) == 3 and len(m["skipped"]) == 2
    with pytest.raises(TypeError, match="bare string"):
        find_shapenet_models(tmp_path / "sn", synsets="03001627")
