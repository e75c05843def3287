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
# # 04b · The Charbonnier KL, critically: a KL to which prior? Eq. 7 against the later code
#
# Notebook 04 checked Proposition 1's four claims about
# $D_{KL}(q\,\|\,p) := \Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$, $\Psi(s) = \sqrt{1+s^2}-1$ (Eq. 5). This notebook asks what
# the term *is*: is it the KL to any prior at all, and so is the paper's objective still an ELBO? And
# does it matter that the first author's later code applies $\Psi$ to the batch- and
# dimension-*averaged* KL instead of Eq. 7's per-sequence sum? Last, a 1-D toy VAE to move by hand.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - show that Ψ(KL(q || N(0, I))) is not a KL to any fixed prior (the heat equation)
# - say what bound the paper's objective is in its predictive setting
# - tell Eq. 7 (Ψ of the per-sequence KL) from the later code's Ψ of the averaged KL, and their scales
# - move the optimum of a 1-D toy VAE with λ_KL, with and without Ψ
#
# **Prerequisites.** 03 and 04.
#
# **Time.** about 30 min on a 2-core laptop (executing the notebook: 30 s, measured).

# %%

import matplotlib.pyplot as plt
import numpy as np
import torch
from ipywidgets import FloatSlider, interact

from lab.data import load_split
from lab.lessons.toy import (
    AR1SSM,
    LinearGaussian,
    gaussian_kl,
    motion_windows,
    seq_vae_log_lik,
    toy_vae_objective,
    toy_vae_optimum,
    train_seq_vae,
)
from lab.losses.kl import PAPER_KL_MODES, charbonnier, charbonnier_grad, kl_loss, kl_normal
from lab.train import prepare_clips
from lab.utils import seed_everything

torch.set_num_threads(1)
gen = seed_everything(0)

# %% [markdown]
# **Setup.** Section 2 needs the posteriors of notebook 04's real-motion sequence VAE trained with the
# standard KL on its real test windows. The cell retrains it exactly as notebook 04 does (same
# windows, z-scoring, seed and 400 steps, so the same model; about half a minute) and takes one
# posterior per held-out window.

# %%
# NBVAL_IGNORE_OUTPUT
# training results: the last digits may differ across CPUs, so nbval does not compare this output
T_real, D, SIGMA = 24, 16, 0.5  # window length, latent dims, decoder sigma: as in notebook 04
real_train = motion_windows(prepare_clips(load_split("train")), T_real, stride=2)
real_test = motion_windows(prepare_clips(load_split("test"), mirror=False), T_real, stride=2)
feat_mean = real_train.flatten(0, 1).mean(0)
feat_std = real_train.flatten(0, 1).std(0).clamp_min(1e-2)
real_train, real_test = (real_train - feat_mean) / feat_std, (real_test - feat_mean) / feat_std
model, hist = train_seq_vae(real_train, real_test, "standard", steps=400, z_dim=D, obs_sigma=SIGMA, eval_every=20, seed=0)
torch.manual_seed(0)  # the one posterior sample per window, as in notebook 04
with torch.no_grad():
    _, mu_b, logvar_b = seq_vae_log_lik(model.eval(), real_test, SIGMA)
print(f"real motion, standard KL: {hist['active_units'][-1]}/{D} active units, "
      f"KL {hist['kl_seq'][-1]:.4g} nats per held-out window")


