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
# # 06 · Perpetual rollouts
#
# Generation is what the model was built for: given one frame (or a few), produce motion for
# as long as you like, one frame at a time, each new frame computed from the model's **own**
# previous output. Where the latent $z$ of each step comes from depends on the wiring
# (notebook 05, section 2):
#
# - **the paper's model** (Sec. 3.3): the encoder reads the model's own last output and $z$ is
#   drawn from that posterior, $z_{i+1} \sim q_\alpha(z \mid \hat{\mathbf{X}}_{1:i}) = \mathcal{N}(\mu_i, \sigma_i^2)$;
# - **the shipped model** (`posterior_sees_next`): its posterior also needs the frame it
#   predicts, which does not exist yet, so $z$ is drawn from a **prior**. Training pulled each
#   frame's posterior towards $\mathcal{N}(0, I)$; generation draws from a Gaussian process
#   fitted after training to the codes the posterior gives real motion, which keeps their
#   mean, variance and frame-to-frame correlation (section 0, `VRNNConfig.prior_process`). The
#   decoder, which also sees the current frame, turns $z$ into the next frame:
#
# $$
# \hat{\mathbf{x}}_{i+1} = \alpha\,\hat{\mathbf{x}}_i + (1-\alpha)\, f\big(z_{2:i+1}, \hat{\mathbf{X}}_{1:i}\big)
# $$
#
# (the paper's α-residual; the shipped model pulls towards a linear forecast from the last
# three frames instead of $\hat{\mathbf{x}}_i$, notebook 05, section 3).
#
# Whether that prior stands in well for the posteriors the decoder saw in training, over
# thousands of steps of its own output, is what this notebook measures.
#
# 0. where $z$ comes from: the codes of real motion, white $\mathcal{N}(0, I)$ draws, and the
#    fitted process, and what each does to a rollout;
# 1. pick a seed clip, frame, number of samples, length and random seed, and play the samples
#    next to the real clip (`lab.apps.rollout_app`); how fast do samples from one frame part ways?
# 2. a **10-minute** rollout from the walk clip: the plausibility verdict, snapshots once a
#    minute, the nearest activity of the corpus per minute, and the whole rollout in the player;
# 3. the same from held-out clips: the DeepMimic test clips and clips of the CMU corpus's
#    validation subjects;
# 4. what a viewer sees: the gait beside the real clip, every 0.2 s; the limbs' speed against the
#    body's (gait energy); whether the motion follows its seed; a classifier as the viewer;
# 5. what the measures say, including what still fails.
#
# The same from a terminal: `python -m lab generate --seed-clip walk --minutes 10 --out walk10.npz`;
# the full evaluation over every validation seed is `make benchmark` (`benchmarks/perpetual_rollout.py`;
# the test subjects are scored once per shipped model, by `make benchmark-test`).

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - generate rollouts of any length from any seed frame, with the widget panel and with `lab.generate.rollout`
# - measure how fast samples from one frame diverge, against the distance of two unrelated real poses
# - read the plausibility verdict of a 10-minute rollout measure by measure, with snapshots and the per-minute activity timeline
# - watch the gait beside the real clip every 0.2 s, and measure what the eye sees: gait energy, the seed response, a classifier test
# - say what holds of the paper's claim of unbounded, varied, natural motion for the shipped model, and what fails
#
# **Prerequisites.** 05 (the model and where z comes from); 07 explains the metrics in more depth, 02b the corpus.
#
# **Time.** about 45 min on a 2-core laptop (executing the notebook: 369 s, measured).

# %%
import tempfile
import time
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Image, display

from lab.apps.rollout_app import RolloutApp, RolloutRequest, make_rollouts, rollout_each
from lab.data import TEST, corpus_manifest, load_corpus, load_sample
from lab.eval import realism
from lab.eval.benchmark import (
    GAIT_RANGE,
    benchmark_reference,
    deepmimic_category,
    distinct_categories,
    divergence_curve,
    divergence_time,
    evaluate_rollout,
    evenly,
    median_speed,
    plot_timeline,
)
from lab.eval.plausibility import assess, longest_airborne, lowest_joint_height
from lab.eval.rollout_stats import (
    angular_speed,
    pelvis_height,
    per_window_stats,
    plot_summary,
    reference_stats,
)
from lab.generate import rollout
from lab.models import load_pretrained
from lab.utils import seed_everything
from lab.viz import MotionPlayer, plot_frames, plot_gait_strip, plot_trajectory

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

