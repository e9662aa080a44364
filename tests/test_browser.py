"""The tutorial as a student sees it: a real JupyterLab, driven by headless Chromium.

nbval proves that the kernel side of a notebook runs; it cannot see the browser, where ipywidgets
fail most often ("Error displaying widget", or a blank output, when the kernel's ``ipywidgets``
and JupyterLab's ``jupyterlab_widgets`` do not match or an extension is missing). This test starts
``jupyter lab`` from the current environment on a free localhost port with a random token and
throw-away settings, opens a notebook, runs all cells from the menu, moves the slider "views" from
4 to 1 with the keyboard and checks that the figure and the number in the label change, that every
code cell ran without an error, and that no widget failed to display.

Needs Python ``playwright`` (``pip install -r requirements-test.txt``; never ``playwright
install``: the browser is Debian's ``/usr/bin/chromium``, ``apt-get install chromium``). Without
them the test skips, unless ``MVA_REQUIRE_BROWSER=1`` (set by ``.ci/run``), where it fails.
Select it alone with ``pytest -m browser``. Screenshots go to the git-ignored ``screenshots/``.

The last test opens the static site of ``mva-tutorial book`` (notebook 01, built once by
``tests/test_book.py``'s session fixture) from disk, offline, without a server, and checks that
the index and the notebook's page show an embedded figure and typeset formulas, that the
navigation links resolve and that no solution text is on the page.

Nothing is written into the repository except ``screenshots/``: autosave is off, nothing is
saved, checkpoints go to a temporary folder, and the test checks that the notebook file is
byte-for-byte unchanged afterwards.

A hand-written playwright driver rather than JupyterLab's Galata: Galata is a Node/TypeScript
layer over ``@playwright/test`` (npm packages and a Node runtime in CI, tests outside pytest);
the few things borrowed from it are exposing ``window.jupyterapp`` to wait for the kernel, and
driving the menus by their labels.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from test_book import NOTEBOOK as BOOK_NOTEBOOK
from test_book import book_site  # noqa: F401  (the session fixture: the site of notebook 01)

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[1]
SCREENSHOTS = REPO / "screenshots"
CHROMIUM = Path("/usr/bin/chromium")
# What a closed network needs: no background connections (they are refused and retried), no
# GPU, no sandbox (containers, root), a fresh profile (launch_persistent_context's user_data_dir).
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
# JupyterLab user settings for the run: never write the notebook back, no news/update
# notification over the page, every cell in the DOM (no windowing).
LAB_SETTINGS = {
    "@jupyterlab/docmanager-extension/plugin": {"autosave": False},
    "@jupyterlab/apputils-extension/notification": {"fetchNews": "false",
                                                    "checkForUpdates": False},
    "@jupyterlab/notebook-extension/tracker": {"windowingMode": "none"},
}

# Bounded waits, in seconds (the machine running CI has 2 shared cores).
T_SERVER, T_PAGE, T_KERNEL, T_RUN_ALL, T_WIDGET, T_REDRAW = 90, 90, 120, 420, 60, 90

# (notebook stem, text the widget's Label starts with, or None: any Label text must change)
NOTEBOOKS = [
    pytest.param("04_multiview_aggregation", "coverage", id="04"),
    pytest.param("08_baselines_and_evaluation", None, id="08"),
]


def _missing_requirement() -> str | None:
    """Why the browser test cannot run here, or None."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Python playwright is not installed (pip install -r requirements-test.txt)"
    if not CHROMIUM.exists():
        return f"{CHROMIUM} is missing (Debian: apt-get install chromium)"
    try:
        import jupyterlab  # noqa: F401
    except ImportError:
        return "jupyterlab is not installed (pip install -r environment.txt)"
    return None


def _skip_or_fail(reason: str) -> None:
    if os.environ.get("MVA_REQUIRE_BROWSER", "0") not in ("", "0"):
        pytest.fail(f"MVA_REQUIRE_BROWSER is set but the browser test cannot run: {reason}")
    pytest.skip(reason)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _write_lab_settings(settings_dir: Path) -> None:
    for plugin, values in LAB_SETTINGS.items():
        path = settings_dir / f"{plugin}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))


