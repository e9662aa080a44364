"""``mva-tutorial notebooks --out DIR``: the notebooks copied out, never over a student's work."""

from __future__ import annotations

import nbformat
import pytest

from mva_tutorial.course.markers import BEGIN, BEGIN_HIDDEN
from mva_tutorial.paths import notebook_dir
from mva_tutorial.publish import notebook_files


def test_the_complete_notebooks_are_the_masters(tmp_path):
    written = notebook_files.copy_notebooks(tmp_path / "nbs")
    masters = sorted(notebook_dir().glob("[0-9][0-9]_*.ipynb"))
    assert [p.name for p in written] == [p.name for p in masters]
    for path, master in zip(written, masters):
        assert nbformat.read(path, as_version=4) == nbformat.read(master, as_version=4)


def test_student_copies_have_no_solution(tmp_path):
    written = notebook_files.copy_notebooks(tmp_path, "01,03", student=True)
    assert [p.name[:2] for p in written] == ["01", "03"]
    for path in written:
        text = path.read_text()
        assert BEGIN not in text and BEGIN_HIDDEN not in text
        assert "raise NotImplementedError()" in text


def test_a_students_work_is_never_replaced_without_overwrite(tmp_path, capsys):
    (tmp_path / "01_symmetry_closures_and_losses.ipynb").write_text("my work")
    code = notebook_files.main(["--out", str(tmp_path), "--notebooks", "01,02"])
    err = capsys.readouterr().err
    assert code == 2 and "01_symmetry_closures_and_losses.ipynb" in err and "--overwrite" in err
    assert (tmp_path / "01_symmetry_closures_and_losses.ipynb").read_text() == "my work"
    assert not (tmp_path / "02_nocs_rendering.ipynb").exists()  # nothing written at all
    assert notebook_files.main(["--out", str(tmp_path), "--notebooks", "01", "--overwrite"]) == 0
    assert (tmp_path / "01_symmetry_closures_and_losses.ipynb").read_text() != "my work"


def test_bad_input_is_one_line(tmp_path, capsys):
    assert notebook_files.main(["--out", str(tmp_path), "--notebooks", "42"]) == 2
    assert "no notebook numbered 42" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert notebook_files.main(["--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match="no notebooks"):
        notebook_files.select_notebooks(None, tmp_path / "empty")
