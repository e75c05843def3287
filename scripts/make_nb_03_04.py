"""Build notebooks/03_elbo.ipynb, 04_charbonnier_kl.ipynb and 04b_charbonnier_kl_critique.ipynb from this script.

The notebooks are written here as lists of cells, so their text can be reviewed as code.
Run, then execute them in place (outputs are committed):

    .venv/bin/python scripts/make_nb_03_04.py
    .venv/bin/python -m lab.notebooks 03_elbo.ipynb 04_charbonnier_kl.ipynb 04b_charbonnier_kl_critique.ipynb
"""

from __future__ import annotations

from nbgen import (  # scripts/nbgen.py (run as scripts/make_nb_*.py)
    checklist,
    code,
    exercise,
    header,
    md,
    solution_code,
    solution_md,
    write,
)

# measured seconds of `python -m lab.notebooks NAME` on the lab's 2-core machine (shown in the header)
T03, T04, T04B = 9, 62, 16

# ============================================================================ 03_elbo
NB03 = [
    md(r"""
    # 03 · The sequence ELBO (Sec. 3.2, Eq. 1–2, Appendix B.1)

    The paper trains its motion model by maximising an **evidence lower bound** (ELBO). This
    notebook derives the two equations of Sec. 3.2 step by step, and then *checks* every claim
    numerically on a model small enough that the quantity being bounded, $\log p(\mathbf{x})$,
    can be computed exactly:

    1. Eq. 1: the chain rule of probability turns $\log p(\mathbf{X}_{1:i})$ into a sum of
       one-step-ahead terms.
    2. Eq. 2: each term has a lower bound (Jensen); the gap is a KL divergence to the true
       posterior, and it closes exactly when $q$ *is* the true posterior.
    3. Appendix B.1: the paper assumes the encoder does **not** see the frame it must explain,
       $q(\mathbf{Z}\mid \mathbf{x}_i,\dots) = q(\mathbf{Z}\mid\dots)$ ("the encoder predicts"),
       unlike VRNN / STCN (Eq. 8–9). What that changes, in training and at test time.

    Notation follows the paper: $\mathbf{X}_{1:i} = (\mathbf{x}_1,\dots,\mathbf{x}_i)$ are frames,
    $\mathbf{Z}_{2:i}$ latent variables, $q_\alpha$ the encoder (inference model) and $p_\beta$ the
    decoder (generation model). Code indices are 0-based.
    """),
    header(["derive Eq. 1 (chain rule) and Eq. 2 (the ELBO of one conditional, by Jensen) step by step",
            "show that the ELBO's gap is the KL to the true posterior, and check it to 1e-9 on a model with exact log p(x)",
            "explain what the paper's predictive encoder (Appendix B.1) costs: a gap that never closes, under-dispersed samples"],
           "01 and 02 are not needed; Gaussian densities, KL divergence and Jensen's inequality.", 45, T03),
    code(r"""
    import math

    import matplotlib.pyplot as plt
    import torch

    from lab.toy import AR1SSM, LinearGaussian, gaussian_kl
    from lab.utils import seed_everything

    torch.set_num_threads(1)  # small tensors: one thread is faster, and the numbers do not depend on the core count
    gen = seed_everything(0)  # every random draw below comes from this generator
    """),
    md(r"""
    ## 1 · Eq. 1: the chain rule of probability

    For any two events, $p(a, b) = p(a)\,p(b \mid a)$. Applying it repeatedly, peeling off the
    last frame each time,

    $$
    p(\mathbf{X}_{1:i}) = p(\mathbf{X}_{1:i-1})\,p(\mathbf{x}_i\mid\mathbf{X}_{1:i-1})
    = \dots = p(\mathbf{x}_1)\prod_{j=2}^{i} p(\mathbf{x}_j\mid\mathbf{X}_{1:j-1}),
    $$

    and taking logs gives Eq. 1:

    $$
    \log p(\mathbf{X}_{1:i}) = \log p(\mathbf{x}_1) + \sum_{j=2}^{i}\log p(\mathbf{x}_j\mid\mathbf{X}_{1:j-1}).
    $$

    (The paper writes $\sum_i$ with $i$ also the upper end of the sequence; the summation index
    should be a separate $j$.) No approximation has been made yet: Eq. 1 is exact for *any*
    model. It is what makes an auto-regressive model natural — each term is "predict the next
    frame from the past", which is exactly what is needed to generate unbounded motion.

    ### The toy model

    We need a model where $\log p(\mathbf{x})$ is tractable. A 1-D **linear-Gaussian
    state-space model** (a Gaussian latent sequence observed in noise) is the simplest one:

    $$
    z_1\sim\mathcal{N}\!\left(0,\tfrac{q}{1-a^2}\right),\quad
    z_t = a z_{t-1} + w_t,\ w_t\sim\mathcal{N}(0,q),\qquad
    x_t = c z_t + v_t,\ v_t\sim\mathcal{N}(0,r).
    $$

    Everything is jointly Gaussian, so $\log p(\mathbf{x}_{1:T})$ can be computed **two
    independent ways**: as one $T$-dimensional Gaussian $\mathcal{N}(0, c^2\Sigma_z + r I)$, and as
    the sum of one-step predictive terms $\log p(x_t\mid x_{<t})$ from a Kalman filter — the
    chain rule, literally.
    """),
    code(r"""
    ssm = AR1SSM(a=0.9, q=0.2, c=1.0, r=0.3)
    T = 20
    z_true, x = ssm.sample(T, gen)

    log_px = ssm.joint(T).log_marginal(x).item()  # one T-dimensional Gaussian
    per_step = ssm.kalman_loglik(x)  # log p(x_t | x_<t) for t = 1..T
    print(f"log p(x_1:T), dense Gaussian        : {log_px:.1f}")
    print(f"sum_t log p(x_t | x_<t), Kalman     : {per_step.sum().item():.1f}")
    print("Eq. 1 holds (|difference| < 1e-9)  :", abs(log_px - per_step.sum().item()) < 1e-9)
    """),
    code(r"""
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.2))
    t = torch.arange(1, T + 1)
    ax[0].plot(t, z_true, "o-", label="latent $z_t$")
    ax[0].plot(t, x, "s--", label="observed $x_t$")
    ax[0].set_xlabel("t"); ax[0].legend(); ax[0].set_title("one sequence of the toy model")
    ax[1].bar(t, per_step)
    ax[1].set_xlabel("t"); ax[1].set_title(r"Eq. 1 terms $\log p(x_t\mid x_{<t})$ (sum = $\log p(x)$)")
    plt.tight_layout(); plt.show()
    """),
    md(r"""
    ## 2 · Eq. 2: a lower bound for each conditional

    Fix one step $i$. The model explains $\mathbf{x}_i$ through latents $\mathbf{Z} = \mathbf{Z}_{2:i}$
    (in the toy model: $z_{1:i}$). Write $\mathbf{X} = \mathbf{X}_{1:i-1}$ for the past.

    **Step 1 — marginalise the latent.**
    $$p(\mathbf{x}_i\mid\mathbf{X}) = \int p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})\,d\mathbf{Z}.$$

    **Step 2 — importance-weight by any density $q(\mathbf{Z})$** that is positive wherever the
    integrand is:
    $$p(\mathbf{x}_i\mid\mathbf{X}) = \mathbb{E}_{\mathbf{Z}\sim q}\!\left[\frac{p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})}{q(\mathbf{Z})}\right].$$

    **Step 3 — Jensen.** $\log$ is concave, so $\log\mathbb{E}[W]\ge\mathbb{E}[\log W]$:
    $$\log p(\mathbf{x}_i\mid\mathbf{X}) \ge \mathbb{E}_q\!\left[\log p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X}) + \log p(\mathbf{Z}\mid\mathbf{X}) - \log q(\mathbf{Z})\right].$$

    **Step 4 — split the log.** The last two terms are $-D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{X}))$, which
    gives Eq. 2 (with the paper's choice $q = q_\alpha(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$):
    $$\log p(\mathbf{x}_i\mid\mathbf{X}) \ge \underbrace{\mathbb{E}_q[\log p_\beta(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})]}_{\text{reconstruction (Eq. 3)}} - \underbrace{D_{KL}\big(q\,\|\,p(\mathbf{Z}\mid\mathbf{X})\big)}_{\text{KL term (Eq. 5)}} =: \mathrm{ELBO}_i(q).$$

    **The gap is a KL divergence.** Bayes' rule,
    $p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}) = p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})/p(\mathbf{x}_i\mid\mathbf{X})$, turns the
    integrand of Step 3 into $\log p(\mathbf{x}_i\mid\mathbf{X}) + \log p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}) - \log q(\mathbf{Z})$, so
    $$\log p(\mathbf{x}_i\mid\mathbf{X}) - \mathrm{ELBO}_i(q) = D_{KL}\big(q(\mathbf{Z})\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})\big)\ \ge 0,$$
    with **equality iff $q$ is the true posterior**, the one that has seen $\mathbf{x}_i$.
    Summing over $i$ and using Eq. 1, $\log p(\mathbf{X}_{1:i}) \ge \log p(\mathbf{x}_1) + \sum_j \mathrm{ELBO}_j$.
    """),
    exercise("03.1", r"""
    **Exercise 1.** Starting from the definition of $\mathrm{ELBO}_i(q)$ in Step 3, derive the gap
    identity $\log p(\mathbf{x}_i\mid\mathbf{X}) - \mathrm{ELBO}_i(q) = D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}))$ without
    using Jensen's inequality.
    *Answer:* `answer =` a letter: the gap equals (a) $D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{X}))$, (b) $D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}))$, (c) $D_{KL}(p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})\,\|\,q)$, (d) 0.
    """),
    solution_md(r"""
    **Solution 1.** $\log p(\mathbf{x}_i\mid\mathbf{X})$ does not depend on $\mathbf{Z}$, so it equals $\mathbb{E}_q[\log p(\mathbf{x}_i\mid\mathbf{X})]$. Then
    $$\log p(\mathbf{x}_i\mid\mathbf{X}) - \mathrm{ELBO}_i = \mathbb{E}_q\!\left[\log\frac{q(\mathbf{Z})\,p(\mathbf{x}_i\mid\mathbf{X})}{p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{X})}\right]
    = \mathbb{E}_q\!\left[\log\frac{q(\mathbf{Z})}{p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})}\right] = D_{KL}(q\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})),$$
    where the middle step is Bayes' rule. Since a KL is $\ge 0$, this *proves* the bound again, and
    tells us exactly how loose it is.
    """),
    solution_code(r"""
    import lab.exercises

    lab.exercises.check("03.1", "b")
    """),
    exercise("03.2", r"""
    **Exercise 2.** When is Jensen's inequality in Step 3 an equality? Show that it forces the
    importance weight $W(\mathbf{Z})$ to be constant under $q$, and that this happens exactly
    for $q = p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})$. What does that imply for the *variance* of a Monte Carlo
    estimate of the ELBO at the true posterior?
    *Answer:* `answer =` the variance of the one-sample Monte Carlo ELBO at the true posterior.
    """),
    solution_md(r"""
    **Solution 2.** For strictly concave $\log$, $\log\mathbb{E}[W] = \mathbb{E}[\log W]$ iff $W$ is almost surely constant.
    $W(\mathbf{Z}) = p(\mathbf{x}_i\mid\mathbf{Z},\mathbf{X})p(\mathbf{Z}\mid\mathbf{X})/q(\mathbf{Z}) = p(\mathbf{x}_i\mid\mathbf{X})\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})/q(\mathbf{Z})$
    is constant iff $q \propto p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X})$, i.e. $q$ equals the posterior (both integrate to 1).
    Then $\log W = \log p(\mathbf{x}_i\mid\mathbf{X})$ for *every* sample: the Monte Carlo ELBO has **zero variance**
    and equals $\log p(\mathbf{x}_i\mid\mathbf{X})$ from a single sample. We check this below.
    """),
    solution_code(r"""
    import lab.exercises

    lab.exercises.check("03.2", 0.0)  # the next section measures it: standard error 0 at the true posterior
    """),
    md(r"""
    ### Checking Eq. 2 on the toy model

    `ssm.step_model(x, i)` builds the latent model of one conditional: latent $\mathbf{Z} = z_{1:i+1}$,
    prior $p(\mathbf{Z}\mid x_{1:i})$ (the past observations conditioned in, in closed form), and the
    target $x_{i+1} = c\,z_{i+1} + v$. Its exact marginal must reproduce the Kalman term.
    """),
    code(r"""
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
    """),
    md(r"""
    Now draw **40 Gaussian posteriors** $q_k = \mathcal{N}(m_k, S_k)$, from close to the true posterior to
    far from it, and for each one estimate the ELBO by Monte Carlo,
    $\widehat{\mathrm{ELBO}} = \frac1S\sum_s[\log p(x_i, \mathbf{Z}_s\mid\mathbf{X}) - \log q(\mathbf{Z}_s)]$,
    $\mathbf{Z}_s\sim q$, with its standard error. The toy model also gives the exact ELBO and the exact
    $D_{KL}(q\,\|\,p(\mathbf{Z}\mid x_i,\mathbf{X}))$ in closed form.
    """),
    code(r"""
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

    """),
    code(r"""
    print(f"{len(rows)} posteriors, {S} Monte Carlo samples each, log p(x_i | x_<i) = {log_p:.3g}")
    print("exact ELBO < log p for every q              :", bool((elbo < log_p).all()))
    print("MC ELBO <= log p + 3 SE for every q         :", bool((mc <= log_p + 3 * se).all()))
    print("gap == KL(q || true posterior), to 1e-9     :", bool(((log_p - elbo) - kl).abs().max() < 1e-9))
    print(f"MC agrees with exact: max |MC - exact| / SE = {((mc - elbo).abs() / se).max().item():.2f}")
    print(f"range of the gap over the 40 q: {(log_p - elbo).min().item():.2g} .. {(log_p - elbo).max().item():.2g} nats")

    mc_post, se_post = step.elbo_mc(xi, post_mean, post_cov, S, gen)
    print(f"at q = true posterior: exact ELBO = {step.elbo(xi, post_mean, post_cov).item():.3g}, "
          f"MC ELBO = {mc_post:.3g}, |MC ELBO - log p| < 1e-10: {abs(mc_post - log_p) < 1e-10}, SE < 1e-10: {se_post < 1e-10}")
    """),
    code(r"""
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
    """),
    md(r"""
    ### From the prior to the posterior

    Slide $q$ along a path from the prior $p(\mathbf{Z}\mid\mathbf{X})$ ($\lambda=0$, the encoder "ignores"
    $x_i$) to the true posterior ($\lambda=1$): $q_\lambda = \mathcal{N}((1-\lambda)m_0 + \lambda m_{post},\,(1-\lambda)P_0 + \lambda S_{post})$.
    The ELBO rises to $\log p$ and the Monte Carlo error bar shrinks to zero (Exercise 2).
    """),
    code(r"""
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

    """),
    code(r"""
    plt.figure(figsize=(6, 3.4))
    plt.errorbar(lams, p_mc, yerr=2 * p_se, fmt="o", ms=3, capsize=2, label=r"MC ELBO $\pm$ 2 SE (500 samples)")
    plt.plot(lams, p_exact, "-", label="exact ELBO")
    plt.axhline(log_p, color="k", ls="--", label=r"$\log p(x_i\mid x_{<i})$")
    plt.xlabel(r"$\lambda$ (0 = prior, 1 = true posterior)"); plt.ylabel("nats"); plt.legend()
    plt.tight_layout(); plt.show()
    """),
    md(r"""
    ### The whole sequence

    Summing the per-step bounds (Eq. 1 + Eq. 2) bounds $\log p(\mathbf{x}_{1:T})$. With the true posterior at
    every step the sum is exact; with $q$ = the prior at every step (an encoder that ignores the
    current frame) it is the sum of the "prior gaps".
    """),
    code(r"""
    elbo_post, elbo_prior = 0.0, 0.0
    for j in range(T):
        m = ssm.step_model(x, j)
        xj = x[j : j + 1]
        elbo_post += m.elbo(xj, *m.posterior(xj)).item()
        elbo_prior += m.elbo(xj, m.m0, m.P0).item()
    print(f"log p(x_1:T)                          : {log_px:.1f}")
    print(f"sum of ELBO_i, q = true posteriors    : {elbo_post:.1f}   (equal to 1e-9: {abs(elbo_post - log_px) < 1e-9})")
    print(f"sum of ELBO_i, q = priors p(Z | x_<i) : {elbo_prior:.1f}")
    """),
    md(r"""
    ## 3 · The paper's assumption $q(\mathbf{Z}\mid\mathbf{x}_i) = q(\mathbf{Z})$ vs. VRNN / STCN (Appendix B.1)

    In Eq. 2 the paper's encoder is $q_\alpha(\mathbf{Z}_{2:i}\mid\mathbf{X}_{1:i-1})$: it sees the past only, *not* the frame
    $\mathbf{x}_i$ it has to explain ("the encoder performs prediction"). Classical variational RNNs
    (VRNN, STCN; Eq. 8) use $q_\alpha(\mathbf{Z}_{2:i}\mid\mathbf{x}_i,\mathbf{X}_{1:i-1})$, an encoder that sees the target, and
    put prediction into a learned prior $p(\mathbf{Z}_{2:i}\mid\mathbf{X}_{1:i-1})$.

    | | this paper (Eq. 2, Eq. 3) | VRNN / STCN (Eq. 8, Eq. 9) |
    |---|---|---|
    | encoder input | past frames $\mathbf{X}_{1:i-1}$ | past **and current** frame |
    | reconstruction loss | time-shifted: input $\mathbf{X}_{1:i-1}$, target $\mathbf{X}_{2:i}$ (Eq. 3) | no shift: input and target $\mathbf{X}_{1:i}$ (Eq. 9) |
    | KL term | to an *implicit* prior, $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ (Eq. 5) | to a *learned* prior network $p(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$ |
    | test time: $\mathbf{Z}$ sampled from | the encoder $q_\alpha(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$ | the prior network $p(\mathbf{Z}\mid\mathbf{X}_{1:i-1})$ |
    | who predicts | encoder + decoder | prior + decoder (the encoder is unused) |
    | can the bound be tight? | no: the gap $D_{KL}(q(\mathbf{Z}\mid\mathbf{X})\,\|\,p(\mathbf{Z}\mid\mathbf{x}_i,\mathbf{X}))$ depends on $\mathbf{x}_i$, which $q$ never sees | yes, if $q$ reaches the true posterior |

    The price of the paper's choice is the last row; the gain is that one network does both training
    and generation, and no prior network has to be learned (Proposition 1 (4)). We can measure the
    price on the toy model. An encoder that cannot see $x_i$ must use **one** $q$ for all values of
    $x_i$; the best such $q$ maximises the *expected* ELBO over $x_i\sim p(x_i\mid\mathbf{X})$.
    """),
    exercise("03.3", r"""
    **Exercise 3.** In the linear-Gaussian model ($x_i = H\mathbf{Z} + v$, prior $\mathcal{N}(m_0, P_0)$), show that the
    $x_i$-independent Gaussian $q$ maximising $\mathbb{E}_{x_i\sim p(x_i\mid\mathbf{X})}[\mathrm{ELBO}_i(q)]$ is
    $q^\star = \mathcal{N}(m_0,\ S_{post})$: the prior **mean** with the posterior **covariance**
    $S_{post} = (P_0^{-1} + H^\top R^{-1}H)^{-1}$. What is the variance of $x_i$ generated by sampling
    $\mathbf{Z}\sim q^\star$ and decoding, compared with the true predictive variance?
    *Answer:* `answer = lambda H, P0, R: ...`, the covariance of $x_i$ generated from $q^\star$ (torch float64 matrices).
    """),
    solution_md(r"""
    **Solution 3.** Only the reconstruction term depends on $x_i$:
    $\mathbb{E}_{x_i}[\log\mathcal{N}(x_i; H\mathbf{Z}, R)] = \log\mathcal{N}(\bar x; H\mathbf{Z}, R) - \tfrac12\operatorname{tr}(R^{-1}\operatorname{Var}x_i)$ with
    $\bar x = \mathbb{E}[x_i\mid\mathbf{X}] = Hm_0$. So the expected ELBO is, up to a constant, the ELBO of the single
    observation $\bar x$, which is maximised by the posterior given $\bar x$:
    covariance $S_{post}$ (it does not depend on the observed value) and mean
    $m_0 + K(\bar x - Hm_0) = m_0$. Sampling $\mathbf{Z}\sim q^\star$ and decoding gives
    $x_i\sim\mathcal{N}(Hm_0,\ HS_{post}H^\top + R)$, whereas the truth is $\mathcal{N}(Hm_0,\ HP_0H^\top+R)$. Since
    $S_{post}\prec P_0$, the generated frames are **under-dispersed**: a predictive encoder trained by the
    ELBO is over-confident. A VRNN-style model samples from the prior at test time, which is right.
    """),
    solution_code(r"""
    import lab.exercises

    def q_star_decoded_cov(H, P0, R):
        S_post = torch.linalg.inv(torch.linalg.inv(P0) + H.T @ torch.linalg.inv(R) @ H)
        return H @ S_post @ H.T + R

    lab.exercises.check("03.3", q_star_decoded_cov)
    """),
    code(r"""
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

    """),
    code(r"""
    x_draws = pred_mean + pred_cov.sqrt() * torch.randn(2000, 1, generator=gen, dtype=torch.float64)
    gaps = torch.stack([step.log_marginal(xd) - step.elbo(xd, q_star_mean, q_star_cov) for xd in x_draws])
    exact_gap = avg_log_p - step.expected_elbo(q_star_mean, q_star_cov).item()
    snr = (step.H @ step.P0 @ step.H.T / step.R).item()  # signal-to-noise ratio of x_i given the past
    print(f"\nE[gap] at q*: exact {exact_gap:.3f} = SNR / 2 = {snr / 2:.3f};  Monte Carlo over {len(x_draws)} x_i: "
          f"{gaps.mean().item():.3f} +- {gaps.std().item() / math.sqrt(len(gaps)):.3f}")
    """),
    md(r"""
    The best encoder that cannot see $x_i$ leaves an average gap that no amount of training removes —
    here exactly half the signal-to-noise ratio of the next observation, $\tfrac12 HP_0H^\top/R$ (**Exercise 4**); the
    amortised posterior of Eq. 8 closes it. At test time the consequence is the one of
    Exercise 3: sampling $\mathbf{Z}$ from $q^\star$ produces too little variety.

    """),
    exercise("03.4", r"""
    **Exercise 4.** Show that the average gap of $q^\star$ is $\mathbb{E}_{x_i}\big[D_{KL}(q^\star\,\|\,p(\mathbf{Z}\mid x_i,\mathbf{X}))\big] = \tfrac12\operatorname{tr}(R^{-1}HP_0H^\top)$.
    *Answer:* `answer = lambda H, P0, R: ...`, the average gap in nats (torch float64 matrices).
    """),
    solution_md(r"""
    **Solution 4.** $q^\star$ and the posterior share the covariance $S_{post}$, so the KL is $\tfrac12(m(x_i)-m_0)^\top S_{post}^{-1}(m(x_i)-m_0)$ with
    $m(x_i) - m_0 = K(x_i - Hm_0)$, $K = P_0H^\top S^{-1}$, $S = HP_0H^\top + R$ the predictive covariance. Averaging over
    $x_i$, $\operatorname{Cov}(m(x_i)) = KSK^\top = P_0H^\top S^{-1}HP_0$, so the average gap is
    $\tfrac12\operatorname{tr}(S^{-1}HP_0\,S_{post}^{-1}P_0H^\top)$. With $S_{post}^{-1} = P_0^{-1} + H^\top R^{-1}H$ and $A = HP_0H^\top$:
    $HP_0S_{post}^{-1}P_0H^\top = A + AR^{-1}A = AR^{-1}S$, and $\operatorname{tr}(S^{-1}AR^{-1}S) = \operatorname{tr}(R^{-1}A)$.
    The more informative the next frame is about the latent (high SNR), the more a predictive encoder loses.
    """),
    solution_code(r"""
    import lab.exercises

    average_gap = lambda H, P0, R: 0.5 * torch.trace(torch.linalg.inv(R) @ H @ P0 @ H.T).item()
    print(f"average gap at the step above: formula {average_gap(step.H, step.P0, step.R):.3f} nats")
    lab.exercises.check("03.4", average_gap)
    """),
    code(r"""
    H, R = step.H, step.R
    var_true = pred_cov.item()
    var_encoder = (H @ q_star_cov @ H.T + R).item()  # Z ~ q*, then decode (the paper's test time)
    var_prior = (H @ step.P0 @ H.T + R).item()  # Z ~ p(Z | x_<i), then decode (VRNN test time)
    print(f"true predictive variance of x_i        : {var_true:.3f}")
    print(f"sample Z from the prior, decode (VRNN) : {var_prior:.3f}")
    print(f"sample Z from q*, decode (this paper)  : {var_encoder:.3f}  ({var_encoder / var_true:.0%} of the truth)")

    """),
    code(r"""
    xs = torch.linspace(pred_mean.item() - 3, pred_mean.item() + 3, 300)
    def npdf(u, m, v):
        return torch.exp(-0.5 * (u - m) ** 2 / v) / math.sqrt(2 * math.pi * v)
    plt.figure(figsize=(6, 3.2))
    plt.plot(xs, npdf(xs, pred_mean.item(), var_true), label="true $p(x_i\\mid x_{<i})$ = VRNN-style sampling")
    plt.plot(xs, npdf(xs, pred_mean.item(), var_encoder), "--", label="predictive encoder $q^\\star$, then decode")
    plt.axvline(xi.item(), color="k", lw=0.8, label="the actual $x_i$")
    plt.xlabel("$x_i$"); plt.legend(fontsize=8); plt.title("test-time distribution of the next frame")
    plt.tight_layout(); plt.show()
    """),
    md(r"""
    **Caveat.** In the toy model we could use the *true* conditional prior $p(\mathbf{Z}\mid\mathbf{X})$ in the KL.
    The paper has no such prior: it replaces the KL by $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ (Eq. 5) and never
    writes the prior down. Whether that is still a KL to *some* prior, and what it does to the bound,
    is the subject of notebooks 04 and 04b.

    ## Summary

    - Eq. 1 is exact (chain rule); checked to $10^{-9}$ against a Kalman filter.
    - Eq. 2 is Jensen's inequality; for 40 posteriors the Monte Carlo ELBO stayed below
      $\log p(x_i\mid x_{<i})$, the gap matched $D_{KL}(q\,\|\,p(\mathbf{Z}\mid x_i,\mathbf{X}))$ to $10^{-9}$, and at the true
      posterior the bound was tight with a zero-variance estimator.
    - With the paper's assumption the encoder cannot see $x_i$, so the bound can never be tight: the best
      such encoder leaves an average gap of $\tfrac12\operatorname{tr}(R^{-1}HP_0H^\top)$ (0.544 nats at the step above), and it is
      over-confident at test time (73% of the true predictive variance). VRNN / STCN move prediction into a learned prior
      instead, at the cost of a second network (Eq. 8–9).
    """, quotes=["0.544", "73"]),
    checklist(["I can derive Eq. 2 from Eq. 1 with Jensen's inequality, and name the gap",
               "I can say when the bound is tight, and why the Monte Carlo estimate then has zero variance",
               "I can explain why an encoder that does not see x_i leaves a gap and under-disperses at test time"]),
]

