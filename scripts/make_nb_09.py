"""Write notebooks/09_naturalness_study.ipynb (unexecuted); then execute it in place with
``jupyter nbconvert --to notebook --execute --inplace notebooks/09_naturalness_study.ipynb``."""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

OUT = Path(__file__).resolve().parents[1] / "notebooks" / "09_naturalness_study.ipynb"

cells = []


def md(text):
    cells.append(new_markdown_cell(text.strip()))


def code(text):
    cells.append(new_code_cell(text.strip()))


md(r"""
# 09 · A naturalness study you can run on yourselves

Numbers such as PSKLD or diversity (notebooks before this one) do not say whether motion *looks*
natural. The paper therefore asks people (Sec. 4.4.3, Appendix A.2):

- every generated clip is shown with the **given** frames painted **grey** and the **generated**
  frames painted **red**;
- ground-truth clips are shown the same way, as a **control**, split at random after the first
  frame, the first 10 % or the first 50 % of frames;
- raters score each clip from **1 (unnatural)** to **5 (very natural)**, or **0** if the video would
  not play (those 6.9 % are excluded); Table 5 reports **mean ± std** per model and prefix.

`lab.study` turns this into something a class can run: a **blinded**, shuffled set of clips, a
rating widget that appends to a CSV per student, a merge of everybody's CSVs, and the
Table-5-style analysis with a significance test.

> **Honesty note.** An executed notebook has no humans in it. The ratings analysed below come from
> **simulated raters** (ids `sim-*`) whose scores are a *computed plausibility* of each clip plus
> noise (Section 4). They show the pipeline; they are **not** a perceptual result. Rate the clips
> yourself in the widget (Section 3) and your ratings join the analysis.
""")

code(r"""
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
from IPython.display import Markdown, display

import lab.data
import lab.models
from lab import study as S
from lab.utils import seed_everything
from lab.viz import MotionPlayer, plot_frames

seed_everything(0)
WORK = Path(tempfile.mkdtemp(prefix="naturalness-study-"))  # study folder and CSVs: outside the repo
""")

md(r"""
## 1 · Build a blinded study

The clips to rate start from the lab's held-out **test** clips (the paper used HumanEva and
MPI-Mosh). They are short DeepMimic clips, so every study clip is as long as its real clip; the
rollouts are generated to exactly the same length, so a clip's length gives nothing away.
""")

code(r"""
test = lab.data.load_split("test", fps=30.0)
for m in test:
    print(f"{m.name:9s} {len(m):3d} frames = {m.duration:.2f} s")
""")

md(r"""
Two "models" are compared: the lab's pretrained C-model (two-stream VRNN with α-residual GRUs,
`lab.models.load_pretrained()`, rolled out by `lab.generate.rollout`) and the **zero-velocity**
baseline, which holds the last given pose (a statue). For every test clip and prefix
(1 frame / 10 % / 50 %) each model makes 2 rollouts; each test clip also appears 3 times as
ground truth, each time split at a random prefix. Everything is seeded.
""")

code(r"""
model = lab.models.load_pretrained().eval()
generators = {"C-model (pretrained)": S.rollout_generator(model), "zero-velocity": S.zero_velocity}
study = S.build_study(test, generators, samples=2, controls=3, seed=0)
print(f"{study.study_id}: {len(study.clips)} clips, models {study.models}")
""")

md(r"""
What a rater sees is only an opaque id, the clip and where grey turns red. The **key** (which
model, which test clip, which prefix) is stored separately, in `key.json`, which the instructor
keeps. The ids are random tokens, so they say nothing either.
""")

code(r"""
print("rater's view            | instructor's key")
for c in study.clips[:8]:
    e = study.key[c.id]
    print(f"{c.id}  {c.n_frames:2d} frames, {c.given_frames:2d} grey | {e.source:20s} {e.seed_clip:9s} {e.prefix}")
""")

code(r"""
folder = study.save(WORK / "study")
print(sorted(p.name for p in folder.iterdir()), "-", len(list((folder / "clips").glob("*.npz"))), "clip files")
""")

md(r"""
## 2 · Grey = given, red = generated

The colouring is the `given_frames` option of the lab's player and of `plot_frames`, so it can be
used anywhere. Here one clip of each source, from a 50 % prefix where there is one. Can you tell
which is the real one before reading the titles?
""")