def _stop(proc: subprocess.Popen, grace: float = 20.0) -> None:
    """SIGTERM the server (it shuts its kernels down), then SIGKILL its whole process group."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            pass
    try:  # kernels left behind by a server that did not stop in time
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait(10)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server of this environment on a free port: ``(base_url, token)``."""
    reason = _missing_requirement()
    if reason:
        _skip_or_fail(reason)
    # Build the small dataset here if the cache lacks it (minutes, once): the notebooks would
    # build it inside the browser run, where the bounded waits are sized for running cells.
    from mva_tutorial.data import ensure_dataset

    ensure_dataset("small")
    tmp = tmp_path_factory.mktemp("jupyterlab")
    _write_lab_settings(tmp / "lab-settings")
    token, port = secrets.token_hex(24), _free_port()
    env = dict(
        os.environ,
        JUPYTERLAB_SETTINGS_DIR=str(tmp / "lab-settings"),
        JUPYTERLAB_WORKSPACES_DIR=str(tmp / "lab-workspaces"),
        JUPYTER_CONFIG_DIR=str(tmp / "config"),
        JUPYTER_DATA_DIR=str(tmp / "data"),
        JUPYTER_RUNTIME_DIR=str(tmp / "runtime"),
        IPYTHONDIR=str(tmp / "ipython"),
        MVA_TUTORIAL_QUICK="1",
        PYOPENGL_PLATFORM="egl",
    )
    # sys.executable: the server, and so its "python3" kernel, are this environment's.
    cmd = [sys.executable, "-m", "jupyter", "lab", "--no-browser", "--ip=127.0.0.1",
           f"--port={port}", "--ServerApp.port_retries=0", f"--IdentityProvider.token={token}",
           f"--ServerApp.root_dir={REPO}", "--ServerApp.terminals_enabled=False",
           f"--FileCheckpoints.root_dir={tmp / 'checkpoints'}",
           "--LabApp.expose_app_in_browser=True"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # containers and CI run as root
    log_path = tmp / "jupyterlab.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + T_SERVER
        while True:
            if proc.poll() is not None:
                pytest.fail(f"jupyter lab exited with {proc.returncode}:\n"
                            f"{log_path.read_text(errors='replace')[-3000:]}")
            try:
                _api(base, token, "/api/status")
                break
            except (urllib.error.URLError, OSError):
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"jupyter lab did not answer {base}/api/status within {T_SERVER} s:\n"
                            f"{log_path.read_text(errors='replace')[-3000:]}")
            time.sleep(0.5)
        yield base, token
    finally:
        _stop(proc)


@pytest.fixture(scope="module")
def browser(lab, tmp_path_factory):
    """Debian's Chromium, headless, with a fresh profile, through playwright."""
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    try:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM),
            headless=True, args=CHROMIUM_ARGS, viewport={"width": 1280, "height": 1000})
        try:
            ctx.set_default_timeout(30_000)
            yield ctx
        finally:
            ctx.close()
    finally:
        pw.stop()


class _Page:
    """A page with bounded waits that fail with a message and a screenshot."""

    def __init__(self, page, name: str):
        self.page, self.name = page, name

    def fail(self, message: str):
        pytest.fail(f"{message} (screenshot: screenshots/{self.name}_failure.png)", pytrace=False)

    def until(self, js: str, timeout: float, what: str, arg=None):
        """Wait until the JS function ``js`` (called with ``arg``) returns a truthy value."""
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        try:
            return self.page.wait_for_function(js, arg=arg, timeout=1000 * timeout,
                                               polling=250).json_value()
        except PlaywrightTimeout:
            self.fail(f"{self.name}: timed out after {timeout} s waiting for {what}")

    def visible(self, locator, timeout: float, what: str) -> None:
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        try:
            locator.wait_for(state="visible", timeout=1000 * timeout)
        except PlaywrightTimeout:
            self.fail(f"{self.name}: timed out after {timeout} s waiting for {what}")


# The JS the checks run in the page. PANEL: the notebook panel on show.
PANEL = ".jp-NotebookPanel:not(.lm-mod-hidden)"
# The kernel of the notebook on show is connected and idle (window.jupyterapp: exposed by
# --LabApp.expose_app_in_browser, as Galata does; used for this wait only).
JS_KERNEL_IDLE = """() => {
  const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;
  return !!k && k.connectionStatus === 'connected' && k.status === 'idle';
}"""
# Every code cell's prompt as text, e.g. ["[1]:", "[ ]:", "[*]:"].
JS_PROMPTS = f"""() => [...document.querySelectorAll('{PANEL} .jp-CodeCell .jp-InputPrompt')]
  .map(p => p.textContent.trim())"""
