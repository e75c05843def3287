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
# # 01 · Rotations: matrices, axis-angle, quaternions, Euler angles and 6D
#
# The paper represents a body pose by the rotation of each of SMPL's 22 joints relative to
# its parent, "with rotations represented in a 6D continuous space [21], which has proven
# useful for back-propagation" (Sec. 3.1). A frame is then 3 (pelvis position) + 22 × 6 = 135
# numbers. This notebook explains why 6D and not the usual suspects:
#
# 1. the five representations, and converting between them (`lab.geometry.rotations`);
# 2. round trips, and the **rows-vs-columns 6D pitfall**;
# 3. **continuity**: every representation with 3 or 4 numbers jumps somewhere (Zhou et al.,
#    CVPR 2019), 6D does not; seen numerically and in a plot;
# 4. a small **regression experiment**: a network learns a rotation with each representation,
#    and the error shows the difference.
#
# Conventions of the lab (`docs/CONVENTIONS.md`): matrices act on column vectors
# ($v' = Rv$), quaternions are **w, x, y, z**, 6D is the first two **columns** of $R$.

# %% [markdown] tags=["header"]
# **Learning goals.**
#
# - convert between rotation matrices, axis-angle, quaternions (w, x, y, z), Euler angles and 6D with `lab.geometry.rotations`
# - tell the 6D columns layout from pytorch3d's rows layout, and what mixing them does
# - explain why every 3- or 4-number representation jumps somewhere and 6D does not
# - read a regression experiment: where on SO(3) each representation fails
#
# **Prerequisites.** none (Python, PyTorch tensors and a little linear algebra).
#
# **Time.** about 40 min on a 2-core laptop (executing the notebook: 25 s, measured).

# %%
import math

import matplotlib.pyplot as plt
import torch

from lab.geometry import rotations as rot
from lab.lessons import rotreg
from lab.utils import seed_everything

gen = seed_everything(0)
torch.set_default_dtype(torch.float64)  # this notebook checks identities to 1e-12
deg = math.degrees

# %% [markdown]
# ## 1 · Rotation matrices
#
# A rotation is a 3 × 3 matrix with orthonormal columns and determinant +1 (the group
# SO(3)). Its columns are the images of the axes: column 0 is where $e_x$ goes, and so on.
# Nine numbers, six constraints: a rotation has three degrees of freedom.

# %%
Rz = rot.rotation_about_z(math.pi / 2)           # 90° about the up axis
print(Rz.round(decimals=6))
print("R e_x =", (Rz @ torch.tensor([1.0, 0, 0])).round(decimals=6).tolist())
print("orthonormal:", torch.allclose(Rz.T @ Rz, torch.eye(3)), " det:", round(torch.linalg.det(Rz).item(), 6))

Rx = rot.euler_to_matrix(torch.tensor([math.pi / 2, 0, 0]))  # 90° about X
print("Rz Rx == Rx Rz?", torch.allclose(Rz @ Rx, Rx @ Rz), "(rotations do not commute)")

# %% [markdown]
# ## 2 · Axis-angle (what SMPL and AMASS store)
#
# A unit axis $\hat a$ times an angle $\theta$: three numbers. Rodrigues' formula gives the
# matrix, $R = I + \sin\theta\,[\hat a]_\times + (1-\cos\theta)\,[\hat a]_\times^2$. Going back,
# `matrix_to_axis_angle` returns the angle in $[0, \pi]$: a turn by 200° about $\hat a$ comes
# back as 160° about $-\hat a$. Same rotation, different numbers.

# %%
axis = torch.tensor([0.0, 0.0, 1.0])
aa = axis * math.radians(200)
back = rot.matrix_to_axis_angle(rot.axis_angle_to_matrix(aa))
print("in :", aa.round(decimals=4).tolist(), f"angle {deg(aa.norm()):.1f}°")
print("out:", back.round(decimals=4).tolist(), f"angle {deg(back.norm()):.1f}°")

R = rotreg.random_rotations(1000, gen)
err = rot.geodesic_angle(rot.axis_angle_to_matrix(rot.matrix_to_axis_angle(R)), R)
print(f"matrix -> axis-angle -> matrix, 1000 random rotations: max error < 1e-12 rad: {err.max().item() < 1e-12}")
assert err.max() < 1e-9

# %% [markdown]
# ## 3 · Quaternions (w, x, y, z)
#
# $q = (\cos\frac\theta2, \hat a \sin\frac\theta2)$, four numbers with $|q| = 1$. Composition is the
# Hamilton product. **$q$ and $-q$ are the same rotation** (the double cover), so a
# quaternion-valued function must *choose* one of the two; `matrix_to_quat` picks $w \ge 0$.

