"""The course site: ``python -m lab.site --out dist/site`` (``make site``).

A static, offline website of the course built with Sphinx and MyST-NB from the notebooks as they
are committed: their stored outputs are rendered, and nothing is executed
(``nb_execution_mode = "off"``). The front page is the syllabus (the course map read from the
notebooks' headers, ``lab.notebooks.course_map``); each notebook is a page.

Widgets need a kernel, and their JavaScript would come from a CDN, so the site draws each saved
widget from the state the notebook stores (``metadata.widgets``) instead, without JavaScript:
text and HTML widgets as their HTML, progress bars as ``<progress>``, sliders, menus and buttons as
disabled controls showing their value, Output widgets as their saved outputs, and a pythreejs
renderer (``lab.viz.MotionPlayer``'s 3D view) as a picture of its saved scene, projected through
its saved camera (``scene_png``). The player's saved state holds the frame it showed, not the
clip (the Python side sends each frame as it plays), so the site shows that frame, the pelvis
trail and the legend, with a note that the notebook plays it. MathJax is served from the site
itself (``sphinx-mathjax-offline``).
"""

from __future__ import annotations

import argparse
import base64
import html
import io
import math
import pathlib
import shutil
import sys

import numpy as np

from .notebooks import NOTEBOOKS_DIR, course_map

__all__ = ["build", "scene_png", "site_notebook", "syllabus", "widget_html"]

ROOT = NOTEBOOKS_DIR.parent
DEFAULT_OUT = ROOT / "dist" / "site"
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"
PLAYER_NOTE = "the 3D player's saved frame; run the notebook in JupyterLab to play it and turn the view"

CONF = '''\
# Written by lab.site: the course site's Sphinx configuration (the notebooks are never executed).
project = "Perpetual Motion Lab"
author = "Perpetual Motion Lab contributors"
copyright = "Perpetual Motion Lab contributors (MIT licence); CMU motion capture data: mocap.cs.cmu.edu"
extensions = ["myst_nb", "sphinx-mathjax-offline"]
nb_execution_mode = "off"
nb_ipywidgets_js = {}  # widgets are drawn from their saved state by lab.site, with no JavaScript
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
html_theme = "furo"
html_title = "Perpetual Motion Lab"
html_static_path = ["_static"]
html_css_files = ["site.css"]
html_favicon = "_static/favicon.png"
exclude_patterns = ["_build"]
suppress_warnings = ["myst.header", "mystnb.unknown_mime_type"]
'''

CSS = """\
.lab-widget { border: 1px solid #ddd; border-radius: 4px; padding: 6px; margin: 4px 0; background: #fafafa; }
.lab-box-h { display: flex; flex-direction: row; flex-wrap: wrap; gap: 8px; align-items: center; }
.lab-box-v { display: flex; flex-direction: column; gap: 4px; }
.lab-player img { max-width: 100%; height: auto; display: block; }
.lab-note { font-size: 0.85em; color: #666; font-style: italic; }
.lab-control { font-size: 0.9em; color: #444; }
.lab-widget progress { width: 14em; }
"""


# --- saved widget state ------------------------------------------------------------------------


def _ref(value) -> str | None:
    return value[len("IPY_MODEL_"):] if isinstance(value, str) and value.startswith("IPY_MODEL_") else None


def _array(model: dict, key: str) -> np.ndarray:
    """A binary-buffer trait of a saved widget model (pythreejs arrays) as a numpy array."""
    spec = model["state"][key]
    for buf in model.get("buffers", []):
        if buf["path"][0] == key:
            raw = base64.b64decode(buf["data"])
            return np.frombuffer(raw, dtype=spec["dtype"]).reshape(spec["shape"])
    if isinstance(spec, list):
        return np.asarray(spec, dtype=np.float32)
    raise KeyError(f"saved widget {model['model_name']} has no buffer for {key!r}")


