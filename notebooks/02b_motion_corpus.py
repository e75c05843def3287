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
# # 02b · The motion corpus: two hours of CMU motion capture on SMPL22
#
# A generative model of motion can only be as varied as what it has seen. The paper trains on
# AMASS, about 40 hours (licence-gated: bring it yourself, `lab.io.load_amass`). The lab ships
# a corpus built from the **CMU Graphics Lab Motion Capture Database** instead: its FBX
# conversion (the "Huge FBX Mocap Library") is read by `lab.io.load_fbx`, retargeted onto the
# lab's SMPL22 skeleton, resampled to the 30 fps the models train at and stored compactly in
# `data_samples/cmu/` (`lab.data.corpus`; rebuild with `make corpus`).
#
# This notebook shows what is in it: categories and minutes, the split by **subject**, a
# contact sheet, clips playing in 3D, and the checks every clip passed.
#
# *The data used in this project was obtained from mocap.cs.cmu.edu. The database was created
# with funding from NSF EIA-0196217.*

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - load the CMU corpus by split and category (`lab.data.load_corpus`) and read its manifest
# - explain why the split is by subject, and why clips were excluded
# - check a retargeted clip: bones along the source's, on the floor, facing where it walks
# - load a BVH or FBX file of your own onto SMPL22
#
# **Prerequisites.** 02 (the Motion container, canonical frame).
#
# **Time.** about 30 min on a 2-core laptop (executing the notebook: 17 s, measured).

# %%
import time
from collections import Counter

import matplotlib.pyplot as plt
import numpy as np
import torch

import lab.data
from lab.data import corpus
from lab.geometry.skeleton import SMPL22
from lab.viz import MotionPlayer, plot_frames

man = lab.data.corpus_manifest()
start = time.perf_counter()
clips = lab.data.load_corpus(None)           # every clip, list[Motion] at 30 fps
seconds = time.perf_counter() - start
print(f"{len(clips)} clips, {man['minutes']:.1f} minutes at {man['fps']:g} fps; {len(man['excluded'])} source clips excluded")

# %%
# NBVAL_IGNORE_OUTPUT
# (a time: about 2 s on a 2-core laptop, more on a busy machine)
print(f"decoded in {seconds:.1f} s")

# %% [markdown]
# ## 1 · What is in it
#
# Each clip carries CMU's own description ("walk, veer right", "basketball - crossover
# dribble") and a category the lab derives from it (`corpus.categorize`: the first category
# whose words appear, else the subject's theme).

# %%
splits = ("train", "val", "test")
cats = sorted({c["category"] for c in man["clips"]})
table = {s: corpus.minutes_by(man, "category", split=s) for s in splits}
print(f"{'category':<11}" + "".join(f"{s:>8}" for s in splits) + f"{'all':>8}")
for cat in cats:
    row = [table[s][cat] for s in splits]
    print(f"{cat:<11}" + "".join(f"{v:8.1f}" for v in row) + f"{sum(row):8.1f}")
print(f"{'minutes':<11}" + "".join(f"{sum(table[s].values()):8.1f}" for s in splits) + f"{man['minutes']:8.1f}")

# %%
fig, ax = plt.subplots(figsize=(8, 3))
bottom = np.zeros(len(cats))
for s, colour in zip(splits, ("tab:blue", "tab:orange", "tab:green")):
    vals = np.array([table[s][c] for c in cats])
    ax.bar(cats, vals, bottom=bottom, label=s, color=colour)
    bottom += vals
ax.set_ylabel("minutes")
ax.set_title("the CMU corpus by category and split")
ax.legend()
fig.tight_layout()

# %% [markdown]
# Walking is half of it (as in CMU and AMASS); sport and "other" (actors' gestures and
# pantomime that no category's words name) are about half an hour each, dance and everyday actions
# about twelve minutes, jumps ten, runs four and acrobatics two. A model trained on this will walk
# best.
#
# **Split by subject, never by clip.** Two clips of one person share that person's body and
# style; a test set that shares subjects with training measures memory, not generalisation.
# The validation and test subjects are disjoint from the training ones, and the test
# subjects were chosen to cover every category:

# %%
for s in splits:
    print(f"{s:>5}: subjects {man['splits'][s]}")
test_cats = {c["category"] for c in man["clips"] if c["split"] == "test"}
print("test covers every category:", test_cats == set(cats))

# %% [markdown]
# ## 2 · What was left out, and why
#
# Of the source's 1,031 clips, some were excluded by their description (a prop carries or
# supports the body — stools, ladders, boxes; uneven terrain and stairs; swimming; two people
# in contact) and some by the checks of `corpus.check_clip` on the converted motion: too
# short, a pelvis that jumps, a joint that flips by more than 90° between two frames (a
# capture glitch: the source's own foot flips 172° in one frame in 05_05), sunk below the
# floor, off the floor for a whole second (a step or a platform), mostly upside down.

# %%
reasons = Counter(e["reason"].split(" (")[0] for e in man["excluded"])
for reason, n in reasons.most_common():
    print(f"{n:4d}  {reason}")

