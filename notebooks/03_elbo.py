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
# # 03 · The sequence ELBO (Sec. 3.2, Eq. 1–2, Appendix B.1)
#
# The paper trains its motion model by maximising an **evidence lower bound** (ELBO). This
# notebook derives the two equations of Sec. 3.2 step by step, and then *checks* every claim
# numerically on a model small enough that the quantity being bounded, $\log p(\mathbf{x})$,
# can be computed exactly:
#
# 1. Eq. 1: the chain rule of probability turns $\log p(\mathbf{X}_{1:i})$ into a sum of
#    one-step-ahead terms.
# 2. Eq. 2: each term has a lower bound (Jensen); the gap is a KL divergence to the true
#    posterior, and it closes exactly when $q$ *is* the true posterior.
# 3. Appendix B.1: the paper assumes the encoder does **not** see the frame it must explain,
#    $q(\mathbf{Z}\mid \mathbf{x}_i,\dots) = q(\mathbf{Z}\mid\dots)$ ("the encoder predicts"),
#    unlike VRNN / STCN (Eq. 8–9). What that changes, in training and at test time.
#
# Notation follows the paper: $\mathbf{X}_{1:i} = (\mathbf{x}_1,\dots,\mathbf{x}_i)$ are frames,
# $\mathbf{Z}_{2:i}$ latent variables, $q_\alpha$ the encoder (inference model) and $p_\beta$ the
# decoder (generation model). Code indices are 0-based.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - derive Eq. 1 (chain rule) and Eq. 2 (the ELBO of one conditional, by Jensen) step by step
# - show that the ELBO's gap is the KL to the true posterior, and check it to 1e-9 on a model with exact log p(x)
# - explain what the paper's predictive encoder (Appendix B.1) costs: a gap that never closes, under-dispersed samples
#
# **Prerequisites.** 01 and 02 are not needed; Gaussian densities, KL divergence and Jensen's inequality.
#
# **Time.** about 45 min on a 2-core laptop (executing the notebook: 14 s, measured).

# %%
import math

import matplotlib.pyplot as plt
import torch

from lab.lessons.toy import AR1SSM, gaussian_kl
from lab.utils import seed_everything

torch.set_num_threads(1)  # small tensors: one thread is faster, and the numbers do not depend on the core count
gen = seed_everything(0)  # every random draw below comes from this generator

# %% [markdown]
# ## 1 · Eq. 1: the chain rule of probability
#
# For any two events, $p(a, b) = p(a)\,p(b \mid a)$. Applying it repeatedly, peeling off the
# last frame each time,
#
# $$
# p(\mathbf{X}_{1:i}) = p(\mathbf{X}_{1:i-1})\,p(\mathbf{x}_i\mid\mathbf{X}_{1:i-1})
# = \dots = p(\mathbf{x}_1)\prod_{j=2}^{i} p(\mathbf{x}_j\mid\mathbf{X}_{1:j-1}),
# $$
#
# and taking logs gives Eq. 1:
#
# $$
# \log p(\mathbf{X}_{1:i}) = \log p(\mathbf{x}_1) + \sum_{j=2}^{i}\log p(\mathbf{x}_j\mid\mathbf{X}_{1:j-1}).
# $$
#
# (The paper writes $\sum_i$ with $i$ also the upper end of the sequence; the summation index
# should be a separate $j$.) No approximation has been made yet: Eq. 1 is exact for *any*
# model. It is what makes an auto-regressive model natural — each term is "predict the next
# frame from the past", which is exactly what is needed to generate unbounded motion.
#
# ### The toy model
#
# We need a model where $\log p(\mathbf{x})$ is tractable. A 1-D **linear-Gaussian
# state-space model** (a Gaussian latent sequence observed in noise) is the simplest one:
#
# $$
# z_1\sim\mathcal{N}\!\left(0,\tfrac{q}{1-a^2}\right),\quad
# z_t = a z_{t-1} + w_t,\ w_t\sim\mathcal{N}(0,q),\qquad
# x_t = c z_t + v_t,\ v_t\sim\mathcal{N}(0,r).
# $$
#
# Everything is jointly Gaussian, so $\log p(\mathbf{x}_{1:T})$ can be computed **two
# independent ways**: as one $T$-dimensional Gaussian $\mathcal{N}(0, c^2\Sigma_z + r I)$, and as
# the sum of one-step predictive terms $\log p(x_t\mid x_{<t})$ from a Kalman filter — the
# chain rule, literally.

