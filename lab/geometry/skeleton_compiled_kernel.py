"""The numba kernels of ``lab.geometry.skeleton_compiled`` (imported on first use: numba is a large
import, and optional). float32 throughout; cached beside this file (``cache=True``)."""

import math

import numba
import numpy as np

njit = numba.njit(cache=True, nogil=True, error_model="numpy")


@njit
def gram_schmidt(r6, eps, R):
    """One joint's 6D (6,) -> R (3, 3), columns b1, b2, b3 (``lab.geometry.rotations.rot6d_to_matrix``);
    returns (|a1|, b1 . a2, |a2 - (b1 . a2) b1|), what the backward pass needs."""
    n1 = math.sqrt(r6[0] * r6[0] + r6[1] * r6[1] + r6[2] * r6[2])
    s1 = max(n1, eps)
    for a in range(3):
        R[a, 0] = r6[a] / s1
    d = R[0, 0] * r6[3] + R[1, 0] * r6[4] + R[2, 0] * r6[5]
    for a in range(3):
        R[a, 1] = r6[3 + a] - d * R[a, 0]
    n2 = math.sqrt(R[0, 1] * R[0, 1] + R[1, 1] * R[1, 1] + R[2, 1] * R[2, 1])
    s2 = max(n2, eps)
    for a in range(3):
        R[a, 1] = R[a, 1] / s2
    R[0, 2] = R[1, 0] * R[2, 1] - R[2, 0] * R[1, 1]
    R[1, 2] = R[2, 0] * R[0, 1] - R[0, 0] * R[2, 1]
    R[2, 2] = R[0, 0] * R[1, 1] - R[1, 0] * R[0, 1]
    return n1, d, n2


@njit
def forward(r6, trans, parents, offsets, eps, rot, glob, pos):
    """r6 (N, J, 6), trans (N, 3) -> local rotations rot, global ones glob (N, J, 3, 3) and
    joint positions pos (N, J, 3): G_j = G_parent R_j, p_j = p_parent + G_parent o_j."""
    for n in range(r6.shape[0]):
        for j in range(r6.shape[1]):
            gram_schmidt(r6[n, j], eps, rot[n, j])
        glob[n, 0] = rot[n, 0]
        pos[n, 0] = trans[n]
        for j in range(1, r6.shape[1]):
            p = parents[j]
            for a in range(3):
                pos[n, j, a] = pos[n, p, a] + (glob[n, p, a, 0] * offsets[j, 0] + glob[n, p, a, 1] * offsets[j, 1]
                                               + glob[n, p, a, 2] * offsets[j, 2])
                for b in range(3):
                    glob[n, j, a, b] = (glob[n, p, a, 0] * rot[n, j, 0, b] + glob[n, p, a, 1] * rot[n, j, 1, b]
                                        + glob[n, p, a, 2] * rot[n, j, 2, b])


@njit
def backward(r6, rot, glob, parents, offsets, eps, g_pos, g_r6, g_trans):
    """g_pos (N, J, 3) = dL/dpos -> g_r6 (N, J, 6), g_trans (N, 3) (see lab.geometry.skeleton_compiled)."""
    J = r6.shape[1]
    gG = np.zeros((J, 3, 3), np.float32)
    gp = np.zeros((J, 3), np.float32)
    gR = np.zeros((3, 3), np.float32)
    R = np.zeros((3, 3), np.float32)
    g1 = np.zeros(3, np.float32)
    g2 = np.zeros(3, np.float32)
    for n in range(r6.shape[0]):
        gG[:] = 0.0
        gp[:] = g_pos[n]
        for j in range(J - 1, -1, -1):
            if j > 0:  # through G_j = G_p R_j and p_j = p_p + G_p o_j
                p = parents[j]
                for a in range(3):
                    for b in range(3):
                        gR[a, b] = glob[n, p, 0, a] * gG[j, 0, b] + glob[n, p, 1, a] * gG[j, 1, b] \
                            + glob[n, p, 2, a] * gG[j, 2, b]
                for a in range(3):
                    for b in range(3):
                        gG[p, a, b] += (gG[j, a, 0] * rot[n, j, b, 0] + gG[j, a, 1] * rot[n, j, b, 1]
                                        + gG[j, a, 2] * rot[n, j, b, 2]) + gp[j, a] * offsets[j, b]
                    gp[p, a] += gp[j, a]
            else:
                gR[:] = gG[0]
                g_trans[n] = gp[0]
            # through Gram-Schmidt: R = [b1 b2 b3], b3 = b1 x b2, b2 = u / |u|, u = a2 - d b1,
            # d = b1 . a2, b1 = a1 / |a1| (each norm clamped below at eps, as rot6d_to_matrix does)
            x = r6[n, j]
            n1, d, n2 = gram_schmidt(x, eps, R)
            for a in range(3):  # L = g3 . (b1 x b2): dL/db1 = b2 x g3, dL/db2 = g3 x b1
                a1_, a2_ = (a + 1) % 3, (a + 2) % 3
                g1[a] = gR[a, 0] + R[a1_, 1] * gR[a2_, 2] - R[a2_, 1] * gR[a1_, 2]
                g2[a] = gR[a, 1] + gR[a1_, 2] * R[a2_, 0] - gR[a2_, 2] * R[a1_, 0]
            if n2 > eps:  # b2 = u / |u| -> gu
                proj = R[0, 1] * g2[0] + R[1, 1] * g2[1] + R[2, 1] * g2[2]
                for a in range(3):
                    g2[a] = (g2[a] - proj * R[a, 1]) / n2
            else:
                for a in range(3):
                    g2[a] = g2[a] / eps
            gd = -(g2[0] * R[0, 0] + g2[1] * R[1, 0] + g2[2] * R[2, 0])
            for a in range(3):  # u = a2 - d b1 and d = b1 . a2
                g_r6[n, j, 3 + a] = g2[a] + gd * R[a, 0]
                g1[a] = g1[a] - d * g2[a] + gd * x[3 + a]
            if n1 > eps:  # b1 = a1 / |a1|
                proj = R[0, 0] * g1[0] + R[1, 0] * g1[1] + R[2, 0] * g1[2]
                for a in range(3):
                    g_r6[n, j, a] = (g1[a] - proj * R[a, 0]) / n1
            else:
                for a in range(3):
                    g_r6[n, j, a] = g1[a] / eps
