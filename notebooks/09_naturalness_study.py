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
# # 09 · A naturalness study you can run on yourselves
#
# Numbers such as PSKLD or diversity (earlier notebooks) do not say whether motion *looks*
# natural. The paper therefore asks people (Sec. 4.4.3, Appendix A.2):
#
# - every generated clip is shown with the **given** frames painted **grey** and the **generated**
#   frames painted **red**;
# - ground-truth clips are shown the same way, as a **control**, split at random after the first
#   frame, the first 10 % or the first 50 % of frames;
# - 3 raters score each clip from **1 (unnatural)** to **5 (very natural)**, or **0** if the video
#   would not play (those 6.9 % are excluded); Table 5 reports **mean ± std** per model and prefix.
#
# `lab.eval.study` turns this into something a class can run: a **blinded**, shuffled set of clips, a
# rating widget that appends to a CSV per student, a merge of everybody's CSVs, and the
# Table-5-style analysis with a significance test.
#
# > **Honesty note.** An executed notebook has no humans in it. The ratings analysed below come from
# > **simulated raters** (ids `sim-*`) whose scores are a *computed plausibility* of each clip plus
# > noise (Section 4). They show the pipeline; they are **not** a perceptual result. Rate the clips
# > yourself in the widget (Section 3) and your ratings join the analysis.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - build a blinded, shuffled study in which neither clip ids nor lengths give the source away
# - rate clips in the widget and merge a class's CSV files, with bad files refused
# - compute Table 5 (mean ± std per model and prefix) and test differences with Mann-Whitney U and Holm
# - say what simulated raters can and cannot stand in for
#
# **Prerequisites.** 02 (grey = given, red = generated), 05 and 06 (the pretrained model and its rollouts).
#
# **Time.** about 45 min on a 2-core laptop (executing the notebook: 14 s, measured).

# %%
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import torch
from IPython.display import Markdown, display

import lab.data
import lab.models
from lab.apps.study_app import RatingWidget
from lab.eval import study as S
from lab.utils import seed_everything
from lab.viz import MotionPlayer, plot_frames

torch.set_num_threads(1)
seed_everything(0)
WORK = Path(tempfile.mkdtemp(prefix="naturalness-study-"))  # study folder and CSVs: outside the repo

# %% [markdown]
# ## 1 · Build a blinded study
#
# The clips to rate start from the lab's held-out **test** clips (the paper used HumanEva and
# MPI-Mosh). They are short DeepMimic clips, so every study clip is as long as its real clip; the
# rollouts are generated to exactly the same length, so a clip's length gives nothing away.

# %%
test = lab.data.load_split("test", fps=30.0)
for m in test:
    print(f"{m.name:9s} {len(m):3d} frames = {m.duration:.2f} s")

# %% [markdown]
# Two "models" are compared: the lab's pretrained C-model (two-stream VRNN with α-residual GRUs,
# `lab.models.load_pretrained()`, rolled out by `lab.generate.rollout`) and the **zero-velocity**
# baseline, which holds the last given pose (a statue). For every test clip and prefix
# (1 frame / 10 % / 50 %) each model makes 2 rollouts; each test clip also appears 3 times as
# ground truth, each time split at a random prefix. With $n$ frames the given prefix is
#
# $$g(n) = 1,\qquad g(n) = \max\!\left(1, \left\lfloor \tfrac{10\,n}{100} \right\rfloor\right),\qquad
# g(n) = \max\!\left(1, \left\lfloor \tfrac{50\,n}{100} \right\rfloor\right)$$
#
# frames (integer arithmetic: 10 % of 240 is exactly 24). Everything is seeded.

# %%
model = lab.models.load_pretrained().eval()
generators = {"C-model (pretrained)": S.rollout_generator(model), "zero-velocity": S.zero_velocity}
study = S.build_study(test, generators, samples=2, controls=3, seed=0)
print(f"{study.study_id}: {len(study.clips)} clips, models {study.models}")
print("given frames per prefix:", {m.name: [S.prefix_frames(len(m), p) for p in S.PREFIXES] for m in test})

