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
# # 04 · The Charbonnier KL (Sec. 3.3, Eq. 5–7, Proposition 1)
#
# The paper does not write down a latent prior. Instead it replaces the usual KL term by
#
# $$
# D_{KL}\big(q_\alpha\,\|\,p\big) := \Psi\big(D_{KL}(q_\alpha\,\|\,\mathcal{N}(0,I))\big),\qquad \Psi(s) = \sqrt{1+s^2}-1 \quad\text{(Eq. 5)},
# $$
#
# the **Charbonnier penalty** applied to the KL of the whole sequence. With per-step KLs
# $\phi_m = D_{KL}(q(z_m\mid\dots)\,\|\,\mathcal{N}(0,1))$, Eq. 7 reads
# $\Psi\big(\sum_m\phi_m\big) = \sqrt{1+\sum_{m,n}\phi_m\phi_n} - 1 \le \sum_m\phi_m$.
# (The paper writes $\phi_{q,m} = \sigma_{q,m}^2+\mu_{q,m}^2-1-\log\sigma_{q,m}^2$, without the factor $\tfrac12$ of the Gaussian
# KL; that is twice the KL. We use the true KL, $\tfrac12(\dots)$, as `lab.losses.kl.kl_normal` does.)
#
# **Proposition 1** claims this term (1) gives a higher ELBO than the standard-normal prior,
# (2) introduces temporal dependencies in the latent space, (3) avoids posterior collapse, and
# (4) is cheap. We check each claim numerically here; notebook 04b then asks critically what the
# term *is*: is $\Psi(D_{KL}(q\,\|\,\mathcal{N}))$ a KL to any prior at all? And does it matter that the first
# author's later code applies $\Psi$ to the batch- and dimension-*averaged* KL instead of Eq. 7's
# per-sequence sum?
#
# The functions used here live in `lab.losses.kl` (tested in `tests/test_kl.py`): `charbonnier`,
# `charbonnier_grad`, `kl_normal`, `kl_loss(mu, logvar, mode)` with modes `"standard"`,
# `"charbonnier_sequence"` (Eq. 7, the default) and `"charbonnier_mean"` (the later code), and
# `active_units`.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - compute the Charbonnier penalty Ψ stably and prove its bounds
# - check Proposition 1's four claims one by one (higher ELBO, temporal coupling, no collapse, low cost) on numbers
# - read a posterior-collapse experiment: active units and KL per dimension during training
#
# **Prerequisites.** 03 (ELBO, KL divergence).
#
# **Time.** about 45 min on a 2-core laptop (executing the notebook: 94 s, measured).

# %%
import time

import matplotlib.pyplot as plt
import numpy as np
import torch

from lab.data import load_split
from lab.lessons.toy import motion_windows, seq_vae_log_lik, sine_sequences, train_seq_vae
from lab.losses.kl import PAPER_KL_MODES, charbonnier, charbonnier_grad, charbonnier_naive, kl_loss, kl_normal
from lab.train import prepare_clips
from lab.utils import seed_everything

torch.set_num_threads(1)
gen = seed_everything(0)

# %% [markdown]
# ## 0 · Computing $\Psi$ stably
#
# $\sqrt{1+s^2}-1$ subtracts two nearly equal numbers when $s$ is small: once $s^2$ is below the
# machine epsilon, $1+s^2$ rounds to $1$ and the result is exactly $0$, although $\Psi(s)\approx s^2/2$ is a
# perfectly representable number. Multiplying by the conjugate gives the same function with no
# cancellation, $\Psi(s) = \dfrac{s^2}{\sqrt{1+s^2}+1}$, which `lab.losses.kl.charbonnier` uses (in a form that
# also never overflows $s^2$). A KL near zero is exactly the regime of posterior collapse, so this matters.

# %%
print(f"{'s':>8} | {'naive f64':>10} {'stable f64':>10} | {'naive f32':>10} {'stable f32':>10} | {'s^2/2':>10}")
for s in [1e-1, 1e-3, 1e-5, 1e-8, 1e-12]:
    row = [charbonnier_naive(torch.tensor(s, dtype=torch.float64)).item(),
           charbonnier(torch.tensor(s, dtype=torch.float64)).item(),
           charbonnier_naive(torch.tensor(s, dtype=torch.float32)).item(),
           charbonnier(torch.tensor(s, dtype=torch.float32)).item(), s * s / 2]
    print(f"{s:8.0e} | " + " ".join(f"{v:10.3e}" for v in row[:2]) + " | "
          + " ".join(f"{v:10.3e}" for v in row[2:4]) + f" | {row[4]:10.3e}")

