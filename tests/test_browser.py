"""Real-browser test: JupyterLab + headless Chromium run notebook 02 and watch the 3D player.

It starts JupyterLab on loopback (free port, random token, temporary Jupyter config/data/
runtime dirs) over a *temporary copy* of ``notebooks/`` with outputs stripped, opens
``02_canonical_frame.ipynb`` in Debian's Chromium (Playwright sync API, ``executable_path``,
WebGL through SwiftShader), runs all cells, waits for the kernel to go idle, then checks
that the first ``MotionPlayer`` canvas is drawn (its pixels vary) and that pressing Play
changes the picture. Screenshots go to ``artifacts/`` (git-ignored).
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
NOTEBOOK = "02_canonical_frame.ipynb"

pytestmark = pytest.mark.browser

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",  # software WebGL: pythreejs needs WebGL, there is no GPU
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--disable-dev-shm-usage",
]


def _requirements() -> str | None:
    if not CHROMIUM.exists():
        return f"{CHROMIUM} not found (apt-get install chromium; .ci/run does this)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package is not installed"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stripped_copy(src: Path, dst: Path) -> None:
    """Copy ``notebooks/`` without outputs, so the browser really has to produce them. The
    notebooks' scripts stay behind: JupyterLab's jupytext refuses a notebook that a test edited
    while its script, older, still holds the old cells."""
    import nbformat

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".ipynb_checkpoints", "*.py"))
    for path in dst.glob("*.ipynb"):
        nb = nbformat.read(path, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                cell.outputs, cell.execution_count = [], None
        nb.metadata.pop("widgets", None)
        nbformat.write(nb, path)


def _write_lab_settings(config: Path) -> None:
    # Render every cell (no virtual scrolling), no news pop-ups, no update checks.
    tracker = config / "lab" / "user-settings" / "@jupyterlab" / "notebook-extension"
    tracker.mkdir(parents=True)
    (tracker / "tracker.jupyterlab-settings").write_text(json.dumps({"windowingMode": "none"}))
    labconfig = config / "labconfig"
    labconfig.mkdir(parents=True)
    (labconfig / "page_config.json").write_text(json.dumps({"disabledExtensions": {
        "@jupyterlab/apputils-extension:announcements": True}}))


@contextlib.contextmanager
def jupyterlab(root_dir: Path, tmp: Path, log: Path):
    """Run JupyterLab on loopback over ``root_dir``; yield its base URL and token."""
    port, token = _free_port(), secrets.token_hex(16)
    env = dict(os.environ)
    for name in ("config", "data", "runtime"):
        (tmp / name).mkdir(exist_ok=True)
    env.update(JUPYTER_CONFIG_DIR=str(tmp / "config"), JUPYTER_DATA_DIR=str(tmp / "data"),
               JUPYTER_RUNTIME_DIR=str(tmp / "runtime"), JUPYTER_PLATFORM_DIRS="1",
               IPYTHONDIR=str(tmp / "ipython"), MPLBACKEND="module://matplotlib_inline.backend_inline")
    _write_lab_settings(tmp / "config")
    cmd = [sys.executable, "-m", "jupyter", "lab", "--no-browser", "--ip=127.0.0.1", f"--port={port}",
           f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root_dir}",
           "--ServerApp.allow_root=True", "--LabApp.expose_app_in_browser=True",
           "--ServerApp.port_retries=0"]
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, cwd=root_dir)
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.time() + 60
            while True:
                if proc.poll() is not None:
                    raise RuntimeError(f"JupyterLab exited early (rc={proc.returncode}); see {log}")
                try:
                    urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
                    break
                except OSError:
                    if time.time() > deadline:
                        raise RuntimeError(f"JupyterLab did not answer on {base} within 60 s; see {log}") from None
                    time.sleep(0.5)
            yield base, token
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()


# JS run in the page: the state of the open notebook.
_NOTEBOOK_STATE = """() => {
  const app = window.jupyterapp; if (!app) return null;
  const w = app.shell.currentWidget; if (!w || !w.content || !w.sessionContext) return null;
  const k = w.sessionContext.session && w.sessionContext.session.kernel;
  const cells = w.content.widgets.filter(c => c.model.type === 'code');
  const errors = [];
  for (const c of cells) for (let i = 0; i < c.model.outputs.length; i++) {
    const o = c.model.outputs.get(i).toJSON();
    if (o.output_type === 'error') errors.push(o.ename + ': ' + o.evalue);
  }
  return {kernel: k ? k.status : null, cells: cells.length,
          done: cells.filter(c => c.model.executionCount !== null).length, errors};
}"""


def _wait(page, predicate, timeout_s: float, what: str):
    deadline = time.time() + timeout_s
    state = None
    while time.time() < deadline:
        state = page.evaluate(_NOTEBOOK_STATE)
        if state and state["errors"]:
            raise AssertionError(f"notebook raised: {state['errors']}")
        if state and predicate(state):
            return state
        page.wait_for_timeout(500)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}; last state {state}")


def _pixels(png: bytes) -> np.ndarray:
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float32)


def run_notebook_and_check_player(notebook: str, notebooks_dir: Path, tmp: Path, artifacts: Path) -> dict:
    """Open ``notebook`` in JupyterLab, run all, check the first player draws and animates."""
    from playwright.sync_api import sync_playwright

    root = tmp / "notebooks"
    _stripped_copy(notebooks_dir, root)
    stem = Path(notebook).stem
    with jupyterlab(root, tmp, artifacts / f"{stem}_jupyterlab.log") as (base, token), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            console = []
            page.on("console", lambda msg: console.append(f"{msg.type}: {msg.text}"))
            page.goto(f"{base}/lab/tree/{notebook}?token={token}", timeout=60_000)
            _wait(page, lambda s: s["kernel"] == "idle", 60, "the kernel to start")
            page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
            state = _wait(page, lambda s: s["kernel"] == "idle" and s["done"] == s["cells"], 150,
                          "all cells to run")

            player = page.locator(".motion-player").first
            player.wait_for(state="attached", timeout=30_000)
            player.scroll_into_view_if_needed()
            canvas = player.locator("canvas").first
            canvas.wait_for(state="visible", timeout=30_000)
            page.wait_for_timeout(1500)  # let the first WebGL frame land
            before = canvas.screenshot(path=str(artifacts / f"{stem}_player_before.png"))

            player.locator(".widget-play button").first.click()
            page.wait_for_timeout(2500)
            after = canvas.screenshot(path=str(artifacts / f"{stem}_player_after.png"))
            player.screenshot(path=str(artifacts / f"{stem}_player_widget.png"))
            page.screenshot(path=str(artifacts / f"{stem}_page.png"))
            (artifacts / f"{stem}_console.log").write_text("\n".join(console))
        finally:
            browser.close()
    a, b = _pixels(before), _pixels(after)
    return {"state": state, "before": a, "after": b, "console": console}


def test_notebook_02_player_renders_and_plays(tmp_path, artifacts_dir):
    reason = _requirements()
    if reason:
        if os.environ.get("LAB_REQUIRE_BROWSER") == "1":  # set by .ci/run: in CI a skip would hide a broken install
            pytest.fail(f"LAB_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    r = run_notebook_and_check_player(NOTEBOOK, ROOT / "notebooks", tmp_path, artifacts_dir)
    before, after = r["before"], r["after"]
    assert before.shape[0] > 100 and before.shape[1] > 100, f"canvas too small: {before.shape}"
    # drawn: a blank canvas is one colour; the grid, trail and figure make the pixels vary
    assert before.std() > 3.0, f"the player canvas looks blank (pixel std {before.std():.2f})"
    distinct = len(np.unique(before.reshape(-1, 3), axis=0))
    assert distinct > 20, f"the player canvas has only {distinct} distinct colours"
    # animated: after pressing Play the figure has moved
    changed = (np.abs(after - before).max(-1) > 30).mean()
    assert changed > 0.0005, f"pressing Play did not change the picture ({changed:.4%} of pixels changed)"


# ---------------------------------------------------------------- widgets as a person clicks them

# JS: the text of every error output and every stderr output that shows a traceback, in the open notebook
_TRACEBACKS = """() => {
  const w = window.jupyterapp.shell.currentWidget; const found = [];
  for (const c of w.content.widgets) {
    if (c.model.type !== 'code') continue;
    for (let i = 0; i < c.model.outputs.length; i++) {
      const o = c.model.outputs.get(i).toJSON();
      if (o.output_type === 'error') found.push(o.ename + ': ' + o.evalue);
    }
  }
  // outputs written by widget callbacks live in Output widgets, not in the cell models: read the page
  for (const el of document.querySelectorAll('.jp-OutputArea-output')) {
    const t = el.innerText || '';
    if (/Traceback \\(most recent call last\\)|Error: /.test(t)) found.push(t.slice(0, 300));
  }
  return found;
}"""


def _require_browser():
    reason = _requirements()
    if reason:
        if os.environ.get("LAB_REQUIRE_BROWSER") == "1":
            pytest.fail(f"LAB_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)


@contextlib.contextmanager
def notebook_page(notebook: str, tmp: Path, artifacts: Path, edit=None):
    """A page with ``notebook`` open in JupyterLab (over a stripped copy; ``edit(cells)`` may change
    the copy's cells first) after Run All has finished without an error."""
    import nbformat
    from playwright.sync_api import sync_playwright

    root = tmp / "notebooks"
    _stripped_copy(ROOT / "notebooks", root)
    if edit:
        nb = nbformat.read(root / notebook, as_version=4)
        edit(nb.cells)
        nbformat.write(nb, root / notebook)
    stem = Path(notebook).stem
    with jupyterlab(root, tmp, artifacts / f"{stem}_jupyterlab.log") as (base, token), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(f"{base}/lab/tree/{notebook}?token={token}", timeout=60_000)
            _wait(page, lambda s: s["kernel"] == "idle", 60, "the kernel to start")
            page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
            _wait(page, lambda s: s["kernel"] == "idle" and s["done"] == s["cells"], 400, "all cells to run")
            yield page, root
        finally:
            with contextlib.suppress(Exception):
                page.screenshot(path=str(artifacts / f"{stem}_page.png"), full_page=False)
            browser.close()


def _idle(page, timeout_s=300):
    _wait(page, lambda s: s["kernel"] == "idle", timeout_s, "the kernel to go idle")
    page.wait_for_timeout(1000)


def _changes_within(page, canvas, before: bytes, seconds: float, path: Path) -> float:
    """The fraction of ``canvas``'s pixels that differ from ``before`` (by > 30 in a channel) once
    they first do, polled every 0.5 s for up to ``seconds`` (a loaded machine may start an
    animation late); the last screenshot goes to ``path``."""
    deadline, changed = time.time() + seconds, 0.0
    while True:
        page.wait_for_timeout(500)
        after = canvas.screenshot(path=str(path))
        changed = float((np.abs(_pixels(after) - _pixels(before)).max(-1) > 30).mean())
        if changed > 0.0005 or time.time() > deadline:
            return changed


def _drawn(canvas_png: bytes) -> bool:
    px = _pixels(canvas_png)
    return px.std() > 3.0 and len(np.unique(px.reshape(-1, 3), axis=0)) > 20


@pytest.mark.full
def test_notebook_08_train_button_twice_shows_no_traceback(tmp_path, artifacts_dir):
    _require_browser()

    def small_runs(cells):  # the widgets, the button and the drawing as in class, on a 20-step model
        cell = next(c for c in cells if "app = AblationApp()" in c.source)
        small = "AblationApp(A.AblationConfig(steps=20, long_s=7.0, keep_s=2.0))"
        cell.source = cell.source.replace("AblationApp()", small)

    with notebook_page("08_ablations.ipynb", tmp_path, artifacts_dir, edit=small_runs) as (page, _):
        app = page.locator(".widget-vbox").filter(has=page.locator("button", has_text="Train")).first
        button = app.locator("button", has_text="Train")
        for press in (1, 2):
            button.scroll_into_view_if_needed()
            button.click()
            page.wait_for_timeout(500)
            _idle(page)
            page.wait_for_function("() => !Array.from(document.querySelectorAll('button'))"
                                   ".some(b => b.textContent.includes('Train') && b.disabled)", timeout=300_000)
            page.wait_for_timeout(2000)  # let every output widget update
            problems = page.evaluate(_TRACEBACKS)
            assert not problems, f"press {press} of Train: {problems}"
            log = app.locator(".jp-OutputArea-output").first.inner_text()
            assert "training ..." not in log and ("from the cache" in log or "trained in" in log), log
            plot = app.locator("img").last
            plot.wait_for(state="visible", timeout=30_000)
            box = plot.bounding_box()
            assert box and box["height"] > 200, f"no plot after press {press}: {box}"
            canvas = app.locator(".motion-player canvas").first
            canvas.wait_for(state="visible", timeout=30_000)
            page.wait_for_timeout(1500)
            before = canvas.screenshot(path=str(artifacts_dir / f"08_press{press}_player.png"))
            assert _drawn(before), f"the player after press {press} looks blank"
            labels = app.locator(".motion-player").first.inner_text()
            assert "rollout 0" not in labels, labels
        app.locator(".motion-player .widget-play button").first.click()
        changed = _changes_within(page, canvas, before, 10.0, artifacts_dir / "08_player_played.png")
        assert changed > 0.0005, f"pressing Play in 08's player did not change the picture in 10 s ({changed:.4%})"
        app.screenshot(path=str(artifacts_dir / "08_app.png"))


@pytest.mark.full
def test_notebook_09_rate_and_next_then_resume(tmp_path, artifacts_dir):
    _require_browser()

    def set_rater(cells):
        cell = next(c for c in cells if 'RATER_ID = ""' in c.source)
        cell.source = cell.source.replace('RATER_ID = ""', 'RATER_ID = "browser-test"')

    with notebook_page("09_naturalness_study.ipynb", tmp_path, artifacts_dir, edit=set_rater) as (page, root):
        widget = page.locator(".widget-vbox").filter(has=page.locator("button", has_text="next")).first
        widget.scroll_into_view_if_needed()
        status = widget.locator(".widget-html").first
        assert "clip 1 of" in status.inner_text(), status.inner_text()
        zero = widget.locator("button", has_text="0: could not play")
        five = widget.locator("button", has_text="5: very natural")
        assert abs(zero.bounding_box()["y"] - five.bounding_box()["y"]) < 5, "the score buttons wrap"
        canvas = widget.locator("canvas").first
        canvas.wait_for(state="visible", timeout=30_000)
        page.wait_for_timeout(1500)
        before = canvas.screenshot(path=str(artifacts_dir / "09_clip1.png"))
        widget.locator("button", has_text="4").first.click()
        widget.locator("button", has_text="next").click()
        page.wait_for_function("() => Array.from(document.querySelectorAll('.widget-html'))"
                               ".some(e => e.innerText.includes('clip 2 of'))", timeout=60_000)
        canvas = widget.locator("canvas").first
        canvas.wait_for(state="visible", timeout=30_000)
        page.wait_for_timeout(1500)
        after = canvas.screenshot(path=str(artifacts_dir / "09_clip2.png"))
        assert _drawn(after)
        changed = (np.abs(_pixels(after) - _pixels(before)).max(-1) > 30).mean()
        assert changed > 0.0005, f"the next clip looks like the last one ({changed:.4%} of pixels changed)"
        saved = root / "my_ratings" / "browser-test.csv"
        assert saved.is_file() and saved.read_text().count("browser-test,") == 1
        output = page.locator(".jp-OutputArea-output", has_text="your ratings are saved to").first
        assert str(saved) in output.inner_text()
        problems = page.evaluate(_TRACEBACKS)
        assert not problems, problems
        # run everything again: the rating cell resumes (clip 2), nothing raises FileExistsError
        page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
        page.wait_for_timeout(1000)
        _wait(page, lambda s: s["kernel"] == "idle" and s["done"] == s["cells"], 400, "the second run")
        page.wait_for_function("() => Array.from(document.querySelectorAll('.widget-html'))"
                               ".some(e => e.innerText.includes('clip 2 of'))", timeout=60_000)
        merged = page.locator(".jp-OutputArea-output", has_text="ratings of people merged").first.inner_text()
        assert "browser-test" in merged, merged
        assert not page.evaluate(_TRACEBACKS)


@pytest.mark.full
def test_notebook_06_generate_draws_and_a_bad_seed_is_refused_in_the_panel(tmp_path, artifacts_dir):
    """06's panel as a person uses it: another clip and seed, Generate, a new picture and no traceback;
    then seeds that are not whole numbers 0..2^32-1 (-1, 1.5, 10^20): each is refused in the panel and
    the box goes back to the seed a rollout uses."""
    _require_browser()

    def up_to_the_panel(cells):  # the cells up to `display(app.widget)`: no 10-minute rollouts
        last = next(i for i, c in enumerate(cells) if c.source.strip().endswith("display(app.widget)"))
        del cells[last + 1:]

    with notebook_page("06_rollouts.ipynb", tmp_path, artifacts_dir, edit=up_to_the_panel) as (page, _):
        app = page.locator(".widget-vbox").filter(has=page.locator("button", has_text="Generate")).first
        app.scroll_into_view_if_needed()
        canvas = app.locator(".motion-player canvas").first
        canvas.wait_for(state="visible", timeout=30_000)
        page.wait_for_timeout(1500)
        before = canvas.screenshot(path=str(artifacts_dir / "06_before.png"))
        assert _drawn(before), "the panel's player looks blank before Generate"

        def generate():
            app.locator("button", has_text="Generate").click()
            page.wait_for_timeout(500)
            _idle(page)
            page.wait_for_function("() => !Array.from(document.querySelectorAll('button'))"
                                   ".some(b => b.textContent.includes('Generate') && b.disabled)", timeout=120_000)
            page.wait_for_timeout(2000)  # let the output widgets update

        seed = app.locator(".widget-inline-hbox", has_text="random seed").locator("input")
        app.locator("select").first.select_option("jump")
        seed.fill("1")
        seed.press("Enter")
        generate()
        assert not page.evaluate(_TRACEBACKS), page.evaluate(_TRACEBACKS)
        assert "from jump frames 0..0, seed 1" in app.locator(".jp-OutputArea-output").first.inner_text()
        canvas = app.locator(".motion-player canvas").first
        canvas.wait_for(state="visible", timeout=30_000)
        page.wait_for_timeout(1500)
        after = canvas.screenshot(path=str(artifacts_dir / "06_after.png"))
        assert _drawn(after), "the player after Generate looks blank"
        changed = (np.abs(_pixels(after) - _pixels(before)).max(-1) > 30).mean()
        assert changed > 0.0005, f"Generate with another clip did not change the picture ({changed:.4%})"

        # what is not a whole number 0..2^32-1 is refused as it is typed, and the box shows the seed still used
        for typed in ("-1", "1.5", "99999999999999999999"):
            seed.fill(typed)
            seed.press("Enter")
            page.wait_for_function("(t) => Array.from(document.querySelectorAll('.jp-OutputArea-output'))"
                                   ".some(e => e.innerText.includes(t))",
                                   arg=f"random seed '{typed}' is not a whole number 0-4294967295; it stays 1",
                                   timeout=30_000)
            page.wait_for_function("(el) => el.value === '1'", arg=seed.element_handle(), timeout=30_000)
        assert not page.evaluate(_TRACEBACKS), page.evaluate(_TRACEBACKS)
        app.screenshot(path=str(artifacts_dir / "06_app.png"))
