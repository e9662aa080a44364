"""The manifest of a built dataset: ``manifest.json``, one entry per object file.

A manifest is a JSON object with the dataset config's ``digest`` and an ``objects`` list; each
entry names the object (``object_id``, ``category``, ``split``) and its file: ``file`` (a path
relative to the dataset folder, never outside it), ``size`` (bytes) and ``sha256``. It is
written last by every build (atomically), so it only ever lists complete files. These are the
functions that read, check and write it and load an object's file against its entry;
:mod:`mva_tutorial.data.procedural` builds and repairs datasets with them.

Builds on one folder take turns (:func:`build_lock`, a lock on ``.build.lock``), so each reads
the manifest the previous one wrote and keeps its entries. While a build runs, each finished
object is appended to ``.journal.jsonl`` (:func:`append_journal`); a build killed partway
leaves it, and the next build takes the objects it lists (checked like any entry) instead of
redoing them, removes the killed build's temporary files (:func:`remove_stale_temps`) and
deletes the journal once the manifest holds everything.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..files import atomic_write_text
from .config import DatasetConfig, get_config

__all__ = ["append_journal", "build_lock", "clear_journal", "JOURNAL", "LOCK", "read_journal",
           "remove_stale_temps"]

SPLITS = ("train", "val", "test")


def sha256_file(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, as hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def file_entry(out: str | os.PathLike, path: Path) -> dict:
    """The manifest fields that identify one written file: its path relative to ``out``, its
    size in bytes and its SHA-256."""
    return {"file": Path(path).relative_to(out).as_posix(), "size": Path(path).stat().st_size,
            "sha256": sha256_file(path)}


def write_manifest(out: Path, manifest: dict) -> None:
    """Write ``out/manifest.json`` atomically (the last file of a build)."""
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1))


def file_problem(root: str | os.PathLike, entry: dict, checksum: bool = True) -> str | None:
    """What is wrong with the file of one manifest ``entry`` (``None`` when nothing): missing,
    of another size than recorded, or (``checksum``) of another SHA-256."""
    path = object_path(root, entry)
    if not path.is_file():
        return "file missing"
    if "size" in entry and path.stat().st_size != entry["size"]:
        return f"file of {path.stat().st_size} bytes, the manifest records {entry['size']}"
    if checksum and sha256_file(path) != entry["sha256"]:
        return "checksum mismatch"
    return None


def built_splits(root: str | os.PathLike) -> set[str]:
    """The splits a dataset folder holds (empty when it has no manifest)."""
    if not (Path(root) / "manifest.json").exists():
        return set()
    return {o["split"] for o in load_manifest(root)["objects"]}


ENTRY_KEYS = ("object_id", "category", "split", "file", "sha256")


def _entry_file(root, entry) -> str:
    """The entry's ``file``, checked as written: relative, inside ``root`` (no ``..``)."""
    rel = entry.get("file") if isinstance(entry, dict) else None
    if not isinstance(rel, str) or not rel or Path(rel).is_absolute():
        raise ValueError(f"manifest entry {entry!r:.120} of {root} has no relative 'file' path")
    if os.path.normpath(rel).split(os.sep)[0] == os.pardir:
        raise ValueError(f"manifest entry file {rel!r} leads outside the dataset folder {root}; "
                         "the manifest is damaged: delete it and rebuild")
    return rel


def object_path(root: str | os.PathLike, entry: dict) -> Path:
    """The file of a manifest entry: ``root / entry["file"]``; ``ValueError`` for a path that
    is absolute or leads outside ``root`` as written (a damaged manifest), or a file that is a
    symbolic link to a place outside ``root`` (named as such: the manifest is fine)."""
    rel = _entry_file(root, entry)
    base = Path(root).resolve()
    path = (base / rel).resolve()
    if not path.is_relative_to(base):
        raise ValueError(f"dataset file {base / rel} is a symbolic link to {path}, outside the "
                         f"dataset folder {root}; a dataset reads only its own files: replace "
                         "the link by the file, or delete it and rebuild that object")
    return base / rel


def check_manifest(manifest, path: str | os.PathLike) -> dict:
    """``manifest`` (the parsed ``manifest.json`` at ``path``) if it has the layout this package
    writes; ``ValueError`` naming what is malformed otherwise."""
    fix = "delete it and rebuild with `python -m mva_tutorial.data build` (or ensure_dataset)"
    if not isinstance(manifest, dict):
        raise ValueError(f"{path} is malformed: expected a JSON object, got "
                         f"{type(manifest).__name__}; {fix}")
    missing = [k for k in ("digest", "objects") if k not in manifest]
    if missing or not isinstance(manifest["objects"], list):
        raise ValueError(f"{path} is malformed: it lacks {missing or ['an objects list']}; {fix}")
    for i, o in enumerate(manifest["objects"]):
        lacks = [k for k in ENTRY_KEYS if not isinstance(o, dict) or k not in o]
        if lacks:
            raise ValueError(f"{path} is malformed: object entry {i} lacks {lacks}; {fix}")
        if o["split"] not in SPLITS:
            raise ValueError(f"{path} is malformed: object entry {i} has split {o['split']!r}, "
                             f"not one of {SPLITS}; {fix}")
        _entry_file(Path(path).parent, o)  # as written; links are checked per split, on use
    return manifest