# Done when every code cell has a number, or a cell shows an error (Run All stops there), or a
# dialog asks something (e.g. "Select Kernel"): the checks after the wait say which.
JS_RUN_ALL_DONE = f"""() => {{
  if (document.querySelector('.jp-Dialog')) return true;
  const prompts = ({JS_PROMPTS})();
  const errors = document.querySelectorAll(
    '{PANEL} .jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]');
  const failed = [...errors].some(e => e.textContent.includes('Traceback'));
  return failed || (prompts.length > 0 && prompts.every(p => /^\\[\\d+\\]:$/.test(p)));
}}"""
JS_ERRORS = f"""() => [...document.querySelectorAll('{PANEL} .jp-CodeCell')].flatMap((c, i) =>
  [...c.querySelectorAll('.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]')]
    .filter(e => e.textContent.includes('Traceback'))
    .map(e => `code cell ${{i + 1}}: ${{e.textContent.slice(-800)}}`))"""

# What the widget in output area ``el`` shows: the slider's value, the texts of its Label
# widgets (those starting with ``prefix`` unless it is null) and the figure's src.
_STATE_JS = """(el, prefix) => {
  const labels = [...el.querySelectorAll('.jupyter-widgets.widget-label')]
    .map(l => l.textContent.trim())
    .filter(t => t && (prefix === null || t.startsWith(prefix)));
  const img = el.querySelector('.widget-output img');
  const ok = img && img.complete && img.naturalWidth > 0;
  const h = el.querySelector('.noUi-handle');
  return {value: h ? Number(h.getAttribute('aria-valuenow')) : null, labels: labels,
          img: ok ? img.src : null};
}"""


def _assert_widgets_displayed(page) -> None:
    """No widget failed: neither ipywidgets' error view nor "Error displaying widget"."""
    broken = page.locator(".jupyter-widgets-error-widget").count()
    assert broken == 0, f"{broken} widget(s) show ipywidgets' error view (a JavaScript error)"
    body = page.evaluate("() => document.body.innerText")
    assert "Error displaying widget" not in body, (
        "a widget shows 'Error displaying widget' (do ipywidgets and jupyterlab_widgets match?)")


def _number(text: str) -> float | None:
    m = re.search(r"(-?\d+(?:\.\d+)?)\s*%?", text.split(":", 1)[-1])
    return float(m.group(1)) if m else None


def _api(base: str, token: str, path: str, method: str = "GET"):
    req = urllib.request.Request(f"{base}{path}", method=method,
                                 headers={"Authorization": f"token {token}"})
    with urllib.request.urlopen(req, timeout=10) as r:
        body = r.read()
    return json.loads(body) if body else None


def _shut_down_kernels(base: str, token: str, nb_path: str) -> None:
    """Delete the notebook's sessions (and so their kernels) on the server."""
    for s in _api(base, token, "/api/sessions"):
        if s.get("path") == nb_path:
            _api(base, token, f"/api/sessions/{s['id']}", method="DELETE")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize(("stem", "label_prefix"), NOTEBOOKS)
