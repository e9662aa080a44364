"""Where things live: the repository, the git-ignored data cache, the shipped checkpoints.

Two layouts, one set of functions. In the package's own checkout (``pip install -e .``) the
master notebooks are ``notebooks/`` and the shipped checkpoints ``data_small/checkpoints``. In
a wheel install the build has copied both into the package, under ``mva_tutorial/bundled/``
(``setup.py``); :func:`is_checkout` tells them apart, and ``mva-tutorial notebooks --out DIR``
copies the notebooks out to work in.

Environment variables
---------------------
``MVA_TUTORIAL_CACHE``
    Folder for built datasets (default: ``<repo>/data_small/cache``, git-ignored; when the
    package is not installed from a clone, ``~/.cache/mva_tutorial``). Point several clones
    or CI jobs at one folder to build the data once.
``MVA_TUTORIAL_QUICK``
    When set to ``1``, notebooks shorten their live training loops (used by CI). Nothing else
    differs between CI and a user's run.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent
BUNDLE_DIR = PACKAGE_DIR / "bundled"  # a wheel's notebooks and checkpoints (setup.py)


def is_checkout() -> bool:
    """True when the package runs from its own source tree (a clone, an editable install),
    False when it is installed from a wheel."""
    return (REPO_ROOT / "pyproject.toml").exists() and (REPO_ROOT / "notebooks").is_dir()


def data_small_dir() -> Path:
    """The checkout's committed ``data_small/`` folder (the shipped checkpoints)."""
    return REPO_ROOT / "data_small"


def cache_dir() -> Path:
    """The git-ignored folder for built data; ``MVA_TUTORIAL_CACHE`` moves it."""
    env = os.environ.get("MVA_TUTORIAL_CACHE")
    if env:
        return Path(env).expanduser().resolve()
    if is_checkout():
        return data_small_dir() / "cache"
    return Path.home() / ".cache" / "mva_tutorial"


def checkpoint_dir() -> Path:
    """Where the shipped checkpoints live: the checkout's ``data_small/checkpoints``, or the
    wheel's copy of it (``mva_tutorial/bundled/checkpoints``)."""
    if is_checkout():
        return data_small_dir() / "checkpoints"
    return BUNDLE_DIR / "checkpoints"


def notebook_dir() -> Path:
    """Where the master notebooks ``NN_*.ipynb`` live: the checkout's ``notebooks/``, or the
    wheel's copy of it (``mva_tutorial/bundled/notebooks``)."""
    if is_checkout():
        return REPO_ROOT / "notebooks"
    return BUNDLE_DIR / "notebooks"


def quick_mode() -> bool:
    """True when ``MVA_TUTORIAL_QUICK=1``: notebooks shorten live training loops."""
    return os.environ.get("MVA_TUTORIAL_QUICK", "0") not in ("", "0", "false", "False")


def source_commit() -> str | None:
    """The git commit of the package's checkout (``git rev-parse HEAD`` in :data:`REPO_ROOT`,
    with ``-dirty`` when the code differs from it: the package, ``benchmarks/``,
    ``experiments/`` and the install files, not the data or checkpoints), or None outside the
    package's own checkout: the training log records it, so a shipped checkpoint names the code
    that trained it."""
    import subprocess

    if not is_checkout():
        return None
    code = ["mva_tutorial", "benchmarks", "experiments", "pyproject.toml", "environment.txt"]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", *code], cwd=REPO_ROOT,
                               capture_output=True, timeout=10).returncode != 0
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("-dirty" if dirty else "")


def shown_path(path: str | os.PathLike | None) -> str:
    """``path`` as the results files print it: relative to :data:`REPO_ROOT` when inside the
    package's checkout (no machine's absolute path in a shipped table), else as given.

    >>> shown_path(REPO_ROOT / "data_small" / "checkpoints")
    'data_small/checkpoints'
    """
    if path is None:
        return "-"
    try:
        return Path(path).resolve().relative_to(REPO_ROOT.resolve()).as_posix()
    except ValueError:
        return str(path)
