"""``mva-tutorial book``: the executed tutorial as a static site that reads offline.

The site of notebook 01 is built once per test session (``book_site``, about two minutes on two
cores: the notebook runs in a fresh kernel, into a cache of its own); ``tests/test_browser.py``
opens the same site. The tests of the pages themselves (the public view, the navigation, the
cache) use small notebooks written here.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from mva_tutorial.publish import book, book_pages

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = "01_symmetry_closures_and_losses"


def _text(page: str) -> str:
    """A page's text as a reader sees it: tags (pygments' spans among them) removed."""
    import html as html_lib

    return html_lib.unescape(re.sub(r"<[^>]+>", "", page))


SOLUTION_WORDS = ("BEGIN SOLUTION", "END SOLUTION", "BEGIN HIDDEN TESTS", "Rubric")


@pytest.fixture(scope="session")
def book_site(tmp_path_factory) -> Path:
    """``python -m mva_tutorial book --out <tmp> --notebooks 01``, run once, then built again
    with nothing changed (from the cache: ``book_rebuild_seconds``): the site's folder."""
    import os

    out = tmp_path_factory.mktemp("book_site")
    env = {**os.environ, "MVA_TUTORIAL_CACHE": os.environ.get(
        "MVA_TUTORIAL_CACHE", str(REPO / "data_small" / "cache"))}
    book_cache = tmp_path_factory.mktemp("book_cache")  # the book's runs: this session's own
    env["MVA_BOOK_CACHE"] = str(book_cache)
    cmd = [sys.executable, "-m", "mva_tutorial", "book", "--out", str(out), "--notebooks", "01"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1500, env=env)
    assert proc.returncode == 0, f"book failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    again = subprocess.run(cmd + ["--quiet"], cwd=REPO, capture_output=True, text=True,
                           timeout=600, env=env)
    book_site_info["rebuild_stdout"] = again.stdout
    assert again.returncode == 0, again.stderr[-3000:]
    return out


book_site_info: dict = {}

@pytest.mark.slow  # the site of notebook 01, executed: 20 s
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


@pytest.mark.slow  # the site of notebook 01, executed: 20 s
def test_the_public_site_has_no_solution_and_reads_offline(book_site):
    from mva_tutorial.course.markers import BEGIN, END
    from mva_tutorial.publish.notebook_files import select_notebooks

    text = (book_site / f"{NOTEBOOK}.html").read_text()
    for word in SOLUTION_WORDS:
        assert word not in _text(text), word
    assert "raise NotImplementedError()" in _text(text)  # the exercises as the student sees them
    # every line of every master solution region is absent (the short, generic ones aside)
    import nbformat

    master = nbformat.read(select_notebooks("01")[0], as_version=4)
    solution_lines = set()
    for cell in master.cells:
        inside = False
        for line in cell.source.splitlines():
            if line.strip() == BEGIN:
                inside = True
            elif line.strip() == END:
                inside = False
            elif inside and len(line.strip()) > 30:
                solution_lines.add(line.strip())
    assert len(solution_lines) >= 5
    plain = _text(text)
    leaked = [line for line in solution_lines if line in plain]
    assert not leaked, leaked[:3]
    # nothing from a CDN: MathJax is the site's own copy
    assert "cdnjs" not in text and "unpkg" not in text and "cdn.jsdelivr" not in text
    assert '_static/mathjax/MathJax.js?config=' in text
    assert (book_site / "_static" / "mathjax" / "MathJax.js").is_file()
    assert 'href="index.html"' in text and 'rel="index"' in text


@pytest.mark.slow  # the site of notebook 01, executed: 20 s
def test_an_unchanged_rebuild_comes_from_the_cache(book_site):
    """Every notebook of the second build is taken from the cache, none executed (its time is
    a measurement, docs/performance.md, not an assertion)."""
    out = book_site_info["rebuild_stdout"]
    assert ": cached," in out and ": ran," not in out, out


