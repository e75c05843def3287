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
# # 05 · Training the two-stream VRNN (Sec. 3.2–3.3)
#
# This is the model of the paper: a **cross-conditional two-stream variational RNN** (the
# "C-model"). One stream carries the body translation, the other the body pose; each has an
# encoder that predicts a distribution over a latent variable and a decoder that turns the
# latent sequence into the next frame; the streams see each other's features. An
# **α-residual** keeps each output close to the previous frame.
#
# The lab ships this model trained on the CMU corpus (notebook 02b) with a few **documented
# departures from the paper** (`lab/pretrained/train_shipped.py`); each is explained below where
# it belongs, and `lab/pretrained/ABLATION.md` measures what each one buys.
#
# 1. what the model sees: 135 numbers per frame, in the canonical frame, and the root motion in
#    the body's own heading frame;
# 2. the architecture, drawn from the code (`lab.models.vrnn`): the paper's wiring, the
#    shipped variant (a conditional VAE), and the α-residual;
# 3. the loss: Eq. 3 (reconstruction), Eq. 4 (pose prior), Eq. 5–7 (Charbonnier KL), with small
#    numeric examples (`lab.losses`, `lab.losses.kl`), the $\lambda_{KL}$ the shipped model uses, and the
#    lab's foot-contact term (not in the paper, and no longer in the shipped recipe);
# 4. training a small model of the shipped architecture and recipe from scratch on a few walking
#    clips of the corpus, in a few minutes (`lab.train`);
# 5. one-step predictions against trivial baselines, and first rollouts next to the shipped
#    model's (`lab.eval.benchmark`, `lab.generate`).
#
# The same training runs from the command line: `python -m lab train --help`.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - read the two-stream VRNN's wiring from the code, and say what the shipped model's conditional-VAE variant changes and why
# - compute each term of the loss (Eq. 3-7) on small examples, and say at which KL scale the Charbonnier penalty differs from the standard KL
# - train a small model from scratch and read its curves (training batch, fixed batch, forecast, raw KL)
# - compare one-step predictions with the copy and constant-velocity baselines, using `predict`, not a posterior that has seen the target
#
# **Prerequisites.** 01 (6D rotations), 02 (the canonical frame), 03 (the ELBO) and 04 (the Charbonnier KL); 02b describes the corpus the shipped model was trained on.
#
# **Time.** about 60 min on a 2-core laptop (executing the notebook: 101 s, measured).

# %%
import copy
import dataclasses
import time

import matplotlib.pyplot as plt
import numpy as np
import torch

from lab.data import load_corpus, load_sample
from lab.eval import metrics
from lab.eval.benchmark import joint_error, one_step_errors, one_step_windows
from lab.eval.rollout_stats import pose_std, reference_stats
from lab.generate import rollout
from lab.lessons.diagrams import draw_vrnn
from lab.losses import LossConfig, reconstruction_loss, step_scale, total_loss
from lab.losses.kl import charbonnier, kl_loss
from lab.models import TwoStreamVRNN, VRNNConfig, load_pretrained
from lab.models.common import heading_repr, rotate_features_z, velocity_repr
from lab.train import (
    draw_batch,
    fit_statistics,
    learning_rate,
    prepare_clips,
    sample_batch,
    train,
    train_config_from_dict,
    train_step,
)
from lab.utils import seed_everything
from lab.viz import MotionPlayer, plot_frames, plot_trajectory

torch.set_num_threads(1)  # small models: one thread is faster here, and results do not depend on the core count
gen = seed_everything(0)
pretrained = load_pretrained()  # the shipped C-model; its model and training configs travel with it
info = pretrained.checkpoint_info
ship_tc = train_config_from_dict(info["train_config"])

# %% [markdown]
# ## 1 · What the model sees
#
# A frame is $\mathbf{x}_i = (\mathbf{t}_i, \boldsymbol{\theta}_i)$: the pelvis position
# $\mathbf{t}_i \in \mathbb{R}^3$ (metres) and the 22 joint rotations in 6D,
# $\boldsymbol{\theta}_i \in \mathbb{R}^{132}$ (notebook 01). Every training clip is first moved
# into the **canonical frame** of its first frame (notebook 02) and its mirror image is added.
# Training batches are random windows of the clips, each turned by a random angle about the
# vertical axis (`rotate_z`). The shipped model keeps the pelvis height as the height above the floor
# (`floor_height`; in the paper's canonical frame it is relative to the first frame's pelvis,
# and "z = 0" would mean standing in one clip and lying in another). Both are representation
# choices, so they live in the model's config (`lab.motion.features.FeatureConfig`), where
# training and `rollout` both read them.
#
# The shipped model learned from the **CMU corpus's training subjects** (notebook 02b) as they
# were when it was trained, about 100 minutes of motion (the training subjects now hold about 200:
# the corpus grew after it was trained). Section 4 trains a small model in a few minutes, so it uses a few walking
# clips of the same corpus.

# %%
corpus = load_corpus("train", fps=30.0)
print(f"CMU training subjects: {len(corpus)} clips, {sum(m.duration for m in corpus) / 60:.0f} min at 30 fps")
WALKS = ["69_06", "69_07", "69_08", "69_09", "69_10"]  # subject 69, 'walk and turn (repeated)'
train_clips = [m for m in corpus if m.name in WALKS]
feats = prepare_clips(train_clips, floor_height=pretrained.config.floor_height)  # canonical (T, 135) tensors, clips + mirrors
frames = sum(len(f) for f in feats)
print(f"section 4 trains on {len(train_clips)} of them ({', '.join(WALKS)}) -> {len(feats)} sequences with mirrors, "
      f"{frames} frames ({frames / 30 / 60:.1f} min)")
print("one frame:", tuple(feats[0][0].shape), "= 3 (pelvis) + 22 x 6 (joint rotations)")
print("canonical: first pelvis at x = y = 0:", bool(torch.allclose(feats[0][0, :2], torch.zeros(2), atol=1e-5)),
      f"| z = height above the floor: {float(feats[0][0, 2]):.2f} m")

