# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 08 · Ablations: α-residual, KL weight, Charbonnier KL, GRU vs LSTM
#
# Four design choices of the paper's C-model, each one knob here:
#
# * the **α-residual** (Sec. 3.2): the network predicts a correction to the current frame,
#   $\mathbf{n}_{i+1} = \alpha\,\mathbf{n}_i + (1-\alpha)\,f(\cdot)$ (normalised features); $\alpha = 0$
#   is a plain autoregressive output, the paper uses $\alpha = 0.9$;
# * the **KL weight** $\lambda_{KL}$ in $\mathcal{L} = L_{rec} + \lambda_{KL}\,L_{KL} + \lambda_{vp} L_{vp}$;
# * the **KL term** (Sec. 3.3, Eq. 7): the standard $\mathrm{KL}(q\|\mathcal{N}(0, I))$ per window, the
#   paper's Charbonnier-penalised $\Psi\big(\sum_t \mathrm{KL}_t\big)$, $\Psi(s) = \sqrt{1+s^2}-1$, which
#   pushes less once the KL is small and is meant to avoid **posterior collapse** (latent units the
#   decoder ignores), or Ψ of the per-element KL (the first author's later code, notebook 04);
# * the **RNN cell**, GRU or LSTM (Tab. 2–4 compare both).
#
# Set them with the sliders and press **Train**: a small two-stream VRNN (≈ 0.2 M parameters)
# trains for 400 steps on the CMU corpus's training subjects — once from **each seed** of the
# seed range (two by default), because one run cannot tell the effect of a knob from the noise of
# its random initialisation. Each run is evaluated with notebook 07's evaluator
# (`lab.runs.experiments.evaluate`) on 15 four-second clips of the held-out subjects (two per activity),
# and 60 s of its motion from four of them are judged by the plausibility measures of notebook 06;
# its rollouts play below. Every run is cached on disk (`.cache/ablations/`), so going back to
# one you trained is instant. Instructors can fill the cache before class with
# `python -m lab ablations --grid` (48 configurations from 2 seeds) and list it with
# `python -m lab ablations --list`.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - change one design choice of the C-model at a time (α-residual, λ_KL, KL term, cell) and train it from several seeds
# - tell a knob's effect from seed noise by the spread over seeds
# - read e_rec, PSER, diversity, active units and plausibility against one knob at a time
# - explain why a low teacher-forced e_rec is no evidence of a good generator
# - judge where the Charbonnier KL changes collapse and where it cannot
#
# **Prerequisites.** 04 (the Charbonnier KL, collapse), 05 (training), 06 (plausibility) and 07 (the metrics).
#
# **Time.** about 45 min on a 2-core laptop (executing the notebook: 92 s, measured).

# %%
import numpy as np
import torch
from IPython.display import Markdown, display

from lab.apps.ablation_app import AblationApp
from lab.runs import ablation as A
from lab.runs import experiments as E
from lab.utils import seed_everything
from lab.viz import figure_image

torch.set_num_threads(1)
seed_everything(0)
cfg = A.AblationConfig()
print(cfg)
print("seeds of each configuration (default):", A.DEFAULT_SEEDS)
print("cache key:", len(A.config_key(cfg)), "hex digits; cache folder:", A.CACHE_DIR.relative_to(A.ROOT))

# %% [markdown]
# Besides the four knobs, a run fixes its seed and its size (steps, batch, widths, the test
# clips): the key hashes all of it **and** the source of the training and evaluation code, so an
# edited model never serves a stale cached row. The seeds of one configuration share everything
# but the seed.
#
# ## The controls

# %%
# NBVAL_IGNORE_OUTPUT
app = AblationApp()
# a restarted kernel has no widgets: the note stays in the output where the controls were
print("If the kernel restarts (during Train, say), these controls turn into a broken-link icon: Run All "
      "(Run > Run All Cells) brings them back, and a run Train had not finished trains again.")
app.widget

# %% [markdown]
# Pressing **Train** calls `app.train()`, which trains the configuration once per seed of the
# `seeds` range (it keeps at least two). Here the notebook calls it itself, with the default
# configuration (the paper's: α = 0.9, λ_KL = 1, Ψ(KL) per window, GRU) and seeds 0 and 1, so
# the views above fill in even when the notebook runs unattended. (On a fresh clone this trains
# two models; later they are read from the cache. The numbers depend slightly on the CPU, hence
# no comparison of this cell's output in CI.)

