"""``python -m mva_tutorial book --out site/``: the executed tutorial as a static site.

Each selected notebook runs top to bottom in a fresh kernel (nbclient), in the ``notebooks/``
folder as its working directory, exactly as ``pytest`` and a student run it; a progress bar per
notebook counts its code cells. Each executed notebook becomes one self-contained HTML page
(nbconvert's ``HTMLExporter``, JupyterLab's look): every figure is embedded as a base64 PNG
(``data:image/png;base64,...``), and images that the markdown links from files are embedded too,
so the pages read offline in any browser. A widget (a slider, say) needs a kernel to redraw, so
its page shows what it showed when the notebook ran: its values as a line of text and the
figures of its ``Output`` widgets. ``index.html`` holds the pipeline figure and the notebook
table with a link to each page.

A notebook whose cell raises still gets its page, with the traceback where the cell stopped; the
index marks it and the command exits with status 1. The notebook files are never written.

    python -m mva_tutorial book --out site/                    # all notebooks
    python -m mva_tutorial book --out site/ --notebooks 01,03  # some of them
"""

from __future__ import annotations

import base64
import html
import io
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ._validate import atomic_write_text

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = REPO / "notebooks"


@dataclass
class Page:
    """One notebook's page: its file names, title, summary, run time and error, if any."""

    stem: str
    title: str
    summary: str
    seconds: float
    error: str | None = None

    @property
    def number(self) -> str:
        return self.stem[:2]

    @property
    def href(self) -> str:
        return f"{self.stem}.html"