# %% [markdown]
# ## 1 · Critically: is $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ a KL to *some* prior?
#
# Eq. 5 *defines* $D_{KL}(q\,\|\,p) := \Psi(D_{KL}(q\,\|\,\mathcal{N}))$ and calls $p$ an implicit prior. For the ELBO
# argument of notebook 03 to apply, there must be **one** prior $p$ (allowed to depend on the past
# $\mathbf{X}_{1:i-1}$, but not on the posterior $q$) with this KL for every posterior the encoder produces.
#
# Write $g = \log\mathcal{N}(\cdot;0,1) - \log p$. Then $D_{KL}(q\|p) = D_{KL}(q\|\mathcal{N}) + \mathbb{E}_q[g]$, so we would need
# $\mathbb{E}_q[g] = \Psi(K) - K$ for every $q$, with $K = D_{KL}(q\|\mathcal{N})$. For 1-D Gaussians
# $q = \mathcal{N}(\mu, v)$, $u(\mu, v) = \mathbb{E}_{\mathcal{N}(\mu,v)}[g]$ is a Gaussian smoothing of $g$ and therefore solves the
# **heat equation** $\partial_v u = \tfrac12\partial_\mu^2 u$ (**Exercise 3**). So
# $h(\mu, v) = \Psi(K(\mu,v)) - K(\mu,v)$ must satisfy it too. At $q = \mathcal{N}(0,1)$: $K=0$, $\partial_v K = 0$,
# $\partial^2_\mu K = 1$, $\Psi'(0) = 0$, so $\partial_v h = 0$ but $\tfrac12\partial^2_\mu h = -\tfrac12$.
# As a control, a genuine prior $p=\mathcal{N}(0, 2)$ gives residual $0$:

# %%
def heat_residual(h, mu0, v0):
    # d/dv h - 1/2 d^2/dmu^2 h, by autograd in float64
    mu = torch.tensor(mu0, dtype=torch.float64, requires_grad=True)
    v = torch.tensor(v0, dtype=torch.float64, requires_grad=True)
    dmu, dv = torch.autograd.grad(h(mu, v), (mu, v), create_graph=True)
    (dmumu,) = torch.autograd.grad(dmu, mu)
    return (dv - 0.5 * dmumu).item()

def h_charbonnier(mu, v):  # Psi(K) - K, what E_q[g] would have to be
    K = kl_normal(mu, torch.log(v))
    return charbonnier(K) - K

def h_real_prior(mu, v):  # KL(q || N(0, 2)) - KL(q || N(0, 1)): a genuine prior
    return 0.5 * (v / 2 + mu**2 / 2 - 1 - torch.log(v / 2)) - kl_normal(mu, torch.log(v))

print(f"{'q = N(mu, v)':>14s} | {'residual, Psi(K) - K':>21s} | {'residual, prior N(0,2)':>22s}")
for mu0, v0 in [(0.0, 1.0), (0.5, 1.0), (1.0, 0.5), (2.0, 0.2), (0.3, 3.0)]:
    r_psi, r_prior = (round(heat_residual(h, mu0, v0), 3) + 0.0 for h in (h_charbonnier, h_real_prior))  # + 0.0: no -0.000
    print(f"{f'({mu0}, {v0})':>14s} | {r_psi:21.3f} | {r_prior:22.3f}")

# %% [markdown]
# The residual is not zero, so **no fixed prior reproduces Eq. 5 for all Gaussian posteriors**, not even
# in one dimension. The "prior" would have to change with $q$ itself, i.e. with the data and the encoder
# weights. Then $\mathbb{E}_q[\log p_\beta] - \Psi(\mathrm{KL})$ is still a lower bound on $\log\int p_\beta(\mathbf{x}\mid\mathbf{Z})\,p_q(\mathbf{Z})\,d\mathbf{Z}$
# for each $q$ separately (some prior $p_q$ with $D_{KL}(q\,\|\,p_q) = \Psi(\mathrm{KL})$ exists: slide $p$ from $q$, KL $0$, to $\mathcal{N}(0,I)$,
# KL $\ge\Psi(\mathrm{KL})$), but for a *different* model per data point — so "a higher ELBO" (claim 1) does
# not mean a better model of the data.
#
# In the paper's predictive setting (notebook 03: $q$ does not see $x_i$, and at test time $\mathbf{Z}$ is drawn from $q$),
# there is an even simpler view: take the prior to be $q$ itself. The KL is then $0$, and
# $\mathbb{E}_q[\log p_\beta]\le\log\int p_\beta(x_i\mid\mathbf{Z})\,q(\mathbf{Z})\,d\mathbf{Z}$ is a valid bound on the log-likelihood of
# exactly the test-time generator. Any KL term, standard or $\Psi$, only *loosens* it — it is a regulariser
# on the encoder's noise, and $\Psi$ makes it a weaker one. On the toy model of notebook 03, with a fixed
# predictive $q$:

