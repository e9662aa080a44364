"""The torch Dataset over a built dataset folder (mva_tutorial.data.dataset.MVADataset): the
shapes and dtypes of an item, the length of each split, the views drawn, and the errors on bad
arguments and on a damaged dataset folder."""

import json

import numpy as np
import pytest
import torch
from _data_fixtures import CFG, build_small, copy_dataset

from mva_tutorial import data
from mva_tutorial.data import MVADataset


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return build_small(tmp_path_factory)


def test_is_the_data_package_dataset():
    from mva_tutorial.data.dataset import MVADataset as direct

    assert direct is MVADataset


@pytest.mark.parametrize("split", data.SPLITS)
def test_length_is_the_splits_objects(built, split):
    ds = MVADataset(split, n_views=1, n_novel=0, config=CFG, root=built, build=False)
    want = len(CFG.categories) * data.split_counts(CFG.objects_per_category)[split]
    assert len(ds) == want == 3
    assert [e["split"] for e in ds.entries] == [split] * want


def test_item_dtypes_and_value_ranges(built):
    item = MVADataset("val", n_views=2, n_novel=3, config=CFG, root=built, build=False)[0]
    floats = ("rgb", "K", "cam2world", "nocs", "depth", "distance_field", "novel_rgb",
              "novel_depth", "novel_cam2world")
    assert all(item[k].dtype == torch.float32 for k in floats), {k: item[k].dtype for k in floats}
    assert item["mask"].dtype == item["novel_mask"].dtype == item["occupancy"].dtype == torch.bool
    assert item["view_ids"].dtype == torch.int64
    assert item["novel_rgb"].shape == (3, 3, 32, 32) and item["novel_mask"].shape == (3, 1, 32, 32)
    assert item["novel_depth"].shape == (3, 1, 32, 32) and item["depth"].shape == (2, 1, 32, 32)
    assert 0 <= float(item["nocs"].min()) and float(item["nocs"].max()) <= 1
    assert isinstance(item["category"], str) and item["category"] in CFG.categories
    assert isinstance(item["object_id"], str) and isinstance(item["symmetry"], str)
    # the novel views are views 5.. of the stored arrays, the inputs views 0..
    raw = data.load_object(built, [e for e in data.load_manifest(built)["objects"]
                                   if e["split"] == "val"][0])
    assert torch.equal(item["novel_cam2world"], torch.from_numpy(raw["cam2world"][5:8]))
    assert torch.equal(item["cam2world"], torch.from_numpy(raw["cam2world"][:2]))


def test_no_novel_views(built):
    item = MVADataset("test", n_views=5, n_novel=0, config=CFG, root=built, build=False)[0]
    assert item["novel_rgb"].shape == (0, 3, 32, 32) and item["rgb"].shape == (5, 3, 32, 32)
    assert item["view_ids"].tolist() == [0, 1, 2, 3, 4]


def test_random_views_are_a_fresh_subset_of_the_inputs_each_time(built):
    ds = MVADataset("train", n_views=3, config=CFG, root=built, build=False, views="random")
    torch.manual_seed(0)
    draws = {tuple(ds[0]["view_ids"].tolist()) for _ in range(20)}
    assert len(draws) > 1
    assert all(len(set(d)) == 3 and set(d) <= set(data.INPUT_VIEWS) for d in draws)
    item = ds[0]
    raw = data.load_object(built, ds.entries[0])
    ids = item["view_ids"].tolist()
    assert torch.equal(item["cam2world"], torch.from_numpy(raw["cam2world"][ids]))


def test_dataset_items(built):
    ds = MVADataset("train", n_views=3, n_novel=5, config=CFG, root=built, build=False)
    assert len(ds) == 3
    item = ds[0]
    assert item["rgb"].shape == (3, 3, 32, 32) and item["rgb"].dtype == torch.float32
    assert 0 <= float(item["rgb"].min()) and float(item["rgb"].max()) <= 1
    assert item["mask"].shape == (3, 1, 32, 32) and item["mask"].dtype == torch.bool
    assert item["nocs"].shape == (3, 3, 32, 32)
    assert item["cam2world"].shape == (3, 4, 4) and item["K"].shape == (3, 3)
    assert item["novel_rgb"].shape == (5, 3, 32, 32)
    assert item["novel_cam2world"].shape == (5, 4, 4)
    assert item["distance_field"].shape == (1, 16, 16, 16)
    assert item["occupancy"].shape == (16, 16, 16)
    assert item["view_ids"].tolist() == [0, 1, 2]
    # NOCS is zero on the background and inside [0, 1] on the object
    bg = ~item["mask"].expand(-1, 3, -1, -1)
    assert float(item["nocs"][bg].abs().max()) == 0.0
    batch = torch.utils.data.default_collate([ds[0], ds[1]])
    assert batch["rgb"].shape == (2, 3, 3, 32, 32) and len(batch["category"]) == 2
    rnd = MVADataset("train", n_views=2, config=CFG, root=built, build=False, views="random")
    ids = rnd[0]["view_ids"].tolist()
    assert len(set(ids)) == 2 and set(ids) <= {0, 1, 2, 3, 4}
    fixed = MVADataset("test", n_views=2, config=CFG, root=built, build=False, views=(4, 1))
    assert fixed[0]["view_ids"].tolist() == [4, 1]