# %%
s = torch.linspace(0, 5, 501)
plt.figure(figsize=(5.5, 3.4))
plt.plot(s, charbonnier(s), lw=2.5, label=r"$\Psi(s)=\sqrt{1+s^2}-1$")
plt.plot(s, s, "k--", label="$s$ (standard KL)")
plt.plot(s, s**2 / 2, ":", label="$s^2/2$")
plt.plot(s, s - 1, "-.", label="$s-1$")
plt.ylim(-0.2, 5); plt.xlabel("s = KL to N(0, I)"); plt.legend(); plt.title("Charbonnier penalty")
plt.tight_layout(); plt.show()

# %% [markdown]
# ## Setup: a small sequence VAE for the experiments
#
# Several claims are about training. Rather than take them on trust we train a small predictive
# sequence VAE (`lab.lessons.toy.SeqVAE`: a GRU encoder reads $\mathbf{x}_{1:t}$ and gives $q(\mathbf{z}_t\mid\mathbf{x}_{1:t})$, a GRU
# decoder reads $\mathbf{z}_{1:t}$ and predicts $\mathbf{x}_{t+1}$ — the encoder predicts, as in the paper), with 16 latent
# dimensions, a Gaussian decoder with $\sigma=0.5$, $\lambda_{KL}=1$ and 400 Adam steps, on two data sets:
#
# - **synthetic**: smooth 6-channel sequences of $T=32$ frames (sums of two random sinusoids, so 6 true
#   factors) — a case where the future is nearly predictable from the past;
# - **real motion**: windows of $T=24$ frames (0.8 s at 30 fps) of the lab's real DeepMimic samples, the
#   135-D features of the paper (pelvis position relative to the window start + 22 × 6D rotations),
#   z-scored per channel; trained on the train split (12 clips and their mirror images), evaluated on
#   the test split (`run`, `dance_b`, `spinkick`).
#
# The runs differ only in the KL term:
#
# - `standard`: $\sum_{t,d}\mathrm{KL}$ per sequence (the true negative ELBO);
# - `charbonnier_sequence`: Eq. 7, $\Psi(\sum_{t,d}\mathrm{KL})$ per sequence;
# - `charbonnier_mean`: the later code, $\Psi(\operatorname{mean}_{b,t,d}\mathrm{KL})$;
# - control (synthetic only): `standard` with $\lambda_{KL} = 1/(T'D)$ ($T' = 31$ predicted frames, $D = 16$) — the
#   *averaged* KL without $\Psi$.
#
# (The lab's full two-stream VRNN lives in `lab.models`; this toy is small enough to train seven times
# within the notebook's time budget.)

# %%
# NBVAL_IGNORE_OUTPUT
t0 = time.perf_counter()
train = sine_sequences(1024, 32, generator=gen)
val = sine_sequences(256, 32, generator=torch.Generator().manual_seed(1))
T_pred, D = 31, 16  # predicted frames per sequence, latent dims
SIGMA = 0.5
RUNS = {
    "standard": dict(mode="standard"),
    "charbonnier_sequence": dict(mode="charbonnier_sequence"),
    "charbonnier_mean": dict(mode="charbonnier_mean"),
    "standard, lam=1/(T'D)": dict(mode="standard", lam=1 / (T_pred * D)),
}
results = {name: train_seq_vae(train, val, steps=400, z_dim=D, obs_sigma=SIGMA, eval_every=20, seed=0, **kw)
           for name, kw in RUNS.items()}
print(f"synthetic: 4 runs in {time.perf_counter() - t0:.0f} s")

# %%
# real motion: 24-frame windows of the train / test clips, canonical features, z-scored with train statistics
T_real = 24
real_train = motion_windows(prepare_clips(load_split("train")), T_real, stride=2)
real_test = motion_windows(prepare_clips(load_split("test"), mirror=False), T_real, stride=2)
feat_mean = real_train.flatten(0, 1).mean(0)
feat_std = real_train.flatten(0, 1).std(0).clamp_min(1e-2)  # a few channels are nearly constant
real_train, real_test = (real_train - feat_mean) / feat_std, (real_test - feat_mean) / feat_std
print(f"real motion windows: train {tuple(real_train.shape)}, test {tuple(real_test.shape)}")

# %%
# NBVAL_IGNORE_OUTPUT
t0 = time.perf_counter()
real = {mode: train_seq_vae(real_train, real_test, mode, steps=400, z_dim=D, obs_sigma=SIGMA, eval_every=20, seed=0)
        for mode in PAPER_KL_MODES}
print(f"real motion: 3 runs in {time.perf_counter() - t0:.0f} s")

