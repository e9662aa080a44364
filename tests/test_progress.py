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
