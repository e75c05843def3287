"""The machine code of ``lab.models.vrnn_compiled``: its loop as numba functions.

Imported only by ``vrnn_compiled._kernel`` (numba is a large import). Each function is
``lab.models.vrnn_step.step``'s computation or ``lab.motion.gravity``'s, element by element, in
float32 (the constants are float32 so that numba keeps them so) and the forward kinematics in
double. Cached beside this file (``cache=True``).
"""

import math

import numba
import numpy as np

from .vrnn_compiled import Z_ENCODER, Z_PROCESS

f32 = np.float32
one, eps6 = f32(1.0), f32(1e-8)
njit = numba.njit(cache=True, nogil=True, error_model="numpy")



@njit
def linear(x, w, b, y):
    """y = x @ w + b for a block of samples: x (S, in), w (in, out), y (S, out). Each output is
    summed over the inputs in order, as one sample alone would sum it; a block only reuses each
    row of w while it is in the cache."""
    S, n_out = y.shape
    for s in range(S):
        for k in range(n_out):
            y[s, k] = b[k]
    for i in range(x.shape[1]):
        for s in range(S):
            xi = x[s, i]
            for k in range(n_out):
                y[s, k] += xi * w[i, k]


@njit
def silu_(v):
    """v (S, n) <- silu(v)."""
    for s in range(v.shape[0]):
        for k in range(v.shape[1]):
            v[s, k] = v[s, k] / (math.exp(-v[s, k]) + one)


@njit
def gru_gates(gi, gh, h):
    """h (S, H) <- the GRU's new state (``torch.gru_cell``); gi, gh (S, 3H), gates [r, z, n]."""
    H = h.shape[1]
    for s in range(h.shape[0]):
        for k in range(H):
            r = one / (math.exp(-(gi[s, k] + gh[s, k])) + one)
            z = one / (math.exp(-(gi[s, H + k] + gh[s, H + k])) + one)
            n = math.tanh(gh[s, 2 * H + k] * r + gi[s, 2 * H + k])
            h[s, k] = (h[s, k] - n) * z + n


@njit
def normalize_6d_(r, start):
    """The 6D columns a, b of r[start:] (J x 6) -> orthonormal (``lab.models.common.normalize_6d``)."""
    for k in range(start, r.shape[0], 6):
        a0, a1, a2 = r[k], r[k + 1], r[k + 2]
        na = max(f32(math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)), eps6)
        a0, a1, a2 = a0 / na, a1 / na, a2 / na
        b0, b1, b2 = r[k + 3], r[k + 4], r[k + 5]
        ab = a0 * b0 + a1 * b1 + a2 * b2
        b0, b1, b2 = b0 - ab * a0, b1 - ab * a1, b2 - ab * a2
        nb = max(f32(math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)), eps6)
        r[k], r[k + 1], r[k + 2], r[k + 3], r[k + 4], r[k + 5] = a0, a1, a2, b0 / nb, b1 / nb, b2 / nb


@njit
def forward_heights(xd, links, rows, heights, lowest):
    """``lab.motion.gravity._forward_heights`` on a link table (``fk_link_table``), in double."""
    for m in range(links.shape[0]):
        j, p = int(links[m, 0]), int(links[m, 1])
        o0, o1, o2 = links[m, 2], links[m, 3], links[m, 4]
        r0, r1, r2 = rows[p, 0], rows[p, 1], rows[p, 2]
        h = heights[p] + r0 * o0 + r1 * o1 + r2 * o2
        if h < lowest:
            lowest = h
        if links[m, 5] != 0.0:
            k = 3 + 6 * j
            a0, a1, a2, b0, b1, b2 = xd[k], xd[k + 1], xd[k + 2], xd[k + 3], xd[k + 4], xd[k + 5]
            heights[j] = h
            rows[j, 0] = r0 * a0 + r1 * a1 + r2 * a2
            rows[j, 1] = r0 * b0 + r1 * b1 + r2 * b2
            rows[j, 2] = r0 * (a1 * b2 - a2 * b1) + r1 * (a2 * b0 - a0 * b2) + r2 * (a0 * b1 - a1 * b0)
    return lowest


