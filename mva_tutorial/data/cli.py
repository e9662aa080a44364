"""``python -m mva_tutorial.data``: build, verify and repair a procedural dataset.

Command line::

    python -m mva_tutorial.data build [--config tiny|small|reduced] [--out DIR] [--workers 2]

``--config`` takes a dataset name or a preset name of ``python -m mva_tutorial train``
(:func:`mva_tutorial.training.run_config.dataset_config`: ``reduced`` and ``small`` build the same
data). ``build`` on an existing dataset verifies every file of the requested splits against the
manifest (size and SHA-256) and rebuilds exactly the missing or damaged objects, naming each.
A corrupt or missing file met while loading is reported by name, with this command as the fix.
"""

from __future__ import annotations

import argparse

from ..progress import add_quiet_argument
from ..training.run_config import dataset_config, preset_names
from ..user_errors import run_command
from .config import CONFIGS
from .manifest import SPLITS
from .procedural import build
from .sources import parse_data, prepare_data


def main(argv=None) -> int:
    """The command line; 0 on success, 2 (one line on stderr) for a user's error."""
    p = argparse.ArgumentParser(prog="python -m mva_tutorial.data", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="build, verify and repair a procedural dataset")
    add_quiet_argument(b)
    b.add_argument("--config", default="small", choices=sorted({*CONFIGS, *preset_names()}),
                   help="the dataset, by its name or a training preset's (default: small)")
    b.add_argument("--out", default=None, help="output folder (default: the cache)")
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--splits", default=",".join(SPLITS), help="comma-separated splits to build")
    b.add_argument("--data", default="procedural",
                   help="procedural (default) or shapenet:PATH[:SYNSETS]: a ShapeNetCore v1 or "
                        "v2 tree, rendered at --config's size into the cache (all splits)")
    args = p.parse_args(argv)

    def job() -> int:
        if parse_data(args.data).kind != "procedural":
            root = prepare_data(args.data, dataset_config(args.config), workers=args.workers)
            print(f"ShapeNet renders in {root}")
            return 0
        report = build(dataset_config(args.config), args.out, args.workers,
                       tuple(args.splits.split(",")))
        print(report.summary())
        return 0

    return run_command("mva-tutorial data", job)