# %% [markdown]
# **What the translation stream is fed.** Not the absolute $(x_i, y_i)$ of the paper read
# literally: a perpetual walker leaves any range of absolute positions within seconds. The lab's
# default (`trans_input="velocity"`) feeds the pelvis's horizontal **displacement**
# $(dx_i, dy_i)$ and its height $z_i$. The shipped model goes one step further
# (`trans_input="heading"`, `lab.models.common.heading_repr`): the displacement *and the root
# orientation* are expressed in the body's own **heading frame** of the previous frame, so
# "one step forward, turning a little left" is the same few numbers whichever way the body
# faces. In the world frame the network would have to rotate every step by the current heading,
# and the α-residual below would pull the world velocity and root orientation towards their
# data mean (zero, over all headings). The check: the same walk, turned by 90° about the
# vertical, changes the world-frame root features but not the heading-frame ones. $x, y$ and the
# heading are integrated back at the output.

# %%
w = feats[0][None, :60]  # 2 s of walking, canonical
turned = rotate_features_z(w, torch.tensor(0.0), torch.tensor(1.0))  # the same walk, turned 90 degrees about z
for name, rep in [("velocity (world frame)", velocity_repr), ("heading (body frame)", heading_repr)]:
    d = float((rep(turned) - rep(w))[..., :9].abs().max())
    print(f"{name:24s} root features (step, height, root 6D) change by up to {d:.4f} when the walk is turned")

# %% [markdown]
# ## 2 · The architecture
#
# ### The paper's wiring
#
# The wiring below is the one implemented in `lab.models.vrnn` (its docstring is the reference)
# with the options off (as in `VRNNConfig()`). $s \in \{t, p\}$ is the stream, $\bar s$ the other
# one, $[\cdot,\cdot]$ concatenation and $\sigma(x) = x\,\mathrm{sigmoid}(x)$ the Swish
# activation. From frame $i$ to a prediction of frame $i+1$:
#
# $$
# \begin{aligned}
# n_i &= (r_i - \mu_{data}) / \sigma_{data}, \qquad e^s_i = \sigma(W^s n^s_i)
#     && \text{normalise, embed}\\
# h^s_i &= \mathrm{RNN}^s_{enc}\big([e^s_i, e^{\bar s}_i],\, h^s_{i-1}\big),
#     \quad (\mu^s_i, \log\sigma^{2,s}_i) = \mathrm{Linear}(h^s_i)
#     && q(z^s_{i+1} \mid \mathbf{X}_{1:i})\\
# z^s_{i+1} &= \mu^s_i + \sigma^s_i \odot \epsilon, \quad \epsilon \sim \mathcal{N}(0, I)
#     && \text{reparameterised sample}\\
# g^s_i &= \mathrm{RNN}^s_{dec}\big(\sigma(V^s [z^s_{i+1}, z^{\bar s}_{i+1}]),\, g^s_{i-1}\big),
#     \quad f^s_i = \mathrm{Linear}(\sigma(\mathrm{Linear}(g^s_i)))
#     && \text{the latent sequence so far}\\
# n^s_{i+1} &= \alpha\, n^s_i + (1 - \alpha)\, f^s_i
#     && \alpha\text{-residual}
# \end{aligned}
# $$
#
# The encoder sees the current frame and (through its state) the past, so it models the
# posterior $q_\alpha(\mathbf{Z}_{2:i} \mid \mathbf{X}_{1:i-1})$ — the encoder *predicts*
# (the paper's assumption below Eq. 2). The decoder RNN runs over the latent sequence.
# There is no prior network: at test time $z$ is drawn from this same posterior, computed on
# the model's own outputs (Sec. 3.3). The sample drawn from $q(z_{i+1} \mid \mathbf{X}_{1:i})$ is
# $z_{i+1}$, and the decoder step that predicts frame $i+1$ reads it. The drawing shows this wiring
# at the widths of the model that section 4 trains (the shipped model's; numbers in brackets):

# %%
paper_wiring = dataclasses.replace(pretrained.config, trans_input="velocity", decoder_sees_frame=False,
                                   posterior_sees_next=False, prior_process="white")  # the options off, the shipped widths
draw_vrnn(paper_wiring)
plt.show()

# %% [markdown]
# ### The shipped variant: a conditional VAE
#
# **What the paper's posterior cannot do.** $q(z_{i+1} \mid \mathbf{X}_{1:i})$ sees only the
# past, so a sample of $z$ carries nothing about *which* of the possible next frames the data
# took. Under the L1 loss the decoder then learns to ignore the noise and predict the median next
# frame, and a rollout of median predictions settles into one pose. The shipped model changes
# two arrows of the drawing (`VRNNConfig` options, off by default):
#
# $$
# \begin{aligned}
# (\mu^s_i, \log\sigma^{2,s}_i) &= \mathrm{Linear}\big([h^s_i,\, e^s_{i+1}, e^{\bar s}_{i+1}]\big)
#     && q(z^s_{i+1} \mid \mathbf{X}_{1:i}, \mathbf{x}_{i+1}) \quad \texttt{posterior\_sees\_next}\\
# g^s_i &= \mathrm{RNN}^s_{dec}\big(\sigma(V^s [z^s_{i+1}, z^{\bar s}_{i+1}, e^s_i, e^{\bar s}_i]),\, g^s_{i-1}\big)
#     && \texttt{decoder\_sees\_frame}
# \end{aligned}
# $$
#
# - `posterior_sees_next`: the posterior also sees the frame it is to predict, so $z$ can carry
#   the part of the next frame that the past does not determine, and the KL charges for exactly
#   that information. This is a **conditional VAE** (as in Ling et al. 2020's motion VAE). At
#   generation the next frame is not known, so $z$ is drawn from a **prior**, not from the
#   posterior as in the paper: the KL pulls each frame's posterior towards $\mathcal{N}(0, I)$, and
#   the shipped model draws from a Gaussian process fitted to the posterior's codes of real
#   motion after training, which keeps how slowly they change from frame to frame
#   (`prior_process = "fitted"`, section 3 and notebook 06, section 0).
# - `decoder_sees_frame`: the decoders also see the current frame's embeddings, so what the past
#   determines does not have to pass through $z$ (and pay KL) at all. On its own, with the paper's
#   posterior, this lets the posterior collapse onto the prior entirely; together with
#   `posterior_sees_next`, $z$ is left with the unpredictable part.
#
# One consequence for every number below: with `posterior_sees_next`, `model(x).pred` decodes a
# posterior that **saw the target**, a reconstruction, not a prediction. A one-step
# prediction error must come from `model.predict(x, eps)`, which draws $z$ from the prior as the
# generator does (`eps = 0`: the prior's mean). `lab/pretrained/ABLATION.md` adds each option to the
# paper's recipe in turn and measures the one-step error, the KL, the plausibility of rollouts
# and whether samples from one seed diverge.