# %% [markdown]
# ## 0 · Where z comes from
#
# Training gives each frame's posterior $q(z_{i+1} \mid \mathbf{X}_{1:i}, \mathbf{x}_{i+1})$ a KL
# to $\mathcal{N}(0, I)$, frame by frame. Read literally, generation would then draw a fresh
# $z \sim \mathcal{N}(0, I)$ every frame ("white" draws). But the codes the posterior gives real
# motion are not independent from one frame to the next: below, the posterior means of the
# shipped model on windows of the validation subjects (never trained on), their autocorrelation
# over the lag, averaged over the 40 latent dimensions with each dimension's variance as its
# weight. The generation prior the model ships with
# (`prior_process = "fitted"`, `lab.models.latent_process`) is a Gaussian process fitted to those
# codes after training: per dimension a slow AR(1) part plus white noise, with the codes' mean,
# variance and lag-1 autocorrelation, drawn with one $\mathcal{N}(0, 1)$ per dimension and frame
# like the white draws. The shipped model stretches the slow part: `prior_timescale = 8` keeps
# it eight times longer than the codes' own (each dimension's $\phi \to \phi^{1/8}$ at the same
# variances), because with the codes' own timescale the body walked slower than the corpus's
# walkers and stayed in one activity (README, known limitations).

# %%
from lab.eval.benchmark import one_step_windows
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

# %% [markdown]
# What the two priors do to a rollout: three minutes from the first frame of the walk clip, the
# same seed, the same weights (`model.with_white_prior()` is the shipped model drawing white
# $z$), measured by the plausibility verdict of section 2.

# %%
# NBVAL_IGNORE_OUTPUT
# Three minutes amplify float rounding, so the last digit of these figures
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

# %%
(white_speed, white), (fitted_speed, fitted) = prior_runs.values()
print(f"white: plausible {white.ok}, failing {white.failed()}; fitted: plausible {fitted.ok}; "
      f"white slower than fitted: {white_speed < fitted_speed}")

# %% [markdown]
# The posterior's means of real motion stay correlated for a second and more; its samples (the
# means plus the posterior's own noise) keep part of that, and the fitted process follows the
# samples, while white draws forget everything from one frame to the next. Handed white draws,
# the shipped decoder gets another walk's code each frame: above, the body moves slower (about
# 0.23 m/s), its feet slide more than three times as far as the threshold allows (`skating`
# about 9.6, at most 2.9), it jitters (about 3.1, at most 2.3) and it hardly changes its pose
# (`spread_m`, `loop`). From the fitted process the same weights walk at about 0.49 m/s without
# the jitter, but still fail two measures: the feet slide about twice as far as real feet do
# (`skating` about 5.6) and sink a little deeper into the floor (`penetration_m`). An earlier
# recipe drew white $z$ and held the feet down with a foot-contact term instead, which made the
# body shuffle at 0.18 m/s (`docs/history/RECIPES.md`; `lab/pretrained/ABLATION.md` has both
# rows).

# %% [markdown]
# ## 1 · Rollouts you choose
#
# Choose with the controls and press **Generate**. The first figure is the real clip from the
# seed frame on (blue; the real clips last only a few seconds), then the samples: grey for the
# given frames, red for generated ones (the colours of the paper's user study). The same
# random seed gives the same motion; another seed, another continuation. Below, the default
# choice runs once without a click (the button calls this same `app.generate()`).

# %%
# NBVAL_IGNORE_OUTPUT
# (the app prints into its own output area; outside a browser nbval sees that as plain output)
app = RolloutApp(model, RolloutRequest(clip="walk", seed_frame=0, prefix_frames=1, samples=3, seconds=8.0, seed=0))
motions = app.generate()

# %%
# NBVAL_IGNORE_OUTPUT
display(app.widget)

# %%
walk = load_sample("walk").resample(FPS)
print("samples:", len(motions), "| frames each:", sorted({len(m) for m in motions}))
print("each starts at the seed frame:", all(bool(torch.allclose(m.rot[0], walk.rot[0])) for m in motions))
print("samples differ from each other:", not torch.allclose(motions[0].rot[-1], motions[1].rot[-1]))
print("finite:", all(bool(torch.isfinite(m.rot).all() and torch.isfinite(m.trans).all()) for m in motions))

# %%
fig, ax = plt.subplots(figsize=(6, 5))
plot_trajectory([app.truth, *motions], labels=[app.truth.name] + [m.name for m in motions],
                colors=["#1f77b4", "C1", "C2", "C4", "C5", "C6", "C7"][: len(motions) + 1], ax=ax, arrows=4)
ax.set_title("top view of the pelvis paths")
plt.show()

# %% [markdown]
# **Diversity.** Samples from one frame share everything but their noise. How far apart are
# their *poses* over time? `lab.eval.benchmark.divergence_curve` takes the heading-free poses (21
# joints relative to the pelvis, turned to face one way) and gives the mean over pairs of
# samples of the RMS joint distance at each frame. For scale: two random poses of the training
# corpus from different clips are a median 0.19 m apart (the dotted line); the benchmark counts the
# samples as *diverged* once the curve passes half of that (`divergence_time`, target: within
# 5 s). A model that ignored its noise would stay at 0.

