"""The machine code of ``lab.models.vrnn_compiled``: its loop as numba functions.

Imported only by ``vrnn_compiled._kernel`` (numba is a large import, and optional). Each
function is the numpy loop's (``lab.models.vrnn_numpy``) or ``lab.motion.gravity``'s, element by
element in the same order of operations, in float32 (the constants are float32 so that numba
keeps them so) and the forward kinematics in double. Cached beside this file (``cache=True``).
"""

import math

import numba
import numpy as np

from .vrnn_compiled import BASE_FORECAST, VELOCITY, Z_ENCODER, Z_PROCESS

f32 = np.float32
one, eps6 = f32(1.0), f32(1e-8)
njit = numba.njit(cache=True, nogil=True, error_model="numpy")



@njit
def linear(x, w, b, y):
    """y = x @ w + b, w (in, out): each output summed over the inputs in order."""
    y[:] = b
    for i in range(x.shape[0]):
        xi = x[i]
        for k in range(y.shape[0]):
            y[k] += xi * w[i, k]


@njit
def silu_(v):
    for k in range(v.shape[0]):
        v[k] = v[k] / (math.exp(-v[k]) + one)


@njit
def gru_gates(gi, gh, h):
    """h <- the GRU's new state (``vrnn_numpy._gru_gates``); gi, gh (3H,), gates [r, z, n]."""
    H = h.shape[0]
    for k in range(H):
        r = one / (math.exp(-(gi[k] + gh[k])) + one)
        z = one / (math.exp(-(gi[H + k] + gh[H + k])) + one)
        n = math.tanh(gh[2 * H + k] * r + gi[2 * H + k])
        h[k] = (h[k] - n) * z + n


@njit
def normalize_6d_(r, start):
    """The 6D columns a, b of r[start:] (J x 6) -> orthonormal (``vrnn_numpy._normalize_6d_``)."""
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
        alpha, residual_kind, keep_alpha, forecast_a, forecast_b, skip, z_kind, decoder_sees_frame,
        process_mean, process_phi,
        gravity, floors, lower, upper, upper_root, upper_reach, air_m, hold, dv, sink_m,
        frames_up, speed):
    n, B = out.shape[0], out.shape[1]
    D, nz, nh = x_all.shape[1], eps.shape[2], W_o.shape[0]
    one_m = one - alpha
    e = np.empty(W_emb.shape[1], np.float32)
    ge, ghe = np.empty(enc_ih.shape[1], np.float32), np.empty(enc_hh.shape[1], np.float32)
    post = np.empty(W_post.shape[1], np.float32)
    d = np.empty(W_din.shape[1], np.float32)
    gi = np.empty(dec_ih.shape[1], np.float32)
    hg = np.empty(W_h_hh.shape[1], np.float32)
    f = np.empty(D, np.float32)
    change, change_last, r_next = np.empty(D, np.float32), np.empty(D, np.float32), np.empty(D, np.float32)
    xd = np.empty(D, np.float64)
    rows, heights = np.zeros((22, 3), np.float64), np.zeros(22, np.float64)
    n_in = W_din.shape[0]
    for b in range(B):
        x, r, r_last, r_last2 = x_all[b], r_all[b], r_last_all[b], r_last2_all[b]
        s_enc, s_dec, z = s_enc_all[b], s_dec_all[b], z_all[b]
        for k in range(D):
            change_last[k] = r_last[k] - r_last2[k]
        linear(s_dec, dec_hh, dec_bhh, hg[nh:])  # the decoder GRU's state gates for the first step
        for i in range(n):
            # the heading of x (vrnn_numpy._heading_one)
            a0, a1, a2, c0, c1, c2 = x[3], x[4], x[5], x[6], x[7], x[8]
            hx = (a1 * c2 - a2 * c1) + a1
            hy = (a2 * c0 - a0 * c2) - a0
            norm = max(f32(math.sqrt(hx * hx + hy * hy)), eps6)
            cos, sin = hx / norm, hy / norm
            linear(r, W_emb, b_emb, e)
            silu_(e)
            if z_kind == Z_ENCODER:
                linear(e, enc_ih, enc_bih, ge)
                linear(s_enc, enc_hh, enc_bhh, ghe)
                gru_gates(ge, ghe, s_enc)
                linear(s_enc, W_post, b_post, post)
                for k in range(nz):
                    z[k] = post[k] + math.exp(post[nz + k]) * eps[i, b, k]
            elif z_kind == Z_PROCESS:
                for k in range(nz):
                    z[k] = (process_mean[k] + process_phi[k] * (z[k] - process_mean[k])) + innovation[i, b, k]
            else:
                for k in range(nz):
                    z[k] = eps[i, b, k]
            # d = W_din [z, (e)] + b, summed over z's inputs, then e's
            d[:] = b_din
            for m in range(nz):
                zm = z[m]
                for k in range(d.shape[0]):
                    d[k] += zm * W_din[m, k]
            if decoder_sees_frame:
                for m in range(n_in - nz):
                    em = e[m]
                    for k in range(d.shape[0]):
                        d[k] += em * W_din[nz + m, k]
            silu_(d)
            linear(d, dec_ih, dec_bih, gi)
            gru_gates(gi, hg[nh:], s_dec)
            linear(s_dec, W_h_hh, b_h_hh, hg)  # the output head's hidden layer and the next step's gates
            silu_(hg[:nh])
            linear(hg[:nh], W_o, b_o, f)
            for k in range(D):
                if skip[k] != 0.0:
                    f[k] = f[k] + skip[k] * r[k]
                change[k] = r[k] - r_last[k]
                if residual_kind == VELOCITY and not keep_alpha[k]:
                    r_next[k] = r[k] + (change[k] - (change[k] - f[k]) * one_m)
                else:
                    base = r[k]
                    if residual_kind == BASE_FORECAST:
                        base = (change[k] * forecast_a[k] + r[k]) + change_last[k] * forecast_b[k]
                    r_next[k] = base - (base - f[k]) * one_m
            normalize_6d_(r_next, 3)
            # the next frame: the pelvis step and the root's columns turned by the heading
            xo = out[i, b]
            for k in range(9, D):
                xo[k] = r_next[k]
            u0, v0 = r_next[0], r_next[1]
            xo[0], xo[1], xo[2] = (cos * u0 - sin * v0) + x[0], (sin * u0 + cos * v0) + x[1], r_next[2]
            for k in (3, 6):
                u, v = r_next[k], r_next[k + 1]
                xo[k], xo[k + 1], xo[k + 2] = cos * u - sin * v, sin * u + cos * v, r_next[k + 2]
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
                    r_next[2] -= drop
            for k in range(D):
                x[k] = xo[k]
                r_last2[k] = r_last[k]
                r_last[k] = r[k]
                r[k] = r_next[k]
                change_last[k] = change[k]