def test_nocs_matches_occupancy(built):
    """NOCS pixels lifted into the grid land in (or next to) occupied cells."""
    ds = MVADataset("test", n_views=5, n_novel=0, config=CFG, root=built, build=False)
    item = ds[0]
    pts = (item["nocs"].permute(0, 2, 3, 1)[item["mask"][:, 0]] - 0.5).numpy()  # (P, 3)
    r = 16
    idx = np.clip(np.floor((pts + 0.5) * r).astype(int), 0, r - 1)
    occ = item["occupancy"].numpy()
    hit = occ[idx[:, 0], idx[:, 1], idx[:, 2]]
    assert hit.mean() > 0.97


def test_distance_field_is_zero_on_the_surface_in_the_grid_axis_order(built):
    """The stored distance field (the one L_s reads) is near 0 at the object's own surface
    points, read through grid.sample_distance_field; with its x and z axes swapped it is not,
    so the test would catch an axis-order mistake in writing or reading it."""
    from mva_tutorial.ops.grid import sample_distance_field

    ds = MVADataset("test", n_views=5, n_novel=0, config=CFG, root=built, build=False)
    for i in range(len(ds)):
        item = ds[i]
        pts = item["nocs"].permute(0, 2, 3, 1)[item["mask"][:, 0]] - 0.5  # (P, 3) centred
        field = item["distance_field"][None]  # (1, 1, S, S, S)
        cell = 1.0 / field.shape[-1]
        d = sample_distance_field(field, pts[None])[0]
        swapped = sample_distance_field(field.transpose(2, 4), pts[None])[0]
        assert float(d.median()) < 0.5 * cell, (i, float(d.median()))
        assert float(swapped.median()) > float(d.median()) + 0.25 * cell, i


def test_bad_arguments(built):
    with pytest.raises(ValueError, match="split"):
        MVADataset("training", config=CFG, root=built, build=False)
    with pytest.raises(ValueError, match="n_views"):
        MVADataset("train", n_views=0, config=CFG, root=built, build=False)
    with pytest.raises(TypeError, match="n_views must be an int"):
        MVADataset("train", n_views=2.5, config=CFG, root=built)
    with pytest.raises(ValueError, match="distinct indices"):
        MVADataset("train", n_views=3, views=[0, 0, 0], config=CFG, root=built)
    with pytest.raises(ValueError, match="views must be"):
        MVADataset("train", n_views=3, views=3, config=CFG, root=built)
    with pytest.raises(ValueError, match="n_novel"):
        MVADataset("train", n_novel=6, config=CFG, root=built, build=False)
    with pytest.raises(TypeError, match="n_novel must be an int"):
        MVADataset("train", n_novel=True, config=CFG, root=built, build=False)


def test_a_corrupt_or_missing_object_file_is_named_when_the_dataset_opens(built, tmp_path):
    copy = copy_dataset(built, tmp_path)
    entry = next(e for e in data.load_manifest(copy)["objects"] if e["split"] == "val")
    path = copy / entry["file"]
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=f"{path.name} is corrupt"):
        MVADataset("val", config=CFG, root=copy, build=False)
    path.unlink()
    with pytest.raises(FileNotFoundError, match=entry["file"].split("/")[-1]):
        MVADataset("val", config=CFG, root=copy, build=False)
    MVADataset("train", config=CFG, root=copy, build=False)  # another split still opens


def test_a_dataset_of_another_config_is_refused(built, tmp_path):
    copy = copy_dataset(built, tmp_path)
    m = json.loads((copy / "manifest.json").read_text())
    m["digest"] = "other"
    (copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="another config"):
        MVADataset("train", config=CFG, root=copy, build=False)


def test_a_folder_without_a_manifest_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.json missing"):
        MVADataset("train", config=CFG, root=tmp_path, build=False)
    (tmp_path / "manifest.json").write_text(json.dumps({"objects": []}))
    with pytest.raises(ValueError, match="malformed"):
        MVADataset("train", config=CFG, root=tmp_path, build=False)


def test_items_collate_and_nocs_is_zero_off_the_object(built):
    ds = MVADataset("train", n_views=2, config=CFG, root=built, build=False)
    item = ds[1]
    assert float(item["nocs"][~item["mask"].expand(-1, 3, -1, -1)].abs().max()) == 0.0
    assert np.isfinite(item["depth"][item["mask"]].numpy()).all()