# %%
ssm = AR1SSM(a=0.9, q=0.2, c=1.0, r=0.3)
z_seq, x_seq = ssm.sample(20, gen)
step = ssm.step_model(x_seq, 12)
q_mean, q_cov = step.posterior(step.marginal()[0])  # the best x_i-independent q (notebook 03, Exercise 3)
n = q_mean.shape[0]
K = gaussian_kl(q_mean, q_cov, torch.zeros(n, dtype=torch.float64), torch.eye(n, dtype=torch.float64))
test_model = LinearGaussian(q_mean, q_cov, step.H, step.R)  # the generator actually used at test time: Z ~ q
xs = step.marginal()[0] + step.marginal()[1].sqrt() * torch.randn(500, 1, generator=gen, dtype=torch.float64)
avg = lambda f: sum(f(xd) for xd in xs) / len(xs)  # noqa: E731
log_p_test = avg(lambda xd: test_model.log_marginal(xd).item())
rec = avg(lambda xd: step.expected_log_lik(xd, q_mean, q_cov).item())

# %%
psi_K = charbonnier(K).item()
print(f"KL(q || N(0, I)) = {K.item():.2f},  Psi(KL) = {psi_K:.2f}   (averages over {len(xs)} draws of x_i)")
print(f"log p_test(x_i) = log E_q p(x_i | Z)    : {log_p_test:6.2f}")
print(f"E_q log p(x_i | Z)  (prior := q, KL = 0): {rec:6.2f}")
print(f"E_q log p - Psi(KL)                     : {rec - psi_K:6.2f}")
print(f"E_q log p - KL       (prior N(0, I))    : {rec - K.item():6.2f}")
print("ordered as claimed (each line below the one above):", log_p_test >= rec >= rec - psi_K >= rec - K.item())

# %% [markdown] exercise="04.3" tags=["exercise"]
# **Exercise 3.** Show that $u(\mu, v) = \int g(z)\,\mathcal{N}(z;\mu,v)\,dz$ satisfies $\partial_v u = \frac12\partial^2_\mu u$.
# *Answer:* `answer = lambda mu, v: ...`, $u(\mu, v)$ for $g(z) = z^4$.

# %% [markdown] tags=["solution"]
# **Solution 3.** The Gaussian kernel does: $\partial_v\mathcal{N}(z;\mu,v) = \mathcal{N}\cdot\left(\frac{(z-\mu)^2}{2v^2} - \frac1{2v}\right)$ and
# $\partial^2_\mu\mathcal{N} = \mathcal{N}\cdot\left(\frac{(z-\mu)^2}{v^2} - \frac1v\right)$, so $\partial_v\mathcal{N} = \frac12\partial^2_\mu\mathcal{N}$. Differentiate under
# the integral (fine for $g$ of at most polynomial growth, e.g. the log-ratio of two Gaussians).

# %% tags=["solution"]
import lab.exercises

u4 = lambda mu, v: mu**4 + 6 * mu**2 * v + 3 * v**2  # E[z^4], z ~ N(mu, v)
lab.exercises.check("04.3", u4)

# %% [markdown]
# ## 2 · Eq. 7 (per sequence, summed) versus the later code (batch- and dimension-averaged)
#
# The first author's later code (GAMMA, Zhang & Tang 2022) computes
# `loss_kld = 0.5 * torch.mean(-1 - logvar + mu.pow(2) + logvar.exp())` and then, with `robust_kld`,
# `loss_kld = torch.sqrt(1 + loss_kld**2) - 1`: $\Psi$ of the KL **averaged over batch, time and
# dimensions**. Eq. 7 applies $\Psi$ to the KL **summed over time** (and dimensions), per sequence. These
# are different functions of the posteriors, on different scales, with different gradients. On the
# real test batch of the standard-KL model (the setup cell above; notebook 04's Section 1):