# ============================================================================ 04_charbonnier_kl
NB04 = [
    md(r"""
    # 04 · The Charbonnier KL (Sec. 3.3, Eq. 5–7, Proposition 1)

    The paper does not write down a latent prior. Instead it replaces the usual KL term by

    $$
    D_{KL}\big(q_\alpha\,\|\,p\big) := \Psi\big(D_{KL}(q_\alpha\,\|\,\mathcal{N}(0,I))\big),\qquad \Psi(s) = \sqrt{1+s^2}-1 \quad\text{(Eq. 5)},
    $$

    the **Charbonnier penalty** applied to the KL of the whole sequence. With per-step KLs
    $\phi_m = D_{KL}(q(z_m\mid\dots)\,\|\,\mathcal{N}(0,1))$, Eq. 7 reads
    $\Psi\big(\sum_m\phi_m\big) = \sqrt{1+\sum_{m,n}\phi_m\phi_n} - 1 \le \sum_m\phi_m$.
    (The paper writes $\phi_{q,m} = \sigma_{q,m}^2+\mu_{q,m}^2-1-\log\sigma_{q,m}^2$, without the factor $\tfrac12$ of the Gaussian
    KL; that is twice the KL. We use the true KL, $\tfrac12(\dots)$, as `lab.kl.kl_normal` does.)

    **Proposition 1** claims this term (1) gives a higher ELBO than the standard-normal prior,
    (2) introduces temporal dependencies in the latent space, (3) avoids posterior collapse, and
    (4) is cheap. We check each claim numerically here; notebook 04b then asks critically what the
    term *is*: is $\Psi(D_{KL}(q\,\|\,\mathcal{N}))$ a KL to any prior at all? And does it matter that the first
    author's later code applies $\Psi$ to the batch- and dimension-*averaged* KL instead of Eq. 7's
    per-sequence sum?

    The functions used here live in `lab.kl` (tested in `tests/test_kl.py`): `charbonnier`,
    `charbonnier_grad`, `kl_normal`, `kl_loss(mu, logvar, mode)` with modes `"standard"`,
    `"charbonnier_sequence"` (Eq. 7, the default) and `"charbonnier_mean"` (the later code), and
    `active_units`.
    """),
    header(["compute the Charbonnier penalty Ψ stably and prove its bounds",
            "check Proposition 1's four claims one by one (higher ELBO, temporal coupling, no collapse, low cost) on numbers",
            "read a posterior-collapse experiment: active units and KL per dimension during training"],
           "03 (ELBO, KL divergence).", 45, T04),
    code(r"""
    import math
    import time

    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from ipywidgets import FloatSlider, interact

    from lab.kl import (PAPER_KL_MODES, active_units, charbonnier, charbonnier_grad, charbonnier_naive,
                        kl_loss, kl_normal, kl_per_dim)
    from lab.data import load_split
    from lab.toy import (AR1SSM, LinearGaussian, gaussian_kl, motion_windows, seq_vae_log_lik, sine_sequences,
                         toy_vae_objective, toy_vae_optimum, train_seq_vae)
    from lab.train import prepare_clips
    from lab.utils import seed_everything

    torch.set_num_threads(1)
    gen = seed_everything(0)
    """),
    md(r"""
    ## 0 · Computing $\Psi$ stably

    $\sqrt{1+s^2}-1$ subtracts two nearly equal numbers when $s$ is small: once $s^2$ is below the
    machine epsilon, $1+s^2$ rounds to $1$ and the result is exactly $0$, although $\Psi(s)\approx s^2/2$ is a
    perfectly representable number. Multiplying by the conjugate gives the same function with no
    cancellation, $\Psi(s) = \dfrac{s^2}{\sqrt{1+s^2}+1}$, which `lab.kl.charbonnier` uses (in a form that
    also never overflows $s^2$). A KL near zero is exactly the regime of posterior collapse, so this matters.
    """),
    code(r"""
    print(f"{'s':>8} | {'naive f64':>10} {'stable f64':>10} | {'naive f32':>10} {'stable f32':>10} | {'s^2/2':>10}")
    for s in [1e-1, 1e-3, 1e-5, 1e-8, 1e-12]:
        row = [charbonnier_naive(torch.tensor(s, dtype=torch.float64)).item(),
               charbonnier(torch.tensor(s, dtype=torch.float64)).item(),
               charbonnier_naive(torch.tensor(s, dtype=torch.float32)).item(),
               charbonnier(torch.tensor(s, dtype=torch.float32)).item(), s * s / 2]
        print(f"{s:8.0e} | " + " ".join(f"{v:10.3e}" for v in row[:2]) + " | "
              + " ".join(f"{v:10.3e}" for v in row[2:4]) + f" | {row[4]:10.3e}")
    """),
    code(r"""
    s = torch.linspace(0, 5, 501)
    plt.figure(figsize=(5.5, 3.4))
    plt.plot(s, charbonnier(s), lw=2.5, label=r"$\Psi(s)=\sqrt{1+s^2}-1$")
    plt.plot(s, s, "k--", label="$s$ (standard KL)")
    plt.plot(s, s**2 / 2, ":", label="$s^2/2$")
    plt.plot(s, s - 1, "-.", label="$s-1$")
    plt.ylim(-0.2, 5); plt.xlabel("s = KL to N(0, I)"); plt.legend(); plt.title("Charbonnier penalty")
    plt.tight_layout(); plt.show()
    """),
    md(r"""
    ## Setup: a small sequence VAE for the experiments

    Several claims are about training. Rather than take them on trust we train a small predictive
    sequence VAE (`lab.toy.SeqVAE`: a GRU encoder reads $\mathbf{x}_{1:t}$ and gives $q(\mathbf{z}_t\mid\mathbf{x}_{1:t})$, a GRU
    decoder reads $\mathbf{z}_{1:t}$ and predicts $\mathbf{x}_{t+1}$ — the encoder predicts, as in the paper), with 16 latent
    dimensions, a Gaussian decoder with $\sigma=0.5$, $\lambda_{KL}=1$ and 400 Adam steps, on two data sets:

    - **synthetic**: smooth 6-channel sequences of $T=32$ frames (sums of two random sinusoids, so 6 true
      factors) — a case where the future is nearly predictable from the past;
    - **real motion**: windows of $T=24$ frames (0.8 s at 30 fps) of the lab's real DeepMimic samples, the
      135-D features of the paper (pelvis position relative to the window start + 22 × 6D rotations),
      z-scored per channel; trained on the train split (12 clips and their mirror images), evaluated on
      the test split (`run`, `dance_b`, `spinkick`).

    The runs differ only in the KL term:

    - `standard`: $\sum_{t,d}\mathrm{KL}$ per sequence (the true negative ELBO);
    - `charbonnier_sequence`: Eq. 7, $\Psi(\sum_{t,d}\mathrm{KL})$ per sequence;
    - `charbonnier_mean`: the later code, $\Psi(\operatorname{mean}_{b,t,d}\mathrm{KL})$;
    - control (synthetic only): `standard` with $\lambda_{KL} = 1/(T'D)$ ($T' = 31$ predicted frames, $D = 16$) — the
      *averaged* KL without $\Psi$.

    (The lab's full two-stream VRNN lives in `lab.models`; this toy is small enough to train seven times
    within the notebook's time budget.)
    """),
    code(r"""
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
    """),
    code(r"""
    # real motion: 24-frame windows of the train / test clips, canonical features, z-scored with train statistics
    T_real = 24
    real_train = motion_windows(prepare_clips(load_split("train")), T_real, stride=2)
    real_test = motion_windows(prepare_clips(load_split("test"), mirror=False), T_real, stride=2)
    feat_mean = real_train.flatten(0, 1).mean(0)
    feat_std = real_train.flatten(0, 1).std(0).clamp_min(1e-2)  # a few channels are nearly constant
    real_train, real_test = (real_train - feat_mean) / feat_std, (real_test - feat_mean) / feat_std
    print(f"real motion windows: train {tuple(real_train.shape)}, test {tuple(real_test.shape)}")
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    t0 = time.perf_counter()
    real = {mode: train_seq_vae(real_train, real_test, mode, steps=400, z_dim=D, obs_sigma=SIGMA, eval_every=20, seed=0)
            for mode in PAPER_KL_MODES}
    print(f"real motion: 3 runs in {time.perf_counter() - t0:.0f} s")
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    # training results: the last digits may differ across CPUs, so nbval does not compare this table (checks follow)
    # rec: 0.5 * sum ((x - x_hat) / sigma)^2 per sequence (the negative log-likelihood without its constant)
    print(f"{'run (final, held-out set)':34s} {'active units':>12s} {'rec (nats)':>11s} {'KL per seq':>11s}")
    for data, runs in (("synthetic", results), ("real", real)):
        for name, (_, hist) in runs.items():
            print(f"{data + ': ' + name:34s} {hist['active_units'][-1]:>9d}/{D} {hist['rec'][-1]:11.4g} {hist['kl_seq'][-1]:11.4g}")
    """),
    code(r"""
    print(f"active units (of {D}) at the end of training, on the held-out set:")
    for data, runs in (("synthetic", results), ("real", real)):
        print(f"  {data:9s}: " + ", ".join(f"{name} {hist['active_units'][-1]}" for name, (_, hist) in runs.items()))
    """),
    md(r"""
    ## 1 · Claim (1): a higher ELBO — $\Psi(s)\le s$

    **Proof sketch.** For $s\ge0$ both sides of $\sqrt{1+s^2}\le 1+s$ are positive, and squaring gives
    $1+s^2\le 1+2s+s^2 \iff 0\le 2s$. Hence $\Psi(s)\le s$, with equality only at $s=0$. Because the
    reconstruction term is unchanged, $\mathbb{E}_q[\log p_\beta] - \Psi(\mathrm{KL}) \ge \mathbb{E}_q[\log p_\beta] - \mathrm{KL}$: the
    objective is higher. The same algebra gives a sandwich: $\max(0, s-1)\le\Psi(s)\le\min(s, s^2/2)$, so
    **the "gain" $s - \Psi(s)$ is always less than 1 nat**, however large the KL.
    """),
    code(r"""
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
    """),
    exercise("04.1", r"""
    **Exercise 1.** Prove $s - 1 \le \Psi(s) \le s^2/2$ for $s\ge 0$ and that $s - \Psi(s)\uparrow 1$ as $s\to\infty$.
    *Answer:* `answer =` the limit of $s - \Psi(s)$ as $s\to\infty$.
    """),
    solution_md(r"""
    **Solution 1.** $\Psi(s) = s^2/(\sqrt{1+s^2}+1)\le s^2/2$ since the denominator is $\ge 2$. For the lower bound,
    $\sqrt{1+s^2}\ge s$, so $\Psi(s)\ge s-1$. Finally
    $s-\Psi(s) = 1 + s - \sqrt{1+s^2} = 1 - \dfrac{1}{s+\sqrt{1+s^2}}$, which increases to 1.
    """),
    solution_code(r"""
    import lab.exercises

    s_big = torch.tensor([1e3, 1e5], dtype=torch.float64)
    print("s - Psi(s) at s = 1e3, 1e5:", (s_big - charbonnier(s_big)).tolist())
    lab.exercises.check("04.1", 1.0)
    """),
    md(r"""

    ### The consequence on a batch

    Take the models trained with the standard KL and evaluate both objectives on their held-out sequences —
    the 256 synthetic validation sequences, and the 36 windows of the **real** test clips — with one
    posterior sample each, Gaussian constants included, in nats per sequence:
    """, quotes=["36"]),
    code(r"""
    def elbo_parts(model, x):
        # one-sample ELBO per sequence with the standard KL and with Psi(KL), (B,) each, plus the posteriors
        torch.manual_seed(0)  # the one posterior sample per sequence
        with torch.no_grad():
            log_lik, mu, logvar = seq_vae_log_lik(model.eval(), x, SIGMA)
        kl_seq = kl_normal(mu, logvar).sum(dim=(1, 2))  # (B,) KL to N(0, I) per sequence
        return log_lik - kl_seq, log_lik - charbonnier(kl_seq), kl_seq, mu, logvar

    batch = {"synthetic": elbo_parts(results["standard"][0], val), "real motion": elbo_parts(real["standard"][0], real_test)}
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    for data, (elbo_std, elbo_psi, kl_seq, _, _) in batch.items():
        print(f"{data:11s}: mean KL per sequence {kl_seq.mean():7.4g} nats | mean ELBO: standard {elbo_std.mean():8.4g}, "
              f"with Psi(KL) {elbo_psi.mean():8.4g} | relative gain {((elbo_psi - elbo_std).mean() / elbo_std.mean().abs()):.2%}")
    """),
    code(r"""
    for data, (elbo_std, elbo_psi, kl_seq, _, _) in batch.items():
        gain = elbo_psi - elbo_std
        print(f"{data:11s}: {len(gain)} sequences, gain ELBO_Psi - ELBO in [0, 1) for every one: "
              f"{bool(((gain >= 0) & (gain < 1)).all())};  gain > 0.9 (KL >> 1, so Psi(KL) ~ KL - 1): {bool((gain > 0.9).all())}")
    """),
    md(r"""
    So claim (1) holds, but the size is bounded by **one nat per sequence** (per application of $\Psi$):
    with realistic KLs of tens (synthetic) to hundreds (real motion) of nats, $\Psi(\mathrm{KL})\approx\mathrm{KL}-1$ and the "higher ELBO" is a constant shift.
    Whether it is still an ELBO — a lower bound on the log-likelihood of *some* model — is a separate
    question (notebook 04b).

    ## 2 · Claim (2): temporal dependencies

    Expanding the square as in Eq. 7, $\Psi(\sum_m\phi_m) = \sqrt{1+\sum_{m,n}\phi_m\phi_n}-1$: cross terms
    $\phi_m\phi_n$ between time steps appear, whereas $\sum_m\phi_m$ is separable. With $S = \sum_m\phi_m$,

    $$\frac{\partial\Psi(S)}{\partial\phi_m} = \Psi'(S)=\frac{S}{\sqrt{1+S^2}},\qquad
    \frac{\partial^2\Psi(S)}{\partial\phi_m\,\partial\phi_n} = \Psi''(S) = (1+S^2)^{-3/2} > 0 \quad\text{for all } m, n,$$

    while both derivatives of $\sum_m\phi_m$ are $1$ and $0$. The gradient on step $m$ depends on every
    other step $n$ — that is the coupling. We check it with autograd.
    """),
    code(r"""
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
    """),
    code(r"""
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
    """),
    md(r"""
    In terms of the posterior means (unit variances, $\phi_m = \mu_m^2/2$) the Hessian of the loss is
    $\Psi''(S)\,\boldsymbol\mu\boldsymbol\mu^\top + \Psi'(S)\,I$ — off-diagonal, i.e. coupled across time
    (**Exercise 2** below). But look at *what kind* of coupling it is:

    - it goes only through the total $S$, so it is **permutation invariant**: shuffling the time steps
      changes nothing, and step 1 is as coupled to step 100 as to step 2. There is no notion of
      "neighbouring frames", unlike an AR or learned prior (VRNN/STCN);
    - it **fades fast**: $\Psi''(S)\sim S^{-3}$. At the KL per sequence our trained models reach
      (tens of nats on the synthetic data, hundreds on real motion) the coupling is $10^{-4}$ or less of the diagonal term.
    """),
    code(r"""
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
    """),
    exercise("04.2", r"""
    **Exercise 2.** Derive $\Psi'(s)$, $\Psi''(s)$, and the Hessian of $\Psi(\tfrac12\sum_m\mu_m^2)$ w.r.t. $\boldsymbol\mu$.
    *Answer:* `answer = (dpsi, d2psi)`, two functions of a float64 tensor `s`.
    """),
    solution_md(r"""
    **Solution 2.** $\Psi'(s) = \dfrac{s}{\sqrt{1+s^2}}$, $\Psi''(s) = \dfrac{\sqrt{1+s^2} - s^2/\sqrt{1+s^2}}{1+s^2} = (1+s^2)^{-3/2}$.
    With $S = \frac12\sum\mu_m^2$, $\partial S/\partial\mu_m = \mu_m$, so $\partial_m\Psi = \Psi'(S)\mu_m$ and
    $\partial_n\partial_m\Psi = \Psi''(S)\mu_m\mu_n + \Psi'(S)\delta_{mn}$.
    """),
    solution_code(r"""
    import lab.exercises

    dpsi = lambda s: s / torch.sqrt(1 + s**2)
    d2psi = lambda s: (1 + s**2) ** -1.5
    lab.exercises.check("04.2", (dpsi, d2psi))
    """),
    md(r"""

    ## 3 · Claim (3): no posterior collapse

    **The sign of the gradient.** The paper prints $\Psi'(s) = -s/\sqrt{1+s^2}$. That is a typo: $\Psi$ is
    increasing on $s\ge0$, so $\Psi'(s) = +s/\sqrt{1+s^2}\in[0,1)$. (With the printed sign, gradient descent on
    the loss would *increase* the KL.) Autograd and finite differences agree:
    """),
    code(r"""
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
    """),
    md(r"""
    **Why it could help.** The KL gradient of the whole encoder is scaled by the *effective KL weight*
    $\lambda_{KL}\,\Psi'(\mathrm{KL})$: $\approx\mathrm{KL}$ when the KL is small, $\approx1$ when it is large. Near collapse
    ($\mathrm{KL}\to0$) the pressure towards the prior vanishes — like KL annealing or free bits, but automatic.

    **The catch.** In Eq. 7 $\Psi$ sees the KL *summed over the sequence* (and over dimensions). That sum is
    small only once nearly *every* unit has collapsed. Individual units can collapse while the
    sequence KL is large and $\Psi'\approx1$.
    """),
    code(r"""
    s = torch.logspace(-3, 3, 400)
    plt.figure(figsize=(5.5, 3.2))
    plt.semilogx(s, charbonnier_grad(s), label=r"effective KL weight $\Psi'(s)$")
    plt.semilogx(s, torch.ones_like(s), "k--", label="standard KL")
    plt.axvline(results["standard"][1]["kl_seq"][-1], color="C3", ls=":", label="KL per sequence, trained (synthetic)")
    plt.axvline(real["standard"][1]["kl_seq"][-1], color="C4", ls="-.", label="KL per sequence, trained (real motion)")
    plt.xlabel("KL the penalty sees (nats)"); plt.legend(fontsize=8); plt.tight_layout(); plt.show()
    """),
    md(r"""
    ### The experiment: active units and KL per dimension during training

    A latent unit $d$ is *active* if its posterior mean varies with the data,
    $A_d = \operatorname{Var}_{x}\big(\mathbb{E}_{q}[z_d]\big) > 10^{-2}$ (Burda et al. 2016; `lab.kl.active_units`; each
    (sequence, frame) counts as one sample). A collapsed unit has $q(z_d\mid\cdot) = \mathcal{N}(0,1)$ everywhere:
    $A_d = 0$ and zero KL.
    """),
    code(r"""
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

    """),
    code(r"""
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
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    # final KL per latent dimension per frame (nats); training numbers, not compared by nbval
    for data, runs in (("synthetic", results), ("real", real)):
        for name in ("standard", "charbonnier_mean"):
            print(f"{data + ', ' + name:26s}:", " ".join(f"{v:.2f}" for v in runs[name][1]["kl_per_dim"][-1]))
    """),
    code(r"""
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
    """),
    md(r"""
    **Reading the result.** On the synthetic data, the standard KL collapses all but about one unit (the
    others sit at $\mathcal{N}(0,1)$). **Eq. 7 as printed changes nothing**: its $\Psi$ sees a KL per sequence of
    tens of nats, where $\Psi'\approx 1$ and $\Psi(\mathrm{KL})\approx\mathrm{KL}-1$ — the same gradients, the same
    collapse, and after the first ~100 steps the same training curve (early on, while the KL per sequence is
    only a few nats, $\Psi'$ is noticeably below 1 and the two runs drift apart a little). The later code's `charbonnier_mean` keeps every unit active, but the control run shows why:
    averaging over $T'\cdot D = 496$ elements scales the KL weight by $1/496$, and the Charbonnier on top adds
    little. That is a (much) smaller $\lambda_{KL}$, not a new prior — with the side effect that the posteriors
    drift far from $\mathcal{N}(0,I)$ (KL per sequence in the hundreds of nats), which matters because the paper
    samples from the posterior at test time.

    On the **real motion** windows nothing collapses under any of the three terms: the decoder must explain
    135 channels of a motion it cannot fully predict, so every latent unit is worth its KL, and the KL per
    sequence is in the hundreds of nats — deep in the regime where Eq. 7 is the standard KL minus one nat.
    Whether Eq. 7 "avoids posterior collapse" cannot be seen here: where collapse happens (synthetic) it does
    not prevent it, and where it does not happen (real motion) there is nothing to prevent. The effective
    per-element KL weights, relative to the standard KL, at the end of training:
    """),
    code(r"""
    for data, runs, n_el in (("synthetic", results, T_pred * D), ("real motion", real, (T_real - 1) * D)):
        for name in ("charbonnier_sequence", "charbonnier_mean"):
            kl_s = torch.tensor(runs[name][1]["kl_seq"][-1])  # KL per sequence, summed over T' D elements
            w = charbonnier_grad(kl_s) if name == "charbonnier_sequence" else charbonnier_grad(kl_s / n_el) / n_el
            print(f"{data:11s} {name:22s}: effective KL weight per element ~ {w.item():.1g} x standard")
    """),
    md(r"""
    **The same question on the lab's real model.** The stored KL regime study (notebook 07, Section 8;
    `results/kl_study.md`, written by `python -m lab experiments`) trained the paper's C-αRes-GRU on the CMU
    corpus with $\Psi$(KL) and with the plain KL, three seeds each, at $\lambda_{KL}$ = 1, 100 and 1000 (Eq. 7)
    and in the per-element form. Below: the KL each ends with on the test clips, and $\Psi'$ at the KL $\Psi$ is
    applied to (1: $\Psi$ and the KL push alike):
    """),
    code(r"""
    from lab import experiments as E

    study = E.load_kl_study()
    for r, row in study["models"].items():
        S = row["summary"]
        grad = S["psi_grad_sequence" if study["regimes"][r]["reduction"] == "sum" else "psi_grad_element"]
        au = S["active_fraction"]["mean"]
        print(f"{row['description']:38s} KL {S['kl']['mean']:7.1f} nats/window  Psi' {grad['mean']:.3f}  active units {au:.2f}")
    """),
    md("{KL_STUDY_DISCUSSION}"),
    md(r"""
    ## 4 · Claim (4): low cost

    $\Psi$ is one scalar function applied to $B$ numbers (one per sequence) after the usual KL; a
    learned prior (VRNN/STCN) needs a prior network forward pass and a Gaussian-to-Gaussian KL.
    Timings (forward + backward, $B=256$, $T=64$, $D=32$; they vary by machine):
    """),
    code(r"""
    B, T, Dt = 256, 64, 32
    print(f"Psi is evaluated on B = {B} scalars; the KL itself on B*T*D = {B * T * Dt:,} elements")
    """),
    code(r"""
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

    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    fns = {m: (lambda m=m: kl_loss(mu_t, logvar_t, m)) for m in PAPER_KL_MODES} | {"learned prior (GRU)": learned_prior_kl}
    t_ms = {name: bench(fn) for name, fn in fns.items()}
    for name, t in t_ms.items():
        print(f"{name:22s}: {t:7.2f} ms  ({t / t_ms['standard']:5.2f} x standard)")
    """),
    md(r"""
    ## 1 · Critically: is $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ a KL to *some* prior?

    Eq. 5 *defines* $D_{KL}(q\,\|\,p) := \Psi(D_{KL}(q\,\|\,\mathcal{N}))$ and calls $p$ an implicit prior. For the ELBO
    argument of notebook 03 to apply, there must be **one** prior $p$ (allowed to depend on the past
    $\mathbf{X}_{1:i-1}$, but not on the posterior $q$) with this KL for every posterior the encoder produces.

    Write $g = \log\mathcal{N}(\cdot;0,1) - \log p$. Then $D_{KL}(q\|p) = D_{KL}(q\|\mathcal{N}) + \mathbb{E}_q[g]$, so we would need
    $\mathbb{E}_q[g] = \Psi(K) - K$ for every $q$, with $K = D_{KL}(q\|\mathcal{N})$. For 1-D Gaussians
    $q = \mathcal{N}(\mu, v)$, $u(\mu, v) = \mathbb{E}_{\mathcal{N}(\mu,v)}[g]$ is a Gaussian smoothing of $g$ and therefore solves the
    **heat equation** $\partial_v u = \tfrac12\partial_\mu^2 u$ (**Exercise 3**). So
    $h(\mu, v) = \Psi(K(\mu,v)) - K(\mu,v)$ must satisfy it too. At $q = \mathcal{N}(0,1)$: $K=0$, $\partial_v K = 0$,
    $\partial^2_\mu K = 1$, $\Psi'(0) = 0$, so $\partial_v h = 0$ but $\tfrac12\partial^2_\mu h = -\tfrac12$.
    As a control, a genuine prior $p=\mathcal{N}(0, 2)$ gives residual $0$:
    """),
    code(r"""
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
    """),
    md(r"""
    The residual is not zero, so **no fixed prior reproduces Eq. 5 for all Gaussian posteriors**, not even
    in one dimension. The "prior" would have to change with $q$ itself, i.e. with the data and the encoder
    weights. Then $\mathbb{E}_q[\log p_\beta] - \Psi(\mathrm{KL})$ is still a lower bound on $\log\int p_\beta(\mathbf{x}\mid\mathbf{Z})\,p_q(\mathbf{Z})\,d\mathbf{Z}$
    for each $q$ separately (some prior $p_q$ with $D_{KL}(q\,\|\,p_q) = \Psi(\mathrm{KL})$ exists: slide $p$ from $q$, KL $0$, to $\mathcal{N}(0,I)$,
    KL $\ge\Psi(\mathrm{KL})$), but for a *different* model per data point — so "a higher ELBO" (claim 1) does
    not mean a better model of the data.

    In the paper's predictive setting (notebook 03: $q$ does not see $x_i$, and at test time $\mathbf{Z}$ is drawn from $q$),
    there is an even simpler view: take the prior to be $q$ itself. The KL is then $0$, and
    $\mathbb{E}_q[\log p_\beta]\le\log\int p_\beta(x_i\mid\mathbf{Z})\,q(\mathbf{Z})\,d\mathbf{Z}$ is a valid bound on the log-likelihood of
    exactly the test-time generator. Any KL term, standard or $\Psi$, only *loosens* it — it is a regulariser
    on the encoder's noise, and $\Psi$ makes it a weaker one. On the toy model of notebook 03, with a fixed
    predictive $q$:
    """),
    code(r"""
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
    """),
    code(r"""
    psi_K = charbonnier(K).item()
    print(f"KL(q || N(0, I)) = {K.item():.2f},  Psi(KL) = {psi_K:.2f}   (averages over {len(xs)} draws of x_i)")
    print(f"log p_test(x_i) = log E_q p(x_i | Z)    : {log_p_test:6.2f}")
    print(f"E_q log p(x_i | Z)  (prior := q, KL = 0): {rec:6.2f}")
    print(f"E_q log p - Psi(KL)                     : {rec - psi_K:6.2f}")
    print(f"E_q log p - KL       (prior N(0, I))    : {rec - K.item():6.2f}")
    print("ordered as claimed (each line below the one above):", log_p_test >= rec >= rec - psi_K >= rec - K.item())
    """),
    exercise("04.3", r"""
    **Exercise 3.** Show that $u(\mu, v) = \int g(z)\,\mathcal{N}(z;\mu,v)\,dz$ satisfies $\partial_v u = \frac12\partial^2_\mu u$.
    *Answer:* `answer = lambda mu, v: ...`, $u(\mu, v)$ for $g(z) = z^4$.
    """),
    solution_md(r"""
    **Solution 3.** The Gaussian kernel does: $\partial_v\mathcal{N}(z;\mu,v) = \mathcal{N}\cdot\left(\frac{(z-\mu)^2}{2v^2} - \frac1{2v}\right)$ and
    $\partial^2_\mu\mathcal{N} = \mathcal{N}\cdot\left(\frac{(z-\mu)^2}{v^2} - \frac1v\right)$, so $\partial_v\mathcal{N} = \frac12\partial^2_\mu\mathcal{N}$. Differentiate under
    the integral (fine for $g$ of at most polynomial growth, e.g. the log-ratio of two Gaussians).
    """),
    solution_code(r"""
    import lab.exercises

    u4 = lambda mu, v: mu**4 + 6 * mu**2 * v + 3 * v**2  # E[z^4], z ~ N(mu, v)
    lab.exercises.check("04.3", u4)
    """),
    md(r"""

    ## 2 · Eq. 7 (per sequence, summed) versus the later code (batch- and dimension-averaged)

    The first author's later code (GAMMA, Zhang & Tang 2022) computes
    `loss_kld = 0.5 * torch.mean(-1 - logvar + mu.pow(2) + logvar.exp())` and then, with `robust_kld`,
    `loss_kld = torch.sqrt(1 + loss_kld**2) - 1`: $\Psi$ of the KL **averaged over batch, time and
    dimensions**. Eq. 7 applies $\Psi$ to the KL **summed over time** (and dimensions), per sequence. These
    are different functions of the posteriors, on different scales, with different gradients. On the
    real test batch of the standard-KL model (the setup cell above; notebook 04's Section 1):
    """),
    code(r"""
    kl_el = kl_normal(mu_b, logvar_b)  # (B, T', D), real test windows, from the setup cell
    Bv, Tv, Dv = kl_el.shape
    S_b, kbar = kl_el.sum(dim=(1, 2)), kl_el.mean()  # KL per sequence (B,), mean KL per element
    loss = {mode: kl_loss(mu_b, logvar_b, mode) for mode in PAPER_KL_MODES}
    print(f"B = {Bv} sequences, T' D = {Tv} x {Dv} = {Tv * Dv} KL elements per sequence")
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    # values from a trained model (last digits may differ across CPUs); the checks below are compared
    for mode, v in loss.items():
        print(f"kl_loss(mode={mode!r:24s}) = {v.item():10.4g}")
    print(f"mean KL per element k = {kbar.item():.3g};  Psi(k) * T'D = {(charbonnier(kbar) * Tv * Dv).item():.4g}"
          f" vs mean_b Psi(S_b) = {charbonnier(S_b).mean().item():.4g}")
    # d loss / d KL_{b,t,d}: 1/B (standard), Psi'(S_b)/B (Eq. 7), Psi'(k)/(B T' D) (mean); relative to standard:
    print(f"per-element KL weight vs standard: Eq. 7 {charbonnier_grad(S_b).mean().item():.4f}, "
          f"later code {(charbonnier_grad(kbar) / (Tv * Dv)).item():.2g} (= 1/{(Tv * Dv / charbonnier_grad(kbar)).item():.0f})")
    """),
    code(r"""
    std, eq7, later = (loss[m].item() for m in PAPER_KL_MODES)
    print("Eq. 7 lies within 1 nat below the standard KL (standard - 1 <= Eq. 7 <= standard):", std - 1 <= eq7 <= std)
    print("the later code's value is below the standard KL / (T'D), the per-element scale     :", later < std / (Tv * Dv))
    print("rescaling the later code by T'D does not give Eq. 7 (they differ by > 10%)        :",
          abs(later * Tv * Dv - eq7) > 0.1 * eq7)
    print("Eq. 7's per-element KL weight is > 100 x the later code's                         :",
          bool(charbonnier_grad(S_b).mean() > 100 * charbonnier_grad(kbar) / (Tv * Dv)))
    """),
    code(r"""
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
    """),
    md(r"""
    Eq. 7 only departs from the standard KL below a KL of about one nat *per sequence*
    ($\approx 1/(T'D)$ per element); the averaged form departs below one nat *per element* and its gradient
    is always at least $T'D$ times weaker. In notebook 04's Section 3 only the averaged form changed the outcome
    (no collapse on the synthetic data), and the control run showed that its $1/(T'D)$ scale, not $\Psi$, did it.
    Note that Eq. 7 as written in the paper has $\Psi$ of the KL of *one* sequence (and one stream); a
    re-implementation that follows the paper and one that follows the later code are different models.

    ## 3 · Interactive: $\Psi$, and how $\lambda_{KL}$ moves the optimum of a 1-D toy VAE

    One data point $x$, posterior $q = \mathcal{N}(\mu, v)$, decoder $x\sim\mathcal{N}(z,\sigma^2)$, loss
    $\frac{(x-\mu)^2+v}{2\sigma^2} + \lambda_{KL}\,R(\mathrm{KL})$ with $R(s)=s$ or $R=\Psi$
    (`lab.toy.toy_vae_objective`). With the standard KL the optimum is $\mu^\star = x/(1+\lambda\sigma^2)$,
    $v^\star = \lambda\sigma^2/(1+\lambda\sigma^2)$ (**Exercise 4**). With $\Psi$ it is the standard optimum at the *effective*
    weight $w = \lambda\Psi'(\mathrm{KL}(w))$ (`lab.toy.toy_vae_optimum`). Static picture first, then sliders.
    """),
    code(r"""
    x0, sig0 = 2.0, 1.0
    for lam in (0.1, 1.0, 10.0, 100.0):
        (ms, vs), (mc, vc) = toy_vae_optimum(x0, sig0, lam, "standard"), toy_vae_optimum(x0, sig0, lam, "charbonnier")
        print(f"lambda = {lam:5.1f}: standard mu* = {ms:.3f}, v* = {vs:.3f} | Charbonnier mu* = {mc:.3f}, v* = {vc:.3f},"
              f" effective weight {(x0 / mc - 1) / sig0**2:.3g}")
    lams = np.logspace(-2, 2, 200)
    opt = {kind: np.array([toy_vae_optimum(x0, sig0, l, kind) for l in lams]) for kind in ("standard", "charbonnier")}
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.2))
    for kind, o in opt.items():
        ax[0].semilogx(lams, o[:, 0], label=kind); ax[1].semilogx(lams, o[:, 1], label=kind)
    ax[0].set_ylabel(r"$\mu^\star$ (0 = prior, x = data)"); ax[1].set_ylabel(r"$v^\star$ (1 = prior)")
    for a in ax:
        a.set_xlabel(r"$\lambda_{KL}$"); a.legend()
    fig.suptitle(f"1-D toy VAE optimum, x = {x0}, sigma = {sig0}"); plt.tight_layout(); plt.show()
    """),
    code(r"""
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
    """),
    code(r"""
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
    """),
    exercise("04.4", r"""
    **Exercise 4.** Derive the optimum of the standard-KL toy objective, and show that with $\Psi$ the
    stationarity conditions are those of the standard objective with $\lambda$ replaced by $\lambda\Psi'(\mathrm{KL})$.
    What happens to the effective weight as $\lambda\to\infty$?
    *Answer:* `answer = lambda x, sigma2, lam: (mu_star, v_star)`, the optimum for the standard KL.
    """),
    solution_md(r"""
    **Solution 4.** $\partial_\mu$: $-(x-\mu)/\sigma^2 + \lambda\mu = 0\Rightarrow\mu^\star = x/(1+\lambda\sigma^2)$.
    $\partial_v$: $1/(2\sigma^2) + \frac\lambda2(1 - 1/v) = 0\Rightarrow v^\star = \lambda\sigma^2/(1+\lambda\sigma^2)$.
    With $\Psi$, the chain rule multiplies $\nabla\mathrm{KL}$ by $\Psi'(\mathrm{KL})$, so the same equations hold with
    $w = \lambda\Psi'(\mathrm{KL})$. As $\lambda\to\infty$ the optimum approaches the prior, $\mathrm{KL}\to0$ and
    $\Psi'(\mathrm{KL})\approx\mathrm{KL}$. For large $w$, $\mu^\star\approx x/(w\sigma^2)$ and $1-v^\star\approx 1/(w\sigma^2)$; with
    $v - 1 - \log v\approx\tfrac12(1-v)^2$ this gives $\mathrm{KL}\approx\frac{x^2+1/2}{2w^2\sigma^4}$, so
    $w\approx\lambda\,\frac{x^2+1/2}{2w^2\sigma^4}$, i.e. $w\approx\big(\lambda(x^2+\tfrac12)/2\sigma^4\big)^{1/3}$: the effective weight grows like
    $\lambda^{1/3}$ instead of $\lambda$ — the penalty never quite pulls the posterior onto the prior (at $\lambda=100$,
    $x=2$, $\sigma=1$ this gives $225^{1/3}\approx 6.1$, against the exact $5.46$ printed above: the $1+w\sigma^2\approx w\sigma^2$
    step is still rough there).
    """),
    solution_code(r"""
    import lab.exercises

    toy_opt = lambda x, sigma2, lam: (x / (1 + lam * sigma2), lam * sigma2 / (1 + lam * sigma2))
    lab.exercises.check("04.4", toy_opt)
    """),
    md(r"""

    ## Summary

    | claim | verdict on the numbers of notebooks 04 and 04b |
    |---|---|
    | (1) higher ELBO | true ($\Psi(s)\le s$, no violation on 3 M grid points), but by less than 1 nat per sequence (on the real test batch: just under 1 nat on a KL of hundreds), and $\Psi(\mathrm{KL})$ is not the KL to any fixed prior, so it is not an ELBO of one model |
    | (2) temporal dependencies | a coupling $\Psi''(S)>0$ between all time steps exists, but it is permutation-invariant (no temporal order) and fades as $S^{-3}$ |
    | (3) no posterior collapse | gradient sign is $+$ (paper's $-$ is a typo); Eq. 7 per sequence trains like the standard KL: on synthetic data it collapses the same units, on real motion nothing collapses with either; the averaged form of the later code avoids collapse on the synthetic data, by dividing the KL weight by $T'D$ (the control run without $\Psi$ does the same) |
    | (4) low cost | true: $\Psi$ adds $B$ scalar operations; a learned prior network costs far more |
    """),
    checklist(["I can explain why Ψ of the KL to N(0, I) is not the KL to any fixed prior (the heat equation)",
               "I can say what bound the paper's objective is, with the prior taken to be q itself",
               "I know that Eq. 7 and the later code's averaged form differ in scale by T'D, and which one avoids collapse on the synthetic data",
               "I can move the toy VAE's optimum with λ_KL and say how Ψ changes the effective weight"]),
]

