"""The figures of notebook 07: ours beside the paper's numbers (``plot_comparison``), spectra,
samples, the long rollouts' plausibility, the claims' intervals and a regime study's Ψ′ and
active units."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ...eval import metrics as M
from .paper import PAPER, PREFIXES
from .spec import display_name, paper_row


def mean_spectrum(x, fps: float = 30.0, reference=None) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies in Hz, mean over features of the normalised power spectrum) for the
    non-negative frequencies of a (T, D) clip, as ``lab.eval.metrics.power_spectrum`` computes it
    (DC included). Features inactive in ``reference`` (default: ``x``) are left out."""
    x = M.as_float64(x)
    mask = M.active_features(x if reference is None else reference)
    p = M.power_spectrum(x[:, mask]).mean(axis=1)
    f = np.fft.fftfreq(len(x), d=1.0 / fps)
    keep = f >= 0
    return f[keep], p[keep]


def plot_spectra(clips: dict, fps: float = 30.0, reference=None, ax=None, styles: dict | None = None):
    """Mean normalised power spectrum of each (T, D) clip in ``clips`` ({label: array}), log scale."""

    ax = ax or plt.subplots(figsize=(6, 3.5))[1]
    for label, x in clips.items():
        f, p = mean_spectrum(x, fps, reference)
        ax.semilogy(f, p, **({"marker": ".", "label": label} | (styles or {}).get(label, {})))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("mean normalised power")
    ax.legend(fontsize=8)
    return ax


def _paper_values(metric: str, name: str):
    pk = paper_row(name)
    if metric == "e_rec":
        v = PAPER["table2"]["H"].get(pk or "")
        return None if v is None else [v[0]]
    if metric == "pser":
        v = PAPER["table3"]["H"].get(pk or "")
        return None if v is None else [x["pser"] for x in v]
    v = PAPER["table4"]["H"].get(pk or "")
    return None if v is None else list(v)


def plot_comparison(results: dict, metric: str, ax=None, log: bool = False, rows: list[str] | None = None):
    """Ours (solid, with the 95 % interval as an error bar) next to the paper's ACCAD/HumanEva
    numbers (hatched) for every row (default: all, trivial rows included).

    metric: "e_rec" (Table 2), "pser" (Table 3, 3 prefixes) or "diversity" (Table 4, 3 prefixes).
    """

    if metric not in ("e_rec", "pser", "diversity"):
        raise ValueError(f"metric must be 'e_rec', 'pser' or 'diversity', got {metric!r}")
    names = rows or list(results["models"])
    ax = ax or plt.subplots(figsize=(10, 3.4))[1]
    groups = ["teacher-forced"] if metric == "e_rec" else list(PREFIXES)
    keys = ["e_rec"] if metric == "e_rec" else [f"{metric}@{p}" for p in PREFIXES]
    w = 0.8 / (2 * len(groups))
    for i, n in enumerate(names):
        summ = results["models"][n]["summary"]
        paper = _paper_values(metric, n)
        for k, (g, key) in enumerate(zip(groups, keys)):
            e = summ.get(key)
            x0 = i - 0.4 + w * (2 * k + 0.5)
            if e is not None:
                ax.bar(x0, e["mean"], w, color=f"C{k}", label=f"ours {g}" if i == 0 else None,
                       yerr=[[e["mean"] - e["lo"]], [e["hi"] - e["mean"]]], error_kw={"lw": 0.8, "capsize": 2})
            if paper is not None:
                ax.bar(x0 + w, paper[k], w, color=f"C{k}", alpha=0.35, hatch="//", edgecolor=f"C{k}",
                       label=f"paper {g}" if n == "C-aRes-GRU" else None)
    ax.set_xticks(range(len(names)), [display_name(n) for n in names], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel({"e_rec": "e_rec", "pser": "PSER (0 best)", "diversity": "diversity (std)"}[metric])
    if log:
        ax.set_yscale("log")
    if metric == "pser":
        ax.axhline(0, color="grey", lw=0.8)
    ax.legend(fontsize=7, ncol=2)
    return ax


def plot_samples(samples: dict, real: np.ndarray, feature: int = 2, fps: float = 30.0, axes=None,
                 ylabel: str = "pelvis z, canonical frame (m)"):
    """One feature over time of each model's generated samples (colours) against the real clip (black).

    samples: {model: (S, T-1, 135)} continuations from the first frame of ``real`` (T, 135).
    """

    names = list(samples)
    if axes is None:
        cols = min(4, len(names))
        _, axes = plt.subplots(-(-len(names) // cols), cols, figsize=(3 * cols, 2.2 * -(-len(names) // cols)),
                               sharex=True, sharey=True, squeeze=False)
    axes = np.asarray(axes).reshape(-1)
    t = np.arange(len(real)) / fps
    for ax, n in zip(axes, names):
        ax.plot(t, real[:, feature], color="k", lw=2, label="real")
        for s in samples[n]:
            ax.plot(t, np.concatenate([real[:1, feature], s[:, feature]]), lw=1)
        ax.set_title(display_name(n), fontsize=9)
    for ax in axes[len(names):]:
        ax.axis("off")
    for ax in axes[: len(names)]:  # the time axis, under the bottom row of panels
        spec = ax.get_subplotspec()
        if spec is None or spec.is_last_row():
            ax.set_xlabel("time (s)")
    axes[0].set_ylabel(ylabel)
    axes[0].legend(fontsize=7)
    axes[0].figure.tight_layout()
    return axes


def plot_plausibility(results: dict, ax=None, measures: tuple[str, ...] | None = None):
    """Heat map of the long rollouts: for every row (y) the fraction of its rollouts (all seeds)
    that pass each plausibility measure (x), and "plausible" (all of them) first."""

    names = list(results["models"])
    found = [k[5:] for k in results["models"][names[0]]["summary"] if k.startswith("pass:")]
    cols = ["plausible"] + list(measures or found)
    grid = np.full((len(names), len(cols)), np.nan)
    for i, n in enumerate(names):
        summ = results["models"][n]["summary"]
        for j, c in enumerate(cols):
            e = summ.get("plausible" if c == "plausible" else f"pass:{c}")
            if e is not None:
                grid[i, j] = e["mean"]
    ax = ax or plt.subplots(figsize=(1.0 + 0.62 * len(cols), 0.9 + 0.33 * len(names)))[1]
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(len(names)):
        for j in range(len(cols)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(cols)), cols, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), [display_name(n) for n in names], fontsize=8)
    ax.set_title(f"fraction of {results['config']['long_s']:g}-s rollouts passing (blank: does not apply)", fontsize=9)
    ax.figure.colorbar(im, ax=ax, fraction=0.03)
    return ax


