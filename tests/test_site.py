"""The course site (`make site`, lab.site) in a real browser: it builds from the committed notebooks
without executing them, and every page renders in Debian's Chromium from a local server with no
request leaving it: the page has its title and text, no console error, every image loaded, the
math typeset (MathJax served by the site), and the 3D players show a body drawn from their saved
widget state. Screenshots go to artifacts/site/ (git-ignored)."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import nbformat
import numpy as np
import pytest
from conftest import ROOT
from test_browser import CHROMIUM, CHROMIUM_ARGS, _requirements

from lab import site

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
PAGES = ["index"] + [p.stem for p in NOTEBOOKS]
PLAYER_PAGES = [p.stem for p in NOTEBOOKS if '"motion-player"' in p.read_text(encoding="utf-8")]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The site, built once for the module from notebooks/ (which must not change)."""
    before = {p.name: p.read_bytes() for p in NOTEBOOKS}
    out = tmp_path_factory.mktemp("site") / "site"
    index = site.build(out)
    assert index.is_file()
    assert before == {p.name: p.read_bytes() for p in NOTEBOOKS}, "building the site changed a notebook"
    return out


def test_every_notebook_has_a_page_and_the_syllabus_links_them(built):
    for stem in PAGES:
        assert (built / f"{stem}.html").is_file(), stem
    index = (built / "index.html").read_text(encoding="utf-8")
    for p in NOTEBOOKS:
        assert f'href="{p.stem}.html"' in index, p.stem
    assert "Syllabus" in index and "executing it (2 cores)" in index


def test_nothing_is_executed_and_no_widget_javascript_is_needed(built):
    """The pages hold the stored outputs (a figure count as in the notebooks) and no widget view
    is left for a widget manager to render; nothing loads from outside the site."""
    for p in NOTEBOOKS:
        nb = nbformat.read(p, as_version=4)
        figures = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
        page = (built / f"{p.stem}.html").read_text(encoding="utf-8")
        assert page.count("<img") >= figures, p.stem
        assert "application/vnd.jupyter.widget-view+json" not in page, p.stem
        for host in ("cdn.jsdelivr.net", "unpkg.com", "cdnjs.cloudflare.com", "require.js"):
            assert host not in page, (p.stem, host)


def test_a_saved_player_becomes_a_picture_of_its_body():
    """``scene_png`` draws a saved MotionPlayer's scene: thick strokes of a body, where a scene with
    only the grid has none."""
    from PIL import Image

    nb = json.loads((ROOT / "notebooks" / "02_canonical_frame.ipynb").read_text())
    state = nb["metadata"]["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
    renderer = next(k for k, m in state.items() if m["model_name"] == "RendererModel")
    png = site.scene_png(state, renderer)
    assert Image.open(io.BytesIO(png)).size == (720, 420)
    assert body_fraction(png) > 0.001, f"no body in the picture ({body_fraction(png):.4%})"
    grid_only = json.loads(json.dumps(state))
    scene = grid_only[grid_only[renderer]["state"]["scene"][len("IPY_MODEL_"):]]["state"]
    scene["children"] = [c for c in scene["children"]
                         if grid_only[c[len("IPY_MODEL_"):]]["model_name"] == "GridHelperModel"]
    assert body_fraction(site.scene_png(grid_only, renderer)) < 0.0002, "the grid alone counts as a body"


def test_widgets_without_state_and_unknown_widgets_say_so():
    state = {"a": {"model_name": "VBoxModel", "state": {"children": ["IPY_MODEL_b", "IPY_MODEL_c"]}},
             "b": {"model_name": "FloatProgressModel", "state": {"min": 0, "max": 10, "value": 4}},
             "c": {"model_name": "ColorPickerModel", "state": {}}}
    out = site.widget_html(state, "a")
    assert '<progress max="10" value="4">' in out and "an interactive ColorPicker" in out
    assert "was not saved" in site.widget_html(state, "missing")


@contextlib.contextmanager
def serve(folder: Path):
    handler = functools.partial(type("Quiet", (SimpleHTTPRequestHandler,), {"log_message": lambda *a: None}),
                                directory=str(folder))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


# JS: the page's state once loaded
_PAGE_STATE = """() => {
  const imgs = Array.from(document.querySelectorAll('article img'));
  return {title: document.querySelector('article h1') ? document.querySelector('article h1').innerText : null,
          text: (document.querySelector('article') || document.body).innerText.length,
          images: imgs.length,
          broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src.slice(0, 80)),
          math: document.querySelectorAll('mjx-container').length,
          rawMath: (document.querySelector('article') || document.body).innerText.includes('\\\\begin{')};
}"""


def body_fraction(png: bytes) -> float:
    """The fraction of a picture covered by strokes at least 3 pixels thick that stand out from
    the background: a figure's bones and joints (grey or coloured), not the grid's 1-pixel lines."""
    from PIL import Image

    px = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float32)
    ink = (np.abs(px - px[0, 0]).max(-1) > 40)  # the top-left corner is background
    h, w = ink.shape
    thick = np.ones((h - 2, w - 2), dtype=bool)
    for dy in range(3):
        for dx in range(3):
            thick &= ink[dy:dy + h - 2, dx:dx + w - 2]
    return float(thick.mean())