# %%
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

# %% [markdown]
# The four samples part after about five and a half seconds (5.50 s: just over the benchmark's
# 5-s target from this seed; `make benchmark` takes the median over its validation seeds,
# `lab/pretrained/README.md`). Their poses are 7 cm apart within the first second and hover
# under the "diverged" line for a few seconds, then rise to 10–18 cm (10.5 cm at 30 s), around
# the distance of two unrelated poses of the corpus (19 cm), dipping below the line now and
# then (to 4 cm at 24 s): the noise changes the motion, but the samples keep doing similar things. The paths say
# what: four walks that wander, loop and turn back, ending between 1 and 11 m from the start
# after 30 s, none the straight 0.93 m/s walk of the seed.
# Whether each sample is a plausible motion is the next section's question.

# %% [markdown]
# ## 2 · Ten minutes
#
# The real test of "perpetual": 10 minutes (18 000 frames at 30 fps) from the first frame of
# the walk clip. Generation runs one frame at a time without autograd, so this takes about a
# second, not minutes: for this model `rollout` runs the same step compiled to machine code
# (`lab.models.vrnn_compiled`, with numba). The model's own `step` in torch spends most of a
# step dispatching a few dozen tiny tensor ops; compiled, a step costs its arithmetic. The two
# agree to float rounding on the first frames; over minutes rounding sends them apart, as it does
# in any chaotic system, while the motion stays of one kind (`tests/test_generate.py`).
#
# `rollout` also applies **gravity** (`lab.motion.gravity`, the lab's constraint, not the paper's): a
# body whose every joint stays more than 10 cm above the floor for 0.6 s falls from rest at
# $g$ until it lands, and the floor holds every joint above 7 cm below it. Neither ever acts on
# the real clips the measures below are calibrated on (their longest airborne stretch is
# 0.47 s, their deepest joint 6.7 cm below the floor). Without it the shipped model now and
# then stays off the floor for seconds (section 3 shows where); `rollout(..., gravity=None)` shows the
# model's raw output, and `lab/pretrained/README.md` records the benchmark both ways.

# %%
# NBVAL_IGNORE_OUTPUT
minutes = 10
start = time.perf_counter()
long = rollout(model, walk[:1], int(minutes * 60 * FPS), seed=0, progress=True)[0]
took = time.perf_counter() - start
print(f"{len(long) - 1} frames ({minutes} min) in {took:.1f} s = {(len(long) - 1) / took:.0f} frames/s at batch 1")

# %% [markdown]
# **Does it look like a person?** Finite numbers and a pelvis inside a height band are not
# enough: a body can float in mid-air, head down, crumpled, and pass them. The verdict below
# (`lab.eval.plausibility.assess`) looks at what a viewer sees: ground contact (the lowest joint
# within 10 cm of the floor), the longest airborne stretch, floor penetration, the head above
# the pelvis, foot skating, jitter, the distance from each pose to the nearest real pose of
# the CMU training corpus, freezing, the pelvis-speed distribution, the stature distribution
# (how high the pelvis stands above the lowest joint: a body that crouches or lunges for
# minutes keeps its feet on the floor and every pose near some real pose, and only this sees
# it), the pose spread per minute and loops. Every threshold comes from the distribution of the
# same measure over real clips of the validation subjects, most at 1.5 × its 90th percentile
# (`lab.eval.plausibility.RULES`; `lab/eval/plausibility_calibration.json` has the figures): a
# typical real clip passes with room to spare, a figure far outside real motion fails, and each
# measure fails on constructed bad motion (`tests/test_plausibility.py`).

# %%
# NBVAL_IGNORE_OUTPUT
# Ten minutes amplify float rounding, so the last digit of a figure moves
# with the CPU's float kernels (the verdict below does not)
v_walk = assess(long)
print(v_walk.table())

# %%
print("plausible:", v_walk.ok, "| fails:", ", ".join(v_walk.failed()) or "none")

# %% [markdown]
# Snapshots, one per minute: the body after 0, 1, 2, ... 10 minutes of its own output, and
# below, 1.6 s in the middle of the rollout (every 4th frame), to see the gait.

# %%
fig, axes = plt.subplots(2, 1, figsize=(15, 6.5))
plot_frames(long, frames=[int(m * 60 * FPS) for m in range(11)], ax=axes[0], given_frames=1,
            title="minutes 0, 1, ..., 10 of the rollout")
mid = int(5 * 60 * FPS)
plot_frames(long, frames=list(range(mid, mid + 48, 4)), ax=axes[1], given_frames=1,
            title="1.6 s at minute 5, every 4th frame")