# %%
q = rot.matrix_to_quat(R[:3])
print("q  :", q[0].round(decimals=4).tolist())
print("same matrix for q and -q:", torch.allclose(rot.quat_to_matrix(q), rot.quat_to_matrix(-q)))

# composition: quaternion product == matrix product
qa, qb = rot.matrix_to_quat(R[0]), rot.matrix_to_quat(R[1])
print("q_a*q_b matches R_a R_b:", torch.allclose(rot.quat_to_matrix(rot.quat_multiply(qa, qb)), R[0] @ R[1]))

err = rot.geodesic_angle(rot.quat_to_matrix(rot.matrix_to_quat(R)), R)
print(f"round trip: max error < 1e-12 rad: {err.max().item() < 1e-12}")
assert err.max() < 1e-9

# %% [markdown]
# ## 4 · Euler angles and gimbal lock
#
# Three angles about three axes in turn; `lab` uses intrinsic order, so `"XYZ"` means
# $R = R_x(a) R_y(b) R_z(c)$. When the middle angle is ±90° the first and last axes line up
# (**gimbal lock**): at $b = 90°$, $R_x(a)R_y(b)R_z(c) = R_y(90°)R_z(a + c)$, so only $a + c$
# matters, a whole line of $(a, c)$ pairs gives the same rotation, and the inverse map has to
# pick one.

# %%
b = math.pi / 2
A = rot.euler_to_matrix(torch.tensor([0.3, b, 0.0]))
B = rot.euler_to_matrix(torch.tensor([0.1, b, 0.2]))  # a different triple, same a + c ...
print("same rotation:", torch.allclose(A, B))       # ... the same matrix
print("matrix_to_euler picks:", rot.matrix_to_euler(A).round(decimals=4).tolist())

err = rot.geodesic_angle(rot.euler_to_matrix(rot.matrix_to_euler(R)), R)
print(f"round trip (random rotations): max error < 1e-12 rad: {err.max().item() < 1e-12}")
assert err.max() < 1e-9

# %% [markdown]
# ## 5 · The 6D representation
#
# Keep the first two columns of $R$: six numbers. To decode *any* six numbers (say, a
# network's output), Gram-Schmidt them: normalise the first 3-vector, remove its component
# from the second and normalise, and take the cross product as the third column. No
# constraint to enforce, no normalisation that can fail except for parallel vectors.

# %%
r6 = rot.matrix_to_rot6d(Rz)
print("6D of Rz(90°):", r6.round(decimals=4).tolist(), " = [R[:,0], R[:,1]]")

raw = torch.randn(5, 6, generator=gen)            # arbitrary numbers, e.g. network outputs
Rraw = rot.rot6d_to_matrix(raw)
print("valid rotations:", torch.allclose(Rraw.transpose(-1, -2) @ Rraw, torch.eye(3).expand(5, 3, 3)),
      " det:", torch.linalg.det(Rraw).round(decimals=6).tolist())

err = rot.geodesic_angle(rot.rot6d_to_matrix(rot.matrix_to_rot6d(R)), R)
print(f"round trip: max error < 1e-12 rad: {err.max().item() < 1e-12}")
assert err.max() < 1e-9


# %% [markdown]
# ### Pitfall: rows or columns?
#
# Zhou et al. (and this lab) keep the first two **columns**. pytorch3d's
# `matrix_to_rotation_6d` keeps the first two **rows**. Both decode to valid rotations, so
# mixing them raises no error: it silently **transposes** every rotation, i.e. applies
# $R^{-1}$ instead of $R$. The error is twice the rotation angle.

# %%
def rows_6d(R):  # what pytorch3d stores
    return torch.cat([R[..., 0, :], R[..., 1, :]], dim=-1)

mixed = rot.rot6d_to_matrix(rows_6d(R))          # rows read as if they were columns
print("decoded == R transposed:", torch.allclose(mixed, R.transpose(-1, -2)))
angle = rot.geodesic_angle(torch.eye(3).expand_as(R), R)
err = rot.geodesic_angle(mixed, R)
for a in (10, 30, 60):
    Ra = rot.axis_angle_to_matrix(torch.tensor([0.6, 0.0, 0.8]) * math.radians(a))
    print(f"a {a}° rotation, decoded from rows as columns: error {deg(rot.geodesic_angle(rot.rot6d_to_matrix(rows_6d(Ra)), Ra)):.1f}°")
print(f"over 1000 random rotations: mean error {deg(err.mean()):.0f}°, max {deg(err.max()):.0f}°")
# 2θ, folded back into [0, π] (a turn by more than 180° is a shorter turn the other way)
assert torch.allclose(err, torch.minimum(2 * angle, 2 * math.pi - 2 * angle), atol=1e-6)

