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
# # 07 · Evaluating perpetual motion (Sec. 4.3–4.4, and the limits of Sec. 5)
#
# A generated motion has no single right answer: from one standing pose, walking left and
# walking right are both fine. So the paper evaluates its models from several sides:
#
# | question | metric | paper |
# | --- | --- | --- |
# | does the model *represent* real motion well? | $e_{rec}$, $e_{trec}$, $-\log P$ (teacher forcing) | Sec. 4.3, Tab. 2 |
# | are generated motions as *lively* as real ones? | power-spectrum entropy ratio (PSER) and KL (PSKLD) | Sec. 4.4.1, Tab. 3 |
# | do samples from the same start *differ*? | diversity (std of 3 samples), APD | Sec. 4.4.2, Tab. 4 |
# | do people find them *natural*? | blinded user study | Sec. 4.4.3 (notebook 09) |
#
# and Sec. 5 names failures no table measures: feet that slide, motion that **freezes**, and
# motion that falls into an **infinite loop**. We add a metric for each.
#
# Plan: every metric on small examples whose answer we know (real, noisy, frozen motion),
# then the **stored** results of the whole model family (`python -m lab experiments`,
# `results/experiments.json`) beside the paper's numbers, and the rollouts in the 3D player.
# Nothing is trained in this notebook.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - compute e_rec, e_trec, PSER/PSKLD, diversity and APD, and check each on examples whose answer is known
# - read a metric against a yardstick (copy-the-last-frame, constant velocity, real-vs-real, the real clips' own score)
# - name what each metric cannot see (frame order, plausibility, foot sliding)
# - read the stored Tables 2-4 against the paper and judge which claims reproduce
#
# **Prerequisites.** 03 and 04 (the model's terms), 05 (the models) and 06 (rollouts).
#
# **Time.** about 45 min on a 2-core laptop (executing the notebook: 15 s, measured).

# %%
import math

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display

from lab.eval import metrics as M
from lab.motion import Motion
from lab.runs import experiments as E
from lab.utils import seed_everything

torch.set_num_threads(1)
gen = seed_everything(0)
FPS = 30.0
test = dict(E.test_features(FPS))  # name -> (T, 135) canonical features (pelvis + 22 x 6D)
print({n: tuple(x.shape) for n, x in test.items()})

# %% [markdown]
# ## 1 · Representation power: $e_{rec}$, $e_{trec}$, $-\log P$
#
# Feed a test clip $\mathbf{X}_{1:T}$ into the model frame by frame (teacher forcing) and let it
# predict the next frame, $\hat{\mathbf{x}}_{i+1}$ from $\mathbf{X}_{1:i}$. With the frame split
# into the pelvis translation $T$ and the pose $\Theta$ (22 × 6D),
#
# $$
# e_{rec} = \overline{|\hat T - T|} + \overline{|\hat\Theta - \Theta|}, \qquad
# e_{trec} = \overline{|\Delta\hat T - \Delta T|} + \overline{|\Delta\hat\Theta - \Delta\Theta|},
# \quad \Delta y_i = y_{i+1} - y_i ,
# $$
#
# (bars: means over frames and the stream's features), and the negative ELBO with the loss
# weights but without the VPoser term, $-\log P = e_{rec} + \lambda_{ts}\, e_{trec} + \lambda_{KL}\,\mathrm{KL}$.
#
# Two yardsticks cost nothing: the **copy-the-last-frame** predictor
# $\hat{\mathbf{x}}_{i+1} = \mathbf{x}_i$ and the **constant-velocity** predictor
# $\hat{\mathbf{x}}_{i+1} = 2\mathbf{x}_i - \mathbf{x}_{i-1}$. At 30 fps consecutive frames are
# close, so they are hard to beat on $e_{rec}$ — and a model with the α-residual,
# $\hat{\mathbf{x}}_{i+1} = \alpha\,\mathbf{x}_i + (1-\alpha)\,f(\cdot)$ with $\alpha = 0.9$, *starts*
# as 90 % of the first.