def plot_claims(claims: list[dict], ax=None):
    """Every pair of every claim: the difference A - B with its 95 % interval over A + B (the
    figures are all >= 0, so the mean lies in [-1, 1]), signed so that the claim holds to the
    right of 0 (green: reproduced, red: contradicted, grey: undecided)."""

    rows = [(c, p) for c in claims for p in c["pairs"] if "diff" in p]
    ax = ax or plt.subplots(figsize=(8, 0.5 + 0.28 * len(rows)))[1]
    colour = {"reproduced": "tab:green", "contradicted": "tab:red", "undecided": "tab:grey"}
    labels = []
    for i, (c, p) in enumerate(rows):
        d = p["diff"]
        sign = -1.0 if c["better"] == "lower" else 1.0
        lo, hi = sorted((sign * d["lo"], sign * d["hi"]))
        scale = max(abs(p["a_mean"]) + abs(p["b_mean"]), 1e-12)  # every figure is >= 0: the mean lies in [-1, 1]
        ax.plot([lo / scale, hi / scale], [i, i], color=colour[p["verdict"]], lw=3)
        ax.plot([sign * d["mean"] / scale], [i], "o", color=colour[p["verdict"]], ms=4)
        labels.append(f"{c['key']}: {display_name(p['a'])} vs {display_name(p['b'])}")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(range(len(rows)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("(A − B) / (A + B), signed in the claim's favour: mean and 95 % interval")
    return ax


def plot_kl_study(kl_results: dict, axes=None):
    """A regime study (the KL study, or the VQ study): Ψ's gradient factor at the KL each regime ends with (left), and
    each regime's fraction of active latent units (right), means and 95 % intervals."""

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    regimes = kl_results["regimes"]
    for r, row in kl_results["models"].items():
        S = row["summary"]
        grad = S["psi_grad_sequence" if regimes[r]["reduction"] == "sum" else "psi_grad_element"]
        kl = S["kl"]
        marker = "o" if r.startswith("psi") else "s"
        colour = {0.01: "C5", 0.1: "C4", 1.0: "C0", 100.0: "C1", 1000.0: "C3"}.get(regimes[r]["lambda_kl"], "C7") \
            if "-seq-" in r else "C2"
        axes[0].errorbar(kl["mean"], grad["mean"], xerr=[[kl["mean"] - kl["lo"]], [kl["hi"] - kl["mean"]]],
                         yerr=[[grad["mean"] - grad["lo"]], [grad["hi"] - grad["mean"]]], fmt=marker, color=colour,
                         mfc="none" if r.startswith("kl") else colour, label=row["description"])
        au = S.get("active_fraction")
        if au is not None:
            i = list(kl_results["models"]).index(r)
            axes[1].bar(i, au["mean"], color=colour, alpha=1.0 if r.startswith("psi") else 0.45,
                        yerr=[[au["mean"] - au["lo"]], [au["hi"] - au["mean"]]], capsize=2)
    axes[0].set_xscale("log")
    axes[0].axhline(1, color="k", lw=0.8, ls="--")
    axes[0].set_xlabel("KL per window (nats), the trained model on the test clips")
    axes[0].set_ylabel("Ψ′ at the KL Ψ is applied to")
    axes[0].legend(fontsize=6)
    names = list(kl_results["models"])
    axes[1].set_xticks(range(len(names)), names, rotation=40, ha="right", fontsize=7)
    axes[1].set_ylabel("fraction of active latent units")
    axes[0].figure.tight_layout()
    return axes