# %%
ssm = AR1SSM(a=0.9, q=0.2, c=1.0, r=0.3)
T = 20
z_true, x = ssm.sample(T, gen)

log_px = ssm.joint(T).log_marginal(x).item()  # one T-dimensional Gaussian
per_step = ssm.kalman_loglik(x)  # log p(x_t | x_<t) for t = 1..T
print(f"log p(x_1:T), dense Gaussian        : {log_px:.1f}")
print(f"sum_t log p(x_t | x_<t), Kalman     : {per_step.sum().item():.1f}")
print("Eq. 1 holds (|difference| < 1e-9)  :", abs(log_px - per_step.sum().item()) < 1e-9)

# %%
fig, ax = plt.subplots(1, 2, figsize=(11, 3.2))
t = torch.arange(1, T + 1)
ax[0].plot(t, z_true, "o-", label="latent $z_t$")
ax[0].plot(t, x, "s--", label="observed $x_t$")
ax[0].set_xlabel("t"); ax[0].legend(); ax[0].set_title("one sequence of the toy model")
ax[1].bar(t, per_step)
ax[1].set_xlabel("t"); ax[1].set_title(r"Eq. 1 terms $\log p(x_t\mid x_{<t})$ (sum = $\log p(x)$)")
plt.tight_layout(); plt.show()

# %% [markdown]
# ## 2 · Eq. 2: a lower bound for each conditional
#
# Fix one step $i$. The model explains $\mathbf{x}_i$ through latents $\mathbf{Z} = \mathbf{Z}_{2:i}$
# (in the toy model: $z_{1:i}$). Write $\mathbf{X} = \mathbf{X}_{1:i-1}$ for the past.
#
# **Step 1 — marginalise the latent.**
# $$p(\mathbf{x}_i\mid\mathbf{X}) = \int p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})\,d\mathbf{Z}.$$
#
# **Step 2 — importance-weight by any density $q(\mathbf{Z})$** that is positive wherever the
# integrand is:
# $$p(\mathbf{x}_i\mid\mathbf{X}) = \mathbb{E}_{\mathbf{Z}\sim q}\!\left[\frac{p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})}{q(\mathbf{Z})}\right].$$
#
# **Step 3 — Jensen.** $\log$ is concave, so $\log\mathbb{E}[W]\ge\mathbb{E}[\log W]$:
# $$\log p(\mathbf{x}_i\mid\mathbf{X}) \ge \mathbb{E}_q\!\left[\log p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X}) + \log p(\mathbf{Z}\mid\mathbf{X}) - \log q(\mathbf{Z})\right].$$
#
# **Step 4 — split the log.** The last two terms are $-D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{X}))$, which
# gives Eq. 2 (with the paper's choice $q = q_\alpha(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$):
# $$\log p(\mathbf{x}_i\mid\mathbf{X}) \ge \underbrace{\mathbb{E}_q[\log p_\beta(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})]}_{\text{reconstruction (Eq. 3)}} - \underbrace{D_{KL}\big(q\,\|\,p(\mathbf{Z}\mid\mathbf{X})\big)}_{\text{KL term (Eq. 5)}} =: \mathrm{ELBO}_i(q).$$
#
# **The gap is a KL divergence.** Bayes' rule,
# $p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}) = p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})/p(\mathbf{x}_i\mid\mathbf{X})$, turns the
# integrand of Step 3 into $\log p(\mathbf{x}_i\mid\mathbf{X}) + \log p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}) - \log q(\mathbf{Z})$, so
# $$\log p(\mathbf{x}_i\mid\mathbf{X}) - \mathrm{ELBO}_i(q) = D_{KL}\big(q(\mathbf{Z})\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})\big)\ \ge 0,$$
# with **equality iff $q$ is the true posterior**, the one that has seen $\mathbf{x}_i$.
# Summing over $i$ and using Eq. 1, $\log p(\mathbf{X}_{1:i}) \ge \log p(\mathbf{x}_1) + \sum_j \mathrm{ELBO}_j$.