# notebook 04 tells Proposition 1's claims; 04b, from "Critically" on, what the term is and the later code
_SPLIT = next(i for i, c in enumerate(NB04) if c.source.startswith("## 1 · Critically"))
NB04B = [
    md(r"""
    # 04b · The Charbonnier KL, critically: a KL to which prior? Eq. 7 against the later code

    Notebook 04 checked Proposition 1's four claims about
    $D_{KL}(q\,\|\,p) := \Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$, $\Psi(s) = \sqrt{1+s^2}-1$ (Eq. 5). This notebook asks what
    the term *is*: is it the KL to any prior at all, and so is the paper's objective still an ELBO? And
    does it matter that the first author's later code applies $\Psi$ to the batch- and
    dimension-*averaged* KL instead of Eq. 7's per-sequence sum? Last, a 1-D toy VAE to move by hand.
    """),
    header(["show that Ψ(KL(q || N(0, I))) is not a KL to any fixed prior (the heat equation)",
            "say what bound the paper's objective is in its predictive setting",
            "tell Eq. 7 (Ψ of the per-sequence KL) from the later code's Ψ of the averaged KL, and their scales",
            "move the optimum of a 1-D toy VAE with λ_KL, with and without Ψ"],
           "03 and 04.", 30, T04B),
    code(r"""
    import math

    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from ipywidgets import FloatSlider, interact

    from lab.data import load_split
    from lab.kl import PAPER_KL_MODES, charbonnier, charbonnier_grad, kl_loss, kl_normal
    from lab.toy import (AR1SSM, LinearGaussian, gaussian_kl, motion_windows, seq_vae_log_lik, toy_vae_objective,
                         toy_vae_optimum, train_seq_vae)
    from lab.train import prepare_clips
    from lab.utils import seed_everything

    torch.set_num_threads(1)
    gen = seed_everything(0)
    """),
    md(r"""
    **Setup.** Section 2 needs the posteriors of notebook 04's real-motion sequence VAE trained with the
    standard KL on its real test windows. The cell retrains it exactly as notebook 04 does (same
    windows, z-scoring, seed and 400 steps, so the same model; about half a minute) and takes one
    posterior per held-out window.
    """),
    code(r"""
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
    """),
] + NB04[_SPLIT:]
NB04 = NB04[:_SPLIT] + [
    md(r"""
    ## What next

    Notebook **04b** asks what the term *is*: whether $\Psi(D_{KL}(q\,\|\,\mathcal{N}(0,I)))$ is the KL to any prior
    (so whether "a higher ELBO" means a better model), how Eq. 7 differs from the later code's
    averaged form, and how $\lambda_{KL}$ and $\Psi$ move the optimum of a 1-D toy VAE. Its summary covers
    both notebooks.
    """),
    checklist(["I can compute Ψ(s) without cancellation and prove s - 1 ≤ Ψ(s) ≤ min(s, s²/2)",
               "I can state which of Proposition 1's four claims hold on the numbers, and by how much",
               "I can read the collapse experiment: which runs keep their latent units, and why",
               "I know that Ψ's gradient is within 1 of the standard KL's once the KL is tens of nats"]),
]


