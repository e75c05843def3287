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
# # 00 · Start here
#
# This course takes one research paper apart: *Perpetual Motion: Generating Unbounded Human
# Motion* (Zhang, Black, Tang 2020), a variational recurrent network that generates endless,
# varied human motion from as little as one pose. Each notebook explains one part of the paper,
# implements it with the `lab` library beside these notebooks, and checks the paper's claims
# with numbers you can rerun. Everything runs on a laptop CPU: real motion capture, a
# pretrained model and the code to train your own ship with the lab.
#
# This notebook checks that your machine is ready, shows the order of the notebooks and how long
# each takes, and how the exercises' check cells work.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - check that this machine runs the lab: packages at the tested versions, the shipped model, a rollout
# - find your way through the course: the notebooks' order, what each needs first and how long it takes
# - answer an exercise and read what its check cell says
#
# **Prerequisites.** none (Python).
#
# **Time.** about 10 min on a 2-core laptop (executing the notebook: 19 s, measured).

# %% [markdown]
# ## 1 · Is this machine ready?
#
# `check_setup` checks the Python version, the packages the notebooks import against the versions
# the lab was tested with (`constraints.txt`, which `make lab` installs), that the shipped model
# loads, and that it generates one second of motion. Every line should say **ok**; a line that
# does not says what to do (usually `make clean && make lab`).

# %%
from lab.setup_check import check_setup

check_setup()

# %% [markdown]
# ## 2 · The course map
#
# The notebooks in order, read from each one's header: what it is about, what it needs first,
# about how long a student spends on it, and how long it takes a 2-core laptop to execute it top
# to bottom. The corpus notebook, 02b, comes right after 02: notebooks 05 and 06 train on and
# sample from the corpus it describes. No later notebook needs 04b, 08 or 09, so a short course
# can leave them out.

# %%
from IPython.display import Markdown

from lab.notebooks import course_map_markdown

Markdown(course_map_markdown())

# %% [markdown]
# The student times are the notebooks' own estimates for reading, running and answering the
# short exercises; the exercises' optional projects (training a model of your own, running the
# naturalness study on your class) take longer. The notebooks are stored with their outputs, so
# you can read one before running it; run it top to bottom (*Run → Run All Cells*) before you
# change anything.

# %% [markdown]
# ## 3 · How check cells work
#
# Every exercise ends with what to put in a variable called `answer`, and a check cell
# gives it to `lab.exercises.check`. The check says whether the answer is right and why, or
# what is wrong with it, without showing the solution. Before you answer, it asks for one:

# %%
import lab.exercises

lab.exercises.check("00.1")

# %% [markdown]
# A wrong answer is told what it got wrong, here the number of seconds instead of frames:

# %%
lab.exercises.check("00.1", 600)

# %% [markdown] exercise="00.1" tags=["exercise"]
# **Exercise 1.** The paper generates "ten minutes" of motion. The lab's motion runs at 30 frames
# per second (the paper's at 120 Hz). How many frames are ten minutes here?
# *Answer:* `answer =` the number of frames (an integer).

# %% tags=["solution"]
answer = 10 * 60 * 30
lab.exercises.check("00.1", answer)

# %% [markdown]
# In the student edition of the course (`make lab-student`), the solution cells are left out and
# a check cell with `answer = ...` follows each exercise: fill in `answer` and run the cell. The
# instructors' edition, the one in `notebooks/`, keeps the solutions.
#
# ## 4 · Where to go next
#
# Open `01_rotations.ipynb`. Each notebook starts, like this one, with its learning goals,
# prerequisites and time, and ends with a checklist. Where a notebook names a part of the paper
# (Eq. 7, Table 2, Sec. 3.3), `docs/PAPER_MAP.md` says where the lab implements it and which
# notebook teaches it.

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] the set-up check says "Ready for the course"
# - [ ] I know which notebook comes next, what it needs first and about how long it takes
# - [ ] I can answer an exercise and read what its check cell says