# %% [markdown]
# ## 6 · Continuity: walk once around a circle of rotations
#
# Take the rotations $R(t)$ by angle $t \in [0°, 360°]$ about one fixed axis: a smooth
# *closed* loop in SO(3). Encode every $R(t)$ and look at the codes. A continuous
# representation must change a little when $R$ changes a little. Zhou et al. prove that no
# map from SO(3) into $\mathbb{R}^3$ or $\mathbb{R}^4$ can do that everywhere (and be invertible);
# one into $\mathbb{R}^5$ or more can, e.g. 6D.

# %%
path = rotreg.rotation_path(721, axis=(1.0, 2.0, 3.0))   # 0.5° steps
t = torch.linspace(0, 360, 721)
codes = rotreg.path_codes(path)
print(f"path step: {math.radians(0.5):.4f} rad")
for name, c in codes.items():
    jump, i = rotreg.max_jump(c)
    print(f"{name:>10}: largest step between neighbours {jump:6.3f}  at t = {t[i].item():5.1f}°")

# %%
fig, axes = plt.subplots(1, 4, figsize=(15, 3.2), sharex=True)
for ax, (name, c) in zip(axes, codes.items()):
    ax.plot(t, c, lw=1.2)
    ax.set_title(name)
    ax.set_xlabel("t (degrees along the loop)")
axes[0].set_ylabel("code components")
fig.suptitle("The same smooth loop of rotations in four representations: only 6D has no jump")
fig.tight_layout()

# %% [markdown]
# What happens at the jumps:
#
# - **axis-angle** at $t = 180°$: the angle would exceed π, so it wraps to $2\pi - t$ and the
#   axis flips: the code leaps from $+\pi\hat a$ to $-\pi\hat a$ (a step of $2\pi$).
# - **quaternion** at $t = 180°$: $w = \cos(t/2)$ would turn negative, and choosing $w \ge 0$
#   flips the whole quaternion (a step of 2). Not choosing is no fix: then $R \mapsto q$ is
#   not a function.
# - **Euler** angles wrap at ±180° (and are ill-conditioned near gimbal lock).
# - **6D** moves by one path step (0.0087 rad ≈ a 0.5° turn, times at most √2).
#
# ## 7 · Does it matter for learning? A regression experiment
#
# A small MLP sees a point cloud rotated by a random $R$ (8 fixed points, flattened) and must
# output $R$, in each representation; the output is decoded to a matrix and every run uses
# the same loss $\lVert R_\text{pred} - R\rVert^2$, data, seed and budget (600 Adam steps,
# float64, CPU). The code is `lab.lessons.rotreg.train_regressor`. Errors are geodesic angles on
# 2000 new random rotations.

# %%
results = rotreg.run_experiment(steps=600, seed=0)
print(f"{'representation':>15} {'mean':>7} {'median':>7} {'max':>7}   (test error, degrees)")
for name, r in results.items():
    print(f"{name:>15} {r.mean:7.1f} {r.median:7.1f} {r.max:7.1f}")
print("\nwhere the large errors are (angle of the test rotation, degrees):")
for name, r in results.items():
    ang, e = torch.as_tensor(r.test_angles), torch.as_tensor(r.test_errors)
    big = ang[e > 90]
    near = f", {(big > 150).sum().item()} of them at rotations > 150°" if len(big) else ""
    print(f"{name:>15}: worst error {e.max():5.1f}° at a {ang[e.argmax()]:5.1f}° rotation; "
          f"{len(big):2d} errors > 90°{near}")

# %%
fig, (a0, a1) = plt.subplots(1, 2, figsize=(13, 4))
for name, r in results.items():
    a0.semilogy(torch.tensor(r.losses).cummin(0).values, label=name)
    a1.scatter(r.test_angles, r.test_errors, s=3, alpha=0.5, label=name)
a0.set(xlabel="step", ylabel="training loss (running min)", title="training")
a1.set(xlabel="true rotation angle (degrees)", ylabel="test error (degrees)", yscale="log",
       title="error vs rotation angle")
a0.legend(); a1.legend(markerscale=4)
fig.tight_layout()

# %% [markdown] quotes=["38", "39", "179.7", "122.7", "142.2", "3.5"]
# Euler angles and axis-angle leave 38 and 39 of the 2000 test rotations with errors over
# 90° (up to 179.7°), all of them at rotations by more than 150°: close to their
# discontinuity at 180° (right panel), where the target code jumps and a continuous network
# has to interpolate across the jump. The quaternion fails far less often (3 errors over 90°),
# and not only next to its jump at $w = 0$: its worst error, 122.7°, is at a 142.2° rotation,
# so the wrong interpolation across the jump spreads tens of degrees away from it. 6D has no
# such place; its worst case stays at 3.5° and its mean is several times lower. This is
# why the paper's network outputs 6D for every joint.