def test_notebook_runs_in_jupyterlab_and_its_views_slider_redraws(stem, label_prefix, request):
    nb_path = REPO / "notebooks" / f"{stem}.ipynb"
    if not nb_path.exists():
        pytest.skip(f"notebooks/{nb_path.name} does not exist yet")
    base, token = request.getfixturevalue("lab")
    ctx = request.getfixturevalue("browser")
    digest = _sha256(nb_path)
    name = stem[:2]
    page = ctx.new_page()
    p = _Page(page, f"notebook{name}")
    try:
        # A workspace of its own, reset: no tab of an earlier notebook comes back.
        page.goto(f"{base}/lab/workspaces/test{name}/tree/notebooks/{nb_path.name}"
                  f"?reset&token={token}", timeout=1000 * T_PAGE)
        p.visible(page.locator(f"{PANEL} .jp-CodeCell").first, T_PAGE,
                  f"JupyterLab to open notebooks/{nb_path.name}")
        p.until(JS_KERNEL_IDLE, T_KERNEL, "the kernel to start (connected and idle)")
        n_code = sum(c["cell_type"] == "code" for c in json.loads(nb_path.read_text())["cells"])

        # Run -> Run All Cells, from the menu bar, as a student would.
        page.locator(".lm-MenuBar-itemLabel:text-is('Run')").click()
        item = page.locator(".lm-Menu-itemLabel:text-is('Run All Cells')")
        p.visible(item, 10, "the menu item Run > Run All Cells")
        item.click()
        t0 = time.monotonic()
        p.until(JS_RUN_ALL_DONE, T_RUN_ALL, f"all {n_code} code cells to run")
        dialog = page.locator(".jp-Dialog")
        assert dialog.count() == 0, f"JupyterLab shows a dialog: {dialog.first.inner_text()!r}"
        errors = page.evaluate(JS_ERRORS)
        assert not errors, "cells failed in JupyterLab:\n" + "\n".join(errors)
        p.until(JS_KERNEL_IDLE, T_KERNEL, "the kernel to be idle after Run All")
        run_s = time.monotonic() - t0
        prompts = page.evaluate(JS_PROMPTS)
        assert prompts == [f"[{i}]:" for i in range(1, n_code + 1)], (
            f"Run All Cells did not run each of the {n_code} code cells once, in order: "
            f"{prompts}")

        _assert_widgets_displayed(page)

        # The widget: the output area that holds an IntSlider with description "views".
        slider = page.locator(".widget-slider", has=page.locator(
            "label.widget-label:text-is('views')")).first
        p.visible(slider, T_WIDGET, 'the IntSlider "views" to render (is jupyterlab_widgets '
                  "installed, in the version that matches ipywidgets?)")
        area = page.locator(f"{PANEL} .jp-OutputArea-output", has=slider).first
        cell = page.locator(f"{PANEL} .jp-CodeCell", has=slider).first
        before = p.until(
            "([el, prefix]) => { const s = (" + _STATE_JS + ")(el, prefix);"
            " return s.img && s.labels.length && s.value ? s : null; }",
            T_WIDGET, "the widget's label and figure to render", arg=[area.element_handle(),
                                                                      label_prefix])
        assert before["value"] == 4, f"the slider starts at {before['value']}, expected 4"
        cell.scroll_into_view_if_needed()
        SCREENSHOTS.mkdir(exist_ok=True)
        cell.screenshot(path=str(SCREENSHOTS / f"notebook{name}_views4.png"))

        # Move it to 1 with the keyboard: focus the handle, press Home.
        handle = slider.locator(".noUi-handle")
        handle.focus()
        page.keyboard.press("Home")
        t1 = time.monotonic()
        after = p.until(
            "([el, prefix, old]) => { const s = (" + _STATE_JS + ")(el, prefix);"
            " return s.value === 1 && s.img && s.img !== old.img && s.labels.length"
            " && s.labels.join() !== old.labels.join() ? s : null; }",
            T_REDRAW, "the slider to reach 1 and the figure and label to be redrawn",
            arg=[area.element_handle(), label_prefix, before])
        redraw_s = time.monotonic() - t1
        readout = slider.locator(".widget-readout").inner_text().strip()
        assert readout == "1", f"the slider's readout shows {readout!r} after Home, expected '1'"
        old_n = [_number(t) for t in before["labels"]]
        new_n = [_number(t) for t in after["labels"]]
        assert None not in old_n + new_n and old_n != new_n, (
            f"the number in the label did not change: {before['labels']} -> {after['labels']}")
        cell.screenshot(path=str(SCREENSHOTS / f"notebook{name}_views1.png"))
        page.mouse.move(0, 0)  # no hover highlight in the window's picture
        page.screenshot(path=str(SCREENSHOTS / f"notebook{name}_window.png"))

        errors = page.evaluate(JS_ERRORS)
        assert not errors, "cells show errors after moving the slider:\n" + "\n".join(errors)
        _assert_widgets_displayed(page)
        print(f"\nnotebook {name}: run all {run_s:.0f} s, redraw {redraw_s:.1f} s, "
              f"{before['labels']} -> {after['labels']}")
    except BaseException as e:  # pytest.fail raises a BaseException
        if not isinstance(e, pytest.skip.Exception):
            SCREENSHOTS.mkdir(exist_ok=True)
            try:
                page.screenshot(path=str(SCREENSHOTS / f"notebook{name}_failure.png"),
                                full_page=True)
            except Exception:
                pass
        raise
    finally:
        page.close()
        try:
            _shut_down_kernels(base, token, f"notebooks/{nb_path.name}")
        except (urllib.error.URLError, OSError):
            pass  # the server is gone; the fixture's teardown reports nothing more useful
        assert _sha256(nb_path) == digest, f"the test modified notebooks/{nb_path.name}"