# %% [markdown] exercise="03.1" tags=["exercise"]
# **Exercise 1.** Starting from the definition of $\mathrm{ELBO}_i(q)$ in Step 3, derive the gap
# identity $\log p(\mathbf{x}_i\mid\mathbf{X}) - \mathrm{ELBO}_i(q) = D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}))$ without
# using Jensen's inequality.
# *Answer:* `answer =` a letter: the gap equals (a) $D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{X}))$, (b) $D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}))$, (c) $D_{KL}(p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})\,\|\,q)$, (d) 0.

# %% [markdown] tags=["solution"]
# **Solution 1.** $\log p(\mathbf{x}_i\mid\mathbf{X})$ does not depend on $\mathbf{Z}$, so it equals $\mathbb{E}_q[\log p(\mathbf{x}_i\mid\mathbf{X})]$. Then
# $$\log p(\mathbf{x}_i\mid\mathbf{X}) - \mathrm{ELBO}_i = \mathbb{E}_q\!\left[\log\frac{q(\mathbf{Z})\,p(\mathbf{x}_i\mid\mathbf{X})}{p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})}\right]
# = \mathbb{E}_q\!\left[\log\frac{q(\mathbf{Z})}{p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})}\right] = D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})),$$
# where the middle step is Bayes' rule. Since a KL is $\ge 0$, this *proves* the bound again, and
# tells us exactly how loose it is.

# %% tags=["solution"]
import lab.exercises

lab.exercises.check("03.1", "b")

# %% [markdown] exercise="03.2" tags=["exercise"]
# **Exercise 2.** When is Jensen's inequality in Step 3 an equality? Show that it forces the
# importance weight $W(\mathbf{Z})$ to be constant under $q$, and that this happens exactly
# for $q = p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})$. What does that imply for the *variance* of a Monte Carlo
# estimate of the ELBO at the true posterior?
# *Answer:* `answer =` the variance of the one-sample Monte Carlo ELBO at the true posterior.

# %% [markdown] tags=["solution"]
# **Solution 2.** For strictly concave $\log$, $\log\mathbb{E}[W] = \mathbb{E}[\log W]$ iff $W$ is almost surely constant.
# $W(\mathbf{Z}) = p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})p(\mathbf{Z}\mid\mathbf{X})/q(\mathbf{Z}) = p(\mathbf{x}_i\mid\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})/q(\mathbf{Z})$
# is constant iff $q \propto p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})$, i.e. $q$ equals the posterior (both integrate to 1).
# Then $\log W = \log p(\mathbf{x}_i\mid\mathbf{X})$ for *every* sample: the Monte Carlo ELBO has **zero variance**
# and equals $\log p(\mathbf{x}_i\mid\mathbf{X})$ from a single sample. We check this below.

# %% tags=["solution"]
import lab.exercises

lab.exercises.check("03.2", 0.0)  # the next section measures it: standard error 0 at the true posterior

# %% [markdown]
# ### Checking Eq. 2 on the toy model
#
# `ssm.step_model(x, i)` builds the latent model of one conditional: latent $\mathbf{Z} = z_{1:i+1}$,
# prior $p(\mathbf{Z}\mid x_{1:i})$ (the past observations conditioned in, in closed form), and the
# target $x_{i+1} = c\,z_{i+1} + v$. Its exact marginal must reproduce the Kalman term.