@njit
def lowest_joint_height(xd, floor, lower, upper, upper_root, upper_reach, rows, heights):
    """``lab.motion.gravity.lowest_joint_height`` (xd: the frame in double)."""
    rows[0, 0], rows[0, 1] = xd[5], xd[8]
    rows[0, 2] = xd[3] * xd[7] - xd[4] * xd[6]
    heights[0] = xd[2] - floor
    lowest = forward_heights(xd, lower, rows, heights, heights[0])
    if heights[upper_root] - upper_reach < lowest:
        lowest = forward_heights(xd, upper, rows, heights, lowest)
    return lowest


@njit
def run(out, eps, innovation, x_all, r_all, r_last_all, r_last2_all, s_enc_all, s_dec_all, z_all,
        W_emb, b_emb, enc_ih, enc_hh, enc_bih, enc_bhh, W_post, b_post, W_din, b_din,
        dec_ih, dec_hh, dec_bih, dec_bhh, W_h_hh, b_h_hh, W_o, b_o,
        alpha, forecast_a, forecast_b, z_kind, decoder_sees_frame,
        process_mean, process_phi,
        gravity, floors, lower, upper, upper_root, upper_reach, air_m, hold, dv, sink_m,
        frames_up, speed, block):
    """The loop, ``block`` samples at a time (they never meet: each sample's numbers are the same
    whatever the block; a block shares each weight row's trip through the cache)."""
    n, B = out.shape[0], out.shape[1]
    D, nz, nh = x_all.shape[1], eps.shape[2], W_o.shape[0]
    one_m = one - alpha
    S = max(1, min(block, B))
    e = np.empty((S, W_emb.shape[1]), np.float32)
    ge, ghe = np.empty((S, enc_ih.shape[1]), np.float32), np.empty((S, enc_hh.shape[1]), np.float32)
    post = np.empty((S, W_post.shape[1]), np.float32)
    d = np.empty((S, W_din.shape[1]), np.float32)
    gi = np.empty((S, dec_ih.shape[1]), np.float32)
    hg = np.empty((S, W_h_hh.shape[1]), np.float32)
    f = np.empty((S, D), np.float32)
    change, change_last, r_next = (np.empty((S, D), np.float32), np.empty((S, D), np.float32),
                                   np.empty((S, D), np.float32))
    xd = np.empty(D, np.float64)
    rows, heights = np.zeros((22, 3), np.float64), np.zeros(22, np.float64)
    n_in = W_din.shape[0]
    for b0 in range(0, B, S):
        b1 = min(b0 + S, B)
        m_ = b1 - b0
        x, r, r_last, r_last2 = x_all[b0:b1], r_all[b0:b1], r_last_all[b0:b1], r_last2_all[b0:b1]
        s_enc, s_dec, z = s_enc_all[b0:b1], s_dec_all[b0:b1], z_all[b0:b1]
        eb, geb, gheb, postb, db, gib, hgb, fb = e[:m_], ge[:m_], ghe[:m_], post[:m_], d[:m_], gi[:m_], hg[:m_], f[:m_]
        for s in range(m_):
            for k in range(D):
                change_last[s, k] = r_last[s, k] - r_last2[s, k]
        linear(s_dec, dec_hh, dec_bhh, hgb[:, nh:])  # the decoder GRU's state gates for the first step
        for i in range(n):
            linear(r, W_emb, b_emb, eb)
            silu_(eb)
            if z_kind == Z_ENCODER:
                linear(eb, enc_ih, enc_bih, geb)
                linear(s_enc, enc_hh, enc_bhh, gheb)
                gru_gates(geb, gheb, s_enc)
                linear(s_enc, W_post, b_post, postb)
                for s in range(m_):
                    for k in range(nz):
                        z[s, k] = postb[s, k] + math.exp(postb[s, nz + k]) * eps[i, b0 + s, k]
            elif z_kind == Z_PROCESS:
                for s in range(m_):
                    for k in range(nz):
                        z[s, k] = ((process_mean[k] + process_phi[k] * (z[s, k] - process_mean[k]))
                                   + innovation[i, b0 + s, k])
            else:
                for s in range(m_):
                    for k in range(nz):
                        z[s, k] = eps[i, b0 + s, k]
            # d = W_din [z, (e)] + b, summed over z's inputs, then e's
            n_d = db.shape[1]
            for s in range(m_):
                for k in range(n_d):
                    db[s, k] = b_din[k]
            for mm in range(nz):
                for s in range(m_):
                    zm = z[s, mm]
                    for k in range(n_d):
                        db[s, k] += zm * W_din[mm, k]
            if decoder_sees_frame:
                for mm in range(n_in - nz):
                    for s in range(m_):
                        em = eb[s, mm]
                        for k in range(n_d):
                            db[s, k] += em * W_din[nz + mm, k]
            silu_(db)
            linear(db, dec_ih, dec_bih, gib)
            gru_gates(gib, hgb[:, nh:], s_dec)
            linear(s_dec, W_h_hh, b_h_hh, hgb)  # the output head's hidden layer and the next step's gates
            silu_(hgb[:, :nh])
            linear(hgb[:, :nh], W_o, b_o, fb)
            for s in range(m_):
                b = b0 + s
                xs, rs, rls, fs, rn, ch, chl = x[s], r[s], r_last[s], fb[s], r_next[s], change[s], change_last[s]
                # the heading of x (lab.models.common.features_heading)
                a0, a1, a2, c0, c1, c2 = xs[3], xs[4], xs[5], xs[6], xs[7], xs[8]
                hx = (a1 * c2 - a2 * c1) + a1
                hy = (a2 * c0 - a0 * c2) - a0
                norm = max(f32(math.sqrt(hx * hx + hy * hy)), eps6)
                cos, sin = hx / norm, hy / norm
                for k in range(D):  # the residual (lab.models.common.residual_base, then alpha_residual)
                    ch[k] = rs[k] - rls[k]
                    base = (ch[k] * forecast_a[k] + rs[k]) + chl[k] * forecast_b[k]
                    rn[k] = base - (base - fs[k]) * one_m
                normalize_6d_(rn, 3)
                # the next frame: the pelvis step and the root's columns turned by the heading
                xo = out[i, b]
                for k in range(9, D):
                    xo[k] = rn[k]
                u0, v0 = rn[0], rn[1]
                xo[0], xo[1], xo[2] = (cos * u0 - sin * v0) + xs[0], (sin * u0 + cos * v0) + xs[1], rn[2]
                for k in (3, 6):
                    u, v = rn[k], rn[k + 1]
                    xo[k], xo[k + 1], xo[k + 2] = cos * u - sin * v, sin * u + cos * v, rn[k + 2]
                if gravity:  # lab.motion.gravity.Fall, one sample
                    for k in range(D):
                        xd[k] = xo[k]
                    h = lowest_joint_height(xd, floors[b], lower, upper, upper_root, upper_reach, rows, heights)
                    if frames_up[b] != 0 or speed[b] != 0.0 or h > air_m or h < -sink_m:
                        h32 = f32(h)
                        frames_up[b] = frames_up[b] + 1 if h32 > f32(air_m) else 0
                        falling = frames_up[b] > hold or (speed[b] > 0.0 and h32 > 0.0)
                        speed[b] = speed[b] + dv if falling else f32(0.0)
                        drop = min(speed[b], h32) if falling else f32(0.0)
                        if h32 < f32(-sink_m):
                            drop = h32 + f32(sink_m)
                        xo[2] -= drop
                        rn[2] -= drop
                for k in range(D):
                    xs[k] = xo[k]
                    r_last2[s, k] = rls[k]
                    rls[k] = rs[k]
                    rs[k] = rn[k]
                    chl[k] = ch[k]