# %% [markdown]
# What a rater sees is only an opaque id, the clip and where grey turns red. The **key** (which
# model, which test clip, which prefix) is stored separately, in `key.json`, which the instructor
# keeps. The clip ids are random tokens, so they say nothing either; the study id is a hash of the
# study's design (models, clips, prefixes, seeds), so a study built with other models gets another id.

# %%
print("rater's view                | instructor's key")
for c in study.clips[:8]:
    e = study.key[c.id]
    print(f"{c.id}  {c.n_frames:2d} frames, {c.given_frames:2d} grey | {e.source:20s} {e.seed_clip:9s} {e.prefix}")

# %%
folder = study.save(WORK / "study")
public = (folder / "study.json").read_text()
print(sorted(p.name for p in folder.iterdir()), "-", len(list((folder / "clips").glob("*.npz"))), "clip files")
print("study.json names no model, clip or prefix:",
      not any(w in public for w in ["C-model", "zero", "ground", *[m.name for m in test], "10%", "50%"]))


# %% [markdown]
# ## 2 · Grey = given, red = generated
#
# The colouring is the `given_frames` option of the lab's 3D player (`MotionPlayer`) and of the
# matplotlib figures (`plot_frames`, `plot_trajectory`, `save_gif`), so it can be used anywhere.
# Here one clip of each source, from a 50 % prefix where there is one, in a shuffled order and
# titled only by the clip's id, as a rater sees it. Which one is the real clip? Decide before
# running the cell after the figure, which reads the key.

# %%
def first(source, prefix):
    return next(c for c in study.clips if study.key[c.id].source == source and study.key[c.id].prefix == prefix)

shown = []
for source in [S.GROUND_TRUTH, *study.models]:
    prefixes = {study.key[c.id].prefix for c in study.clips if study.key[c.id].source == source}
    shown.append(first(source, "50%" if "50%" in prefixes else sorted(prefixes)[0]))
shown.sort(key=lambda c: c.id)  # the ids are random tokens: this order says nothing about the source
fig, axes = plt.subplots(3, 1, figsize=(10, 7.5))
for k, (ax, c) in enumerate(zip(axes, shown)):
    plot_frames(study.motion(c.id), 8, ax=ax, given_frames=c.given_frames,
                title=f"clip {'ABC'[k]} ({c.id}): {c.given_frames} of {c.n_frames} frames given")
fig.tight_layout()
plt.show()

# %%
# the key, which a rater never sees
for k, c in enumerate(shown):
    print(f"clip {'ABC'[k]} ({c.id}) = {study.key[c.id].source}, from {study.key[c.id].seed_clip}")

# %% [markdown]
# The 3D player, as a rater sees a clip (drag to orbit, press play; the body turns from grey to red
# where the model takes over):

# %%
# NBVAL_IGNORE_OUTPUT
c = first("C-model (pretrained)", "10%")
player = MotionPlayer(study.motion(c.id), labels=[c.id], given_frames=c.given_frames)
player

# %% [markdown]
# ## 3 · Rate the clips yourself
#
# Raters get the study folder **without** `key.json` and load it blinded. The widget shows the clips
# in your own shuffled order (so order effects average out over raters), with the 3D player,
# buttons 0-5 and **next**. Every rating is appended to your CSV at once, so nothing is lost if the
# kernel dies, and re-running the cell resumes where you stopped. A rating once written is never
# lost (each append takes a lock and replaces the file atomically with its old rows plus the new
# one, so two widgets on one file do not drop each other's ratings), and a score once given is
# never changed (a second, different score for the same clip is refused).
#
# Run this notebook live and rate a few clips before going on. First set `RATER_ID` to an id of
# your own, unique in the class (letters, digits, `_ . @ + -`; e.g. your university login): the
# analysis counts one score per rater and clip, so two students sharing an id would overwrite each
# other's votes or block the merge. Your file is `my_ratings/<RATER_ID>.csv` beside this notebook
# (the cell prints the full path; it outlives the kernel, unlike the study's temporary folder, and
# is what you hand in). The widget keeps going while the notebook runs on, so **after rating, run
# the cells from Section 5 again**: the merge reads your file then. (In the executed notebook nobody
# set an id or clicked, so it has no ratings of a person.)

