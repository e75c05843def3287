"""Block diagram of the two-stream VRNN, drawn from ``VRNNConfig`` (the wiring of ``lab.models.vrnn``).

    fig, ax = draw_vrnn(VRNNConfig())        # notebook 05

Blue = translation stream, orange = pose stream (the colours of the paper's Fig. 2); circles are
concatenations, the dashed arrow is sampling, loops on the RNN boxes are their recurrent states.
Each box is labelled with the layer and its output width for the given config.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch

from ..models.vrnn import VRNNConfig

__all__ = ["draw_vrnn", "STREAM_COLORS"]

STREAM_COLORS = {"t": "#1f77b4", "p": "#ff7f0e"}


def _box(ax, x, y, text, color, w=1.25, h=0.62):
    ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.04", fc=color + "22",
                                ec=color, lw=1.5))
    ax.text(x, y, text, ha="center", va="center", fontsize=8.5)


def _circle(ax, x, y, color):
    ax.add_patch(Circle((x, y), 0.13, fc="white", ec=color, lw=1.5))


def _arrow(ax, a, b, color="#444444", dashed=False, rad=0.0, lw=1.2):
    ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=10, color=color, lw=lw,
                                 linestyle="--" if dashed else "-", connectionstyle=f"arc3,rad={rad}",
                                 shrinkA=2, shrinkB=2))


def draw_vrnn(config: VRNNConfig | None = None, ax=None):
    """Draw one time step i -> i+1 of ``TwoStreamVRNN(config)``. Returns (figure, axes)."""
    c = config or VRNNConfig()
    cell = c.rnn.upper()
    if ax is None:
        fig, ax = plt.subplots(figsize=(15, 4.6))
    else:
        fig = ax.figure
    rows = {"t": 1.35, "p": -1.35}  # translation on top, pose below
    width = {"t": dict(emb=c.trans_embed, hid=c.trans_hidden, lat=c.trans_latent, out=3),
             "p": dict(emb=c.pose_embed, hid=c.pose_hidden, lat=c.pose_latent, out=132)}
    inputs = {"t": "$r^t_i$ (3)\n$[dx, dy, z]$", "p": "$r^p_i$ (132)\n22 x 6D"}
    HALF = dict(inp=0.67, emb=0.84, cat1=0.13, enc=0.67, post=0.77, z=0.67, cat2=0.13, dec=0.77, out=0.77,
                res=0.79, nxt=0.69)  # half widths incl. the rounded pad, where arrows start/end
    X = dict(inp=0.0, emb=1.7, cat1=2.85, enc=3.9, post=5.5, z=7.0, cat2=8.1, dec=9.3, out=11.0, res=12.6, nxt=14.1)
    for s, y in rows.items():
        col, k, o = STREAM_COLORS[s], width[s], "p" if s == "t" else "t"
        _box(ax, X["inp"], y, inputs[s], col)
        _box(ax, X["emb"], y, f"normalise\n$e^{s}=\\sigma(W^{s}n^{s}_i)$ ({k['emb']})", col, w=1.6)
        _circle(ax, X["cat1"], y, col)
        _box(ax, X["enc"], y, f"{cell}$^{s}_{{enc}}$ ({k['hid']})\n$h^{s}_i$", col)
        _box(ax, X["post"], y, f"Linear\n$\\mu^{s}_i, \\log\\sigma^{{2,{s}}}_i$ ({k['lat']})", col, w=1.45)
        _box(ax, X["z"], y, f"$z^{s}_{{i+1}} = \\mu + \\sigma\\epsilon$\n({k['lat']})", col)
        _circle(ax, X["cat2"], y, col)
        _box(ax, X["dec"], y, f"$\\sigma(V^{s}\\,\\cdot)$, {cell}$^{s}_{{dec}}$\n$g^{s}_i$ ({k['hid']})", col, w=1.45)
        _box(ax, X["out"], y, f"$f^{s}_i$ = Linear,\n$\\sigma$, Linear ({k['out']})", col, w=1.45)
        _box(ax, X["res"], y, "$\\alpha$-residual\n$\\alpha n_i + (1-\\alpha) f_i$", col, w=1.5)
        _box(ax, X["nxt"], y, f"$r^{s}_{{i+1}}$\n(de-normalise)", col, w=1.3)
        for a, b in (("inp", "emb"), ("emb", "cat1"), ("cat1", "enc"), ("enc", "post"), ("post", "z"),
                     ("z", "cat2"), ("cat2", "dec"), ("dec", "out"), ("out", "res"), ("res", "nxt")):
            _arrow(ax, (X[a] + HALF[a], y), (X[b] - HALF[b], y), col, dashed=(a == "post"))
        # cross-conditioning: the other stream's embedding / latent sample enters the concatenation
        yo = rows[o]
        _arrow(ax, (X["emb"] + 0.3, yo + (0.31 if o == "p" else -0.31)), (X["cat1"], y - (0.13 if s == "t" else -0.13)),
               STREAM_COLORS[o], rad=0.0)
        _arrow(ax, (X["z"] + 0.3, yo + (0.31 if o == "p" else -0.31)), (X["cat2"], y - (0.13 if s == "t" else -0.13)),
               STREAM_COLORS[o], rad=0.0)
        # recurrence of the two RNNs, and the residual's skip from n_i
        sgn = 1 if s == "t" else -1
        for key in ("enc", "dec"):
            _arrow(ax, (X[key] + 0.35, y + sgn * 0.33), (X[key] - 0.35, y + sgn * 0.33), col, rad=sgn * 1.6)
        _arrow(ax, (X["emb"] + 0.2, y + sgn * 0.35), (X["res"] - 0.2, y + sgn * 0.35), "#888888", rad=-sgn * 0.1,
               lw=0.9)
    ax.text(X["enc"], 0.0, "encoder: $q(z_{i+1} \\mid X_{1:i})$", ha="center", va="center", fontsize=9, style="italic")
    ax.text(X["dec"] + 0.9, 0.0, "decoder: $p(x_{i+1} \\mid Z_{2:i+1}, X_{1:i})$", ha="center", va="center",
            fontsize=9, style="italic")
    ax.text(X["res"] - 0.9, 2.35, f"skip: $n_i$ (alpha = {c.alpha:g})", ha="center", fontsize=8,
            color="#666666")
    ax.set_xlim(-0.8, 14.9)
    ax.set_ylim(-2.6, 2.7)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"Two-stream VRNN, one step i -> i+1 ({cell}; blue: translation stream, orange: pose stream; "
                 f"o: concatenation; dashed: sampling)", fontsize=10)
    return fig, ax