# The static site of ``python -m mva_tutorial book``: opened from disk (file://), no server.

# The first <img> of the page that is an embedded PNG, scrolled into view, has loaded and is
# shown with a size: its natural and displayed widths, or null.
_JS_IMG_SHOWN = """(sel) => {
  const img = [...document.querySelectorAll(sel)].find(i => i.src.startsWith('data:image/png'));
  if (!img) return null;
  img.scrollIntoView();
  const r = img.getBoundingClientRect();
  return img.complete && img.naturalWidth > 0 && r.width > 0 && r.height > 0
    ? {natural: img.naturalWidth, shown: r.width} : null;
}"""


# MathJax has typeset the page: its queue is empty and its own markup is in the DOM (the
# number of typeset formulas), or null while it works.
_JS_MATH_TYPESET = """() => {
  const hub = window.MathJax && window.MathJax.Hub;
  if (!hub || !hub.queue || hub.queue.pending > 0 || hub.queue.running > 0) return null;
  const n = document.querySelectorAll('.MathJax, .MathJax_Display, .MathJax_CHTML').length;
  return n > 0 ? n : null;
}"""

# The hrefs of the page's navigation bars.
_JS_NAV_HREFS = ("() => [...document.querySelectorAll('nav.mva-nav a')]"
                 ".map(a => a.getAttribute('href'))")


def test_book_site_reads_offline_in_chromium(request):
    """Chromium, offline, opens the site's index from disk: the pipeline figure shows and its
    formulas are typeset by the site's own MathJax; it follows the link to notebook 01's page,
    where a figure shows, the formulas are typeset, every navigation link names a page of the
    site, and no solution text is on the page; the index link leads back. Screenshots:
    ``screenshots/book_*.png``; with ``MVA_UPDATE_DOCS_SCREENSHOTS=1`` the page's also goes to
    ``docs/browser_book.png``.

    It uses the module's Chromium (``browser``: one playwright per process), whose fixture also
    starts the JupyterLab server of the tests above; the site itself needs no server."""
    ctx = request.getfixturevalue("browser")
    site = request.getfixturevalue("book_site")
    SCREENSHOTS.mkdir(exist_ok=True)
    ctx.set_offline(True)
    page = ctx.new_page()
    try:
        page.goto((site / "index.html").as_uri())
        p = _Page(page, "book_index")
        shown = p.until(_JS_IMG_SHOWN, 30, "the index's pipeline figure", arg="img#pipeline")
        assert shown["natural"] > 100, shown
        assert p.until(_JS_MATH_TYPESET, 60, "MathJax typesetting the index") >= 1
        page.screenshot(path=str(SCREENSHOTS / "book_index.png"))

        page.locator(f'a[href="{BOOK_NOTEBOOK}.html"]').first.click()
        page.wait_for_load_state("load")
        assert page.url.endswith(f"{BOOK_NOTEBOOK}.html"), page.url
        p = _Page(page, "book_page")
        shown = p.until(_JS_IMG_SHOWN, 30, "an embedded figure on notebook 01's page",
                        arg=".jp-OutputArea-output img")
        assert shown["natural"] > 100, shown
        typeset = p.until(_JS_MATH_TYPESET, 90, "MathJax typesetting notebook 01's page")
        assert typeset >= 10, typeset
        title = page.evaluate("() => document.querySelector('h1').innerText")
        assert "$" not in title, title  # "losses L_c and L_s", typeset, not "$L_c$"
        hrefs = page.evaluate(_JS_NAV_HREFS)
        assert "index.html" in hrefs, hrefs
        assert all((site / h).is_file() for h in hrefs), hrefs
        text = page.evaluate("() => document.body.innerText")
        for word in ("BEGIN SOLUTION", "BEGIN HIDDEN TESTS", "Rubric"):
            assert word not in text, word
        page.screenshot(path=str(SCREENSHOTS / "book_page.png"))
        if os.environ.get("MVA_UPDATE_DOCS_SCREENSHOTS", "0") not in ("", "0"):
            page.screenshot(path=str(REPO / "docs" / "browser_book.png"))
        page.locator('nav.mva-nav-top a[rel="index"]').click()
        page.wait_for_load_state("load")
        assert page.url.endswith("index.html"), page.url
    finally:
        page.close()
        ctx.set_offline(False)