# %%
i = 12  # explain x[12] from x[:12]
step = ssm.step_model(x, i)
xi = x[i : i + 1]
log_p = step.log_marginal(xi).item()
post_mean, post_cov = step.posterior(xi)  # the true posterior p(Z | x_i, x_<i)
n = step.m0.shape[0]
print(f"latent dimension n                       : {n}")
print(f"log p(x_i | x_<i), step model (exact)    : {log_p:.3g}")
print(f"log p(x_i | x_<i), Kalman filter (Eq. 1) : {per_step[i].item():.3g}")
print("the two agree to 1e-9                    :", abs(log_p - per_step[i].item()) < 1e-9)

# %% [markdown]
# Now draw **40 Gaussian posteriors** $q_k = \mathcal{N}(m_k, S_k)$, from close to the true posterior to
# far from it, and for each one estimate the ELBO by Monte Carlo,
# $\widehat{\mathrm{ELBO}} = \frac1S\sum_s[\log p(x_i, \mathbf{Z}_s\mid\mathbf{X}) - \log q(\mathbf{Z}_s)]$,
# $\mathbf{Z}_s\sim q$, with its standard error. The toy model also gives the exact ELBO and the exact
# $D_{KL}(q\,\|\,p(\mathbf{Z}\mid x_i,\mathbf{X}))$ in closed form.

# %%
S = 2000  # Monte Carlo samples per posterior
rows = []  # (exact ELBO, MC ELBO, standard error, exact KL to the true posterior)
for k in range(40):
    spread = 0.05 + 0.6 * k / 39  # how far q_k is from the true posterior
    q_mean = post_mean + spread * torch.randn(n, generator=gen, dtype=torch.float64)
    A = spread * torch.randn(n, n, generator=gen, dtype=torch.float64)
    scale = math.exp(2 * spread * (torch.rand(1, generator=gen).item() - 0.5) * 3)  # under- and over-dispersed
    q_cov = scale * post_cov + A @ A.T / n
    mc, se = step.elbo_mc(xi, q_mean, q_cov, S, gen)
    rows.append((step.elbo(xi, q_mean, q_cov).item(), mc, se, gaussian_kl(q_mean, q_cov, post_mean, post_cov).item()))
elbo, mc, se, kl = (torch.tensor(v, dtype=torch.float64) for v in zip(*rows))

# %%
print(f"{len(rows)} posteriors, {S} Monte Carlo samples each, log p(x_i | x_<i) = {log_p:.3g}")
print("exact ELBO < log p for every q              :", bool((elbo < log_p).all()))
print("MC ELBO <= log p + 3 SE for every q         :", bool((mc <= log_p + 3 * se).all()))
print("gap == KL(q || true posterior), to 1e-9     :", bool(((log_p - elbo) - kl).abs().max() < 1e-9))
print(f"MC agrees with exact: max |MC - exact| / SE = {((mc - elbo).abs() / se).max().item():.2f}")
print(f"range of the gap over the 40 q: {(log_p - elbo).min().item():.2g} .. {(log_p - elbo).max().item():.2g} nats")

mc_post, se_post = step.elbo_mc(xi, post_mean, post_cov, S, gen)
print(f"at q = true posterior: exact ELBO = {step.elbo(xi, post_mean, post_cov).item():.3g}, "
      f"MC ELBO = {mc_post:.3g}, |MC ELBO - log p| < 1e-10: {abs(mc_post - log_p) < 1e-10}, SE < 1e-10: {se_post < 1e-10}")

# %%
order = torch.argsort(kl)
fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
ax[0].errorbar(range(len(rows)), mc[order], yerr=2 * se[order], fmt="o", ms=3, capsize=2, label=r"MC ELBO $\pm$ 2 SE")
ax[0].axhline(log_p, color="k", ls="--", label=r"$\log p(x_i\mid x_{<i})$ (exact)")
ax[0].set_xlabel("posterior q, sorted by KL to the true posterior"); ax[0].set_ylabel("nats")
ax[0].set_title("ELBO $\\leq \\log p$ for every q"); ax[0].legend()
ax[1].errorbar(kl, log_p - mc, yerr=2 * se, fmt="o", ms=3, capsize=2, label=r"$\log p - $ MC ELBO $\pm$ 2 SE")
ax[1].plot([0, kl.max()], [0, kl.max()], "k--", label="y = x")
ax[1].set_xscale("symlog", linthresh=0.1); ax[1].set_yscale("symlog", linthresh=0.1)
ax[1].set_xlabel(r"exact $D_{KL}(q\,\|\,p(Z\mid x_i, x_{<i}))$"); ax[1].set_ylabel("gap (nats)")
ax[1].set_title("the gap is the KL to the true posterior"); ax[1].legend()
plt.tight_layout(); plt.show()