# %%
x = test["dance_b"][None]  # (1, T, 135)
target = x[:, 1:]
copy_last = x[:, :-1]
noisy = target + 0.01 * torch.randn(target.shape, generator=gen)  # a 1 cm / 0.01 error everywhere
print("perfect prediction:  e_rec =", M.e_rec(target, target), " e_trec =", M.e_trec(target, target))
print(f"1 cm noise:          e_rec = {M.e_rec(noisy, target):.4f}  (2 x 0.01 x sqrt(2/pi) = {2 * 0.01 * math.sqrt(2 / math.pi):.4f})")
print(f"copy the last frame: e_rec = {M.e_rec(copy_last, target):.4f}  e_trec = {M.e_trec(copy_last, target):.4f}")
copy_all = np.mean([M.e_rec(v[:-1], v[1:]) for v in test.values()])
const_vel = np.mean([M.e_rec(2 * v[1:-1] - v[:-2], v[2:]) for v in test.values()])
print(f"mean over the 3 test clips: copy the last frame e_rec = {copy_all:.3f}, constant velocity e_rec = {const_vel:.3f}")

# %% [markdown]
# Noise of standard deviation σ has mean absolute value $\sigma\sqrt{2/\pi}$, once per stream —
# the printed check. Keep the two yardsticks in mind for Table 2 below: a model whose $e_{rec}$
# is not below them has learned nothing a one-line rule does not do.
#
# ## 2 · Motion frequency: PSER and PSKLD (Sec. 4.4.1)
#
# After Hernandez et al. (ICCV 2019; reference code `compute_ent_metrics` in MotionGAN): for
# each feature $d$ of a clip $x$ ($T$ frames), the normalised power spectrum over all $T$ FFT bins,
# its entropy, and the two scores against the real clip,
#
# $$
# p_d(f) = \frac{|\mathcal{F}_t(x_{:,d})(f)|^2 + 10^{-8}}{\sum_{f'} \left(|\mathcal{F}_t(x_{:,d})(f')|^2 + 10^{-8}\right)},
# \qquad H_d = -\sum_f p_d(f)\log p_d(f),
# $$
# $$
# \mathrm{PSER} = \frac{\overline{H_d}(\text{gen})}{\overline{H_d}(\text{real})} - 1, \qquad
# \mathrm{PSKLD} = \overline{\mathrm{KL}\!\left(p_d(\text{gen})\,\|\,p_d(\text{real})\right)} .
# $$
#
# PSER is 0 for the same spectral entropy, **> 0 for noise** (a flatter spectrum) and
# **< 0 for lack of variation** (a frozen pose has all its power at $f=0$: $H \approx 0$,
# PSER $\approx -1$). We use the 135-D feature vector the models predict (the paper's "each
# feature dimension"), leave out features that are identically zero in the real clip (joints
# DeepMimic does not drive), and, as the reference code, keep the mean (the DC bin).
#
# Three versions of the dance clip: real, with noise, and frozen at its first frame.

# %%
real = test["dance_b"]
examples = {
    "real": real,
    "noisy (σ = 0.05)": real + 0.05 * torch.randn(real.shape, generator=gen),
    "frozen": real[:1].expand(len(real), -1),
}
fig, ax = plt.subplots(figsize=(6.5, 3.5))
E.plot_spectra(examples, FPS, reference=real, ax=ax)
ax.set_title("dance_b: mean normalised power spectrum of the 135-D features")
plt.show()
for name, clip in examples.items():
    f = M.frequency_metrics(clip, real)
    print(f"{name:18s} PSER {f['pser']:+.2f}   PSKLD(gen‖real) {f['pskld']:.3f}   PSKLD(real‖gen) {f['pskld_reverse']:.3g}")

# %%
f_real = M.frequency_metrics(real, real)
print("identical spectra -> PSER = PSKLD = 0:", abs(f_real["pser"]) < 1e-12 and abs(f_real["pskld"]) < 1e-12)
print("noise  -> PSER > 0:", M.pser(examples["noisy (σ = 0.05)"], real) > 0)
print("frozen -> PSER < 0:", M.pser(examples["frozen"], real) < 0)
print("the tables use KL(gen ‖ real); the reverse direction is stored too")
h = len(real) // 2
f_halves = M.frequency_metrics(real[:h], real[h : 2 * h])
print(f"first vs second half of the real dance: PSER {f_halves['pser']:+.2f}  PSKLD {f_halves['pskld']:.2f}")