# %%
# NBVAL_IGNORE_OUTPUT
blind = S.Study.load(WORK / "study", with_key=False)
(WORK / "ratings").mkdir(exist_ok=True)  # the simulated raters' files (Section 4)
MY_RATINGS = Path("my_ratings").resolve()  # your own file: beside the notebook, kept across sessions
RATER_ID = ""  # <- your own id, unique in the class, e.g. "ana.k"; no shared default
if RATER_ID:
    MY_RATINGS.mkdir(exist_ok=True)  # re-running this cell resumes where you stopped
    you = RatingWidget(blind, MY_RATINGS / f"{RATER_ID}.csv", rater_id=RATER_ID)
    print(f"your ratings are saved to {you.csv_path} ({you.total - len(you.queue)} of {you.total} rated so far)")
    display(you.view)
else:
    print("Set RATER_ID above to your own id (unique in the class) and run this cell again to rate.")

# %% [markdown]
# What a click does, shown on a scratch widget whose file is *not* merged: choose a score, press
# **next**, and one line is appended and the next clip comes up.

# %%
scratch = RatingWidget(blind, WORK / "scratch.csv", rater_id="sim-clicker")
shown = scratch.current
scratch.buttons.value = 4
scratch.next_button.click()
print("next clip shown:", scratch.current != shown, "| left:", len(scratch.queue), "of", scratch.total)
print("file holds:", [(r.rater_id, r.clip_id == shown, r.score) for r in S.read_ratings(WORK / "scratch.csv", blind)])

# %% [markdown]
# ## 4 · Simulated raters (not humans)
#
# To have something to analyse in an executed notebook, three **simulated** raters score every clip,
# like the paper's three workers per clip. A simulated rater does not look at the clip as a person
# does; it computes three statistics of the clip's joint motion (`S.motion_statistics`):
#
# | statistic | what it catches |
# | --- | --- |
# | mean joint speed (m/s) | statues (≈ 0) and explosions |
# | mean joint acceleration (m/s²) | jitter, pops |
# | foot skating (m/s, `lab.eval.metrics.foot_skating`) | feet sliding while on the ground |
#
# and compares each with the 5-95 % band $[\ell_s, h_s]$ of the same statistic over 1-s windows of
# the **training** clips. With $v_s$ the clip's value of statistic $s$,
#
# $$d_s = \max\!\left(0,\ \log\frac{\ell_s}{v_s},\ \log\frac{v_s}{h_s}\right),\qquad
# \text{plausibility} = \exp\Big(-\sum_s d_s\Big) \in (0, 1],$$
#
# so $d_s = 0$ inside the band and grows with the log-distance outside it. A rater's score is
# $\mathrm{round}(1 + 4\,\text{plausibility} + b + \varepsilon)$ clipped to 1..5, with a per-rater
# bias $b \sim \mathcal N(0, 0.3^2)$, noise $\varepsilon \sim \mathcal N(0, 0.7^2)$ per clip, and a 5 %
# chance of 0 ("could not play").

# %%
bands = S.reference_bands(lab.data.load_split("train", fps=30.0), window=30)
for s, (lo, hi) in bands.items():
    print(f"{s:18s} real 5-95 %: {lo:.3g} .. {hi:.3g}")

# %%
print(f"{'source':20s} {'prefix':7s} {'speed':>6s} {'accel':>6s} {'skate':>6s}  plausibility")
for c in study.clips[:8]:
    e, m = study.key[c.id], study.motion(c.id)
    stats = " ".join(f"{round(v, 3):6.3g}" for v in S.motion_statistics(m).values())  # a statue's 1e-9 is 0
    print(f"{e.source:20s} {e.prefix:7s} {stats}  {S.plausibility(m, bands):.2f}")

# %% [markdown]
# Each simulated rater writes its own CSV, exactly as a student's widget would (the rater id is
# forced to start with `sim-`). A CSV starts with a marker line (format version and study id), then
# the fixed columns `rater_id, clip_id, score, timestamp` (ISO 8601):

