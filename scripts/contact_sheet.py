"""Contact sheet of the shipped samples: stick figures, a few frames per clip, Z up.

    python scripts/contact_sheet.py --out artifacts/contact_sheet.png [--frames 6] [--source] [--clips walk,run]
    # the CMU corpus, 2 clips per category
    python scripts/contact_sheet.py --corpus 2 --out data_samples/cmu/contact_sheet.png

One row per clip (train clips first, then the held-out test clips), ``--frames`` evenly spaced
frames as side views (world x horizontal, z up, seen from -y, so a body facing +x shows its
right side), plus a last column with the middle frame seen from the front of the body's
heading. Left limbs blue, right limbs red, spine black, ground line at z = 0. ``--source``
draws the DeepMimic skeleton from ``data_samples/raw/`` in grey underneath (placed as the
retargeting places the body) to eyeball that the bones agree.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

import lab.data  # noqa: E402
from lab.geometry.skeleton import SMPL22  # noqa: E402
from lab.io.deepmimic import HUMANOID3D, load_deepmimic_source, source_in_lab_world  # noqa: E402


def _colour(name: str) -> str:
    return "tab:blue" if name.startswith("left") else "tab:red" if name.startswith("right") else "black"


def _draw(ax, pos, skeleton, u, v, lw=1.6, grey=False, z_of_depth=None):
    """Bones of one frame projected onto world axes (u, v); right side drawn on top."""
    for p, c in skeleton.bones():
        name = skeleton.names[c]
        colour = "0.7" if grey else _colour(name)
        z = 1 if grey else (3 if name.startswith("right") else 2)
        ax.plot([pos[p, u], pos[c, u]], [pos[p, v], pos[c, v]], color=colour, lw=lw, zorder=z,
                solid_capstyle="round")


def _heading(motion) -> float:
    """Mean heading (radians about z) of the body's forward axis (SMPL rest +Z) over the clip."""
    fwd = motion.rot[:, 0, :, 2]
    return math.atan2(float(fwd[:, 1].mean()), float(fwd[:, 0].mean()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="artifacts/contact_sheet.png")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--source", action="store_true", help="overlay the DeepMimic skeleton in grey")
    ap.add_argument("--clips", default=None, help="comma-separated subset (default: all, train then test)")
    ap.add_argument("--corpus", type=int, default=0, metavar="N",
                    help="draw the CMU corpus instead: the N longest clips of each category")
    args = ap.parse_args(argv)

    names = list(lab.data.TRAIN) + list(lab.data.TEST)
    labels = {n: f"{n}\n({'test' if n in lab.data.TEST else 'train'})" for n in names}
    if args.clips:
        names = args.clips.split(",")
    corpus = {}
    if args.corpus:
        man = lab.data.corpus_manifest()
        motions = {m.name: m for m in lab.data.load_corpus(None)}
        names = []
        for cat in sorted({c["category"] for c in man["clips"]}):
            clips = sorted((c for c in man["clips"] if c["category"] == cat), key=lambda c: -c["frames"])
            for c in clips[:args.corpus]:
                names.append(c["clip"])
                corpus[c["clip"]] = motions[c["clip"]]
                labels[c["clip"]] = f"{c['clip']} {cat}\n{c['description'][:22]}\n({c['split']})"
    K = args.frames
    fig, axes = plt.subplots(len(names), K + 1, figsize=(1.45 * (K + 1), 1.6 * len(names)), squeeze=False)
    for r, name in enumerate(names):
        m = corpus[name] if corpus else lab.data.load_sample(name)
        pos = m.joint_positions()
        src = None
        if args.source:
            src = source_in_lab_world(load_deepmimic_source(lab.data.SAMPLES_DIR / "raw" / f"humanoid3d_{name}.txt"))
        idx = torch.linspace(0, len(m) - 1, K).round().long().tolist()
        for k, i in enumerate(idx + [idx[K // 2]]):
            ax = axes[r, k]
            if k < K:  # side view: x horizontal, z up
                P, u, v = pos[i], 0, 2
                S = src[i] if src is not None else None
                title = f"t={i / m.fps:.2f}s"
            else:  # front view: look at the body from the front of its mean heading
                h = _heading(m)
                R = torch.tensor([[math.cos(h), math.sin(h), 0.0], [-math.sin(h), math.cos(h), 0.0], [0, 0, 1.0]])
                # body forward -> +x; a camera on +x looking back has +y on its right, so
                # drawing (y, z) shows the body's left on the right, as seen from the front
                P = pos[i] @ R.T
                S = None if src is None else src[i].float() @ R.T
                u, v, title = 1, 2, "front"
            if S is not None:
                _draw(ax, S, HUMANOID3D, u, v, lw=3.5, grey=True)
            _draw(ax, P, SMPL22, u, v)
            cu = float(P[0, u])
            ax.axhline(0.0, color="0.5", lw=0.8, zorder=0)
            ax.set_xlim(cu - 1.0, cu + 1.0)
            ax.set_ylim(-0.15, 1.85)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([0, 1] if k == 0 else [])
            ax.tick_params(labelsize=6)
            ax.set_title(title, fontsize=7, pad=2)
            if k == 0:
                ax.set_ylabel(labels[name], fontsize=7)
    what = "the CMU corpus" if corpus else "data_samples"
    fig.suptitle(f"{what} on SMPL22 (side views from -y, z up; left blue, right red)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    from lab.utils import atomic_path

    with atomic_path(out) as tmp:  # the format follows tmp's extension, the same as out's
        fig.savefig(tmp, dpi=110)
    print("wrote", out)


if __name__ == "__main__":
    main()