# %%
# NBVAL_IGNORE_OUTPUT
rows = app.train()
display(Markdown(A.rows_to_markdown(app.rows)))
for r in rows:
    print(f"seed {r['seed']}: " + ("from the cache" if r["cached"] else f"trained in {r['train_s']:.0f} s"))

# %%
print("configuration as set:", all((r["alpha"], r["lambda_kl"], r["kl"], r["cell"]) == (0.9, 1.0, "charbonnier", "gru") for r in rows))
print("seeds:", [r["seed"] for r in rows], "- one configuration:", len(A.configurations(rows)) == 1)
print("every figure finite:", all(r[k] is not None and np.isfinite(r[k]) for r in rows for k in A.ROW_FIGURES))
print("long rollouts judged per seed:", [len(r["failed_long"]) for r in rows])
again = A.run_seeds(app.config(), app.seed_list(), log=lambda line: None)
print("pressing Train again reads the cache:", all(r["cached"] for r in again))
print("same rows:", all(a[k] == r[k] for a, r in zip(again, rows) for k in (*A.ROW_FIGURES, "key")))
print("frames per cached rollout:", [len(m) for m in A.load_rollout(again[0])])

# %% [markdown]
# The running table gives each configuration's figures as the mean over its seeds and, in
# brackets, the lowest and the highest seed. The plot shows the figures against α (top) and λ_KL
# (bottom): a point is a configuration's mean over its seeds, its bar spans the seeds, the hollow
# dots just right of the bar are the seeds (circles: Ψ(KL) per window, crosses: standard KL, triangles: Ψ per element; blue
# GRU, red LSTM). Each panel varies one knob: the α row shows the runs at the λ_KL you set (here 1),
# the λ_KL row those at your α (here 0.9), so no panel mixes in another setting of the knob it does
# not plot. Train a few more with the controls and watch the points appear:

# %%
figure_image(A.plot_rows(app.rows)[0, 0].figure)

# %% [markdown]
# ## One knob at a time, from two seeds: the stored sweep
#
# Two seeds of the same configuration already differ: how much, and is a knob's effect bigger?
# `results/ablations.json` holds the answer for the knobs the paper discusses, written by
# `python -m lab ablations --sweep --save results/ablations.json` (14 configurations around the
# paper's, each from seeds 0 and 1, at exactly these sizes; the command and commit are in
# `results/ablations.md`): α over 0, 0.5, 0.9, 0.99 and λ_KL over 0.01, 1, 100, each with Ψ(KL)
# and with the plain KL, plus the per-element Ψ and the LSTM at the paper's setting.

# %%
stored = A.load_stored()
display(Markdown(A.rows_to_markdown(stored)))

# %%
figure_image(A.plot_rows(stored, metrics=("e_rec", "abs_pser", "diversity", "active_fraction", "plausible"))[0, 0].figure)

# %%
groups = {g["label"]: g for g in A.configurations(stored)}
paper = groups[A.AblationConfig().label]
print(f"the paper's configuration, seeds {paper['seeds']}: e_rec {paper['e_rec']['min']:.4f} to {paper['e_rec']['max']:.4f}, "
      f"active units {paper['active_fraction']['min']:.2f} to {paper['active_fraction']['max']:.2f}")
for a in (0.0, 0.5, 0.99):
    g = groups[A.AblationConfig(alpha=a).label]
    overlap = g["e_rec"]["min"] <= paper["e_rec"]["max"] and paper["e_rec"]["min"] <= g["e_rec"]["max"]
    print(f"α = {a:g}: e_rec {g['e_rec']['mean']:.4f} (seeds {g['e_rec']['min']:.4f} to {g['e_rec']['max']:.4f}); "
          f"seeds overlap α = 0.9's: {overlap}")
for lk in (0.01, 100.0):
    for kl in ("charbonnier", "standard"):
        g = groups[A.AblationConfig(lambda_kl=lk, kl=kl).label]
        print(f"λ_KL = {lk:g}, {kl:11s}: active units {g['active_fraction']['mean']:.2f} ({g['active_fraction']['min']:.2f} to "
              f"{g['active_fraction']['max']:.2f}), KL {g['kl_nats']['mean']:.3g} nats, diversity {g['diversity']['mean']:.2g}")
el = groups[A.AblationConfig(kl="charbonnier_element").label]
std = groups[A.AblationConfig(kl="standard").label]
print(f"λ_KL = 1: Ψ per window {paper['active_fraction']['mean']:.2f}, KL per window {std['active_fraction']['mean']:.2f}, "
      f"Ψ per element {el['active_fraction']['mean']:.2f} of the units active")