# %% [markdown]
# ### From the prior to the posterior
#
# Slide $q$ along a path from the prior $p(\mathbf{Z}\mid\mathbf{X})$ ($\lambda=0$, the encoder "ignores"
# $x_i$) to the true posterior ($\lambda=1$): $q_\lambda = \mathcal{N}((1-\lambda)m_0 + \lambda m_{post},\,(1-\lambda)P_0 + \lambda S_{post})$.
# The ELBO rises to $\log p$ and the Monte Carlo error bar shrinks to zero (Exercise 2).

# %%
lams = torch.linspace(0, 1, 21)
path = []
for lam in lams.tolist():
    qm = (1 - lam) * step.m0 + lam * post_mean
    qS = (1 - lam) * step.P0 + lam * post_cov
    path.append((step.elbo(xi, qm, qS).item(), *step.elbo_mc(xi, qm, qS, 500, gen)))
p_exact, p_mc, p_se = (torch.tensor(v, dtype=torch.float64) for v in zip(*path))
for j in (0, 10, 20):
    print(f"lambda = {lams[j].item():.1f}: exact ELBO = {p_exact[j].item():6.3f}   "
          f"gap = {round(log_p - p_exact[j].item(), 3) + 0.0:.3f}   MC SE = {round(p_se[j].item(), 3) + 0.0:.3f}")  # + 0.0: no "-0.000"

# %%
plt.figure(figsize=(6, 3.4))
plt.errorbar(lams, p_mc, yerr=2 * p_se, fmt="o", ms=3, capsize=2, label=r"MC ELBO $\pm$ 2 SE (500 samples)")
plt.plot(lams, p_exact, "-", label="exact ELBO")
plt.axhline(log_p, color="k", ls="--", label=r"$\log p(x_i\mid x_{<i})$")
plt.xlabel(r"$\lambda$ (0 = prior, 1 = true posterior)"); plt.ylabel("nats"); plt.legend()
plt.tight_layout(); plt.show()

# %% [markdown]
# ### The whole sequence
#
# Summing the per-step bounds (Eq. 1 + Eq. 2) bounds $\log p(\mathbf{x}_{1:T})$. With the true posterior at
# every step the sum is exact; with $q$ = the prior at every step (an encoder that ignores the
# current frame) it is the sum of the "prior gaps".

# %%
elbo_post, elbo_prior = 0.0, 0.0
for j in range(T):
    m = ssm.step_model(x, j)
    xj = x[j : j + 1]
    elbo_post += m.elbo(xj, *m.posterior(xj)).item()
    elbo_prior += m.elbo(xj, m.m0, m.P0).item()
print(f"log p(x_1:T)                          : {log_px:.1f}")
print(f"sum of ELBO_i, q = true posteriors    : {elbo_post:.1f}   (equal to 1e-9: {abs(elbo_post - log_px) < 1e-9})")
print(f"sum of ELBO_i, q = priors p(Z | x_<i) : {elbo_prior:.1f}")

