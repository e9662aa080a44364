"""``mva-tutorial book --out site/``: the executed tutorial as a static site that reads offline.

Each selected notebook runs top to bottom in a fresh kernel (nbclient), in its own folder as
the working directory, exactly as ``pytest`` and a student run it; a progress bar per notebook
counts its code cells. A run is kept in the cache (:func:`book_cache_dir`) under a key made of the
notebook's bytes, the package's source, the shipped checkpoints and the versions of Python and
torch, so an unchanged notebook is not executed again (``--rerun`` forces it).

Each run becomes one HTML page (:mod:`mva_tutorial.publish.book_pages`): JupyterLab's look, every
figure embedded, formulas typeset by a copy of MathJax inside the site (``_static/mathjax``,
no CDN), and on every page a navigation bar to the index, the previous and the next page and
a list of all pages. The public build shows each exercise as the student's copy shows it (no
solution, model answer, rubric or hidden test) with the outputs of the complete run;
``--instructor`` shows the masters whole. ``index.html`` holds the pipeline figure and the
notebook table with each notebook's summary (its metadata ``mva_tutorial.summary``).

A notebook whose cell raises still gets its page, with the traceback where the cell stopped; the
index marks it, it is not cached, and the command exits with status 1. The notebook files are
never written.

    mva-tutorial book --out site/                      # all notebooks, the public build
    mva-tutorial book --out site/ --notebooks 01,03    # some of them
    mva-tutorial book --out site_instructor/ --instructor
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..files import atomic_write_text
from ..paths import PACKAGE_DIR, cache_dir, checkpoint_dir
from ..progress import progress_on
from .notebook_files import select_notebooks

__all__ = ["Page", "build", "cache_key", "execute_notebook", "main", "select_notebooks"]


@dataclass
class Page:
    """One notebook's page: its file names, title, summary, run time, error and whether the
    run came from the cache."""

    stem: str
    title: str
    summary: str
    seconds: float
    error: str | None = None
    cached: bool = False

    @property
    def number(self) -> str:
        return self.stem[:2]

    @property
    def href(self) -> str:
        return f"{self.stem}.html"


def _title(nb) -> str:
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return ""


def summary(nb) -> str:
    """What the notebook teaches, one line of markdown: its metadata ``mva_tutorial.summary``
    (the README's notebook table shows the same lines; ``tests/test_book.py`` compares)."""
    meta = nb.metadata.get("mva_tutorial", {})
    return str(meta.get("summary", "")) if isinstance(meta, dict) else ""


def _tree_digest(root: Path, patterns: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for pattern in patterns:
        for path in sorted(root.rglob(pattern)):
            if path.is_file() and "__pycache__" not in path.parts and ".running." not in path.name:
                h.update(path.relative_to(root).as_posix().encode() + b"\0")
                h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def _package_digest() -> str:
    """The package's source (``*.py``, the book's templates), the shipped checkpoints and the
    Python and torch versions, as one digest."""
    import torch

    h = hashlib.sha256(_tree_digest(PACKAGE_DIR, ("*.py", "*.j2", "*.css", "*.json")).encode())
    if checkpoint_dir().is_dir():
        h.update(_tree_digest(checkpoint_dir(), ("*.pt",)).encode())
    h.update(f"{platform.python_version()} {torch.__version__}".encode())
    return h.hexdigest()


def cache_key(path: str | Path, package: str | None = None) -> str:
    """The key of a notebook's run: its bytes and ``package`` (:func:`_package_digest`,
    computed here when not given). Either changing means the notebook runs again."""
    h = hashlib.sha256(Path(path).read_bytes())
    h.update((package or _package_digest()).encode())
    return h.hexdigest()[:24]


def book_cache_dir() -> Path:
    """Where the book keeps its runs: ``MVA_BOOK_CACHE`` when set, else ``<cache>/book``
    (:func:`mva_tutorial.paths.cache_dir`)."""
    env = os.environ.get("MVA_BOOK_CACHE")
    return Path(env).expanduser() if env else cache_dir() / "book"


def execute_notebook(path: Path, timeout: int = 1800, kernel_name: str = "python3",
                     progress: bool = True):
    """Run the notebook at ``path`` in a fresh kernel; return ``(nb, seconds, error or None)``.

    The working directory is the notebook's folder. A cell that raises stops the run; the
    notebook comes back with the outputs up to that cell and the error's text.
    """
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError
    from tqdm.auto import tqdm

    nb = nbformat.read(path, as_version=4)
    n_code = sum(c.cell_type == "code" for c in nb.cells)
    bar = tqdm(total=n_code, desc=path.stem[:28], unit="cell", disable=not progress_on(progress))
    client = NotebookClient(nb, timeout=timeout, kernel_name=kernel_name,
                            resources={"metadata": {"path": str(path.parent)}},
                            on_cell_executed=lambda **kw: bar.update(1))
    t0, error = time.monotonic(), None
    try:
        client.execute()
    except CellExecutionError as e:
        error = str(e)
    finally:
        bar.close()
    return nb, time.monotonic() - t0, error


def cached_run(path: Path, rerun: bool = False, timeout: int = 1800, progress: bool = True,
               package: str | None = None):
    """``(nb, seconds, error, cached)``: the notebook's run from the cache when its key
    (:func:`cache_key`; ``package``, the build's one :func:`_package_digest`) is there, else a
    fresh run, kept in the cache when it ran clean."""
    import nbformat

    folder = book_cache_dir()
    key = cache_key(path, package)
    nb_file, meta_file = folder / f"{path.stem}-{key}.ipynb", folder / f"{path.stem}-{key}.json"
    if not rerun and nb_file.exists() and meta_file.exists():
        try:
            meta = json.loads(meta_file.read_text())
            return nbformat.read(nb_file, as_version=4), float(meta["seconds"]), None, True
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry: run again and replace it
    nb, seconds, error = execute_notebook(path, timeout=timeout, progress=progress)
    if error is None:
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob(f"{path.stem}-*"):  # one entry a notebook
            old.unlink(missing_ok=True)
        atomic_write_text(nb_file, nbformat.writes(nb))
        atomic_write_text(meta_file, json.dumps({"seconds": seconds, "source": str(path)}))
    return nb, seconds, error, False


def build(out: str | Path, notebooks: str | None = None, timeout: int = 1800,
          progress: bool = True, instructor: bool = False, rerun: bool = False,
          source: str | Path | None = None) -> list[Page]:
    """Execute (or take from the cache) the selected notebooks and write ``out/<stem>.html``,
    ``out/index.html`` and ``out/_static``. ``instructor`` keeps the solutions in the pages."""
    import nbformat

    from . import book_pages

    t0 = time.monotonic()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = select_notebooks(notebooks, source)
    book_pages.copy_static(out)
    package = _package_digest()  # once a build: the source and checkpoints are hashed once
    runs, pages = [], []
    for path in paths:
        nb, seconds, error, cached = cached_run(path, rerun, timeout, progress, package)
        title = _title(nb) or path.stem
        pages.append(Page(path.stem, title, summary(nbformat.read(path, as_version=4)),
                          seconds, error, cached))
        runs.append(nb)
        state = "stopped with an error" if error else ("cached" if cached else "ran")
        print(f"{path.name}: {state}, {seconds:.0f} s", flush=True)
    entries = [book_pages.nav_entry(p.stem, p.title) for p in pages]
    for i, (page, nb) in enumerate(zip(pages, runs)):
        if not instructor:
            nb, _ = book_pages.public_view(nb, page.stem)
        atomic_write_text(out / page.href, book_pages.page_html(nb, page.title, entries, i))
    atomic_write_text(out / "index.html", book_pages.index_html(pages, instructor))
    kind = "instructor" if instructor else "public"
    print(f"wrote {out / 'index.html'} ({len(pages)} notebooks, the {kind} build) in "
          f"{time.monotonic() - t0:.1f} s")
    return pages


def main_from_args(args) -> int:
    """The ``book`` subcommand: 0 when every notebook ran, 1 when one stopped, 2 on bad input.
    ``args`` are the options of :func:`mva_tutorial.__main__.add_book_arguments`."""
    try:
        select_notebooks(args.notebooks)
    except (ValueError, FileNotFoundError) as e:
        print(f"book: {e}", file=sys.stderr)
        return 2
    try:
        pages = build(args.out, args.notebooks, timeout=args.timeout, progress=not args.quiet,
                      instructor=args.instructor, rerun=args.rerun)
    except (OSError, ModuleNotFoundError) as e:  # a full disk, an unwritable --out, no extra
        print(f"book: error: {e}", file=sys.stderr)
        return 2
    failed = [p.stem for p in pages if p.error]
    if failed:
        print(f"notebooks that stopped with an error: {', '.join(failed)}")
        return 1
    return 0


def main(out: str, notebooks: str | None = None, timeout: int = 1800,
         instructor: bool = False, rerun: bool = False, quiet: bool = False) -> int:
    """:func:`main_from_args` with the options as arguments."""
    import argparse

    return main_from_args(argparse.Namespace(out=out, notebooks=notebooks, timeout=timeout,
                                             instructor=instructor, rerun=rerun, quiet=quiet))