# %% [markdown]
# The real spectrum falls off steeply — human motion is smooth; the noisy one has a floor at
# high frequencies (flatter: higher entropy), the frozen one only its DC bin. The two KL
# directions differ by orders of magnitude on the frozen clip: $\mathrm{KL}(\text{real}\|\text{gen})$
# weighs every frequency the real clip has by $\log(p_{real}/10^{-8})$ where the frozen clip has
# nothing. The paper does not say which direction it reports; our tables use
# $\mathrm{KL}(\text{gen}\|\text{real})$, as Hernandez et al.'s code does for its "PSKL(gen, gt)".
#
# Note also: the spectra depend on the clip length (the FFT resolution is $f_s/T$), which is why
# the paper warns not to compare the 1-frame, 10 % and 50 % columns of Table 3 with each other.
# The last line is the **scale** to read our PSKLD values against: two halves of the *same*
# real dance already differ by a few tenths of a nat. Our test clips are 1–3 s at 30 fps, so a
# spectrum has a few dozen bins and each carries a large share of the power; the paper's
# PSKLD values (about $10^{-3}$) come from long AMASS sequences (HumanEva, MPI-Mosh) at a higher
# frame rate, with far more, mostly near-empty, bins. Compare our models with each other and
# with this real-vs-real floor, not with the paper's values.
#
# ## 3 · Diversity (Sec. 4.4.2)
#
# From the same initial condition, generate $S = 3$ sequences; the paper's diversity is the
# standard deviation across them, averaged over frames and features,
#
# $$
# \mathrm{div} = \frac{1}{TD}\sum_{t,d} \sqrt{\tfrac{1}{S}\textstyle\sum_s \left(x_{s,t,d} - \bar x_{t,d}\right)^2},
# \qquad
# \mathrm{APD} = \frac{2}{S(S-1)} \sum_{i<j} \frac{1}{T}\sum_t \lVert x_{i,t} - x_{j,t} \rVert_2 ,
# $$
#
# and the average pairwise distance (APD, DLow and later work) uses joint positions (metres).
# If the samples differ by independent noise of std σ, the expected population std of 3 draws is
# $\sigma\sqrt{2/3}\,\Gamma(3/2)/\Gamma(1) \approx 0.724\,\sigma$:

# %%
for sigma in (0.0, 0.01, 0.1):
    s = real[None] + sigma * torch.randn((3, *real.shape), generator=gen)
    joints = np.stack([Motion.from_features(v, FPS).joint_positions().reshape(len(v), -1).numpy() for v in s])
    print(f"σ = {sigma:<5}  diversity {M.diversity(s):.4f}  (0.724 σ = {0.724 * sigma:.4f})   APD {M.apd(joints):.3f} m")

# %% [markdown]
# A deterministic model (Q) has diversity exactly 0, whatever its quality; and noise is
# "diverse". Diversity only means something next to PSER (is the variation motion-like?) and
# the naturalness study.
#
# ## 4 · Beyond the paper: sliding feet, freezing, looping (Sec. 5)
#
# * **Foot skating**: the mean horizontal speed of the feet (ankles and balls) while they touch
#   the ground (within 3 cm of their lowest height). A planted foot should not move.
# * **Freeze score**: the fraction of 1-s windows in which the mean joint speed is below 5 cm/s.
# * **Loop score**: the largest autocorrelation of the pose *velocity* at lags of 3 s or more
#   (up to half the clip); 1 means the motion repeats itself exactly.
#
# Known answers: a frozen pose gliding at 1 m/s skates at 1 m/s and is not "frozen" by joint
# speed; the same pose standing still is frozen; the cyclic `run` clip repeated end to end is
# an exact loop; a random walk in pose space never repeats.

# %%
from lab.data import load_sample