def _rgb(color: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(color)


class _Camera:
    """A pythreejs PerspectiveCamera looking at an OrbitControls target: world -> pixels."""

    def __init__(self, cam: dict, target, width: int, height: int):
        self.pos = np.asarray(cam["position"], dtype=np.float64)
        up = np.asarray(cam.get("up", (0, 0, 1)), dtype=np.float64)
        self.forward = np.asarray(target, dtype=np.float64) - self.pos
        self.forward /= np.linalg.norm(self.forward)
        self.right = np.cross(self.forward, up)
        self.right /= np.linalg.norm(self.right)
        self.up = np.cross(self.right, self.forward)
        self.near = float(cam.get("near", 0.05))
        self.tan = math.tan(math.radians(float(cam.get("fov", 45.0))) / 2)
        self.width, self.height = width, height

    def camera_space(self, pts: np.ndarray) -> np.ndarray:
        d = np.asarray(pts, dtype=np.float64) - self.pos
        return np.stack([d @ self.right, d @ self.up, d @ self.forward], -1)

    def pixels(self, cam_pts: np.ndarray) -> np.ndarray:
        z = np.maximum(cam_pts[..., 2], 1e-9)
        aspect = self.width / self.height
        x = cam_pts[..., 0] / (z * self.tan * aspect)
        y = cam_pts[..., 1] / (z * self.tan)
        return np.stack([(x + 1) / 2 * self.width, (1 - y) / 2 * self.height], -1)

    def segments(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel segments (N, 2, 2) of world segments a -> b clipped at the near plane, and their
        mean depth (N,)."""
        ca, cb = self.camera_space(a), self.camera_space(b)
        keep = (ca[:, 2] > self.near) | (cb[:, 2] > self.near)
        ca, cb = ca[keep], cb[keep]
        for p, q in ((ca, cb), (cb, ca)):  # move the end behind the near plane onto it
            behind = p[:, 2] <= self.near
            t = (self.near - p[behind, 2]) / (q[behind, 2] - p[behind, 2])
            p[behind] = p[behind] + t[:, None] * (q[behind] - p[behind])
        return np.stack([self.pixels(ca), self.pixels(cb)], 1), (ca[:, 2] + cb[:, 2]) / 2


def _quat_rotate(q, pts: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return pts @ r.T


def _grid_lines(grid: dict):
    """GridHelper's lines (world coordinates) and whether each is a centre line."""
    size, n = float(grid["size"]), int(grid["divisions"])
    ticks = np.linspace(-size / 2, size / 2, n + 1)
    a, b, centre = [], [], []
    for t in ticks:  # three.js draws the grid in its XZ plane
        a += [(-size / 2, 0, t), (t, 0, -size / 2)]
        b += [(size / 2, 0, t), (t, 0, size / 2)]
        centre += [abs(t) < 1e-9] * 2
    a, b = np.asarray(a), np.asarray(b)
    q, pos = grid.get("quaternion", (0, 0, 0, 1)), np.asarray(grid.get("position", (0, 0, 0)))
    return _quat_rotate(q, a) + pos, _quat_rotate(q, b) + pos, np.asarray(centre)


def scene_png(state: dict, renderer_id: str, dpi: int = 100) -> bytes:
    """A PNG of the saved pythreejs ``Renderer`` ``renderer_id``: its scene's lines, line segments,
    points and grids, seen through its camera from its OrbitControls' target."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    rend = state[renderer_id]["state"]
    width, height = int(rend.get("_width", rend.get("width", 720))), int(rend.get("_height", rend.get("height", 420)))
    cam = state[_ref(rend["camera"])]["state"]
    target = (0.0, 0.0, 0.0)
    for c in rend.get("controls", []):
        ctl = state[_ref(c)]["state"]
        if "target" in ctl:
            target = ctl["target"]
    camera = _Camera(cam, target, width, height)
    scene = state[_ref(rend["scene"])]["state"]

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.axis("off")
    background = scene.get("background") or "#ffffff"
    fig.patch.set_facecolor(background)
    px = 72.0 / dpi  # points per pixel
    layers = []  # (depth, draw) drawn far to near
    for child in scene.get("children", []):
        model = state[_ref(child)]
        name, s = model["model_name"], model["state"]
        if name == "GridHelperModel":
            a, b, centre = _grid_lines(s)
            segs, _ = camera.segments(a, b)
            cols = [_rgb(s.get("colorCenterLine", "#444444")) if c else _rgb(s.get("colorGrid", "#888888"))
                    for c in centre[: len(segs)]]
            layers.append((np.inf, lambda segs=segs, cols=cols: ax.add_collection(
                LineCollection(segs, colors=cols, linewidths=1 * px))))
        elif name in ("LineSegments2Model", "LineModel", "LineSegmentsModel", "PointsModel"):
            geom = state[_ref(s["geometry"])]
            mat = state[_ref(s["material"])]["state"]
            if geom["model_name"] == "LineSegmentsGeometryModel":
                seg = _array(geom, "positions").reshape(-1, 2, 3)
                a, b = seg[:, 0], seg[:, 1]
                colors = None
            else:
                attrs = geom["state"]["attributes"]
                pos = _array(state[_ref(attrs["position"])], "array").reshape(-1, 3)
                colors = _array(state[_ref(attrs["color"])], "array").reshape(-1, 3) if "color" in attrs else None
                if name == "PointsModel":
                    cpts = camera.camera_space(pos)
                    front = cpts[:, 2] > camera.near
                    xy = camera.pixels(cpts[front])
                    diam = float(mat.get("size", 0.1)) * (height / 2) / cpts[front, 2] \
                        if mat.get("sizeAttenuation", True) else np.full(len(xy), float(mat.get("size", 1.0)))
                    col = _rgb(mat.get("color", "#000000"))
                    # a hair nearer than the figure's bones, so that the joints are drawn over them
                    layers.append((float(cpts[front, 2].mean()) - 1e-3 if front.any() else np.inf,
                                   lambda xy=xy, d=diam, col=col: ax.scatter(
                                       xy[:, 0], xy[:, 1], s=(d * px) ** 2, color=col, edgecolors="none")))
                    continue
                if name == "LineModel":
                    a, b = pos[:-1], pos[1:]
                    colors = colors[:-1] if colors is not None else None
                else:
                    a, b = pos[0::2], pos[1::2]
                    colors = colors[0::2] if colors is not None else None
            segs, depth = camera.segments(a, b)
            use_vertex = colors is not None and mat.get("vertexColors", "NoColors") != "NoColors"
            cols = [tuple(map(float, c)) for c in colors[: len(segs)]] if use_vertex else _rgb(mat.get("color", "#000"))
            lw = float(mat.get("linewidth", 1.0))
            layers.append((float(depth.mean()) if len(depth) else np.inf,
                           lambda segs=segs, cols=cols, lw=lw: ax.add_collection(
                               LineCollection(segs, colors=cols, linewidths=lw * px, capstyle="round"))))
    for _, draw in sorted(layers, key=lambda item: -item[0]):
        draw()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor=background)
    return buf.getvalue()


# --- widgets as static HTML --------------------------------------------------------------------

_BOXES = {"HBoxModel": "lab-box-h", "VBoxModel": "lab-box-v", "BoxModel": "lab-box-v", "GridBoxModel": "lab-box-h"}
_SLIDERS = ("IntSliderModel", "FloatSliderModel", "FloatLogSliderModel", "IntRangeSliderModel",
            "FloatRangeSliderModel", "SelectionSliderModel", "SelectionRangeSliderModel")
_CHOICES = ("DropdownModel", "SelectModel", "RadioButtonsModel", "ToggleButtonsModel")
_TEXTS = ("TextModel", "TextareaModel", "IntTextModel", "FloatTextModel", "BoundedIntTextModel",
          "BoundedFloatTextModel", "PasswordModel")


def _label(s: dict) -> str:
    d = s.get("description", "")
    return f'<span class="lab-control">{html.escape(d)}</span> ' if d else ""


def _value_text(s: dict) -> str:
    v = s.get("value")
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return " – ".join(f"{x:.4g}" if isinstance(x, float) else str(x) for x in v)
    return "" if v is None else str(v)


def widget_html(state: dict, model_id: str, outputs_html=None) -> str:
    """Static HTML for saved widget ``model_id`` and its children (see the module docstring).
    ``outputs_html(outputs)`` renders an Output widget's saved outputs."""
    model = state.get(model_id)
    if model is None:
        return '<span class="lab-note">(a widget whose state was not saved)</span>'
    name, s = model["model_name"], model["state"]
    classes = s.get("_dom_classes", [])
    if name in _BOXES:
        inner = "".join(widget_html(state, _ref(c), outputs_html) for c in s.get("children", []) if _ref(c))
        extra = " lab-player" if "motion-player" in classes else ""
        note = f'<div class="lab-note">{PLAYER_NOTE}</div>' if "motion-player" in classes else ""
        return f'<div class="{_BOXES[name]}{extra}">{inner}{note}</div>'
    if name == "RendererModel":
        png = base64.b64encode(scene_png(state, model_id)).decode()
        return f'<img class="lab-scene" alt="3D view (saved frame)" src="data:image/png;base64,{png}">'
    if name in ("HTMLModel", "HTMLMathModel"):
        return f"<div>{_label(s)}{s.get('value', '')}</div>"
    if name == "LabelModel":
        return f"<div>{html.escape(str(s.get('value', '')))}</div>"
    if name in ("FloatProgressModel", "IntProgressModel"):
        lo, hi, v = float(s.get("min", 0)), float(s.get("max", 100)), float(s.get("value", 0))
        return f'{_label(s)}<progress max="{hi - lo:g}" value="{v - lo:g}"></progress>'
    if name in _SLIDERS:
        v = s.get("value")
        where = "".join(f' {k}="{s[k]:g}"' for k in ("min", "max", "step") if isinstance(s.get(k), (int, float)))
        where += f' value="{v:g}"' if isinstance(v, (int, float)) else ""
        return (f'<span class="lab-control">{_label(s)}<input type="range" disabled{where}> '
                f"{html.escape(_value_text(s))}</span>")
    if name in _CHOICES:
        labels, i = s.get("_options_labels", []), s.get("index")
        chosen = labels[i] if isinstance(i, int) and 0 <= i < len(labels) else ""
        return f'<span class="lab-control">{_label(s)}<select disabled><option>{html.escape(str(chosen))}' \
               f"</option></select></span>"
    if name in _TEXTS:
        return f'<span class="lab-control">{_label(s)}<input disabled value="{html.escape(_value_text(s))}"></span>'
    if name in ("ButtonModel", "ToggleButtonModel"):
        return f"<button disabled>{html.escape(s.get('description', '') or s.get('icon', ''))}</button>"
    if name == "PlayModel":
        return '<button disabled title="run the notebook to play">&#9654;</button>'
    if name == "CheckboxModel":
        checked = " checked" if s.get("value") else ""
        return f'<label class="lab-control"><input type="checkbox" disabled{checked}> ' \
               f"{html.escape(s.get('description', ''))}</label>"
    if name == "OutputModel":
        return f"<div>{outputs_html(s.get('outputs', [])) if outputs_html else ''}</div>"
    if name == "ImageModel":
        return '<span class="lab-note">(an image widget)</span>'
    return f'<span class="lab-note">(an interactive {html.escape(name.removesuffix("Model"))}: run the notebook)</span>'


def _outputs_html(state: dict, outputs: list) -> str:
    """Saved notebook outputs (inside an Output widget) as HTML."""
    parts = []
    for o in outputs:
        kind, data = o.get("output_type"), o.get("data", {})
        if kind == "stream":
            text = o["text"] if isinstance(o["text"], str) else "".join(o["text"])
            parts.append(f"<pre>{html.escape(text)}</pre>")
        elif kind == "error":
            parts.append(f"<pre>{html.escape(o.get('ename', ''))}: {html.escape(o.get('evalue', ''))}</pre>")
        elif WIDGET_VIEW in data:
            parts.append(widget_html(state, data[WIDGET_VIEW]["model_id"], lambda outs: _outputs_html(state, outs)))
        elif "image/png" in data:
            png = data["image/png"] if isinstance(data["image/png"], str) else "".join(data["image/png"])
            parts.append(f'<img alt="figure" src="data:image/png;base64,{png.strip()}">')
        elif "text/html" in data:
            parts.append("".join(data["text/html"]))
        elif "text/markdown" in data:
            from markdown_it import MarkdownIt

            parts.append(MarkdownIt("commonmark").enable("table").render("".join(data["text/markdown"])))
        elif "text/plain" in data:
            parts.append(f"<pre>{html.escape(''.join(data['text/plain']))}</pre>")
    return "".join(parts)


def site_notebook(nb):
    """A copy of notebook ``nb`` (an nbformat node) for the site: each widget output replaced by
    its static HTML (``widget_html``), the saved widget state dropped."""
    import copy

    import nbformat

    out = copy.deepcopy(nb)
    state = nb.metadata.get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})
    for cell in out.cells:
        if cell.cell_type != "code":
            continue
        new = []
        for o in cell.get("outputs", []):
            data = o.get("data", {})
            if WIDGET_VIEW in data:
                body = widget_html(state, data[WIDGET_VIEW]["model_id"], lambda outs: _outputs_html(state, outs))
                new.append(nbformat.v4.new_output("display_data",
                                                  data={"text/html": f'<div class="lab-widget">{body}</div>'}))
            else:
                new.append(o)
        cell.outputs = new
    out.metadata.pop("widgets", None)
    return out