plt.tight_layout()
plt.show()

# %% [markdown]
# Over time: the pose spread per minute (against the training data's), the pelvis height, the
# walking speed and the path seen from above (`lab.eval.rollout_stats.plot_summary`).

# %%
stats_ref = reference_stats(load_corpus("train", fps=FPS), fps=FPS)
per_min = per_window_stats(long, window_s=60.0)
plot_summary(long, stats_ref)
plt.tight_layout()
plt.show()

# %%
# NBVAL_IGNORE_OUTPUT
# (ten minutes of a chaotic rollout: another CPU's float rounding changes the late minutes' figures a
# little; the asserts hold the properties the text relies on)
spread_per_min = per_min["pose_std"] / stats_ref.pose_std
print("per-minute pose std / data's:", np.round(spread_per_min, 2).tolist())
print("per-minute mean speed (m/s):", np.round(per_min["speed_mean"], 2).tolist())
assert (spread_per_min > 0.25).all() and (spread_per_min < 1).all()  # keeps moving, less than the data
lo, hi = ref.walking.speed_range
assert lo < np.median(per_min["speed_mean"]) < hi  # a walk: inside the corpus's walking speeds

# %% [markdown]
# **What is it doing, minute by minute?** `lab.eval.benchmark.minute_categories` names each minute
# by the activity category of the corpus (walk, run, dance, jump, sport, acrobatics, everyday)
# whose short windows of motion lie nearest: one query per second, a weighted vote per minute
# (the classifier and its calibration are described in `lab.eval.benchmark`). `evaluate_rollout`
# computes it with the verdict and the walking figures.

# %%
r_walk = evaluate_rollout(long, "walk", ref)
r_walk.name = "walk"
print("per-minute categories:", r_walk.timeline)
print(f"median walking speed {r_walk.median_speed:.2f} m/s (corpus walking: {ref.walking.speed_range[0]:.2f}-"
      f"{ref.walking.speed_range[1]:.2f}); turning {r_walk.turning:.0f} deg/min "
      f"(corpus: {ref.walking.turning_range[0]:.0f}-{ref.walking.turning_range[1]:.0f})")

# %% [markdown]
# **The whole rollout in the player.** The player computes the joint positions once and sends
# one frame at a time to the browser, so ten minutes play as smoothly as ten seconds (drag the
# slider to any minute; the ground trail is the whole path). It needs a running kernel; the
# committed notebook holds only the first frame.

# %%
# NBVAL_IGNORE_OUTPUT
MotionPlayer([long], labels=["walk seed, 10 min"], given_frames=[1], width=720, height=380)

# %% [markdown]
# ## 3 · From held-out clips
#
# The same from the first frame of clips never seen in training: the three DeepMimic **test**
# clips and six clips of the CMU corpus's **validation subjects**, one per activity category
# (the course looks at validation subjects; the test subjects are scored once per shipped model,
# by `make benchmark-test`). One 10-minute rollout each, all run as one batch
# (`lab.apps.rollout_app.rollout_each`).
#
# The DeepMimic clips (and the walk seed above) come from another retarget than the corpus:
# their collars are identity, where the corpus's retarget holds them at one fixed rotation
# (likewise its toes and spine2), tens of standard deviations away. The network never saw
# those joints move, so `rollout` gives them the corpus's rotation before the model sees the
# seed, turning the shoulders back so the arms keep pointing where they did
# (`SequenceModel.conform_seed`; without it this model launched the body about 6 m in its
# first second from every DeepMimic seed). The frames it returns start with the seed as given,
# so the collars turn once, between the seed frame and the first generated one.

# %%
CMU_VAL = ["15_01", "111_23", "111_05", "56_02", "83_42", "111_17"]  # walk, run, dance, sport, jump, everyday
category = {c_["clip"]: c_["category"] for c_ in corpus_manifest()["clips"]}
val_clips = load_corpus("val", fps=FPS)
cmu = {m.name: m for m in val_clips if m.name in CMU_VAL}
seeds = [(n, category[n], cmu[n]) for n in CMU_VAL] + [(n, deepmimic_category(n), load_sample(n).resample(FPS))
                                                      for n in TEST]
for n, cat, m in seeds:
    print(f"{n:9s} {cat:10s} {m.duration:5.1f} s")

# %%
# NBVAL_IGNORE_OUTPUT
start = time.perf_counter()
held = rollout_each(model, [m[:1] for _, _, m in seeds], int(10 * 60 * FPS))
print(f"{len(held)} x 10 min in {time.perf_counter() - start:.1f} s")

# %%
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

