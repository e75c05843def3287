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
# # 02 · The canonical frame ("AMASS coordinate", Sec. 3.1)
#
# Mocap clips come in whatever world frame the capture lab used: facing north or east,
# starting in a corner of the room. The paper removes this arbitrary choice:
#
# > "For each sequence, we set the negative gravity direction as the Z-axis, set the horizontal
# > component from the left hip to the right hip as the X-axis, and determine the Y-axis
# > according to the right-hand rule. Also, the world origin is located at the body pelvis in
# > the first frame. [...] As a post-processing step, we transform all generated bodies back to
# > their original world coordinates."
#
# In this notebook, on real motion capture (the lab's DeepMimic samples, `lab.data`):
#
# 1. look at clips in the 3D player (`lab.viz.MotionPlayer`);
# 2. build the canonical frame step by step, with pictures;
# 3. apply it, check it, and see why it makes the representation **invariant to the world frame**;
# 4. the **pelvis-offset pitfall** with raw AMASS `trans`;
# 5. the inverse: putting (generated) motion back into the original world.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - load a real clip and play it in the 3D player (`lab.viz.MotionPlayer`)
# - build the paper's canonical frame (Z up, X along the hips, origin at the first pelvis) by hand and with `lab.motion.canonical`
# - show that canonical features do not depend on the world frame
# - avoid the pelvis-offset pitfall of raw AMASS `trans`, and take generated motion back to the world
#
# **Prerequisites.** 01 (rotation matrices, 6D).
#
# **Time.** about 35 min on a 2-core laptop (executing the notebook: 20 s, measured).

# %%
import math
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

import lab.data
from lab.geometry.rotations import rotation_about_z
from lab.geometry.skeleton import SMPL22
from lab.motion import Motion
from lab.motion.canonical import CanonicalFrame, canonicalize
from lab.utils import seed_everything
from lab.viz import MotionPlayer, plot_frame_axes, plot_frames, plot_skeleton, plot_trajectory, save_gif

seed_everything(0)
walk, run, dance = (lab.data.load_sample(n) for n in ("walk", "run", "dance_a"))
for m in (walk, run, dance):
    print(f"{m.name:>8}: {len(m):4d} frames at {m.fps:.0f} fps = {m.duration:.2f} s")

# %% [markdown]
# ## 1 · Look at the data
#
# Press ▶ to play (at the clip's own frame rate; the clips loop), drag the slider to scrub,
# drag in the view to orbit, scroll to zoom. The line on the ground is the pelvis trail. The
# player precomputes all joint positions once and sends only the current pose to the browser
# at each frame, so even a 10-minute clip plays smoothly.

# %%
# NBVAL_IGNORE_OUTPUT
MotionPlayer([walk, run, dance])

# %%
fig, axes = plt.subplots(2, 1, figsize=(11, 5.5))
plot_frames(walk, frames=7, ax=axes[0], plane="xz", title="walk, seen from the side (figures spread out)")
plot_frames(dance, frames=7, ax=axes[1], plane="yz", title="dance_a, seen from the front")
fig.tight_layout()


# %% [markdown]
# The samples happen to start near the world origin, facing +X. To see what the canonical
# frame is for, record the *same* walk in another world: turned by 130° about the vertical
# axis and shifted by a few metres. This is what different AMASS subsets look like to a model.
# A rigid change of world: pelvis $p \mapsto R_z p + s$, root orientation $R_0 \mapsto R_z R_0$.

# %%
def change_world(m, angle_deg, shift):
    Rz = rotation_about_z(math.radians(angle_deg))
    rot = m.rot.clone()
    rot[:, 0] = Rz @ m.rot[:, 0]
    return Motion(m.trans @ Rz.T + torch.tensor(shift), rot, m.fps, name=f"{m.name} (world B)")

walk_b = change_world(walk, 130.0, (2.0, -1.5, 0.0))
ax = plot_trajectory([walk, walk_b], labels=["walk, world A", "walk, world B"])
ax.set_title("the same clip in two world frames (top view, arrows = facing)")
plt.show()

