"""The procedural dataset: building it, verifying an existing build against its manifest and
repairing exactly the missing or damaged objects (:func:`build`, :class:`BuildReport`), and
:func:`ensure_dataset`, which builds only what a folder lacks.

Per object: 10 views rendered as in DESIGN.md section 1 (views 0-4 are the candidate inputs,
views 5-9 the novel views), the 32^3 occupancy, the unsigned distance field and the symmetry
the object is built with (for analysis only: training never reads it). Splits 0.7 / 0.1 / 0.2
per category. Each object is one ``.npz`` written atomically; the manifest (config, seeds,
counts, per-file size and SHA-256) is written last, so it only ever lists complete files.

``build`` on an existing dataset verifies every file of the requested splits against the
manifest (size and SHA-256) and rebuilds exactly the objects whose file is missing, truncated
or altered, or whose manifest entry is missing, naming each; the build is deterministic, so a
repaired object is the same object.

Storage: rgb and mask as uint8/bool, NOCS as uint16 (step 1.5e-5), depth float32, distance
field float16 (step < 2e-4 at these distances).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..files import atomic_write
from ..ops import camera, voxels
from ..progress import progress_on
from . import config as data_config
from .config import DatasetConfig, dataset_root, get_config, object_seed, split_counts
from .manifest import (
    SPLITS,
    append_journal,
    build_lock,
    check_manifest_config,
    clear_journal,
    file_entry,
    file_problem,
    object_path,
    read_journal,
    remove_stale_temps,
    write_manifest,
)
from .shapes import make_shape

__all__ = ["BuildReport", "build", "build_dataset", "ensure_dataset", "render_object",
           "save_arrays", "run_jobs"]


# ---------------------------------------------------------------- building one object

def render_object(mesh, cam2world: np.ndarray, cfg: DatasetConfig) -> dict[str, np.ndarray]:
    """Render and voxelise one canonical mesh into the arrays stored per object."""
    from .render import render_views  # imported lazily: rendering needs an OpenGL context

    K = camera.intrinsics(cfg.image_size, cfg.fov_deg)
    out = render_views(mesh, cam2world, K, cfg.image_size)
    return {
        "rgb": np.round(np.clip(out["rgb"], 0, 1) * 255).astype(np.uint8),  # (V, H, W, 3)
        "mask": out["mask"].astype(bool),  # (V, H, W)
        "depth": out["depth"].astype(np.float32),  # (V, H, W)
        "nocs": np.round(np.clip(out["nocs"], 0, 1) * 65535).astype(np.uint16),  # (V, H, W, 3)
        "K": K.astype(np.float32),
        "cam2world": cam2world.astype(np.float32),  # (V, 4, 4)
        "occupancy": voxels.voxelize(mesh, cfg.grid),  # (R, R, R) bool
        "distance_field": voxels.distance_field(mesh, cfg.grid).astype(np.float16),
    }


def save_arrays(path: Path, arrays: dict) -> None:
    """``np.savez(path, **arrays)`` atomically, with the umask's file mode."""
    atomic_write(path, lambda tmp: np.savez(tmp, **arrays), suffix=".tmp.npz")


def _object_id(category: str, index: int) -> str:
    return f"{category}_{index:03d}"


def _build_procedural(job) -> dict:
    cfg, category, index, split, out = job
    seed = object_seed(cfg, category, index)
    mesh, sym = make_shape(category, seed)
    arrays = render_object(mesh, camera.sample_cameras(cfg.n_views, seed), cfg)
    obj_id = _object_id(category, index)
    arrays.update(category=np.array(category), symmetry=np.array(sym), object_id=np.array(obj_id))
    path = Path(out) / split / f"{obj_id}.npz"
    save_arrays(path, arrays)
    return {"object_id": obj_id, "category": category, "symmetry": sym, "split": split,
            "seed": seed, **file_entry(out, path)}