# %% [markdown]
# ## 3 · The paper's assumption $q(\mathbf{Z}\mid\mathbf{x}_i) = q(\mathbf{Z})$ vs. VRNN / STCN (Appendix B.1)
#
# In Eq. 2 the paper's encoder is $q_\alpha(\mathbf{Z}_{2:i}\mid\mathbf{X}_{1:i-1})$: it sees the past only, *not* the frame
# $\mathbf{x}_i$ it has to explain ("the encoder performs prediction"). Classical variational RNNs
# (VRNN, STCN; Eq. 8) use $q_\alpha(\mathbf{Z}_{2:i}\mid\mathbf{x}_i,\mathbf{X}_{1:i-1})$, an encoder that sees the target, and
# put prediction into a learned prior $p(\mathbf{Z}_{2:i}\mid\mathbf{X}_{1:i-1})$.
#
# | | this paper (Eq. 2, Eq. 3) | VRNN / STCN (Eq. 8, Eq. 9) |
# |---|---|---|
# | encoder input | past frames $\mathbf{X}_{1:i-1}$ | past **and current** frame |
# | reconstruction loss | time-shifted: input $\mathbf{X}_{1:i-1}$, target $\mathbf{X}_{2:i}$ (Eq. 3) | no shift: input and target $\mathbf{X}_{1:i}$ (Eq. 9) |
# | KL term | to an *implicit* prior, $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ (Eq. 5) | to a *learned* prior network $p(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$ |
# | test time: $\mathbf{Z}$ sampled from | the encoder $q_\alpha(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$ | the prior network $p(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$ |
# | who predicts | encoder + decoder | prior + decoder (the encoder is unused) |
# | can the bound be tight? | no: the gap $D_{KL}(q(\mathbf{Z}\mid\mathbf{X})\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}))$ depends on $\mathbf{x}_i$, which $q$ never sees | yes, if $q$ reaches the true posterior |
#
# The price of the paper's choice is the last row; the gain is that one network does both training
# and generation, and no prior network has to be learned (Proposition 1 (4)). We can measure the
# price on the toy model. An encoder that cannot see $x_i$ must use **one** $q$ for all values of
# $x_i$; the best such $q$ maximises the *expected* ELBO over $x_i\sim p(x_i\mid\mathbf{X})$.

# %% [markdown] exercise="03.3" tags=["exercise"]
# **Exercise 3.** In the linear-Gaussian model ($x_i = H\mathbf{Z} + v$, prior $\mathcal{N}(m_0, P_0)$), show that the
# $x_i$-independent Gaussian $q$ maximising $\mathbb{E}_{x_i\sim p(x_i\mid\mathbf{X})}[\mathrm{ELBO}_i(q)]$ is
# $q^\star = \mathcal{N}(m_0,\ S_{post})$: the prior **mean** with the posterior **covariance**
# $S_{post} = (P_0^{-1} + H^\top R^{-1}H)^{-1}$. What is the variance of $x_i$ generated by sampling
# $\mathbf{Z}\sim q^\star$ and decoding, compared with the true predictive variance?
# *Answer:* `answer = lambda H, P0, R: ...`, the covariance of $x_i$ generated from $q^\star$ (torch float64 matrices).

# %% [markdown] tags=["solution"]
# **Solution 3.** Only the reconstruction term depends on $x_i$:
# $\mathbb{E}_{x_i}[\log\mathcal{N}(x_i; H\mathbf{Z}, R)] = \log\mathcal{N}(\bar x; H\mathbf{Z}, R) - \tfrac12\operatorname{tr}(R^{-1}\operatorname{Var}x_i)$ with
# $\bar x = \mathbb{E}[x_i\mid\mathbf{X}] = Hm_0$. So the expected ELBO is, up to a constant, the ELBO of the single
# observation $\bar x$, which is maximised by the posterior given $\bar x$:
# covariance $S_{post}$ (it does not depend on the observed value) and mean
# $m_0 + K(\bar x - Hm_0) = m_0$. Sampling $\mathbf{Z}\sim q^\star$ and decoding gives
# $x_i\sim\mathcal{N}(Hm_0,\ HS_{post}H^\top + R)$, whereas the truth is $\mathcal{N}(Hm_0,\ HP_0H^\top+R)$. Since
# $S_{post}\prec P_0$, the generated frames are **under-dispersed**: a predictive encoder trained by the
# ELBO is over-confident. A VRNN-style model samples from the prior at test time, which is right.

# %% tags=["solution"]
import lab.exercises