print("plausible 60-s rollouts, every configuration:", sorted({round(g["plausible"]["mean"], 2) for g in groups.values()}))

# %% [markdown] quotes=["0.0205", "0.0206", "0.83", "0.88", "0.1064", "0.0586", "0.0150", "0.0623", "0.0113", "1.15e+03", "0.00032", "0.0045", "0.85", "0.81", "1.00"]
# Two seeds of one configuration agree closely — the paper's configuration's $e_{rec}$ runs from 0.0205
# to 0.0206 over its seeds, its active units from 0.83 to 0.88 — and the knobs move the figures far
# more than that:
#
# * **α decides $e_{rec}$**: 0.1064 at α = 0, 0.0586 at 0.5, 0.0150 at 0.99, and no seed of one value
#   comes near another's. At α = 0.99 the posterior collapses (no active unit) and the samples stop
#   differing: the residual carries the motion, and the latent is not needed.
# * **λ_KL decides collapse**: at λ_KL = 100 no unit survives with either KL term (Ψ leaves 0.0623
#   nats per window, the plain KL 0.0113); after 400 steps Ψ has not yet kept the unit or three that
#   the 2400-step KL study of notebook 07 finds. At λ_KL = 0.01 every unit is active (a KL of
#   1.15e+03 nats), and yet the samples are *less* diverse (0.00032, against 0.0045 at λ_KL = 1): the
#   posterior has moved far from $\mathcal{N}(0, I)$ and its mean follows the data, but the noise the
#   model samples hardly moves what it generates. Active units count what the posterior's mean
#   carries, not how much the samples vary.
# * **Ψ against the KL** at λ_KL = 1: 0.85 against 0.81 of the units, inside each other's seed range
#   — the same model, as notebooks 04 and 07 found at this KL scale. Ψ per element keeps every unit
#   (1.00).
# * **No configuration makes 60 plausible seconds** (plausible 0.0 everywhere): the α-residual models
#   freeze in place, α = 0 loops — the failures of notebook 07's ten-minute rollouts.

# %% [markdown]
# ## What the bigger stored run says
#
# `python -m lab experiments` (notebook 07) trained the same model at these widths six times
# longer (2400 steps), from three seeds, with 95 % intervals over seeds and 41 test clips. Its
# rows for the C-models, and the KL study's:

# %%
res = E.load_results()
for n in ("C-aRes-GRU", "C-aRes-LSTM", "C-LSTM", "C-aRes-GRU-stdKL"):
    S = res["models"][n]["summary"]
    print(f"{n:18s} e_rec {S['e_rec']['mean']:.3f} [{S['e_rec']['lo']:.3f}, {S['e_rec']['hi']:.3f}]  "
          f"active units {S['active_fraction']['mean']:.2f}  |PSER| {S['abs_pser']['mean']:.2f}  "
          f"diversity {S['diversity']['mean']:.2g}  plausible {S['plausible']['mean']:.2f}")
kl = E.load_kl_study()
for r in ("psi-seq-1", "kl-seq-1", "psi-seq-100", "kl-seq-100", "psi-elem-1", "kl-elem-1"):
    S = kl["models"][r]["summary"]
    print(f"KL study, {kl['models'][r]['description']:38s}: active units {S['active_fraction']['mean']:.2f}")

# %% [markdown]
# ## Things to try
#
# * **α = 0** (no residual) against α = 0.9 and 0.99: $e_{rec}$, and the first generated frames in
#   the player (the paper's "first-frame jump").
# * **λ_KL = 100**, standard KL and Charbonnier: how many active units are left, and what happens
#   to the rollout? (The reconstruction term, summed over a 32-frame window in `lab.train`'s
#   "step" units, is of order $10^4$, which is why the slider reaches $10^3$.)
# * **Ψ per element** at λ_KL = 1 against Ψ per window: the KL term of the later code.
# * **λ_KL = 0.001**: the KL barely constrains the posterior. Does diversity go up or down, and
#   does the rollout stay plausible?
# * **More seeds** (a seed range up to 0–4): does the spread of your favourite figure shrink, or
#   was a difference you saw between two configurations seed noise?
# * GRU against LSTM at the paper's setting.
#
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="08.1" tags=["exercise"]
# **Exercise 1.** With α close to 1, $e_{rec}$ falls. Show that for α → 1 teacher-forced $e_{rec}$ tends to the
# error of notebook 07's zero-velocity row (copy the last frame), whatever the network does. Why is a low $e_{rec}$ then
# no evidence of a good *generator*?
# *Answer:* `answer =` a letter: as α → 1, teacher-forced $e_{rec}$ tends to (a) 0, (b) the copy-the-last-frame
# error, (c) the constant-velocity error, (d) a value that depends on the network.