dance = Motion.from_features(real, FPS)
T = 300  # 10 s
still = Motion(dance.trans[:1].repeat(T, 1), dance.rot[:1].repeat(T, 1, 1, 1), FPS)
glide = Motion(still.trans + torch.tensor([1.0, 0, 0]) * torch.arange(T)[:, None] / FPS, still.rot, FPS)
run = load_sample("run").resample(FPS).to(torch.float32).to_features()
looped = run.repeat(12, 1)  # the run cycle 12 times (~10 s)
walk = real[:1] + 0.01 * torch.randn((T, 135), generator=gen).cumsum(0)  # random walk from the first frame
P = lambda m: m.joint_positions().numpy()  # noqa: E731
print(f"foot skating  real dance {M.foot_skating(P(dance), FPS):.2f} m/s   glide {M.foot_skating(P(glide), FPS):.2f} m/s")
print(f"freeze        still {M.freeze_score(P(still), FPS):.2f}   glide {M.freeze_score(P(glide), FPS):.2f}")
print(f"loop          run x 12 {M.loop_score(looped[:, 3:], FPS)['score']:.2f}   random walk {M.loop_score(walk[:, 3:], FPS)['score']:.2f}")

# %%
# the foot-skating score of every real clip: the scale a model's score has to be read against
from lab.data import list_samples

real_skate = {n: M.foot_skating(P(load_sample(n).resample(FPS).to(torch.float32)), FPS) for n in list_samples()}
speed = {n: float(np.linalg.norm(np.diff(load_sample(n).resample(FPS).trans[:, :2].numpy(), axis=0), axis=1).mean() * FPS)
         for n in list_samples()}
print(f"foot skating of the {len(real_skate)} real clips: {min(real_skate.values()):.2f}-{max(real_skate.values()):.2f} m/s, "
      f"median {np.median(list(real_skate.values())):.2f}")
for n in ("walk", "run", "dance_b", "spin"):
    if n in real_skate:
        print(f"  {n:8s} skating {real_skate[n]:.2f} m/s   pelvis speed {speed[n]:.2f} m/s")
r = np.corrcoef([real_skate[n] for n in real_skate], [speed[n] for n in real_skate])[0, 1]
print(f"correlation of skating with pelvis speed over the real clips: {r:+.2f}")

# %% [markdown] quotes=["0.06", "0.85", "0.32", "0.16", "0.52", "+0.20"]
# Real motion does not score 0 on foot skating, and not one common value either: the 15 real
# clips range from 0.06 m/s (jump) to 0.85 m/s (dance_b), median 0.32; the walk scores 0.16,
# the pivoting actions the most (spin 0.52, dance_b 0.85). Across clips the score is hardly
# related to how fast the body moves (correlation +0.20). The score is not calibrated: a foot
# counts as "in contact" whenever it is within 3 cm of its lowest height, which includes every
# pivot and the start and end of every swing, so how much a clip "skates" depends on its action.
# Read a model's foot skating only against real clips of the same action, and a value *below*
# the real clips is not evidence of better contact. `lab.eval.plausibility.foot_skating`, used by
# notebook 06 and by the stored run below, is the calibrated measure: the most planted foot joint only, compared with the training
# corpus's own value. Likewise cyclic real actions (running) score high on the loop score;
# what the paper fears is a *ten-minute* rollout that settles into one short cycle.

# %% [markdown]
# ## 5 · The stored experiment
#
# `python -m lab experiments` trained the model family on the CMU corpus's training subjects
# (plus their mirror images), **three times each from different seeds**, and evaluated every
# model, beside the three trivial predictors of Sec. 1 (hold the last frame, constant velocity,
# and a line through the last 8 frames), on the same clips of the **held-out test subjects**:
# every test clip of at least 4 s, cropped to its first 4 s, at most 8 per activity. Each figure
# is a mean over seeds and clips with a 95 % bootstrap interval (seeds and clips resampled,
# `lab.intervals`); a claim is called reproduced or contradicted only where the interval of the
# difference excludes 0. How it was run:

# %%
res = E.load_results()
cfg = E.stored_config(res)  # the run's ExperimentConfig as a dict: its TrainConfig under "train"
print("command:", res["command"], "| commit", str(res["versions"]["git_commit"])[:10])
print("training seeds:", cfg["seeds"], "| versions:", {k: res["versions"][k] for k in ("python", "torch", "numpy")})
tc = cfg["train"]
print(f"{tc['steps']} Adam steps, batch {tc['batch_size']} x {tc['seq_len']} frames, lambda_vp = {tc['lambda_vp']:g}; "
      f"long rollouts {cfg['long_s']:g} s; {res['timings_s']['total'] / 60:.0f} min, {cfg['workers']} models at a time on 1 thread each")