# %% [markdown]
# The walk rollout of section 2 and the first held-out rollout (15_01) draw the **same noise**
# (`rollout_each` gives seed motion $k$ the noise of `rollout`'s sample $k$) from two different
# first frames. The check: the body joints' rotations of the two rollouts, second by second (the root differs: each rollout lives in its own seed's
# world frame). When they meet depends on float rounding (the two rollouts run at different
# batch sizes), so another CPU gives another second; that they meet, and stay together, does not.

# %%
# NBVAL_IGNORE_OUTPUT
d_same = (long.rot[:, 1:] - held[0].rot[:, 1:]).abs().amax(dim=(1, 2, 3))  # largest 6D difference per frame
apart = np.nonzero(d_same.numpy() > 1e-3)[0]
meet = int(np.ceil((apart[-1] + 1) / FPS)) if len(apart) else 0
print(f"walk vs {seeds[0][0]} (same noise): the same motion (body joints within 1e-3) from second "
      f"{meet} of {len(long) / FPS:.0f} on")

# %%
backend = matplotlib.get_backend()
path = plot_timeline(results, Path(tempfile.mkdtemp()) / "timeline.png", categories=ref.classifier.categories,
                     title="nearest corpus category per minute, 10-minute rollouts (row: the seed clip)")
matplotlib.use(backend)  # plot_timeline writes a file through matplotlib's Agg backend; back to inline figures
display(Image(filename=str(path)))

# %%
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

# %%
fig, axes = plt.subplots(len(held), 1, figsize=(14, 3.0 * len(held)))
for ax, (name, cat, _), m in zip(axes, seeds, held):
    plot_frames(m, frames=[int(k * 60 * FPS) for k in (0, 2, 4, 6, 8, 10)], ax=ax, given_frames=1, spacing=1.2,
                title=f"{name} ({cat}): minutes 0, 2, 4, 6, 8, 10")
plt.tight_layout()
plt.show()

# %% [markdown]
# **What gravity did.** The same nine rollouts without it (`gravity=None`: the model's raw
# output, the same noise), and where `lab.motion.gravity` first acted in each: the verdicts side by
# side, then the frames around the first fall of the rollout that stayed longest in the air.

# %%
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

# %%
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

# %% [markdown]
# ## 4 · What a viewer sees
#
# The verdict's measures look at one property at a time: the floor, the feet, the pose's distance
# to some real pose. None of them compares how much the **limbs** move with how fast the body
# travels, or whether the motion still does what its seed did, and a body that slides forward on
# still legs passes them. First, look: three seeds, the real clip from its first frame on beside
# the rollout from the same frame, then the rollout before minutes 1, 5 and 10, a figure every
# 0.2 s seen from the side (`lab.viz.plot_gait_strip`: the view turned with the body's heading,
# the pelvis's own travel kept, left limbs blue and right limbs red).

# %%
for (name, cat, real), m in list(zip(seeds, held))[:3]:
    rows = [(real, 0, f"{name} ({cat}), the real clip from its first frame"),
            (m, 0, "the rollout from the same frame")]
    rows += [(m, int(k * 60 * FPS) - round(2.2 * FPS) - 1, f"the rollout before minute {k}") for k in (1, 5, 10)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(14, 2.2 * len(rows)))
    for ax, (motion, start, title) in zip(axes, rows):
        plot_gait_strip(motion, start=start, seconds=2.2, step_s=0.2, ax=ax, title=title)
    plt.tight_layout()
    plt.show()

# %% [markdown]
# From its first frame the rollout walks, whatever the seed: from the walk it strides out
# faster than the real walker (3.18 m in 2.2 s, where the clip goes 2.15 m), and from the run and
# the dance seeds it walks off too. By the end of the first minute all three stand on bent knees
# and their legs keep nearly one pose from figure to figure while the pelvis drifts (0.26, 0.39
# and 0.22 m in 2.2 s). At minutes 5 and 10 they go 0.4 to 1.2 m in 2.2 s, still on bent knees,
# with short steps or none: a shuffle, or a glide. In the player below the run clip and its
# rollout play side by side.

# %%
# NBVAL_IGNORE_OUTPUT
(run_name, _, run_real), run_gen = seeds[1], held[1]
MotionPlayer([run_real, run_gen[: len(run_real)]], labels=[f"{run_name}, real", f"{run_name}, rollout"],
             given_frames=[1, 1], width=720, height=380)

# %% [markdown]
# **Gait energy** (`lab.eval.realism.gait_curve`): cut a motion into 2-s windows, and in each take
# the pelvis speed and the limbs' speed (the mean speed of the 21 joints relative to the pelvis,
# in the body's heading frame). Real people swing their limbs faster the faster they go; binned
# by pelvis speed, the median limb speed is a curve, and a motion's **gait energy** in a bin is
# its median over the training corpus's there (target of `make benchmark`: 0.75-1.33 in every
# bin the motion reaches).