# %%
for name, cfg in [("paper's wiring (VRNNConfig())", VRNNConfig()), ("shipped model", pretrained.config)]:
    print(f"{name:30s} trans_input={cfg.trans_input!r:10s} decoder_sees_frame={cfg.decoder_sees_frame!s:5s} "
          f"posterior_sees_next={cfg.posterior_sees_next}")


# %% [markdown]
# Parameters per stream (module names end in `_t` / `_p`) and the cost of one generated
# frame, for the shipped model (whose architecture section 4 trains from scratch), the lab's
# default `VRNNConfig()` (what `python -m lab train` builds unless given `--config`), and the
# paper's widths (the paper gives widths only for its QuaterNet baselines, hidden 1000; we use
# them for both streams).

# %%
def count(model, stream):
    return sum(p.numel() for n, p in model.named_parameters() if n.split(".")[0].endswith("_" + stream))


for name, cfg in [("shipped = section 4's", pretrained.config), ("lab default", VRNNConfig()),
                  ("paper scale", VRNNConfig.paper_scale())]:
    m = TwoStreamVRNN(cfg)
    print(f"{name:21s} translation {count(m, 't') / 1e3:6.0f} k  pose {count(m, 'p') / 1e3:6.0f} k  "
          f"total {sum(p.numel() for p in m.parameters()) / 1e6:.2f} M  {m.flops_per_frame() / 1e6:.2f} MFLOP/frame")

# %% [markdown]
# ### The α-residual
#
# $\mathbf{x}_i = \alpha\,\mathbf{x}_{i-1} + (1-\alpha)\,f(\mathbf{X}_{1:i-1})$, with $\alpha$
# fixed (0.9 here, the value of the lab's default; the shipped model uses 0.97 and pulls towards
# a forecast instead of the last frame, section 3), is an exponential moving average: if $f$
# stayed constant, after $k$ steps
# $\mathbf{x}_k = \alpha^k \mathbf{x}_0 + (1 - \alpha^k)\, f$, so the output approaches $f$ with
# a time constant of $1/(1-\alpha) = 10$ frames. An untrained network's $f$ is arbitrary: with
# $\alpha = 0$ the first predicted frame jumps to it (the **first-frame jump**), with
# $\alpha = 0.9$ it moves only a tenth of the way. (Here the residual acts on the normalised
# features $n$; for translation on the heading-frame step, so "stay close" means "keep the
# velocity".)

# %%
k = np.arange(31)
fig, ax = plt.subplots(figsize=(6, 3))
for a in (0.0, 0.5, 0.9, 0.99):
    ax.plot(k, 1 - a**k, marker="o" if a == 0 else None, ms=3, label=f"α = {a:g}")
ax.set_xlabel("step k (f = 1 from k = 1, x_0 = 0)")
ax.set_ylabel("x_k")
ax.legend()
ax.set_title("α-residual: a constant f is approached at rate 1 - α")
plt.show()

# %% [markdown]
# The same at initialisation, on a real clip: one-step predictions (`predict`, from the past
# only) of the untrained shipped architecture, with and without the α-residual, against simply
# copying the last frame.

# %%
walk = feats[0][None]  # (1, T, 135), canonical
copy_err = metrics.e_rec(walk[:, :-1], walk[:, 1:])
for a in (0.0, 0.9):
    torch.manual_seed(0)
    m = TwoStreamVRNN(dataclasses.replace(pretrained.config, alpha=a))
    m.fit_normalization(feats)
    with torch.no_grad():
        err = metrics.e_rec(m.predict(walk), walk[:, 1:])
    print(f"untrained, alpha = {a}: e_rec = {err:.3g}   ({err / copy_err:.2g} x copying the last frame)")
print(f"copying the last frame:    e_rec = {copy_err:.3g}")

# %% [markdown]
# ## 3 · The loss
#
# Given the frames $\mathbf{X}_{1:i}$ the model is fed $\mathbf{X}_{1:i-1}$ and predicts
# $\hat{\mathbf{X}}_{2:i}$ (teacher forcing). The loss is
# $\mathcal{L} = \mathcal{L}_{rec} + \lambda_{vp}\mathcal{L}_{vp} + \lambda_{KL}\mathcal{L}_{KL}$
# with $\lambda_{vp} = 10^{-4}$; the paper uses $\lambda_{KL} = 1$ (no annealing), the shipped
# model $\lambda_{KL} = 0.1$ (below). The lab also offers a foot-contact term
# $\lambda_{contact}\mathcal{L}_{contact}$ that the paper does not have (end of this section); the
# shipped recipe does not use it any more.
#
# **Reconstruction (Eq. 3)**, frame-wise L1 plus $\lambda_{ts} = 5$ times the L1 of the time
# differences:
#
# $$
# \mathcal{L}_{rec} = |\hat{\mathbf{T}}_{2:i} - \mathbf{T}_{2:i}| + |\hat\Theta_{2:i} - \Theta_{2:i}|
#   + \lambda_{ts}\Big(|\Delta\hat{\mathbf{T}} - \Delta\mathbf{T}| + |\Delta\hat\Theta - \Delta\Theta|\Big),
#   \qquad \Delta y_m = y_{m+1} - y_m .
# $$
#
# The second term cares about *motion*, not position: a prediction with a constant offset
# pays only the first term, a jittery one mostly the second.

# %%
target = feats[0][None, :10]  # 10 real frames
offset = target.clone()
offset[..., 3:] += 0.01  # every 6D entry off by 0.01, every frame the same
jitter = target.clone()
jitter[..., 3:] += 0.01 * (-1.0) ** torch.arange(10)[None, :, None]  # +-0.01, alternating
for name, pred in [("constant offset", offset), ("jitter", jitter)]:
    parts = reconstruction_loss(pred, target, lambda_ts=5.0)
    print(f"{name:16s} frame-wise pose {parts['pose']:.2f}   time-difference pose {parts['pose_ts']:.2f}   "
          f"L_rec {parts['rec']:.2f}")