# %%
# NBVAL_IGNORE_OUTPUT
# training results: the last digits may differ across CPUs, so nbval does not compare this table (checks follow)
# rec: 0.5 * sum ((x - x_hat) / sigma)^2 per sequence (the negative log-likelihood without its constant)
print(f"{'run (final, held-out set)':34s} {'active units':>12s} {'rec (nats)':>11s} {'KL per seq':>11s}")
for data, runs in (("synthetic", results), ("real", real)):
    for name, (_, hist) in runs.items():
        print(f"{data + ': ' + name:34s} {hist['active_units'][-1]:>9d}/{D} {hist['rec'][-1]:11.4g} {hist['kl_seq'][-1]:11.4g}")

# %%
print(f"active units (of {D}) at the end of training, on the held-out set:")
for data, runs in (("synthetic", results), ("real", real)):
    print(f"  {data:9s}: " + ", ".join(f"{name} {hist['active_units'][-1]}" for name, (_, hist) in runs.items()))

# %% [markdown]
# ## 1 · Claim (1): a higher ELBO — $\Psi(s)\le s$
#
# **Proof sketch.** For $s\ge0$ both sides of $\sqrt{1+s^2}\le 1+s$ are positive, and squaring gives
# $1+s^2\le 1+2s+s^2 \iff 0\le 2s$. Hence $\Psi(s)\le s$, with equality only at $s=0$. Because the
# reconstruction term is unchanged, $\mathbb{E}_q[\log p_\beta] - \Psi(\mathrm{KL}) \ge \mathbb{E}_q[\log p_\beta] - \mathrm{KL}$: the
# objective is higher. The same algebra gives a sandwich: $\max(0, s-1)\le\Psi(s)\le\min(s, s^2/2)$, so
# **the "gain" $s - \Psi(s)$ is always less than 1 nat**, however large the KL.

# %%
# a dense grid: 0, 2 million log-spaced points over 1e-12 .. 1e12, and 1 million linear points on [0, 100]
s64 = torch.cat([torch.zeros(1, dtype=torch.float64), torch.logspace(-12, 12, 2_000_001, dtype=torch.float64),
                 torch.linspace(0, 100, 1_000_001, dtype=torch.float64)])
for dtype in (torch.float64, torch.float32):
    s = s64.to(dtype)
    viol = charbonnier(s) - s
    print(f"{str(dtype):14s} grid of {s.numel():,} points: max(Psi(s) - s) = {viol.max().item():.1e}, "
          f"violations = {(viol > 0).sum().item()}")
# the gain s - Psi(s) -> 1 from below; check it where float64 still resolves 1 - gain (s <= 1e6: 1 - gain >= 5e-7)
gain = (s64 - charbonnier(s64))[s64 <= 1e6]
print(f"gain s - Psi(s), s <= 1e6: min = {gain.min().item():.1f}, 1 - max = {(1 - gain.max()).item():.1e} > 0: "
      f"{bool(gain.max() < 1)}")
print("lower bound Psi(s) >= s - 1 holds on the grid:", bool((charbonnier(s64) >= s64 - 1).all()))

# %% [markdown] exercise="04.1" tags=["exercise"]
# **Exercise 1.** Prove $s - 1 \le \Psi(s) \le s^2/2$ for $s\ge 0$ and that $s - \Psi(s)\uparrow 1$ as $s\to\infty$.
# *Answer:* `answer =` the limit of $s - \Psi(s)$ as $s\to\infty$.

# %% [markdown] tags=["solution"]
# **Solution 1.** $\Psi(s) = s^2/(\sqrt{1+s^2}+1)\le s^2/2$ since the denominator is $\ge 2$. For the lower bound,
# $\sqrt{1+s^2}\ge s$, so $\Psi(s)\ge s-1$. Finally
# $s-\Psi(s) = 1 + s - \sqrt{1+s^2} = 1 - \dfrac{1}{s+\sqrt{1+s^2}}$, which increases to 1.

# %% tags=["solution"]
import lab.exercises

s_big = torch.tensor([1e3, 1e5], dtype=torch.float64)
print("s - Psi(s) at s = 1e3, 1e5:", (s_big - charbonnier(s_big)).tolist())
lab.exercises.check("04.1", 1.0)


# %% [markdown] quotes=["36"]
# ### The consequence on a batch
#
# Take the models trained with the standard KL and evaluate both objectives on their held-out sequences —
# the 256 synthetic validation sequences, and the 36 windows of the **real** test clips — with one
# posterior sample each, Gaussian constants included, in nats per sequence:

