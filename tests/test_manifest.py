"""The manifest of a built dataset (mva_tutorial.data.manifest): entries, checksums, the
problems a file can have, paths that stay inside the folder, and loading an object against its
entry. A hand-written folder of two small ``.npz`` files stands in for a built dataset."""

import json

import numpy as np
import pytest
from _data_fixtures import CFG

from mva_tutorial import data
from mva_tutorial.data import manifest as M


def _folder(root, digest=None):
    """A dataset folder with two objects and its manifest; returns (root, entries)."""
    entries = []
    for i, split in enumerate(("train", "test")):
        path = root / split / f"chair_{i:03d}.npz"
        data.save_arrays(path, {"occupancy": np.eye(3, dtype=bool) ^ bool(i)})
        entries.append({"object_id": f"chair_{i:03d}", "category": "chair", "split": split,
                        **M.file_entry(root, path)})
    M.write_manifest(root, {"digest": digest or CFG.digest(), "objects": entries})
    return root, entries


def test_entries_and_round_trip(tmp_path):
    root, entries = _folder(tmp_path)
    assert entries[0]["file"] == "train/chair_000.npz"
    assert entries[0]["size"] == (root / entries[0]["file"]).stat().st_size
    assert entries[0]["sha256"] == M.sha256_file(root / entries[0]["file"])
    assert M.load_manifest(root)["objects"] == entries
    assert M.built_splits(root) == {"train", "test"} and M.built_splits(tmp_path / "no") == set()
    assert set(M.ENTRY_KEYS) <= set(entries[0])
    assert np.array_equal(M.load_object(root, entries[1])["occupancy"], ~np.eye(3, dtype=bool))
    assert M.check_manifest_config(root, CFG)["digest"] == CFG.digest()
    assert not list(root.glob("*.tmp*"))  # atomic writes leave nothing behind


def test_manifest_hash_follows_one_split(tmp_path):
    root, entries = _folder(tmp_path)
    h = M.manifest_hash(root, "train")
    assert len(h) == 64 and h != M.manifest_hash(root, "test")
    data.save_arrays(root / "test" / "chair_001.npz", {"occupancy": np.zeros(3, dtype=bool)})
    entries[1] = {**entries[1], **M.file_entry(root, root / "test" / "chair_001.npz")}
    M.write_manifest(root, {"digest": CFG.digest(), "objects": entries})
    assert M.manifest_hash(root, "train") == h  # another split's files do not change it


def test_file_problems_are_named(tmp_path):
    root, entries = _folder(tmp_path)
    e = entries[0]
    path = root / e["file"]
    assert M.file_problem(root, e) is None
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    assert M.file_problem(root, e) == "checksum mismatch"
    assert M.file_problem(root, e, checksum=False) is None  # same size
    with pytest.raises(ValueError, match=f"{path.name} is corrupt"):
        M.load_object(root, e)
    path.write_bytes(bytes(raw[:100]))
    assert "100 bytes, the manifest records" in M.file_problem(root, e)
    path.unlink()
    assert M.file_problem(root, e) == "file missing"
    with pytest.raises(FileNotFoundError, match="missing"):
        M.load_object(root, e)


def test_a_missing_manifest_and_another_config(tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.json missing"):
        M.load_manifest(tmp_path)
    root, _ = _folder(tmp_path, digest="other")
    with pytest.raises(ValueError, match="another config"):
        M.check_manifest_config(root, CFG)


def test_a_corrupt_manifest_file(tmp_path):
    (tmp_path / "manifest.json").write_bytes(b"{not json")
    with pytest.raises(ValueError, match="corrupt"):
        M.load_manifest(tmp_path)


def test_manifest_paths_stay_inside_the_dataset(tmp_path):
    root, _ = _folder(tmp_path / "inner")
    outside = tmp_path / "outside.npz"
    outside.write_bytes((root / "train" / "chair_000.npz").read_bytes())
    for bad in ("../outside.npz", str(outside), ""):
        m = json.loads((root / "manifest.json").read_text())
        m["objects"][0]["file"] = bad
        (root / "manifest.json").write_text(json.dumps(m))
        with pytest.raises(ValueError, match="outside the dataset folder|no relative 'file'"):
            M.load_manifest(root)
        with pytest.raises(ValueError):
            M.load_object(root, m["objects"][0])


@pytest.mark.parametrize("manifest, match", [
    ([], "expected a JSON object, got list"),
    ({"digest": "x"}, "lacks"),
    ({"digest": "x", "objects": [{"object_id": "a"}]}, r"entry 0 lacks \['category'"),
    ({"digest": "x", "objects": [{"object_id": "a", "category": "chair", "split": "dev",
                                  "file": "a.npz", "sha256": "0"}]}, "split 'dev'"),
])
def test_a_malformed_manifest_is_a_clear_error(tmp_path, monkeypatch, manifest, match):
    from mva_tutorial.__main__ import status

    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=match):
        data.load_manifest(tmp_path)
    with pytest.raises(ValueError, match="malformed"):
        data.build_dataset(CFG, tmp_path)
    monkeypatch.setenv("MVA_TUTORIAL_CACHE", str(tmp_path / "cache"))
    tiny = data.dataset_root("tiny")
    tiny.mkdir(parents=True)
    (tiny / "manifest.json").write_text(json.dumps(manifest))
    assert status()["datasets"]["tiny"].startswith("error: ")




def test_a_file_linked_outside_is_named_and_blocks_only_its_split(tmp_path):
    """A dataset file that is a symbolic link to a place outside the folder: the manifest loads
    (it is not damaged), the linked object is refused by name as a link, the other split's
    objects still load."""
    root, entries = _folder(tmp_path / "inner")
    outside = tmp_path / "outside.npz"
    train = root / entries[0]["file"]
    outside.write_bytes(train.read_bytes())
    train.unlink()
    train.symlink_to(outside)
    assert M.load_manifest(root)["objects"] == entries
    with pytest.raises(ValueError, match=r"is a symbolic link to .*outside\.npz, outside the "
                                         r"dataset folder"):
        M.load_object(root, entries[0])
    assert M.load_object(root, entries[1])["occupancy"].shape == (3, 3)


def test_a_dataset_root_that_is_a_file_is_named(tmp_path):
    (tmp_path / "root").write_text("not a folder")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        data.build("tiny", tmp_path / "root")
