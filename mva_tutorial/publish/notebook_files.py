"""``mva-tutorial notebooks --out DIR``: the tutorial's notebooks, copied into a folder to work in.

From a clone the notebooks are ``notebooks/``; from a wheel they sit inside the installed
package (:func:`mva_tutorial.paths.notebook_dir`), where a student should not edit them. This
command copies them out:

    mva-tutorial notebooks --out my_tutorial/                  # the complete tutorial
    mva-tutorial notebooks --out my_tutorial/ --student        # the exercises left open
    mva-tutorial notebooks --out my_tutorial/ --notebooks 01,03

The complete notebooks are the masters, as in the repository: every exercise solved, so they
run top to bottom. ``--student`` writes what ``mva-tutorial assignments build`` writes (the
solutions and hidden tests taken out,
:func:`mva_tutorial.course.assignments.make_student_notebook`). A notebook already in ``DIR`` is
never replaced without ``--overwrite``: the command then writes nothing and names the files, since
they may hold a student's work. Each file is written whole or not at all.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat

from ..files import atomic_write_text
from ..paths import notebook_dir
from ..user_errors import run_command


def select_notebooks(numbers: str | None = None, folder: str | Path | None = None) -> list[Path]:
    """The notebooks ``NN_*.ipynb`` of ``folder`` (default: the tutorial's own), all or those
    whose numbers are listed.

    ``numbers`` is a comma-separated list such as ``"01,03"`` (``"1"`` means ``01``). No
    notebook there raises ``FileNotFoundError``, an unknown number ``ValueError`` naming the
    notebooks there are.

    >>> [p.name[:2] for p in select_notebooks("3,1")]
    ['03', '01']
    """
    folder = notebook_dir() if folder is None else Path(folder)
    paths = sorted(folder.glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise FileNotFoundError(f"no notebooks NN_*.ipynb in {folder}")
    if not numbers:
        return paths
    by_number = {p.name[:2]: p for p in paths}
    wanted = [n.strip().zfill(2) for n in str(numbers).split(",") if n.strip()]
    unknown = [n for n in wanted if n not in by_number]
    if unknown:
        raise ValueError(f"no notebook numbered {', '.join(unknown)}; there are "
                         f"{', '.join(sorted(by_number))}")
    return [by_number[n] for n in dict.fromkeys(wanted)]


def copy_notebooks(out: str | Path, numbers: str | None = None, student: bool = False,
                   overwrite: bool = False, source: str | Path | None = None) -> list[Path]:
    """Write the selected notebooks into ``out``; return the paths written.

    ``student`` writes the exercise versions instead of the complete ones. Raises
    ``FileExistsError`` (nothing written) when a notebook of the same name is in ``out`` and
    ``overwrite`` is false, and ``ValueError`` for an unknown number or a master whose
    exercise markers are broken.
    """
    from ..course.assignments import make_student_notebook

    paths = select_notebooks(numbers, source)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file; name a folder")
    clash = [p.name for p in paths if (out / p.name).exists()]
    if clash and not overwrite:
        raise FileExistsError(f"{out} already has {', '.join(clash)} (perhaps your own work); "
                              "nothing was written: choose another --out or pass --overwrite")
    texts = {}
    for p in paths:  # every notebook is read and converted before anything is written
        nb = nbformat.read(p, as_version=4)
        if student:
            nb, _ = make_student_notebook(nb, p.stem)
        texts[p.name] = nbformat.writes(nb)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in texts.items():
        atomic_write_text(out / name, text)
        written.append(out / name)
    return written


def main(argv: list[str] | None = None) -> int:
    """The ``notebooks`` subcommand: 0 when written, 2 (one line on stderr) on a user's error."""
    p = argparse.ArgumentParser(prog="mva-tutorial notebooks",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="the folder to write the notebooks into")
    p.add_argument("--notebooks", default=None, help="comma-separated numbers, e.g. 01,03")
    p.add_argument("--student", action="store_true",
                   help="the exercise versions (solutions and hidden tests taken out)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace notebooks of the same name already in --out")
    args = p.parse_args(argv)

    def job() -> int:
        written = copy_notebooks(args.out, args.notebooks, student=args.student,
                                 overwrite=args.overwrite)
        kind = "student" if args.student else "complete"
        print(f"wrote {len(written)} {kind} notebooks to {args.out}; open them with "
              f"jupyter lab {args.out}")
        return 0

    return run_command("mva-tutorial notebooks", job)


if __name__ == "__main__":
    sys.exit(main())
