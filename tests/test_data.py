"""The data package: building, verifying and repairing a dataset, its configs and its command
line (mva_tutorial.data); the torch Dataset is tests/test_dataset.py, the manifest
tests/test_manifest.py, ShapeNet tests/test_shapenet.py."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from _data_fixtures import CFG, build_small, copy_dataset

from mva_tutorial import data
from mva_tutorial.data import DatasetConfig, MVADataset, procedural
from mva_tutorial.data.cli import main


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return build_small(tmp_path_factory)


def test_split_counts():
    assert data.split_counts(50) == {"train": 35, "val": 5, "test": 10}
    assert data.split_counts(3) == {"train": 1, "val": 1, "test": 1}
    with pytest.raises(ValueError):
        data.split_counts(2)


def test_manifest_and_files(built):
    manifest = data.load_manifest(built)
    assert manifest["digest"] == CFG.digest()
    assert len(manifest["objects"]) == 9
    assert {o["split"] for o in manifest["objects"]} == {"train", "val", "test"}
    for o in manifest["objects"]:
        arrays = data.load_object(built, o)
        assert arrays["rgb"].shape == (10, 32, 32, 3) and arrays["rgb"].dtype == np.uint8
        assert arrays["occupancy"].shape == (16, 16, 16) and arrays["occupancy"].any()
        assert str(arrays["symmetry"]) == o["symmetry"]
        assert arrays["mask"].any(axis=(1, 2)).all(), "every view must see the object"


def test_deterministic(built, tmp_path):
    again = data.build_dataset(CFG, tmp_path / "again", workers=1)
    a, b = data.load_manifest(built), data.load_manifest(again)
    assert [o["sha256"] for o in a["objects"]] == [o["sha256"] for o in b["objects"]]


def test_unknown_config_and_a_dataset_of_another_config(built, tmp_path):
    with pytest.raises(ValueError, match="unknown dataset config"):
        data.get_config("huge")
    copy = copy_dataset(built, tmp_path)
    m = json.loads((copy / "manifest.json").read_text())
    m["digest"] = "other"
    (copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="another config"):
        data.ensure_dataset(CFG, copy)
    with pytest.raises(ValueError, match="another config"):  # not relabelled by a build either
        data.build_dataset(CFG, copy)


def test_no_half_written_files_on_failure(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("renderer died")

    monkeypatch.setattr(procedural, "render_object", boom)
    with pytest.raises(RuntimeError):
        data.build_dataset(CFG, tmp_path / "broken", workers=1)
    assert not (tmp_path / "broken" / "manifest.json").exists()
    assert not list((tmp_path / "broken").rglob("*.tmp*"))


def test_normalize_mesh_reexported():
    box = trimesh.creation.box((2.0, 1.0, 1.0))
    box.apply_translation((3, 0, 0))
    m = data.normalize_mesh(box)
    assert np.allclose(m.bounds.mean(0), 0) and np.isclose(np.linalg.norm(m.extents), 1)
    assert Path(data.__file__).parent.name == "data"  # a package


def test_build_some_splits_then_the_rest(built, tmp_path):
    out = data.build_dataset(CFG, tmp_path / "part", workers=1, splits=("test",))
    assert data.built_splits(out) == {"test"}
    ref = {o["object_id"]: o["sha256"] for o in data.load_manifest(built)["objects"]}
    first = data.load_manifest(out)["objects"]
    assert all(ref[o["object_id"]] == o["sha256"] for o in first)  # same arrays as a full build
    data.ensure_dataset(CFG, out, workers=1, splits=("val", "test"))
    assert data.built_splits(out) == {"val", "test"}
    assert data.manifest_hash(out, "test") == data.manifest_hash(built, "test")
    with pytest.raises(ValueError, match="unknown splits"):
        data.build_dataset(CFG, out, splits=("dev",))


def test_manifest_lists_categories_in_the_papers_order(built):
    objects = data.load_manifest(built)["objects"]
    for split in data.SPLITS:
        cats = [o["category"] for o in objects if o["split"] == split]
        assert cats == sorted(cats, key=CFG.categories.index)


def test_dataset_config_is_checked_when_made():
    with pytest.raises(ValueError, match="n_views must be 10"):
        DatasetConfig("x", 3, n_views=3)
    with pytest.raises(ValueError, match="image_size must be >= 1"):
        DatasetConfig("x", 3, image_size=0)
    with pytest.raises(TypeError, match="grid must be an int"):
        DatasetConfig("x", 3, grid=16.0)
    with pytest.raises(ValueError, match="unknown \\['spaceship'\\]"):
        DatasetConfig("x", 3, categories=("spaceship",))


def test_build_verifies_and_repairs_exactly_the_damaged_objects(built, tmp_path, monkeypatch,
                                                               capsys):
    """A truncated, a deleted, an altered (same size) file and a lost manifest entry are each
    found, named and rebuilt; the repaired dataset equals the original bit for bit."""
    copy = copy_dataset(built, tmp_path)
    ref = {o["object_id"]: o["sha256"] for o in data.load_manifest(built)["objects"]}
    m = data.load_manifest(copy)
    o = m["objects"]
    (copy / o[0]["file"]).write_bytes((copy / o[0]["file"]).read_bytes()[:1000])  # truncated
    (copy / o[1]["file"]).unlink()  # deleted
    raw = bytearray((copy / o[2]["file"]).read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (copy / o[2]["file"]).write_bytes(bytes(raw))  # altered, same size
    lost = m["objects"].pop(3)["object_id"]  # manifest entry removed
    (copy / "manifest.json").write_text(json.dumps(m))
    report = data.build(CFG, copy, workers=1)
    assert report.repaired == {o[0]["object_id"]: report.repaired[o[0]["object_id"]],
                               o[1]["object_id"]: "file missing",
                               o[2]["object_id"]: "checksum mismatch",
                               lost: "missing from the manifest"}
    assert "bytes, the manifest records" in report.repaired[o[0]["object_id"]]
    assert report.verified == 9 - 4 and sorted(report.built) == sorted(report.repaired)
    after = data.load_manifest(copy)["objects"]
    assert {x["object_id"]: x["sha256"] for x in after} == ref
    assert all(data.file_problem(copy, x) is None for x in after)
    # the command line says what it repaired, and a sound dataset is only verified
    monkeypatch.setitem(data.CONFIGS, "unit", CFG)
    (copy / after[5]["file"]).unlink()
    assert main(["build", "--config", "unit", "--out", str(copy), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "8 objects verified" in out and "1 built" in out and after[5]["object_id"] in out
    assert main(["build", "--config", "unit", "--out", str(copy), "--workers", "1"]) == 0
    assert "9 objects verified (size and SHA-256), 0 built" in capsys.readouterr().out


def test_ensure_dataset_completes_a_split_that_lost_an_entry(built, tmp_path):
    copy = copy_dataset(built, tmp_path)
    m = data.load_manifest(copy)
    lost = next(o for o in m["objects"] if o["split"] == "train")
    m["objects"].remove(lost)
    (copy / "manifest.json").write_text(json.dumps(m))
    data.ensure_dataset(CFG, copy, workers=1)
    assert len(MVADataset("train", config=CFG, root=copy, build=False)) == 3
    (copy / lost["file"]).unlink()  # a missing file is noticed without reading checksums
    data.ensure_dataset(CFG, copy, workers=1)
    assert data.file_problem(copy, lost) is None


def test_files_get_the_umask_mode(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        out = data.build_dataset(CFG, tmp_path / "modes", workers=1, splits=("val",))
    finally:
        os.umask(old)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert files and all(p.stat().st_mode & 0o777 == 0o644 for p in files)


@pytest.mark.parametrize("name, dataset", [("small", "small"), ("reduced", "small"),
                                           ("tiny", "tiny")])
def test_the_command_line_takes_preset_and_dataset_names(name, dataset, monkeypatch, tmp_path):
    from mva_tutorial.data import cli

    asked = []

    def fake_build(cfg, out, workers, splits):
        asked.append((cfg, splits))
        return procedural.BuildReport(tmp_path, 0, [], {}, 0.0)

    monkeypatch.setattr(cli, "build", fake_build)
    assert main(["build", "--config", name, "--splits", "val,test"]) == 0
    assert asked == [(data.CONFIGS[dataset], ("val", "test"))]


def test_the_command_line_refuses_an_unknown_config(capsys):
    with pytest.raises(SystemExit) as e:
        main(["build", "--config", "huge"])
    assert e.value.code == 2 and "invalid choice: 'huge'" in capsys.readouterr().err


def test_python_dash_m_runs_the_command_line():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "mva_tutorial.data", "build", "--help"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "reduced" in r.stdout and "--splits" in r.stdout


# --- concurrent and killed builds (issue: jobs that lose nothing under faults) ---------------

_BUILD = ("import sys\nfrom mva_tutorial import data\n"
          "cfg = data.DatasetConfig('unit', objects_per_category={n}, image_size=32, grid=16, "
          "categories=('table', 'chair', 'lamp'))\n"
          "data.build(cfg, sys.argv[1], workers={workers}, splits=tuple(sys.argv[2].split(',')))\n")


def _start_build(root, splits, n=3, workers=1):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-c", _BUILD.format(n=n, workers=workers),
                             str(root), splits], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _end(proc):
    import os
    import signal

    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.mark.slow
def test_concurrent_builds_of_different_splits_keep_both(tmp_path):
    root = tmp_path / "shared"
    root.mkdir()
    a, b = _start_build(root, "train"), _start_build(root, "val,test")
    try:
        assert a.wait(timeout=600) == 0 and b.wait(timeout=600) == 0
    finally:
        _end(a), _end(b)
    assert data.built_splits(root) == {"train", "val", "test"}
    waited = a.stderr.read() + b.stderr.read()
    assert "another build of" in waited and "waiting for it" in waited


def _children(pid):
    from pathlib import Path

    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


@pytest.mark.slow  # seconds of killed and restarted processes
def test_a_killed_build_resumes_with_only_the_unfinished_objects(tmp_path):
    import os
    import signal
    import time

    root = tmp_path / "killed"
    root.mkdir()
    proc = _start_build(root, "train,val,test", n=10, workers=2)
    workers = []
    try:
        journal = root / ".journal.jsonl"
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            workers = _children(proc.pid) or workers
            if journal.exists() and len(journal.read_text().splitlines()) >= 6:
                break
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone: its workers must follow it
        proc.wait(timeout=30)
        for _ in range(50):
            if not any(Path(f"/proc/{w}").exists() for w in workers):
                break
            time.sleep(0.1)
        assert workers and not any(Path(f"/proc/{w}").exists() for w in workers)
    finally:
        _end(proc)
        for w in workers:
            try:
                os.kill(w, signal.SIGKILL)
            except ProcessLookupError:
                pass
    done = len({ln for ln in journal.read_text().splitlines() if ln.endswith("}")})
    cfg = data.DatasetConfig("unit", objects_per_category=10, image_size=32, grid=16,
                             categories=("table", "chair", "lamp"))
    (root / "train").mkdir(exist_ok=True)
    (root / "train" / ".table_009.npz.x1y2.tmp.npz").write_bytes(b"half written")
    report = data.build(cfg, root, workers=1)
    assert len(report.built) == 30 - done and report.verified == done and not report.repaired
    assert not journal.exists() and not list(root.glob("*/.*.tmp*"))
    assert len(data.load_manifest(root)["objects"]) == 30
