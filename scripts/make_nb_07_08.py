"""Build notebooks/07_evaluation.ipynb and notebooks/08_ablations.ipynb from this script.

The notebooks are written here as lists of cells, so their text can be reviewed as code.
07 reads the stored results (``results/experiments.json``, ``results/rollouts.npz``, written by
``python -m lab experiments``) and retrains nothing; 08 trains one small model per configuration
(``lab.ablation``). Build, then execute in place (outputs are committed):

    .venv/bin/python scripts/make_nb_07_08.py [07] [08]     # default: both
    .venv/bin/python -m lab.notebooks 07_evaluation.ipynb 08_ablations.ipynb
"""

from __future__ import annotations

import sys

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
T07, T08 = 15, 92

# ====================================================================== 07_evaluation
NB07 = [
    md(r"""
    # 07 · Evaluating perpetual motion (Sec. 4.3–4.4, and the limits of Sec. 5)

    A generated motion has no single right answer: from one standing pose, walking left and
    walking right are both fine. So the paper evaluates its models from several sides:

    | question | metric | paper |
    | --- | --- | --- |
    | does the model *represent* real motion well? | $e_{rec}$, $e_{trec}$, $-\log P$ (teacher forcing) | Sec. 4.3, Tab. 2 |
    | are generated motions as *lively* as real ones? | power-spectrum entropy ratio (PSER) and KL (PSKLD) | Sec. 4.4.1, Tab. 3 |
    | do samples from the same start *differ*? | diversity (std of 3 samples), APD | Sec. 4.4.2, Tab. 4 |
    | do people find them *natural*? | blinded user study | Sec. 4.4.3 (notebook 09) |

    and Sec. 5 names failures no table measures: feet that slide, motion that **freezes**, and
    motion that falls into an **infinite loop**. We add a metric for each.

    Plan: every metric on small examples whose answer we know (real, noisy, frozen motion),
    then the **stored** results of the whole model family (`python -m lab experiments`,
    `results/experiments.json`) beside the paper's numbers, and the rollouts in the 3D player.
    Nothing is trained in this notebook.
    """),
    header(["compute e_rec, e_trec, PSER/PSKLD, diversity and APD, and check each on examples whose answer is known",
            "read a metric against a yardstick (copy-the-last-frame, constant velocity, real-vs-real, the real clips' own score)",
            "name what each metric cannot see (frame order, plausibility, foot sliding)",
            "read the stored Tables 2-4 against the paper and judge which claims reproduce"],
           "03 and 04 (the model's terms), 05 (the models) and 06 (rollouts).", 45, T07),
    code(r"""
    import math

    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from IPython.display import Markdown, display

    from lab import experiments as E
    from lab import metrics as M
    from lab.motion import Motion
    from lab.utils import seed_everything

    torch.set_num_threads(1)
    gen = seed_everything(0)
    FPS = 30.0
    test = dict(E.test_features(FPS))  # name -> (T, 135) canonical features (pelvis + 22 x 6D)
    print({n: tuple(x.shape) for n, x in test.items()})
    """),
    md(r"""
    ## 1 · Representation power: $e_{rec}$, $e_{trec}$, $-\log P$

    Feed a test clip $\mathbf{X}_{1:T}$ into the model frame by frame (teacher forcing) and let it
    predict the next frame, $\hat{\mathbf{x}}_{i+1}$ from $\mathbf{X}_{1:i}$. With the frame split
    into the pelvis translation $T$ and the pose $\Theta$ (22 × 6D),

    $$
    e_{rec} = \overline{|\hat T - T|} + \overline{|\hat\Theta - \Theta|}, \qquad
    e_{trec} = \overline{|\Delta\hat T - \Delta T|} + \overline{|\Delta\hat\Theta - \Delta\Theta|},
    \quad \Delta y_i = y_{i+1} - y_i ,
    $$

    (bars: means over frames and the stream's features), and the negative ELBO with the loss
    weights but without the VPoser term, $-\log P = e_{rec} + \lambda_{ts}\, e_{trec} + \lambda_{KL}\,\mathrm{KL}$.

    Two yardsticks cost nothing: the **copy-the-last-frame** predictor
    $\hat{\mathbf{x}}_{i+1} = \mathbf{x}_i$ and the **constant-velocity** predictor
    $\hat{\mathbf{x}}_{i+1} = 2\mathbf{x}_i - \mathbf{x}_{i-1}$. At 30 fps consecutive frames are
    close, so they are hard to beat on $e_{rec}$ — and a model with the α-residual,
    $\hat{\mathbf{x}}_{i+1} = \alpha\,\mathbf{x}_i + (1-\alpha)\,f(\cdot)$ with $\alpha = 0.9$, *starts*
    as 90 % of the first.
    """),
    code(r"""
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
    """),
    md(r"""
    Noise of standard deviation σ has mean absolute value $\sigma\sqrt{2/\pi}$, once per stream —
    the printed check. Keep the two yardsticks in mind for Table 2 below: a model whose $e_{rec}$
    is not below them has learned nothing a one-line rule does not do.

    ## 2 · Motion frequency: PSER and PSKLD (Sec. 4.4.1)

    After Hernandez et al. (ICCV 2019; reference code `compute_ent_metrics` in MotionGAN): for
    each feature $d$ of a clip $x$ ($T$ frames), the normalised power spectrum over all $T$ FFT bins,
    its entropy, and the two scores against the real clip,

    $$
    p_d(f) = \frac{|\mathcal{F}_t(x_{:,d})(f)|^2 + 10^{-8}}{\sum_{f'} \left(|\mathcal{F}_t(x_{:,d})(f')|^2 + 10^{-8}\right)},
    \qquad H_d = -\sum_f p_d(f)\log p_d(f),
    $$
    $$
    \mathrm{PSER} = \frac{\overline{H_d}(\text{gen})}{\overline{H_d}(\text{real})} - 1, \qquad
    \mathrm{PSKLD} = \overline{\mathrm{KL}\!\left(p_d(\text{gen})\,\|\,p_d(\text{real})\right)} .
    $$

    PSER is 0 for the same spectral entropy, **> 0 for noise** (a flatter spectrum) and
    **< 0 for lack of variation** (a frozen pose has all its power at $f=0$: $H \approx 0$,
    PSER $\approx -1$). We use the 135-D feature vector the models predict (the paper's "each
    feature dimension"), leave out features that are identically zero in the real clip (joints
    DeepMimic does not drive), and, as the reference code, keep the mean (the DC bin).

    Three versions of the dance clip: real, with noise, and frozen at its first frame.
    """),
    code(r"""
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
    """),
    code(r"""
    f_real = M.frequency_metrics(real, real)
    print("identical spectra -> PSER = PSKLD = 0:", abs(f_real["pser"]) < 1e-12 and abs(f_real["pskld"]) < 1e-12)
    print("noise  -> PSER > 0:", M.pser(examples["noisy (σ = 0.05)"], real) > 0)
    print("frozen -> PSER < 0:", M.pser(examples["frozen"], real) < 0)
    print("the tables use KL(gen ‖ real); the reverse direction is stored too")
    h = len(real) // 2
    f_halves = M.frequency_metrics(real[:h], real[h : 2 * h])
    print(f"first vs second half of the real dance: PSER {f_halves['pser']:+.2f}  PSKLD {f_halves['pskld']:.2f}")
    """),
    md(r"""
    The real spectrum falls off steeply — human motion is smooth; the noisy one has a floor at
    high frequencies (flatter: higher entropy), the frozen one only its DC bin. The two KL
    directions differ by orders of magnitude on the frozen clip: $\mathrm{KL}(\text{real}\|\text{gen})$
    weighs every frequency the real clip has by $\log(p_{real}/10^{-8})$ where the frozen clip has
    nothing. The paper does not say which direction it reports; our tables use
    $\mathrm{KL}(\text{gen}\|\text{real})$, as Hernandez et al.'s code does for its "PSKL(gen, gt)".

    Note also: the spectra depend on the clip length (the FFT resolution is $f_s/T$), which is why
    the paper warns not to compare the 1-frame, 10 % and 50 % columns of Table 3 with each other.
    The last line is the **scale** to read our PSKLD values against: two halves of the *same*
    real dance already differ by a few tenths of a nat. Our test clips are 1–3 s at 30 fps, so a
    spectrum has a few dozen bins and each carries a large share of the power; the paper's
    PSKLD values (about $10^{-3}$) come from long AMASS sequences (HumanEva, MPI-Mosh) at a higher
    frame rate, with far more, mostly near-empty, bins. Compare our models with each other and
    with this real-vs-real floor, not with the paper's values.

    ## 3 · Diversity (Sec. 4.4.2)

    From the same initial condition, generate $S = 3$ sequences; the paper's diversity is the
    standard deviation across them, averaged over frames and features,

    $$
    \mathrm{div} = \frac{1}{TD}\sum_{t,d} \sqrt{\tfrac{1}{S}\textstyle\sum_s \left(x_{s,t,d} - \bar x_{t,d}\right)^2},
    \qquad
    \mathrm{APD} = \frac{2}{S(S-1)} \sum_{i<j} \frac{1}{T}\sum_t \lVert x_{i,t} - x_{j,t} \rVert_2 ,
    $$

    and the average pairwise distance (APD, DLow and later work) uses joint positions (metres).
    If the samples differ by independent noise of std σ, the expected population std of 3 draws is
    $\sigma\sqrt{2/3}\,\Gamma(3/2)/\Gamma(1) \approx 0.724\,\sigma$:
    """),
    code(r"""
    for sigma in (0.0, 0.01, 0.1):
        s = real[None] + sigma * torch.randn((3, *real.shape), generator=gen)
        joints = np.stack([Motion.from_features(v, FPS).joint_positions().reshape(len(v), -1).numpy() for v in s])
        print(f"σ = {sigma:<5}  diversity {M.diversity(s):.4f}  (0.724 σ = {0.724 * sigma:.4f})   APD {M.apd(joints):.3f} m")
    """),
    md(r"""
    A deterministic model (Q) has diversity exactly 0, whatever its quality; and noise is
    "diverse". Diversity only means something next to PSER (is the variation motion-like?) and
    the naturalness study.

    ## 4 · Beyond the paper: sliding feet, freezing, looping (Sec. 5)

    * **Foot skating**: the mean horizontal speed of the feet (ankles and balls) while they touch
      the ground (within 3 cm of their lowest height). A planted foot should not move.
    * **Freeze score**: the fraction of 1-s windows in which the mean joint speed is below 5 cm/s.
    * **Loop score**: the largest autocorrelation of the pose *velocity* at lags of 3 s or more
      (up to half the clip); 1 means the motion repeats itself exactly.

    Known answers: a frozen pose gliding at 1 m/s skates at 1 m/s and is not "frozen" by joint
    speed; the same pose standing still is frozen; the cyclic `run` clip repeated end to end is
    an exact loop; a random walk in pose space never repeats.
    """),
    code(r"""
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
    """),
    code(r"""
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
    """),
    md(r"""
    Real motion does not score 0 on foot skating, and not one common value either: the 15 real
    clips range from 0.06 m/s (jump) to 0.85 m/s (dance_b), median 0.32; the walk scores 0.16,
    the pivoting actions the most (spin 0.52, dance_b 0.85). Across clips the score is hardly
    related to how fast the body moves (correlation +0.20). The score is not calibrated: a foot
    counts as "in contact" whenever it is within 3 cm of its lowest height, which includes every
    pivot and the start and end of every swing, so how much a clip "skates" depends on its action.
    Read a model's foot skating only against real clips of the same action, and a value *below*
    the real clips is not evidence of better contact. `lab.plausibility.foot_skating`, used by
    notebook 06 and by the stored run below, is the calibrated measure: the most planted foot joint only, compared with the training
    corpus's own value. Likewise cyclic real actions (running) score high on the loop score;
    what the paper fears is a *ten-minute* rollout that settles into one short cycle.
    """, quotes=["0.06", "0.85", "0.32", "0.16", "0.52", "+0.20"]),
    md(r"""
    ## 5 · The stored experiment

    `python -m lab experiments` trained the model family on the CMU corpus's training subjects
    (plus their mirror images), **three times each from different seeds**, and evaluated every
    model, beside the three trivial predictors of Sec. 1 (hold the last frame, constant velocity,
    and a line through the last 8 frames), on the same clips of the **held-out test subjects**:
    every test clip of at least 4 s, cropped to its first 4 s, at most 8 per activity. Each figure
    is a mean over seeds and clips with a 95 % bootstrap interval (seeds and clips resampled,
    `lab.intervals`); a claim is called reproduced or contradicted only where the interval of the
    difference excludes 0. How it was run:
    """),
    code(r"""
    res = E.load_results()
    cfg = res["config"]
    print("command:", res["command"], "| commit", str(res["versions"]["git_commit"])[:10])
    print("training seeds:", cfg["seeds"], "| versions:", {k: res["versions"][k] for k in ("python", "torch", "numpy")})
    print(f"{cfg['steps']} Adam steps, batch {cfg['batch_size']} x {cfg['seq_len']} frames, lambda_vp = {cfg['lambda_vp']:g}; "
          f"long rollouts {cfg['long_s']:g} s; {res['timings_s']['total'] / 60:.0f} min, {cfg['workers']} models at a time on 1 thread each")
    tst = res["data"]["test"]
    print(f"train: {res['data']['train']['clips']} clips ({res['data']['train']['minutes']:g} min); test: {len(tst['clips'])} clips of "
          f"subjects {sorted(set(tst['subjects']))},", {c: tst["categories"].count(c) for c in dict.fromkeys(tst["categories"])})
    print("rows:", ", ".join(f"{n} ({r['parameters'] / 1e3:.0f} k params)" for n, r in res["models"].items()))
    tables = E.markdown_sections(res)
    """),
    md(r"""
    ### Table 2: representation power

    Ours beside the paper's ACCAD-trained models on HumanEva (the paper's CMU and MPI-Mosh
    columns are in `E.PAPER`). The data and the models differ by orders of magnitude, so compare
    **orderings**, not values; and compare every learned row with the trivial rows below it.
    $-\log P$ is the training loss without the VPoser term, as the paper defines it, with each
    model's own KL term (Ψ(KL) for the C-models and VQ), in nats per 32-frame window.
    """),
    code(r"""
    display(Markdown(tables["Table 2"]))
    E.plot_comparison(res, "e_rec")
    plt.show()
    """),
    md(r"""
    ### Table 3: motion frequency, and the spectra behind it

    From the first frame, the first 10 % and the first 50 % of each test clip, each model generates
    the rest of the clip 3 times; PSER/PSKLD compare each continuation with the real rest.
    """),
    code(r"""
    display(Markdown(tables["Table 3"]))
    E.plot_comparison(res, "pser")
    plt.show()
    """),
    code(r"""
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
    """),
    md(r"""
    ### Table 4: diversity, and the samples behind it

    Three continuations of the same first frame; the plot shows one feature (the pelvis height)
    of each row's three samples against the real clip.
    """),
    code(r"""
    display(Markdown(tables["Table 4"]))
    E.plot_comparison(res, "diversity", log=True)
    plt.show()
    E.plot_samples(ro["samples"], real_b, feature=2, fps=ro["fps"])
    plt.show()
    """),
    md(r"""
    ### Beyond the paper: ten-minute rollouts, judged for plausibility

    From the first frame of 8 test clips (one per activity), ten minutes of each row's raw output
    (no gravity), judged by `lab.plausibility.assess` (notebook 06): every measure calibrated on
    real held-out motion. The map shows, per row, the fraction of its rollouts (all seeds) that pass
    each measure; "plausible" means all of them.
    """),
    code(r"""
    display(Markdown(tables["Beyond the paper"]))
    E.plot_plausibility(res)
    plt.show()
    """),
    md(r"""
    ## 6 · The rollouts, side by side

    The first seconds of each row's ten-minute rollout (seed 0) from the first frame of a test clip
    (grey: the given frame, red: generated), in the world, on the floor. Press play; the slider
    scrubs.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    from lab.viz import MotionPlayer

    motions = [ro["long"][n][0] for n in ro["long"]]
    MotionPlayer(motions, labels=[E._disp(n) for n in ro["long"]], given_frames=1, width=900, height=360)
    """),
    md(r"""
    ## 7 · Which of the paper's claims reproduce here?

    `E.check_claims` judges each claim from the stored matrices (the same text ends
    `results/experiments.md`): each pair's difference, with its 95 % interval, is *reproduced* when
    the interval lies on the claimed side of 0, *contradicted* on the other side, *undecided* when it
    contains 0. The figure shows every pair, signed so that the claim holds to the right.
    """),
    code(r"""
    print("the figures the claims compare (means over seeds and clips; Tables 3-4 averaged over the 3 prefixes):")
    for n, r in res["models"].items():
        S = r["summary"]
        au = "" if r["latent_dim"] is None else f"  active units per seed {r['active_units']} of {r['latent_dim']}"
        print(f"  {E._disp(n):18s} |PSER| {S['abs_pser']['mean']:.2f}  PSKLD {S['pskld']['mean']:.3f}  "
              f"std {S['diversity']['mean']:.2g}  plausible {S['plausible']['mean']:.2f}{au}")
    display(Markdown(tables["claims"]))
    E.plot_claims(res["claims"])
    plt.show()
    """),
    md(r"""
    ## 8 · The KL claim, tested where it can be true

    Notebook 04 showed why Eq. 7's $\Psi$ and the plain KL coincide on this data: $\Psi'(s) = s/\sqrt{1+s^2}$
    is within 1 % of 1 once $s > 7$, and a window's KL is tens to hundreds of nats. So the
    family's C-αRes-GRU against C-αRes-GRU-stdKL cannot show a difference. `python -m lab experiments`
    therefore also runs a **KL regime study** (`results/kl_study.md`): the same model trained with
    $\Psi$(KL) and with the KL where $\Psi'$ falls below 1 — a large $\lambda_{KL}$ squeezes the KL
    towards a few nats; the per-element variant of the first author's later code applies $\Psi$ to a
    KL of a fraction of a nat — three seeds each.
    """),
    code(r"""
    kl = E.load_kl_study()
    E.show_study(kl)
    """),
    md(r"""
    ## 9 · A VQ baseline as strong as the paper's?

    VQ-αRes's posterior collapses in every seed of the family (Table 2: no active unit), so the
    C-models' wins over it are wins over a deterministic model. Its "posterior" sees only the past
    (Fig. A.1: $q(z_{i+1} \mid X_{1:i})$), and with the α-residual the decoder does well from the
    last frame alone, so the KL to $\mathcal{N}(0, I)$ buys it nothing. `python -m lab experiments`
    therefore also trains VQ-αRes with weaker KL terms (**the VQ collapse study**,
    `results/vq_study.md`): the paper's recipe, λ_KL = 0.1 and 0.01 in Eq. 7, and Ψ of the
    per-element KL (the later code's form, which kept the C-model's units in the KL study), three
    seeds each; every claim compares a weaker term with the paper's recipe.
    """),
    code(r"""
    vq = E.load_study("vq")
    E.show_study(vq)
    print("active units per seed:", {r: m["active_units"] for r, m in vq["models"].items()})
    """),
    md(r"""
    λ_KL = 0.01 keeps every unit of VQ-αRes active. Is the C-model still more diverse, and nearer
    the real motion's frequencies, than *that* VQ? The same claims as in section 7, with the
    family's VQ-αRes swapped for the study's λ_KL = 0.01 rows (the same training data, seeds and
    test clips, so the pairs stay paired):
    """),
    code(r"""
    for c in E.claims_against_study(res, vq, "psi-seq-0.01"):
        print(f"- [{c['verdict']}] {c['claim']}")
        for p in c["pairs"]:
            d = p["diff"]
            print(f"    {p['a']} {p['a_mean']:.3g} vs {p['b_mean']:.3g}: difference {d['mean']:+.3g} "
                  f"[{d['lo']:+.3g}, {d['hi']:+.3g}] -> {p['verdict']}")
    strong = vq["models"]["psi-seq-0.01"]["summary"]
    print(f"VQ-αRes at λ_KL = 0.01: e_rec {strong['e_rec']['mean']:.3f}, −log P {strong['neg_log_p']['mean']:.0f} "
          f"(zero velocity: {res['models']['zero-velocity']['summary']['neg_log_p']['mean']:.0f})")
    """),
    md("{CLAIMS_DISCUSSION}"),
    md(r"""
    ## Exercises

    Each exercise ends with what to put in `answer`; in the student edition a cell after it
    checks your answer (`lab.exercises.check`).
    """),
    exercise("07.1", r"""
    **Exercise 1.** Play `dance_b` backwards (`real.flip(0)`). What PSER and PSKLD does it get against the real
    clip, and why? What does that say about what the frequency metrics can and cannot see?
    *Answer:* `answer = (pser, pskld)`.
    """),
    solution_md(r"""
    **Solution 1.** Reversing time conjugates the Fourier coefficients up to a phase, $|\mathcal{F}(x_{T-1-t})(f)| =
    |\mathcal{F}(x_t)(f)|$, so every power spectrum is unchanged: PSER = PSKLD = 0 (up to rounding).
    The metrics see *which frequencies* a motion has, not their order or phase: a dance played
    backwards, or its frames' phases scrambled, is "perfect". That is why the paper adds
    diversity and a user study.
    """),
    solution_code(r"""
    import lab.exercises

    f_back = M.frequency_metrics(real.flip(0), real)
    print(f"dance_b backwards: PSER {f_back['pser']:+.1e}  PSKLD {f_back['pskld']:.1e}")
    lab.exercises.check("07.1", (f_back["pser"], f_back["pskld"]))
    """),
    exercise("07.2", r"""
    **Exercise 2.** Q has diversity exactly 0 in Table 4 yet a good $e_{rec}$ in Table 2. Why does the paper leave
    it out of Tables 3 and 4, and what would its PSER be if its rollout converged to a still pose?
    *Answer:* `answer =` that PSER (a number).
    """),
    solution_md(r"""
    **Solution 2.** Without sampling, the three "samples" are identical (diversity 0), and the paper found Q's
    rollouts leave the space of plausible poses quickly (Sec. 4.4), so it compared only models
    with the α-residual and sampling. Teacher forcing hides this: each step starts from a real
    frame. A rollout converged to a still pose has only DC power, $H \approx 0$, PSER $\approx -1$,
    the worst value on the "lack of variation" side (the frozen example of Sec. 2).
    """),
    solution_code(r"""
    pser_frozen = M.pser(examples["frozen"], real)
    print(f"PSER of the frozen dance: {pser_frozen:+.3f}")
    lab.exercises.check("07.2", pser_frozen)
    """),
    exercise("07.3", r"""
    **Exercise 3.** Compute PSKLD in both directions for the *noisy* and the *frozen* example. Which direction
    punishes noise more, and which punishes freezing more?
    *Answer:* `answer = (noise, freezing)`, each `"forward"` (KL(gen‖real), the tables' PSKLD) or `"reverse"` (KL(real‖gen)).
    """),
    solution_md(r"""
    **Solution 3.** Noise *adds* high-frequency power; $\mathrm{KL}(\text{gen}\|\text{real})$ weighs it by $\log(p_{gen}/p_{real})$ where
    the real clip has almost none, so for noise the forward direction is the larger one (printed
    below). The reverse direction explodes for freezing: it weighs the real clip's power by
    $\log(p_{real}/10^{-8})$ where the frozen clip has nothing.
    """),
    solution_code(r"""
    ratio = {}
    for name in ("noisy (σ = 0.05)", "frozen"):
        f = M.frequency_metrics(examples[name], real)
        ratio[name] = f["pskld"] / f["pskld_reverse"]
        print(f"{name:18s} forward {f['pskld']:.3g}   reverse {f['pskld_reverse']:.3g}   forward / reverse {ratio[name]:.3g}")
    worse = lambda r: "forward" if r > 1 else "reverse"
    lab.exercises.check("07.3", (worse(ratio["noisy (σ = 0.05)"]), worse(ratio["frozen"])))
    """),
    checklist(["I can compute each of the paper's metrics and say what value real, noisy and frozen motion get",
               "I compare e_rec with the copy-the-last-frame and constant-velocity yardsticks, PSKLD with the real-vs-real floor",
               "I read foot skating against the real clips' own score, never as 'lower is better'",
               "I can say which of the paper's claims reproduce on the stored run, and which do not"]),
]