tst = res["data"]["test"]
print(f"train: {res['data']['train']['clips']} clips ({res['data']['train']['minutes']:g} min); test: {len(tst['clips'])} clips of "
      f"subjects {sorted(set(tst['subjects']))},", {c: tst["categories"].count(c) for c in dict.fromkeys(tst["categories"])})
print("rows:", ", ".join(f"{n} ({r['parameters'] / 1e3:.0f} k params)" for n, r in res["models"].items()))
tables = E.markdown_sections(res)

# %% [markdown]
# ### Table 2: representation power
#
# Ours beside the paper's ACCAD-trained models on HumanEva (the paper's CMU and MPI-Mosh
# columns are in `E.PAPER`). The data and the models differ by orders of magnitude, so compare
# **orderings**, not values; and compare every learned row with the trivial rows below it.
# $-\log P$ is the training loss without the VPoser term, as the paper defines it, with each
# model's own KL term (Ψ(KL) for the C-models and VQ), in nats per 32-frame window.

# %%
display(Markdown(tables["Table 2"]))
E.plot_comparison(res, "e_rec")
plt.show()

# %% [markdown]
# ### Table 3: motion frequency, and the spectra behind it
#
# From the first frame, the first 10 % and the first 50 % of each test clip, each model generates
# the rest of the clip 3 times; PSER/PSKLD compare each continuation with the real rest.

# %%
display(Markdown(tables["Table 3"]))
E.plot_comparison(res, "pser")
plt.show()

# %%
ro = E.load_rollouts()
clip, real_b = ro["sample_clip"], ro["real"]
groups = (["C-aRes-GRU", "C-aRes-LSTM", "C-LSTM", "C-aRes-GRU-stdKL"], ["VQ-aRes", "VQ", "Q", "S"],
          ["zero-velocity", "constant-velocity", "linear"])
fig, axes = plt.subplots(1, 3, figsize=(15, 3.6), sharey=True)
for ax, group in zip(axes, groups):
    spectra = {"real": real_b[1:]} | {n: ro["samples"][n][0] for n in group if n in ro["samples"]}
    E.plot_spectra(spectra, ro["fps"], reference=real_b[1:], ax=ax, styles={"real": {"color": "k", "lw": 2.5}})
    ax.set_title(f"{clip} (dance), from its first frame (sample 0, seed 0)", fontsize=9)
plt.show()

# %% [markdown]
# ### Table 4: diversity, and the samples behind it
#
# Three continuations of the same first frame; the plot shows one feature (the pelvis height)
# of each row's three samples against the real clip.

# %%
display(Markdown(tables["Table 4"]))
E.plot_comparison(res, "diversity", log=True)
plt.show()
E.plot_samples(ro["samples"], real_b, feature=2, fps=ro["fps"])
plt.show()

# %% [markdown]
# ### Beyond the paper: ten-minute rollouts, judged for plausibility
#
# From the first frame of 8 test clips (one per activity), ten minutes of each row's raw output
# (no gravity), judged by `lab.eval.plausibility.assess` (notebook 06): every measure calibrated on
# real held-out motion. The map shows, per row, the fraction of its rollouts (all seeds) that pass
# each measure; "plausible" means all of them.

# %%
display(Markdown(tables["Beyond the paper"]))
E.plot_plausibility(res)
plt.show()

# %% [markdown]
# ## 6 · The rollouts, side by side
#
# The first seconds of each row's ten-minute rollout (seed 0) from the first frame of a test clip
# (grey: the given frame, red: generated), in the world, on the floor. Press play; the slider
# scrubs.

# %%
# NBVAL_IGNORE_OUTPUT
from lab.viz import MotionPlayer

motions = [ro["long"][n][0] for n in ro["long"]]
MotionPlayer(motions, labels=[E.display_name(n) for n in ro["long"]], given_frames=1, width=900, height=360)