# %% [markdown] tags=["solution"]
# **Solution 1.** The prediction is $\hat{\mathbf{n}}_{i+1} = \alpha\mathbf{n}_i + (1-\alpha) f$; as α → 1 it
# tends to $\mathbf{n}_i$ for any bounded $f$, i.e. to the input frame, and $e_{rec}$ tends to
# the mean |frame difference| (the zero-velocity row's value). Under teacher forcing every step
# restarts from a real frame, so the model is never asked to keep a motion going; in a rollout
# the same model can slow down and freeze (see the freeze score), since each step keeps
# 90 % of the previous frame and the network must supply all the motion through $1-\alpha$. Notebook 07
# measures both halves: constant velocity (0.008) predicts the next frame better than every learned
# model, and no model's ten-minute rollout passes the plausibility measures.

# %% tags=["solution"]
import lab.exercises

lab.exercises.check("08.1", "b")

# %% [markdown] exercise="08.2" tags=["exercise"]
# **Exercise 2.** Why can a larger λ_KL *lower* diversity? Relate it to the active-unit count.
# *Answer:* `answer =` a letter: (a) the decoder gets more noise, (b) fewer latent units stay active, so samples
# differ only where the decoder ignores them, (c) the RNN forgets the seed, (d) training diverges.

# %% [markdown] tags=["solution"]
# **Solution 2.** A large λ_KL makes it expensive for the posterior to move away from $\mathcal{N}(0, I)$; the
# cheapest solution sets $q(z\mid\cdot) = \mathcal{N}(0, I)$ for most units (their mean no longer
# depends on the data: inactive units) and lets the RNN carry the motion deterministically.
# The samples then differ only through units the decoder ignores, so they are alike.

# %% tags=["solution"]
lab.exercises.check("08.2", "b")

# %% [markdown] exercise="08.3" tags=["exercise"]
# **Exercise 3.** The Charbonnier penalty's gradient is $\Psi'(s) = s/\sqrt{1+s^2} < 1$. For a sequence KL of
# $s = 50$ nats, how much weaker is the push on the KL than with the standard term? Can Ψ then
# keep latent units from collapsing at the KL these models reach (hundreds of nats per sequence)?
# *Answer:* `answer =` the ratio $\Psi'(50) / 1$ of the two gradients.

# %% [markdown] tags=["solution"]
# **Solution 3.** $\Psi'(50) = 50/\sqrt{2501} \approx 0.9998$: at 50 nats, and at the 62 nats per window the
# paper's model reaches at λ_KL = 1 (notebook 07's KL study: Ψ′ = 0.997), Ψ pushes almost exactly as
# hard as the standard KL (gradient 1), so it cannot change collapse there — and there is none to
# prevent: both keep most units active, and the study cannot tell them apart. Ψ differs only where
# the KL it sees is a few nats or less, where $\Psi'(s) \approx s$: a large λ_KL squeezes the KL there
# (at λ_KL = 100 the plain KL collapses every unit in every seed, while Ψ settles at 0.6 nats with
# Ψ′ ≈ 0.5 and keeps a unit or three), and so does the later code's per-element average (Ψ keeps
# 0.85 of the units, the plain per-element KL collapses in two of three seeds). Notebook 04 shows
# the same on synthetic data; the stored sweep above shows it at 400 steps. `lab.losses.kl.charbonnier_grad`
# computes Ψ'.

# %% tags=["solution"]
from lab.losses.kl import charbonnier_grad

g50 = charbonnier_grad(torch.tensor(50.0, dtype=torch.float64)).item()
print(f"Psi'(50) = {g50:.5f}")
lab.exercises.check("08.3", g50)

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can train one configuration with the widgets and find it again in the cache
# - [ ] I read each panel as one knob varied with the others held fixed
# - [ ] I can explain why α → 1 lowers teacher-forced e_rec whatever the network learns
# - [ ] I can say at which KL scale the Charbonnier penalty differs from the standard KL, and what that means for collapse
# - [ ] I train a configuration from at least two seeds before I believe a difference between two configurations