def q_star_decoded_cov(H, P0, R):
    S_post = torch.linalg.inv(torch.linalg.inv(P0) + H.T @ torch.linalg.inv(R) @ H)
    return H @ S_post @ H.T + R

lab.exercises.check("03.3", q_star_decoded_cov)

# %%
pred_mean, pred_cov = step.marginal()  # the true predictive p(x_i | x_<i)
q_star_mean, q_star_cov = step.posterior(pred_mean)  # Exercise 3: posterior at the mean prediction
print("q* mean == prior mean (to 1e-12):", bool((q_star_mean - step.m0).abs().max() < 1e-12))

# the paper's situation: one q for every x_i, so score q by its ELBO averaged over x_i ~ p(x_i | x_<i)
# (closed form: LinearGaussian.expected_elbo; a Monte Carlo check over 2000 draws of x_i follows)
avg_log_p = step.expected_log_marginal().item()
candidates = {
    "q* = N(m0, S_post) (best fixed q)": (q_star_mean, q_star_cov),
    "prior p(Z | x_<i)": (step.m0, step.P0),
    "q* with covariance x 0.5": (q_star_mean, 0.5 * q_star_cov),
    "q* with covariance x 2": (q_star_mean, 2 * q_star_cov),
    "q* with mean + 0.3": (q_star_mean + 0.3, q_star_cov),
}
print(f"E[log p(x_i | x_<i)] over x_i = {avg_log_p:.3f}")
for name, (qm, qS) in candidates.items():
    e = step.expected_elbo(qm, qS).item()
    print(f"  {name:36s} E[ELBO] = {e:6.3f}   E[gap] = {avg_log_p - e:.3f}")
print(f"  {'q(Z | x_i, x_<i) = true posterior':36s} E[ELBO] = {avg_log_p:6.3f}   E[gap] = 0 (Section 2)")

# %%
x_draws = pred_mean + pred_cov.sqrt() * torch.randn(2000, 1, generator=gen, dtype=torch.float64)
gaps = torch.stack([step.log_marginal(xd) - step.elbo(xd, q_star_mean, q_star_cov) for xd in x_draws])
exact_gap = avg_log_p - step.expected_elbo(q_star_mean, q_star_cov).item()
snr = (step.H @ step.P0 @ step.H.T / step.R).item()  # signal-to-noise ratio of x_i given the past
print(f"\nE[gap] at q*: exact {exact_gap:.3f} = SNR / 2 = {snr / 2:.3f};  Monte Carlo over {len(x_draws)} x_i: "
      f"{gaps.mean().item():.3f} +- {gaps.std().item() / math.sqrt(len(gaps)):.3f}")

# %% [markdown]
# The best encoder that cannot see $x_i$ leaves an average gap that no amount of training removes —
# here exactly half the signal-to-noise ratio of the next observation, $\tfrac12 HP_0H^\top/R$ (**Exercise 4**); the
# amortised posterior of Eq. 8 closes it. At test time the consequence is the one of
# Exercise 3: sampling $\mathbf{Z}$ from $q^\star$ produces too little variety.

# %% [markdown] exercise="03.4" tags=["exercise"]
# **Exercise 4.** Show that the average gap of $q^\star$ is $\mathbb{E}_{x_i}\big[D_{KL}(q^\star\,\|\,p(\mathbf{Z}\mid x_i,\mathbf{X}))\big] = \tfrac12\operatorname{tr}(R^{-1}HP_0H^\top)$.
# *Answer:* `answer = lambda H, P0, R: ...`, the average gap in nats (torch float64 matrices).