def _die_with_parent(parent: int) -> None:
    """A pool worker's initializer: end when the building process ends (Linux), even killed."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))  # DEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


def run_jobs(fn, jobs, workers: int, desc: str, on_result=None) -> list[dict]:
    """``[fn(j) for j in jobs]`` on ``workers`` spawned processes (which end with this one),
    with a progress bar; ``on_result(r)`` is called for each result as it arrives."""
    from tqdm.auto import tqdm

    def done(results):
        out = []
        for r in results:
            if on_result is not None:
                on_result(r)
            out.append(r)
        return out

    if workers <= 1:
        return done(fn(j) for j in tqdm(jobs, desc=desc, disable=not progress_on()))
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers, initializer=_die_with_parent,
                                      initargs=(os.getpid(),)) as pool:
        return done(tqdm(pool.imap(fn, jobs, chunksize=2), total=len(jobs), desc=desc,
                         disable=not progress_on()))


@dataclasses.dataclass
class BuildReport:
    """What :func:`build` did: ``verified`` objects matched the manifest, ``built`` (object
    ids) were rendered now, and ``repaired`` (object id -> what was wrong) is the part of
    ``built`` that replaced a missing or damaged object."""

    root: Path
    verified: int
    built: list[str]
    repaired: dict[str, str]
    seconds: float

    def summary(self) -> str:
        """One line (more when objects were repaired) for the command line."""
        line = (f"{self.verified} objects verified (size and SHA-256), {len(self.built)} built "
                f"in {self.seconds:.1f} s -> {self.root}")
        if self.repaired:
            shown = [f"{k} ({v})" for k, v in list(self.repaired.items())[:20]]
            more = len(self.repaired) - len(shown)
            line += (f"\nrepaired {len(self.repaired)} objects: " + ", ".join(shown)
                     + (f" and {more} more" if more > 0 else ""))
        return line


def build(config: str | DatasetConfig = "small", out: str | os.PathLike | None = None,
          workers: int = 2, splits: tuple[str, ...] = SPLITS) -> BuildReport:
    """Build, verify and repair a procedural dataset (13 categories); see :func:`build_dataset`.

    Every object of ``splits`` already in the manifest is verified (size and SHA-256); those
    that fail, and those whose entry is missing from a split the manifest holds, are rebuilt
    and listed in the report's ``repaired``. Splits not asked for are kept as they are.
    """
    t0 = time.time()
    cfg = get_config(config)
    bad = set(splits) - set(SPLITS)
    if bad:
        raise ValueError(f"unknown splits {sorted(bad)}; choose from {SPLITS}")
    out = dataset_root(cfg, out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"dataset root {out} is a file, not a folder; pass a folder (or move "
                         "the file away)")
    out.mkdir(parents=True, exist_ok=True)
    with build_lock(out):
        return _build_locked(cfg, out, splits, workers, t0)


def _build_locked(cfg: DatasetConfig, out: Path, splits, workers: int, t0: float) -> BuildReport:
    remove_stale_temps(out)
    have = ({o["object_id"]: o for o in check_manifest_config(out, cfg)["objects"]}
            if (out / "manifest.json").exists() else {})
    have_splits = {o["split"] for o in have.values()}
    journal = {o["object_id"]: o for o in read_journal(out, cfg.digest())
               if o["object_id"] not in have}
    if journal:
        print(f"dataset {out}: resuming an interrupted build ({len(journal)} objects already "
              "finished are checked and kept)", file=sys.stderr, flush=True)
        have.update(journal)
    counts = split_counts(cfg.objects_per_category)
    keep, jobs, repaired = [], [], {}
    for category in cfg.categories:
        index = 0
        for split in SPLITS:
            for _ in range(counts[split]):
                obj_id, entry = _object_id(category, index), have.get(_object_id(category, index))
                if entry is not None and entry["split"] != split:
                    entry, repaired[obj_id] = None, f"listed in split {entry['split']!r}"
                if split not in splits:
                    keep += [entry] if entry is not None else []
                elif entry is None:
                    if split in have_splits and obj_id not in repaired:
                        repaired[obj_id] = "missing from the manifest"
                    jobs.append((cfg, category, index, split, str(out)))
                elif (problem := file_problem(out, entry)) is not None:
                    repaired[obj_id] = problem
                    jobs.append((cfg, category, index, split, str(out)))
                else:
                    keep.append({**entry, "size": object_path(out, entry).stat().st_size})
                index += 1
    verified = sum(1 for o in keep if o["split"] in splits)
    if repaired:
        print(f"dataset {out}: rebuilding {len(repaired)} missing or damaged objects: "
              + ", ".join(f"{k} ({v})" for k, v in list(repaired.items())[:10])
              + (" ..." if len(repaired) > 10 else ""), file=sys.stderr, flush=True)
    built = run_jobs(_build_procedural, jobs, workers, f"building {cfg.name} dataset",
                     on_result=lambda r: append_journal(out, cfg.digest(), r))
    objects = keep + built
    order = {c: i for i, c in enumerate(cfg.categories)}  # the paper's category order
    objects.sort(key=lambda o: (SPLITS.index(o["split"]), order[o["category"]], o["object_id"]))
    manifest = {"format": 1, "source": "procedural", "config": dataclasses.asdict(cfg),
                "digest": cfg.digest(), "split_counts": counts, "objects": objects,
                "input_views": data_config.INPUT_VIEWS, "novel_views": data_config.NOVEL_VIEWS}
    write_manifest(out, manifest)
    clear_journal(out)
    return BuildReport(out, verified, [o["object_id"] for o in built], repaired,
                       time.time() - t0)


def build_dataset(config: str | DatasetConfig = "small", out: str | os.PathLike | None = None,
                  workers: int = 2, splits: tuple[str, ...] = SPLITS) -> Path:
    """Build a procedural dataset (13 categories) and return its folder.

    ``splits`` builds only some splits (evaluation needs only val and test); splits already in
    the folder's manifest are verified and kept, missing or damaged objects rebuilt
    (:func:`build`), and the manifest is rewritten last, so it only ever lists complete files.
    Deterministic: the same config gives the same arrays.
    """
    return build(config, out, workers, splits).root


def ensure_dataset(config: str | DatasetConfig = "small", root=None, workers: int = 2,
                   splits: tuple[str, ...] = SPLITS) -> Path:
    """The dataset's folder, building first whichever of ``splits`` it does not hold yet."""
    cfg = get_config(config)
    out = dataset_root(cfg, root)
    if (out / "manifest.json").exists():
        objects = check_manifest_config(out, cfg)["objects"]
        want = {s: len(cfg.categories) * n for s, n in split_counts(cfg.objects_per_category)
                .items() if s in splits}
        held = {s: sum(o["split"] == s for o in objects) for s in want}
        # complete and every file present with its recorded size (checksums: data build)
        if held == want and not any(file_problem(out, o, checksum=False) for o in objects
                                    if o["split"] in want):
            return out
    return build_dataset(cfg, out, workers, splits)