# %%
def elbo_parts(model, x):
    # one-sample ELBO per sequence with the standard KL and with Psi(KL), (B,) each, plus the posteriors
    torch.manual_seed(0)  # the one posterior sample per sequence
    with torch.no_grad():
        log_lik, mu, logvar = seq_vae_log_lik(model.eval(), x, SIGMA)
    kl_seq = kl_normal(mu, logvar).sum(dim=(1, 2))  # (B,) KL to N(0, I) per sequence
    return log_lik - kl_seq, log_lik - charbonnier(kl_seq), kl_seq, mu, logvar

batch = {"synthetic": elbo_parts(results["standard"][0], val), "real motion": elbo_parts(real["standard"][0], real_test)}

# %%
# NBVAL_IGNORE_OUTPUT
for data, (elbo_std, elbo_psi, kl_seq, _, _) in batch.items():
    print(f"{data:11s}: mean KL per sequence {kl_seq.mean():7.4g} nats | mean ELBO: standard {elbo_std.mean():8.4g}, "
          f"with Psi(KL) {elbo_psi.mean():8.4g} | relative gain {((elbo_psi - elbo_std).mean() / elbo_std.mean().abs()):.2%}")

# %%
for data, (elbo_std, elbo_psi, _, _, _) in batch.items():
    gain = elbo_psi - elbo_std
    print(f"{data:11s}: {len(gain)} sequences, gain ELBO_Psi - ELBO in [0, 1) for every one: "
          f"{bool(((gain >= 0) & (gain < 1)).all())};  gain > 0.9 (KL >> 1, so Psi(KL) ~ KL - 1): {bool((gain > 0.9).all())}")

# %% [markdown]
# So claim (1) holds, but the size is bounded by **one nat per sequence** (per application of $\Psi$):
# with realistic KLs of tens (synthetic) to hundreds (real motion) of nats, $\Psi(\mathrm{KL})\approx\mathrm{KL}-1$ and the "higher ELBO" is a constant shift.
# Whether it is still an ELBO — a lower bound on the log-likelihood of *some* model — is a separate
# question (notebook 04b).
#
# ## 2 · Claim (2): temporal dependencies
#
# Expanding the square as in Eq. 7, $\Psi(\sum_m\phi_m) = \sqrt{1+\sum_{m,n}\phi_m\phi_n}-1$: cross terms
# $\phi_m\phi_n$ between time steps appear, whereas $\sum_m\phi_m$ is separable. With $S = \sum_m\phi_m$,
#
# $$\frac{\partial\Psi(S)}{\partial\phi_m} = \Psi'(S)=\frac{S}{\sqrt{1+S^2}},\qquad
# \frac{\partial^2\Psi(S)}{\partial\phi_m\,\partial\phi_n} = \Psi''(S) = (1+S^2)^{-3/2} > 0 \quad\text{for all } m, n,$$
#
# while both derivatives of $\sum_m\phi_m$ are $1$ and $0$. The gradient on step $m$ depends on every
# other step $n$ — that is the coupling. We check it with autograd.

# %%
phi = torch.tensor([0.3, 1.2, 0.1, 2.0, 0.6, 0.8], dtype=torch.float64)  # per-step KLs, T = 6
S = phi.sum()
H_psi = torch.autograd.functional.hessian(lambda p: charbonnier(p.sum()), phi)
H_sum = torch.autograd.functional.hessian(lambda p: p.sum(), phi)
psi2 = (1 + S**2) ** -1.5
print(f"S = {S.item():.4f},  Psi''(S) = (1 + S^2)^(-3/2) = {psi2.item():.6f}")
print("Hessian of Psi(sum phi) w.r.t. phi (every entry):")
print(np.array2string(H_psi.numpy(), precision=6, suppress_small=True))
print("all entries equal Psi''(S)                 :", bool(torch.allclose(H_psi, psi2 * torch.ones(6, 6, dtype=torch.float64))))
print(f"max |entry| of the Hessian of sum phi       : {H_sum.abs().max().item():.1f}")

# %%
phi2 = torch.linspace(0, 5, 101, dtype=torch.float64)
grad_m = []
for v in phi2:
    p = phi.clone(); p[1] = v; p.requires_grad_(True)
    (g,) = torch.autograd.grad(charbonnier(p.sum()), p)
    grad_m.append(g[0].item())  # gradient on step m = 0 ...
grad_m = torch.tensor(grad_m)
for v in (0.0, 1.0, 5.0):
    print(f"phi_n = {v:.1f}:  dPsi/dphi_m = {grad_m[int(v * 20)].item():.4f}   d(sum)/dphi_m = 1.0000")