# %%
train_clips = load_corpus("train", fps=FPS)
curve = realism.corpus_gait_curve(FPS)
curves = {"training subjects": curve, "validation subjects": realism.gait_curve(val_clips),
          "the 10 rollouts": realism.gait_curve([long, *held])}
mid = np.array([(a + b) / 2 for a, b in zip(curve.bins[:-1], curve.bins[1:])])
fig, axes = plt.subplots(1, 2, figsize=(13, 4))
for (name, cv), style in zip(curves.items(), ["k-", "C0--", "C3o-"]):
    axes[0].plot(mid, cv.limbs, style, label=name)
energy = realism.gait_energy([long, *held], curve)
real_energy = realism.gait_energy(val_clips, curve)
axes[1].plot(mid, list(real_energy.values()), "C0s--", label="validation subjects")
axes[1].plot(mid, list(energy.values()), "C3o-", label="the 10 rollouts")
axes[1].axhspan(*GAIT_RANGE, color="g", alpha=0.12, label="target band")
axes[0].set(xlabel="pelvis speed (m/s, 2-s window)", ylabel="limb speed (m/s, median)", title="gait curves")
axes[1].set(xlabel="pelvis speed (m/s, 2-s window)", ylabel="over the training subjects'", title="gait energy",
            ylim=(0, 1.6))
for ax in axes:
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
plt.tight_layout()
plt.show()
print("gait energy per pelvis-speed bin (m/s):")
for b, g, r in zip(energy, energy.values(), real_energy.values()):
    if not (np.isnan(g) and np.isnan(r)):
        print(f"  {b:>8s}  rollouts {g:4.2f}   validation clips {r:4.2f}")

# %%
scored = [v for v in energy.values() if not np.isnan(v)]
assert max(scored) < GAIT_RANGE[0] and all(GAIT_RANGE[0] < v < GAIT_RANGE[1]
                                           for v in real_energy.values() if not np.isnan(v))

# %% [markdown] quotes=["0.94", "1.18", "0.15", "0.39"]
# The validation subjects' limbs move as the training subjects' do at every pelvis speed (gait
# energy 0.94 to 1.18), so the curve is a property of people, not of one set of clips. The
# rollouts' limbs move 0.15 to 0.39 times as fast as real limbs at the same pelvis speed, in
# every bin: the strips' glide, as a number. No measure of section 2's verdict sees it.

# %% [markdown]
# **Seed response** (`lab.eval.realism.seed_response`): give the model the first second of a
# real validation clip, let it go on, and compare the next 5 s with the clip's own continuation:
# the pelvis speed and the limb speed of each, and over the clips their rank correlation
# (Spearman; target >= 0.6 for both) and the median ratio of rollout to real.

# %%
# NBVAL_IGNORE_OUTPUT
responses = realism.seed_response(model, realism.response_seeds([(m, category[m.name]) for m in val_clips]))
summary = realism.response_summary(responses)
fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for ax, (i, part) in zip(axes, enumerate(("pelvis", "limb"))):
    real_s = [r.real[5.0][i] for r in responses]
    gen_s = [r.rollout[5.0][i] for r in responses]
    ax.scatter(real_s, gen_s, s=14)
    top = max(max(real_s), max(gen_s)) * 1.05
    ax.plot([0, top], [0, top], "k:", lw=0.8)
    ax.set(xlabel="the real clip's next 5 s (m/s)", ylabel="the rollout's next 5 s (m/s)",
           title=f"{part} speed: Spearman {summary['spearman'][5.0, ('pelvis', 'limbs')[i]]:.2f}, "
                 f"median ratio {summary['ratio'][5.0, ('pelvis', 'limbs')[i]]:.2f}")
plt.tight_layout()
plt.show()
print(f"{len(responses)} validation clips of >= {realism.PREFIX_S + 10:g} s; over the next 5 s: " + "; ".join(
    f"{q} Spearman {summary['spearman'][5.0, q]:.2f}, median ratio {summary['ratio'][5.0, q]:.2f}"
    for q in ("pelvis", "limbs")))

# %% [markdown] quotes=["0.44", "0.54", "2.95", "0.39", "21"]
# Over the 21 validation clips long enough for the test, the real clips either stand (a pelvis
# under 0.3 m/s) or walk (0.6 to 0.8 m/s); the rollouts move their pelvis at 0.25 to 1 m/s
# whatever their clip did, and their limbs at a third of the clips' speed or less. The rank
# correlations, 0.44 (pelvis) and 0.54 (limbs), are below the target's 0.6; the median rollout
# moves its pelvis 2.95 times as fast as its clip and its limbs 0.39 times as fast. The model
# follows its seed a little for a few seconds; after that (section 3) it forgets it.