# %% [markdown]
# ## 7 · Which of the paper's claims reproduce here?
#
# `E.check_claims` judges each claim from the stored matrices (the same text ends
# `results/experiments.md`): each pair's difference, with its 95 % interval, is *reproduced* when
# the interval lies on the claimed side of 0, *contradicted* on the other side, *undecided* when it
# contains 0. The figure shows every pair, signed so that the claim holds to the right.

# %%
print("the figures the claims compare (means over seeds and clips; Tables 3-4 averaged over the 3 prefixes):")
for n, r in res["models"].items():
    S = r["summary"]
    au = "" if r["latent_dim"] is None else f"  active units per seed {r['active_units']} of {r['latent_dim']}"
    print(f"  {E.display_name(n):18s} |PSER| {S['abs_pser']['mean']:.2f}  PSKLD {S['pskld']['mean']:.3f}  "
          f"std {S['diversity']['mean']:.2g}  plausible {S['plausible']['mean']:.2f}{au}")
display(Markdown(tables["claims"]))
E.plot_claims(res["claims"])
plt.show()

# %% [markdown]
# ## 8 · The KL claim, tested where it can be true
#
# Notebook 04 showed why Eq. 7's $\Psi$ and the plain KL coincide on this data: $\Psi'(s) = s/\sqrt{1+s^2}$
# is within 1 % of 1 once $s > 7$, and a window's KL is tens to hundreds of nats. So the
# family's C-αRes-GRU against C-αRes-GRU-stdKL cannot show a difference. `python -m lab experiments`
# therefore also runs a **KL regime study** (`results/kl_study.md`): the same model trained with
# $\Psi$(KL) and with the KL where $\Psi'$ falls below 1 — a large $\lambda_{KL}$ squeezes the KL
# towards a few nats; the per-element variant of the first author's later code applies $\Psi$ to a
# KL of a fraction of a nat — three seeds each.

# %%
kl = E.load_kl_study()
E.show_study(kl)

# %% [markdown]
# ## 9 · A VQ baseline as strong as the paper's?
#
# VQ-αRes's posterior collapses in every seed of the family (Table 2: no active unit), so the
# C-models' wins over it are wins over a deterministic model. Its "posterior" sees only the past
# (Fig. A.1: $q(z_{i+1} \mid X_{1:i})$), and with the α-residual the decoder does well from the
# last frame alone, so the KL to $\mathcal{N}(0, I)$ buys it nothing. `python -m lab experiments`
# therefore also trains VQ-αRes with weaker KL terms (**the VQ collapse study**,
# `results/vq_study.md`): the paper's recipe, λ_KL = 0.1 and 0.01 in Eq. 7, and Ψ of the
# per-element KL (the later code's form, which kept the C-model's units in the KL study), three
# seeds each; every claim compares a weaker term with the paper's recipe.

# %%
vq = E.load_study("vq")
E.show_study(vq)
print("active units per seed:", {r: m["active_units"] for r, m in vq["models"].items()})

# %% [markdown]
# λ_KL = 0.01 keeps every unit of VQ-αRes active. Is the C-model still more diverse, and nearer
# the real motion's frequencies, than *that* VQ? The same claims as in section 7, with the
# family's VQ-αRes swapped for the study's λ_KL = 0.01 rows (the same training data, seeds and
# test clips, so the pairs stay paired):

# %%
for c in E.claims_against_study(res, vq, "psi-seq-0.01"):
    print(f"- [{c['verdict']}] {c['claim']}")
    for p in c["pairs"]:
        d = p["diff"]
        print(f"    {p['a']} {p['a_mean']:.3g} vs {p['b_mean']:.3g}: difference {d['mean']:+.3g} "
              f"[{d['lo']:+.3g}, {d['hi']:+.3g}] -> {p['verdict']}")
strong = vq["models"]["psi-seq-0.01"]["summary"]
print(f"VQ-αRes at λ_KL = 0.01: e_rec {strong['e_rec']['mean']:.3f}, −log P {strong['neg_log_p']['mean']:.0f} "
      f"(zero velocity: {res['models']['zero-velocity']['summary']['neg_log_p']['mean']:.0f})")