plt.figure(figsize=(5.5, 3.2))
plt.plot(phi2, grad_m, label=r"$\partial\Psi(\sum\phi)/\partial\phi_m$")
plt.plot(phi2, torch.ones_like(phi2), "k--", label=r"$\partial(\sum\phi)/\partial\phi_m$")
plt.xlabel(r"$\phi_n$ (KL at another time step)"); plt.ylabel("gradient on step m"); plt.legend()
plt.title("... depends on the other time steps"); plt.tight_layout(); plt.show()

# %% [markdown]
# In terms of the posterior means (unit variances, $\phi_m = \mu_m^2/2$) the Hessian of the loss is
# $\Psi''(S)\,\boldsymbol\mu\boldsymbol\mu^\top + \Psi'(S)\,I$ — off-diagonal, i.e. coupled across time
# (**Exercise 2** below). But look at *what kind* of coupling it is:
#
# - it goes only through the total $S$, so it is **permutation invariant**: shuffling the time steps
#   changes nothing, and step 1 is as coupled to step 100 as to step 2. There is no notion of
#   "neighbouring frames", unlike an AR or learned prior (VRNN/STCN);
# - it **fades fast**: $\Psi''(S)\sim S^{-3}$. At the KL per sequence our trained models reach
#   (tens of nats on the synthetic data, hundreds on real motion) the coupling is $10^{-4}$ or less of the diagonal term.

# %%
mu = torch.tensor([0.5, -1.0, 0.2, 1.5], dtype=torch.float64)
loss = lambda m: charbonnier((0.5 * m**2).sum())  # noqa: E731  Psi of the summed KL, unit variances
H_mu = torch.autograd.functional.hessian(loss, mu)
S_mu = (0.5 * mu**2).sum()
formula = (1 + S_mu**2) ** -1.5 * torch.outer(mu, mu) + charbonnier_grad(S_mu) * torch.eye(4, dtype=torch.float64)
print(f"Hessian w.r.t. mu matches Psi''(S) mu mu^T + Psi'(S) I: {bool(torch.allclose(H_mu, formula))};"
      f" off-diagonal (1,2) entry = {H_mu[0, 1].item():.4f}")
perm = torch.randperm(6, generator=gen)
print("Psi(sum phi) unchanged by shuffling time steps:", bool(charbonnier(phi[perm].sum()) == charbonnier(phi.sum())))
for S_val in (0.1, 1.0, 10.0, 30.0, 100.0):
    S_t = torch.tensor(S_val, dtype=torch.float64)
    print(f"S = {S_val:5.1f}: coupling Psi''(S) = {((1 + S_t**2) ** -1.5).item():.2e},  Psi'(S) = {charbonnier_grad(S_t).item():.4f}")

# %% [markdown] exercise="04.2" tags=["exercise"]
# **Exercise 2.** Derive $\Psi'(s)$, $\Psi''(s)$, and the Hessian of $\Psi(\tfrac12\sum_m\mu_m^2)$ w.r.t. $\boldsymbol\mu$.
# *Answer:* `answer = (dpsi, d2psi)`, two functions of a float64 tensor `s`.

# %% [markdown] tags=["solution"]
# **Solution 2.** $\Psi'(s) = \dfrac{s}{\sqrt{1+s^2}}$, $\Psi''(s) = \dfrac{\sqrt{1+s^2} - s^2/\sqrt{1+s^2}}{1+s^2} = (1+s^2)^{-3/2}$.
# With $S = \frac12\sum\mu_m^2$, $\partial S/\partial\mu_m = \mu_m$, so $\partial_m\Psi = \Psi'(S)\mu_m$ and
# $\partial_n\partial_m\Psi = \Psi''(S)\mu_m\mu_n + \Psi'(S)\delta_{mn}$.

# %% tags=["solution"]
import lab.exercises

dpsi = lambda s: s / torch.sqrt(1 + s**2)
d2psi = lambda s: (1 + s**2) ** -1.5
lab.exercises.check("04.2", (dpsi, d2psi))

# %% [markdown]
# ## 3 · Claim (3): no posterior collapse
#
# **The sign of the gradient.** The paper prints $\Psi'(s) = -s/\sqrt{1+s^2}$. That is a typo: $\Psi$ is
# increasing on $s\ge0$, so $\Psi'(s) = +s/\sqrt{1+s^2}\in[0,1)$. (With the printed sign, gradient descent on
# the loss would *increase* the KL.) Autograd and finite differences agree:

# %%
s = torch.linspace(0, 10, 100_001, dtype=torch.float64).requires_grad_(True)
(g_auto,) = torch.autograd.grad(charbonnier(s).sum(), s)
s = s.detach()
h = 1e-6
g_fd = (charbonnier(s + h) - charbonnier(s - h)) / (2 * h)
print(f"max |autograd - s/sqrt(1+s^2)|        : {(g_auto - charbonnier_grad(s)).abs().max().item():.1e}")
print(f"max |finite difference - s/sqrt(1+s^2)|: {(g_fd[1:] - charbonnier_grad(s[1:])).abs().max().item():.1e}")
one = torch.tensor(1.0, dtype=torch.float64)
print(f"at s = 1: finite difference {((charbonnier(one + h) - charbonnier(one - h)) / (2 * h)).item():+.4f}, "
      f"paper's formula {(-one / torch.sqrt(1 + one**2)).item():+.4f}, ours {charbonnier_grad(one).item():+.4f}")
print("Psi'(s) in (0, 1) for all s > 0:", bool(((g_auto[1:] > 0) & (g_auto[1:] < 1)).all()))

# %% [markdown]
# **Why it could help.** The KL gradient of the whole encoder is scaled by the *effective KL weight*
# $\lambda_{KL}\,\Psi'(\mathrm{KL})$: $\approx\mathrm{KL}$ when the KL is small, $\approx1$ when it is large. Near collapse
# ($\mathrm{KL}\to0$) the pressure towards the prior vanishes — like KL annealing or free bits, but automatic.
#
# **The catch.** In Eq. 7 $\Psi$ sees the KL *summed over the sequence* (and over dimensions). That sum is
# small only once nearly *every* unit has collapsed. Individual units can collapse while the
# sequence KL is large and $\Psi'\approx1$.

# %%
s = torch.logspace(-3, 3, 400)
plt.figure(figsize=(5.5, 3.2))
plt.semilogx(s, charbonnier_grad(s), label=r"effective KL weight $\Psi'(s)$")
plt.semilogx(s, torch.ones_like(s), "k--", label="standard KL")
plt.axvline(results["standard"][1]["kl_seq"][-1], color="C3", ls=":", label="KL per sequence, trained (synthetic)")
plt.axvline(real["standard"][1]["kl_seq"][-1], color="C4", ls="-.", label="KL per sequence, trained (real motion)")
plt.xlabel("KL the penalty sees (nats)"); plt.legend(fontsize=8); plt.tight_layout(); plt.show()

# %% [markdown]
# ### The experiment: active units and KL per dimension during training
#
# A latent unit $d$ is *active* if its posterior mean varies with the data,
# $A_d = \operatorname{Var}_{x}\big(\mathbb{E}_{q}[z_d]\big) > 10^{-2}$ (Burda et al. 2016; `lab.losses.kl.active_units`; each
# (sequence, frame) counts as one sample). A collapsed unit has $q(z_d\mid\cdot) = \mathcal{N}(0,1)$ everywhere:
# $A_d = 0$ and zero KL.

# %%
CURVE_STYLE = {"standard": dict(ls="-", marker="o", ms=3, lw=1.5),
               "charbonnier_sequence": dict(ls="--", marker="o", ms=3, lw=1.5),
               "charbonnier_mean": dict(ls=":", marker="s", ms=4, lw=2.5, zorder=3),
               "standard, lam=1/(T'D)": dict(ls="-", lw=7, alpha=0.35, zorder=1)}
fig, ax = plt.subplots(2, 2, figsize=(11, 6.4), sharex=True)
for row, (data, runs) in enumerate((("synthetic", results), ("real motion", real))):
    for name, (_, hist) in runs.items():
        st = CURVE_STYLE.get(name, {})  # curves that coincide: a wide pale band under dashed/dotted lines
        ax[row, 0].plot(hist["step"], hist["active_units"], label=name, **st)
        ax[row, 1].plot(hist["step"], hist["kl_seq"], label=name, **{k: v for k, v in st.items() if k not in ("marker", "ms")})
    ax[row, 0].set_ylabel(f"{data}: active units (of {D})"); ax[row, 0].set_ylim(-0.5, D + 0.5)
    ax[row, 1].set_ylabel(f"{data}: KL per sequence (nats)"); ax[row, 1].set_yscale("log")
    ax[row, 0].legend(fontsize=8)
for a in ax[1]:
    a.set_xlabel("training step")
plt.tight_layout(); plt.show()