# The discussion of the verdicts, written after reading the stored results/experiments.md.
CLAIMS_DISCUSSION = r"""
How to read these verdicts (the stored run above: every model from three training seeds, 41 clips of
the six held-out test subjects, models of ~0.2 M parameters trained for 2400 steps — the paper's *orderings*
at CPU scale, not a replication):

* **The α-residual lowers $e_{rec}$ — reproduced** in both families (C-LSTM 0.083 → C-αRes-LSTM
  0.017; VQ 0.095 → VQ-αRes 0.018), with intervals far from 0. But read the trivial rows: every
  α-residual model lands on the hold-the-last-frame figure (0.018), and **constant velocity
  (0.008) beats every learned model**, Q (0.012) included. The residual pulls each prediction 90 %
  of the way to the real input frame; that is what lowers $e_{rec}$, not forecasting.
* **$-\log P$**, the paper's negative ELBO with each model's own KL term: holding the last frame
  scores 15667 nats per window, below every stochastic model (C-αRes-GRU 16869). At this scale the
  C-models' ELBO is no better than a rule with no latent at all.
* **C-models have PSER nearer 0 than VQ-αRes and S — mixed, and contradicted in three of four
  pairs**: |PSER| 0.40 for C-αRes-GRU and 0.32 for C-αRes-LSTM against 0.29 for VQ-αRes and 0.33
  for S. VQ-αRes's figure is that of a deterministic model: its posterior collapsed in every seed
  (active units [0, 0, 0] of 32), so its three samples coincide. PSKLD barely separates anyone.
* **C-models are more diverse than VQ-αRes and S — reproduced** (std 0.004–0.006 against
  2.28e-05 and 3.74e-04 from one frame), against a collapsed VQ and a nearly deterministic S; every
  diversity here is ~20 times below the paper's 0.1.
* **Ψ(KL) against the standard KL in the family — undecided on both counts** (active units 0.85
  against 0.89, the ELBO equal within a nat): at a KL of tens of nats per window Ψ′ is 0.997, and
  the two terms train the same model. Section 8 tests the claim where Ψ′ is below 1, and there it
  holds: at λ_KL = 100 the standard KL collapses the posterior in every seed (3.17e-04 nats per
  window, no active unit) while Ψ(KL) stops where its gradient has halved (0.6 nats, Ψ′ 0.487)
  and keeps a few units and twice the diversity of λ_KL = 1; in the per-element form of the later
  code (Ψ′ 0.234) Ψ keeps most units in every seed, while the plain per-element KL collapses in two
  of three seeds. At λ_KL = 1000 both collapse.
* **A VQ as strong as the paper's (section 9).** Under the paper's recipe VQ-αRes keeps 0.1 nats
  per window and no active unit. A weaker KL term fixes it: at λ_KL = 0.01 every unit is active in
  every seed (a KL of 4737.3 nats per window), $e_{rec}$ falls to 0.014 and −log P to 15373, the
  first stochastic row below holding the last frame (15667); λ_KL = 0.1 keeps a fifth of the units,
  the per-element Ψ one unit of 32. Against that VQ the C-models are still more diverse
  (reproduced: 0.00428 and 0.00559 against 0.000304), and still not nearer the real frequencies
  (PSER mixed, PSKLD undecided): its posterior now follows the data, but its samples still hardly
  differ, as at λ_KL = 0.01 in notebook 08.
* **Beyond the paper: no row makes ten plausible minutes.** Every rollout of every row fails, the
  trivial ones included. The α-residual C-models, VQ-αRes and S stand still (`frozen_s`,
  `speed_w1` and `spread_m` fail in all 24 of their rollouts: frozen_s (24) in the table, a
  body standing in place in the player), C-LSTM crumples, VQ lies flat in the air, Q and C-LSTM
  fall into loops. The claim that the C-models' rollouts are plausible more often is undecided at
  0 against 0. The paper's recipe at this scale does not make perpetual motion; the shipped model
  of notebook 06 gets there only with the departures listed in the README.
"""