# %% [markdown] quotes=["0.083", "0.017", "0.095", "0.018", "0.008", "0.012", "15667", "16869", "0.40", "0.32", "0.29", "0.33", "[0, 0, 0] of 32", "2.28e-05", "3.74e-04", "0.85", "0.89", "0.997", "3.17e-04", "0.487", "0.234", "frozen_s (24)", "4737.3", "0.014", "15373", "15667", "0.00428", "0.00559", "0.000304"]
# How to read these verdicts (the stored run above: every model from three training seeds, 41 clips of
# the six held-out test subjects, models of ~0.2 M parameters trained for 2400 steps — the paper's *orderings*
# at CPU scale, not a replication):
#
# * **The α-residual lowers $e_{rec}$ — reproduced** in both families (C-LSTM 0.083 → C-αRes-LSTM
#   0.017; VQ 0.095 → VQ-αRes 0.018), with intervals far from 0. But read the trivial rows: every
#   α-residual model lands on the hold-the-last-frame figure (0.018), and **constant velocity
#   (0.008) beats every learned model**, Q (0.012) included. The residual pulls each prediction 90 %
#   of the way to the real input frame; that is what lowers $e_{rec}$, not forecasting.
# * **$-\log P$**, the paper's negative ELBO with each model's own KL term: holding the last frame
#   scores 15667 nats per window, below every stochastic model (C-αRes-GRU 16869). At this scale the
#   C-models' ELBO is no better than a rule with no latent at all.
# * **C-models have PSER nearer 0 than VQ-αRes and S — mixed, and contradicted in three of four
#   pairs**: |PSER| 0.40 for C-αRes-GRU and 0.32 for C-αRes-LSTM against 0.29 for VQ-αRes and 0.33
#   for S. VQ-αRes's figure is that of a deterministic model: its posterior collapsed in every seed
#   (active units [0, 0, 0] of 32), so its three samples coincide. PSKLD barely separates anyone.
# * **C-models are more diverse than VQ-αRes and S — reproduced** (std 0.004–0.006 against
#   2.28e-05 and 3.74e-04 from one frame), against a collapsed VQ and a nearly deterministic S; every
#   diversity here is ~20 times below the paper's 0.1.
# * **Ψ(KL) against the standard KL in the family — undecided on both counts** (active units 0.85
#   against 0.89, the ELBO equal within a nat): at a KL of tens of nats per window Ψ′ is 0.997, and
#   the two terms train the same model. Section 8 tests the claim where Ψ′ is below 1, and there it
#   holds: at λ_KL = 100 the standard KL collapses the posterior in every seed (3.17e-04 nats per
#   window, no active unit) while Ψ(KL) stops where its gradient has halved (0.6 nats, Ψ′ 0.487)
#   and keeps a few units and twice the diversity of λ_KL = 1; in the per-element form of the later
#   code (Ψ′ 0.234) Ψ keeps most units in every seed, while the plain per-element KL collapses in two
#   of three seeds. At λ_KL = 1000 both collapse.
# * **A VQ as strong as the paper's (section 9).** Under the paper's recipe VQ-αRes keeps 0.1 nats
#   per window and no active unit. A weaker KL term fixes it: at λ_KL = 0.01 every unit is active in
#   every seed (a KL of 4737.3 nats per window), $e_{rec}$ falls to 0.014 and −log P to 15373, the
#   first stochastic row below holding the last frame (15667); λ_KL = 0.1 keeps a fifth of the units,
#   the per-element Ψ one unit of 32. Against that VQ the C-models are still more diverse
#   (reproduced: 0.00428 and 0.00559 against 0.000304), and still not nearer the real frequencies
#   (PSER mixed, PSKLD undecided): its posterior now follows the data, but its samples still hardly
#   differ, as at λ_KL = 0.01 in notebook 08.
# * **Beyond the paper: no row makes ten plausible minutes.** Every rollout of every row fails, the
#   trivial ones included. The α-residual C-models, VQ-αRes and S stand still (`frozen_s`,
#   `speed_w1` and `spread_m` fail in all 24 of their rollouts: frozen_s (24) in the table, a
#   body standing in place in the player), C-LSTM crumples, VQ lies flat in the air, Q and C-LSTM
#   fall into loops. The claim that the C-models' rollouts are plausible more often is undecided at
#   0 against 0. The paper's recipe at this scale does not make perpetual motion; the shipped model
#   of notebook 06 gets there only with the departures listed in the README.