# %%
fig, ax = plt.subplots(2, 4, figsize=(14, 6), sharey=True, sharex=True)
for row, runs in enumerate((results, real)):
    for a, (name, (_, hist)) in zip(ax[row], runs.items()):
        img = np.stack(hist["kl_per_dim"]).T  # (D, evaluations)
        im = a.imshow(np.log10(img + 1e-4), aspect="auto", origin="lower", vmin=-4, vmax=1,
                      extent=[0, hist["step"][-1], -0.5, D - 0.5], cmap="viridis")
        a.set_title(("synthetic: " if row == 0 else "real motion: ") + name, fontsize=9)
    ax[row, 0].set_ylabel("latent dimension"); ax[row, 0].set_yticks(range(0, D, 3))
ax[1, 3].axis("off")
for a in ax[1, :3]:
    a.set_xlabel("training step")
fig.colorbar(im, ax=ax, label="log10 KL per dim per frame")
plt.show()

# %%
# NBVAL_IGNORE_OUTPUT
# final KL per latent dimension per frame (nats); training numbers, not compared by nbval
for data, runs in (("synthetic", results), ("real", real)):
    for name in ("standard", "charbonnier_mean"):
        print(f"{data + ', ' + name:26s}:", " ".join(f"{v:.2f}" for v in runs[name][1]["kl_per_dim"][-1]))

# %%
au = {name: hist["active_units"][-1] for name, (_, hist) in results.items()}
print("synthetic: Eq. 7 (charbonnier_sequence) keeps more units than standard :", au["charbonnier_sequence"] > au["standard"])
print("synthetic: later code (charbonnier_mean) keeps more units than standard:", au["charbonnier_mean"] > au["standard"])
print("synthetic: the averaged KL without Psi does the same                   :", au["standard, lam=1/(T'D)"] > au["standard"])
print("real motion: every unit stays active in every run                      :",
      all(hist["active_units"][-1] == D for _, hist in real.values()))
for data, runs in (("synthetic", results), ("real motion", real)):
    late = torch.tensor(runs["standard"][1]["step"]) >= 100  # once the KL per sequence is >> 1 nat
    k_std, k_seq = (torch.tensor(runs[m][1]["kl_seq"])[late] for m in ("standard", "charbonnier_sequence"))
    print(f"{data}: from step 100 on, Eq. 7's KL per sequence is within 1% of the standard run's at every evaluation:",
          bool(((k_seq - k_std).abs() / k_std < 0.01).all()))

# %% [markdown]
# **Reading the result.** On the synthetic data, the standard KL collapses all but about one unit (the
# others sit at $\mathcal{N}(0,1)$). **Eq. 7 as printed changes nothing**: its $\Psi$ sees a KL per sequence of
# tens of nats, where $\Psi'\approx 1$ and $\Psi(\mathrm{KL})\approx\mathrm{KL}-1$ — the same gradients, the same
# collapse, and after the first ~100 steps the same training curve (early on, while the KL per sequence is
# only a few nats, $\Psi'$ is noticeably below 1 and the two runs drift apart a little). The later code's `charbonnier_mean` keeps every unit active, but the control run shows why:
# averaging over $T'\cdot D = 496$ elements scales the KL weight by $1/496$, and the Charbonnier on top adds
# little. That is a (much) smaller $\lambda_{KL}$, not a new prior — with the side effect that the posteriors
# drift far from $\mathcal{N}(0,I)$ (KL per sequence in the hundreds of nats), which matters because the paper
# samples from the posterior at test time.
#
# On the **real motion** windows nothing collapses under any of the three terms: the decoder must explain
# 135 channels of a motion it cannot fully predict, so every latent unit is worth its KL, and the KL per
# sequence is in the hundreds of nats — deep in the regime where Eq. 7 is the standard KL minus one nat.
# Whether Eq. 7 "avoids posterior collapse" cannot be seen here: where collapse happens (synthetic) it does
# not prevent it, and where it does not happen (real motion) there is nothing to prevent. The effective
# per-element KL weights, relative to the standard KL, at the end of training:

# %%
for data, runs, n_el in (("synthetic", results, T_pred * D), ("real motion", real, (T_real - 1) * D)):
    for name in ("charbonnier_sequence", "charbonnier_mean"):
        kl_s = torch.tensor(runs[name][1]["kl_seq"][-1])  # KL per sequence, summed over T' D elements
        w = charbonnier_grad(kl_s) if name == "charbonnier_sequence" else charbonnier_grad(kl_s / n_el) / n_el
        print(f"{data:11s} {name:22s}: effective KL weight per element ~ {w.item():.1g} x standard")

# %% [markdown]
# **The same question on the lab's real model.** The stored KL regime study (notebook 07, Section 8;
# `results/kl_study.md`, written by `python -m lab experiments`) trained the paper's C-αRes-GRU on the CMU
# corpus with $\Psi$(KL) and with the plain KL, three seeds each, at $\lambda_{KL}$ = 1, 100 and 1000 (Eq. 7)
# and in the per-element form. Below: the KL each ends with on the test clips, and $\Psi'$ at the KL $\Psi$ is
# applied to (1: $\Psi$ and the KL push alike):