def load_manifest(root: str | os.PathLike) -> dict:
    """The checked manifest of the dataset at ``root`` (:func:`check_manifest`)."""
    path = Path(root) / "manifest.json"
    if not path.exists():
        raise FileNotFoundError(f"no dataset at {root} (manifest.json missing); build it with "
                                "`python -m mva_tutorial.data build` or ensure_dataset(config)")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is corrupt ({e}); delete it and rebuild with `python -m "
                         "mva_tutorial.data build`") from e
    return check_manifest(manifest, path)


def manifest_hash(root: str | os.PathLike, split: str = "train") -> str:
    """SHA-256 over the config and the file checksums of one split: checkpoints record it
    (building another split later does not change it)."""
    manifest = load_manifest(root)
    entries = sorted((o["file"], o["sha256"]) for o in manifest["objects"] if o["split"] == split)
    blob = json.dumps({"digest": manifest["digest"], "files": entries}).encode()
    return hashlib.sha256(blob).hexdigest()


def check_manifest_config(root: str | os.PathLike, config: str | DatasetConfig) -> dict:
    """The manifest of ``root``; ``ValueError`` unless it was built with ``config``."""
    cfg = get_config(config)
    manifest = load_manifest(root)
    if manifest.get("digest") != cfg.digest():
        raise ValueError(f"{root} holds a dataset of another config ({manifest.get('digest')} "
                         f"!= {cfg.digest()} of {cfg.name!r}); pass another root or delete it")
    return manifest


def load_object(root: str | os.PathLike, entry: dict, verify: bool = True) -> dict:
    """Load one object's arrays (name -> numpy array), checking its checksum against the
    manifest entry; a missing or corrupt file is an error naming it and the repair."""
    path = object_path(root, entry)
    repair = ("`python -m mva_tutorial.data build` (with the dataset's --config) or "
              "ensure_dataset rebuilds exactly the missing and damaged objects")
    if not path.exists():
        raise FileNotFoundError(f"dataset file {path} is missing; {repair}")
    if verify and sha256_file(path) != entry["sha256"]:
        raise ValueError(f"dataset file {path} is corrupt (checksum mismatch); {repair}")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


JOURNAL = ".journal.jsonl"
LOCK = ".build.lock"


@contextlib.contextmanager
def build_lock(root: str | os.PathLike) -> Iterator[None]:
    """Hold the build lock of the dataset folder ``root`` (created if needed); a build that
    finds another one running on it says so on stderr and waits for it."""
    root = Path(root)
    with open(root / LOCK, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            other = f.read().strip() or "?"
            print(f"another build of {root} is running (pid {other}); waiting for it to finish",
                  file=sys.stderr, flush=True)
            fcntl.flock(f, fcntl.LOCK_EX)
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def append_journal(root: str | os.PathLike, digest: str, entry: dict) -> None:
    """Record one finished object of a running build (one JSON line, flushed to disk)."""
    with open(Path(root) / JOURNAL, "a") as f:
        f.write(json.dumps({"digest": digest, **entry}) + "\n")
        f.flush()
        os.fsync(f.fileno())


def read_journal(root: str | os.PathLike, digest: str) -> list[dict]:
    """The objects a killed build of config ``digest`` finished (a cut last line skipped)."""
    path = Path(root) / JOURNAL
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue  # the line being written when the build was killed
        if isinstance(entry, dict) and entry.pop("digest", None) == digest and all(
                k in entry for k in ENTRY_KEYS) and entry.get("split") in SPLITS:
            out.append(entry)
    return out


def clear_journal(root: str | os.PathLike) -> None:
    """Delete the journal (the manifest now lists every object it held)."""
    (Path(root) / JOURNAL).unlink(missing_ok=True)


def remove_stale_temps(root: str | os.PathLike) -> list[Path]:
    """Delete the temporary files a killed build left in the split folders; returns them.
    Call it only under :func:`build_lock` (no other build is writing)."""
    gone = []
    for split in SPLITS:
        for tmp in (Path(root) / split).glob(".*.tmp*"):
            tmp.unlink(missing_ok=True)
            gone.append(tmp)
    return gone
