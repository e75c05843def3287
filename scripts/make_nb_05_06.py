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
from nbgen import ROOT, code, md, write  # scripts/nbgen.py (run as scripts/make_nb_*.py)

PRETRAINED_LOAD = "load_pretrained()"


# ====================================================================== 05_train_vrnn
NB05 = [
    md(r"""
    # 05 · Training the two-stream VRNN (Sec. 3.2–3.3)

    This is the model of the paper: a **cross-conditional two-stream variational RNN** (the
    "C-model"). One stream carries the body translation, the other the body pose; each has an
    encoder that predicts a distribution over a latent variable and a decoder that turns the
    latent sequence into the next frame; the streams see each other's features. An
    **α-residual** keeps each output close to the previous frame.

    1. what the model sees: 135 numbers per frame, in the canonical frame;
    2. the architecture, drawn from the code (`lab.models.vrnn`), and the α-residual;
    3. the loss: Eq. 3 (reconstruction), Eq. 4 (pose prior), Eq. 5–7 (Charbonnier KL), with small
       numeric examples (`lab.losses`, `lab.kl`);
    4. training a small model from scratch on the lab's samples, in about a minute (`lab.train`);
    5. its first rollouts next to the shipped pretrained model's (`lab.generate`).

    The same training runs from the command line: `python -m lab train --help`.
    """),
    code(r"""
    import time

    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from lab import metrics
    from lab.data import load_sample, load_split
    from lab.diagrams import draw_vrnn
    from lab.generate import rollout
    from lab.kl import charbonnier, kl_loss
    from lab.losses import LossConfig, reconstruction_loss, step_scale, total_loss
    from lab.models import TwoStreamVRNN, VRNNConfig, load_checkpoint, load_pretrained
    from lab.rollout_stats import pose_std, reference_stats
    from lab.train import TrainConfig, prepare_clips, sample_batch, train
    from lab.utils import seed_everything
    from lab.viz import MotionPlayer, plot_frames, plot_trajectory

    torch.set_num_threads(1)  # small models: one thread is faster here, and results do not depend on the core count
    gen = seed_everything(0)
    """),
    md(r"""
    ## 1 · What the model sees

    A frame is $\mathbf{x}_i = (\mathbf{t}_i, \boldsymbol{\theta}_i)$: the pelvis position
    $\mathbf{t}_i \in \mathbb{R}^3$ (metres) and the 22 joint rotations in 6D,
    $\boldsymbol{\theta}_i \in \mathbb{R}^{132}$ (notebook 01). Every training clip is first moved
    into the **canonical frame** of its first frame (notebook 02) and its mirror image is added.
    Training batches are random windows of the clips, each turned by a random angle about the
    vertical axis (a 10-minute rollout faces every direction; 12 short clips do not).

    One change from the paper read literally: the translation stream is fed the pelvis's
    horizontal **displacement** $(dx_i, dy_i)$ and its height $z_i$ instead of the absolute
    $(x_i, y_i)$ — a perpetual walker leaves any range of absolute positions within seconds; its
    displacement per frame stays in range. $x, y$ are integrated back at the output.
    """),
    code(r"""
    train_clips = load_split("train", fps=30.0)
    feats = prepare_clips(train_clips)  # canonical (T, 135) tensors, clips + mirrors
    frames = sum(len(f) for f in feats)
    print(f"{len(train_clips)} training clips -> {len(feats)} sequences with mirrors, {frames} frames "
          f"({frames / 30 / 60:.1f} min at 30 fps)")
    print("one frame:", tuple(feats[0][0].shape), "= 3 (pelvis) + 22 x 6 (joint rotations)")
    print("canonical: first pelvis at the origin:", bool(torch.allclose(feats[0][0, :2], torch.zeros(2), atol=1e-5)))
    """),
    md(r"""
    ## 2 · The architecture

    The wiring below is the one implemented in `lab.models.vrnn` (its docstring is the reference).
    $s \in \{t, p\}$ is the stream, $\bar s$ the other one, $[\cdot,\cdot]$ concatenation and
    $\sigma(x) = x\,\mathrm{sigmoid}(x)$ the Swish activation. From frame $i$ to a prediction of
    frame $i+1$:

    $$
    \begin{aligned}
    n_i &= (r_i - \mu_{data}) / \sigma_{data}, \qquad e^s_i = \sigma(W^s n^s_i)
        && \text{normalise, embed}\\
    h^s_i &= \mathrm{RNN}^s_{enc}\big([e^s_i, e^{\bar s}_i],\, h^s_{i-1}\big),
        \quad (\mu^s_i, \log\sigma^{2,s}_i) = \mathrm{Linear}(h^s_i)
        && q(z^s_{i+1} \mid \mathbf{X}_{1:i})\\
    z^s_i &= \mu^s_i + \sigma^s_i \odot \epsilon, \quad \epsilon \sim \mathcal{N}(0, I)
        && \text{reparameterised sample}\\
    g^s_i &= \mathrm{RNN}^s_{dec}\big(\sigma(V^s [z^s_i, z^{\bar s}_i]),\, g^s_{i-1}\big),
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
    the model's own outputs (Sec. 3.3).
    """),
    code(r"""
    draw_vrnn(VRNNConfig())
    plt.show()
    """),
    md(r"""
    Parameters per stream (module names end in `_t` / `_p`) and the cost of one generated
    frame, for the lab's small default and for the paper's widths (the paper gives widths only
    for its QuaterNet baselines, hidden 1000; we use them for both streams).
    """),
    code(r"""
    def count(model, stream):
        return sum(p.numel() for n, p in model.named_parameters() if n.split(".")[0].endswith("_" + stream))


    for name, cfg in [("small (default)", VRNNConfig()), ("paper scale", VRNNConfig.paper_scale())]:
        m = TwoStreamVRNN(cfg)
        print(f"{name:16s} translation {count(m, 't') / 1e3:6.0f} k  pose {count(m, 'p') / 1e3:6.0f} k  "
              f"total {sum(p.numel() for p in m.parameters()) / 1e6:.2f} M  {m.flops_per_frame() / 1e6:.2f} MFLOP/frame")
    """),
    md(r"""
    ### The α-residual

    $\mathbf{x}_i = \alpha\,\mathbf{x}_{i-1} + (1-\alpha)\,f(\mathbf{X}_{1:i-1})$, with $\alpha$
    fixed (0.9), is an exponential moving average: if $f$ stayed constant, after $k$ steps
    $\mathbf{x}_k = \alpha^k \mathbf{x}_0 + (1 - \alpha^k)\, f$, so the output approaches $f$ with
    a time constant of $1/(1-\alpha) = 10$ frames. An untrained network's $f$ is arbitrary: with
    $\alpha = 0$ the first predicted frame jumps to it (the **first-frame jump**), with
    $\alpha = 0.9$ it moves only a tenth of the way. (Here the residual acts on the normalised
    features $n$; for translation on the displacement, so "stay close" means "keep the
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
    The same at initialisation, on a real clip: teacher-forced one-step predictions of the
    untrained model, with and without the α-residual, against simply copying the last frame.
    """),
    code(r"""
    walk = feats[0][None]  # (1, T, 135), canonical
    copy_err = metrics.e_rec(walk[:, :-1], walk[:, 1:])
    for a in (0.0, 0.9):
        torch.manual_seed(0)
        m = TwoStreamVRNN(VRNNConfig(alpha=a))
        m.fit_normalization(feats)
        with torch.no_grad():
            err = metrics.e_rec(m(walk).pred, walk[:, 1:])
        print(f"untrained, alpha = {a}: e_rec = {err:.3g}   ({err / copy_err:.2g} x copying the last frame)")
    print(f"copying the last frame:    e_rec = {copy_err:.3g}")
    """),
    md(r"""
    ## 3 · The loss

    Given the frames $\mathbf{X}_{1:i}$ the model is fed $\mathbf{X}_{1:i-1}$ and predicts
    $\hat{\mathbf{X}}_{2:i}$ (teacher forcing). The loss is
    $\mathcal{L} = \mathcal{L}_{rec} + \lambda_{vp}\mathcal{L}_{vp} + \lambda_{KL}\mathcal{L}_{KL}$
    with $\lambda_{vp} = 10^{-4}$ and $\lambda_{KL} = 1$ (no annealing).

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
    $\hat{\mathbf{x}}_{i+1} = \mathbf{x}_i$ scores 1 on every feature that moves (the joints
    the DeepMimic skeleton never drives sit at a floor scale and add 0, so the pose average is
    below 1):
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
    VAE with VPoser's architecture (`lab.models.PosePrior`). With $\lambda_{vp} = 10^{-4}$ it is
    a small term; the training below leaves it out to save time.

    **KL (Eq. 5–7).** Per stream, the KL of the posterior to $\mathcal{N}(0, I)$ summed over the
    sequence, $\sum_m \phi_{q,m}$ with $\phi_{q,m} = \tfrac12\sum_d(\sigma^2 + \mu^2 - 1 - \log\sigma^2)$,
    is replaced by its **Charbonnier penalty**

    $$
    \Psi\Big(\sum_m \phi_{q,m}\Big) = \sqrt{1 + \Big(\sum_m \phi_{q,m}\Big)^2} - 1 \;\le\; \sum_m \phi_{q,m},
    $$

    and $\mathcal{L}_{KL}$ is the mean over the two streams. $\Psi(s) \approx s^2/2$ for small
    $s$: its gradient vanishes as the KL goes to 0, which is how it keeps the posterior from
    collapsing entirely (notebook 04). The lab offers three modes (`lab.kl.kl_loss`):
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
    """),
    md(r"""
    ## 4 · Training a small model from scratch

    `lab.train.train` does what Sec. 3.3 describes: random windows of the canonical training
    clips, teacher forcing, Adam with a cosine learning-rate decay, gradient clipping, NaN
    detection, seeded so a run repeats exactly. We train **the same architecture as the shipped
    pretrained model** (its config travels with its checkpoint), from scratch, for 400 steps of
    16 windows of 32 frames: about a minute on a laptop CPU, where the shipped model had
    thousands of steps. Besides the training loss (a new random batch each step, so it is
    noisy) we track the loss on one **fixed** batch of windows with fixed noise every 25 steps:
    a curve without batch-to-batch noise.
    """),
    code(r"""
    pretrained = load_pretrained()
    info = pretrained.checkpoint_info
    small = pretrained.config
    print(small)
    tcfg = TrainConfig(steps=400, batch_size=16, seq_len=32, lr=3e-3, lambda_vp=0.0, seed=0)
    fixed = sample_batch(feats, 64, tcfg.seq_len, torch.Generator().manual_seed(1))
    # the L1 scale train() uses (lab.train: step_scale of 512 windows drawn with seed + 2)
    train_scale = step_scale(sample_batch(feats, 512, tcfg.seq_len, torch.Generator().manual_seed(tcfg.seed + 2)))
    fixed_eps = torch.randn(64, tcfg.seq_len - 1, small.trans_latent + small.pose_latent,
                            generator=torch.Generator().manual_seed(2))
    torch.manual_seed(0)
    model = TwoStreamVRNN(small)


    @torch.no_grad()
    def fixed_loss(model):
        out = model(fixed, eps=fixed_eps)
        return {k: float(v) for k, v in total_loss(out, fixed[:, 1:], tcfg.loss_config(), scale=train_scale).items()}


    curve = {}  # step -> loss parts on the fixed batch
    def track(step, parts):
        if (step + 1) % 25 == 0:
            curve[step + 1] = fixed_loss(model)
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    model.fit_normalization(list(sample_batch(feats, 512, tcfg.seq_len, torch.Generator().manual_seed(1))))
    curve[0] = fixed_loss(model)  # before the first step (train() refits the same statistics)
    start = time.perf_counter()
    result = train(model, feats, tcfg, callback=track)
    seconds = time.perf_counter() - start
    print(f"{tcfg.steps} steps in {seconds:.0f} s; fixed-batch loss {curve[0]['loss']:.4g} -> {curve[tcfg.steps]['loss']:.4g}")
    """),
    code(r"""
    h = {k: np.asarray(v) for k, v in result.history.items()}
    steps = np.arange(1, len(h["loss"]) + 1)
    cs = sorted(curve)
    smooth = lambda v, w=20: np.convolve(v, np.ones(w) / w, mode="valid")
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    axes[0].plot(steps, h["rec"], color="#cccccc", lw=0.8, label="training batch")
    axes[0].plot(steps[19:], smooth(h["rec"]), color="k", lw=1.2, label="training batch, 20-step mean")
    axes[0].plot(cs, [curve[s]["rec"] for s in cs], "o-", color="C3", ms=3, label="fixed batch")
    axes[0].set_title("L_rec (per sequence)")
    axes[1].semilogy(steps, h["kl_raw_0"], color="C0", lw=0.8, label="translation stream")
    axes[1].semilogy(steps, h["kl_raw_1"], color="C1", lw=0.8, label="pose stream")
    axes[1].set_title("raw KL to N(0, I), nats per sequence")
    axes[2].plot(cs, [curve[s]["kl"] for s in cs], "o-", color="C2", ms=3, label="L_KL = mean of Psi(KL)")
    axes[2].plot(cs, [curve[s]["loss"] - curve[0]["loss"] for s in cs], "o-", color="C3", ms=3,
                 label="total loss - its start")
    axes[2].set_title("fixed batch")
    for ax in axes:
        ax.set_xlabel("step")
        ax.legend(fontsize=8)
    plt.tight_layout()
    plt.show()
    """),
    code(r"""
    first, last = curve[0], curve[tcfg.steps]
    print("all training losses finite:", bool(np.isfinite(h["loss"]).all()))
    print("fixed-batch loss decreased:", last["loss"] < first["loss"])
    print("fixed-batch reconstruction decreased:", last["rec"] < first["rec"])
    """),
    md(r"""
    Read the curves with care. The training-batch loss jumps with the windows drawn; the fixed
    batch shows the trend. The raw KL per stream shows what the latent does: the untrained
    encoder starts with an arbitrary posterior, the KL first drops towards $\mathcal{N}(0, I)$,
    and then rises again where the posterior starts to carry information that the decoder
    uses (with the L1 in step units this is worth its nats; with raw units it would not be,
    see above). 400 steps are only a start; the pretrained model had many more. Next, what
    they buy in a rollout.
    """),
    md(r"""
    ## 5 · First rollouts, next to the pretrained model

    The shipped C-model was trained by the lab's own command (see `lab/pretrained/`); its
    training settings travel with the checkpoint.
    """),
    code(r"""
    tc = info["train_config"]
    print(f"pretrained: {type(pretrained).__name__}, {pretrained.config.rnn}, alpha {pretrained.config.alpha}, "
          f"hidden {pretrained.config.trans_hidden}/{pretrained.config.pose_hidden}; trained {info['step']} steps of "
          f"{tc['batch_size']} x {tc['seq_len']} frames, KL {tc['kl_mode']}")
    print(f"ours:       the same architecture; trained {result.step} steps of "
          f"{tcfg.batch_size} x {tcfg.seq_len} frames")
    """),
    md(r"""
    First the one-step view, the quantity the loss trains: teacher-forced predictions on windows
    of the three **held-out test clips**, $\mathcal{L}_{rec}$'s frame-wise pose term per element
    in the training's units (stand still = 1), and $e_{rec}$ of Sec. 4.3 (frame-wise L1 in
    metres and 6D, averaged over elements).
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    test_clips = load_split("test", fps=30.0)
    test_windows = sample_batch(prepare_clips(test_clips), 128, 32, torch.Generator().manual_seed(0))
    # the same windows as the pretrained model was trained to see them (pelvis z above the floor)
    floor = bool(info["train_config"].get("floor_height", False))
    test_windows_p = sample_batch(prepare_clips(test_clips, floor_height=floor), 128, 32, torch.Generator().manual_seed(0))
    torch.manual_seed(0)
    untrained = TwoStreamVRNN(small)
    untrained.fit_normalization(list(sample_batch(feats, 512, tcfg.seq_len, torch.Generator().manual_seed(1))))


    @torch.no_grad()
    def one_step(pred, w):
        parts = reconstruction_loss(pred, w[:, 1:], reduction="mean", scale=train_scale)
        return f"pose L1 {parts['pose']:.3f} (steps)   e_rec {metrics.e_rec(pred, w[:, 1:]):.4f}"


    print(f"{'stand still':18s}", one_step(test_windows[:, :-1], test_windows))
    for name, m, w in [("untrained", untrained, test_windows), (f"ours, {result.step} steps", model, test_windows),
                       ("pretrained", pretrained, test_windows_p)]:
        torch.manual_seed(0)  # the sampled z
        print(f"{name:18s}", one_step(m(w).pred, w))
    """),
    md(r"""
    What this does and does not show: a stochastic model pays for its sampled $z$ in one-step
    error, and the lab's models learn from one minute of mocap, so a one-step score on clips
    they have never seen says little about the motion they generate. (The paper's Table 2
    compares such scores *between* models trained on the same data.)

    Then the real use: both models continue the first frame of the walk clip for 10 seconds (seed 0). Strips show
    every second; the given frame is grey, generated ones red.
    """),
    code(r"""
    walk_m = load_sample("walk").resample(30.0)
    seconds_out = 10
    ours = rollout(model, walk_m[:1], seconds_out * 30, seed=0)[0]
    theirs = rollout(pretrained, walk_m[:1], seconds_out * 30, seed=0)[0]
    fig, axes = plt.subplots(2, 1, figsize=(14, 7))
    for ax, m, name in [(axes[0], ours, f"ours ({result.step} steps)"), (axes[1], theirs, "pretrained")]:
        plot_frames(m, frames=list(range(0, len(m), 30)), ax=ax, given_frames=1, title=name)
    plt.tight_layout()
    plt.show()
    """),
    code(r"""
    fig, ax = plt.subplots(figsize=(6, 5))
    plot_trajectory([walk_m, ours, theirs], labels=["walk (real)", "ours", "pretrained"], ax=ax)
    ax.set_title("top view of the pelvis path")
    plt.show()
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    MotionPlayer([walk_m, ours, theirs], labels=["walk (real)", "ours", "pretrained"],
                 colors=["#1f77b4", "#d62728", "#d62728"], given_frames=[None, 1, 1], width=720, height=340)
    """),
    md(r"""
    A number for "does it keep moving": the pose standard deviation (`lab.rollout_stats.pose_std`,
    the spread of the body joints' 6D entries over time) of the last 5 seconds, relative to that
    of the training data. A rollout that has settled into a still pose scores 0.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    ref = reference_stats(train_clips)
    for name, m in [("ours", ours), ("pretrained", theirs)]:
        print(f"{name:11s} last-5-s pose std = {pose_std(m[-150:]) / ref.pose_std:.2f} x the data's; "
              f"pelvis height {float(m.trans[:, 2].min()):.2f}..{float(m.trans[:, 2].max()):.2f} m")
    """),
    md(r"""
    Things to look for, in the strips and the player: does each model keep moving or settle into
    a still pose; do the feet stay on the ground (the model has no contact term, and nothing
    but the data holds the pelvis at a plausible height); does the pose stay human? Notebook 06
    asks the same over ten minutes, with numbers.
    """),
    code(r"""
    print("both rollouts finite:", all(bool(torch.isfinite(m.rot).all() and torch.isfinite(m.trans).all())
                                        for m in (ours, theirs)))
    print("both start at the given frame:", all(bool(torch.allclose(m.rot[0], walk_m.rot[0])) for m in (ours, theirs)))
    """),
    md(r"""
    ## Exercises

    1. **No α-residual.** Train the same small model with `alpha=0.0` for 400 steps. How large is
       the loss at the start, and how fast does it fall? Roll it out: is there a first-frame jump?
    2. **Standard vs Charbonnier KL.** Train with `kl_mode="standard"` and compare the raw KL
       curves (`result.history["kl_raw_0"]`, `["kl_raw_1"]`) with the run above.
    3. **The command line.** Train the default small model for longer from a terminal and
       generate from it:
       `python -m lab train --steps 1000 --out /tmp/my_c.pt` then
       `python -m lab generate --checkpoint /tmp/my_c.pt --seed-clip walk --minutes 1 --out /tmp/walk.npz --gif /tmp/walk.gif`.
    """),
    md(r"""
    <details><summary>Solution 1</summary>

    ```python
    torch.manual_seed(0)
    m0 = TwoStreamVRNN(VRNNConfig(**{**small.__dict__, "alpha": 0.0}))
    r0 = train(m0, feats, tcfg)
    print(r0.history["loss"][0], np.mean(r0.history["loss"][-20:]))
    x = rollout(m0, walk_m[:1], 90, seed=0)[0]
    jump = (x.trans[1] - x.trans[0]).norm()  # compare with ours.trans[1] - ours.trans[0]
    ```

    Without the residual the first loss is several times larger (the output is the untrained
    network's $f$ itself) and falls steeply, since there is much to gain; the first generated
    frame can land far from the given one.
    </details>
    """),
    md(r"""
    <details><summary>Solution 2</summary>

    ```python
    torch.manual_seed(0)
    ms = TwoStreamVRNN(small)
    rs = train(ms, feats, TrainConfig(**{**tcfg.__dict__, "kl_mode": "standard"}))
    plt.semilogy(rs.history["kl_raw_1"], label="standard"); plt.semilogy(result.history["kl_raw_1"], label="Charbonnier")
    plt.legend(); plt.show()
    ```

    With the plain KL the gradient on the KL is 1 however small it is, so the KL is pushed
    all the way down (posterior collapse); $\Psi'(s) = s/\sqrt{1+s^2}$ goes to 0 with $s$, so the
    Charbonnier version stops pushing once the KL per sequence is well below 1.
    </details>
    """),
    md(r"""
    <details><summary>Solution 3</summary>

    The first command prints a progress bar and a summary (the mean losses of the last steps
    and the time); the second writes `/tmp/walk.npz` (AMASS layout, loads with
    `lab.io.load_amass`) and a GIF of the first 10 s. `python -m lab generate --help` lists BVH
    export, several samples, longer prefixes and seeding from your own files.
    </details>
    """),
]


