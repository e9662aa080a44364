"""The pages of ``mva-tutorial book``: an executed notebook as HTML that reads offline.

:mod:`mva_tutorial.publish.book` runs the notebooks; this module turns each run into a page:

- :func:`public_view`: what a student's copy shows (every solution region replaced by the stub,
  every hidden-test region removed, as :func:`mva_tutorial.course.assignments.make_student_notebook`
  does), but with the outputs of the complete notebook's run. The public site is built from it;
  ``--instructor`` shows the masters as they are.
- :func:`static_widgets`: a widget needs a kernel to redraw, so the page shows what it showed
  when the notebook ran.
- :func:`page_html`: nbconvert's ``HTMLExporter`` with the package's template
  (``book_templates/mva_page``, JupyterLab's look plus a navigation bar), every image embedded,
  MathJax loaded from the site's own ``_static/mathjax`` (:func:`copy_static`): formulas are
  typeset with no network.
- :func:`index_html`: the front page, from ``book_templates/site_index.html.j2``.
"""

from __future__ import annotations

import base64
import copy
import io
import re
import shutil
from pathlib import Path

from ..course.markers import strip_hidden_tests, strip_solution
from ..files import DiskFullError, atomic_write_text, disk_full

TEMPLATES = Path(__file__).resolve().parent / "book_templates"
STATIC = "_static"  # the site's folder of shared files: site.css and mathjax/
MATHJAX_CONFIG = "TeX-AMS-MML_HTMLorMML-full,Safe"  # shipped by jupyter-server-mathjax
SITE_TITLE = "mva_tutorial"


def mathjax_source() -> Path:
    """The folder of MathJax's files (``MathJax.js`` at its top), from the
    ``jupyter-server-mathjax`` package; ``ModuleNotFoundError`` naming the extra otherwise."""
    try:
        import jupyter_server_mathjax
    except ImportError as e:
        raise ModuleNotFoundError("the book needs MathJax from the jupyter-server-mathjax "
                                  "package: pip install 'mva_tutorial[book]'") from e
    return Path(jupyter_server_mathjax.__file__).resolve().parent / "static"


def copy_static(out: str | Path) -> Path:
    """Copy ``site.css`` and MathJax into ``out/_static`` (MathJax once: an existing copy of
    the same size is kept). Returns the folder."""
    static = Path(out) / STATIC
    src, dst = mathjax_source(), static / "mathjax"
    atomic_write_text(static / "site.css", (TEMPLATES / "site.css").read_text())
    if not (dst / "MathJax.js").exists() or (dst / "MathJax.js").stat().st_size != (
            src / "MathJax.js").stat().st_size:
        tmp = static / "mathjax.partial"
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            shutil.copytree(src, tmp)
        except OSError as e:
            shutil.rmtree(tmp, ignore_errors=True)
            if disk_full(tmp, e):
                raise DiskFullError(tmp) from e
            raise
        shutil.rmtree(dst, ignore_errors=True)
        tmp.rename(dst)  # whole or not at all
    return static


def mathjax_url() -> str:
    """MathJax's script as the pages load it, relative to the site's folder."""
    return f"{STATIC}/mathjax/MathJax.js?config={MATHJAX_CONFIG}"


def public_view(nb, name: str = "notebook") -> tuple[object, int]:
    """``nb`` (an executed master) as the public site shows it: a new notebook whose sources
    are the student version's and whose outputs are the master's. Returns ``(notebook,
    regions taken out)``; ``nb`` is not changed."""
    nb = copy.deepcopy(nb)
    taken = 0
    for i, cell in enumerate(nb.cells):
        where = f"{name}, cell {i}"
        src, n_solution = strip_solution(cell.source, cell.cell_type, where)
        n_hidden = 0
        if cell.cell_type == "code":
            src, n_hidden = strip_hidden_tests(src, where)
        if n_solution or n_hidden:
            cell.source, taken = src, taken + n_solution + n_hidden
    return nb, taken


WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"