# numbers the discussion quotes from the outputs above it (checked by tests/test_notebook_conventions.py)
CLAIMS_QUOTES = ["0.083", "0.017", "0.095", "0.018", "0.008", "0.012", "15667", "16869", "0.40", "0.32", "0.29", "0.33",
                 "[0, 0, 0] of 32", "2.28e-05", "3.74e-04", "0.85", "0.89", "0.997", "3.17e-04", "0.487", "0.234",
                 "frozen_s (24)", "4737.3", "0.014", "15373", "15667", "0.00428", "0.00559", "0.000304"]

# ====================================================================== 08_ablations
NB08 = [
    md(r"""
    # 08 · Ablations: α-residual, KL weight, Charbonnier KL, GRU vs LSTM

    Four design choices of the paper's C-model, each one knob here:

    * the **α-residual** (Sec. 3.2): the network predicts a correction to the current frame,
      $\mathbf{n}_{i+1} = \alpha\,\mathbf{n}_i + (1-\alpha)\,f(\cdot)$ (normalised features); $\alpha = 0$
      is a plain autoregressive output, the paper uses $\alpha = 0.9$;
    * the **KL weight** $\lambda_{KL}$ in $\mathcal{L} = L_{rec} + \lambda_{KL}\,L_{KL} + \lambda_{vp} L_{vp}$;
    * the **KL term** (Sec. 3.3, Eq. 7): the standard $\mathrm{KL}(q\|\mathcal{N}(0, I))$ per window, the
      paper's Charbonnier-penalised $\Psi\big(\sum_t \mathrm{KL}_t\big)$, $\Psi(s) = \sqrt{1+s^2}-1$, which
      pushes less once the KL is small and is meant to avoid **posterior collapse** (latent units the
      decoder ignores), or Ψ of the per-element KL (the first author's later code, notebook 04);
    * the **RNN cell**, GRU or LSTM (Tab. 2–4 compare both).

    Set them with the sliders and press **Train**: a small two-stream VRNN (≈ 0.2 M parameters)
    trains for 400 steps on the CMU corpus's training subjects — once from **each seed** of the
    seed range (two by default), because one run cannot tell the effect of a knob from the noise of
    its random initialisation. Each run is evaluated with notebook 07's evaluator
    (`lab.experiments.evaluate`) on 15 four-second clips of the held-out subjects (two per activity),
    and 60 s of its motion from four of them are judged by the plausibility measures of notebook 06;
    its rollouts play below. Every run is cached on disk (`.cache/ablations/`), so going back to
    one you trained is instant. Instructors can fill the cache before class with
    `python -m lab ablations --grid` (48 configurations from 2 seeds) and list it with
    `python -m lab ablations --list`.
    """),
    header(["change one design choice of the C-model at a time (α-residual, λ_KL, KL term, cell) and train it from several seeds",
            "tell a knob's effect from seed noise by the spread over seeds",
            "read e_rec, PSER, diversity, active units and plausibility against one knob at a time",
            "explain why a low teacher-forced e_rec is no evidence of a good generator",
            "judge where the Charbonnier KL changes collapse and where it cannot"],
           "04 (the Charbonnier KL, collapse), 05 (training), 06 (plausibility) and 07 (the metrics).", 45, T08),
    code(r"""
    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from IPython.display import Markdown, display

    from lab import ablation as A
    from lab import experiments as E
    from lab.utils import seed_everything

    torch.set_num_threads(1)
    seed_everything(0)
    cfg = A.AblationConfig()
    print(cfg)
    print("seeds of each configuration (default):", A.DEFAULT_SEEDS)
    print("cache key:", len(A.config_key(cfg)), "hex digits; cache folder:", A.CACHE_DIR.relative_to(A.ROOT))
    """),
    md(r"""
    Besides the four knobs, a run fixes its seed and its size (steps, batch, widths, the test
    clips): the key hashes all of it **and** the source of the training and evaluation code, so an
    edited model never serves a stale cached row. The seeds of one configuration share everything
    but the seed.

    ## The controls
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    app = A.AblationApp()
    app.widget
    """),
    md(r"""
    Pressing **Train** calls `app.train()`, which trains the configuration once per seed of the
    `seeds` range (it keeps at least two). Here the notebook calls it itself, with the default
    configuration (the paper's: α = 0.9, λ_KL = 1, Ψ(KL) per window, GRU) and seeds 0 and 1, so
    the views above fill in even when the notebook runs unattended. (On a fresh clone this trains
    two models; later they are read from the cache. The numbers depend slightly on the CPU, hence
    no comparison of this cell's output in CI.)
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    rows = app.train()
    display(Markdown(A.rows_to_markdown(app.rows)))
    for r in rows:
        print(f"seed {r['seed']}: " + ("from the cache" if r["cached"] else f"trained in {r['train_s']:.0f} s"))
    """),
    code(r"""
    print("configuration as set:", all((r["alpha"], r["lambda_kl"], r["kl"], r["cell"]) == (0.9, 1.0, "charbonnier", "gru") for r in rows))
    print("seeds:", [r["seed"] for r in rows], "- one configuration:", len(A.configurations(rows)) == 1)
    print("every figure finite:", all(r[k] is not None and np.isfinite(r[k]) for r in rows for k in A.ROW_FIGURES))
    print("long rollouts judged per seed:", [len(r["failed_long"]) for r in rows])
    again = A.run_seeds(app.config(), app.seed_list(), log=lambda line: None)
    print("pressing Train again reads the cache:", all(r["cached"] for r in again))
    print("same rows:", all(a[k] == r[k] for a, r in zip(again, rows) for k in (*A.ROW_FIGURES, "key")))
    print("frames per cached rollout:", [len(m) for m in A.load_rollout(again[0])])
    """),
    md(r"""
    The running table gives each configuration's figures as the mean over its seeds and, in
    brackets, the lowest and the highest seed. The plot shows the figures against α (top) and λ_KL
    (bottom): a point is a configuration's mean over its seeds, its bar spans the seeds, the dots
    are the seeds (circles: Ψ(KL) per window, crosses: standard KL, triangles: Ψ per element; blue
    GRU, red LSTM). Each panel varies one knob: the α row shows the runs at the λ_KL you set (here 1),
    the λ_KL row those at your α (here 0.9), so no panel mixes in another setting of the knob it does
    not plot. Train a few more with the controls and watch the points appear:
    """),
    code(r"""
    A.figure_image(A.plot_rows(app.rows)[0, 0].figure)
    """),
    md(r"""
    ## One knob at a time, from two seeds: the stored sweep

    Two seeds of the same configuration already differ: how much, and is a knob's effect bigger?
    `results/ablations.json` holds the answer for the knobs the paper discusses, written by
    `python -m lab ablations --sweep --save results/ablations.json` (14 configurations around the
    paper's, each from seeds 0 and 1, at exactly these sizes; the command and commit are in
    `results/ablations.md`): α over 0, 0.5, 0.9, 0.99 and λ_KL over 0.01, 1, 100, each with Ψ(KL)
    and with the plain KL, plus the per-element Ψ and the LSTM at the paper's setting.
    """),
    code(r"""
    stored = A.load_stored()
    display(Markdown(A.rows_to_markdown(stored)))
    """),
    code(r"""
    A.figure_image(A.plot_rows(stored, metrics=("e_rec", "abs_pser", "diversity", "active_fraction", "plausible"))[0, 0].figure)
    """),
    code(r"""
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
    """),
    md("{SWEEP_DISCUSSION}"),
    md(r"""
    ## What the bigger stored run says

    `python -m lab experiments` (notebook 07) trained the same model at these widths six times
    longer (2400 steps), from three seeds, with 95 % intervals over seeds and 41 test clips. Its
    rows for the C-models, and the KL study's:
    """),
    code(r"""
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
    """),
    md(r"""
    ## Things to try

    * **α = 0** (no residual) against α = 0.9 and 0.99: $e_{rec}$, and the first generated frames in
      the player (the paper's "first-frame jump").
    * **λ_KL = 100**, standard KL and Charbonnier: how many active units are left, and what happens
      to the rollout? (The reconstruction term, summed over a 32-frame window in `lab.train`'s
      "step" units, is of order $10^4$, which is why the slider reaches $10^3$.)
    * **Ψ per element** at λ_KL = 1 against Ψ per window: the KL term of the later code.
    * **λ_KL = 0.001**: the KL barely constrains the posterior. Does diversity go up or down, and
      does the rollout stay plausible?
    * **More seeds** (a seed range up to 0–4): does the spread of your favourite figure shrink, or
      was a difference you saw between two configurations seed noise?
    * GRU against LSTM at the paper's setting.

    ## Exercises

    Each exercise ends with what to put in `answer`; in the student edition a cell after it
    checks your answer (`lab.exercises.check`).
    """),
    exercise("08.1", r"""
    **Exercise 1.** With α close to 1, $e_{rec}$ falls. Show that for α → 1 teacher-forced $e_{rec}$ tends to the
    error of notebook 07's zero-velocity row (copy the last frame), whatever the network does. Why is a low $e_{rec}$ then
    no evidence of a good *generator*?
    *Answer:* `answer =` a letter: as α → 1, teacher-forced $e_{rec}$ tends to (a) 0, (b) the copy-the-last-frame
    error, (c) the constant-velocity error, (d) a value that depends on the network.
    """),
    solution_md(r"""
    **Solution 1.** The prediction is $\hat{\mathbf{n}}_{i+1} = \alpha\mathbf{n}_i + (1-\alpha) f$; as α → 1 it
    tends to $\mathbf{n}_i$ for any bounded $f$, i.e. to the input frame, and $e_{rec}$ tends to
    the mean |frame difference| (the zero-velocity row's value). Under teacher forcing every step
    restarts from a real frame, so the model is never asked to keep a motion going; in a rollout
    the same model can slow down and freeze (see the freeze score), since each step keeps
    90 % of the previous frame and the network must supply all the motion through $1-\alpha$. Notebook 07
    measures both halves: constant velocity (0.008) predicts the next frame better than every learned
    model, and no model's ten-minute rollout passes the plausibility measures.
    """),
    solution_code(r"""
    import lab.exercises

    lab.exercises.check("08.1", "b")
    """),
    exercise("08.2", r"""
    **Exercise 2.** Why can a larger λ_KL *lower* diversity? Relate it to the active-unit count.
    *Answer:* `answer =` a letter: (a) the decoder gets more noise, (b) fewer latent units stay active, so samples
    differ only where the decoder ignores them, (c) the RNN forgets the seed, (d) training diverges.
    """),
    solution_md(r"""
    **Solution 2.** A large λ_KL makes it expensive for the posterior to move away from $\mathcal{N}(0, I)$; the
    cheapest solution sets $q(z\mid\cdot) = \mathcal{N}(0, I)$ for most units (their mean no longer
    depends on the data: inactive units) and lets the RNN carry the motion deterministically.
    The samples then differ only through units the decoder ignores, so they are alike.
    """),
    solution_code(r"""
    lab.exercises.check("08.2", "b")
    """),
    exercise("08.3", r"""
    **Exercise 3.** The Charbonnier penalty's gradient is $\Psi'(s) = s/\sqrt{1+s^2} < 1$. For a sequence KL of
    $s = 50$ nats, how much weaker is the push on the KL than with the standard term? Can Ψ then
    keep latent units from collapsing at the KL these models reach (hundreds of nats per sequence)?
    *Answer:* `answer =` the ratio $\Psi'(50) / 1$ of the two gradients.
    """),
    solution_md(r"""
    **Solution 3.** $\Psi'(50) = 50/\sqrt{2501} \approx 0.9998$: at 50 nats, and at the 62 nats per window the
    paper's model reaches at λ_KL = 1 (notebook 07's KL study: Ψ′ = 0.997), Ψ pushes almost exactly as
    hard as the standard KL (gradient 1), so it cannot change collapse there — and there is none to
    prevent: both keep most units active, and the study cannot tell them apart. Ψ differs only where
    the KL it sees is a few nats or less, where $\Psi'(s) \approx s$: a large λ_KL squeezes the KL there
    (at λ_KL = 100 the plain KL collapses every unit in every seed, while Ψ settles at 0.6 nats with
    Ψ′ ≈ 0.5 and keeps a unit or three), and so does the later code's per-element average (Ψ keeps
    0.85 of the units, the plain per-element KL collapses in two of three seeds). Notebook 04 shows
    the same on synthetic data; the stored sweep above shows it at 400 steps. `lab.kl.charbonnier_grad`
    computes Ψ'.
    """),
    solution_code(r"""
    from lab.kl import charbonnier_grad

    g50 = charbonnier_grad(torch.tensor(50.0, dtype=torch.float64)).item()
    print(f"Psi'(50) = {g50:.5f}")
    lab.exercises.check("08.3", g50)
    """),
    checklist(["I can train one configuration with the widgets and find it again in the cache",
               "I read each panel as one knob varied with the others held fixed",
               "I can explain why α → 1 lowers teacher-forced e_rec whatever the network learns",
               "I can say at which KL scale the Charbonnier penalty differs from the standard KL, and what that means for collapse",
               "I train a configuration from at least two seeds before I believe a difference between two configurations"]),
]