# %%
assert results["6d"].max < 10, "6D should have no catastrophic errors"
for name in ("euler", "axis_angle", "quaternion"):
    assert results[name].max > 90, f"{name} should fail somewhere near its discontinuity"
    assert results[name].mean > 2 * results["6d"].mean
print("checks passed")

# %% [markdown]
# ## Exercises
#
# Each exercise ends with what to put in `answer`; in the student edition a cell after it
# checks your answer (`lab.exercises.check`).

# %% [markdown] exercise="01.1" tags=["exercise"]
# **Exercise 1.** Write the 6D code of $R_z(\varphi)$ by hand as a function of $\varphi$ and check it
# against `rot.matrix_to_rot6d` for $\varphi = 30°$.
# *Answer:* `answer = lambda phi: ...` returning the six numbers.

# %% [markdown] tags=["solution"]
# **Solution 1.** $R_z(\varphi)$ has columns $(\cos\varphi, \sin\varphi, 0)$ and $(-\sin\varphi, \cos\varphi, 0)$, so the
# code is $(\cos\varphi, \sin\varphi, 0, -\sin\varphi, \cos\varphi, 0)$.

# %% tags=["solution"]
import lab.exercises


def code_rz(phi):
    return torch.tensor([math.cos(phi), math.sin(phi), 0, -math.sin(phi), math.cos(phi), 0])

p = math.radians(30)
assert torch.allclose(code_rz(p), rot.matrix_to_rot6d(rot.rotation_about_z(p)))
lab.exercises.check("01.1", code_rz)


# %% [markdown] exercise="01.2" tags=["exercise"]
# **Exercise 2.** Convert rows-layout 6D (pytorch3d) into the lab's columns layout *without* a
# full matrix decode (no call of `rot.rot6d_to_matrix`). Check on `R` that your conversion
# followed by `rot6d_to_matrix` gives back `R`.
# *Answer:* `answer = rows_to_cols`, your function from codes of shape `(..., 6)` to codes of shape `(..., 6)`.

# %% [markdown] tags=["solution"]
# **Solution 2.** Column 0 of $R$ is $(R_{00}, R_{10}, R_{20})$ and column 1 is $(R_{01}, R_{11}, R_{21})$: the first
# two entries of each come straight from the two stored rows, the third needs the third row,
# which for a rotation is the cross product of the first two (rows are orthonormal and
# right-handed too). So one cross product and a re-ordering suffice; a pure re-ordering of the
# six numbers does not. (This assumes the code is an exact rotation's rows; an arbitrary network
# output would first need Gram-Schmidt.)

# %% tags=["solution"]
def rows_to_cols(r6_rows):
    r0, r1 = r6_rows[..., :3], r6_rows[..., 3:]
    r2 = torch.linalg.cross(r0, r1)  # the third row
    return torch.stack([r0[..., 0], r1[..., 0], r2[..., 0], r0[..., 1], r1[..., 1], r2[..., 1]], dim=-1)

assert torch.allclose(rot.rot6d_to_matrix(rows_to_cols(rows_6d(R))), R)
lab.exercises.check("01.2", rows_to_cols)

# %% [markdown] exercise="01.3" tags=["exercise"]
# **Exercise 3.** Why does decoding quaternions normalise first, and what would a network have to
# learn if the quaternion target were *not* sign-canonicalised (either $q$ or $-q$ at random)?
# *Answer:* `answer =` the four numbers an L2 regressor's best prediction converges to for such a target.

# %% [markdown] tags=["solution"]
# **Solution 3.** Normalising lets the network output any 4 numbers (except 0). With a random sign the target
# is not a function of the input: the best an L2 regressor can do is the average of $q$ and
# $-q$, i.e. 0. With the $w \ge 0$ choice it is a function, but a discontinuous one at
# $w = 0$ (180° rotations), which is where section 7 finds most of the large errors. A loss on
# the matrix (as here) is sign-invariant but does not remove the discontinuity of the
# *inverse* map the network must implement.

# %% tags=["solution"]
q_target = rot.matrix_to_quat(R[0])
best = 0.5 * q_target + 0.5 * (-q_target)  # the L2-optimal constant for target q or -q, each with probability 1/2
lab.exercises.check("01.3", best)

# %%
torch.set_default_dtype(torch.float32)  # back to the library default

# %% [markdown] tags=["checklist"]
# ## Checklist
#
# - [ ] I can convert a rotation into each of the five representations and back with `lab.geometry.rotations`
# - [ ] I know which layout (rows or columns) a 6D code is in before I decode it
# - [ ] I can say where axis-angle, quaternions and Euler angles jump, and why 6D does not
# - [ ] I can explain why the paper's network outputs 6D per joint
