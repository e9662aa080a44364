"""The package as a user installs it: metadata that agrees with environment.txt, the Binder
files, and a wheel that works from outside the checkout.

The wheel test builds the wheel from this checkout (no build isolation: nothing is downloaded),
installs it into a fresh venv that reuses the test environment's installed packages (a ``.pth``
line; ``pip install --no-deps --no-index``), and from a folder outside the checkout runs
``mva-tutorial status``, loads every shipped checkpoint, copies the notebooks out, evaluates
one object and runs ``pip check``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement

REPO = Path(__file__).resolve().parents[1]
SUBCOMMANDS = ("status", "selfcheck", "reproduce", "train", "evaluate", "data", "assignments",
               "types", "book", "notebooks")


def _requirements(path: Path) -> dict[str, Requirement]:
    reqs = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line and not line.startswith("-"):
            r = Requirement(line)
            reqs[r.name.lower().replace("_", "-")] = r
    return reqs


def _pyproject_requirements() -> dict[str, Requirement]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    lines = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        lines += [x for x in extra if not x.startswith("mva_tutorial")]
    return {Requirement(x).name.lower().replace("_", "-"): Requirement(x) for x in lines}


def test_pyproject_and_environment_txt_pin_the_same_versions():
    declared = _pyproject_requirements()
    for file in ("environment.txt", "requirements-test.txt"):
        for name, req in _requirements(REPO / file).items():
            assert name in declared, f"{file} installs {name}, which pyproject.toml does not name"
            assert req.specifier == declared[name].specifier, (
                f"{name}: {file} says {req.specifier}, pyproject.toml {declared[name].specifier}")
    core = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    env = _requirements(REPO / "environment.txt")
    assert all(Requirement(x).name.lower().replace("_", "-") in env for x in core)


def test_the_readme_and_environment_txt_say_how_to_get_the_cpu_torch():
    line = "pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu"
    assert line in (REPO / "README.md").read_text()
    assert line in (REPO / "environment.txt").read_text()


def test_binder_files_name_the_same_pins():
    binder = REPO / "binder"
    env = _requirements(REPO / "environment.txt")
    reqs = _requirements(binder / "requirements.txt")
    assert set(reqs) >= {"torch", "pyrender", "trimesh", "jupyterlab"}
    for name, req in reqs.items():
        assert name in env and req.specifier == env[name].specifier, name
    apt = (binder / "apt.txt").read_text().split()
    assert {"libegl1", "libegl-mesa0", "libgl1-mesa-dri"} <= set(apt), apt
    post = (binder / "postBuild").read_text()
    assert os.access(binder / "postBuild", os.X_OK)
    assert "pip install" in post and "ensure_dataset" in post
    assert "PYOPENGL_PLATFORM=egl" in (binder / "start").read_text()


@pytest.mark.slow
def test_the_help_lists_every_subcommand():
    proc = subprocess.run([sys.executable, "-m", "mva_tutorial", "--help"], capture_output=True,
                          text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0
    for name in SUBCOMMANDS:
        assert re.search(rf"^\s+{name}\s", proc.stdout, re.M), name
    proc = subprocess.run([sys.executable, "-m", "mva_tutorial", "train", "--help"],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0 and "--method" in proc.stdout


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    """A fresh venv with the wheel of this checkout installed: ``(python, bin folder)``."""
    import shutil

    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy of what the build reads: its build/ folder lands there
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.running.jsonl", "*_last.pt", "*_best.pt",
                                    "*.overwrite*", "params_rank*")
    for name in ("mva_tutorial", "notebooks", "data_small/checkpoints"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                            "--no-build-isolation", "-q", "-w", str(tmp / "dist"), str(src)],
                           capture_output=True, text=True, timeout=600, cwd=tmp)
    assert build.returncode == 0, build.stderr[-3000:]
    wheels = list((tmp / "dist").glob("mva_tutorial-*.whl"))
    assert len(wheels) == 1, wheels
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], capture_output=True, text=True, check=True
                             ).stdout.strip()
    # the test environment's packages (and its pip), not its mva_tutorial: a path line in a
    # .pth does not run that folder's own .pth files, so the editable install stays out
    Path(purelib, "_test_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index",
                              "-q", str(wheels[0])], capture_output=True, text=True,
                             timeout=600)
    assert install.returncode == 0, install.stderr[-3000:]
    return python, venv / "bin"


def _run(cmd, cwd, **kw):
    env = {**os.environ, "PYOPENGL_PLATFORM": "egl", **kw.pop("env", {})}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900, env=env,
                          **kw)


@pytest.mark.slow
def test_the_wheel_works_from_outside_the_checkout(wheel_venv, tmp_path):
    from mva_tutorial import data

    python, bin_dir = wheel_venv
    where = _run([str(python), "-c", "import mva_tutorial, mva_tutorial.paths as p; "
                  "print(mva_tutorial.__file__); print(p.is_checkout())"], tmp_path)
    assert where.returncode == 0, where.stderr
    file, checkout = where.stdout.split()
    assert not file.startswith(str(REPO)) and checkout == "False", where.stdout

    # every data file of the package (the site's templates) is in the installed copy
    pkg = REPO / "mva_tutorial"
    ours = {str(f.relative_to(pkg)) for f in pkg.rglob("*")
            if f.is_file() and f.suffix not in (".py", ".pyc") and "bundled" not in f.parts}
    code = ("import pathlib, mva_tutorial as m; r = pathlib.Path(m.__file__).parent; "
            "print('\\n'.join(str(f.relative_to(r)) for f in r.rglob('*') if f.is_file()))")
    listed = _run([str(python), "-c", code], tmp_path)
    assert listed.returncode == 0, listed.stderr
    assert ours and ours <= set(listed.stdout.splitlines()), ours - set(listed.stdout.splitlines())

    status = _run([str(bin_dir / "mva-tutorial"), "status"], tmp_path)
    assert status.returncode == 0, status.stderr
    assert "ours.pt" in status.stdout and "r2n2.pt" in status.stdout

    from mva_tutorial.models.methods import METHODS

    load = _run([str(python), "-c", "from mva_tutorial.models.pretrained import load_pretrained\n"
                 f"for m in {sorted(METHODS)!r}: print(m, type(load_pretrained(m)).__name__)"],
                tmp_path)
    assert load.returncode == 0, load.stderr[-3000:]
    assert len(load.stdout.splitlines()) == len(METHODS)

    copied = _run([str(bin_dir / "mva-tutorial"), "notebooks", "--out", "nbs"], tmp_path)
    assert copied.returncode == 0, copied.stderr
    assert len(list((tmp_path / "nbs").glob("0*.ipynb"))) == len(list(
        (REPO / "notebooks").glob("0*.ipynb")))

    # one object of the test split, with the data the tests share (built here if absent)
    data.ensure_dataset("small", splits=("test",))
    cache = {"MVA_TUTORIAL_CACHE": os.environ.get("MVA_TUTORIAL_CACHE",
                                                  str(REPO / "data_small" / "cache"))}
    ev = _run([str(bin_dir / "mva-tutorial"), "evaluate", "--methods", "ours", "--views", "4",
               "--split", "test", "--limit", "1", "--out", "res", "--threads", "1"], tmp_path,
              env=cache)
    assert ev.returncode == 0, ev.stdout[-2000:] + ev.stderr[-3000:]
    assert (tmp_path / "res" / "iou.csv").is_file()

    check = _run([str(python), "-m", "pip", "check"], tmp_path)
    assert check.returncode == 0, check.stdout + check.stderr
