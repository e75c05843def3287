"""Build notebooks/05_train_vrnn.ipynb and notebooks/06_rollouts.ipynb from this script.

The notebooks are written here as lists of cells, so their text can be reviewed as code.
Run, then execute them in place (outputs are committed):

    .venv/bin/python scripts/make_nb_05_06.py
    .venv/bin/python -m lab.notebooks 05_train_vrnn.ipynb 06_rollouts.ipynb

``--dev-checkpoint PATH --out-dir DIR`` writes copies that load PATH instead of the shipped
pretrained model (for working on the notebooks before ``lab/pretrained/`` exists).
"""

from __future__ import annotations

import argparse
import pathlib

import nbformat
from nbgen import (  # scripts/nbgen.py (run as scripts/make_nb_*.py)
    ROOT,
    checklist,
    code,
    exercise,
    header,
    md,
    solution_code,
    solution_md,
    write,
)

PRETRAINED_LOAD = "load_pretrained()"
# measured seconds of `python -m lab.notebooks NAME` on the lab's 2-core machine (shown in the header)
T05, T06 = 101, 369


# ====================================================================== 05_train_vrnn
NB05 = [
    md(r"""
    # 05 · Training the two-stream VRNN (Sec. 3.2–3.3)

    This is the model of the paper: a **cross-conditional two-stream variational RNN** (the
    "C-model"). One stream carries the body translation, the other the body pose; each has an
    encoder that predicts a distribution over a latent variable and a decoder that turns the
    latent sequence into the next frame; the streams see each other's features. An
    **α-residual** keeps each output close to the previous frame.

    The lab ships this model trained on the CMU corpus (notebook 10) with a few **documented
    departures from the paper** (`lab/pretrained/train_shipped.py`); each is explained below where
    it belongs, and `lab/pretrained/ABLATION.md` measures what each one buys.

    1. what the model sees: 135 numbers per frame, in the canonical frame, and the root motion in
       the body's own heading frame;
    2. the architecture, drawn from the code (`lab.models.vrnn`): the paper's wiring, the
       shipped variant (a conditional VAE), and the α-residual;
    3. the loss: Eq. 3 (reconstruction), Eq. 4 (pose prior), Eq. 5–7 (Charbonnier KL), with small
       numeric examples (`lab.losses`, `lab.kl`), the $\lambda_{KL}$ the shipped model uses, and the
       lab's foot-contact term (not in the paper, and no longer in the shipped recipe);
    4. training a small model of the shipped architecture and recipe from scratch on a few walking
       clips of the corpus, in a few minutes (`lab.train`);
    5. one-step predictions against trivial baselines, and first rollouts next to the shipped
       model's (`lab.evaluation`, `lab.generate`).

    The same training runs from the command line: `python -m lab train --help`.
    """),
    header(["read the two-stream VRNN's wiring from the code, and say what the shipped model's conditional-VAE "
            "variant changes and why",
            "compute each term of the loss (Eq. 3-7) on small examples, and say at which KL scale the "
            "Charbonnier penalty differs from the standard KL",
            "train a small model from scratch and read its curves (training batch, fixed batch, forecast, raw KL)",
            "compare one-step predictions with the copy and constant-velocity baselines, using `predict`, "
            "not a posterior that has seen the target"],
           "01 (6D rotations), 02 (the canonical frame), 03 (the ELBO) and 04 (the Charbonnier KL); "
           "10 describes the corpus the shipped model was trained on.", 60, T05),
    code(r"""
    import copy
    import dataclasses
    import time

    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from lab import metrics
    from lab.data import load_corpus, load_sample
    from lab.diagrams import draw_vrnn
    from lab.evaluation import joint_error, one_step_errors, one_step_windows
    from lab.generate import rollout
    from lab.kl import charbonnier, kl_loss
    from lab.losses import LossConfig, reconstruction_loss, step_scale, total_loss
    from lab.models import TwoStreamVRNN, VRNNConfig, load_checkpoint, load_pretrained
    from lab.models.common import heading_repr, rotate_features_z, velocity_repr
    from lab.rollout_stats import pose_std, reference_stats
    from lab.train import (draw_batch, fit_statistics, learning_rate, prepare_clips, sample_batch, train,
                           train_config_from_dict, train_step)
    from lab.utils import seed_everything
    from lab.viz import MotionPlayer, plot_frames, plot_trajectory

    torch.set_num_threads(1)  # small models: one thread is faster here, and results do not depend on the core count
    gen = seed_everything(0)
    pretrained = load_pretrained()  # the shipped C-model; its model and training configs travel with it
    info = pretrained.checkpoint_info
    ship_tc = train_config_from_dict(info["train_config"])
    """),
    md(r"""
    ## 1 · What the model sees

    A frame is $\mathbf{x}_i = (\mathbf{t}_i, \boldsymbol{\theta}_i)$: the pelvis position
    $\mathbf{t}_i \in \mathbb{R}^3$ (metres) and the 22 joint rotations in 6D,
    $\boldsymbol{\theta}_i \in \mathbb{R}^{132}$ (notebook 01). Every training clip is first moved
    into the **canonical frame** of its first frame (notebook 02) and its mirror image is added.
    Training batches are random windows of the clips, each turned by a random angle about the
    vertical axis. The shipped model keeps the pelvis height as the height above the floor
    (`floor_height`; in the paper's canonical frame it is relative to the first frame's pelvis,
    and "z = 0" would mean standing in one clip and lying in another).

    The shipped model learned from the **CMU corpus's training subjects** (notebook 10), about
    100 minutes of motion. Section 4 trains a small model in a few minutes, so it uses a few walking
    clips of the same corpus.
    """),
    code(r"""
    corpus = load_corpus("train", fps=30.0)
    print(f"CMU training subjects: {len(corpus)} clips, {sum(m.duration for m in corpus) / 60:.0f} min at 30 fps")
    WALKS = ["69_06", "69_07", "69_08", "69_09", "69_10"]  # subject 69, 'walk and turn (repeated)'
    train_clips = [m for m in corpus if m.name in WALKS]
    feats = prepare_clips(train_clips, floor_height=ship_tc.floor_height)  # canonical (T, 135) tensors, clips + mirrors
    frames = sum(len(f) for f in feats)
    print(f"section 4 trains on {len(train_clips)} of them ({', '.join(WALKS)}) -> {len(feats)} sequences with mirrors, "
          f"{frames} frames ({frames / 30 / 60:.1f} min)")
    print("one frame:", tuple(feats[0][0].shape), "= 3 (pelvis) + 22 x 6 (joint rotations)")
    print("canonical: first pelvis at x = y = 0:", bool(torch.allclose(feats[0][0, :2], torch.zeros(2), atol=1e-5)),
          f"| z = height above the floor: {float(feats[0][0, 2]):.2f} m")
    """),
    md(r"""
    **What the translation stream is fed.** Not the absolute $(x_i, y_i)$ of the paper read
    literally: a perpetual walker leaves any range of absolute positions within seconds. The lab's
    default (`trans_input="velocity"`) feeds the pelvis's horizontal **displacement**
    $(dx_i, dy_i)$ and its height $z_i$. The shipped model goes one step further
    (`trans_input="heading"`, `lab.models.common.heading_repr`): the displacement *and the root
    orientation* are expressed in the body's own **heading frame** of the previous frame, so
    "one step forward, turning a little left" is the same few numbers whichever way the body
    faces. In the world frame the network would have to rotate every step by the current heading,
    and the α-residual below would pull the world velocity and root orientation towards their
    data mean (zero, over all headings). The check: the same walk, turned by 90° about the
    vertical, changes the world-frame root features but not the heading-frame ones. $x, y$ and the
    heading are integrated back at the output.
    """),
    code(r"""
    w = feats[0][None, :60]  # 2 s of walking, canonical
    turned = rotate_features_z(w, torch.tensor(0.0), torch.tensor(1.0))  # the same walk, turned 90 degrees about z
    for name, rep in [("velocity (world frame)", velocity_repr), ("heading (body frame)", heading_repr)]:
        d = float((rep(turned) - rep(w))[..., :9].abs().max())
        print(f"{name:24s} root features (step, height, root 6D) change by up to {d:.4f} when the walk is turned")
    """),
    md(r"""
    ## 2 · The architecture

    ### The paper's wiring

    The wiring below is the one implemented in `lab.models.vrnn` (its docstring is the reference)
    with the options off (as in `VRNNConfig()`). $s \in \{t, p\}$ is the stream, $\bar s$ the other
    one, $[\cdot,\cdot]$ concatenation and $\sigma(x) = x\,\mathrm{sigmoid}(x)$ the Swish
    activation. From frame $i$ to a prediction of frame $i+1$:

    $$
    \begin{aligned}
    n_i &= (r_i - \mu_{data}) / \sigma_{data}, \qquad e^s_i = \sigma(W^s n^s_i)
        && \text{normalise, embed}\\
    h^s_i &= \mathrm{RNN}^s_{enc}\big([e^s_i, e^{\bar s}_i],\, h^s_{i-1}\big),
        \quad (\mu^s_i, \log\sigma^{2,s}_i) = \mathrm{Linear}(h^s_i)
        && q(z^s_{i+1} \mid \mathbf{X}_{1:i})\\
    z^s_{i+1} &= \mu^s_i + \sigma^s_i \odot \epsilon, \quad \epsilon \sim \mathcal{N}(0, I)
        && \text{reparameterised sample}\\
    g^s_i &= \mathrm{RNN}^s_{dec}\big(\sigma(V^s [z^s_{i+1}, z^{\bar s}_{i+1}]),\, g^s_{i-1}\big),
        \quad f^s_i = \mathrm{Linear}(\sigma(\mathrm{Linear}(g^s_i)))
        && \text{the latent sequence so far}\\
    n^s_{i+1} &= \alpha\, n^s_i + (1 - \alpha)\, f^s_i
        && \alpha\text{-residual}
    \end{aligned}
    $$

    The encoder sees the current frame and (through its state) the past, so it models the
    posterior $q_\alpha(\mathbf{Z}_{2:i} \mid \mathbf{X}_{1:i-1})$ — the encoder *predicts*
    (the paper's assumption below Eq. 2). The decoder RNN runs over the latent sequence.
    There is no prior network: at test time $z$ is drawn from this same posterior, computed on
    the model's own outputs (Sec. 3.3). The sample drawn from $q(z_{i+1} \mid \mathbf{X}_{1:i})$ is
    $z_{i+1}$, and the decoder step that predicts frame $i+1$ reads it. The drawing shows this wiring
    at the widths of the model that section 4 trains (the shipped model's; numbers in brackets):
    """),
    code(r"""
    paper_wiring = dataclasses.replace(pretrained.config, trans_input="velocity", decoder_sees_frame=False,
                                       posterior_sees_next=False, prior_process="white")  # the options off, the shipped widths
    draw_vrnn(paper_wiring)
    plt.show()
    """),
    md(r"""
    ### The shipped variant: a conditional VAE

    **What the paper's posterior cannot do.** $q(z_{i+1} \mid \mathbf{X}_{1:i})$ sees only the
    past, so a sample of $z$ carries nothing about *which* of the possible next frames the data
    took. Under the L1 loss the decoder then learns to ignore the noise and predict the median next
    frame, and a rollout of median predictions settles into one pose. The shipped model changes
    two arrows of the drawing (`VRNNConfig` options, off by default):

    $$
    \begin{aligned}
    (\mu^s_i, \log\sigma^{2,s}_i) &= \mathrm{Linear}\big([h^s_i,\, e^s_{i+1}, e^{\bar s}_{i+1}]\big)
        && q(z^s_{i+1} \mid \mathbf{X}_{1:i}, \mathbf{x}_{i+1}) \quad \texttt{posterior\_sees\_next}\\
    g^s_i &= \mathrm{RNN}^s_{dec}\big(\sigma(V^s [z^s_{i+1}, z^{\bar s}_{i+1}, e^s_i, e^{\bar s}_i]),\, g^s_{i-1}\big)
        && \texttt{decoder\_sees\_frame}
    \end{aligned}
    $$

    - `posterior_sees_next`: the posterior also sees the frame it is to predict, so $z$ can carry
      the part of the next frame that the past does not determine, and the KL charges for exactly
      that information. This is a **conditional VAE** (as in Ling et al. 2020's motion VAE). At
      generation the next frame is not known, so $z$ is drawn from a **prior**, not from the
      posterior as in the paper: the KL pulls each frame's posterior towards $\mathcal{N}(0, I)$, and
      the shipped model draws from a Gaussian process fitted to the posterior's codes of real
      motion after training, which keeps how slowly they change from frame to frame
      (`prior_process = "fitted"`, section 3 and notebook 06, section 0).
    - `decoder_sees_frame`: the decoders also see the current frame's embeddings, so what the past
      determines does not have to pass through $z$ (and pay KL) at all. On its own, with the paper's
      posterior, this lets the posterior collapse onto the prior entirely; together with
      `posterior_sees_next`, $z$ is left with the unpredictable part.

    One consequence for every number below: with `posterior_sees_next`, `model(x).pred` decodes a
    posterior that **saw the target**, a reconstruction, not a prediction. A one-step
    prediction error must come from `model.predict(x, eps)`, which draws $z$ from the prior as the
    generator does (`eps = 0`: the prior's mean). `lab/pretrained/ABLATION.md` adds each option to the
    paper's recipe in turn and measures the one-step error, the KL, the plausibility of rollouts
    and whether samples from one seed diverge.
    """),
    code(r"""
    for name, cfg in [("paper's wiring (VRNNConfig())", VRNNConfig()), ("shipped model", pretrained.config)]:
        print(f"{name:30s} trans_input={cfg.trans_input!r:10s} decoder_sees_frame={cfg.decoder_sees_frame!s:5s} "
              f"posterior_sees_next={cfg.posterior_sees_next}")
    """),
    md(r"""
    Parameters per stream (module names end in `_t` / `_p`) and the cost of one generated
    frame, for the shipped model (whose architecture section 4 trains from scratch), the lab's
    default `VRNNConfig()` (what `python -m lab train` builds unless given `--config`), and the
    paper's widths (the paper gives widths only for its QuaterNet baselines, hidden 1000; we use
    them for both streams).
    """),
    code(r"""
    def count(model, stream):
        return sum(p.numel() for n, p in model.named_parameters() if n.split(".")[0].endswith("_" + stream))


    for name, cfg in [("shipped = section 4's", pretrained.config), ("lab default", VRNNConfig()),
                      ("paper scale", VRNNConfig.paper_scale())]:
        m = TwoStreamVRNN(cfg)
        print(f"{name:21s} translation {count(m, 't') / 1e3:6.0f} k  pose {count(m, 'p') / 1e3:6.0f} k  "
              f"total {sum(p.numel() for p in m.parameters()) / 1e6:.2f} M  {m.flops_per_frame() / 1e6:.2f} MFLOP/frame")
    """),
    md(r"""
    ### The α-residual

    $\mathbf{x}_i = \alpha\,\mathbf{x}_{i-1} + (1-\alpha)\,f(\mathbf{X}_{1:i-1})$, with $\alpha$
    fixed (0.9 here, the value of the lab's default; the shipped model uses 0.97 and pulls towards
    a forecast instead of the last frame, section 3), is an exponential moving average: if $f$
    stayed constant, after $k$ steps
    $\mathbf{x}_k = \alpha^k \mathbf{x}_0 + (1 - \alpha^k)\, f$, so the output approaches $f$ with
    a time constant of $1/(1-\alpha) = 10$ frames. An untrained network's $f$ is arbitrary: with
    $\alpha = 0$ the first predicted frame jumps to it (the **first-frame jump**), with
    $\alpha = 0.9$ it moves only a tenth of the way. (Here the residual acts on the normalised
    features $n$; for translation on the heading-frame step, so "stay close" means "keep the
    velocity".)
    """),
    code(r"""
    k = np.arange(31)
    fig, ax = plt.subplots(figsize=(6, 3))
    for a in (0.0, 0.5, 0.9, 0.99):
        ax.plot(k, 1 - a**k, marker="o" if a == 0 else None, ms=3, label=f"α = {a:g}")
    ax.set_xlabel("step k (f = 1 from k = 1, x_0 = 0)")
    ax.set_ylabel("x_k")
    ax.legend()
    ax.set_title("α-residual: a constant f is approached at rate 1 - α")
    plt.show()
    """),
    md(r"""
    The same at initialisation, on a real clip: one-step predictions (`predict`, from the past
    only) of the untrained shipped architecture, with and without the α-residual, against simply
    copying the last frame.
    """),
    code(r"""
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
    """),
    md(r"""
    ## 3 · The loss

    Given the frames $\mathbf{X}_{1:i}$ the model is fed $\mathbf{X}_{1:i-1}$ and predicts
    $\hat{\mathbf{X}}_{2:i}$ (teacher forcing). The loss is
    $\mathcal{L} = \mathcal{L}_{rec} + \lambda_{vp}\mathcal{L}_{vp} + \lambda_{KL}\mathcal{L}_{KL}$
    with $\lambda_{vp} = 10^{-4}$; the paper uses $\lambda_{KL} = 1$ (no annealing), the shipped
    model $\lambda_{KL} = 0.1$ (below). The lab also offers a foot-contact term
    $\lambda_{contact}\mathcal{L}_{contact}$ that the paper does not have (end of this section); the
    shipped recipe does not use it any more.

    **Reconstruction (Eq. 3)**, frame-wise L1 plus $\lambda_{ts} = 5$ times the L1 of the time
    differences:

    $$
    \mathcal{L}_{rec} = |\hat{\mathbf{T}}_{2:i} - \mathbf{T}_{2:i}| + |\hat\Theta_{2:i} - \Theta_{2:i}|
      + \lambda_{ts}\Big(|\Delta\hat{\mathbf{T}} - \Delta\mathbf{T}| + |\Delta\hat\Theta - \Delta\Theta|\Big),
      \qquad \Delta y_m = y_{m+1} - y_m .
    $$

    The second term cares about *motion*, not position: a prediction with a constant offset
    pays only the first term, a jittery one mostly the second.
    """),
    code(r"""
    target = feats[0][None, :10]  # 10 real frames
    offset = target.clone()
    offset[..., 3:] += 0.01  # every 6D entry off by 0.01, every frame the same
    jitter = target.clone()
    jitter[..., 3:] += 0.01 * (-1.0) ** torch.arange(10)[None, :, None]  # +-0.01, alternating
    for name, pred in [("constant offset", offset), ("jitter", jitter)]:
        parts = reconstruction_loss(pred, target, lambda_ts=5.0)
        print(f"{name:16s} frame-wise pose {parts['pose']:.2f}   time-difference pose {parts['pose_ts']:.2f}   "
              f"L_rec {parts['rec']:.2f}")
    """),
    md(r"""
    Every term is **summed over time and features per sequence** and averaged over the batch
    (`LossConfig.reduction = "sum"`), the scale on which Eq. 7 writes the KL, so that
    $\lambda_{KL} = 1$ weighs the terms as an ELBO does: here $10 \times 132 \times 0.01 = 13.2$
    for the offset's frame-wise term.

    **Units.** A summed L1 is the negative log-likelihood of a Laplace distribution, and its
    scale is set by the units of the error, which the paper does not state. In metres and raw
    6D entries (`rec_units="raw"`) one-step errors are ~0.01, the likelihood is far too broad,
    and the cheapest ELBO is a *collapsed* posterior: carrying the pose through $z$ costs more
    KL than it saves. The lab therefore measures each feature's error in units of that feature's
    mean one-step change in the training windows (`rec_units="step"`, the default;
    `lab.losses.step_scale`). In those units the "stand still" predictor
    $\hat{\mathbf{x}}_{i+1} = \mathbf{x}_i$ scores 1 on every feature that moves (the joints the
    corpus's retargeting to SMPL never turns — the spine2 joint, the toes, the collar bones — and the
    6D entries that a hinge such as the knee never changes sit at a floor scale and add 0, so the
    pose average is below 1):
    """),
    code(r"""
    windows = sample_batch(feats, 256, 32, torch.Generator().manual_seed(0))
    scale = step_scale(windows)  # (135,) mean |x_{t+1} - x_t| per feature
    still = reconstruction_loss(windows[:, :-1], windows[:, 1:], reduction="mean", scale=scale)
    print(f"stand-still predictor, per element: frame-wise pose {still['pose']:.3f}, translation {still['trans']:.3f}")
    print(f"typical one-step change: pelvis {scale[:3].mean():.4f} (m or m/frame), 6D entries {scale[3:].median():.4f}")
    """),
    md(r"""
    **Pose prior (Eq. 4)**, $\mathcal{L}_{vp} = |\phi(\hat\Theta^p_{2:i})|^2$ with $\phi$ the
    encoder mean of a pose VAE. VPoser's weights are licence-gated, so the lab ships its own
    VAE with VPoser's architecture, trained on the corpus's poses (`lab.models.PosePrior`). With
    $\lambda_{vp} = 10^{-4}$ it is a small term; the training below leaves it out to save time.

    **KL (Eq. 5–7).** Per stream, the KL of the posterior to $\mathcal{N}(0, I)$ summed over the
    sequence, $s = \sum_m \phi_{q,m}$ with $\phi_{q,m} = \tfrac12\sum_d(\sigma^2 + \mu^2 - 1 - \log\sigma^2)$,
    is replaced by its **Charbonnier penalty**

    $$
    \Psi(s) = \sqrt{1 + s^2} - 1 \;\le\; s, \qquad \Psi'(s) = \frac{s}{\sqrt{1+s^2}},
    $$

    and $\mathcal{L}_{KL}$ is the mean over the two streams. For small $s$, $\Psi(s) \approx s^2/2$
    and its gradient vanishes as the KL goes to 0: the paper's argument that $\Psi$ avoids posterior
    collapse. But $\Psi'$ is noticeably below 1 only while the KL of a **whole sequence** is a few
    nats or less, i.e. once nearly every latent unit has already collapsed. The models of this lab
    carry a hundred to a thousand or more nats per sequence (printed below for the shipped model), where
    $\Psi'(s) = 1 - O(s^{-2})$ and $\Psi(s) \approx s - 1$: $\Psi$ and the plain KL give the same
    gradients and train the same way (notebook 04 shows it on its toy models). The lab keeps
    $\Psi$ because the paper has it; what sets the balance between reconstruction and KL is
    $\lambda_{KL}$. The three modes of `lab.kl.kl_loss`:
    """),
    code(r"""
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
    """),
    md(r"""
    **Why $\lambda_{KL} = 0.1$.** With the conditional posterior, the KL is the price of the
    information about the next frame that $z$ carries. At $\lambda_{KL} = 1$ that price is high and
    the posterior carries little (about 20 nats per sequence, `lab/pretrained/train_shipped.py`):
    the model is nearly deterministic and its rollouts settle into one pose. At 0.1 the shipped
    model's posterior carries the roughly 100 (translation) and 430 (pose) nats per sequence
    printed above — information about the next frame that a forecast from the past, at the prior's
    mean, does not have (section 5). `lab/pretrained/ABLATION.md` has the row.

    **Foot contact (the lab's term, not the paper's).** Nothing in Eq. 3–7 knows where the floor
    is or that a planted foot does not move: a model trained on them alone lets its feet glide over
    the floor. The lab offers $\lambda_{contact}\mathcal{L}_{contact}$
    (`TrainConfig.lambda_contact`, `lab.losses.foot_contact_loss`): wherever a foot of the *real*
    motion stays put (it moves less than 5 mm horizontally in that step), the predicted foot pays
    for every centimetre it slides from where the fed frame had it, summed per sequence like the
    other terms. The recipe shipped until 2026-12-17 used $\lambda_{contact} = 5$, and it was the
    only way that recipe kept the feet from sliding, but it also made the body shuffle at 0.18 m/s.
    The sliding had another cause: generation drew a fresh $z \sim \mathcal{N}(0, I)$ every frame,
    while the codes the posterior gives real motion change slowly from frame to frame (notebook 06,
    section 0). The shipped model now draws $z$ from a process fitted to those codes
    (`VRNNConfig.prior_process = "fitted"`, `lab.models.latent_process`) and trains with
    $\lambda_{contact} = 0$. `lab/pretrained/ABLATION.md` has both rows.

    **Where the pull points, and a forecast in the loss (the lab's, shipped since 2026-12-18).**
    The α-residual of section 2 pulls each frame towards the last one, so the network's $f$ has to
    carry the whole frame, and the model shipped until 2026-12-18 forecast the next frame no better
    than copying the last one (notebook 07 has the one-step tables). A per-feature linear forecast
    of the next change from the last two, fitted by least squares to the training windows
    (`lab.models.vrnn.fit_linear_forecast`), forecasts the test subjects' frames better than
    constant velocity on its own. The shipped model centres the pull on it,

    $$
    \mathbf{x}_{i+1} = \alpha\,\big(\mathbf{x}_i + a \odot (\mathbf{x}_i - \mathbf{x}_{i-1}) + b \odot (\mathbf{x}_{i-1} - \mathbf{x}_{i-2})\big) + (1 - \alpha)\, f_i, \qquad \alpha = 0.97,
    $$

    per feature ($a, b$ fitted; $\mathbf{x}$ in the features the model predicts), for every
    feature but the horizontal step $(dx, dy)$, which keeps the pull on the last frame
    (`residual = "linear_except_step"`; with the step extrapolated too the body runs away). Two
    terms ask for a forecast during training: `lambda_forecast = 1`, the reconstruction term of
    `predict` at the prior's mean (what the one-step table of section 5 scores), and
    `lambda_joint = 30`, the predicted joints' mean distance from the real ones in cm per frame
    (`lab.losses.joint_loss`), on both. And the fitted prior process keeps its slow part eight
    times longer than the posterior's codes do (`prior_timescale = 8`, notebook 06, section 0).
    Each of these was chosen from scratch runs over several training seeds (the README has
    them, failures included); `lab/pretrained/ABLATION.md` adds them one at a time.
    """),
    md(r"""
    ## 4 · Training a small model from scratch

    `lab.train.train` does what Sec. 3.3 describes: random windows of the canonical training
    clips, teacher forcing, Adam with a cosine learning-rate decay, gradient clipping, NaN
    detection, seeded so a run repeats exactly. We train **the shipped architecture with the
    shipped recipe** (`ship_tc`: $\lambda_{KL} = 0.1$, floor height, step units,
    `own_rollout = 0.5`: *scheduled sampling* — a growing fraction of the windows, up to half,
    keeps a few real frames and continues with the model's own generation, so the model also
    learns from its own errors, which are all a 10-minute rollout consists of — without the
    foot-contact term; after the last step `train` fits the generation prior process to the
    posterior's codes on real windows, `prior_process = "fitted"`), from scratch, on the five
    walking clips, for 800 steps of 16 windows of 32 frames: under a minute and a half on
    one CPU core, where the shipped model had 2 500 steps of 32 windows on 100 minutes of motion.
    (2 500 is deliberate: longer runs of this recipe floated above the floor or sank into it,
    `lab/pretrained/train_shipped.py`.)

    Besides the training loss (a new random batch each step, so it is noisy) we track every 25
    steps, on one **fixed** batch of real windows with fixed noise: the training objective
    (whose posterior sees the targets) and the **forecast** error, the reconstruction term of
    `predict` at the prior mean — what the generator would do.
    """),
    code(r"""
    small = pretrained.config
    tcfg = dataclasses.replace(ship_tc, steps=800, batch_size=16, seq_len=32, lambda_vp=0.0, seed=0)
    print(f"recipe: lambda_KL {tcfg.lambda_kl}, own_rollout {tcfg.own_rollout} (ramped over the first "
          f"{tcfg.own_rollout_ramp:.0%} of the steps), lambda_contact {tcfg.lambda_contact:g}, "
          f"lambda_forecast {tcfg.lambda_forecast:g}, lambda_joint {tcfg.lambda_joint:g}, "
          f"KL {tcfg.kl_mode}, L1 in {tcfg.rec_units} units, "
          f"floor_height {tcfg.floor_height}, lr {tcfg.lr:g} -> {tcfg.lr_final:g}")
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
    """),
    md(r"""
    `train` is a loop of public calls you can make yourself (`lab.train`): `fit_statistics` once
    (above: the normalisation and the L1 scale, each from a generator of its own), then for every
    step `draw_batch` (the windows, the own-rollout windows, the noise, all from one generator
    seeded with `tcfg.seed`) and `train_step`: `step_losses` (the forward pass and every term of
    the recipe), backward, gradient clipping, Adam's step. Here is step 0 by hand, on a copy of
    the model; after training we check that it is exactly the first step `train` took.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    hand = copy.deepcopy(model).train()
    hand_opt = torch.optim.Adam(hand.parameters(), lr=learning_rate(tcfg, 0))
    batch = draw_batch(hand, feats, tcfg, 0, torch.Generator().manual_seed(tcfg.seed))
    hand_parts, _ = train_step(hand, hand_opt, batch, tcfg, rec_scale=train_scale)
    print(f"step 0: {batch.x.shape[0]} windows of {batch.x.shape[1]} frames, {batch.n_own} of them continued by "
          f"the model's own rollout (the ramp starts at 0)")
    print("  " + ", ".join(f"{k} {hand_parts[k]:.4g}" for k in ("loss", "rec", "kl", "joint", "forecast", "grad_norm")))
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    curve[0] = fixed_loss(model)  # before the first step (train() fits the same statistics again)
    start = time.perf_counter()
    result = train(model, feats, tcfg, callback=track)
    seconds = time.perf_counter() - start
    print(f"{tcfg.steps} steps in {seconds:.0f} s; fixed-batch loss {curve[0]['loss']:.4g} -> {curve[tcfg.steps]['loss']:.4g}")
    """),
    code(r"""
    print("train()'s step 0 is the step by hand, every term bit for bit:",
          all(result.history[k][0] == v for k, v in hand_parts.items()))
    """),
    code(r"""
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
    """),
    code(r"""
    first, last = curve[0], curve[tcfg.steps]
    print("all training losses finite:", bool(np.isfinite(h["loss"]).all()))
    print("fixed-batch loss decreased:", last["loss"] < first["loss"])
    print("fixed-batch forecast error decreased:", last["forecast"] < first["forecast"])
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    for k, name in [("kl_raw_0", "translation"), ("kl_raw_1", "pose")]:
        print(f"raw KL, {name:11s} stream: first 20 steps {h[k][:20].mean():7.1f}, last 20 steps {h[k][-20:].mean():7.1f} nats/sequence")
    print(f"fixed batch: L_rec {first['rec']:.0f} -> {last['rec']:.0f} (posterior sees the target), "
          f"forecast {first['forecast']:.0f} -> {last['forecast']:.0f}")
    """),
    md(r"""
    Read the curves with care. The **training-batch** $\mathcal{L}_{rec}$ (grey, black) hardly
    falls, and that is expected: up to step 400 a growing share of each batch (then half) continues
    with the model's *own* generation, whose targets (the real next frames, placed at the generated
    body) are harder to meet, so the training loss measures a moving target. The **fixed batch** of
    real windows shows the trend, and it splits in two: the reconstruction of the training
    objective (red), decoded from a posterior that sees the target, keeps falling, while the
    **forecast** at the prior mean (blue) falls less and levels off after about 350 steps. The gap between
    them is what $z$ has learned to carry about the next frame: information a forecast from the
    past does not have. The raw KL shows the same from the latent side: after a transient at the
    start it rises to a few hundred (translation) and over a thousand (pose) nats per sequence
    and levels off after about 300 steps — the range where
    $\Psi'(\mathrm{KL}) \approx 1$ (section 3) — and $\lambda_{KL} \mathcal{L}_{KL}$ (green) stays a
    small part of the total. 800 steps on five clips are only a start; the shipped model had
    2 500 steps of 32 windows on the whole corpus. Next, what they buy.
    """),
    md(r"""
    ## 5 · One-step predictions, and first rollouts next to the shipped model

    The shipped C-model was trained by the lab's own command (`lab/pretrained/train_shipped.py`,
    `lab/pretrained/README.md`); its training settings travel with the checkpoint.
    """),
    code(r"""
    tc = info["train_config"]
    print(f"shipped: {type(pretrained).__name__}, {pretrained.config.rnn}, residual {pretrained.config.residual!r}, "
          f"alpha {pretrained.config.alpha}, "
          f"hidden {pretrained.config.trans_hidden}/{pretrained.config.pose_hidden}; trained {info['step']} steps of "
          f"{tc['batch_size']} x {tc['seq_len']} frames, KL {tc['kl_mode']}, lambda_KL {tc['lambda_kl']}, "
          f"own_rollout {tc['own_rollout']}, lambda_contact {tc.get('lambda_contact', 0.0):g}, "
          f"lambda_forecast {tc.get('lambda_forecast', 0.0):g}, lambda_joint {tc.get('lambda_joint', 0.0):g}")
    print(f"ours:    the same architecture and recipe; trained {result.step} steps of "
          f"{tcfg.batch_size} x {tcfg.seq_len} frames on {len(train_clips)} walking clips")
    """),
    md(r"""
    First the one-step view: teacher-forced predictions on windows of the CMU corpus's **test
    subjects** (never seen in training; `lab.evaluation.one_step_windows`), each frame predicted
    from the real frames before it by `predict` at the prior mean, against two trivial
    predictors: **copy the last frame** and **constant velocity** ($2\mathbf{x}_t - \mathbf{x}_{t-1}$).
    Two figures (`lab.evaluation.one_step_errors`): $e_{rec}$ of Sec. 4.3 (frame-wise L1 in
    metres and 6D, averaged over elements) and the mean joint-position error in cm. The last row is
    what `model(x).pred` would report: the posterior that sees the target.
    """),
    code(r"""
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
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    torch.manual_seed(0)
    untrained = TwoStreamVRNN(small)
    untrained.fit_normalization(list(sample_batch(feats, 512, tcfg.seq_len, torch.Generator().manual_seed(1))))
    for name, m in [("untrained", untrained), (f"ours, {result.step} steps", model)]:
        r = one_step_errors(m, test_windows)["model"]
        print(f"  {name:38s} e_rec {r['e_rec']:.4f}   joint error {100 * r['joint_m']:5.2f} cm")
    """),
    md(r"""
    Read this table plainly. From the past alone, at the prior's mean, the shipped model predicts
    the next frame **three times better than copying the last frame** (e_rec 0.0070 against
    0.0203, 0.68 cm against 2.71 cm) and a little better than **constant velocity** in $e_{rec}$
    (0.0070 against 0.0076); in joint position the two tie on these windows (0.68 cm each; the
    benchmark's one-step target, the model below both baselines on every test-subject window, is
    in `lab/pretrained/README.md`). Most of that is the residual's pull towards a fitted linear
    forecast (section 3): the untrained model of the next table, held there by α = 0.97, is
    already close to constant velocity. The posterior that has seen the target (last row) scores
    0.0064 and 0.65 cm. The gap between the two shipped rows is the information about the next
    frame that the model puts into $z$ (the roughly 100 and 430 nats per sequence of section 3);
    decoding the prior's mean throws that away, and the mean is not a typical value of $z$ either:
    in 40 dimensions a typical sample lies far from the mean. (The shipped model's prior is the
    process fitted to the posterior's codes, notebook 06 section 0; its mean is their mean, and
    `predict` at `eps = 0` decodes it at every step.) Reporting `model(x).pred` instead of
    `predict` would have made the model look better than it is.

    The second table (not checked: it depends on the run) shows what 800 steps on five walking
    clips do: our model forecasts worse than the untrained one, which its α-residual holds close
    to the fitted forecast; the short run pulls it away from that forecast more than it teaches
    it. One-step scores compare models trained on the same data (the paper's Table 2); they say
    little about the motion a model generates, which is what the rollouts below and notebook 06
    look at.

    Then the real use: both models continue the first frame of the DeepMimic walk clip for
    10 seconds (seed 0). Strips show every second; the given frame is grey, generated ones red.
    """),
    code(r"""
    walk_m = load_sample("walk").resample(30.0)
    seconds_out = 10
    ours = rollout(model, walk_m[:1], seconds_out * 30, seed=0)[0]
    theirs = rollout(pretrained, walk_m[:1], seconds_out * 30, seed=0)[0]
    fig, axes = plt.subplots(2, 1, figsize=(14, 7))
    for ax, m, name in [(axes[0], ours, f"ours ({result.step} steps, 5 walking clips)"), (axes[1], theirs, "shipped")]:
        plot_frames(m, frames=list(range(0, len(m), 30)), ax=ax, given_frames=1, title=name)
    plt.tight_layout()
    plt.show()
    """),
    code(r"""
    fig, ax = plt.subplots(figsize=(6, 5))
    plot_trajectory([walk_m, ours, theirs], labels=["walk (real)", "ours", "shipped"], ax=ax)
    ax.set_title("top view of the pelvis path")
    plt.show()
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    MotionPlayer([walk_m, ours, theirs], labels=["walk (real)", "ours", "shipped"],
                 colors=["#1f77b4", "#d62728", "#d62728"], given_frames=[None, 1, 1], width=720, height=340)
    """),
    md(r"""
    A number for "does it keep moving": the pose standard deviation (`lab.rollout_stats.pose_std`,
    the spread of the body joints' 6D entries over time) of the last 5 seconds, relative to that
    of the corpus's training clips. A rollout that has settled into a still pose scores 0.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    ref = reference_stats(corpus)
    for name, m in [("ours", ours), ("shipped", theirs)]:
        print(f"{name:8s} last-5-s pose std = {pose_std(m[-150:]) / ref.pose_std:.2f} x the data's; "
              f"pelvis height {float(m.trans[:, 2].min()):.2f}..{float(m.trans[:, 2].max()):.2f} m")
    """),
    md(r"""
    Things to look for, in the strips and the player: does each model keep moving or settle into
    a still pose; do the feet stay on the ground (nothing but the data and the floor-height input
    holds the pelvis at a plausible height); does the pose stay human? Here, ours (800 steps on
    five clips) stands upright and walks a loop about 3 m across, its arms often held stiffly out
    from the body. The shipped model keeps walking, a little faster than the seed (which walks at
    0.93 m/s; the shipped model covers about 12 m of path in the 10 s), feet on the floor, leaning
    forward a little in the last seconds; its path goes 7 m out and curves back. The two move
    about equally (last-5-s pose spread 0.22-0.24 × the data's). Notebook 06 asks the same over
    ten minutes, with numbers.
    """),
    code(r"""
    print("both rollouts finite:", all(bool(torch.isfinite(m.rot).all() and torch.isfinite(m.trans).all())
                                        for m in (ours, theirs)))
    print("both start at the given frame:", all(bool(torch.allclose(m.rot[0], walk_m.rot[0])) for m in (ours, theirs)))
    """),
    md(r"""
    **From the command line.** `python -m lab train` trains on the lab's 12 DeepMimic sample clips
    (`lab.data.load_split("train")`; the shipped model itself was trained on the CMU corpus by
    `lab/pretrained/train_shipped.py`). `--config shipped` gives it the architecture and recipe of
    section 4 (without it, the command builds the lab default `VRNNConfig()`, the 0.82 M-parameter
    row of the table in section 2). A short run, a few minutes on one core, and a rollout from it:

    ```
    python -m lab train --config shipped --steps 300 --out /tmp/my_c.pt
    python -m lab generate --checkpoint /tmp/my_c.pt --seed-clip walk --minutes 1 --out /tmp/walk.npz --gif /tmp/walk.gif
    ```

    The first prints the model and its size, then a summary of the last steps' losses; the second
    writes `/tmp/walk.npz` (AMASS layout, loads with `lab.io.load_amass`) and a GIF of the first
    10 s. `python -m lab generate --help` lists BVH export, several samples and longer prefixes.

    ## Exercises

    Each exercise ends with what to put in `answer`; in the student edition a cell after it
    checks your answer (`lab.exercises.check`).
    """),
    exercise("05.1", r"""
    **Exercise 1.** **The α-residual's lag.** With α = 0.9 and a network output $f$ that jumps to a new constant
    value, after how many steps has the output covered 90 % of the way (section 2's curves)? What
    does that mean at the first generated frame of an untrained model, and for a motion that must
    change quickly?
    *Answer:* `answer =` the smallest number of steps $k$ (an integer).
    """),
    solution_md(r"""
    **Solution 1.** After $k$ steps the output has covered $1 - \alpha^k$ of the way, so $k \ge \ln 0.1 / \ln 0.9$:
    22 steps, about 0.7 s at 30 fps (the time constant $1/(1-\alpha) = 10$ steps covers only
    65 %). At the first frame an untrained network's arbitrary $f$ moves the output only a tenth
    of the way (section 2's table: about half the copy error instead of several times it with
    α = 0); the price is that the output follows a change of $f$ only over several frames.
    """),
    solution_code(r"""
    import lab.exercises

    k90 = int(np.ceil(np.log(0.1) / np.log(0.9)))
    print(f"{k90} steps: 1 - 0.9^{k90} = {1 - 0.9**k90:.3f}, 1 - 0.9^{k90 - 1} = {1 - 0.9**(k90 - 1):.3f}")
    lab.exercises.check("05.1", k90)
    """),
    exercise("05.2", r"""
    **Exercise 2.** **Where Ψ differs from the standard KL.** $\Psi'(s) = s/\sqrt{1+s^2}$ is the factor by which the
    Charbonnier penalty weakens the gradient on a sequence's KL $s$. At what KL does $\Psi$ push
    with 90 % of the standard KL's gradient? Compare with the KL per sequence that the shipped
    model and our small model carry (sections 3 and 4): can $\Psi$ keep their latent units from
    collapsing?
    *Answer:* `answer =` that KL $s$ in nats (a number).
    """),
    solution_md(r"""
    **Solution 2.** $s/\sqrt{1+s^2} = 0.9$ gives $s = 0.9/\sqrt{0.19} \approx 2.06$ nats. Below a couple of nats per
    *sequence*, i.e. once nearly every latent unit has already collapsed, $\Psi$ eases the
    pressure; at the hundreds of nats per sequence both models carry (printed in sections 3 and
    4), $\Psi'(s) = 1 - O(s^{-2})$ is 1 to within $10^{-5}$, and $\Psi$ trains practically like the
    standard KL: it neither prevents nor causes collapse there, and $\lambda_{KL}$ decides how much
    the posterior carries (notebook 04 shows the same on its toy models). To see it, train the
    small model again with `dataclasses.replace(tcfg, kl_mode="standard")` and plot its raw KL
    curves over ours (under a minute and a half): they lie nearly on top of each other.
    """),
    solution_code(r"""
    s90 = 0.9 / np.sqrt(1 - 0.9**2)
    print(f"Psi'(s) = 0.9 at s = {s90:.3f} nats")
    for i, name in enumerate(("translation", "pose")):
        kl = float(np.mean(h_ship[f"kl_raw_{i}"][-100:]))  # as in section 3
        print(f"shipped model, {name:11s} stream: KL {kl:.0f} nats/sequence, 1 - Psi'(KL) = {1 - kl / np.sqrt(1 + kl * kl):.1e}")
    lab.exercises.check("05.2", s90)
    """),
    exercise("05.3", r"""
    **Exercise 3.** **The paper's posterior.** Build an untrained model with the paper's posterior,
    `m = TwoStreamVRNN(dataclasses.replace(small, posterior_sees_next=False, prior_process="white"))` (the
    fitted prior process belongs to the posterior that sees the next frame), fit its normalisation
    to `feats`, and compare `m(walk, eps=z).pred` with `m.predict(walk, eps=z)` (`walk`: section 2's clip) at zero
    noise `z = torch.zeros(1, walk.shape[1] - 1, m.noise_dim)`. Is `model(x).pred` still a
    prediction that has seen the target? (To see what the wiring does to a trained model, train it
    with `train(m, feats, tcfg)` and repeat section 5's tables and rollout: a few minutes.)
    *Answer:* `answer =` the largest absolute difference between the two (a number).
    """),
    solution_md(r"""
    **Solution 3.** The difference is 0: with the paper's posterior, which sees only the past, `model(x).pred`
    *is* the one-step prediction (`SequenceModel.predict` is `self(x, eps).pred`), so there is
    nothing to cheat with. Only a posterior that sees the target makes the two differ, as for the
    shipped wiring (printed below for comparison; untrained, its decoder hardly uses $z$ yet, so
    the difference is small: for the trained shipped model it is the gap between the last two rows
    of section 5's table).
    """),
    solution_code(r"""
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
    """),
    checklist(["I can draw one step of the two-stream VRNN and say where the shipped model's two options change it",
               "I can compute the reconstruction, KL and Charbonnier terms by hand on a small example",
               "I can say why Ψ trains like the standard KL at hundreds of nats per sequence, and what sets the "
               "balance instead (λ_KL)",
               "I read a one-step table against copying and constant velocity, from `predict`, not `model(x).pred`",
               "I can train the small model and tell the training-batch loss from the fixed-batch forecast"]),
]