# %% [markdown]
# ## 2 · The canonical frame, step by step
#
# Everything is read off the **first frame** of the clip.

# %%
j0 = walk_b.joint_positions()[0].double()           # (22, 3) first-frame joints, metres
l_hip, r_hip = j0[SMPL22.index("left_hip")], j0[SMPL22.index("right_hip")]
pelvis = j0[SMPL22.index("pelvis")]

z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)  # negative gravity: AMASS is Z up
hips = r_hip - l_hip                                # left hip -> right hip
horizontal = hips - (hips @ z) * z                  # drop the vertical part
x = horizontal / horizontal.norm()
y = torch.linalg.cross(z, x)                        # right-hand rule: Y = Z × X
print("hip vector        ", hips.numpy().round(3), f" (|vertical part| = {abs(hips @ z).item() * 100:.1f} cm)")
print("X = horizontal/|.|", x.numpy().round(3))
print("Y = Z × X         ", y.numpy().round(3), " (the direction the body faces)")
print("origin = pelvis   ", pelvis.numpy().round(3))

frame = CanonicalFrame.from_motion(walk_b)           # the library does the same
assert torch.allclose(frame.rotation, torch.stack([x, y, z]), atol=1e-6)
assert torch.allclose(frame.origin, pelvis, atol=1e-6)
print(frame)

# %% [markdown]
# `frame.rotation` has the new axes as its **rows**, so a world point $p$ gets the canonical
# coordinates $p' = R(p - o)$. Below: the first frame from above, with its hips and the new
# axes (red X, green Y) drawn at the pelvis, in world B.

# %%
fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.5))
plot_skeleton(j0, ax=a0, plane="xy")
a0.plot(*torch.stack([l_hip, r_hip])[:, :2].T, "k-", lw=4, alpha=0.4, label="left hip → right hip")
a0.plot(*l_hip[:2], "o", color="orange", ms=9, label="left hip")
plot_frame_axes(a0, frame.rotation, frame.origin, length=0.4, plane="xy", label="canon. ")
plot_frame_axes(a0, torch.eye(3), torch.tensor([2.45, -1.95, 0.0]), length=0.2, plane="xy", label="world ")
a0.legend(loc="upper left", fontsize=8); a0.set_title("first frame of walk (world B), top view")
a0.set_xlim(1.4, 2.8); a0.set_ylim(-2.0, -0.9)

plot_skeleton(j0, ax=a1, plane="xz")
a1.axhline(0, color="grey", lw=0.8)
a1.set_title("seen along world Y: Z (up) is kept"); a1.set_xlabel("x (m)"); a1.set_ylabel("z (m)")
fig.tight_layout()

# %% [markdown]
# ## 3 · Apply it
#
# For a `Motion` (whose `trans` is the **pelvis** position) the rigid transform is
# $t' = R(t - o)$ for the pelvis and $R_0' = R R_0$ for the root orientation; the local joint
# rotations, and so the pose itself, do not change. `canonicalize(m)` returns the canonical
# motion and its frame.

# %%
walk_c, frame = canonicalize(walk_b)
walk_c.name = "walk (canonical)"
floor_c = -frame.origin[2].item()                   # the floor z = 0 is now at minus the pelvis height
jc = walk_c.joint_positions()
hips_c = jc[0, SMPL22.index("right_hip")] - jc[0, SMPL22.index("left_hip")]
print("first-frame pelvis :", walk_c.trans[0].numpy().round(6))
print("first-frame hips   :", hips_c.numpy().round(4), "(along +X, no Y component)")
moved = (jc - frame.apply_points(walk_b.joint_positions())).abs().max().item()
print(f"joints = rigid transform of the world joints (max difference < 1e-5 m): {moved < 1e-5}")
assert walk_c.trans[0].abs().max() < 1e-5 and hips_c[0] > 0 and abs(hips_c[1]) < 1e-5
assert moved < 1e-5