# %% [markdown] tags=["solution"]
# **Solution 4.** $q^\star$ and the posterior share the covariance $S_{post}$, so the KL is $\tfrac12(m(x_i)-m_0)^\top S_{post}^{-1}(m(x_i)-m_0)$ with
# $m(x_i) - m_0 = K(x_i - Hm_0)$, $K = P_0H^\top S^{-1}$, $S = HP_0H^\top + R$ the predictive covariance. Averaging over
# $x_i$, $\operatorname{Cov}(m(x_i)) = KSK^\top = P_0H^\top S^{-1}HP_0$, so the average gap is
# $\tfrac12\operatorname{tr}(S^{-1}HP_0\,S_{post}^{-1}P_0H^\top)$. With $S_{post}^{-1} = P_0^{-1} + H^\top R^{-1}H$ and $A = HP_0H^\top$:
# $HP_0S_{post}^{-1}P_0H^\top = A + AR^{-1}A = AR^{-1}S$, and $\operatorname{tr}(S^{-1}AR^{-1}S) = \operatorname{tr}(R^{-1}A)$.
# The more informative the next frame is about the latent (high SNR), the more a predictive encoder loses.

# %% tags=["solution"]
import lab.exercises

average_gap = lambda H, P0, R: 0.5 * torch.trace(torch.linalg.inv(R) @ H @ P0 @ H.T).item()
print(f"average gap at the step above: formula {average_gap(step.H, step.P0, step.R):.3f} nats")
lab.exercises.check("03.4", average_gap)

# %%
H, R = step.H, step.R
var_true = pred_cov.item()
var_encoder = (H @ q_star_cov @ H.T + R).item()  # Z ~ q*, then decode (the paper's test time)
var_prior = (H @ step.P0 @ H.T + R).item()  # Z ~ p(Z | x_<i), then decode (VRNN test time)
print(f"true predictive variance of x_i        : {var_true:.3f}")
print(f"sample Z from the prior, decode (VRNN) : {var_prior:.3f}")
print(f"sample Z from q*, decode (this paper)  : {var_encoder:.3f}  ({var_encoder / var_true:.0%} of the truth)")

# %%
xs = torch.linspace(pred_mean.item() - 3, pred_mean.item() + 3, 300)
def npdf(u, m, v):
    return torch.exp(-0.5 * (u - m) ** 2 / v) / math.sqrt(2 * math.pi * v)
plt.figure(figsize=(6, 3.2))
plt.plot(xs, npdf(xs, pred_mean.item(), var_true), label="true $p(x_i\\mid x_{<i})$ = VRNN-style sampling")
plt.plot(xs, npdf(xs, pred_mean.item(), var_encoder), "--", label="predictive encoder $q^\\star$, then decode")
plt.axvline(xi.item(), color="k", lw=0.8, label="the actual $x_i$")
plt.xlabel("$x_i$"); plt.legend(fontsize=8); plt.title("test-time distribution of the next frame")
plt.tight_layout(); plt.show()

# %% [markdown] quotes=["0.544", "73"]
# **Caveat.** In the toy model we could use the *true* conditional prior $p(\mathbf{Z}\mid\mathbf{X})$ in the KL.
# The paper has no such prior: it replaces the KL by $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ (Eq. 5) and never
# writes the prior down. Whether that is still a KL to *some* prior, and what it does to the bound,
# is the subject of notebooks 04 and 04b.
#
# ## Summary
#
# - Eq. 1 is exact (chain rule); checked to $10^{-9}$ against a Kalman filter.
# - Eq. 2 is Jensen's inequality; for 40 posteriors the Monte Carlo ELBO stayed below
#   $\log p(x_i\mid x_{<i})$, the gap matched $D_{KL}(q\,\|\,p(\mathbf{Z}\mid x_i,\mathbf{X}))$ to $10^{-9}$, and at the true
#   posterior the bound was tight with a zero-variance estimator.
# - With the paper's assumption the encoder cannot see $x_i$, so the bound can never be tight: the best
#   such encoder leaves an average gap of $\tfrac12\operatorname{tr}(R^{-1}HP_0H^\top)$ (0.544 nats at the step above), and it is
#   over-confident at test time (73% of the true predictive variance). VRNN / STCN move prediction into a learned prior
#   instead, at the cost of a second network (Eq. 8–9).

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can derive Eq. 2 from Eq. 1 with Jensen's inequality, and name the gap
# - [ ] I can say when the bound is tight, and why the Monte Carlo estimate then has zero variance
# - [ ] I can explain why an encoder that does not see x_i leaves a gap and under-disperses at test time
