"""The commands' one error report (mva_tutorial.user_errors.run_command)."""

from __future__ import annotations

import pytest

from mva_tutorial.files import DiskFullError
from mva_tutorial.user_errors import run_command


def test_a_users_error_is_one_line_and_status_2(capsys, tmp_path):
    def full():
        raise DiskFullError(tmp_path / "out.csv")

    assert run_command("mva-tutorial demo", full) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mva-tutorial demo: error: no space left on ")


def test_a_bug_keeps_its_traceback():
    def bug():
        raise KeyError("not a user's error")

    with pytest.raises(KeyError):
        run_command("mva-tutorial demo", bug)


def test_the_jobs_status_passes_through():
    assert run_command("mva-tutorial demo", lambda a, b: a + b, 1, 2) == 3