def _exercise_notebook():
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.metadata["mva_tutorial"] = {"summary": "closures and $|g|$"}
    solution = nbformat.v4.new_code_cell("def f(x):\n    ### BEGIN SOLUTION\n    return x + 41\n"
                                         "    ### END SOLUTION\nprint(f(1))")
    solution.metadata["nbgrader"] = {"solution": True, "grade_id": "f"}
    solution.outputs = [nbformat.v4.new_output("stream", name="stdout", text="42\n")]
    check = nbformat.v4.new_code_cell("assert f(1) == 42\n### BEGIN HIDDEN TESTS\n"
                                      "assert f(2) == 43\n### END HIDDEN TESTS")
    answer = nbformat.v4.new_markdown_cell("Why?\n\n### BEGIN SOLUTION\nBecause. **Rubric** "
                                           "(1 point).\n### END SOLUTION")
    nb.cells = [nbformat.v4.new_markdown_cell("# 01 · A title\n\nSee $L_c$."), solution,
                check, answer]
    return nb


def test_public_view_keeps_outputs_and_drops_solutions():
    nb = _exercise_notebook()
    public, taken = book_pages.public_view(nb, "x")
    assert taken == 3
    assert "return x + 41" not in public.cells[1].source
    assert "raise NotImplementedError()" in public.cells[1].source
    assert public.cells[1].outputs[0].text == "42\n"  # the master's output stays
    assert "f(2) == 43" not in public.cells[2].source and "f(1) == 42" in public.cells[2].source
    assert "Rubric" not in public.cells[3].source and "YOUR ANSWER HERE" in public.cells[3].source
    assert "return x + 41" in nb.cells[1].source  # the master is not changed


def test_every_page_links_index_previous_and_next():
    nb = _exercise_notebook()
    entries = [book_pages.nav_entry(s, t) for s, t in
               (("01_a", "One"), ("02_b", "Two"), ("03_c", "Three"))]
    first = book_pages.page_html(nb, "One", entries, 0)
    middle = book_pages.page_html(nb, "Two", entries, 1)
    last = book_pages.page_html(nb, "Three", entries, 2)
    for page in (first, middle, last):
        assert page.count('href="index.html"') == 2  # top and bottom bars
        assert all(f'href="{e["href"]}"' in page or f'<strong>{e["title"]}' in page
                   for e in entries)
        assert "require.js" not in page and "cdnjs" not in page
    assert 'rel="prev"' not in first and 'href="02_b.html" rel="next"' in first
    assert 'href="01_a.html" rel="prev"' in middle and 'href="03_c.html" rel="next"' in middle
    assert 'href="02_b.html" rel="prev"' in last and 'rel="next"' not in last


def test_the_cache_runs_a_notebook_once_until_it_or_the_package_changes(tmp_path, monkeypatch):
    import nbformat

    monkeypatch.setenv("MVA_BOOK_CACHE", str(tmp_path / "cache"))
    runs = []

    def fake_run(path, **kw):
        runs.append(path.name)
        return nbformat.read(path, as_version=4), 1.5, None

    monkeypatch.setattr(book, "execute_notebook", fake_run)
    src = tmp_path / "nbs"
    src.mkdir()
    nbformat.write(_exercise_notebook(), src / "01_a.ipynb")
    pages = book.build(tmp_path / "site", source=src, progress=False)
    assert runs == ["01_a.ipynb"] and not pages[0].cached
    pages = book.build(tmp_path / "site", source=src, progress=False)
    assert runs == ["01_a.ipynb"] and pages[0].cached and pages[0].seconds == 1.5
    nb = _exercise_notebook()
    nb.cells[0].source += " Changed."
    nbformat.write(nb, src / "01_a.ipynb")
    book.build(tmp_path / "site", source=src, progress=False)
    assert runs == ["01_a.ipynb"] * 2  # the notebook changed: it ran again
    monkeypatch.setattr(book, "_package_digest", lambda: "another package")
    book.build(tmp_path / "site", source=src, progress=False)
    assert runs == ["01_a.ipynb"] * 3  # the package changed: it ran again
    book.build(tmp_path / "site", source=src, progress=False, rerun=True)
    assert runs == ["01_a.ipynb"] * 4
    assert len(list((tmp_path / "cache").glob("01_a-*.ipynb"))) == 1  # one entry a notebook
    home = (tmp_path / "site" / "index.html").read_text()
    assert "(cached)" not in home and "closures and" in home
    page = _text((tmp_path / "site" / "01_a.html").read_text())
    assert "return x + 41" not in page and "42" in page and "NotImplementedError" in page
    book.build(tmp_path / "site_i", source=src, progress=False, instructor=True)
    assert "return x + 41" in _text((tmp_path / "site_i" / "01_a.html").read_text())
    assert "Instructor build" in (tmp_path / "site_i" / "index.html").read_text()