# %%
fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
plot_trajectory([walk, walk_b], labels=["world A", "world B"], ax=axes[0])
axes[0].set_title("before: two worlds")
plot_trajectory([canonicalize(walk)[0], walk_c], labels=["A canonicalised", "B canonicalised"],
                colors=["#1f77b4", "#ff7f0e"], ax=axes[1])
axes[1].lines[0].set_linewidth(6); axes[1].lines[0].set_alpha(0.4)
plot_frame_axes(axes[1], torch.eye(3), torch.zeros(3), length=0.3, plane="xy")
axes[1].set_title("after: one path, starting at 0, walking along +Y")
plot_frames(walk_c, frames=3, ax=axes[2], plane="yz", centre=False, ground=floor_c,
            title="after: side view (y, z), first, middle and last frame")
fig.tight_layout()

# %% [markdown]
# ### Why: a representation that does not depend on the world frame
#
# The model sees the 135-D feature vector per frame (`Motion.to_features`: pelvis position +
# 22 × 6D). In world A and world B the *same* movement gives different features (the pelvis
# position and the root orientation differ), so a model would have to learn every motion in
# every heading and place. After canonicalising they agree to float precision, whatever the
# turn and shift.

# %%
ref = canonicalize(walk)[0].to_features()
print(f"{'world turn':>10} {'raw features differ by':>24} {'canonical features differ by':>30}")
for angle in (0.0, 45.0, 130.0, 180.0, -90.0):
    other = change_world(walk, angle, (3.0, -2.0, 0.0))
    raw = (other.to_features() - walk.to_features()).abs().max().item()
    canon = (canonicalize(other)[0].to_features() - ref).abs().max().item()
    print(f"{angle:>9.0f}° {raw:>24.3f} {'< 1e-5' if canon < 1e-5 else canon:>30}")
    assert canon < 1e-5

# %% [markdown]
# ## 4 · The pelvis-offset pitfall (raw AMASS `trans`)
#
# In the lab, `Motion.trans` is the pelvis, so the transform above is simply rigid. **Raw
# AMASS files are different**: their `trans` is the SMPL *model origin*, and SMPL rotates the
# body about the **pelvis**, which sits at the rest offset $r$ = `SMPL22.root_offset` from
# that origin: pelvis $= \text{trans} + r$ (no rotation applied to $r$). Our sample files are
# stored exactly that way; `lab.io.load_amass` adds $r$ when loading.
#
# If one canonicalises raw AMASS arrays and treats `trans` as a point,
# $\text{trans}' = R(\text{trans} - o)$, the body is rotated about the wrong point and **jumps**
# by $R r - r$. The correct update rotates the pelvis and subtracts the offset again,
# $\text{trans}' = R(\text{trans} + r - o) - r$ (`CanonicalFrame.apply_amass`).

# %%
from lab.io.amass import read_npz

raw = read_npz(lab.data.SAMPLES_DIR / "walk.npz")       # the file as AMASS stores it
r = SMPL22.root_offset
print("root offset r =", r.numpy().round(3), "m")
print("file trans + r == Motion.trans:", torch.allclose(torch.from_numpy(raw["trans"]).float() + r, walk.trans, atol=1e-6))

amass_trans_b = walk_b.trans - r                         # world B clip, as raw AMASS arrays
root_b = walk_b.rot[:, 0]
correct, root_c = frame.apply_amass(amass_trans_b, root_b)
naive = frame.apply_points(amass_trans_b)                # WRONG: trans is not the pelvis

R = frame.rotation.float()
jump = (naive - correct)[0]
print(f"naive - correct = {jump.numpy().round(3)}, |jump| = {jump.norm() * 100:.1f} cm")
print(f"|R r - r|       = {(R @ r - r).norm() * 100:.1f} cm   (the same for every frame)")
assert torch.allclose(correct + r, walk_c.trans, atol=1e-5)   # correct == the Motion route
assert torch.allclose(jump, r - R @ r, atol=1e-5)