# %% [markdown]
# Every term is **summed over time and features per sequence** and averaged over the batch
# (`LossConfig.reduction = "sum"`), the scale on which Eq. 7 writes the KL, so that
# $\lambda_{KL} = 1$ weighs the terms as an ELBO does: here $10 \times 132 \times 0.01 = 13.2$
# for the offset's frame-wise term.
#
# **Units.** A summed L1 is the negative log-likelihood of a Laplace distribution, and its
# scale is set by the units of the error, which the paper does not state. In metres and raw
# 6D entries (`rec_units="raw"`) one-step errors are ~0.01, the likelihood is far too broad,
# and the cheapest ELBO is a *collapsed* posterior: carrying the pose through $z$ costs more
# KL than it saves. The lab therefore measures each feature's error in units of that feature's
# mean one-step change in the training windows (`rec_units="step"`, the default;
# `lab.losses.step_scale`). In those units the "stand still" predictor
# $\hat{\mathbf{x}}_{i+1} = \mathbf{x}_i$ scores 1 on every feature that moves (the joints the
# corpus's retargeting to SMPL never turns — the spine2 joint, the toes, the collar bones — and the
# 6D entries that a hinge such as the knee never changes sit at a floor scale and add 0, so the
# pose average is below 1):

# %%
windows = sample_batch(feats, 256, 32, torch.Generator().manual_seed(0))
scale = step_scale(windows)  # (135,) mean |x_{t+1} - x_t| per feature
still = reconstruction_loss(windows[:, :-1], windows[:, 1:], reduction="mean", scale=scale)
print(f"stand-still predictor, per element: frame-wise pose {still['pose']:.3f}, translation {still['trans']:.3f}")
print(f"typical one-step change: pelvis {scale[:3].mean():.4f} (m or m/frame), 6D entries {scale[3:].median():.4f}")

# %% [markdown]
# **Pose prior (Eq. 4)**, $\mathcal{L}_{vp} = |\phi(\hat\Theta^p_{2:i})|^2$ with $\phi$ the
# encoder mean of a pose VAE. VPoser's weights are licence-gated, so the lab ships its own
# VAE with VPoser's architecture, trained on the corpus's poses (`lab.models.PosePrior`). With
# $\lambda_{vp} = 10^{-4}$ it is a small term; the training below leaves it out to save time.
#
# **KL (Eq. 5–7).** Per stream, the KL of the posterior to $\mathcal{N}(0, I)$ summed over the
# sequence, $s = \sum_m \phi_{q,m}$ with $\phi_{q,m} = \tfrac12\sum_d(\sigma^2 + \mu^2 - 1 - \log\sigma^2)$,
# is replaced by its **Charbonnier penalty**
#
# $$
# \Psi(s) = \sqrt{1 + s^2} - 1 \;\le\; s, \qquad \Psi'(s) = \frac{s}{\sqrt{1+s^2}},
# $$
#
# and $\mathcal{L}_{KL}$ is the mean over the two streams. For small $s$, $\Psi(s) \approx s^2/2$
# and its gradient vanishes as the KL goes to 0: the paper's argument that $\Psi$ avoids posterior
# collapse. But $\Psi'$ is noticeably below 1 only while the KL of a **whole sequence** is a few
# nats or less, i.e. once nearly every latent unit has already collapsed. The models of this lab
# carry a hundred to a thousand or more nats per sequence (printed below for the shipped model), where
# $\Psi'(s) = 1 - O(s^{-2})$ and $\Psi(s) \approx s - 1$: $\Psi$ and the plain KL give the same
# gradients and train the same way (notebook 04 shows it on its toy models). The lab keeps
# $\Psi$ because the paper has it; what sets the balance between reconstruction and KL is
# $\lambda_{KL}$. The three modes of `lab.losses.kl.kl_loss`:

# %%
g = torch.Generator().manual_seed(0)
mu = 0.3 * torch.randn(2, 10, 4, generator=g)  # (batch, time, latent dims)
logvar = -0.2 + 0.1 * torch.randn(2, 10, 4, generator=g)
for mode in ("standard", "charbonnier_sequence", "charbonnier_mean"):
    print(f"{mode:22s} {float(kl_loss(mu, logvar, mode)):.4g}")
print("default:", LossConfig().kl_mode, "(Eq. 7: Psi of each sequence's summed KL, averaged over the batch)")
s = torch.tensor([0.01, 0.1, 1.0, 10.0, 100.0], dtype=torch.float64)
print("Psi(s) for s =", s.tolist(), "->", [float(f"{v:.3g}") for v in charbonnier(s)])
h_ship = info["history"]
for i, stream in enumerate(("translation", "pose")):
    kl = float(np.mean(h_ship[f"kl_raw_{i}"][-100:]))  # nats per 32-frame sequence, last 100 training steps
    print(f"shipped model, {stream:11s} stream: KL {kl:6.0f} nats/sequence -> Psi'(KL) = {kl / np.sqrt(1 + kl * kl):.6f}, "
          f"KL - Psi(KL) = {kl - float(charbonnier(torch.tensor(kl, dtype=torch.float64))):.3f}")

# %% [markdown]
# **Why $\lambda_{KL} = 0.1$.** With the conditional posterior, the KL is the price of the
# information about the next frame that $z$ carries. At $\lambda_{KL} = 1$ that price is high and
# the posterior carries little (about 20 nats per sequence, `lab/pretrained/train_shipped.py`):
# the model is nearly deterministic and its rollouts settle into one pose. At 0.1 the shipped
# model's posterior carries the roughly 100 (translation) and 430 (pose) nats per sequence
# printed above — information about the next frame that a forecast from the past, at the prior's
# mean, does not have (section 5). `lab/pretrained/ABLATION.md` has the row.
#
# **Foot contact (the lab's term, not the paper's).** Nothing in Eq. 3–7 knows where the floor
# is or that a planted foot does not move: a model trained on them alone lets its feet glide over
# the floor. The lab offers $\lambda_{contact}\mathcal{L}_{contact}$
# (`TrainConfig.lambda_contact`, `lab.losses.foot_contact_loss`): wherever a foot of the *real*
# motion stays put (it moves less than 5 mm horizontally in that step), the predicted foot pays
# for every centimetre it slides from where the fed frame had it, summed per sequence like the
# other terms. The recipe shipped until 2026-12-17 used $\lambda_{contact} = 5$, and it was the
# only way that recipe kept the feet from sliding, but it also made the body shuffle at 0.18 m/s.
# The sliding had another cause: generation drew a fresh $z \sim \mathcal{N}(0, I)$ every frame,
# while the codes the posterior gives real motion change slowly from frame to frame (notebook 06,
# section 0). The shipped model now draws $z$ from a process fitted to those codes
# (`VRNNConfig.prior_process = "fitted"`, `lab.models.latent_process`) and trains with
# $\lambda_{contact} = 0$. `lab/pretrained/ABLATION.md` has both rows.
#
# **Where the pull points, and a forecast in the loss (the lab's, shipped since 2026-12-18).**
# The α-residual of section 2 pulls each frame towards the last one, so the network's $f$ has to
# carry the whole frame, and the model shipped until 2026-12-18 forecast the next frame no better
# than copying the last one (notebook 07 has the one-step tables). A per-feature linear forecast
# of the next change from the last two, fitted by least squares to the training windows
# (`lab.models.vrnn.fit_linear_forecast`), forecasts the test subjects' frames better than
# constant velocity on its own. The shipped model centres the pull on it,
#
# $$
# \mathbf{x}_{i+1} = \alpha\,\big(\mathbf{x}_i + a \odot (\mathbf{x}_i - \mathbf{x}_{i-1}) + b \odot (\mathbf{x}_{i-1} - \mathbf{x}_{i-2})\big) + (1 - \alpha)\, f_i, \qquad \alpha = 0.97,
# $$
#
# per feature ($a, b$ fitted; $\mathbf{x}$ in the features the model predicts), for every
# feature but the horizontal step $(dx, dy)$, which keeps the pull on the last frame
# (`residual = "linear_except_step"`; with the step extrapolated too the body runs away). Two
# terms ask for a forecast during training: `lambda_forecast = 1`, the reconstruction term of
# `predict` at the prior's mean (what the one-step table of section 5 scores), and
# `lambda_joint = 30`, the predicted joints' mean distance from the real ones in cm per frame
# (`lab.losses.joint_loss`), on both. And the fitted prior process keeps its slow part eight
# times longer than the posterior's codes do (`prior_timescale = 8`, notebook 06, section 0).
# Each of these was chosen from scratch runs over several training seeds (the README has
# them, failures included); `lab/pretrained/ABLATION.md` adds them one at a time.