# %%
csvs = []
for k in range(3):
    rater = S.SimulatedRater(f"sim-{k + 1}", bands, seed=k)
    csvs.append(S.append_ratings(WORK / "ratings" / f"{rater.rater_id}.csv", blind, rater.rate(blind)))
print([p.name for p in csvs], [len(S.read_ratings(p, blind)) for p in csvs])

# %%
# NBVAL_IGNORE_OUTPUT
print("".join(csvs[0].open().readlines()[:5]))

# %% [markdown]
# ## 5 · Merge everybody's files
#
# The instructor collects all CSVs and merges them. A file handed in twice is harmless (each
# (rater, clip) pair is kept once and the duplicates are listed); the same rater giving the same
# clip two different scores (in two files) is refused, with both places named.

# %%
shutil.copy(csvs[0], WORK / "ratings" / "sim-1_again.csv")
yours = sorted(MY_RATINGS.glob("*.csv")) if MY_RATINGS.is_dir() else []  # your file(s) from Section 3
merged = S.merge_ratings(sorted((WORK / "ratings").glob("*.csv")) + yours, study)
print(f"{len(merged.ratings)} ratings kept, {len(merged.duplicates)} duplicates dropped, e.g.")
print(" ", merged.duplicates[0])
people = sorted({r.rater_id for r in merged.ratings if not r.rater_id.startswith("sim-")})
print("ratings of people merged:", ", ".join(people) if people else
      "none yet (rate in Section 3, then run the cells from this one on again)")

# %% [markdown]
# Files that do not belong are refused with the file, the line and the problem: a CSV of another
# class's study (same seed, other models), a hand-edited file with an impossible score, a file that
# is not a ratings file at all, and a rater who changed their mind on another laptop.

# %%
other = S.build_study(test, {"zero-velocity": S.zero_velocity}, seed=0)  # another class's study
S.append_ratings(WORK / "other_class.csv", other, S.SimulatedRater("sim-x", bands).rate(other))
edited = WORK / "edited.csv"
edited.write_text(csvs[1].read_text() + f"sim-2,{study.ids[0]},7,2024-05-01T10:00:00+00:00\n")
notes = WORK / "notes.csv"
notes.write_text("name,clip,how natural\nana,run,quite\n")
first_score = next(r for r in S.read_ratings(csvs[2], study) if r.clip_id == study.ids[0])
laptop = S.append_ratings(WORK / "sim-3_laptop.csv", blind,
                          [S.Rating("sim-3", study.ids[0], 1 + first_score.score % 5, S.Rating.now())])
for path in [WORK / "other_class.csv", edited, notes, laptop]:
    try:
        S.merge_ratings([csvs[2], path], study)
    except S.StudyFormatError as e:
        print(f"refused {Path(e.path).name}" + (f", line {e.line}" if e.line else "") + f":\n    {e.problem}")

# %% [markdown]
# ## 6 · Results, as in Table 5
#
# Mean ± sample standard deviation, and the number $n$ of valid ratings, per model and given prefix:
#
# $$\bar s = \frac1n\sum_{k=1}^n s_k,\qquad \hat\sigma = \sqrt{\frac{1}{n-1}\sum_{k=1}^n (s_k-\bar s)^2}.$$
#
# "all" pools the prefixes (for the ground truth, whose prefixes are random, that is the paper's
# single number). Scores of 0 are excluded, as in the paper.

# %%
results = S.analyse(merged.ratings, study)
results

# %%
ax = results.plot()
ax.set_title("SIMULATED raters: naturalness score by model and given prefix (mean ± std)")
plt.show()

# %% [markdown]
# **Is the difference real?** The scores are *ordinal* (is the step from 3 to 4 the same as from 1
# to 2?), bounded and full of ties, so a t-test's assumptions do not hold; the **Mann-Whitney U**
# test uses only the order of the scores. For scores $a_1..a_{n_a}$ and $b_1..b_{n_b}$,
#
# $$U = \sum_{i=1}^{n_a}\sum_{j=1}^{n_b} \Big([a_i > b_j] + \tfrac12 [a_i = b_j]\Big),\qquad
# P(a>b) = \frac{U}{n_a n_b},$$
#
# the chance that a random score of $a$ beats one of $b$ (ties count half; 0.5 = no difference);
# the p-value (scipy, tie-corrected) asks how surprising $U$ is if both come from one distribution.
# Several pairs are tested at once, so the p-values are also **Holm**-corrected: sorted
# $p_{(1)} \le \dots \le p_{(m)}$ become $\tilde p_{(k)} = \max_{j \le k} \min\big(1, (m-j+1)\,p_{(j)}\big)$.
# Caveat: one rater scores many clips, so the scores are not fully independent; with few raters
# take the p-values as a guide.

