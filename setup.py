"""The build's one step beyond pyproject.toml: the wheel bundles the tutorial's files.

A wheel carries the package alone unless told otherwise; the tutorial also needs its master
notebooks (``notebooks/*.ipynb``) and the shipped checkpoints with their training logs
(``data_small/checkpoints``). This ``build_py`` copies them into the built package as
``mva_tutorial/bundled/notebooks`` and ``mva_tutorial/bundled/checkpoints``, where
:mod:`mva_tutorial.paths` finds them when the package is not a checkout. An editable install
(``pip install -e .``) reads them from the checkout and copies nothing.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
BUNDLE = {  # folder in the wheel (under mva_tutorial/bundled) -> (source folder, patterns)
    "notebooks": ("notebooks", ("[0-9][0-9]_*.ipynb",)),
    "checkpoints": ("data_small/checkpoints", ("*.pt", "*_log.jsonl", "*.json")),
}


def _run_state_file(name: str) -> bool:
    """A file of a run in progress or of its resume state (git-ignored), never shipped."""
    return (".overwrite" in name or ".running." in name or name.endswith(("_last.pt", "_best.pt"))
            or name.startswith("params_rank"))


class BuildWithBundle(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        for name, (source, patterns) in BUNDLE.items():
            src, dst = ROOT / source, Path(self.build_lib) / "mva_tutorial" / "bundled" / name
            if dst.exists():
                shutil.rmtree(dst)
            for pattern in patterns:
                for path in sorted(src.rglob(pattern)):
                    if path.is_file() and not _run_state_file(path.name):
                        target = dst / path.relative_to(src)
                        target.parent.mkdir(parents=True, exist_ok=True)
                        shutil.copy2(path, target)


setup(cmdclass={"build_py": BuildWithBundle})