# %% [markdown]
# ## 4 · Training a small model from scratch
#
# `lab.train.train` does what Sec. 3.3 describes: random windows of the canonical training
# clips, teacher forcing, Adam with a cosine learning-rate decay, gradient clipping, NaN
# detection, seeded so a run repeats exactly. We train **the shipped architecture with the
# shipped recipe** (`ship_tc`: $\lambda_{KL} = 0.1$, step units,
# `own_rollout = 0.5`: *scheduled sampling* — a growing fraction of the windows, up to half,
# keeps a few real frames and continues with the model's own generation, so the model also
# learns from its own errors, which are all a 10-minute rollout consists of — without the
# foot-contact term; after the last step `train` fits the generation prior process to the
# posterior's codes on real windows, `prior_process = "fitted"`), from scratch, on the five
# walking clips, for 800 steps of 16 windows of 32 frames: under a minute and a half on
# one CPU core, where the shipped model had 2 500 steps of 32 windows on 100 minutes of motion.
# (2 500 is deliberate: longer runs of this recipe floated above the floor or sank into it,
# `lab/pretrained/train_shipped.py`.)
#
# Besides the training loss (a new random batch each step, so it is noisy) we track every 25
# steps, on one **fixed** batch of real windows with fixed noise: the training objective
# (whose posterior sees the targets) and the **forecast** error, the reconstruction term of
# `predict` at the prior mean — what the generator would do.

# %%
small = pretrained.config
tcfg = dataclasses.replace(ship_tc, steps=800, batch_size=16, seq_len=32, lambda_vp=0.0, seed=0)
print(f"recipe: lambda_KL {tcfg.lambda_kl}, own_rollout {tcfg.own_rollout} (ramped over the first "
      f"{tcfg.own_rollout_ramp:.0%} of the steps), lambda_contact {tcfg.lambda_contact:g}, "
      f"lambda_forecast {tcfg.lambda_forecast:g}, lambda_joint {tcfg.lambda_joint:g}, "
      f"KL {tcfg.kl_mode}, L1 in {tcfg.rec_units} units, "
      f"lr {tcfg.lr:g} -> {tcfg.lr_final:g}; model config: floor_height {small.floor_height}")
fixed = sample_batch(feats, 64, tcfg.seq_len, torch.Generator().manual_seed(1))
fixed_eps = torch.randn(64, tcfg.seq_len - 1, small.trans_latent + small.pose_latent,
                        generator=torch.Generator().manual_seed(2))
torch.manual_seed(0)
model = TwoStreamVRNN(small)
train_scale = fit_statistics(model, feats, tcfg)  # what train() fits first: the normalisation and L1 scale


@torch.no_grad()
def fixed_loss(model):
    out = model(fixed, eps=fixed_eps)
    parts = {k: float(v) for k, v in total_loss(out, fixed[:, 1:], tcfg.loss_config(), scale=train_scale).items()}
    forecast = model.predict(fixed, eps=torch.zeros_like(fixed_eps))
    parts["forecast"] = float(reconstruction_loss(forecast, fixed[:, 1:], scale=train_scale)["rec"])
    return parts


curve = {}  # step -> loss parts on the fixed batch
def track(step, parts):
    if (step + 1) % 25 == 0:
        curve[step + 1] = fixed_loss(model)


# %% [markdown]
# `train` is a loop of public calls you can make yourself (`lab.train`): `fit_statistics` once
# (above: the normalisation and the L1 scale, each from a generator of its own), then for every
# step `draw_batch` (the windows, the own-rollout windows, the noise, all from one generator
# seeded with `tcfg.seed`) and `train_step`: `step_losses` (the forward pass and every term of
# the recipe), backward, gradient clipping, Adam's step. Here is step 0 by hand, on a copy of
# the model; after training we check that it is exactly the first step `train` took.

# %%
# NBVAL_IGNORE_OUTPUT
hand = copy.deepcopy(model).train()
hand_opt = torch.optim.Adam(hand.parameters(), lr=learning_rate(tcfg, 0))
batch = draw_batch(hand, feats, tcfg, 0, torch.Generator().manual_seed(tcfg.seed))
hand_parts, _ = train_step(hand, hand_opt, batch, tcfg, rec_scale=train_scale)
print(f"step 0: {batch.x.shape[0]} windows of {batch.x.shape[1]} frames, {batch.n_own} of them continued by "
      f"the model's own rollout (the ramp starts at 0)")
print("  " + ", ".join(f"{k} {hand_parts[k]:.4g}" for k in ("loss", "rec", "kl", "joint", "forecast", "grad_norm")))