def static_widgets(nb) -> int:
    """Replace each widget output of ``nb`` by what it showed when the cell ran; in place.

    A static page has no kernel, so a slider cannot redraw anything; and the widget's own
    JavaScript comes from a CDN. Instead, the page shows the widget's controls as one line of
    text (e.g. ``views: 4 | surface seen: 63 %``) and, as ordinary outputs, the figures its
    ``Output`` widgets held. Returns the number of widget outputs replaced.
    """
    import nbformat

    state = nb.metadata.get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})

    def walk(model_id, seen, texts, outputs):
        if model_id in seen or model_id not in state:
            return
        seen.add(model_id)
        model = state[model_id]
        st, name = model.get("state", {}), model.get("model_name", "")
        if name == "OutputModel":
            outputs.extend(st.get("outputs", []))
        elif name == "LabelModel" and st.get("value"):
            texts.append(str(st["value"]))
        elif "value" in st and name.endswith(("SliderModel", "CheckboxModel", "DropdownModel",
                                              "TextModel")):
            label = st.get("description") or name.removesuffix("Model")
            value = st["value"]
            if "_options_labels" in st and isinstance(value, int):
                value = st["_options_labels"][value]
            texts.append(f"{label}: {value}")
        for ref in st.get("children", []):
            if isinstance(ref, str) and ref.startswith("IPY_MODEL_"):
                walk(ref[len("IPY_MODEL_"):], seen, texts, outputs)

    replaced = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        new = []
        for out in cell.get("outputs", []):
            view = out.get("data", {}).get(WIDGET_VIEW) if "data" in out else None
            if not view:
                new.append(out)
                continue
            texts, outputs = [], []
            walk(view.get("model_id"), set(), texts, outputs)
            line = " | ".join(texts)
            new.append(nbformat.v4.new_output(
                "stream", name="stdout",
                text=f"[interactive widget in Jupyter; as it ran] {line}\n".replace("] \n", "]\n")))
            new.extend(nbformat.from_dict(o) for o in outputs)
            replaced += 1
        cell.outputs = new
    nb.metadata.pop("widgets", None)
    return replaced


_INLINE_MATH = re.compile(r"(?<![\\$])\$(?!\$)([^$\n]+?)\$")


def pipes_in_math(source: str) -> str:
    """``|`` inside inline math as ``\\vert``.

    nbconvert's markdown (mistune) splits a table row at every ``|`` before it looks for math,
    so ``| $|g(x)|$ |`` in a table would lose its formula; JupyterLab takes the math out first.

    >>> pipes_in_math("| $|g|$ | a |")
    '| $\\\\vert g\\\\vert $ | a |'
    """
    return _INLINE_MATH.sub(lambda m: "$" + m.group(1).replace("|", r"\vert ") + "$", source)


def nav_entry(stem: str, title: str) -> dict:
    """One page as the navigation names it: ``{"href", "number", "title"}``, the title led by
    the notebook's number.

    >>> nav_entry("02_nocs", "02 · NOCS")["title"], nav_entry("02_nocs", "NOCS")["title"]
    ('02 · NOCS', '02 · NOCS')
    """
    number = stem[:2]
    shown = title if title.startswith(number) else f"{number} · {title}"
    return {"href": f"{stem}.html", "number": number, "title": shown}


def page_html(nb, title: str, entries: list[dict], index: int) -> str:
    """One self-contained HTML page of an executed notebook.

    ``entries`` are every page of the site in order (:func:`nav_entry`), ``index`` this page's
    place among them: the navigation links the previous and the next page, the index and all
    pages. Figures are embedded as the notebook holds them (base64 PNG), widgets as the figures
    and values they showed (:func:`static_widgets`).
    """
    from nbconvert import HTMLExporter

    nb = copy.deepcopy(nb)
    static_widgets(nb)
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            cell.source = pipes_in_math(cell.source)
    exporter = HTMLExporter(template_name="mva_page", extra_template_basedirs=[str(TEMPLATES)],
                            embed_images=True, mathjax_url=mathjax_url())
    mva = {"site_title": SITE_TITLE, "static": STATIC, "pages": entries,
           "current": entries[index]["href"],
           "prev": entries[index - 1] if index > 0 else None,
           "next": entries[index + 1] if index + 1 < len(entries) else None}
    body, _ = exporter.from_notebook_node(nb, resources={"metadata": {"name": title},
                                                         "mva": mva})
    return body


def _png_data_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def index_html(pages: list, instructor: bool = False) -> str:
    """The site's front page: the pipeline figure and the table of notebooks, linked.

    ``pages`` are :class:`mva_tutorial.publish.book.Page` records (number, title, summary, seconds,
    error, cached, href); each summary is the notebook's own (its metadata), as markdown.
    """
    import jinja2
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from nbconvert.filters.markdown import markdown2html_mistune

    from ..viz.pipeline import plot_pipeline

    fig = plot_pipeline()
    pipeline = _png_data_uri(fig)
    plt.close(fig)
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), autoescape=False)
    rows = [dict(number=p.number, href=p.href, title=p.title or p.stem,
                 summary_html=markdown2html_mistune(pipes_in_math(p.summary)),
                 seconds=p.seconds, error=p.error, cached=p.cached) for p in pages]
    return env.get_template("site_index.html.j2").render(
        site_title=SITE_TITLE, static=STATIC, mathjax=mathjax_tag(), pipeline=pipeline, pages=rows,
        instructor=instructor)


def mathjax_tag() -> str:
    """The MathJax script and configuration nbconvert's pages carry, pointed at the site's
    copy (rendered from nbconvert's own ``mathjax.html.j2``, so the index and the pages
    typeset alike)."""
    from nbconvert import HTMLExporter

    env = HTMLExporter(template_name="lab").environment
    return env.from_string('{% from "mathjax.html.j2" import mathjax %}{{ mathjax(url) }}'
                           ).render(url=mathjax_url())