# %% [markdown]
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="07.1" tags=["exercise"]
# **Exercise 1.** Play `dance_b` backwards (`real.flip(0)`). What PSER and PSKLD does it get against the real
# clip, and why? What does that say about what the frequency metrics can and cannot see?
# *Answer:* `answer = (pser, pskld)`.

# %% [markdown] tags=["solution"]
# **Solution 1.** Reversing time conjugates the Fourier coefficients up to a phase, $|\mathcal{F}(x_{T-1-t})(f)| =
# |\mathcal{F}(x_t)(f)|$, so every power spectrum is unchanged: PSER = PSKLD = 0 (up to rounding).
# The metrics see *which frequencies* a motion has, not their order or phase: a dance played
# backwards, or its frames' phases scrambled, is "perfect". That is why the paper adds
# diversity and a user study.

# %% tags=["solution"]
import lab.exercises

f_back = M.frequency_metrics(real.flip(0), real)
print(f"dance_b backwards: PSER {f_back['pser']:+.1e}  PSKLD {f_back['pskld']:.1e}")
lab.exercises.check("07.1", (f_back["pser"], f_back["pskld"]))

# %% [markdown] exercise="07.2" tags=["exercise"]
# **Exercise 2.** Q has diversity exactly 0 in Table 4 yet a good $e_{rec}$ in Table 2. Why does the paper leave
# it out of Tables 3 and 4, and what would its PSER be if its rollout converged to a still pose?
# *Answer:* `answer =` that PSER (a number).

# %% [markdown] tags=["solution"]
# **Solution 2.** Without sampling, the three "samples" are identical (diversity 0), and the paper found Q's
# rollouts leave the space of plausible poses quickly (Sec. 4.4), so it compared only models
# with the α-residual and sampling. Teacher forcing hides this: each step starts from a real
# frame. A rollout converged to a still pose has only DC power, $H \approx 0$, PSER $\approx -1$,
# the worst value on the "lack of variation" side (the frozen example of Sec. 2).

# %% tags=["solution"]
pser_frozen = M.pser(examples["frozen"], real)
print(f"PSER of the frozen dance: {pser_frozen:+.3f}")
lab.exercises.check("07.2", pser_frozen)

# %% [markdown] exercise="07.3" tags=["exercise"]
# **Exercise 3.** Compute PSKLD in both directions for the *noisy* and the *frozen* example. Which direction
# punishes noise more, and which punishes freezing more?
# *Answer:* `answer = (noise, freezing)`, each `"forward"` (KL(gen‖real), the tables' PSKLD) or `"reverse"` (KL(real‖gen)).

# %% [markdown] tags=["solution"]
# **Solution 3.** Noise *adds* high-frequency power; $\mathrm{KL}(\text{gen}\|\text{real})$ weighs it by $\log(p_{gen}/p_{real})$ where
# the real clip has almost none, so for noise the forward direction is the larger one (printed
# below). The reverse direction explodes for freezing: it weighs the real clip's power by
# $\log(p_{real}/10^{-8})$ where the frozen clip has nothing.

# %% tags=["solution"]
ratio = {}
for name in ("noisy (σ = 0.05)", "frozen"):
    f = M.frequency_metrics(examples[name], real)
    ratio[name] = f["pskld"] / f["pskld_reverse"]
    print(f"{name:18s} forward {f['pskld']:.3g}   reverse {f['pskld_reverse']:.3g}   forward / reverse {ratio[name]:.3g}")
worse = lambda r: "forward" if r > 1 else "reverse"
lab.exercises.check("07.3", (worse(ratio["noisy (σ = 0.05)"]), worse(ratio["frozen"])))

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can compute each of the paper's metrics and say what value real, noisy and frozen motion get
# - [ ] I compare e_rec with the copy-the-last-frame and constant-velocity yardsticks, PSKLD with the real-vs-real floor
# - [ ] I read foot skating against the real clips' own score, never as 'lower is better'
# - [ ] I can say which of the paper's claims reproduce on the stored run, and which do not