# %%
# NBVAL_IGNORE_OUTPUT
curve[0] = fixed_loss(model)  # before the first step (train() fits the same statistics again)
start = time.perf_counter()
result = train(model, feats, tcfg, callback=track)
seconds = time.perf_counter() - start
print(f"{tcfg.steps} steps in {seconds:.0f} s; fixed-batch loss {curve[0]['loss']:.4g} -> {curve[tcfg.steps]['loss']:.4g}")

# %%
print("train()'s step 0 is the step by hand, every term bit for bit:",
      all(result.history[k][0] == v for k, v in hand_parts.items()))

# %%
h = {k: np.asarray(v) for k, v in result.history.items()}
steps = np.arange(1, len(h["loss"]) + 1)
cs = sorted(curve)
smooth = lambda v, w=20: np.convolve(v, np.ones(w) / w, mode="valid")
fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
axes[0].plot(steps, h["rec"], color="#cccccc", lw=0.8, label="training batch")
axes[0].plot(steps[19:], smooth(h["rec"]), color="k", lw=1.2, label="training batch, 20-step mean")
axes[0].plot(cs, [curve[s]["rec"] for s in cs], "o-", color="C3", ms=3, label="fixed batch (posterior sees target)")
axes[0].plot(cs, [curve[s]["forecast"] for s in cs], "s-", color="C0", ms=3, label="fixed batch, forecast (prior mean)")
axes[0].set_title("L_rec (per sequence)")
axes[1].semilogy(steps, h["kl_raw_0"], color="C0", lw=0.8, label="translation stream")
axes[1].semilogy(steps, h["kl_raw_1"], color="C1", lw=0.8, label="pose stream")
axes[1].set_title("raw KL to N(0, I), nats per sequence")
axes[2].plot(cs, [tcfg.lambda_kl * curve[s]["kl"] for s in cs], "o-", color="C2", ms=3,
             label="lambda_KL x L_KL (mean of Psi(KL))")
axes[2].plot(cs, [curve[s]["loss"] - curve[0]["loss"] for s in cs], "o-", color="C3", ms=3,
             label="total loss - its start")
axes[2].set_title("fixed batch")
for ax in axes:
    ax.set_xlabel("step")
    ax.legend(fontsize=8)
axes[0].legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.16))  # below: keeps the curves free
plt.tight_layout()
plt.show()

# %%
first, last = curve[0], curve[tcfg.steps]
print("all training losses finite:", bool(np.isfinite(h["loss"]).all()))
print("fixed-batch loss decreased:", last["loss"] < first["loss"])
print("fixed-batch forecast error decreased:", last["forecast"] < first["forecast"])

# %%
# NBVAL_IGNORE_OUTPUT
for k, name in [("kl_raw_0", "translation"), ("kl_raw_1", "pose")]:
    print(f"raw KL, {name:11s} stream: first 20 steps {h[k][:20].mean():7.1f}, last 20 steps {h[k][-20:].mean():7.1f} nats/sequence")
print(f"fixed batch: L_rec {first['rec']:.0f} -> {last['rec']:.0f} (posterior sees the target), "
      f"forecast {first['forecast']:.0f} -> {last['forecast']:.0f}")

# %% [markdown]
# Read the curves with care. The **training-batch** $\mathcal{L}_{rec}$ (grey, black) hardly
# falls, and that is expected: up to step 400 a growing share of each batch (then half) continues
# with the model's *own* generation, whose targets (the real next frames, placed at the generated
# body) are harder to meet, so the training loss measures a moving target. The **fixed batch** of
# real windows shows the trend, and it splits in two: the reconstruction of the training
# objective (red), decoded from a posterior that sees the target, keeps falling, while the
# **forecast** at the prior mean (blue) falls less and levels off after about 350 steps. The gap between
# them is what $z$ has learned to carry about the next frame: information a forecast from the
# past does not have. The raw KL shows the same from the latent side: after a transient at the
# start it rises to a few hundred (translation) and over a thousand (pose) nats per sequence
# and levels off after about 300 steps — the range where
# $\Psi'(\mathrm{KL}) \approx 1$ (section 3) — and $\lambda_{KL} \mathcal{L}_{KL}$ (green) stays a
# small part of the total. 800 steps on five clips are only a start; the shipped model had
# 2 500 steps of 32 windows on the whole corpus. Next, what they buy.

# %% [markdown]
# ## 5 · One-step predictions, and first rollouts next to the shipped model
#
# The shipped C-model was trained by the lab's own command (`lab/pretrained/train_shipped.py`,
# `lab/pretrained/README.md`); its training settings travel with the checkpoint.

# %%
tc = info["train_config"]
print(f"shipped: {type(pretrained).__name__}, {pretrained.config.rnn}, residual {pretrained.config.residual!r}, "
      f"alpha {pretrained.config.alpha}, "
      f"hidden {pretrained.config.trans_hidden}/{pretrained.config.pose_hidden}; trained {info['step']} steps of "
      f"{tc['batch_size']} x {tc['seq_len']} frames, KL {tc['kl_mode']}, lambda_KL {tc['lambda_kl']}, "
      f"own_rollout {tc['own_rollout']}, lambda_contact {tc.get('lambda_contact', 0.0):g}, "
      f"lambda_forecast {tc.get('lambda_forecast', 0.0):g}, lambda_joint {tc.get('lambda_joint', 0.0):g}")
print(f"ours:    the same architecture and recipe; trained {result.step} steps of "
      f"{tcfg.batch_size} x {tcfg.seq_len} frames on {len(train_clips)} walking clips")

# %% [markdown]
# First the one-step view: teacher-forced predictions on windows of the CMU corpus's **test
# subjects** (never seen in training; `lab.eval.benchmark.one_step_windows`), each frame predicted
# from the real frames before it by `predict` at the prior mean, against two trivial
# predictors: **copy the last frame** and **constant velocity** ($2\mathbf{x}_t - \mathbf{x}_{t-1}$).
# Two figures (`lab.eval.benchmark.one_step_errors`): $e_{rec}$ of Sec. 4.3 (frame-wise L1 in
# metres and 6D, averaged over elements) and the mean joint-position error in cm. The last row is
# what `model(x).pred` would report: the posterior that sees the target.

# %%
test_corpus = load_corpus("test", fps=30.0)
test_windows = one_step_windows(pretrained, test_corpus, max_windows=256)  # (B, 32, 135), as rollout seeds them
rows = one_step_errors(pretrained, test_windows)  # model (prior mean), copy last frame, constant velocity
with torch.no_grad():
    zeros = torch.zeros(len(test_windows), test_windows.shape[1] - 1, pretrained.noise_dim)
    cheat = pretrained(test_windows, eps=zeros).pred[:, 1:]  # the posterior mean, having seen each target