# %%
kl_el = kl_normal(mu_b, logvar_b)  # (B, T', D), real test windows, from the setup cell
Bv, Tv, Dv = kl_el.shape
S_b, kbar = kl_el.sum(dim=(1, 2)), kl_el.mean()  # KL per sequence (B,), mean KL per element
loss = {mode: kl_loss(mu_b, logvar_b, mode) for mode in PAPER_KL_MODES}
print(f"B = {Bv} sequences, T' D = {Tv} x {Dv} = {Tv * Dv} KL elements per sequence")

# %%
# NBVAL_IGNORE_OUTPUT
# values from a trained model (last digits may differ across CPUs); the checks below are compared
for mode, v in loss.items():
    print(f"kl_loss(mode={mode!r:24s}) = {v.item():10.4g}")
print(f"mean KL per element k = {kbar.item():.3g};  Psi(k) * T'D = {(charbonnier(kbar) * Tv * Dv).item():.4g}"
      f" vs mean_b Psi(S_b) = {charbonnier(S_b).mean().item():.4g}")
# d loss / d KL_{b,t,d}: 1/B (standard), Psi'(S_b)/B (Eq. 7), Psi'(k)/(B T' D) (mean); relative to standard:
print(f"per-element KL weight vs standard: Eq. 7 {charbonnier_grad(S_b).mean().item():.4f}, "
      f"later code {(charbonnier_grad(kbar) / (Tv * Dv)).item():.2g} (= 1/{(Tv * Dv / charbonnier_grad(kbar)).item():.0f})")

# %%
std, eq7, later = (loss[m].item() for m in PAPER_KL_MODES)
print("Eq. 7 lies within 1 nat below the standard KL (standard - 1 <= Eq. 7 <= standard):", std - 1 <= eq7 <= std)
print("the later code's value is below the standard KL / (T'D), the per-element scale     :", later < std / (Tv * Dv))
print("rescaling the later code by T'D does not give Eq. 7 (they differ by > 10%)        :",
      abs(later * Tv * Dv - eq7) > 0.1 * eq7)
print("Eq. 7's per-element KL weight is > 100 x the later code's                         :",
      bool(charbonnier_grad(S_b).mean() > 100 * charbonnier_grad(kbar) / (Tv * Dv)))

# %%
k = torch.logspace(-4, 1, 300, dtype=torch.float64)  # KL per element, same for every element
N = Tv * Dv
fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
ax[0].loglog(k, N * k, "k--", label=r"standard $\sum_{t,d}$KL")
ax[0].loglog(k, charbonnier(N * k), label=r"Eq. 7: $\Psi(\sum_{t,d}$KL$)$")
ax[0].loglog(k, charbonnier(k), label=r"later code: $\Psi(\mathrm{mean}$ KL$)$")
ax[0].set_xlabel("KL per element (nats)"); ax[0].set_ylabel("loss value"); ax[0].legend(fontsize=8)
ax[1].loglog(k, torch.ones_like(k), "k--", label="standard")
ax[1].loglog(k, charbonnier_grad(N * k), label="Eq. 7")
ax[1].loglog(k, charbonnier_grad(k) / N, label="later code")
ax[1].axvline(kbar.item(), color="C3", ls=":", label="trained model")
ax[1].set_xlabel("KL per element (nats)"); ax[1].set_ylabel("gradient weight per element"); ax[1].legend(fontsize=8)
fig.suptitle(f"T'D = {N} elements per sequence"); plt.tight_layout(); plt.show()

# %% [markdown]
# Eq. 7 only departs from the standard KL below a KL of about one nat *per sequence*
# ($\approx 1/(T'D)$ per element); the averaged form departs below one nat *per element* and its gradient
# is always at least $T'D$ times weaker. In notebook 04's Section 3 only the averaged form changed the outcome
# (no collapse on the synthetic data), and the control run showed that its $1/(T'D)$ scale, not $\Psi$, did it.
# Note that Eq. 7 as written in the paper has $\Psi$ of the KL of *one* sequence (and one stream); a
# re-implementation that follows the paper and one that follows the later code are different models.
#
# ## 3 · Interactive: $\Psi$, and how $\lambda_{KL}$ moves the optimum of a 1-D toy VAE
#
# One data point $x$, posterior $q = \mathcal{N}(\mu, v)$, decoder $x\sim\mathcal{N}(z,\sigma^2)$, loss
# $\frac{(x-\mu)^2+v}{2\sigma^2} + \lambda_{KL}\,R(\mathrm{KL})$ with $R(s)=s$ or $R=\Psi$
# (`lab.lessons.toy.toy_vae_objective`). With the standard KL the optimum is $\mu^\star = x/(1+\lambda\sigma^2)$,
# $v^\star = \lambda\sigma^2/(1+\lambda\sigma^2)$ (**Exercise 4**). With $\Psi$ it is the standard optimum at the *effective*
# weight $w = \lambda\Psi'(\mathrm{KL}(w))$ (`lab.lessons.toy.toy_vae_optimum`). Static picture first, then sliders.