# %% [markdown]
# **A classifier as the viewer** (`lab.eval.realism.two_sample_test`): a small network learns to
# tell 2-s windows of half of the rollouts from windows of training-subject clips, and is scored on
# the other rollouts against the validation clips (no clip on both sides). Balanced accuracy 0.5
# means it cannot tell them apart; 1.0, it always can. Two controls say what real motion scores
# on the same test: real clips of other subjects (the validation subjects against the training
# subjects) and the two halves of the same clips (target of `make benchmark`: at most 0.80, and
# within 0.05 of the other-subjects control).

# %%
# NBVAL_IGNORE_OUTPUT
rolls = [long, *held]
verdict = realism.two_sample_test(rolls[::2], rolls[1::2], train_clips[::2], val_clips)
controls = realism.classifier_controls(evenly(train_clips, 60), val_clips)
print(f"rollouts against real clips:            {verdict}")
for name, res in controls.items():
    print(f"control, {name + ':':30s} {res}")

# %%
assert verdict.low > 0.9 and controls["other subjects"].accuracy < 0.8 and controls["split halves"].accuracy < 0.7

# %% [markdown] quotes=["0.997", "0.575", "0.587"]
# The classifier tells the rollouts' windows from real ones almost every time (balanced accuracy
# 0.997). Real clips of other subjects score 0.575 on the same test and two halves of the same
# clips 0.587: the test does not merely tell one group of people, or a clip's start from its
# middle, apart. The target of `make benchmark` (at most 0.80, and within 0.05 of the
# other-subjects control) is far away.

# %% [markdown] quotes=["5.59", "0.0615", "0.14", "0.665", "1.14", "0.49", "0.67", "1 of 10"]
# ## 5 · What the measures say
#
# **From the walk seed the shipped model fails the verdict on two of its 13 measures** and
# passes the others, two of them barely:
#
# - **foot skating**: 5.59 × the corpus's, where the threshold is 2.9 × (1.5 × the 90th
#   percentile of real validation clips): the feet slide about twice as much as in real motion;
# - **floor penetration**: the feet go 3.4 cm below the floor, a few tenths of a millimetre
#   deeper than the threshold allows;
# - it stays on the floor (`ground_contact` 1, never in the air) and upright, with the statures
#   of real people (`stature_w1`); each pose is near a real one (`nearest_pose` 0.665 × the
#   held-out clips'); it never freezes, and `jitter` is about 1.14 (at most 2.3). The pose
#   spread per minute (0.0615 m) and the loop figure (0.14) sit at their thresholds: the body
#   varies its pose less than real people do, and comes back to where it was.
#
# **It walks**: a median 0.49 m/s from this seed, inside the corpus's walking range, turning
# about as often as real walkers; the per-minute mean speeds stay at 0.42–0.76 m/s and the
# speed panel shows a stop-and-go walk, wandering some 50 m in ten minutes (the top view). Its
# one-step forecast beats copying the last frame and constant velocity in $e_{rec}$ (notebook
# 05, section 5).
#
# **What a viewer sees** (section 4) is what the verdict's measures miss: the limbs move a
# quarter as much as a real person's at the same pelvis speed, so the body slides along on bent
# legs; a small classifier tells its windows from real ones almost every time; and the motion
# hardly follows its seed.
#
# **From the held-out seeds** the verdicts are the same: every one of the 9 rollouts fails
# skating, most of them penetration, some the pose spread and the loop figure. **Gravity** acted
# in 7 of the 9, first between 94 and 583 s in, and changed no verdict but `airborne_s`: without
# it two of them (111_17, dance_b) stay off the floor for almost 4 s; with it each comes down
# after 0.67 s. Look at what it caught (the frames above): in 111_17, five minutes in, the body
# **sits down on a chair that is not there** (the corpus's everyday clips sit on chairs that the
# motion capture does not record), thighs level, feet off the floor. Gravity drops it, and the
# model answers with two hops of 0.4 m before it stands. Whatever the first frame — a run, a
# dance, a jump, a kick — the snapshots show the same standing, walking body from minute 2 on,
# and every rollout has a median speed of 0.47–0.53 m/s. The model **forgets its seed**: the
# walk rollout and the 15_01 rollout, which draw the same noise, become the same motion after
# about a minute (their body joints within 0.001, the check above; which second depends on the
# CPU's float rounding). After that the motion is set by the noise, not by where it started.
# The rollouts of section 3 fail the same measures as the same noise did from other seeds.
#
# **Activities.** The per-minute classifier names every minute "walk" but one: 1 of 10
# rollouts holds two categories, where the benchmark's target asks for two in half of them.
# No rollout runs, dances, kicks or cartwheels the way its seed did.
#
# So the paper's central claim — unbounded, varied, natural motion from one frame — holds only
# in part for this model: its motion is unbounded (ten minutes, nothing explodes, nothing
# freezes), on the floor and upright, and the samples from one frame part within seconds (5.50 s
# from the walk seed, 3.53 s from the dance of Exercise 1). It is **not** natural by the measures
# calibrated on real people (the feet slide, the limbs hardly move), and it is **varied only
# between walking and standing in place**: no seed's own activity survives its first minute.
# `make benchmark` measures the same over every validation seed, with each target beside its
# threshold; `lab/pretrained/ABLATION.md` shows what each of the recipe's departures from the
# paper changes.