target = test_windows[:, 2:]
table = {"copy last frame": rows["copy last frame"], "constant velocity": rows["constant velocity"],
         "shipped, predict (prior mean)": rows["model"],
         "shipped, model(x).pred (sees target)": {"e_rec": metrics.e_rec(cheat, target), "joint_m": joint_error(cheat, target)}}


def show(table):
    print(f"{len(test_windows)} windows of {test_windows.shape[1]} frames from {len(test_corpus)} test-subject clips")
    for name, r in table.items():
        print(f"  {name:38s} e_rec {r['e_rec']:.4f}   joint error {100 * r['joint_m']:5.2f} cm")


show(table)

# %%
# NBVAL_IGNORE_OUTPUT
torch.manual_seed(0)
untrained = TwoStreamVRNN(small)
untrained.fit_normalization(list(sample_batch(feats, 512, tcfg.seq_len, torch.Generator().manual_seed(1))))
for name, m in [("untrained", untrained), (f"ours, {result.step} steps", model)]:
    r = one_step_errors(m, test_windows)["model"]
    print(f"  {name:38s} e_rec {r['e_rec']:.4f}   joint error {100 * r['joint_m']:5.2f} cm")

# %% [markdown]
# Read this table plainly. From the past alone, at the prior's mean, the shipped model predicts
# the next frame **three times better than copying the last frame** (e_rec 0.0070 against
# 0.0203, 0.68 cm against 2.71 cm) and a little better than **constant velocity** in $e_{rec}$
# (0.0070 against 0.0076); in joint position the two tie on these windows (0.68 cm each; the
# benchmark's one-step target, the model below both baselines on every test-subject window, is
# in `lab/pretrained/README.md`). Most of that is the residual's pull towards a fitted linear
# forecast (section 3): the untrained model of the next table, held there by α = 0.97, is
# already close to constant velocity. The posterior that has seen the target (last row) scores
# 0.0064 and 0.65 cm. The gap between the two shipped rows is the information about the next
# frame that the model puts into $z$ (the roughly 100 and 430 nats per sequence of section 3);
# decoding the prior's mean throws that away, and the mean is not a typical value of $z$ either:
# in 40 dimensions a typical sample lies far from the mean. (The shipped model's prior is the
# process fitted to the posterior's codes, notebook 06 section 0; its mean is their mean, and
# `predict` at `eps = 0` decodes it at every step.) Reporting `model(x).pred` instead of
# `predict` would have made the model look better than it is.
#
# The second table (not checked: it depends on the run) shows what 800 steps on five walking
# clips do: our model forecasts worse than the untrained one, which its α-residual holds close
# to the fitted forecast; the short run pulls it away from that forecast more than it teaches
# it. One-step scores compare models trained on the same data (the paper's Table 2); they say
# little about the motion a model generates, which is what the rollouts below and notebook 06
# look at.
#
# Then the real use: both models continue the first frame of the DeepMimic walk clip for
# 10 seconds (seed 0). Strips show every second; the given frame is grey, generated ones red.

# %%
walk_m = load_sample("walk").resample(30.0)
seconds_out = 10
ours = rollout(model, walk_m[:1], seconds_out * 30, seed=0)[0]
theirs = rollout(pretrained, walk_m[:1], seconds_out * 30, seed=0)[0]
fig, axes = plt.subplots(2, 1, figsize=(14, 7))
for ax, m, name in [(axes[0], ours, f"ours ({result.step} steps, 5 walking clips)"), (axes[1], theirs, "shipped")]:
    plot_frames(m, frames=list(range(0, len(m), 30)), ax=ax, given_frames=1, title=name)
plt.tight_layout()
plt.show()

# %%
fig, ax = plt.subplots(figsize=(6, 5))
plot_trajectory([walk_m, ours, theirs], labels=["walk (real)", "ours", "shipped"], ax=ax)
ax.set_title("top view of the pelvis path")
plt.show()

# %%
# NBVAL_IGNORE_OUTPUT
MotionPlayer([walk_m, ours, theirs], labels=["walk (real)", "ours", "shipped"],
             colors=["#1f77b4", "#d62728", "#d62728"], given_frames=[None, 1, 1], width=720, height=340)

# %% [markdown]
# A number for "does it keep moving": the pose standard deviation (`lab.eval.rollout_stats.pose_std`,
# the spread of the body joints' 6D entries over time) of the last 5 seconds, relative to that
# of the corpus's training clips. A rollout that has settled into a still pose scores 0.

# %%
# NBVAL_IGNORE_OUTPUT
ref = reference_stats(corpus)
for name, m in [("ours", ours), ("shipped", theirs)]:
    print(f"{name:8s} last-5-s pose std = {pose_std(m[-150:]) / ref.pose_std:.2f} x the data's; "
          f"pelvis height {float(m.trans[:, 2].min()):.2f}..{float(m.trans[:, 2].max()):.2f} m")

# %% [markdown]
# Things to look for, in the strips and the player: does each model keep moving or settle into
# a still pose; do the feet stay on the ground (nothing but the data and the floor-height input
# holds the pelvis at a plausible height); does the pose stay human? Here, ours (800 steps on
# five clips) stands upright and walks a loop about 3 m across, its arms often held stiffly out
# from the body. The shipped model keeps walking, a little faster than the seed (which walks at
# 0.93 m/s; the shipped model covers about 12 m of path in the 10 s), feet on the floor, leaning
# forward a little in the last seconds; its path goes 7 m out and curves back. The two move
# about equally (last-5-s pose spread 0.20-0.22 × the data's). Notebook 06 asks the same over
# ten minutes, with numbers.

# %%
print("both rollouts finite:", all(bool(torch.isfinite(m.rot).all() and torch.isfinite(m.trans).all())
                                    for m in (ours, theirs)))
print("both start at the given frame:", all(bool(torch.allclose(m.rot[0], walk_m.rot[0])) for m in (ours, theirs)))

