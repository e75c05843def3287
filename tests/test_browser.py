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
    """Copy ``notebooks/`` without outputs, so the browser really has to produce them."""
    import nbformat

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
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