# %%
x0, sig0 = 2.0, 1.0
for lam in (0.1, 1.0, 10.0, 100.0):
    (ms, vs), (mc, vc) = toy_vae_optimum(x0, sig0, lam, "standard"), toy_vae_optimum(x0, sig0, lam, "charbonnier")
    print(f"lambda = {lam:5.1f}: standard mu* = {ms:.3f}, v* = {vs:.3f} | Charbonnier mu* = {mc:.3f}, v* = {vc:.3f},"
          f" effective weight {(x0 / mc - 1) / sig0**2:.3g}")
lams = np.logspace(-2, 2, 200)
opt = {kind: np.array([toy_vae_optimum(x0, sig0, lam, kind) for lam in lams]) for kind in ("standard", "charbonnier")}
fig, ax = plt.subplots(1, 2, figsize=(11, 3.2))
for kind, o in opt.items():
    ax[0].semilogx(lams, o[:, 0], label=kind); ax[1].semilogx(lams, o[:, 1], label=kind)
ax[0].set_ylabel(r"$\mu^\star$ (0 = prior, x = data)"); ax[1].set_ylabel(r"$v^\star$ (1 = prior)")
for a in ax:
    a.set_xlabel(r"$\lambda_{KL}$"); a.legend()
fig.suptitle(f"1-D toy VAE optimum, x = {x0}, sigma = {sig0}"); plt.tight_layout(); plt.show()


# %%
# NBVAL_IGNORE_OUTPUT
@interact(s_max=FloatSlider(value=5.0, min=0.5, max=50.0, step=0.5, description="s max"))
def show_psi(s_max):
    s = torch.linspace(0, s_max, 400)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3))
    ax[0].plot(s, charbonnier(s), label=r"$\Psi(s)$"); ax[0].plot(s, s, "k--", label="s")
    ax[0].legend(); ax[0].set_xlabel("s")
    ax[1].plot(s, s - charbonnier(s)); ax[1].axhline(1, color="k", ls=":")
    ax[1].set_xlabel("s"); ax[1].set_title(r"gain $s - \Psi(s)$ (< 1)")
    plt.tight_layout(); plt.show()


# %%
# NBVAL_IGNORE_OUTPUT
@interact(lam=FloatSlider(value=1.0, min=0.05, max=20.0, step=0.05, description="lambda_KL"),
          x=FloatSlider(value=2.0, min=0.0, max=5.0, step=0.1, description="x"),
          sigma=FloatSlider(value=1.0, min=0.2, max=3.0, step=0.1, description="sigma"))
def show_toy(lam, x, sigma):
    mu, lv = np.meshgrid(np.linspace(-1, 5, 200), np.linspace(-5, 2, 200))
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for a, kind in zip(ax, ("standard", "charbonnier")):
        f = toy_vae_objective(mu, lv, x, sigma, lam, kind)
        a.contour(mu, lv, np.log(f - f.min() + 1e-3), levels=20)
        m_opt, v_opt = toy_vae_optimum(x, sigma, lam, kind)
        a.plot(m_opt, np.log(v_opt), "r*", ms=14, label=f"optimum mu={m_opt:.2f}, v={v_opt:.2f}")
        a.plot(0, 0, "ko", label="prior N(0,1)"); a.plot(x, lv.min(), "kv", label="data x")
        a.set_title(kind); a.set_xlabel("mu"); a.legend(fontsize=8)
    ax[0].set_ylabel("log v")
    plt.tight_layout(); plt.show()


