"""--quiet and TQDM_DISABLE: one switch for every progress bar (mva_tutorial.progress)."""

import argparse

from mva_tutorial import progress


def test_quiet_sets_the_switch_that_workers_inherit(monkeypatch):
    monkeypatch.delenv(progress.ENV, raising=False)
    assert progress.progress_on() and not progress.progress_on(False)
    p = argparse.ArgumentParser()
    progress.add_quiet_argument(p)
    assert p.parse_args([]).quiet is False and progress.progress_on()
    assert p.parse_args(["--quiet"]).quiet is True
    import os

    assert os.environ[progress.ENV] == "1" and not progress.progress_on()
    monkeypatch.setenv(progress.ENV, "0")
    assert progress.progress_on()


def _square(x):
    return {"x": x * x}


def test_the_dataset_builds_bar_obeys_the_switch(monkeypatch, capsys):
    """tqdm reads TQDM_DISABLE when it is imported; the package's bars ask progress_on when
    they are made, so --quiet after the import still silences them."""
    from mva_tutorial.data.procedural import run_jobs

    monkeypatch.delenv(progress.ENV, raising=False)
    assert run_jobs(_square, [1, 2, 3], 1, "squares") == [{"x": 1}, {"x": 4}, {"x": 9}]
    assert "squares" in capsys.readouterr().err
    monkeypatch.setenv(progress.ENV, "1")
    run_jobs(_square, [1, 2, 3], 1, "squares")
    assert "squares" not in capsys.readouterr().err