# %%
# the bodies that the two AMASS arrays describe (pelvis = trans + r)
as_motion = lambda t, name: Motion(t + r, torch.cat([root_c[:, None], walk_b.rot[:, 1:]], 1), walk.fps, name=name)
good, bad = as_motion(correct, "correct"), as_motion(naive, "naive")

fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.5))
for m, col in ((good, "#2ca02c"), (bad, "#d62728")):
    j = m.joint_positions()[0]
    plot_skeleton(j, ax=a0, plane="xy", color=col, label=m.name)
    plot_skeleton(j, ax=a1, plane="yz", color=col, label=m.name)
for a in (a0, a1):
    a.plot(0, 0, "k+", ms=14, mew=2, label="canonical origin")
    a.legend(fontsize=8)
a0.set_title(f"first frame, top view: the naive body is off by {jump.norm() * 100:.0f} cm")
a1.set_title("side view"); a1.axhline(floor_c, color="grey", lw=0.8)  # the floor
fig.tight_layout()

# %% [markdown]
# The naive body starts beside the origin instead of on it, and since the error is the same
# for every frame the whole clip is shifted. For a turn by $\varphi$ about Z,
# $|Rr - r| = 2\sin(\varphi/2)\,|r_{xy}|$: up to 44 cm for SMPL's 22 cm horizontal offset. (In
# AMASS the rest offset depends on the body shape `betas`, so it also differs between
# subjects.) Both side by side in 3D, at their true positions:

# %%
# NBVAL_IGNORE_OUTPUT
MotionPlayer([good, bad], arrangement="true", colors=["#2ca02c", "#d62728"])

# %% [markdown]
# ## 5 · Back to the original world
#
# The model is trained and generates in the canonical frame; to show (or evaluate) its
# output in the world the seed clip came from, apply the **inverse** transform,
# $t = R^\top t' + o$, $R_0 = R^\top R_0'$ (`CanonicalFrame.invert`). Two checks: the
# canonical walk goes back exactly onto world B; and a clip that starts in canonical
# coordinates (here the real `run` clip canonicalised, standing in for a generated
# continuation) is placed where world B's walker stands, facing the same way.

# %%
back = frame.invert(walk_c)
err = (back.joint_positions() - walk_b.joint_positions()).abs().max().item()
print(f"invert(apply(walk_b)) == walk_b (max joint difference < 1e-5 m): {err < 1e-5}")
assert err < 1e-5

run_c, _ = canonicalize(run)                  # "generated" motion, in canonical coordinates
run_b = frame.invert(run_c)                   # ... shown in walk_b's world
ax = plot_trajectory([walk_b, run_b], labels=["walk (world B)", "run, put into world B"])
ax.set_title("canonical motion taken back to the original world")
start = run_b.trans[0] - walk_b.trans[0]
print("run starts at walk's first pelvis:", start.abs().max().item() < 1e-5)

# %% [markdown]
# The frame is plain data (a rotation and an origin), so it can be stored next to a clip and
# used later to take generated motion back:

# %%
with tempfile.TemporaryDirectory() as d:
    np.savez(Path(d) / "frame.npz", **frame.to_dict())
    with np.load(Path(d) / "frame.npz", allow_pickle=False) as z:
        loaded = CanonicalFrame.from_dict(z)
print("saved and loaded:", torch.equal(loaded.rotation, frame.rotation) and torch.equal(loaded.origin, frame.origin))

# %% [markdown]
# ## 6 · Given and generated frames
#
# The paper's user study paints given (seed) frames **grey** and generated frames **red**.
# Every `lab.viz` function takes `given_frames` for that; here the first 10 frames of each
# canonical clip count as "given".

# %%
# NBVAL_IGNORE_OUTPUT
MotionPlayer([walk_c, canonicalize(dance)[0]], given_frames=10)