# The reading of the stored KL regime study (results/kl_study.md), written after its run.
KL_STUDY_DISCUSSION = r"""
Where Ψ′ is 1 the two terms train the same model: at λ_KL = 1 the KL is 61.9 nats per window, Ψ′
0.997, and both keep 0.85–0.89 of the units active within the seeds' spread. Where Ψ′ falls, they
part. At λ_KL = 100 the plain KL collapses the posterior in every seed (a KL below a thousandth of a
nat, no active unit), while Ψ(KL) settles where its gradient has halved (0.6 nats, Ψ′ 0.487) and
keeps a unit or three active (0.07 of the units); at λ_KL = 1000 both collapse. In the per-element
form Ψ′ is 0.234 and Ψ(KL) keeps 0.85 of the units, where the plain per-element KL collapses in
two of three seeds (0.21 on average). So claim (3) holds where the KL that Ψ sees is small — a
large λ_KL, or the later code's per-element average — and cannot show at the paper's λ_KL = 1 on
this data, where nothing collapses to begin with.
"""
KL_STUDY_QUOTES = ["61.9", "0.997", "0.6", "0.487", "0.07", "0.234", "0.85", "0.21"]

if __name__ == "__main__":
    write(NB03, "03_elbo.ipynb")
    write([md(KL_STUDY_DISCUSSION, quotes=KL_STUDY_QUOTES) if c.source == "{KL_STUDY_DISCUSSION}" else c for c in NB04],
          "04_charbonnier_kl.ipynb")
    write(NB04B, "04b_charbonnier_kl_critique.ipynb")