# %%
from lab.runs import experiments as E

study = E.load_kl_study()
for r, row in study["models"].items():
    S = row["summary"]
    grad = S["psi_grad_sequence" if study["regimes"][r]["reduction"] == "sum" else "psi_grad_element"]
    au = S["active_fraction"]["mean"]
    print(f"{row['description']:38s} KL {S['kl']['mean']:7.1f} nats/window  Psi' {grad['mean']:.3f}  active units {au:.2f}")

# %% [markdown] quotes=["61.9", "0.997", "0.6", "0.487", "0.07", "0.234", "0.85", "0.21"]
# Where Ψ′ is 1 the two terms train the same model: at λ_KL = 1 the KL is 61.9 nats per window, Ψ′
# 0.997, and both keep 0.85–0.89 of the units active within the seeds' spread. Where Ψ′ falls, they
# part. At λ_KL = 100 the plain KL collapses the posterior in every seed (a KL below a thousandth of a
# nat, no active unit), while Ψ(KL) settles where its gradient has halved (0.6 nats, Ψ′ 0.487) and
# keeps a unit or three active (0.07 of the units); at λ_KL = 1000 both collapse. In the per-element
# form Ψ′ is 0.234 and Ψ(KL) keeps 0.85 of the units, where the plain per-element KL collapses in
# two of three seeds (0.21 on average). So claim (3) holds where the KL that Ψ sees is small — a
# large λ_KL, or the later code's per-element average — and cannot show at the paper's λ_KL = 1 on
# this data, where nothing collapses to begin with.

# %% [markdown]
# ## 4 · Claim (4): low cost
#
# $\Psi$ is one scalar function applied to $B$ numbers (one per sequence) after the usual KL; a
# learned prior (VRNN/STCN) needs a prior network forward pass and a Gaussian-to-Gaussian KL.
# Timings (forward + backward, $B=256$, $T=64$, $D=32$; they vary by machine):

# %%
B, T, Dt = 256, 64, 32
print(f"Psi is evaluated on B = {B} scalars; the KL itself on B*T*D = {B * T * Dt:,} elements")

# %%
mu_t = torch.randn(B, T, Dt, requires_grad=True)
logvar_t = (0.1 * torch.randn(B, T, Dt)).requires_grad_(True)
prior_net = torch.nn.GRU(Dt, 64, batch_first=True)  # a VRNN/STCN-style learned prior p(z_t | past)
prior_head = torch.nn.Linear(64, 2 * Dt)

def learned_prior_kl():
    h, _ = prior_net(torch.cat([torch.zeros(B, 1, Dt), mu_t[:, :-1]], 1))
    pm, plv = prior_head(h).chunk(2, -1)
    kl = 0.5 * (plv - logvar_t + (logvar_t.exp() + (mu_t - pm) ** 2) / plv.exp() - 1)
    return kl.sum((1, 2)).mean()

def bench(fn, reps=30, warmup=3):
    # median wall time of forward + backward, in ms (the first calls pay for allocation, so they are skipped)
    times = []
    for _ in range(warmup + reps):
        t0 = time.perf_counter(); fn().backward(); times.append(time.perf_counter() - t0)
    return 1e3 * sorted(times[warmup:])[reps // 2]


# %%
# NBVAL_IGNORE_OUTPUT
fns = {m: (lambda m=m: kl_loss(mu_t, logvar_t, m)) for m in PAPER_KL_MODES} | {"learned prior (GRU)": learned_prior_kl}
t_ms = {name: bench(fn) for name, fn in fns.items()}
for name, t in t_ms.items():
    print(f"{name:22s}: {t:7.2f} ms  ({t / t_ms['standard']:5.2f} x standard)")

# %% [markdown]
# ## What next
#
# Notebook **04b** asks what the term *is*: whether $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ is the KL to any prior
# (so whether "a higher ELBO" means a better model), how Eq. 7 differs from the later code's
# averaged form, and how $\lambda_{KL}$ and $\Psi$ move the optimum of a 1-D toy VAE. Its summary covers
# both notebooks.

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can compute Ψ(s) without cancellation and prove s - 1 ≤ Ψ(s) ≤ min(s, s²/2)
# - [ ] I can state which of Proposition 1's four claims hold on the numbers, and by how much
# - [ ] I can read the collapse experiment: which runs keep their latent units, and why
# - [ ] I know that Ψ's gradient is within 1 of the standard KL's once the KL is tens of nats