# %%
for t in S.pairwise_tests(results):
    print(t)
print()
for prefix in S.PREFIXES:
    models = [t for t in S.pairwise_tests(results, prefix) if t.a != S.GROUND_TRUTH]
    print(*models, sep="\n")

# %% [markdown]
# Checks: the table's numbers are those of the merged ratings, and the U statistic is the double sum
# above.

# %%
import numpy as np

key = study.key
valid = [r for r in merged.ratings if r.score > 0]
zv = [r.score for r in valid if key[r.clip_id].source == "zero-velocity" and key[r.clip_id].prefix == "1-frame"]
cell = results.cells[("zero-velocity", "1-frame")]
print("zero-velocity 1-frame cell matches the ratings:",
      cell.n == len(zv) and np.isclose(cell.mean, np.mean(zv)) and np.isclose(cell.std, np.std(zv, ddof=1)))
print("valid + excluded = all ratings:", results.n_valid + results.n_invalid == len(merged.ratings))
a, b = results.scores[(S.GROUND_TRUTH, "all")], results.scores[("zero-velocity", "all")]
U = sum((x > y) + 0.5 * (x == y) for x in a for y in b)
print("U by the double sum = scipy's U:", U == S.mann_whitney(a, b).U)
zv_means = [results.cells[("zero-velocity", p)].mean for p in S.PREFIXES]
print("zero-velocity (a statue after the prefix) scores higher the more of the clip is real:",
      zv_means == sorted(zv_means))

# %% [markdown] quotes=["18"]
# ### Reading it
#
# - In the paper (Table 5, HumanEva) real clips score 3.77 ± 1.22 and the C-models 3.0-3.5; even
#   real motion rarely gets a 5. Compare your own class's numbers with that, not with 5.
# - The simulated raters only reward statistics that look like the training data: a statue is far
#   outside the band of real joint speeds, so the zero-velocity baseline is punished wherever most
#   of the clip is frozen, and less from a 50 % prefix, where half the clip is real. Real people
#   were kinder to near-static motion: the paper's "standing still" SO-model scored 3.3. That the
#   simulated table separates the models says something about the *statistics*, not about perception.
# - A p-value above 0.05 in the tests says the ratings do not *separate* two sources, not that they
#   are equally natural: with about 18 ratings per cell only large differences show (Exercise 3).
# - What the simulated raters cannot see at all: whether the motion means anything (a dance that
#   turns into a stumble), the body's balance, or the continuity at the grey-to-red switch.
# - The test clips are short (0.8-2.6 s), so a "1-frame" clip here is at most 2.5 s of generated
#   motion; the paper's clips were longer.
#
# ## 7 · Running it with your class
#
# 1. Instructor: `S.build_study(...)` and `study.save(folder)`; hand out `study.json` and `clips/`,
#    keep `key.json`.
# 2. Each student: `RatingWidget(S.Study.load(folder, with_key=False), "<name>.csv", rater_id="<name>")`
#    and rate every clip (about 10 s each; 45 clips ≈ 8 minutes).
# 3. Instructor: `S.merge_ratings(all_csvs, S.Study.load(folder))`, then `S.analyse` and
#    `S.pairwise_tests`.
#
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %%
display(Markdown("**The table this notebook made (SIMULATED raters, not humans):**\n\n" + results.to_markdown()))

# %% [markdown] exercise="09.1" tags=["exercise"]
# **Exercise 1.** Why are the ground-truth controls painted grey/red at all, and why at a *random* prefix?
# *Answer:* `answer =` a letter: (a) so that colour and split point carry no information about the source,
# (b) to make them look generated, (c) because the paper's controls are generated clips, (d) to test colour blindness.