code(r"""
def first(source, prefix):
    return next(c for c in study.clips if study.key[c.id].source == source and study.key[c.id].prefix == prefix)

fig, axes = plt.subplots(3, 1, figsize=(10, 7.5))
for ax, source in zip(axes, [S.GROUND_TRUTH, *study.models]):
    prefixes = {study.key[c.id].prefix for c in study.clips if study.key[c.id].source == source}
    c = first(source, "50%" if "50%" in prefixes else sorted(prefixes)[0])
    plot_frames(study.motion(c.id), 8, ax=ax, given_frames=c.given_frames,
                title=f"{c.id} = {source}, {study.key[c.id].seed_clip}, {c.given_frames} of {c.n_frames} frames given")
fig.tight_layout()
plt.show()
""")

code(r"""
# NBVAL_IGNORE_OUTPUT
c = first("C-model (pretrained)", "10%")
MotionPlayer(study.motion(c.id), labels=[c.id], given_frames=c.given_frames)
""")

md(r"""
## 3 · Rate the clips yourself

Raters get the study folder **without** `key.json` and load it blinded. The widget shows the clips
in your own shuffled order (so order effects average out over raters), with the 3D player,
buttons 0-5 and **next**. Every rating is appended to your CSV at once, so nothing is lost if the
kernel dies, and re-running the cell resumes where you stopped. The file is never overwritten.

Run this notebook live and rate a few clips before going on: your file `you.csv` is merged with
the others in Section 5. (In the executed notebook nobody clicked, so it has no ratings.)
""")

code(r"""
# NBVAL_IGNORE_OUTPUT
blind = S.Study.load(WORK / "study", with_key=False)
(WORK / "ratings").mkdir()
you = S.RatingWidget(blind, WORK / "ratings" / "you.csv", rater_id="you")
you.view
""")

md(r"""
## 4 · Simulated raters (not humans)

To have something to analyse in an executed notebook, three **simulated** raters score every clip,
like the paper's three workers per clip. A simulated rater does not look at the clip as a person
does; it computes three statistics of the clip's joint motion (`S.motion_statistics`):

| statistic | what it catches |
| --- | --- |
| mean joint speed (m/s) | statues (≈ 0) and explosions |
| mean joint acceleration (m/s²) | jitter, pops |
| foot skating (m/s, `lab.metrics.foot_skating`) | feet sliding while on the ground |

and compares each with the 5-95 % band of the same statistic over 1-s windows of the **training**
clips. The plausibility is $\exp(-\sum_s d_s)$, where $d_s$ is how far (in log units) statistic $s$
falls outside its band (0 inside). A rater's score is
$\mathrm{round}(1 + 4\,\text{plausibility} + \text{bias} + \text{noise})$ clipped to 1..5, with a
per-rater bias ~ N(0, 0.3²), noise ~ N(0, 0.7²) per clip, and a 5 % chance of 0 ("could not play").
""")

code(r"""
bands = S.reference_bands(lab.data.load_split("train", fps=30.0), window=30)
for s, (lo, hi) in bands.items():
    print(f"{s:18s} real 5-95 %: {lo:6.2f} .. {hi:6.2f}")
""")

code(r"""
for c in study.clips[:6]:
    e, m = study.key[c.id], study.motion(c.id)
    stats = "  ".join(f"{v:6.2f}" for v in S.motion_statistics(m).values())
    print(f"{e.source:20s} {e.prefix:7s} speed/accel/skate {stats}   plausibility {S.plausibility(m, bands):.2f}")
""")

md(r"""
Each simulated rater writes its own CSV, exactly as a student's widget would (the rater id is
forced to start with `sim-`). A CSV starts with a marker line (format version and study id), then
the fixed columns `rater_id, clip_id, score, timestamp` (ISO 8601):
""")

code(r"""
csvs = []
for k in range(3):
    rater = S.SimulatedRater(f"sim-{k + 1}", bands, seed=k)
    csvs.append(S.append_ratings(WORK / "ratings" / f"{rater.rater_id}.csv", blind, rater.rate(blind)))
print([p.name for p in csvs], [len(S.read_ratings(p, blind)) for p in csvs])
""")