# %%
fig, (a0, a1) = plt.subplots(1, 2, figsize=(13, 3.6), gridspec_kw={"width_ratios": [2.2, 1]})
plot_frames(walk_c, frames=[0, 5, 9, 14, 22, 30, 38], plane="yz", given_frames=10, ax=a0, ground=floor_c,
            title="walk, all real: frames 0-9 grey as if 'given', the rest red as if 'generated'")
plot_trajectory(walk_c, given_frames=10, ax=a1)
handles, _ = a1.get_legend_handles_labels()
a1.legend(handles, ["frames 0-9 (grey: 'given')", "the rest (real, red as 'generated')"], fontsize=8)
fig.tight_layout()

with tempfile.TemporaryDirectory() as d:          # a GIF to share a clip
    gif = save_gif(walk_c, Path(d) / "walk.gif", given_frames=10, stride=2, figsize=(3, 3), dpi=60)
    print(f"wrote {gif.name}: {gif.stat().st_size > 0}")

# %% [markdown]
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="02.1" tags=["exercise"]
# **Exercise 1.** Canonicalise a clip that is already canonical. What frame do you get, and why?
# *Answer:* `answer =` the frame's 3 × 3 rotation.

# %% [markdown] tags=["solution"]
# **Solution 1.** The identity (up to float error): its first pelvis is already at 0 and its hips along +X.

# %% tags=["solution"]
import lab.exercises

_, f2 = canonicalize(walk_c)
assert torch.allclose(f2.rotation, torch.eye(3, dtype=f2.rotation.dtype), atol=1e-5) and f2.origin.abs().max() < 1e-5
lab.exercises.check("02.1", f2.rotation)

# %% [markdown] exercise="02.2" tags=["exercise"]
# **Exercise 2.** The canonical frame is built from the first frame only. Take `walk[10:]` (the same
# clip, starting later): is its canonical version the same as `canonicalize(walk)[0][10:]`?
# What does that mean for a model trained on random crops of long sequences?
# *Answer:* `answer =` the largest absolute difference of the two pelvis paths (`.trans`), in metres.

# %% [markdown] tags=["solution"]
# **Solution 2.** No: the first frame of the crop defines a different origin and heading (the walker has moved
# and its hips swing a little), so the numbers differ by a rigid transform. Crops have to be
# canonicalised *after* cropping, so that every training sample starts at the origin facing +Y,
# as the model will see at test time.

# %% tags=["solution"]
crop_diff = (canonicalize(walk[10:])[0].trans - canonicalize(walk)[0][10:].trans).abs().max().item()
print(f"crop vs crop-of-canonical differ by up to {crop_diff:.2f} m")
lab.exercises.check("02.2", crop_diff)

# %% [markdown] exercise="02.3" tags=["exercise"]
# **Exercise 3.** Check the formula $|Rr - r| = 2\sin(\varphi/2)\,|r_{xy}|$ for the jump of the naive
# method, where $\varphi$ is the angle of the canonical rotation about Z.
# *Answer:* `answer = lambda phi, r: ...`, the length $|R_z(\varphi)\,r - r|$ by the formula.

# %% tags=["solution"]
phi = math.atan2(frame.rotation[1, 0], frame.rotation[0, 0])
jump_formula = lambda phi, r: 2 * abs(math.sin(phi / 2)) * r[:2].norm().item()
assert abs(jump_formula(phi, r) - jump.norm()) < 1e-5
print(f"canonical rotation about Z: {math.degrees(phi):.1f}°, jump {jump.norm() * 100:.1f} cm by either route")
lab.exercises.check("02.3", jump_formula)

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can build the canonical frame of a clip by hand: Z up, X along the hips, Y = Z × X, origin at the first pelvis
# - [ ] I can check that two world frames give the same canonical features
# - [ ] I know that raw AMASS `trans` is not the pelvis, and how `apply_amass` handles it
# - [ ] I can take generated (canonical) motion back into the seed clip's world with `invert`