# The reading of the stored sweep (results/ablations.json), written after its run.
SWEEP_DISCUSSION = r"""
Two seeds of one configuration agree closely — the paper's configuration's $e_{rec}$ runs from 0.0205
to 0.0206 over its seeds, its active units from 0.83 to 0.88 — and the knobs move the figures far
more than that:

* **α decides $e_{rec}$**: 0.1064 at α = 0, 0.0586 at 0.5, 0.0150 at 0.99, and no seed of one value
  comes near another's. At α = 0.99 the posterior collapses (no active unit) and the samples stop
  differing: the residual carries the motion, and the latent is not needed.
* **λ_KL decides collapse**: at λ_KL = 100 no unit survives with either KL term (Ψ leaves 0.0623
  nats per window, the plain KL 0.0113); after 400 steps Ψ has not yet kept the unit or three that
  the 2400-step KL study of notebook 07 finds. At λ_KL = 0.01 every unit is active (a KL of
  1.15e+03 nats), and yet the samples are *less* diverse (0.00032, against 0.0045 at λ_KL = 1): the
  posterior has moved far from $\mathcal{N}(0, I)$ and its mean follows the data, but the noise the
  model samples hardly moves what it generates. Active units count what the posterior's mean
  carries, not how much the samples vary.
* **Ψ against the KL** at λ_KL = 1: 0.85 against 0.81 of the units, inside each other's seed range
  — the same model, as notebooks 04 and 07 found at this KL scale. Ψ per element keeps every unit
  (1.00).
* **No configuration makes 60 plausible seconds** (plausible 0.0 everywhere): the α-residual models
  freeze in place, α = 0 loops — the failures of notebook 07's ten-minute rollouts.
"""
SWEEP_QUOTES = ["0.0205", "0.0206", "0.83", "0.88", "0.1064", "0.0586", "0.0150", "0.0623", "0.0113", "1.15e+03",
                "0.00032", "0.0045", "0.85", "0.81", "1.00"]


def main(argv=None) -> int:
    """Write both notebooks, or only those named (``07`` / ``08``) on the command line."""
    which = set(sys.argv[1:] if argv is None else argv) or {"07", "08"}
    if "07" in which:
        write([md(CLAIMS_DISCUSSION, quotes=CLAIMS_QUOTES) if c.source == "{CLAIMS_DISCUSSION}" else c for c in NB07],
              "07_evaluation.ipynb")
    if "08" in which:
        write([md(SWEEP_DISCUSSION, quotes=SWEEP_QUOTES) if c.source == "{SWEEP_DISCUSSION}" else c for c in NB08],
              "08_ablations.ipynb")
    return 0


if __name__ == "__main__":
    sys.exit(main())