# %% [markdown] tags=["solution"]
# **Solution 1.** If only generated clips had a red part, the colour alone would say "this one is generated", and
# raters would rate the label, not the motion. With the controls coloured the same way (and their
# split point drawn from the same three prefixes), colour and split point carry no information about
# the source. The control then measures what "natural" means to *these* raters on *these* clips: the
# paper's real motion gets only 3.77, which is the ceiling to compare models with.

# %% tags=["solution"]
import lab.exercises

lab.exercises.check("09.1", "a")

# %% [markdown] exercise="09.2" tags=["exercise"]
# **Exercise 2.** Add a third "model" to the study: the real clip played **backwards** after the given
# prefix. Do the simulated raters notice? Would people?
# *Answer:* `answer =` a letter: the simulated raters score "backwards" (a) like the ground truth, since they cannot
# see reversal, (b) below the ground truth, because of the jump where the reversed part starts, not the reversal
# itself, (c) below, because they detect reversed feet.

# %% [markdown] tags=["solution"]
# **Solution 2.** Reversing a clip leaves its speeds, the size of its accelerations and its foot sliding unchanged,
# so the reversal itself is invisible to the simulated raters. They still score "backwards" below the
# ground truth (the table below), for another reason: where the reversed part starts, the body jumps from
# the last given pose to the clip's last pose in one frame, a huge spike in speed and acceleration.
# People would notice the reversal itself at once: feet push the body the wrong way, a spin kick unwinds.
# Statistics of the motion do not replace a perceptual study.

# %% tags=["solution"]
from dataclasses import replace


def backwards(prefix, n_total, seed):
    g = len(prefix)
    real = next(m for m in test if m.name == prefix.name)[:n_total]  # the prefix keeps its clip's name
    return replace(real, trans=torch.cat([prefix.trans, real.trans[g:].flip(0)]),
                   rot=torch.cat([prefix.rot, real.rot[g:].flip(0)]))

st = S.build_study(test, {"backwards": backwards}, controls=3, seed=0)
res_b = S.analyse(S.SimulatedRater("sim-b", bands, seed=0, p_invalid=0).rate(st), st)
print(res_b)
gt_mean, bw_mean = res_b.cells[(S.GROUND_TRUTH, "all")].mean, res_b.cells[("backwards", "all")].mean
lab.exercises.check("09.2", "b" if bw_mean < gt_mean else "a")

# %% [markdown] exercise="09.3" tags=["exercise"]
# **Exercise 3.** How many ratings per group would a class need to tell the C-model from the ground truth?
# Subsample the merged ratings and see how often the p-value drops below 0.05.
# *Answer:* `answer =` a letter: to detect a difference $\Delta$ of means with rating spread $\sigma$, the number of
# ratings needed grows like (a) $\sigma/\Delta$, (b) $(\sigma/\Delta)^2$, (c) $\Delta/\sigma$, (d) $\log(\sigma/\Delta)$.

# %% [markdown] tags=["solution"]
# **Solution 3.** The subsampling below is a power estimate under the *simulated* raters' score distributions;
# with humans, measure the spread first (a pilot with a few students), since the needed $n$ grows with
# $(\hat\sigma/\Delta)^2$ for a difference $\Delta$ of means: the standard error $\hat\sigma/\sqrt n$ must be well below $\Delta$.

# %% tags=["solution"]
rng = np.random.default_rng(0)
a, b = results.scores[(S.GROUND_TRUTH, "all")], results.scores[("C-model (pretrained)", "all")]
for n in [5, 10, 20, len(min(a, b, key=len))]:
    ps = [S.mann_whitney(rng.choice(a, n), rng.choice(b, n)).p for _ in range(200)]
    print(n, "ratings each: significant (p < 0.05) in", np.mean(np.array(ps) < 0.05), "of draws")
lab.exercises.check("09.3", "b")

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can build a blinded study and say why neither ids, lengths nor colours give a clip's source away
# - [ ] I rated clips in the widget and know where my CSV is saved
# - [ ] I can merge a class's files and read why a bad file is refused
# - [ ] I can read Table 5 with its Mann-Whitney tests, and say what simulated raters cannot see