# ======================================================================== 06_rollouts
NB06 = [
    md(r"""
    # 06 · Perpetual rollouts

    Generation is what the model was built for: given one frame (or a few), produce motion for
    as long as you like. At each step the encoder reads the model's **own** last output, the
    latent is drawn from that posterior, and the decoder produces the next frame (Sec. 3.3):

    $$
    z_{i+1} \sim q_\alpha(z \mid \hat{\mathbf{X}}_{1:i}) = \mathcal{N}(\mu_i, \sigma_i^2), \qquad
    \hat{\mathbf{x}}_{i+1} = \alpha\,\hat{\mathbf{x}}_i + (1-\alpha)\, f(z_{2:i+1}).
    $$

    1. pick a seed clip, frame, number of samples, length and random seed, and play the samples
       next to the real clip (`lab.rollout_app`);
    2. a **10-minute** rollout, summarised over time: does it keep moving, does it stay on the
       ground, does anything explode? (`lab.rollout_stats`).

    The same from a terminal: `python -m lab generate --seed-clip walk --minutes 10 --out walk10.npz`.
    """),
    code(r"""
    import time

    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from IPython.display import display

    from lab.data import TEST, load_sample, load_split
    from lab.generate import rollout
    from lab.models import load_checkpoint, load_pretrained
    from lab.rollout_app import RolloutApp, RolloutRequest, rollout_each
    from lab.plausibility import assess
    from lab.rollout_stats import angular_speed, pelvis_height, per_window_stats, plot_summary, reference_stats
    from lab.utils import seed_everything
    from lab.viz import plot_frames, plot_trajectory

    torch.set_num_threads(1)
    seed_everything(0)
    model = load_pretrained()
    FPS = 30.0
    print("model:", type(model).__name__, model.config.rnn, "alpha", model.config.alpha,
          "| fps", model.checkpoint_info["train_config"]["fps"])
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
    ## 2 · Ten minutes

    The real test of "perpetual": 10 minutes (18 000 frames at 30 fps) from the first frame of
    the walk clip. Generation runs one frame at a time without autograd (`torch.inference_mode`),
    so this takes seconds, not minutes.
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
    What "plausible" means here is measured against the training data (`lab.rollout_stats`):
    the range of pelvis heights it contains, the spread of its body poses (the std over time of
    the body joints' 6D entries, averaged), and its 99.9th percentile of joint angular speed.
    Per minute of the rollout we look at the pose spread, the pelvis height and the speed.
    """),
    code(r"""
    ref = reference_stats(load_split("train", fps=FPS), fps=FPS)
    per_min = per_window_stats(long, window_s=60.0)
    plot_summary(long, ref)
    plt.tight_layout()
    plt.show()
    """),
    md(r"""
    **Does it look like a person?** Finite numbers and a pelvis inside a height band are not
    enough: a body can float in mid-air, head down, crumpled, and pass them. The verdict below
    (`lab.plausibility.assess`) looks at what a viewer sees: ground contact (the lowest joint
    within 10 cm of the floor), the longest airborne stretch, floor penetration, the head above
    the pelvis, foot skating, jitter, the distance from each pose to the nearest real pose of
    the CMU training corpus, freezing, the pelvis-speed distribution, the pose spread per
    minute and loops. Every threshold was calibrated on real held-out CMU clips, so real motion
    passes (`lab/plausibility_calibration.json` has the figures), and each one fails on
    constructed bad motion (`tests/test_plausibility.py`).
    """),
    code(r"""
    v_walk = assess(long)
    print(v_walk.table())
    print("plausible:", v_walk.ok, "| fails:", ", ".join(v_walk.failed()))
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    print("per-minute pose std / data's:", np.round(per_min["pose_std"] / ref.pose_std, 2).tolist())
    print("per-minute mean speed (m/s):", np.round(per_min["speed_mean"], 2).tolist())
    """),
    md(r"""
    **The shipped model fails.** It learned from 29 seconds of motion (the DeepMimic samples),
    and within a minute its rollout leaves the ground: the snapshots below show a crumpled body
    hanging in mid-air, barely moving. The verdict says so measure by measure. This is the
    paper's central claim (unbounded, varied, natural motion from one frame) *not* holding for
    this model; retraining on the CMU corpus (notebook 10) is the open work. The notebook used
    to print a verdict of "ok" here, from checks that could not see any of this.

    Snapshots, one per minute: the body after 1, 2, ... 10 minutes of its own output.
    """),
    code(r"""
    fig, ax = plt.subplots(figsize=(15, 3))
    plot_frames(long, frames=[int(m * 60 * FPS) for m in range(11)], ax=ax, given_frames=1,
                title="minutes 0, 1, ..., 10 of the rollout")
    plt.show()
    """),
    md(r"""
    ### From the held-out clips

    The same from the first frame of each **test** clip (never seen in training): one 10-minute
    rollout each, the three run as one batch (`lab.rollout_app.rollout_each`).
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    start = time.perf_counter()
    tests = dict(zip(TEST, rollout_each(model, [load_sample(n).resample(FPS)[:1] for n in TEST], int(10 * 60 * FPS))))
    print(f"3 x 10 min in {time.perf_counter() - start:.1f} s")
    """),
    code(r"""
    for name, m in tests.items():
        v_ = assess(m)
        print(f"{name:9s} plausible {v_.ok}; fails: {', '.join(v_.failed())}")
    fig, axes = plt.subplots(1, 2, figsize=(13, 3.5))
    for name, m in tests.items():
        s = per_window_stats(m, 60.0)
        axes[0].plot(s["t_start"] / 60 + 0.5, s["pose_std"] / ref.pose_std, "o-", label=name)
        axes[1].plot(np.arange(len(m)) / FPS / 60, pelvis_height(m), lw=0.5, label=name)
    axes[0].axhline(0.25, color="k", ls="--")
    axes[0].set(xlabel="minute", ylabel="pose std / data's", title="pose variation per minute")
    axes[1].set(xlabel="minute", ylabel="m", title="pelvis height")
    for ax in axes:
        ax.legend(fontsize=8)
    plt.show()
    """),
    md(r"""
    ## Exercises

    1. **Diversity.** Generate 6 samples of 20 s from the same frame (`app.samples.value = 6`,
       `app.seconds.value = 20`, then `app.generate()`). After how many seconds do their pelvis
       paths differ by more than a metre?
    2. **A harder seed.** Start from the middle of `cartwheel` or `getup_facedown`. Does the model
       recover a standing motion? Compute `assess` on a 2-minute rollout.
    3. **Angular speeds.** Plot a histogram of `angular_speed(long).max(axis=1)` against the same
       quantity on the training clips. Where does the 1.5 × p99.9 threshold sit?
    """),
    md(r"""
    <details><summary>Solution 1</summary>

    ```python
    app.samples.value, app.seconds.value = 6, 20.0
    ms = app.generate()
    xy = torch.stack([m.trans[:, :2] for m in ms])            # (6, T, 2)
    spread = (xy - xy.mean(0)).norm(dim=-1).max(0).values     # (T,) largest distance from the mean path
    print(int((spread > 1.0).float().argmax()) / 30, "s")
    ```

    The samples share the seed frame and the model's habits, so they stay together for the first
    second or so and then part ways; they are different draws of $z$ at every step.
    </details>
    """),
    md(r"""
    <details><summary>Solution 2</summary>

    ```python
    seed_m = load_sample("cartwheel").resample(FPS)
    m = rollout(model, seed_m[len(seed_m) // 2 : len(seed_m) // 2 + 1], 2 * 60 * 30, seed=0)[0]
    print(assess(m).table())
    ```

    From an upside-down frame the model has to leave an unusual pose: the pelvis height is the
    first thing to watch, and `plot_frames(m, frames=12)` shows whether it gets back on its feet.
    </details>
    """),
    md(r"""
    <details><summary>Solution 3</summary>

    ```python
    w_gen = angular_speed(long).max(axis=1)
    w_data = np.concatenate([angular_speed(c).max(axis=1) for c in load_split("train", fps=FPS)])
    plt.hist(w_data, bins=60, density=True, alpha=0.5, label="training data")
    plt.hist(w_gen, bins=60, density=True, alpha=0.5, label="rollout")
    plt.axvline(1.5 * ref.angular_speed_p999, color="k", ls="--"); plt.legend(); plt.show()
    ```
    </details>
    """),
]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--dev-checkpoint", default=None, help="load this checkpoint instead of the pretrained model")
    p.add_argument("--out-dir", default=str(ROOT / "notebooks"), help="where to write the notebooks")
    a = p.parse_args(argv)
    out = pathlib.Path(a.out_dir)
    for cells, name in [(NB05, "05_train_vrnn.ipynb"), (NB06, "06_rollouts.ipynb")]:
        if a.dev_checkpoint:
            cells = [nbformat.from_dict(dict(c)) for c in cells]
            for c in cells:
                c.source = c.source.replace(PRETRAINED_LOAD, f"load_checkpoint({a.dev_checkpoint!r})")
        write(cells, out / name)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
