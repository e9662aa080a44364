"""``python -m mva_tutorial book``: the executed tutorial as a static site.

The site of notebook 01 is built once per test session (``book_site``, about two minutes on two
cores: the notebook runs in a fresh kernel); ``tests/test_browser.py`` opens the same site.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from mva_tutorial import book

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = "01_symmetry_closures_and_losses"


@pytest.fixture(scope="session")
def book_site(tmp_path_factory) -> Path:
    """``python -m mva_tutorial book --out <tmp> --notebooks 01``, run once: the site's folder."""
    out = tmp_path_factory.mktemp("book_site")
    proc = subprocess.run([sys.executable, "-m", "mva_tutorial", "book", "--out", str(out),
                           "--notebooks", "01"], cwd=REPO, capture_output=True, text=True,
                          timeout=1500)
    assert proc.returncode == 0, f"book failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return out


def test_book_writes_index_and_a_page_with_embedded_figures(book_site):
    index = book_site / "index.html"
    page = book_site / f"{NOTEBOOK}.html"
    assert index.exists() and page.exists(), sorted(p.name for p in book_site.iterdir())
    text = page.read_text()
    n_png = text.count("data:image/png;base64,")
    assert n_png >= 1, "the page of notebook 01 has no embedded PNG figure"
    # No figure is a link to a file beside the page: every <img> is embedded.
    srcs = re.findall(r'<img[^>]+src="([^"]+)"', text)
    assert srcs and all(s.startswith("data:") for s in srcs), [s[:60] for s in srcs]
    assert "Traceback" not in text
    home = index.read_text()
    assert f'href="{NOTEBOOK}.html"' in home
    assert 'id="pipeline"' in home and "data:image/png;base64," in home
    assert "02_nocs_rendering.html" not in home  # only the notebooks asked for


def test_select_notebooks_by_number():
    all_paths = book.select_notebooks()
    assert [p.name[:2] for p in all_paths] == sorted(p.name[:2] for p in all_paths)
    picked = book.select_notebooks("03,1")
    assert [p.name[:2] for p in picked] == ["03", "01"]
    with pytest.raises(ValueError, match="no notebook numbered 99"):
        book.select_notebooks("99")


def test_index_lists_pages_and_marks_a_failed_one():
    pages = [book.Page("01_a", "Closures", "symmetry `closure`", 12.0),
             book.Page("02_b", "NOCS", "", 3.0, error="boom")]
    html = book.index_html(pages)
    assert 'href="01_a.html"' in html and "<code>closure</code>" in html
    assert "ran in 12 s" in html and "stopped with an error" in html


def test_pipes_inside_inline_math_do_not_split_a_table():
    src = "| type | $|g(x)|$ |\n|---|---|\n| a | $x$ |\n\n$$|y|$$ and \\$5"
    out = book._pipes_in_math(src)
    assert "$\\vert g(x)\\vert $" in out
    assert out.count("|") == src.count("|") - 2  # only the two inside $...$
    assert "$$|y|$$" in out and "\\$5" in out


def test_book_subcommand_needs_out_and_rejects_an_unknown_notebook(tmp_path, capsys):
    from mva_tutorial import __main__ as M

    with pytest.raises(SystemExit) as e:
        M.main(["book"])
    assert e.value.code == 2
    assert M.main(["book", "--out", str(tmp_path / "site"), "--notebooks", "99"]) == 2
    assert "no notebook numbered 99" in capsys.readouterr().err
    assert not (tmp_path / "site").exists()


def _widget_notebook():
    import nbformat

    png = "iVBORw0KGgo="  # any base64 text: only carried over
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("explorer()")
    cell.outputs = [nbformat.v4.new_output(
        "display_data", data={"text/plain": "VBox(...)", book.WIDGET_VIEW: {
            "model_id": "box", "version_major": 2, "version_minor": 0}})]
    nb.cells = [cell]
    state = {
        "box": {"model_name": "VBoxModel", "state": {"children": ["IPY_MODEL_row",
                                                                  "IPY_MODEL_label",
                                                                  "IPY_MODEL_out"]}},
        "row": {"model_name": "HBoxModel", "state": {"children": ["IPY_MODEL_slider"]}},
        "slider": {"model_name": "IntSliderModel", "state": {"description": "views", "value": 4}},
        "label": {"model_name": "LabelModel", "state": {"value": "coverage: 63 %"}},
        "out": {"model_name": "OutputModel", "state": {"outputs": [
            {"output_type": "display_data", "metadata": {},
             "data": {"image/png": png, "text/plain": "<Figure>"}}]}},
    }
    nb.metadata["widgets"] = {book.WIDGET_STATE: {"state": state, "version_major": 2,
                                                  "version_minor": 0}}
    return nb


def test_widgets_become_their_values_and_figures():
    nb = _widget_notebook()
    assert book.static_widgets(nb) == 1
    outs = nb.cells[0].outputs
    assert outs[0].output_type == "stream" and "views: 4 | coverage: 63 %" in outs[0].text
    assert outs[1].data["image/png"] == "iVBORw0KGgo="
    assert "widgets" not in nb.metadata
    page = book.notebook_html(_widget_notebook(), "w")
    assert "data:image/png;base64,iVBORw0KGgo=" in page and "views: 4" in page


def test_a_full_disk_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    import nbformat
    from _full_disk import full_tmpfs, last_line

    from mva_tutorial import book

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# A page\n" + "x" * 9000)])
    monkeypatch.setattr(book, "execute_notebook", lambda path, **kw: (nb, 0.1, None))
    with full_tmpfs(tmp_path) as full:
        code = book.main(str(full / "site"), "01")
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err
        assert f"error: no space left on {full} while writing {full / 'site'}/" in \
            last_line(err), last_line(err)