def select_notebooks(numbers: str | None = None, folder: Path = NOTEBOOK_DIR) -> list[Path]:
    """The notebooks ``NN_*.ipynb`` of ``folder``, all or those whose numbers are listed.

    ``numbers`` is a comma-separated list such as ``"01,03"`` (``"1"`` means ``01``). An unknown
    number raises ``ValueError`` naming the notebooks there are.
    """
    paths = sorted(Path(folder).glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise FileNotFoundError(f"no notebooks NN_*.ipynb in {folder}")
    if not numbers:
        return paths
    by_number = {p.name[:2]: p for p in paths}
    wanted = [n.strip().zfill(2) for n in numbers.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in by_number]
    if unknown:
        raise ValueError(f"no notebook numbered {', '.join(unknown)}; there are "
                         f"{', '.join(sorted(by_number))}")
    return [by_number[n] for n in dict.fromkeys(wanted)]


def _readme_summaries() -> dict[str, str]:
    """What each notebook teaches, from the README's notebook table (stem -> markdown text)."""
    readme = REPO / "README.md"
    if not readme.exists():
        return {}
    rows = re.findall(r"^\| `(\d\d_[A-Za-z0-9_]+)` \| (.+?) \|$", readme.read_text(), re.M)
    return dict(rows)


def _title(nb) -> str:
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            m = re.search(r"^#\s+(.+)$", cell.source, re.M)
            if m:
                return m.group(1).strip()
    return ""


def execute_notebook(path: Path, timeout: int = 1800, kernel_name: str = "python3",
                     progress: bool = True):
    """Run the notebook at ``path`` in a fresh kernel; return ``(nb, seconds, error or None)``.

    The working directory is the notebook's folder. A cell that raises stops the run; the
    notebook comes back with the outputs up to that cell and the error's text.
    """
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError
    from tqdm.auto import tqdm

    nb = nbformat.read(path, as_version=4)
    n_code = sum(c.cell_type == "code" for c in nb.cells)
    bar = tqdm(total=n_code, desc=path.stem[:28], unit="cell", disable=not progress)
    client = NotebookClient(nb, timeout=timeout, kernel_name=kernel_name,
                            resources={"metadata": {"path": str(path.parent)}},
                            on_cell_executed=lambda **kw: bar.update(1))
    t0, error = time.monotonic(), None
    try:
        client.execute()
    except CellExecutionError as e:
        error = str(e)
    finally:
        bar.close()
    return nb, time.monotonic() - t0, error


_INLINE_MATH = re.compile(r"(?<![\\$])\$(?!\$)([^$\n]+?)\$")


def _pipes_in_math(source: str) -> str:
    """``|`` inside inline math as ``\\vert``: nbconvert's markdown reads it as a table column
    (JupyterLab takes the math out first), e.g. ``| $|g(x)|$ |`` in a table header."""
    return _INLINE_MATH.sub(lambda m: "$" + m.group(1).replace("|", r"\vert ") + "$", source)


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


def notebook_html(nb, title: str) -> str:
    """One self-contained HTML page of an executed notebook, every image embedded.

    Figures are embedded as the notebook holds them (base64 PNG), widgets as the figures and
    values they showed (``static_widgets``); the math is typeset by
    MathJax, which the page loads from its CDN when online (offline it shows the TeX source).
    """
    import copy

    from nbconvert import HTMLExporter

    nb = copy.deepcopy(nb)
    static_widgets(nb)
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            cell.source = _pipes_in_math(cell.source)
    exporter = HTMLExporter(template_name="lab", embed_images=True)
    body, _ = exporter.from_notebook_node(nb, resources={"metadata": {"name": title}})
    return body


def _png_data_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _md_inline(text: str) -> str:
    """The README table's inline markdown (code spans, $...$) as escaped HTML."""
    out = html.escape(text)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\$([^$]+)\$", r"<i>\1</i>", out)


def index_html(pages: list[Page]) -> str:
    """The site's front page: the pipeline figure and the table of notebooks, linked."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .viz import plot_pipeline

    fig = plot_pipeline()
    pipeline = _png_data_uri(fig)
    plt.close(fig)
    rows = []
    for p in pages:
        status = ('<span class="bad">stopped with an error</span>' if p.error
                  else f"ran in {p.seconds:.0f} s")
        rows.append(f'<tr><td>{p.number}</td><td><a href="{html.escape(p.href)}">'
                    f"{_md_inline(p.title or p.stem)}</a></td><td>{_md_inline(p.summary)}</td>"
                    f"<td>{status}</td></tr>")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>mva_tutorial: Object-Centric Multi-View Aggregation, the executed tutorial</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }}
table {{ border-collapse: collapse; width: 100%; }}
th, td {{ border: 1px solid #ccc; padding: 0.4em 0.6em; text-align: left; vertical-align: top; }}
th {{ background: #f3f3f3; }}
img {{ max-width: 100%; }}
.bad {{ color: #b00; font-weight: bold; }}
</style></head>
<body>
<h1>Object-Centric Multi-View Aggregation, taught end to end</h1>
<p>The notebooks of <code>mva_tutorial</code>, executed, with every figure embedded. They
implement the paper <i>Object-Centric Multi-View Aggregation</i> (Tulsiani, Litany, Qi, Wang,
Guibas; <a href="https://arxiv.org/abs/2007.10300">arXiv:2007.10300</a>) at reduced scale, on a
procedural dataset. Run them yourself with <code>jupyter lab notebooks/</code>.</p>
<p><img id="pipeline" alt="The pipeline, each part marked with the notebook that teaches it"
src="{pipeline}"></p>
<table>
<thead><tr><th>#</th><th>notebook</th><th>what it teaches</th><th>this build</th></tr></thead>
<tbody>
{chr(10).join(rows)}
</tbody></table>
<p>Built by <code>python -m mva_tutorial book</code>.</p>
</body></html>
"""


def build(out: str | Path, notebooks: str | None = None, timeout: int = 1800,
          progress: bool = True) -> list[Page]:
    """Execute the selected notebooks and write ``out/<stem>.html`` and ``out/index.html``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = select_notebooks(notebooks)
    summaries = _readme_summaries()
    pages = []
    for path in paths:
        nb, seconds, error = execute_notebook(path, timeout=timeout, progress=progress)
        title = _title(nb) or path.stem
        page = Page(path.stem, title, summaries.get(path.stem, ""), seconds, error)
        atomic_write_text(out / page.href, notebook_html(nb, title))
        pages.append(page)
        state = "stopped with an error" if error else "ok"
        print(f"{path.name}: {state}, {seconds:.0f} s -> {out / page.href}", flush=True)
    atomic_write_text(out / "index.html", index_html(pages))
    print(f"wrote {out / 'index.html'} ({len(pages)} notebooks)")
    return pages


def main(out: str, notebooks: str | None = None, timeout: int = 1800) -> int:
    """The ``book`` subcommand: 0 when every notebook ran, 1 when one stopped, 2 on bad input."""
    try:
        select_notebooks(notebooks)
    except (ValueError, FileNotFoundError) as e:
        print(f"book: {e}", file=sys.stderr)
        return 2
    try:
        pages = build(out, notebooks, timeout=timeout)
    except OSError as e:  # a full disk (DiskFullError's one line) or an unwritable --out
        print(f"book: error: {e}", file=sys.stderr)
        return 2
    failed = [p.stem for p in pages if p.error]
    if failed:
        print(f"notebooks that stopped with an error: {', '.join(failed)}")
        return 1
    return 0