# ======================================================================== 06_rollouts
NB06 = [
    md(r"""
    # 06 · Perpetual rollouts

    Generation is what the model was built for: given one frame (or a few), produce motion for
    as long as you like, one frame at a time, each new frame computed from the model's **own**
    previous output. Where the latent $z$ of each step comes from depends on the wiring
    (notebook 05, section 2):

    - **the paper's model** (Sec. 3.3): the encoder reads the model's own last output and $z$ is
      drawn from that posterior, $z_{i+1} \sim q_\alpha(z \mid \hat{\mathbf{X}}_{1:i}) = \mathcal{N}(\mu_i, \sigma_i^2)$;
    - **the shipped model** (`posterior_sees_next`): its posterior also needs the frame it
      predicts, which does not exist yet, so $z$ is drawn from a **prior**. Training pulled each
      frame's posterior towards $\mathcal{N}(0, I)$; generation draws from a Gaussian process
      fitted after training to the codes the posterior gives real motion, which keeps their
      mean, variance and frame-to-frame correlation (section 0, `VRNNConfig.prior_process`). The
      decoder, which also sees the current frame, turns $z$ into the next frame:

    $$
    \hat{\mathbf{x}}_{i+1} = \alpha\,\hat{\mathbf{x}}_i + (1-\alpha)\, f\big(z_{2:i+1}, \hat{\mathbf{X}}_{1:i}\big)
    $$

    (the paper's α-residual; the shipped model pulls towards a linear forecast from the last
    three frames instead of $\hat{\mathbf{x}}_i$, notebook 05, section 3).

    Whether that prior stands in well for the posteriors the decoder saw in training, over
    thousands of steps of its own output, is what this notebook measures.

    0. where $z$ comes from: the codes of real motion, white $\mathcal{N}(0, I)$ draws, and the
       fitted process, and what each does to a rollout;
    1. pick a seed clip, frame, number of samples, length and random seed, and play the samples
       next to the real clip (`lab.rollout_app`); how fast do samples from one frame part ways?
    2. a **10-minute** rollout from the walk clip: the plausibility verdict, snapshots once a
       minute, the nearest activity of the corpus per minute, and the whole rollout in the player;
    3. the same from held-out clips: the DeepMimic test clips and clips of the CMU corpus's test
       subjects;
    4. what the verdicts say, including what still fails.

    The same from a terminal: `python -m lab generate --seed-clip walk --minutes 10 --out walk10.npz`;
    the full evaluation over every test seed is `make benchmark` (`benchmarks/perpetual_rollout.py`).
    """),
    header(["generate rollouts of any length from any seed frame, with the widget panel and with `lab.generate.rollout`",
            "measure how fast samples from one frame diverge, against the distance of two unrelated real poses",
            "read the plausibility verdict of a 10-minute rollout measure by measure, with snapshots and the "
            "per-minute activity timeline",
            "say what holds of the paper's claim of unbounded, varied, natural motion for the shipped model, and "
            "what fails"],
           "05 (the model and where z comes from); 07 explains the metrics in more depth, 10 the corpus.", 45, T06),
    code(r"""
    import tempfile
    import time
    from pathlib import Path

    import matplotlib
    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from IPython.display import Image, display

    from lab.data import TEST, corpus_manifest, load_corpus, load_sample
    from lab.evaluation import (benchmark_reference, deepmimic_category, distinct_categories, divergence_curve,
                                divergence_time, evaluate_rollout, median_speed, plot_timeline)
    from lab.generate import rollout
    from lab.models import load_checkpoint, load_pretrained
    from lab.plausibility import assess, longest_airborne, lowest_joint_height
    from lab.rollout_app import RolloutApp, RolloutRequest, make_rollouts, rollout_each
    from lab.rollout_stats import angular_speed, pelvis_height, per_window_stats, plot_summary, reference_stats
    from lab.utils import seed_everything
    from lab.viz import MotionPlayer, plot_frames, plot_trajectory

    torch.set_num_threads(1)
    seed_everything(0)
    model = load_pretrained()
    FPS = 30.0
    c = model.config
    print("model:", type(model).__name__, c.rnn, "| residual", c.residual, "alpha", c.alpha, "| trans_input", c.trans_input,
          "| decoder_sees_frame", c.decoder_sees_frame, "| posterior_sees_next", c.posterior_sees_next,
          "| fps", model.checkpoint_info["train_config"]["fps"])
    print("z at generation:", {"fitted": f"the prior process fitted to the posterior's codes (prior_timescale {c.prior_timescale:g})",
                               "white": "the prior N(0, I), afresh every frame"}[c.prior_process]
          if c.posterior_sees_next else "the posterior on the model's own output")
    """),
    md(r"""
    ## 0 · Where z comes from

    Training gives each frame's posterior $q(z_{i+1} \mid \mathbf{X}_{1:i}, \mathbf{x}_{i+1})$ a KL
    to $\mathcal{N}(0, I)$, frame by frame. Read literally, generation would then draw a fresh
    $z \sim \mathcal{N}(0, I)$ every frame ("white" draws). But the codes the posterior gives real
    motion are not independent from one frame to the next: below, the posterior means of the
    shipped model on windows of the validation subjects (never trained on), their autocorrelation
    over the lag, averaged over the 40 latent dimensions with each dimension's variance as its
    weight. The generation prior the model ships with
    (`prior_process = "fitted"`, `lab.models.latent_process`) is a Gaussian process fitted to those
    codes after training: per dimension a slow AR(1) part plus white noise, with the codes' mean,
    variance and lag-1 autocorrelation, drawn with one $\mathcal{N}(0, 1)$ per dimension and frame
    like the white draws. The shipped model stretches the slow part: `prior_timescale = 8` keeps
    it eight times longer than the codes' own (each dimension's $\phi \to \phi^{1/8}$ at the same
    variances), because with the codes' own timescale the body walked slower than the corpus's
    walkers and stayed in one activity (README, known limitations).
    """),
    code(r"""
    from lab.evaluation import one_step_windows
    from lab.models.latent_process import autocorrelation, simulate_latent_process

    val_windows = one_step_windows(model, load_corpus("val", fps=FPS), length=96, max_windows=256)
    mu, var = model.posterior_codes(val_windows)  # (windows, 95, 40) means and variances
    params = dict(zip(("mean", "phi", "gain", "theta"), model.prior_process_params()))
    fitted_z = simulate_latent_process(params, len(mu), 400, torch.Generator().manual_seed(0))[:, -95:]
    white_z = torch.randn(mu.shape, generator=torch.Generator().manual_seed(0))
    lags = np.arange(31)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for z, name in [(mu, "posterior means of real motion"), (mu + var.sqrt() * white_z, "posterior samples of real motion"),
                    (fitted_z, "fitted process (generation)"), (white_z, "white N(0, I)")]:
        w = z.var(dim=(0, 1))  # each dimension weighted by its variance: the dimensions that carry the most
        ax.plot(lags / FPS, (autocorrelation(z, 30) * w).sum(1) / w.sum(), label=name)
    ax.set_xlabel("lag (s)"); ax.set_ylabel("autocorrelation (variance-weighted)"); ax.legend(); ax.grid(alpha=0.3)
    plt.show()
    print("lag-1 autocorrelation of the posterior means, median over dims:",
          f"{float(autocorrelation(mu, 1)[1].median()):.2f}; fitted phi {float(params['phi'].min()):.2f}-{float(params['phi'].max()):.2f}")
    """),
    md(r"""
    What the two priors do to a rollout: three minutes from the first frame of the walk clip, the
    same seed, the same weights (`model.with_white_prior()` is the shipped model drawing white
    $z$), measured by the plausibility verdict of section 2.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT: three minutes amplify float rounding, so the last digit of these figures
    # moves with the CPU's float kernels (the cell below checks the verdicts, which do not)
    walk_seed = load_sample("walk").resample(FPS)[:1]
    ref_c = benchmark_reference(FPS)
    prior_runs = {}
    for name, m in [("white N(0, I)", model.with_white_prior()), ("fitted (shipped)", model)]:
        r = rollout(m, walk_seed, int(180 * FPS), seed=0)[0]
        v = assess(r, ref_c.plausibility)
        prior_runs[name] = (median_speed(r), v)
        print(f"{name:17s} median speed {median_speed(r):.2f} m/s | skating {v.measures['skating'].value:.1f} "
              f"(at most {v.measures['skating'].threshold.value:g}) | jitter {v.measures['jitter'].value:.2f} "
              f"(at most {v.measures['jitter'].threshold.value:g}) | plausible: {v.ok}, failing: {v.failed() or '-'}")
    """),
    code(r"""
    (white_speed, white), (fitted_speed, fitted) = prior_runs.values()
    print(f"white: plausible {white.ok}, failing {white.failed()}; fitted: plausible {fitted.ok}; "
          f"white slower than fitted: {white_speed < fitted_speed}")
    """),
    md(r"""
    The posterior's means of real motion stay correlated for a second and more; its samples (the
    means plus the posterior's own noise) keep part of that, and the fitted process follows the
    samples, while white draws forget everything from one frame to the next. Handed white draws,
    the shipped decoder gets another walk's code each frame: above, the body moves slower (about
    0.23 m/s), its feet slide further than the threshold allows (`skating` about 7.5, at most 4.8)
    and it jitters (about 3.1, at most 2.9); from the fitted process the same weights walk at about
    0.49 m/s and pass every measure.
    The recipe shipped until 2026-12-17 drew white $z$ and held the feet down with a foot-contact
    term instead, which made the body shuffle at 0.18 m/s (notebook 05, section 3;
    `lab/pretrained/ABLATION.md` has both rows).
    """),
    md(r"""
    ## 1 · Rollouts you choose

    Choose with the controls and press **Generate**. The first figure is the real clip from the
    seed frame on (blue; the real clips last only a few seconds), then the samples: grey for the
    given frames, red for generated ones (the colours of the paper's user study). The same
    random seed gives the same motion; another seed, another continuation. Below, the default
    choice runs once without a click (the button calls this same `app.generate()`).
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    # (the app prints into its own output area; outside a browser nbval sees that as plain output)
    app = RolloutApp(model, RolloutRequest(clip="walk", seed_frame=0, prefix_frames=1, samples=3, seconds=8.0, seed=0))
    motions = app.generate()
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    display(app.widget)
    """),
    code(r"""
    walk = load_sample("walk").resample(FPS)
    print("samples:", len(motions), "| frames each:", sorted({len(m) for m in motions}))
    print("each starts at the seed frame:", all(bool(torch.allclose(m.rot[0], walk.rot[0])) for m in motions))
    print("samples differ from each other:", not torch.allclose(motions[0].rot[-1], motions[1].rot[-1]))
    print("finite:", all(bool(torch.isfinite(m.rot).all() and torch.isfinite(m.trans).all()) for m in motions))
    """),
    code(r"""
    fig, ax = plt.subplots(figsize=(6, 5))
    plot_trajectory([app.truth, *motions], labels=[app.truth.name] + [m.name for m in motions],
                    colors=["#1f77b4", "C1", "C2", "C4", "C5", "C6", "C7"][: len(motions) + 1], ax=ax, arrows=4)
    ax.set_title("top view of the pelvis paths")
    plt.show()
    """),
    md(r"""
    **Diversity.** Samples from one frame share everything but their noise. How far apart are
    their *poses* over time? `lab.evaluation.divergence_curve` takes the heading-free poses (21
    joints relative to the pelvis, turned to face one way) and gives the mean over pairs of
    samples of the RMS joint distance at each frame. For scale: two random poses of the training
    corpus from different clips are a median 0.19 m apart (the dotted line); the benchmark counts the
    samples as *diverged* once the curve passes half of that (`divergence_time`, target: within
    5 s). A model that ignored its noise would stay at 0.
    """),
    code(r"""
    ref = benchmark_reference()  # the CMU training corpus: plausibility reference, category classifier, distances
    samples = rollout(model, walk[:1], int(30 * FPS), n_samples=4, seed=1)
    d = divergence_curve(samples)
    t_div = divergence_time(samples, ref.divergence_threshold)
    t = np.arange(len(d)) / FPS
    fig, axes = plt.subplots(1, 2, figsize=(13, 4))
    axes[0].plot(t, 100 * d, color="C3", label="mean pairwise pose distance of 4 samples")
    axes[0].axhline(100 * ref.pose_median, color="k", ls=":", label="two random corpus poses (median)")
    axes[0].axhline(100 * ref.divergence_threshold, color="k", ls="--", label="diverged (half of that)")
    axes[0].set(xlabel="seconds after the seed frame", ylabel="cm", title="4 samples from the first frame of walk")
    axes[0].legend(fontsize=8)
    plot_trajectory(samples, labels=[f"sample {i}" for i in range(len(samples))], ax=axes[1])
    axes[1].set_title("their pelvis paths, 30 s")
    plt.tight_layout()
    plt.show()
    print(f"diverged after {t_div:.2f} s; pose distance at 1 / 5 / 30 s: "
          + " / ".join(f"{100 * d[int(s * FPS)]:.1f}" for s in (1, 5, 29.9)) + " cm")
    """),
    md(r"""
    The four samples part after about five and a half seconds (5.47 s: just over the benchmark's
    5-s target from this seed; `make benchmark` takes the median over its 169 seeds,
    `lab/pretrained/README.md`). Their poses are 7 cm apart within the first second and hover
    under the "diverged" line for a few seconds, then rise to 10–18 cm (10.5 cm at 30 s), around
    the distance of two unrelated poses of the corpus (19 cm), dipping below the line now and
    then (to 4 cm at 24 s): the noise changes the motion, but the samples keep doing similar things. The paths say
    what: four walks that wander, loop and turn back, ending between 1 and 11 m from the start
    after 30 s, none the straight 0.93 m/s walk of the seed.
    Whether each sample is a plausible motion is the next section's question.
    """),
    md(r"""
    ## 2 · Ten minutes

    The real test of "perpetual": 10 minutes (18 000 frames at 30 fps) from the first frame of
    the walk clip. Generation runs one frame at a time without autograd, so this takes about a
    second, not minutes: for this model `rollout` runs the same step compiled to machine code
    (`lab.models.vrnn_compiled`, with numba). The model's own `step` in torch spends most of a
    step dispatching ~60 tiny tensor ops; the same step in numpy (`lab.models.vrnn_numpy`, what
    `rollout` runs where numba is missing) is ~70 small calls around five matmuls, ~3x faster;
    compiled, a step costs its arithmetic, ~5x faster again. All three agree to float rounding
    on the first frames; over minutes rounding sends any two apart, as it does in any chaotic
    system, while the motion stays of one kind (`tests/test_generate.py`).

    `rollout` also applies **gravity** (`lab.gravity`, the lab's constraint, not the paper's): a
    body whose every joint stays more than 10 cm above the floor for 0.6 s falls from rest at
    $g$ until it lands, and the floor holds every joint above 7 cm below it. Neither ever acts on
    the real clips the measures below are calibrated on (their longest airborne stretch is
    0.47 s, their deepest joint 6.7 cm below the floor). Without it the shipped model now and
    then stays off the floor for seconds (section 3 shows where); `rollout(..., gravity=None)` shows the
    model's raw output, and `lab/pretrained/README.md` records the benchmark both ways.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    minutes = 10
    start = time.perf_counter()
    long = rollout(model, walk[:1], int(minutes * 60 * FPS), seed=0, progress=True)[0]
    took = time.perf_counter() - start
    print(f"{len(long) - 1} frames ({minutes} min) in {took:.1f} s = {(len(long) - 1) / took:.0f} frames/s at batch 1")
    """),
    md(r"""
    **Does it look like a person?** Finite numbers and a pelvis inside a height band are not
    enough: a body can float in mid-air, head down, crumpled, and pass them. The verdict below
    (`lab.plausibility.assess`) looks at what a viewer sees: ground contact (the lowest joint
    within 10 cm of the floor), the longest airborne stretch, floor penetration, the head above
    the pelvis, foot skating, jitter, the distance from each pose to the nearest real pose of
    the CMU training corpus, freezing, the pelvis-speed distribution, the stature distribution
    (how high the pelvis stands above the lowest joint: a body that crouches or lunges for
    minutes keeps its feet on the floor and every pose near some real pose, and only this sees
    it), the pose spread per minute and loops. Every threshold was calibrated on real held-out CMU clips, so real motion
    passes (`lab/plausibility_calibration.json` has the figures), and each one fails on
    constructed bad motion (`tests/test_plausibility.py`).
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT: ten minutes amplify float rounding, so the last digit of a figure moves
    # with the CPU's float kernels (the verdict below does not)
    v_walk = assess(long)
    print(v_walk.table())
    """),
    code(r"""
    print("plausible:", v_walk.ok, "| fails:", ", ".join(v_walk.failed()) or "none")
    """),
    md(r"""
    Snapshots, one per minute: the body after 0, 1, 2, ... 10 minutes of its own output, and
    below, 1.6 s in the middle of the rollout (every 4th frame), to see the gait.
    """),
    code(r"""
    fig, axes = plt.subplots(2, 1, figsize=(15, 6.5))
    plot_frames(long, frames=[int(m * 60 * FPS) for m in range(11)], ax=axes[0], given_frames=1,
                title="minutes 0, 1, ..., 10 of the rollout")
    mid = int(5 * 60 * FPS)
    plot_frames(long, frames=list(range(mid, mid + 48, 4)), ax=axes[1], given_frames=1,
                title="1.6 s at minute 5, every 4th frame")
    plt.tight_layout()
    plt.show()
    """),
    md(r"""
    Over time: the pose spread per minute (against the training data's), the pelvis height, the
    walking speed and the path seen from above (`lab.rollout_stats.plot_summary`).
    """),
    code(r"""
    stats_ref = reference_stats(load_corpus("train", fps=FPS), fps=FPS)
    per_min = per_window_stats(long, window_s=60.0)
    plot_summary(long, stats_ref)
    plt.tight_layout()
    plt.show()
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    # (ten minutes of a chaotic rollout: another CPU's float rounding changes the late minutes' figures a
    # little; the asserts hold the properties the text relies on)
    spread_per_min = per_min["pose_std"] / stats_ref.pose_std
    print("per-minute pose std / data's:", np.round(spread_per_min, 2).tolist())
    print("per-minute mean speed (m/s):", np.round(per_min["speed_mean"], 2).tolist())
    assert (spread_per_min > 0.25).all() and (spread_per_min < 1).all()  # keeps moving, less than the data
    lo, hi = ref.walking.speed_range
    assert lo < np.median(per_min["speed_mean"]) < hi  # a walk: inside the corpus's walking speeds
    """),
    md(r"""
    **What is it doing, minute by minute?** `lab.evaluation.minute_categories` names each minute
    by the activity category of the corpus (walk, run, dance, jump, sport, acrobatics, everyday)
    whose short windows of motion lie nearest: one query per second, a weighted vote per minute
    (the classifier and its calibration are described in `lab.evaluation`; on real test clips it
    names 79 % of the minutes right). `evaluate_rollout` computes it with the verdict and the
    walking figures.
    """),
    code(r"""
    r_walk = evaluate_rollout(long, "walk", ref)
    r_walk.name = "walk"
    print("per-minute categories:", r_walk.timeline)
    print(f"median walking speed {r_walk.median_speed:.2f} m/s (corpus walking: {ref.walking.speed_range[0]:.2f}-"
          f"{ref.walking.speed_range[1]:.2f}); turning {r_walk.turning:.0f} deg/min "
          f"(corpus: {ref.walking.turning_range[0]:.0f}-{ref.walking.turning_range[1]:.0f})")
    """),
    md(r"""
    **The whole rollout in the player.** The player computes the joint positions once and sends
    one frame at a time to the browser, so ten minutes play as smoothly as ten seconds (drag the
    slider to any minute; the ground trail is the whole path). It needs a running kernel; the
    committed notebook holds only the first frame.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    MotionPlayer([long], labels=["walk seed, 10 min"], given_frames=[1], width=720, height=380)
    """),
    md(r"""
    ## 3 · From held-out clips

    The same from the first frame of clips never seen in training: the three DeepMimic **test**
    clips and six clips of the CMU corpus's **test subjects**, one per activity category. One
    10-minute rollout each, all run as one batch (`lab.rollout_app.rollout_each`).

    The DeepMimic clips (and the walk seed above) come from another retarget than the corpus:
    their collars are identity, where the corpus's retarget holds them at one fixed rotation
    (likewise its toes and spine2), tens of standard deviations away. The network never saw
    those joints move, so `rollout` gives them the corpus's rotation before the model sees the
    seed, turning the shoulders back so the arms keep pointing where they did
    (`SequenceModel.conform_seed`; without it this model launched the body about 6 m in its
    first second from every DeepMimic seed). The frames it returns start with the seed as given,
    so the collars turn once, between the seed frame and the first generated one.
    """),
    code(r"""
    CMU_TEST = ["16_15", "16_35", "103_03", "90_05", "16_01", "139_01"]  # walk, run, dance, sport, jump, everyday
    category = {c_["clip"]: c_["category"] for c_ in corpus_manifest()["clips"]}
    cmu = {m.name: m for m in load_corpus("test", fps=FPS) if m.name in CMU_TEST}
    seeds = [(n, category[n], cmu[n]) for n in CMU_TEST] + [(n, deepmimic_category(n), load_sample(n).resample(FPS))
                                                           for n in TEST]
    for n, cat, m in seeds:
        print(f"{n:9s} {cat:10s} {m.duration:5.1f} s")
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    start = time.perf_counter()
    held = rollout_each(model, [m[:1] for _, _, m in seeds], int(10 * 60 * FPS))
    print(f"{len(held)} x 10 min in {time.perf_counter() - start:.1f} s")
    """),
    code(r"""
    results = [r_walk]
    for (name, cat, _), m in zip(seeds, held):
        r = evaluate_rollout(m, cat, ref)
        r.name = name
        results.append(r)
    for r in results:
        fails = [k for k, (_, applies, ok) in r.measures.items() if applies and not ok]
        print(f"{r.name:9s} {r.category:10s} plausible {str(r.plausible):5s} fails: {', '.join(fails) or 'none'}")
        print(f"{'':20s} median speed {r.median_speed:.2f} m/s | categories per minute "
              f"({distinct_categories(r.timeline)} distinct): {' '.join(c_[:4] for c_ in r.timeline)}")
    k = [distinct_categories(r.timeline) for r in results]
    print(f"rollouts with >= 2 categories: {sum(v >= 2 for v in k)} of {len(k)}")
    """),
    md(r"""
    The walk rollout of section 2 and the first held-out rollout (16_15) draw the **same noise**
    (`rollout_each` gives seed motion $k$ the noise of `rollout`'s sample $k$) from two different
    first frames. Their timelines above agree from minute 2 on. The check: the body joints' rotations of
    the two rollouts, second by second (the root differs: each rollout lives in its own seed's
    world frame). When they meet depends on float rounding (the two rollouts run at different
    batch sizes), so another CPU gives another second; that they meet, and stay together, does not.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    d_same = (long.rot[:, 1:] - held[0].rot[:, 1:]).abs().amax(dim=(1, 2, 3))  # largest 6D difference per frame
    apart = np.nonzero(d_same.numpy() > 1e-3)[0]
    meet = int(np.ceil((apart[-1] + 1) / FPS)) if len(apart) else 0
    print(f"walk vs {seeds[0][0]} (same noise): the same motion (body joints within 1e-3) from second "
          f"{meet} of {len(long) / FPS:.0f} on")
    """),
    code(r"""
    backend = matplotlib.get_backend()
    path = plot_timeline(results, Path(tempfile.mkdtemp()) / "timeline.png", categories=ref.classifier.categories,
                         title="nearest corpus category per minute, 10-minute rollouts (row: the seed clip)")
    matplotlib.use(backend)  # plot_timeline writes a file through matplotlib's Agg backend; back to inline figures
    display(Image(filename=str(path)))
    """),
    code(r"""
    fig, axes = plt.subplots(1, 2, figsize=(13, 3.8))
    for (name, _, _), m in zip(seeds, held):
        s = per_window_stats(m, 60.0)
        axes[0].plot(s["t_start"] / 60 + 0.5, s["pose_std"] / stats_ref.pose_std, "o-", ms=3, label=name)
        axes[1].plot(np.arange(len(m)) / FPS / 60, pelvis_height(m), lw=0.5, label=name)
    axes[0].axhline(0.25, color="k", ls="--")
    axes[0].set(xlabel="minute", ylabel="pose std / data's", title="pose variation per minute")
    axes[1].set(xlabel="minute", ylabel="m", title="pelvis height")
    axes[1].legend(*axes[0].get_legend_handles_labels(), fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                   title="seed", title_fontsize=8)  # one key for both panels, outside the data
    plt.tight_layout()
    plt.show()
    """),
    code(r"""
    fig, axes = plt.subplots(len(held), 1, figsize=(14, 3.0 * len(held)))
    for ax, (name, cat, _), m in zip(axes, seeds, held):
        plot_frames(m, frames=[int(k * 60 * FPS) for k in (0, 2, 4, 6, 8, 10)], ax=ax, given_frames=1, spacing=1.2,
                    title=f"{name} ({cat}): minutes 0, 2, 4, 6, 8, 10")
    plt.tight_layout()
    plt.show()
    """),
    md(r"""
    **What gravity did.** The same nine rollouts without it (`gravity=None`: the model's raw
    output, the same noise), and where `lab.gravity` first acted in each: the verdicts side by
    side, then the frames around the first fall of the rollout that stayed longest in the air.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    raw = rollout_each(model, [m[:1] for _, _, m in seeds], int(10 * 60 * FPS), gravity=None)
    first_act = []
    for (name, _, _), m_raw, m in zip(seeds, raw, held):
        acted = np.nonzero((m_raw.trans[:, 2] - m.trans[:, 2]).abs().numpy() > 1e-3)[0]
        first_act.append(int(acted[0]) if len(acted) else None)
        v_raw, v = assess(m_raw), assess(m)
        print(f"{name:9s} raw: {', '.join(v_raw.failed()) or 'plausible':14s} airborne {longest_airborne(m_raw):.2f} s | "
              f"with gravity: {', '.join(v.failed()) or 'plausible':14s} airborne {longest_airborne(m):.2f} s | "
              + (f"first acts at {first_act[-1] / FPS:.1f} s" if first_act[-1] is not None else "never acts"))
    """),
    code(r"""
    k_air = max(range(len(raw)), key=lambda j: longest_airborne(raw[j]))  # (names of its own: t, k are taken)
    i_air = first_act[k_air] or 0
    frames = list(range(max(0, i_air - 24), i_air + 42, 6))
    fig, axes = plt.subplots(3, 1, figsize=(14, 8.5))
    for ax, m, label in ((axes[0], raw[k_air], "raw"), (axes[1], held[k_air], "with gravity")):
        plot_frames(m, frames=frames, ax=ax, given_frames=1, spacing=1.2,
                    title=f"{seeds[k_air][0]}, {label}: {frames[0] / FPS:.1f}-{frames[-1] / FPS:.1f} s, every 0.2 s")
    t_air = np.arange(max(0, i_air - 60), i_air + 90)
    for m, label in ((raw[k_air], "raw"), (held[k_air], "with gravity")):
        axes[2].plot(t_air / FPS, lowest_joint_height(m)[t_air], label=f"lowest joint, {label}")
    axes[2].axhline(0.10, color="k", ls="--", lw=0.8)
    axes[2].set(xlabel="s", ylabel="m", title="the lowest joint's height (dashed: 10 cm, 'in the air' above it)")
    axes[2].legend(fontsize=8)
    plt.tight_layout()
    plt.show()
    """),
    md(r"""
    ## 4 · What the verdicts say

    **The shipped model passes the plausibility verdict from the walk seed, and it walks.**
    All 13 measures pass:

    - **it stays on the floor**: the lowest joint is within 10 cm of the floor in every frame
      (`ground_contact` 1; real motion: at least 0.79), it is never in the air (`airborne_s` 0)
      and the feet go at most 3.4 cm below the floor (`penetration_m`). The pelvis-height panel
      stays between about 0.6 and 0.95 m for ten minutes;
    - **it stays upright** (the head above the pelvis in every frame) and the snapshots show a
      standing body at every minute, mostly mid-step, once (minute 2) crouched on bent knees (its
      statures are the corpus's: `stature_w1` 0.011 m from the corpus's distribution, at most
      0.076);
    - each pose is near a real one (`nearest_pose` 0.64 × the held-out clips'), it never freezes
      and never loops, and it keeps moving for all ten minutes (a pose spread of 0.28–0.51 × the
      data's per minute, above the 0.25 line); `jitter` is about 1.15 (at most 2.9);
    - the closest call is **foot skating**: 4.32 × the corpus's, where the threshold is 4.8 ×
      (2.5 × the worst real validation clip). The feet slide more than in real walking.

    **It walks**: a median 0.49 m/s from this seed, inside the corpus's walking range
    (0.31–0.97 m/s), turning 837 deg/min (the corpus: 176–2 591); the per-minute mean speeds stay
    at 0.42–0.76 m/s, and the speed panel shows a stop-and-go walk, between about 0.1 and 2 m/s
    within each minute, wandering some 50 m in ten minutes (the top view). It is slower and less
    steady than the seed (0.93 m/s). Its one-step forecast beats copying the last frame and
    constant velocity in $e_{rec}$ (notebook 05, section 5).

    **From the held-out seeds**, all 9 rollouts are plausible, and **gravity is part of that**:
    without it (section 3's last table) two of them (139_01, dance_b) stay off the floor for
    almost 4 s and fail `airborne_s`; with gravity each comes down after 0.67 s. Gravity acted in
    7 of the 9 rollouts, first between 94 and 583 s in, and changed no other verdict. Look at what
    it caught (the frames above): in 139_01, five minutes in, the body **sits down on a chair that
    is not there** (the corpus's everyday clips sit on chairs that the motion capture does not
    record), thighs level, feet off the floor. Gravity drops it, and the model answers with two
    hops of 0.4 m before it stands. No measure of the verdict fails on those few seconds; only
    looking shows them. The seeds make little difference: whatever the first frame — a run, a
    dance, a jump, a kick — the snapshots show the same standing, walking body from minute 2 on,
    and every rollout has a median speed of 0.47–0.53 m/s. The model **forgets its seed**: the
    walk rollout and the 16_15 rollout, which draw the same noise, become the same motion: after
    about a minute their body joints agree to within 0.001, and stay so (the check above; which
    second depends on the CPU's float rounding). After that the motion is set by the noise, not
    by where it started.

    **Activities.** The timeline alternates "walk" and "jump" minutes in every rollout: 10 of
    the 10 have two categories, the benchmark's target (at least two in half the rollouts) is
    met here, and `make benchmark` counts it over all 169 seeds (`lab/pretrained/README.md`). But
    read what "jump" means here: the snapshots of those minutes show upright bodies standing with
    bent knees, crouching and straightening, bending over, arms raised, between stretches of
    walking — the nearest corpus windows to standing in place belong to the jump clips' run-ups
    and landings. No rollout runs, dances, kicks or cartwheels the way its seed did.

    So the paper's central claim — unbounded, varied, natural motion from one frame — holds only
    in part for this model: its motion is unbounded (ten minutes, nothing explodes, nothing
    freezes), plausible by every measure of the verdict in all 10 rollouts here (on the floor,
    upright, walking at a walking speed), and the samples from one frame part within seconds
    (5.47 s from the walk seed, 3.50 s from the dance of Exercise 1). It is **varied only
    between walking and standing or crouching in place**: no seed's own activity survives its
    first minute. `make benchmark` measures the same over all 169 seeds;
    `lab/pretrained/ABLATION.md` shows what each of the recipe's departures from the paper
    changes.
    """),
    md(r"""
    ## Exercises

    Each exercise ends with what to put in `answer`; in the student edition a cell after it
    checks your answer (`lab.exercises.check`).
    """),
    exercise("06.1", r"""
    **Exercise 1.** **Diversity from a harder seed.** Generate 6 samples of 20 s from frame 60 of `dance_b`, random
    seed 0: set the panel's controls and press **Generate**, or, the same in code,
    `_, ms = make_rollouts(model, RolloutRequest(clip="dance_b", seed_frame=60, samples=6, seconds=20.0, seed=0))`.
    Plot their `divergence_curve` next to the walk's of section 1: do they part ways as fast?
    *Answer:* `answer = divergence_time(ms, ref.divergence_threshold)` (seconds; `inf` if they never diverge).
    """),
    solution_md(r"""
    **Solution 1.** The samples share the seed frame and draw different $z$ at every step; how soon they part
    depends on how much the seed pose constrains what comes next. From the middle of the dance
    they part sooner than from the walk, within the benchmark's 5 s (printed below; the walk's
    samples take a little longer), and then stay apart by about as much as the walk's samples:
    from either seed the motion soon becomes the same walking and standing (section 4).
    """),
    solution_code(r"""
    # NBVAL_IGNORE_OUTPUT
    import lab.exercises

    _, ms = make_rollouts(model, RolloutRequest(clip="dance_b", seed_frame=60, samples=6, seconds=20.0, seed=0))
    d6, t6 = divergence_curve(ms), divergence_time(ms, ref.divergence_threshold)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(np.arange(len(d6)) / FPS, 100 * d6, color="C4", label="6 samples from frame 60 of dance_b")
    ax.plot(t[: len(d6)], 100 * d[: len(d6)], color="C3", label="4 samples from frame 0 of walk (section 1)")
    ax.axhline(100 * ref.divergence_threshold, color="k", ls="--", label="diverged")
    ax.set(xlabel="seconds after the seed frame", ylabel="cm", title="mean pairwise pose distance")
    ax.legend(fontsize=8)
    plt.show()
    print(f"dance_b diverged after {t6:.2f} s (walk: {t_div:.2f} s)")
    result = lab.exercises.check("06.1", t6)
    assert result.ok and t6 < 5, (t6, t_div)  # within the benchmark's 5 s
    result
    """),
    exercise("06.2", r"""
    **Exercise 2.** **A harder seed.** Start a 2-minute rollout (random seed 0) from the middle frame of `cartwheel`,
    a pose far from walking: `c = load_sample("cartwheel").resample(FPS)`, `k = len(c) // 2`,
    `m = rollout(model, c[k : k + 1], 2 * 60 * 30, seed=0)[0]`. Does the model get the body back
    on its feet? Compute `assess(m)` and look at the snapshots (`plot_frames`).
    *Answer:* `answer = assess(m).failed()`, the list of the measures that fail (`[]` if none).
    """),
    solution_md(r"""
    **Solution 2.** From the middle of a cartwheel the model has to leave a pose it rarely saw; the pelvis
    height and the head-above-pelvis measure (`upright`) are the first things to watch. In the
    snapshots the body is bent over at 0.5 s, upright after about one second and then steps like
    the other rollouts (crouched at 20 s): `upright` and `ground_contact` pass, and so does every
    other measure (the table below). `airborne_s` is 0.2 s, and `skating`, 4.35 ×, is the
    closest call.
    """),
    solution_code(r"""
    # NBVAL_IGNORE_OUTPUT
    c2 = load_sample("cartwheel").resample(FPS)
    k2 = len(c2) // 2
    m2 = rollout(model, c2[k2 : k2 + 1], 2 * 60 * 30, seed=0)[0]
    v2 = assess(m2)
    print(v2.table())
    fig, ax = plt.subplots(figsize=(14, 3))
    plot_frames(m2, frames=[0, 15, 30, 60, 150, 600, 1800, 3600], ax=ax, given_frames=1,
                title="cartwheel seed: frames 0, 15, 30, 60, 150, 600, 1800, 3600 (0.5 s to 2 min)")
    plt.show()
    result = lab.exercises.check("06.2", v2.failed())
    assert result.ok and v2.measures["upright"].passed and v2.measures["ground_contact"].passed
    result
    """),
    exercise("06.3", r"""
    **Exercise 3.** **Angular speeds.** `lab.rollout_stats`'s stability check flags a frame whose fastest joint turns
    faster than 1.5 × the corpus's 99.9th percentile of joint angular speeds
    (`stats_ref.angular_speed_p999`). Plot a histogram of `angular_speed(long).max(axis=1)` against
    the same quantity on the training corpus (`load_corpus("train", fps=FPS)`). Where does the
    1.5 × line sit?
    *Answer:* `answer =` the ratio `angular_speed(long).max() / stats_ref.angular_speed_p999` (a number).
    """),
    solution_md(r"""
    **Solution 3.** The rollout's fastest frame is its first one (printed below: 1.62 × the corpus's
    99.9th percentile, beyond the 1.5 × line), and it is the seed's doing, not the model's: the
    DeepMimic seed's collars are identity, and `rollout` gives them the corpus's rotation before
    the model sees them (`SequenceModel.conform_seed`, section 3), a turn of about 0.6 rad between
    the seed frame and the first generated one. Every later frame stays far below the line (the
    joints turn at most about 6 rad/s), while a few tenths of a percent of the corpus's frames
    lie beyond it, the fastest at almost three times it: real motion spins much faster than this
    rollout ever does. The 1.5 × line is a guard against numerical spinning; here it flags only
    the seed's collars.
    """),
    solution_code(r"""
    # NBVAL_IGNORE_OUTPUT
    w_gen = angular_speed(long).max(axis=1)
    w_data = np.concatenate([angular_speed(c_).max(axis=1) for c_ in load_corpus("train", fps=FPS)])
    line = 1.5 * stats_ref.angular_speed_p999
    bins = np.linspace(0, max(w_data.max(), w_gen.max()) * 1.02, 100)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.hist(w_data, bins=bins, density=True, alpha=0.5, label="training corpus")
    ax.hist(w_gen, bins=bins, density=True, alpha=0.5, label="10-minute walk rollout")
    ax.axvline(line, color="k", ls="--", label="1.5 x the corpus's p99.9")
    ax.set(xlabel="fastest joint's angular speed per frame (rad/s)", ylabel="density", yscale="log")
    ax.legend(fontsize=8)
    plt.show()
    ratio = float(w_gen.max()) / stats_ref.angular_speed_p999
    print(f"rollout's fastest: {ratio:.2f} x p99.9; corpus frames beyond the line: {(w_data > line).mean():.2%}")
    result = lab.exercises.check("06.3", ratio)
    assert result.ok and w_data.max() > w_gen.max()
    result
    """),
    checklist(["I can generate a rollout from any seed frame, with the panel and with `rollout`, and repeat it with its seed",
               "I can say when samples from one frame count as diverged, and against what distance",
               "I read a plausibility verdict measure by measure and can say what each threshold was calibrated on",
               "I can say which parts of the paper's claim hold for the shipped model (unbounded, plausible) and "
               "which fail (variety, one-step)"]),
]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--dev-checkpoint", default=None, help="load this checkpoint instead of the pretrained model")
    p.add_argument("--out-dir", default=str(ROOT / "notebooks"), help="where to write the notebooks")
    p.add_argument("--keep-outputs", action="store_true",
                   help="keep a notebook's outputs when its code cells are unchanged (only markdown edited)")
    a = p.parse_args(argv)
    out = pathlib.Path(a.out_dir)
    for cells, name in [(NB05, "05_train_vrnn.ipynb"), (NB06, "06_rollouts.ipynb")]:
        if a.dev_checkpoint:
            cells = [nbformat.from_dict(dict(c)) for c in cells]
            for c in cells:
                c.source = c.source.replace(PRETRAINED_LOAD, f"load_checkpoint({a.dev_checkpoint!r})")
        write(cells, out / name, keep_outputs=a.keep_outputs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