code(r"""
# NBVAL_IGNORE_OUTPUT
print("".join(csvs[0].open().readlines()[:5]))
""")

md(r"""
## 5 · Merge everybody's files

The instructor collects all CSVs and merges them. A file handed in twice is harmless (each
(rater, clip) pair is kept once and the duplicates are listed); the same rater giving the same
clip two different scores is refused, with both places named.
""")

code(r"""
shutil.copy(csvs[0], WORK / "ratings" / "sim-1_again.csv")
merged = S.merge_ratings(sorted((WORK / "ratings").glob("*.csv")), study)
print(f"{len(merged.ratings)} ratings kept, {len(merged.duplicates)} duplicates dropped, e.g.")
print(" ", merged.duplicates[0])
""")

md(r"""
Files that do not belong are refused with the file, the line and the problem: a CSV of another
class's study, and a hand-edited file with an impossible score.
""")

code(r"""
other = S.build_study(test, {}, seed=1)  # another class's study
S.append_ratings(WORK / "other_class.csv", other, S.SimulatedRater("sim-x", bands).rate(other))
edited = WORK / "edited.csv"
edited.write_text(csvs[1].read_text() + f"sim-2,{study.ids[0]},7,2024-05-01T10:00:00+00:00\n")
for path in [WORK / "other_class.csv", edited]:
    try:
        S.merge_ratings([csvs[0], path], study)
    except S.StudyFormatError as e:
        print(f"refused {Path(e.path).name}, line {e.line}: {e.problem}")
""")

md(r"""
## 6 · Results, as in Table 5

Mean ± standard deviation (and the number of valid ratings) per model and given prefix; "all"
pools the prefixes (for the ground truth, whose prefixes are random, that is the paper's single
number). Scores of 0 are excluded.
""")

code(r"""
results = S.analyse(merged.ratings, study)
results
""")

code(r"""
ax = results.plot()
ax.set_title("SIMULATED raters: naturalness score by model and given prefix (mean ± std)")
plt.show()
""")

md(r"""
**Is the difference real?** The scores are *ordinal* (is the step from 3 to 4 the same as from 1
to 2?), bounded and full of ties, so a t-test's assumptions do not hold; the **Mann-Whitney U**
test uses only the order of the scores. `P(a>b)` = U/(n_a n_b) is the chance that a random score of
`a` beats one of `b` (ties count half; 0.5 = no difference). Several pairs are tested at once, so
the p-values are also Holm-corrected. Caveat: one rater scores many clips, so the scores are not
fully independent; with few raters take the p-values as a guide.
""")

code(r"""
for t in S.pairwise_tests(results):
    print(t)
print()
for prefix in S.PREFIXES:
    models = [t for t in S.pairwise_tests(results, prefix) if t.a != S.GROUND_TRUTH]
    print(*models, sep="\n")
""")

md(r"""
### Reading it

- In the paper (Table 5, HumanEva) real clips score 3.77 ± 1.22 and the C-models 3.0-3.5; even
  real motion rarely gets a 5. Compare your own class's numbers with that, not with 5.
- The simulated raters only reward statistics that look like the training data. They punish the
  zero-velocity statue hard once it is frozen for most of the clip (1-frame and 10 % prefixes) and
  hardly at all from a 50 % prefix, where half the clip is real. Real people were kinder to
  near-static motion: the paper's "standing still" SO-model scored 3.3. That the simulated table
  separates the models says something about the *statistics*, not about perception.
- What the simulated raters cannot see at all: whether the motion means anything (a dance that
  turns into a stumble), the body's balance, or the continuity at the grey-to-red switch.

## 7 · Running it with your class

1. Instructor: `S.build_study(...)` and `study.save(folder)`; hand out `study.json` and `clips/`,
   keep `key.json`.
2. Each student: `S.RatingWidget(S.Study.load(folder, with_key=False), "<name>.csv", rater_id="<name>")`
   and rate every clip (about 10 s each).
3. Instructor: `S.merge_ratings(all_csvs, S.Study.load(folder))`, then `S.analyse` and
   `S.pairwise_tests`.
""")

nb = new_notebook(cells=cells, metadata={
    "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
    "language_info": {"name": "python"},
})
nbformat.write(nb, OUT)
print(f"wrote {OUT}")