def test_a_failed_run_is_not_cached(tmp_path, monkeypatch):
    import nbformat

    monkeypatch.setenv("MVA_BOOK_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(book, "execute_notebook", lambda path, **kw: (
        nbformat.read(path, as_version=4), 0.2, "boom"))
    src = tmp_path / "nbs"
    src.mkdir()
    nbformat.write(_exercise_notebook(), src / "01_a.ipynb")
    pages = book.build(tmp_path / "site", source=src, progress=False)
    assert pages[0].error == "boom" and not list((tmp_path / "cache").glob("*"))
    assert "stopped with an error" in (tmp_path / "site" / "index.html").read_text()


def test_each_notebook_summary_is_the_readme_row():
    import nbformat

    readme = (REPO / "README.md").read_text()
    rows = dict(re.findall(r"^\| `(\d\d_[A-Za-z0-9_]+)` \| (.+?) \|$", readme, re.M))
    for path in book.select_notebooks():
        assert book.summary(nbformat.read(path, as_version=4)) == rows[path.stem], path.name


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
    html = book_pages.index_html(pages)
    assert 'href="01_a.html"' in html and "<code>closure</code>" in html
    assert "ran in 12 s" in html and "stopped with an error" in html


def test_pipes_inside_inline_math_do_not_split_a_table():
    src = "| type | $|g(x)|$ |\n|---|---|\n| a | $x$ |\n\n$$|y|$$ and \\$5"
    out = book_pages.pipes_in_math(src)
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
        "display_data", data={"text/plain": "VBox(...)", book_pages.WIDGET_VIEW: {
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
    nb.metadata["widgets"] = {book_pages.WIDGET_STATE: {"state": state, "version_major": 2,
                                                  "version_minor": 0}}
    return nb


def test_widgets_become_their_values_and_figures():
    nb = _widget_notebook()
    assert book_pages.static_widgets(nb) == 1
    outs = nb.cells[0].outputs
    assert outs[0].output_type == "stream" and "views: 4 | coverage: 63 %" in outs[0].text
    assert outs[1].data["image/png"] == "iVBORw0KGgo="
    assert "widgets" not in nb.metadata
    page = book_pages.page_html(_widget_notebook(), "w", [book_pages.nav_entry("01_w", "w")], 0)
    assert "data:image/png;base64,iVBORw0KGgo=" in page and "views: 4" in page


def test_a_full_disk_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    import nbformat
    from _full_disk import full_tmpfs, last_line

    from mva_tutorial.publish import book

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# A page\n" + "x" * 9000)])
    monkeypatch.setattr(book, "execute_notebook", lambda path, **kw: (nb, 0.1, None))
    monkeypatch.setenv("MVA_BOOK_CACHE", str(tmp_path / "cache"))
    with full_tmpfs(tmp_path) as full:
        code = book.main(str(full / "site"), "01")
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err
        assert f"error: no space left on {full} while writing {full / 'site'}/" in \
            last_line(err), last_line(err)