# %% [markdown]
# ## 3 · A contact sheet and clips in 3D
#
# Two of the longest clips of each category, as stick figures seen from the side (left limbs
# blue, right red; the last column from the front). Made by
# `python scripts/contact_sheet.py --corpus 2 --out data_samples/cmu/contact_sheet.png`.

# %%
from IPython.display import Image

Image(filename=str(lab.data.CORPUS_DIR / "contact_sheet.png"), width=900)

# %%
by_name = {m.name: m for m in clips}
info = {c["clip"]: c for c in man["clips"]}
show = ["139_13", "90_02", "120_05"]   # test subjects: a run, a cartwheel, a dance
for name in show:
    print(name, info[name]["category"], "-", info[name]["description"], f"({len(by_name[name])} frames)")
MotionPlayer([by_name[n] for n in show])

# %% [markdown]
# ## 4 · The checks every clip passed
#
# The conversion is tested on real clips (`tests/test_corpus.py`): the retargeted bones point
# along the source file's own bones (95th percentile below 1°), the frame rate and duration are
# the source's, walkers face where they walk (left is left) and stand 1.5–1.9 m tall. Here,
# over the whole corpus: the floor is at z = 0 (by construction: the 5th percentile of the
# lowest joint, within a few millimetres after resampling to 30 fps), the head is above the
# pelvis, and walking feet are on the floor.

# %%
low5, head_up, feet_down = [], [], []
for m in clips:
    p = m.joint_positions()
    low = p[..., 2].amin(-1)
    low5.append(float(torch.quantile(low, 0.05)))
    head_up.append(float((p[:, SMPL22.index("head"), 2] > p[:, 0, 2]).float().mean()))
    if info[m.name]["category"] == "walk":
        feet_down.append(float((low < 0.10).float().mean()))
print(f"lowest joint, 5th percentile: max |z| = {max(map(abs, low5)) * 1000:.1f} mm over {len(clips)} clips")
print(f"head above the pelvis: median {np.median(head_up):.0%} of frames, worst clip {min(head_up):.0%}")
print(f"walking clips, a joint within 10 cm of the floor: median {np.median(feet_down):.0%} of frames, worst {min(feet_down):.0%}")

# %%
walk = by_name["16_15"]   # walks along y: seen from the side in the y-z plane
fig, ax = plt.subplots(figsize=(12, 2.4))
plot_frames(walk, 7, ax=ax, plane="yz", title=f"16_15 ({info['16_15']['description']}): feet on z = 0")
fig.tight_layout()

# %% [markdown]
# The worst clips are not conversion errors: CMU's "walk" label also covers crouched and
# sneaking walks, basketball defence and a "brisk walk" (07_12) that is really a run with
# flight phases, and some clips hold a floor pose (a crawl, "poking around on the ground").
# The medians are what a plain walk looks like.

# %% [markdown]
# ## 5 · Bring your own motion
#
# `lab.io.load_bvh` and `lab.io.load_fbx` (ASCII FBX 6.x) retarget any humanoid skeleton onto
# SMPL22 without a joint map when its joint names belong to a known family: MotionBuilder /
# Mixamo / SFU / LAFAN (`LeftUpLeg`), CMU's 3ds-Max names (`LeftHip`, `LeftKnee`), DAZ
# (`lThigh`, `lShin`), Unity-style (`UpperLeg_L`) and Unreal-style (`thigh_l`) rigs, even with
# an extra root joint above the hips. The family is detected from the names:

# %%
from lab.io.retarget import detect_family

for names in (["mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:LeftArm"],
              ["Hips", "LeftHip", "LeftKnee", "LeftShoulder", "LeftElbow"],
              ["hip", "abdomen", "chest", "lThigh", "lShin", "lShldr"],
              ["joint_Root", "Hips", "UpperLeg_L", "LowerLeg_L", "UpperArm_L"],
              ["root", "pelvis", "thigh_l", "calf_l", "upperarm_l", "spine_01"]):
    print(f"{detect_family(names)[0]:>13}  <-  {', '.join(names)}")

# %% [markdown]
# The loaded motion is scaled to SMPL22's leg length (so a stride stays a stride) and put on
# the floor; `scale_root=False` and `floor=None` keep the file's own numbers. For names of
# your own, pass `joint_map={"MyHips": "pelvis", ...}`.
#
# ## Exercise
#
# In the student edition a cell after the exercise checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="02b.1" tags=["exercise"]
# **Exercise 1.** Which category has the fewest minutes in the training split? Then, as a project: train the
# notebook 05 model on `lab.data.load_corpus("train", categories=["walk"])` and on the whole
# training split, and compare how varied their rollouts are (notebook 06).
# *Answer:* `answer =` the category's name (a string).

# %% tags=["solution"]
import lab.exercises

train_minutes = corpus.minutes_by(lab.data.corpus_manifest(), "category", split="train")
fewest = min(train_minutes, key=train_minutes.get)
print(f"fewest training minutes: {fewest} ({train_minutes[fewest]:.1f} min)")
lab.exercises.check("02b.1", fewest)

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can load the corpus by split and category and find a clip's CMU description in the manifest
# - [ ] I can say why the split is by subject and what was excluded, and why
# - [ ] I can load a BVH or FBX file of my own and check it landed on the floor, at SMPL22's scale
