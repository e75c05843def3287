"""Build notebooks/01_rotations.ipynb and notebooks/02_canonical_frame.ipynb from this script.

The notebooks are written here as lists of cells, so their text can be reviewed as code.
Run, then execute them in place (outputs are committed):

    .venv/bin/python scripts/make_nb_01_02.py
    .venv/bin/jupyter nbconvert --to notebook --execute --inplace notebooks/01_rotations.ipynb
    .venv/bin/jupyter nbconvert --to notebook --execute --inplace notebooks/02_canonical_frame.ipynb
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
T01, T02 = 29, 23

# ======================================================================== 01_rotations
NB01 = [
    md(r"""
    # 01 · Rotations: matrices, axis-angle, quaternions, Euler angles and 6D

    The paper represents a body pose by the rotation of each of SMPL's 22 joints relative to
    its parent, "with rotations represented in a 6D continuous space [21], which has proven
    useful for back-propagation" (Sec. 3.1). A frame is then 3 (pelvis position) + 22 × 6 = 135
    numbers. This notebook explains why 6D and not the usual suspects:

    1. the five representations, and converting between them (`lab.rotations`);
    2. round trips, and the **rows-vs-columns 6D pitfall**;
    3. **continuity**: every representation with 3 or 4 numbers jumps somewhere (Zhou et al.,
       CVPR 2019), 6D does not; seen numerically and in a plot;
    4. a small **regression experiment**: a network learns a rotation with each representation,
       and the error shows the difference.

    Conventions of the lab (`docs/CONVENTIONS.md`): matrices act on column vectors
    ($v' = Rv$), quaternions are **w, x, y, z**, 6D is the first two **columns** of $R$.
    """),
    header(["convert between rotation matrices, axis-angle, quaternions (w, x, y, z), Euler angles and 6D with `lab.rotations`",
            "tell the 6D columns layout from pytorch3d's rows layout, and what mixing them does",
            "explain why every 3- or 4-number representation jumps somewhere and 6D does not",
            "read a regression experiment: where on SO(3) each representation fails"],
           "none (Python, PyTorch tensors and a little linear algebra).", 40, T01),
    code(r"""
    import math

    import matplotlib.pyplot as plt
    import torch

    from lab import rotations as rot
    from lab import rotreg
    from lab.utils import seed_everything

    gen = seed_everything(0)
    torch.set_default_dtype(torch.float64)  # this notebook checks identities to 1e-12
    deg = math.degrees
    """),
    md(r"""
    ## 1 · Rotation matrices

    A rotation is a 3 × 3 matrix with orthonormal columns and determinant +1 (the group
    SO(3)). Its columns are the images of the axes: column 0 is where $e_x$ goes, and so on.
    Nine numbers, six constraints: a rotation has three degrees of freedom.
    """),
    code(r"""
    Rz = rot.rotation_about_z(math.pi / 2)           # 90° about the up axis
    print(Rz.round(decimals=6))
    print("R e_x =", (Rz @ torch.tensor([1.0, 0, 0])).round(decimals=6).tolist())
    print("orthonormal:", torch.allclose(Rz.T @ Rz, torch.eye(3)), " det:", round(torch.linalg.det(Rz).item(), 6))

    Rx = rot.euler_to_matrix(torch.tensor([math.pi / 2, 0, 0]))  # 90° about X
    print("Rz Rx == Rx Rz?", torch.allclose(Rz @ Rx, Rx @ Rz), "(rotations do not commute)")
    """),
    md(r"""
    ## 2 · Axis-angle (what SMPL and AMASS store)

    A unit axis $\hat a$ times an angle $\theta$: three numbers. Rodrigues' formula gives the
    matrix, $R = I + \sin\theta\,[\hat a]_\times + (1-\cos\theta)\,[\hat a]_\times^2$. Going back,
    `matrix_to_axis_angle` returns the angle in $[0, \pi]$: a turn by 200° about $\hat a$ comes
    back as 160° about $-\hat a$. Same rotation, different numbers.
    """),
    code(r"""
    axis = torch.tensor([0.0, 0.0, 1.0])
    aa = axis * math.radians(200)
    back = rot.matrix_to_axis_angle(rot.axis_angle_to_matrix(aa))
    print("in :", aa.round(decimals=4).tolist(), f"angle {deg(aa.norm()):.1f}°")
    print("out:", back.round(decimals=4).tolist(), f"angle {deg(back.norm()):.1f}°")

    R = rotreg.random_rotations(1000, gen)
    err = rot.geodesic_angle(rot.axis_angle_to_matrix(rot.matrix_to_axis_angle(R)), R)
    print(f"matrix -> axis-angle -> matrix, 1000 random rotations: max error < 1e-12 rad: {err.max().item() < 1e-12}")
    assert err.max() < 1e-9
    """),
    md(r"""
    ## 3 · Quaternions (w, x, y, z)

    $q = (\cos\frac\theta2, \hat a \sin\frac\theta2)$, four numbers with $|q| = 1$. Composition is the
    Hamilton product. **$q$ and $-q$ are the same rotation** (the double cover), so a
    quaternion-valued function must *choose* one of the two; `matrix_to_quat` picks $w \ge 0$.
    """),
    code(r"""
    q = rot.matrix_to_quat(R[:3])
    print("q  :", q[0].round(decimals=4).tolist())
    print("same matrix for q and -q:", torch.allclose(rot.quat_to_matrix(q), rot.quat_to_matrix(-q)))

    # composition: quaternion product == matrix product
    qa, qb = rot.matrix_to_quat(R[0]), rot.matrix_to_quat(R[1])
    print("q_a*q_b matches R_a R_b:", torch.allclose(rot.quat_to_matrix(rot.quat_multiply(qa, qb)), R[0] @ R[1]))

    err = rot.geodesic_angle(rot.quat_to_matrix(rot.matrix_to_quat(R)), R)
    print(f"round trip: max error < 1e-12 rad: {err.max().item() < 1e-12}")
    assert err.max() < 1e-9
    """),
    md(r"""
    ## 4 · Euler angles and gimbal lock

    Three angles about three axes in turn; `lab` uses intrinsic order, so `"XYZ"` means
    $R = R_x(a) R_y(b) R_z(c)$. When the middle angle is ±90° the first and last axes line up
    (**gimbal lock**): at $b = 90°$, $R_x(a)R_y(b)R_z(c) = R_y(90°)R_z(a + c)$, so only $a + c$
    matters, a whole line of $(a, c)$ pairs gives the same rotation, and the inverse map has to
    pick one.
    """),
    code(r"""
    b = math.pi / 2
    A = rot.euler_to_matrix(torch.tensor([0.3, b, 0.0]))
    B = rot.euler_to_matrix(torch.tensor([0.1, b, 0.2]))  # a different triple, same a + c ...
    print("same rotation:", torch.allclose(A, B))       # ... the same matrix
    print("matrix_to_euler picks:", rot.matrix_to_euler(A).round(decimals=4).tolist())

    err = rot.geodesic_angle(rot.euler_to_matrix(rot.matrix_to_euler(R)), R)
    print(f"round trip (random rotations): max error < 1e-12 rad: {err.max().item() < 1e-12}")
    assert err.max() < 1e-9
    """),
    md(r"""
    ## 5 · The 6D representation

    Keep the first two columns of $R$: six numbers. To decode *any* six numbers (say, a
    network's output), Gram-Schmidt them: normalise the first 3-vector, remove its component
    from the second and normalise, and take the cross product as the third column. No
    constraint to enforce, no normalisation that can fail except for parallel vectors.
    """),
    code(r"""
    r6 = rot.matrix_to_rot6d(Rz)
    print("6D of Rz(90°):", r6.round(decimals=4).tolist(), " = [R[:,0], R[:,1]]")

    raw = torch.randn(5, 6, generator=gen)            # arbitrary numbers, e.g. network outputs
    Rraw = rot.rot6d_to_matrix(raw)
    print("valid rotations:", torch.allclose(Rraw.transpose(-1, -2) @ Rraw, torch.eye(3).expand(5, 3, 3)),
          " det:", torch.linalg.det(Rraw).round(decimals=6).tolist())

    err = rot.geodesic_angle(rot.rot6d_to_matrix(rot.matrix_to_rot6d(R)), R)
    print(f"round trip: max error < 1e-12 rad: {err.max().item() < 1e-12}")
    assert err.max() < 1e-9
    """),
    md(r"""
    ### Pitfall: rows or columns?

    Zhou et al. (and this lab) keep the first two **columns**. pytorch3d's
    `matrix_to_rotation_6d` keeps the first two **rows**. Both decode to valid rotations, so
    mixing them raises no error: it silently **transposes** every rotation, i.e. applies
    $R^{-1}$ instead of $R$. The error is twice the rotation angle.
    """),
    code(r"""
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
    """),
    md(r"""
    ## 6 · Continuity: walk once around a circle of rotations

    Take the rotations $R(t)$ by angle $t \in [0°, 360°]$ about one fixed axis: a smooth
    *closed* loop in SO(3). Encode every $R(t)$ and look at the codes. A continuous
    representation must change a little when $R$ changes a little. Zhou et al. prove that no
    map from SO(3) into $\mathbb{R}^3$ or $\mathbb{R}^4$ can do that everywhere (and be invertible);
    one into $\mathbb{R}^5$ or more can, e.g. 6D.
    """),
    code(r"""
    path = rotreg.rotation_path(721, axis=(1.0, 2.0, 3.0))   # 0.5° steps
    t = torch.linspace(0, 360, 721)
    codes = rotreg.path_codes(path)
    print(f"path step: {math.radians(0.5):.4f} rad")
    for name, c in codes.items():
        jump, i = rotreg.max_jump(c)
        print(f"{name:>10}: largest step between neighbours {jump:6.3f}  at t = {t[i].item():5.1f}°")
    """),
    code(r"""
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.2), sharex=True)
    for ax, (name, c) in zip(axes, codes.items()):
        ax.plot(t, c, lw=1.2)
        ax.set_title(name)
        ax.set_xlabel("t (degrees along the loop)")
    axes[0].set_ylabel("code components")
    fig.suptitle("The same smooth loop of rotations in four representations: only 6D has no jump")
    fig.tight_layout()
    """),
    md(r"""
    What happens at the jumps:

    - **axis-angle** at $t = 180°$: the angle would exceed π, so it wraps to $2\pi - t$ and the
      axis flips: the code leaps from $+\pi\hat a$ to $-\pi\hat a$ (a step of $2\pi$).
    - **quaternion** at $t = 180°$: $w = \cos(t/2)$ would turn negative, and choosing $w \ge 0$
      flips the whole quaternion (a step of 2). Not choosing is no fix: then $R \mapsto q$ is
      not a function.
    - **Euler** angles wrap at ±180° (and are ill-conditioned near gimbal lock).
    - **6D** moves by one path step (0.0087 rad ≈ a 0.5° turn, times at most √2).

    ## 7 · Does it matter for learning? A regression experiment

    A small MLP sees a point cloud rotated by a random $R$ (8 fixed points, flattened) and must
    output $R$, in each representation; the output is decoded to a matrix and every run uses
    the same loss $\lVert R_\text{pred} - R\rVert^2$, data, seed and budget (600 Adam steps,
    float64, CPU). The code is `lab.rotreg.train_regressor`. Errors are geodesic angles on
    2000 new random rotations.
    """),
    code(r"""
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
    """),
    code(r"""
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(13, 4))
    for name, r in results.items():
        a0.semilogy(torch.tensor(r.losses).cummin(0).values, label=name)
        a1.scatter(r.test_angles, r.test_errors, s=3, alpha=0.5, label=name)
    a0.set(xlabel="step", ylabel="training loss (running min)", title="training")
    a1.set(xlabel="true rotation angle (degrees)", ylabel="test error (degrees)", yscale="log",
           title="error vs rotation angle")
    a0.legend(); a1.legend(markerscale=4)
    fig.tight_layout()
    """),
    md(r"""
    Euler angles and axis-angle leave 38 and 39 of the 2000 test rotations with errors over
    90° (up to 179.7°), all of them at rotations by more than 150°: close to their
    discontinuity at 180° (right panel), where the target code jumps and a continuous network
    has to interpolate across the jump. The quaternion fails far less often (3 errors over 90°),
    and not only next to its jump at $w = 0$: its worst error, 122.7°, is at a 142.2° rotation,
    so the wrong interpolation across the jump spreads tens of degrees away from it. 6D has no
    such place; its worst case stays at 3.5° and its mean is several times lower. This is
    why the paper's network outputs 6D for every joint.
    """, quotes=["38", "39", "179.7", "122.7", "142.2", "3.5"]),
    code(r"""
    assert results["6d"].max < 10, "6D should have no catastrophic errors"
    for name in ("euler", "axis_angle", "quaternion"):
        assert results[name].max > 90, f"{name} should fail somewhere near its discontinuity"
        assert results[name].mean > 2 * results["6d"].mean
    print("checks passed")
    """),
    md(r"""
    ## Exercises

    Each exercise ends with what to put in `answer`; in the student edition a cell after it
    checks your answer (`lab.exercises.check`).
    """),
    exercise("01.1", r"""
    **Exercise 1.** Write the 6D code of $R_z(\varphi)$ by hand as a function of $\varphi$ and check it
    against `rot.matrix_to_rot6d` for $\varphi = 30°$.
    *Answer:* `answer = lambda phi: ...` returning the six numbers.
    """),
    solution_md(r"""
    **Solution 1.** $R_z(\varphi)$ has columns $(\cos\varphi, \sin\varphi, 0)$ and $(-\sin\varphi, \cos\varphi, 0)$, so the
    code is $(\cos\varphi, \sin\varphi, 0, -\sin\varphi, \cos\varphi, 0)$.
    """),
    solution_code(r"""
    import lab.exercises

    def code_rz(phi):
        return torch.tensor([math.cos(phi), math.sin(phi), 0, -math.sin(phi), math.cos(phi), 0])

    p = math.radians(30)
    assert torch.allclose(code_rz(p), rot.matrix_to_rot6d(rot.rotation_about_z(p)))
    lab.exercises.check("01.1", code_rz)
    """),
    exercise("01.2", r"""
    **Exercise 2.** Convert rows-layout 6D (pytorch3d) into the lab's columns layout *without* a
    full matrix decode (no call of `rot.rot6d_to_matrix`). Check on `R` that your conversion
    followed by `rot6d_to_matrix` gives back `R`.
    *Answer:* `answer = rows_to_cols`, your function from codes of shape `(..., 6)` to codes of shape `(..., 6)`.
    """),
    solution_md(r"""
    **Solution 2.** Column 0 of $R$ is $(R_{00}, R_{10}, R_{20})$ and column 1 is $(R_{01}, R_{11}, R_{21})$: the first
    two entries of each come straight from the two stored rows, the third needs the third row,
    which for a rotation is the cross product of the first two (rows are orthonormal and
    right-handed too). So one cross product and a re-ordering suffice; a pure re-ordering of the
    six numbers does not. (This assumes the code is an exact rotation's rows; an arbitrary network
    output would first need Gram-Schmidt.)
    """),
    solution_code(r"""
    def rows_to_cols(r6_rows):
        r0, r1 = r6_rows[..., :3], r6_rows[..., 3:]
        r2 = torch.linalg.cross(r0, r1)  # the third row
        return torch.stack([r0[..., 0], r1[..., 0], r2[..., 0], r0[..., 1], r1[..., 1], r2[..., 1]], dim=-1)

    assert torch.allclose(rot.rot6d_to_matrix(rows_to_cols(rows_6d(R))), R)
    lab.exercises.check("01.2", rows_to_cols)
    """),
    exercise("01.3", r"""
    **Exercise 3.** Why does decoding quaternions normalise first, and what would a network have to
    learn if the quaternion target were *not* sign-canonicalised (either $q$ or $-q$ at random)?
    *Answer:* `answer =` the four numbers an L2 regressor's best prediction converges to for such a target.
    """),
    solution_md(r"""
    **Solution 3.** Normalising lets the network output any 4 numbers (except 0). With a random sign the target
    is not a function of the input: the best an L2 regressor can do is the average of $q$ and
    $-q$, i.e. 0. With the $w \ge 0$ choice it is a function, but a discontinuous one at
    $w = 0$ (180° rotations), which is where section 7 finds most of the large errors. A loss on
    the matrix (as here) is sign-invariant but does not remove the discontinuity of the
    *inverse* map the network must implement.
    """),
    solution_code(r"""
    q_target = rot.matrix_to_quat(R[0])
    best = 0.5 * q_target + 0.5 * (-q_target)  # the L2-optimal constant for target q or -q, each with probability 1/2
    lab.exercises.check("01.3", best)
    """),
    code(r"""
    torch.set_default_dtype(torch.float32)  # back to the library default
    """),
    checklist(["I can convert a rotation into each of the five representations and back with `lab.rotations`",
               "I know which layout (rows or columns) a 6D code is in before I decode it",
               "I can say where axis-angle, quaternions and Euler angles jump, and why 6D does not",
               "I can explain why the paper's network outputs 6D per joint"]),
]


# ================================================================== 02_canonical_frame
NB02 = [
    md(r"""
    # 02 · The canonical frame ("AMASS coordinate", Sec. 3.1)

    Mocap clips come in whatever world frame the capture lab used: facing north or east,
    starting in a corner of the room. The paper removes this arbitrary choice:

    > "For each sequence, we set the negative gravity direction as the Z-axis, set the horizontal
    > component from the left hip to the right hip as the X-axis, and determine the Y-axis
    > according to the right-hand rule. Also, the world origin is located at the body pelvis in
    > the first frame. [...] As a post-processing step, we transform all generated bodies back to
    > their original world coordinates."

    In this notebook, on real motion capture (the lab's DeepMimic samples, `lab.data`):

    1. look at clips in the 3D player (`lab.viz.MotionPlayer`);
    2. build the canonical frame step by step, with pictures;
    3. apply it, check it, and see why it makes the representation **invariant to the world frame**;
    4. the **pelvis-offset pitfall** with raw AMASS `trans`;
    5. the inverse: putting (generated) motion back into the original world.
    """),
    header(["load a real clip and play it in the 3D player (`lab.viz.MotionPlayer`)",
            "build the paper's canonical frame (Z up, X along the hips, origin at the first pelvis) by hand and with `lab.canonical`",
            "show that canonical features do not depend on the world frame",
            "avoid the pelvis-offset pitfall of raw AMASS `trans`, and take generated motion back to the world"],
           "01 (rotation matrices, 6D).", 35, T02),
    code(r"""
    import math
    import tempfile
    from pathlib import Path

    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    import lab.data
    from lab.canonical import CanonicalFrame, canonicalize
    from lab.motion import Motion
    from lab.rotations import rotation_about_z
    from lab.skeleton import SMPL22
    from lab.utils import seed_everything
    from lab.viz import MotionPlayer, plot_frame_axes, plot_frames, plot_skeleton, plot_trajectory, save_gif

    seed_everything(0)
    walk, run, dance = (lab.data.load_sample(n) for n in ("walk", "run", "dance_a"))
    for m in (walk, run, dance):
        print(f"{m.name:>8}: {len(m):4d} frames at {m.fps:.0f} fps = {m.duration:.2f} s")
    """),
    md(r"""
    ## 1 · Look at the data

    Press ▶ to play (at the clip's own frame rate; the clips loop), drag the slider to scrub,
    drag in the view to orbit, scroll to zoom. The line on the ground is the pelvis trail. The
    player precomputes all joint positions once and sends only the current pose to the browser
    at each frame, so even a 10-minute clip plays smoothly.
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    MotionPlayer([walk, run, dance])
    """),
    code(r"""
    fig, axes = plt.subplots(2, 1, figsize=(11, 5.5))
    plot_frames(walk, frames=7, ax=axes[0], plane="xz", title="walk, seen from the side (figures spread out)")
    plot_frames(dance, frames=7, ax=axes[1], plane="yz", title="dance_a, seen from the front")
    fig.tight_layout()
    """),
    md(r"""
    The samples happen to start near the world origin, facing +X. To see what the canonical
    frame is for, record the *same* walk in another world: turned by 130° about the vertical
    axis and shifted by a few metres. This is what different AMASS subsets look like to a model.
    A rigid change of world: pelvis $p \mapsto R_z p + s$, root orientation $R_0 \mapsto R_z R_0$.
    """),
    code(r"""
    def change_world(m, angle_deg, shift):
        Rz = rotation_about_z(math.radians(angle_deg))
        rot = m.rot.clone()
        rot[:, 0] = Rz @ m.rot[:, 0]
        return Motion(m.trans @ Rz.T + torch.tensor(shift), rot, m.fps, name=f"{m.name} (world B)")

    walk_b = change_world(walk, 130.0, (2.0, -1.5, 0.0))
    ax = plot_trajectory([walk, walk_b], labels=["walk, world A", "walk, world B"])
    ax.set_title("the same clip in two world frames (top view, arrows = facing)")
    plt.show()
    """),
    md(r"""
    ## 2 · The canonical frame, step by step

    Everything is read off the **first frame** of the clip.
    """),
    code(r"""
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
    """),
    md(r"""
    `frame.rotation` has the new axes as its **rows**, so a world point $p$ gets the canonical
    coordinates $p' = R(p - o)$. Below: the first frame from above, with its hips and the new
    axes (red X, green Y) drawn at the pelvis, in world B.
    """),
    code(r"""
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
    """),
    md(r"""
    ## 3 · Apply it

    For a `Motion` (whose `trans` is the **pelvis** position) the rigid transform is
    $t' = R(t - o)$ for the pelvis and $R_0' = R R_0$ for the root orientation; the local joint
    rotations, and so the pose itself, do not change. `canonicalize(m)` returns the canonical
    motion and its frame.
    """),
    code(r"""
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
    """),
    code(r"""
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
    """),
    md(r"""
    ### Why: a representation that does not depend on the world frame

    The model sees the 135-D feature vector per frame (`Motion.to_features`: pelvis position +
    22 × 6D). In world A and world B the *same* movement gives different features (the pelvis
    position and the root orientation differ), so a model would have to learn every motion in
    every heading and place. After canonicalising they agree to float precision, whatever the
    turn and shift.
    """),
    code(r"""
    ref = canonicalize(walk)[0].to_features()
    print(f"{'world turn':>10} {'raw features differ by':>24} {'canonical features differ by':>30}")
    for angle in (0.0, 45.0, 130.0, 180.0, -90.0):
        other = change_world(walk, angle, (3.0, -2.0, 0.0))
        raw = (other.to_features() - walk.to_features()).abs().max().item()
        canon = (canonicalize(other)[0].to_features() - ref).abs().max().item()
        print(f"{angle:>9.0f}° {raw:>24.3f} {'< 1e-5' if canon < 1e-5 else canon:>30}")
        assert canon < 1e-5
    """),
    md(r"""
    ## 4 · The pelvis-offset pitfall (raw AMASS `trans`)

    In the lab, `Motion.trans` is the pelvis, so the transform above is simply rigid. **Raw
    AMASS files are different**: their `trans` is the SMPL *model origin*, and SMPL rotates the
    body about the **pelvis**, which sits at the rest offset $r$ = `SMPL22.root_offset` from
    that origin: pelvis $= \text{trans} + r$ (no rotation applied to $r$). Our sample files are
    stored exactly that way; `lab.io.load_amass` adds $r$ when loading.

    If one canonicalises raw AMASS arrays and treats `trans` as a point,
    $\text{trans}' = R(\text{trans} - o)$, the body is rotated about the wrong point and **jumps**
    by $R r - r$. The correct update rotates the pelvis and subtracts the offset again,
    $\text{trans}' = R(\text{trans} + r - o) - r$ (`CanonicalFrame.apply_amass`).
    """),
    code(r"""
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
    """),
    code(r"""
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
    """),
    md(r"""
    The naive body starts beside the origin instead of on it, and since the error is the same
    for every frame the whole clip is shifted. For a turn by $\varphi$ about Z,
    $|Rr - r| = 2\sin(\varphi/2)\,|r_{xy}|$: up to 44 cm for SMPL's 22 cm horizontal offset. (In
    AMASS the rest offset depends on the body shape `betas`, so it also differs between
    subjects.) Both side by side in 3D, at their true positions:
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    MotionPlayer([good, bad], arrangement="true", colors=["#2ca02c", "#d62728"])
    """),
    md(r"""
    ## 5 · Back to the original world

    The model is trained and generates in the canonical frame; to show (or evaluate) its
    output in the world the seed clip came from, apply the **inverse** transform,
    $t = R^\top t' + o$, $R_0 = R^\top R_0'$ (`CanonicalFrame.invert`). Two checks: the
    canonical walk goes back exactly onto world B; and a clip that starts in canonical
    coordinates (here the real `run` clip canonicalised, standing in for a generated
    continuation) is placed where world B's walker stands, facing the same way.
    """),
    code(r"""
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
    """),
    md(r"""
    The frame is plain data (a rotation and an origin), so it can be stored next to a clip and
    used later to take generated motion back:
    """),
    code(r"""
    with tempfile.TemporaryDirectory() as d:
        np.savez(Path(d) / "frame.npz", **frame.to_dict())
        with np.load(Path(d) / "frame.npz", allow_pickle=False) as z:
            loaded = CanonicalFrame.from_dict(z)
    print("saved and loaded:", torch.equal(loaded.rotation, frame.rotation) and torch.equal(loaded.origin, frame.origin))
    """),
    md(r"""
    ## 6 · Given and generated frames

    The paper's user study paints given (seed) frames **grey** and generated frames **red**.
    Every `lab.viz` function takes `given_frames` for that; here the first 10 frames of each
    canonical clip count as "given".
    """),
    code(r"""
    # NBVAL_IGNORE_OUTPUT
    MotionPlayer([walk_c, canonicalize(dance)[0]], given_frames=10)
    """),
    code(r"""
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
    """),
    md(r"""
    ## Exercises

    Each exercise ends with what to put in `answer`; in the student edition a cell after it
    checks your answer (`lab.exercises.check`).
    """),
    exercise("02.1", r"""
    **Exercise 1.** Canonicalise a clip that is already canonical. What frame do you get, and why?
    *Answer:* `answer =` the frame's 3 × 3 rotation.
    """),
    solution_md(r"""
    **Solution 1.** The identity (up to float error): its first pelvis is already at 0 and its hips along +X.
    """),
    solution_code(r"""
    import lab.exercises

    _, f2 = canonicalize(walk_c)
    assert torch.allclose(f2.rotation, torch.eye(3, dtype=f2.rotation.dtype), atol=1e-5) and f2.origin.abs().max() < 1e-5
    lab.exercises.check("02.1", f2.rotation)
    """),
    exercise("02.2", r"""
    **Exercise 2.** The canonical frame is built from the first frame only. Take `walk[10:]` (the same
    clip, starting later): is its canonical version the same as `canonicalize(walk)[0][10:]`?
    What does that mean for a model trained on random crops of long sequences?
    *Answer:* `answer =` the largest absolute difference of the two pelvis paths (`.trans`), in metres.
    """),
    solution_md(r"""
    **Solution 2.** No: the first frame of the crop defines a different origin and heading (the walker has moved
    and its hips swing a little), so the numbers differ by a rigid transform. Crops have to be
    canonicalised *after* cropping, so that every training sample starts at the origin facing +Y,
    as the model will see at test time.
    """),
    solution_code(r"""
    crop_diff = (canonicalize(walk[10:])[0].trans - canonicalize(walk)[0][10:].trans).abs().max().item()
    print(f"crop vs crop-of-canonical differ by up to {crop_diff:.2f} m")
    lab.exercises.check("02.2", crop_diff)
    """),
    exercise("02.3", r"""
    **Exercise 3.** Check the formula $|Rr - r| = 2\sin(\varphi/2)\,|r_{xy}|$ for the jump of the naive
    method, where $\varphi$ is the angle of the canonical rotation about Z.
    *Answer:* `answer = lambda phi, r: ...`, the length $|R_z(\varphi)\,r - r|$ by the formula.
    """),
    solution_code(r"""
    phi = math.atan2(frame.rotation[1, 0], frame.rotation[0, 0])
    jump_formula = lambda phi, r: 2 * abs(math.sin(phi / 2)) * r[:2].norm().item()
    assert abs(jump_formula(phi, r) - jump.norm()) < 1e-5
    print(f"canonical rotation about Z: {math.degrees(phi):.1f}°, jump {jump.norm() * 100:.1f} cm by either route")
    lab.exercises.check("02.3", jump_formula)
    """),
    checklist(["I can build the canonical frame of a clip by hand: Z up, X along the hips, Y = Z × X, origin at the first pelvis",
               "I can check that two world frames give the same canonical features",
               "I know that raw AMASS `trans` is not the pelvis, and how `apply_amass` handles it",
               "I can take generated (canonical) motion back into the seed clip's world with `invert`"]),
]


if __name__ == "__main__":
    import sys

    # optional arguments pick the notebooks to rewrite, e.g. `make_nb_01_02.py 02`
    wanted = sys.argv[1:] or ["01", "02"]
    if "01" in wanted:
        write(NB01, "01_rotations.ipynb")
    if "02" in wanted:
        write(NB02, "02_canonical_frame.ipynb")