# %% [markdown] exercise="04.4" tags=["exercise"]
# **Exercise 4.** Derive the optimum of the standard-KL toy objective, and show that with $\Psi$ the
# stationarity conditions are those of the standard objective with $\lambda$ replaced by $\lambda\Psi'(\mathrm{KL})$.
# What happens to the effective weight as $\lambda\to\infty$?
# *Answer:* `answer = lambda x, sigma2, lam: (mu_star, v_star)`, the optimum for the standard KL.

# %% [markdown] tags=["solution"]
# **Solution 4.** $\partial_\mu$: $-(x-\mu)/\sigma^2 + \lambda\mu = 0\Rightarrow\mu^\star = x/(1+\lambda\sigma^2)$.
# $\partial_v$: $1/(2\sigma^2) + \frac\lambda2(1 - 1/v) = 0\Rightarrow v^\star = \lambda\sigma^2/(1+\lambda\sigma^2)$.
# With $\Psi$, the chain rule multiplies $\nabla\mathrm{KL}$ by $\Psi'(\mathrm{KL})$, so the same equations hold with
# $w = \lambda\Psi'(\mathrm{KL})$. As $\lambda\to\infty$ the optimum approaches the prior, $\mathrm{KL}\to0$ and
# $\Psi'(\mathrm{KL})\approx\mathrm{KL}$. For large $w$, $\mu^\star\approx x/(w\sigma^2)$ and $1-v^\star\approx 1/(w\sigma^2)$; with
# $v - 1 - \log v\approx\tfrac12(1-v)^2$ this gives $\mathrm{KL}\approx\frac{x^2+1/2}{2w^2\sigma^4}$, so
# $w\approx\lambda\,\frac{x^2+1/2}{2w^2\sigma^4}$, i.e. $w\approx\big(\lambda(x^2+\tfrac12)/2\sigma^4\big)^{1/3}$: the effective weight grows like
# $\lambda^{1/3}$ instead of $\lambda$ — the penalty never quite pulls the posterior onto the prior (at $\lambda=100$,
# $x=2$, $\sigma=1$ this gives $225^{1/3}\approx 6.1$, against the exact $5.46$ printed above: the $1+w\sigma^2\approx w\sigma^2$
# step is still rough there).

# %% tags=["solution"]
import lab.exercises

toy_opt = lambda x, sigma2, lam: (x / (1 + lam * sigma2), lam * sigma2 / (1 + lam * sigma2))
lab.exercises.check("04.4", toy_opt)

# %% [markdown]
# ## Summary
#
# | claim | verdict on the numbers of notebooks 04 and 04b |
# |---|---|
# | (1) higher ELBO | true ($\Psi(s)\le s$, no violation on 3 M grid points), but by less than 1 nat per sequence (on the real test batch: just under 1 nat on a KL of hundreds), and $\Psi(\mathrm{KL})$ is not the KL to any fixed prior, so it is not an ELBO of one model |
# | (2) temporal dependencies | a coupling $\Psi''(S)>0$ between all time steps exists, but it is permutation-invariant (no temporal order) and fades as $S^{-3}$ |
# | (3) no posterior collapse | gradient sign is $+$ (paper's $-$ is a typo); Eq. 7 per sequence trains like the standard KL: on synthetic data it collapses the same units, on real motion nothing collapses with either; the averaged form of the later code avoids collapse on the synthetic data, by dividing the KL weight by $T'D$ (the control run without $\Psi$ does the same) |
# | (4) low cost | true: $\Psi$ adds $B$ scalar operations; a learned prior network costs far more |

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can explain why Ψ of the KL to N(0, I) is not the KL to any fixed prior (the heat equation)
# - [ ] I can say what bound the paper's objective is, with the prior taken to be q itself
# - [ ] I know that Eq. 7 and the later code's averaged form differ in scale by T'D, and which one avoids collapse on the synthetic data
# - [ ] I can move the toy VAE's optimum with λ_KL and say how Ψ changes the effective weight