@pytest.mark.full  # a minute: the fast tier's browser smoke test is notebook 02's player
def test_every_page_renders_in_a_browser(built, artifacts_dir):
    reason = _requirements()
    if reason:
        if os.environ.get("LAB_REQUIRE_BROWSER") == "1":  # set by .ci/run
            pytest.fail(f"LAB_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    shots = artifacts_dir / "site"
    shots.mkdir(exist_ok=True)
    problems, seen = [], {}
    with serve(built) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            console, outside = [], []
            page.on("console", lambda m: console.append(f"{m.type}: {m.text}") if m.type == "error" else None)
            page.on("pageerror", lambda e: console.append(f"pageerror: {e}"))
            page.on("request", lambda r: outside.append(r.url) if not r.url.startswith((base, "data:")) else None)
            page.on("response", lambda r: console.append(f"HTTP {r.status}: {r.url}") if r.status >= 400 else None)
            for stem in PAGES:
                console.clear()
                page.goto(f"{base}/{stem}.html", wait_until="networkidle", timeout=60_000)
                page.evaluate("() => document.querySelectorAll('img').forEach(i => i.loading = 'eager')")
                page.wait_for_function("() => Array.from(document.images).every(i => i.complete)", timeout=30_000)
                if stem != "index":
                    page.wait_for_timeout(300)  # MathJax typesets after load
                state = page.evaluate(_PAGE_STATE)
                seen[stem] = state
                page.screenshot(path=str(shots / f"{stem}.png"))
                if not state["title"] or state["text"] < 500:
                    problems.append(f"{stem}: no title or next to no text ({state})")
                if state["broken"]:
                    problems.append(f"{stem}: images that did not load: {state['broken']}")
                if console:
                    problems.append(f"{stem}: {console[:5]}")
            for stem in PLAYER_PAGES:
                page.goto(f"{base}/{stem}.html", wait_until="networkidle", timeout=60_000)
                scene = page.locator(".lab-player img.lab-scene").first
                scene.scroll_into_view_if_needed()
                png = scene.screenshot(path=str(shots / f"{stem}_player.png"))
                if body_fraction(png) < 0.001:
                    problems.append(f"{stem}: the first 3D player shows no body")
                if page.locator(".lab-player .lab-note").count() == 0:
                    problems.append(f"{stem}: the player has no note that the notebook plays it")
            page.goto(f"{base}/02_canonical_frame.html", wait_until="networkidle")
            page.locator(".lab-player").first.scroll_into_view_if_needed()
            page.screenshot(path=str(shots / "02_canonical_frame_player_page.png"))
        finally:
            browser.close()
    assert not outside, f"requests left the site: {outside[:5]}"
    assert not problems, "\n".join(problems)
    assert PLAYER_PAGES and {"02_canonical_frame", "06_rollouts"} <= set(PLAYER_PAGES)
    # the math is typeset by the site's own MathJax, not left as TeX
    assert seen["03_elbo"]["math"] > 20 and not seen["03_elbo"]["rawMath"], seen["03_elbo"]
    assert sum(s["images"] for s in seen.values()) >= 50
