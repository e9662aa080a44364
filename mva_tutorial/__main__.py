"""``mva-tutorial COMMAND`` (or ``python -m mva_tutorial COMMAND``): the one entry point.

- ``status`` (default): what is installed, which renderer backend works, which datasets and
  checkpoints are present.
- ``selfcheck``: a tiny end-to-end check (a render, the symmetry losses, the splat against its
  grid_sample-adjoint reference) that runs in seconds.
- ``reproduce``: the main job. Builds the small dataset if it is missing, runs the self-check,
  evaluates the shipped checkpoints that exist and writes ``results/``. ``--config`` names the
  preset as in ``train`` and ``evaluate`` (``reduced``, its alias ``small``, or ``tiny`` with
  ``--checkpoints DIR``); ``--train`` retrains every method at that preset first.
- ``train``, ``evaluate``, ``data``, ``assignments``: the commands of
  :mod:`mva_tutorial.training.train`, :mod:`mva_tutorial.evaluation.evaluate`,
  :mod:`mva_tutorial.data` and :mod:`mva_tutorial.course.assignments`, with their own options
  (``mva-tutorial train --help``); the ``python -m mva_tutorial train`` forms are the same
  commands.
- ``types CHECKPOINT [--split val]``: the type audit
  (:mod:`mva_tutorial.evaluation.type_report`): does f_theta put its probability on each
  object's cheapest symmetry type?
- ``ceiling``: the same refinement trained on fixed liftings, which half limits the IoU
  (:mod:`mva_tutorial.evaluation.ceiling`).
- ``book --out DIR [--notebooks 01,03] [--instructor]``: the tutorial as a static site that
  reads offline (:mod:`mva_tutorial.publish.book`).
- ``notebooks --out DIR [--student]``: copies the notebooks into a folder to work in
  (:mod:`mva_tutorial.publish.notebook_files`), the way to get them from a wheel install.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .paths import cache_dir, checkpoint_dir
from .progress import add_quiet_argument
from .training.run_config import dataset_config, preset, preset_names
from .user_errors import run_command
from .version import __version__


def status() -> dict:
    """A dict describing the installation; printed by ``python -m mva_tutorial status``."""
    import torch

    info = {"version": __version__, "torch": torch.__version__,
            "cuda": torch.cuda.is_available(), "cache": str(cache_dir())}
    try:
        from .data import render

        info["renderer"] = render.backend_name()
    except Exception as e:  # noqa: BLE001 - reported, not raised
        info["renderer"] = f"unavailable: {e}"
    from . import data

    info["datasets"] = {}
    for name in data.CONFIGS:
        try:
            info["datasets"][name] = sorted(data.built_splits(data.dataset_root(name)))
        except (ValueError, OSError) as e:  # a damaged manifest is reported, not raised
            info["datasets"][name] = f"error: {e}"
    ckpts = checkpoint_dir()
    info["checkpoints"] = sorted(p.name for p in ckpts.glob("*.pt")) if ckpts.exists() else []
    return info


def selfcheck(verbose: bool = True) -> dict:
    """Run a few seconds of checks through every layer; raises on the first failure."""
    import numpy as np
    import torch

    from .data import render, shapes
    from .ops import camera, splat, symmetry, voxels

    t0 = time.time()
    results = {}
    mesh, sym = shapes.make_shape("table", 0)
    cams = camera.sample_cameras(2, seed=0)
    out = render.render_views(mesh, cams, camera.intrinsics(32), 32)
    nocs = out["nocs"][out["mask"]] - 0.5
    occ = voxels.voxelize(mesh, 16)
    idx = np.clip(((nocs + 0.5) * 16).astype(int), 0, 15)
    results["nocs_in_occupied_cells"] = float(occ[idx[:, 0], idx[:, 1], idx[:, 2]].mean())
    assert results["nocs_in_occupied_cells"] > 0.95, results

    t = torch.as_tensor(nocs[:200], dtype=torch.float64)
    orbit = symmetry.closure(t, sym)[:, -1]
    results["coord_loss_on_orbit"] = float(symmetry.min_closure_distance(orbit, t, sym).max())
    assert results["coord_loss_on_orbit"] < 1e-9, results

    g = torch.Generator().manual_seed(0)
    pts = torch.rand(1, 500, 3, generator=g) * 1.2 - 0.6
    feats, w = torch.rand(1, 500, 4, generator=g), torch.rand(1, 500, generator=g)
    fast, _ = splat.splat_points(pts, feats, w, 8)
    ref, _ = splat.splat_points_reference(pts, feats, w, 8)
    results["splat_vs_adjoint_max_err"] = float((fast - ref).abs().max())
    assert results["splat_vs_adjoint_max_err"] < 1e-5, results
    results["seconds"] = round(time.time() - t0, 2)
    if verbose:
        for k, v in results.items():
            print(f"  {k}: {v}")
    return results


def reproduce(out: str = "results", train: bool = False, config: str = "reduced",
              checkpoints: str | None = None, data: str = "procedural") -> int:
    """The main job: build the preset's dataset if missing, self-check, evaluate the
    checkpoints in ``checkpoints`` (default: the shipped ones), write ``out``; ``train``
    retrains them at the preset ``config`` first. Returns the exit status."""
    import tempfile

    from .data import load_manifest
    from .data.sources import parse_data, prepare_data
    from .files import atomic_write_text

    source = parse_data(data)  # ValueError for a malformed --data
    if train and source.kind != "procedural":
        raise ValueError("--train with --data shapenet: train each method with mva-tutorial "
                         "train --data ..., then reproduce --checkpoints DIR --data ...")
    run = preset(config)  # ValueError naming the presets
    if checkpoints is None and run.name != "reduced" and train:
        raise ValueError(f"--train --config {config} needs --checkpoints DIR: the shipped "
                         "checkpoints in data_small/checkpoints are the reduced ones")
    t0 = time.time()
    out_dir = Path(out)
    try:  # fail now, with the reason, not after minutes of work
        out_dir.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out_dir).close()
    except OSError as e:
        raise OSError(f"cannot write the results to --out {out} ({e.strerror or e})") from e
    print("[1/3] dataset")
    root = prepare_data(source, dataset_config(run).name)
    manifest = load_manifest(root)
    print(f"  {len(manifest['objects'])} objects in {root}")
    print("[2/3] self-check")
    checks = selfcheck()
    print("[3/3] evaluation")
    from .evaluation import evaluate

    evaluated = evaluate.reproduce_tables(out_dir, train=train, config=run.name,
                                          train_config=run.name, checkpoints=checkpoints,
                                          data=str(source))
    summary = {"version": __version__, "dataset": root.name, "objects": len(manifest["objects"]),
               "selfcheck": checks, "evaluated": evaluated,
               "seconds": round(time.time() - t0, 1)}
    atomic_write_text(out_dir / "summary.json", json.dumps(summary, indent=1))
    print(f"wrote {out_dir / 'summary.json'} in {summary['seconds']} s")
    if not evaluated["evaluated"]:
        print("mva_tutorial reproduce: error: no shipped checkpoint was found, so nothing was "
              "evaluated; train them (--train) or restore data_small/checkpoints",
              file=sys.stderr)
        return 1
    return 0


# subcommand -> (module whose main(argv) runs it, one line of help); each parses its own options
DELEGATED = {
    "train": ("mva_tutorial.training.train",
              "train a method at a preset (--method, --config, --out)"),
    "evaluate": ("mva_tutorial.evaluation.evaluate", "evaluate checkpoints on a split (IoU, L1)"),
    "data": ("mva_tutorial.data.cli", "build or check the procedural datasets"),
    "assignments": ("mva_tutorial.course.assignments",
                    "student notebooks for a course, and grading"),
    "types": ("mva_tutorial.evaluation.type_report",
              "does f_theta infer the symmetry? CHECKPOINT [--split val]"),
    "ceiling": ("mva_tutorial.evaluation.ceiling",
                "the refinement on fixed liftings: which half limits the IoU"),
    "notebooks": ("mva_tutorial.publish.notebook_files",
                  "copy the notebooks into a folder to work in (--out DIR [--student])"),
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="mva-tutorial", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")
    sub.add_parser("status", help="what is installed and built (the default)")
    sub.add_parser("selfcheck", help="a few seconds of end-to-end checks")
    r = sub.add_parser("reproduce", help="the main job: data, checks, evaluation, results/")
    r.add_argument("--out", default="results")
    add_quiet_argument(r)
    r.add_argument("--train", action="store_true", help="retrain the methods first")
    r.add_argument("--config", default="reduced", choices=preset_names(),
                   help="the preset, as in python -m mva_tutorial train: reduced (default; its "
                        "alias small) or tiny (with --checkpoints)")
    r.add_argument("--checkpoints", default=None,
                   help="the checkpoints to evaluate (and --train into); default: "
                        "data_small/checkpoints")
    r.add_argument("--data", default="procedural",
                   help="procedural (default) or shapenet:PATH[:SYNSETS] "
                        "(mva_tutorial.data.sources)")
    for name, (_, line) in DELEGATED.items():
        sub.add_parser(name, help=line, add_help=False)
    b = sub.add_parser("book", help="the notebooks as a static site that reads offline")
    add_book_arguments(b)
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] and argv[0] in DELEGATED:  # its own parser, its own --help
        import importlib

        module = importlib.import_module(DELEGATED[argv[0]][0])
        return module.main(argv if argv[0] == "types" else argv[1:])
    args = p.parse_args(argv)
    if args.cmd == "book":
        from .publish import book

        return book.main_from_args(args)
    if args.cmd in (None, "status"):
        for k, v in status().items():
            print(f"{k:12s} {v}")
        return 0
    if args.cmd == "selfcheck":
        selfcheck()
        print("self-check passed")
        return 0
    return run_command("mva_tutorial reproduce", reproduce, args.out, args.train, args.config,
                       args.checkpoints, args.data)


def add_book_arguments(b: argparse.ArgumentParser) -> None:
    """The ``book`` subcommand's options (its parser is built here, its work in ``book``)."""
    b.add_argument("--out", required=True, help="folder for index.html and one page a notebook")
    b.add_argument("--notebooks", default=None, help="comma-separated numbers, e.g. 01,03")
    b.add_argument("--instructor", action="store_true",
                   help="include the solutions, model answers, rubrics and hidden tests (the "
                        "public build hides them)")
    b.add_argument("--rerun", action="store_true",
                   help="execute every notebook again, even when its cached run is current")
    b.add_argument("--timeout", type=int, default=1800, help="seconds a cell may run")
    add_quiet_argument(b)


if __name__ == "__main__":
    sys.exit(main())