# %% [markdown]
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="06.1" tags=["exercise"]
# **Exercise 1.** **Diversity from a harder seed.** Generate 6 samples of 20 s from frame 60 of `dance_b`, random
# seed 0: set the panel's controls and press **Generate**, or, the same in code,
# `_, ms = make_rollouts(model, RolloutRequest(clip="dance_b", seed_frame=60, samples=6, seconds=20.0, seed=0))`.
# Plot their `divergence_curve` next to the walk's of section 1: do they part ways as fast?
# *Answer:* `answer = divergence_time(ms, ref.divergence_threshold)` (seconds; `inf` if they never diverge).

# %% [markdown] tags=["solution"]
# **Solution 1.** The samples share the seed frame and draw different $z$ at every step; how soon they part
# depends on how much the seed pose constrains what comes next. From the middle of the dance
# they part sooner than from the walk, within the benchmark's 5 s (printed below; the walk's
# samples take a little longer), and then stay apart by about as much as the walk's samples:
# from either seed the motion soon becomes the same walking and standing (section 4).

# %% tags=["solution"]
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

# %% [markdown] exercise="06.2" tags=["exercise"]
# **Exercise 2.** **A harder seed.** Start a 2-minute rollout (random seed 0) from the middle frame of `cartwheel`,
# a pose far from walking: `c = load_sample("cartwheel").resample(FPS)`, `k = len(c) // 2`,
# `m = rollout(model, c[k : k + 1], 2 * 60 * 30, seed=0)[0]`. Does the model get the body back
# on its feet? Compute `assess(m)` and look at the snapshots (`plot_frames`).
# *Answer:* `answer = assess(m).failed()`, the list of the measures that fail (`[]` if none).

# %% [markdown] tags=["solution"]
# **Solution 2.** From the middle of a cartwheel the model has to leave a pose it rarely saw; the pelvis
# height and the head-above-pelvis measure (`upright`) are the first things to watch. In the
# snapshots the body is bent over at 0.5 s, upright after about one second and then steps like
# the other rollouts (crouched at 20 s): `upright` and `ground_contact` pass, and so does every
# other measure but the two this model fails from every seed (the table below): `skating`,
# 5.63 × (at most 2.9), and `penetration_m`, the feet 4.7 cm below the floor. `airborne_s` is
# 0.2 s.

# %% tags=["solution"]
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

# %% [markdown] exercise="06.3" tags=["exercise"]
# **Exercise 3.** **Angular speeds.** `lab.eval.rollout_stats`'s stability check flags a frame whose fastest joint turns
# faster than 1.5 × the corpus's 99.9th percentile of joint angular speeds
# (`stats_ref.angular_speed_p999`). Plot a histogram of `angular_speed(long).max(axis=1)` against
# the same quantity on the training corpus (`load_corpus("train", fps=FPS)`). Where does the
# 1.5 × line sit?
# *Answer:* `answer =` the ratio `angular_speed(long).max() / stats_ref.angular_speed_p999` (a number).

# %% [markdown] tags=["solution"]
# **Solution 3.** The rollout's fastest frame is its first one (printed below: 1.65 × the corpus's
# 99.9th percentile, beyond the 1.5 × line), and it is the seed's doing, not the model's: the
# DeepMimic seed's collars are identity, and `rollout` gives them the corpus's rotation before
# the model sees them (`SequenceModel.conform_seed`, section 3), a turn of about 0.6 rad between
# the seed frame and the first generated one. Every later frame stays far below the line (the
# joints turn at most about 6 rad/s), while a few tenths of a percent of the corpus's frames
# lie beyond it, the fastest at almost three times it: real motion spins much faster than this
# rollout ever does. The 1.5 × line is a guard against numerical spinning; here it flags only
# the seed's collars.

# %% tags=["solution"]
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

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can generate a rollout from any seed frame, with the panel and with `rollout`, and repeat it with its seed
# - [ ] I can say when samples from one frame count as diverged, and against what distance
# - [ ] I read a plausibility verdict measure by measure and can say what each threshold was calibrated on
# - [ ] I can read a gait strip, the gait-energy curve, the seed response and the classifier test, and say what each sees that the verdict does not
# - [ ] I can say which parts of the paper's claim hold for the shipped model (unbounded, on the floor) and which fail (a natural gait, variety, following its seed)