# --- the syllabus and the build ----------------------------------------------------------------


def _favicon() -> bytes:
    """A 32-pixel icon: a red stick figure's head and body on white (so no page asks for a
    favicon.ico the site does not have)."""
    from PIL import Image, ImageDraw

    img = Image.new("RGBA", (32, 32), (255, 255, 255, 0))
    d = ImageDraw.Draw(img)
    red = (214, 39, 40, 255)
    d.ellipse((12, 2, 20, 10), fill=red)
    for line in (((16, 10), (16, 20)), ((16, 20), (10, 30)), ((16, 20), (22, 30)), ((8, 14), (24, 14))):
        d.line(line, fill=red, width=3)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()



def syllabus(notebooks_dir: str | pathlib.Path = NOTEBOOKS_DIR) -> str:
    """The site's front page (MyST Markdown): what the course is, the course map, the toctree."""
    entries = course_map(notebooks_dir)
    rows = [f"| [{e.name.split('_')[0]} · {e.title}]({e.name.removesuffix('.ipynb')}) | "
            f"{e.prerequisites.rstrip('.')} | ~{e.minutes} min | {e.execute_s} s |" for e in entries]
    minutes, seconds = sum(e.minutes for e in entries), sum(e.execute_s for e in entries)
    toctree = "\n".join(e.name.removesuffix(".ipynb") for e in entries)
    return f"""# Perpetual Motion Lab: the course

A course on one research paper, *Perpetual Motion: Generating Unbounded Human Motion* (Yan Zhang,
Michael J. Black, Siyu Tang, 2020): a two-stream variational recurrent network that generates
endless, varied human motion from as little as one pose. Each notebook explains a part of the
paper, implements it with the lab's Python library and checks the paper's claims with numbers.

These pages are the notebooks as they are stored, executed, with their outputs: they are for
reading. To run them, change them and answer the exercises, set the lab up on your machine
(`make lab`, or `make lab-student` for the student edition) and start with notebook 00. The 3D
players show the frame they were saved at; in JupyterLab they play and turn.

## Syllabus

Prerequisites: Python and PyTorch tensors, a little linear algebra (rotation matrices) and
probability (Gaussian densities, the KL divergence). Everything runs on a laptop CPU.

| notebook | needs first | a student's time | executing it (2 cores) |
| --- | --- | --- | --- |
{chr(10).join(rows)}
| **all {len(entries)}** | | **~{minutes / 60:.1f} h** | **{seconds / 60:.0f} min** |

The students' times are the notebooks' own estimates for reading, running and answering the short
exercises; the optional projects take longer. 02b comes right after 02 because notebooks 05 and 06
train on and sample from the corpus it describes; no later notebook needs 04b, 08 or 09.

```{{toctree}}
:maxdepth: 1
:hidden:

{toctree}
```
"""