# %% [markdown]
# **From the command line.** `python -m lab train` trains on the lab's 12 DeepMimic sample clips
# (`lab.data.load_split("train")`; the shipped model itself was trained on the CMU corpus by
# `lab/pretrained/train_shipped.py`). `--config shipped` gives it the architecture and recipe of
# section 4 (without it, the command builds the lab default `VRNNConfig()`, the 0.82 M-parameter
# row of the table in section 2). A short run, a few minutes on one core, and a rollout from it:
#
# ```
# python -m lab train --config shipped --steps 300 --out /tmp/my_c.pt
# python -m lab generate --checkpoint /tmp/my_c.pt --seed-clip walk --minutes 1 --out /tmp/walk.npz --gif /tmp/walk.gif
# ```
#
# The first prints the model and its size, then a summary of the last steps' losses; the second
# writes `/tmp/walk.npz` (AMASS layout, loads with `lab.io.load_amass`) and a GIF of the first
# 10 s. `python -m lab generate --help` lists BVH export, several samples and longer prefixes.
#
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="05.1" tags=["exercise"]
# **Exercise 1.** **The α-residual's lag.** With α = 0.9 and a network output $f$ that jumps to a new constant
# value, after how many steps has the output covered 90 % of the way (section 2's curves)? What
# does that mean at the first generated frame of an untrained model, and for a motion that must
# change quickly?
# *Answer:* `answer =` the smallest number of steps $k$ (an integer).

# %% [markdown] tags=["solution"]
# **Solution 1.** After $k$ steps the output has covered $1 - \alpha^k$ of the way, so $k \ge \ln 0.1 / \ln 0.9$:
# 22 steps, about 0.7 s at 30 fps (the time constant $1/(1-\alpha) = 10$ steps covers only
# 65 %). At the first frame an untrained network's arbitrary $f$ moves the output only a tenth
# of the way (section 2's table: about half the copy error instead of several times it with
# α = 0); the price is that the output follows a change of $f$ only over several frames.

# %% tags=["solution"]
import lab.exercises

k90 = int(np.ceil(np.log(0.1) / np.log(0.9)))
print(f"{k90} steps: 1 - 0.9^{k90} = {1 - 0.9**k90:.3f}, 1 - 0.9^{k90 - 1} = {1 - 0.9**(k90 - 1):.3f}")
lab.exercises.check("05.1", k90)

# %% [markdown] exercise="05.2" tags=["exercise"]
# **Exercise 2.** **Where Ψ differs from the standard KL.** $\Psi'(s) = s/\sqrt{1+s^2}$ is the factor by which the
# Charbonnier penalty weakens the gradient on a sequence's KL $s$. At what KL does $\Psi$ push
# with 90 % of the standard KL's gradient? Compare with the KL per sequence that the shipped
# model and our small model carry (sections 3 and 4): can $\Psi$ keep their latent units from
# collapsing?
# *Answer:* `answer =` that KL $s$ in nats (a number).

# %% [markdown] tags=["solution"]
# **Solution 2.** $s/\sqrt{1+s^2} = 0.9$ gives $s = 0.9/\sqrt{0.19} \approx 2.06$ nats. Below a couple of nats per
# *sequence*, i.e. once nearly every latent unit has already collapsed, $\Psi$ eases the
# pressure; at the hundreds of nats per sequence both models carry (printed in sections 3 and
# 4), $\Psi'(s) = 1 - O(s^{-2})$ is 1 to within $10^{-5}$, and $\Psi$ trains practically like the
# standard KL: it neither prevents nor causes collapse there, and $\lambda_{KL}$ decides how much
# the posterior carries (notebook 04 shows the same on its toy models). To see it, train the
# small model again with `dataclasses.replace(tcfg, kl_mode="standard")` and plot its raw KL
# curves over ours (under a minute and a half): they lie nearly on top of each other.

# %% tags=["solution"]
s90 = 0.9 / np.sqrt(1 - 0.9**2)
print(f"Psi'(s) = 0.9 at s = {s90:.3f} nats")
for i, name in enumerate(("translation", "pose")):
    kl = float(np.mean(h_ship[f"kl_raw_{i}"][-100:]))  # as in section 3
    print(f"shipped model, {name:11s} stream: KL {kl:.0f} nats/sequence, 1 - Psi'(KL) = {1 - kl / np.sqrt(1 + kl * kl):.1e}")
lab.exercises.check("05.2", s90)

# %% [markdown] exercise="05.3" tags=["exercise"]
# **Exercise 3.** **The paper's posterior.** Build an untrained model with the paper's posterior,
# `m = TwoStreamVRNN(dataclasses.replace(small, posterior_sees_next=False, prior_process="white"))` (the
# fitted prior process belongs to the posterior that sees the next frame), fit its normalisation
# to `feats`, and compare `m(walk, eps=z).pred` with `m.predict(walk, eps=z)` (`walk`: section 2's clip) at zero
# noise `z = torch.zeros(1, walk.shape[1] - 1, m.noise_dim)`. Is `model(x).pred` still a
# prediction that has seen the target? (To see what the wiring does to a trained model, train it
# with `train(m, feats, tcfg)` and repeat section 5's tables and rollout: a few minutes.)
# *Answer:* `answer =` the largest absolute difference between the two (a number).

# %% [markdown] tags=["solution"]
# **Solution 3.** The difference is 0: with the paper's posterior, which sees only the past, `model(x).pred`
# *is* the one-step prediction (`SequenceModel.predict` is `self(x, eps).pred`), so there is
# nothing to cheat with. Only a posterior that sees the target makes the two differ, as for the
# shipped wiring (printed below for comparison; untrained, its decoder hardly uses $z$ yet, so
# the difference is small: for the trained shipped model it is the gap between the last two rows
# of section 5's table).

# %% tags=["solution"]
for sees_next in (False, True):
    torch.manual_seed(0)
    mp = TwoStreamVRNN(dataclasses.replace(small, posterior_sees_next=sees_next,
                                           prior_process=small.prior_process if sees_next else "white"))
    mp.fit_normalization(feats)
    z = torch.zeros(1, walk.shape[1] - 1, mp.noise_dim)
    with torch.no_grad():
        gap = float((mp(walk, eps=z).pred - mp.predict(walk, eps=z)).abs().max())
    print(f"posterior_sees_next={sees_next!s:5s}: largest |model(x).pred - predict(x)| = {gap:.3g}")
    if not sees_next:
        paper_gap = gap
lab.exercises.check("05.3", paper_gap)

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can draw one step of the two-stream VRNN and say where the shipped model's two options change it
# - [ ] I can compute the reconstruction, KL and Charbonnier terms by hand on a small example
# - [ ] I can say why Ψ trains like the standard KL at hundreds of nats per sequence, and what sets the balance instead (λ_KL)
# - [ ] I read a one-step table against copying and constant velocity, from `predict`, not `model(x).pred`
# - [ ] I can train the small model and tell the training-batch loss from the fixed-batch forecast