def build(out: str | pathlib.Path = DEFAULT_OUT, notebooks_dir: str | pathlib.Path = NOTEBOOKS_DIR,
          work: str | pathlib.Path | None = None, quiet: bool = True) -> pathlib.Path:
    """Write the site to ``out`` (its pages' sources to ``work``, default ``out`` + "-src");
    returns the path of its front page. Raises RuntimeError if Sphinx fails."""
    import nbformat
    from sphinx.cmd.build import build_main

    out, notebooks_dir = pathlib.Path(out), pathlib.Path(notebooks_dir)
    work = pathlib.Path(work) if work else out.with_name(out.name + "-src")
    if work.exists():
        shutil.rmtree(work)
    (work / "_static").mkdir(parents=True)
    (work / "conf.py").write_text(CONF, encoding="utf-8")
    (work / "_static" / "site.css").write_text(CSS, encoding="utf-8")
    (work / "_static" / "favicon.png").write_bytes(_favicon())
    (work / "index.md").write_text(syllabus(notebooks_dir), encoding="utf-8")
    for path in sorted(notebooks_dir.glob("*.ipynb")):
        nbformat.write(site_notebook(nbformat.read(path, as_version=4)), work / path.name)
    html_dir = work / "_build" / "html"  # MyST-NB writes the figures beside it, in _build/jupyter_execute
    args = ["-b", "html", "-d", str(work / "_build" / "doctrees"), str(work), str(html_dir)] + (["-q"] if quiet else [])
    if build_main(args) != 0:
        raise RuntimeError(f"sphinx-build failed for {work} (rerun with --verbose)")
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(html_dir, out)
    return out / "index.html"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default: dist/site)")
    parser.add_argument("--verbose", action="store_true", help="show Sphinx's progress")
    args = parser.parse_args(argv)
    try:
        index = build(args.out, quiet=not args.verbose)
    except (RuntimeError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote the course site to {args.out} (open {index})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
